"""The person at a real station: tasks on the kiosk, Done / Can't, the microphone, the speaker.

:class:`StationOperator` is the :class:`~hal.interfaces.Operator` of a real cell. The
tree gives tasks, tells robot acts and highlights boxes; the kiosk (the station
layer) shows them, speaks the acts, and feeds back through the
:class:`~hal.interfaces.OperatorPanel` side: :meth:`answer` when the person presses
Done / Can't (or says so), :meth:`hear` for what the microphone heard or was typed.
Nothing here knows words or the shelf: a task names the system's box id and where
the system saw it, and whether the person did it is for the camera to confirm.
Thread-safe: the kiosk's threads call the panel side while the tree ticks.
"""

from __future__ import annotations

import itertools
from collections import deque
from dataclasses import dataclass, field, replace

from hal.clock import Clock
from hal.errors import ConfigError, TaskRefused
from hal.faults import FaultConfig
from hal.interfaces import Operator, OperatorPanel
from hal.types import (
    ANSWERS,
    TASK_KINDS,
    OperatorState,
    PersonTask,
    RobotAct,
    TaskAnswer,
    Utterance,
)

SOURCES = ("kiosk", "speech")
HEARD_SOURCES = ("speech", "text")


@dataclass(frozen=True, kw_only=True)
class StationOperatorConfig:
    """How much of the shift's conversation the device keeps (the log keeps it all)."""

    max_told: int = 500
    max_answers: int = 500
    faults: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        if self.max_told < 1 or self.max_answers < 1:
            raise ConfigError("max_told and max_answers must be >= 1")


class StationOperator(Operator, OperatorPanel):
    """The person, seen through the kiosk, the microphone and the speaker."""

    needs = ("clock",)

    def __init__(self, config: StationOperatorConfig, clock: Clock) -> None:
        super().__init__(config.faults)
        self.config = config
        self.clock = clock
        self._ids = itertools.count(1)
        self._task: PersonTask | None = None
        self._answers: deque[TaskAnswer] = deque(maxlen=config.max_answers)
        self._told: deque[RobotAct] = deque(maxlen=config.max_told)
        self._heard: list[Utterance] = []
        #: The box highlighted on the kiosk: (id, where on its face), or None.
        self.shown: tuple[int, tuple[float, float, float] | None] | None = None

    def _on_cleanup(self) -> None:
        self._task, self.shown = None, None

    # --- what the tree does ----------------------------------------------------------
    def state(self) -> OperatorState:
        with self._lock:
            self._require_configured("state")
            return OperatorState(
                t_s=self.clock.now(),
                task=self._task,
                answers=tuple(self._answers),
                told=tuple(self._told),
            )

    def give(
        self, kind: str, box_id: int, *, at_m: tuple[float, float, float] | None = None
    ) -> PersonTask:
        with self._lock:
            self._require_active("give")
            if kind not in TASK_KINDS:
                raise TaskRefused(f"operator: cannot {kind} (tasks: {', '.join(TASK_KINDS)})")
            if self._task is not None:
                raise TaskRefused(
                    f"operator: task {self._task.task_id} ({self._task.kind} box "
                    f"{self._task.box_id}) is still open"
                )
            self._task = PersonTask(next(self._ids), kind, box_id, self.clock.now(), at_m)
            return self._task

    def withdraw(self) -> PersonTask | None:
        with self._lock:
            self._require_active("withdraw")
            task, self._task = self._task, None
            return task

    def tell(self, act: RobotAct) -> None:
        with self._lock:
            self._require_active("tell")
            self._told.append(replace(act, t_s=self.clock.now()))

    def show(self, box_id: int | None, *, at_m: tuple[float, float, float] | None = None) -> None:
        with self._lock:
            self._require_active("show")
            self.shown = None if box_id is None else (box_id, at_m)

    def heard(self) -> list[Utterance]:
        with self._lock:
            self._require_configured("heard")
            out, self._heard = self._heard, []
            return out

    # --- what the kiosk feeds in -------------------------------------------------------
    def answer(self, task_id: int, outcome: str, *, source: str = "kiosk") -> PersonTask:
        with self._lock:
            self._require_active("answer")
            if outcome not in ANSWERS:
                raise TaskRefused(f"operator: answer {outcome!r} is not one of {ANSWERS}")
            if source not in SOURCES:
                raise TaskRefused(f"operator: answer source {source!r} is not one of {SOURCES}")
            task = self._task
            if task is None or task.task_id != task_id:
                raise TaskRefused(f"operator: task {task_id} is not the open task")
            now = self.clock.now()
            self._answers.append(
                TaskAnswer(task.task_id, task.kind, task.box_id, outcome, now, source)
            )
            self._task = None
            return task

    def hear(self, text: str, *, source: str = "speech") -> None:
        with self._lock:
            self._require_active("hear")
            if source not in HEARD_SOURCES:
                raise ValueError(f"operator: heard source {source!r} is not one of {HEARD_SOURCES}")
            self._heard.append(Utterance(self.clock.now(), text, source))
