"""The replay backend: a HAL fed from a recorded shift.

:func:`load_recording` reads what a replay needs from a log: the camera frames
(colour, depth and the camera's calibration at each capture), what the person
said and what was typed or pressed at the kiosk, the person's and the suction
cup's state after each tick, the tree's configuration, and the decisions the
tree took (tasks, plans, what the robot said and asked, work, faults).

The devices play those back on the replay's clock:

- :class:`ReplayCamera` hands out the frame captured at the current time (the
  newest before it when the replay asks at another time: it has diverged);
- :class:`ReplayOperator` says what the person said, when they said it, and
  reports their recorded state; its commands are noted, not acted on;
- :class:`ReplaySuction` reports the recorded grip (a release takes effect at
  once, as on the real cup);
- the arm is re-simulated with the simulated arm's kinematic model (commands
  in, trajectory out), since its feedback is a function of the commands.

Exact replays need lossless colour (``RecorderConfig(color_format="png")``);
depth is stored in millimetres, as the simulated camera measures it.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.camera import Intrinsics
from core.frames import Frame
from hal.clock import Clock
from hal.errors import NoFrameError, StaleFrameError, VacuumLost
from hal.interfaces import FaultLatch, Operator, RGBDCamera, Suction
from hal.types import OperatorState, PersonTask, RobotAct, SuctionState, TaskAnswer, Utterance
from logbook.errors import LogbookError
from logbook.reader import LogReader
from logbook.wellknown import decode_image

#: Topics whose messages are the tree's decisions.
DECISION_TOPICS = ("/task", "/plan/brg", "/dialogue", "/work", "/faults")


class ReplayError(LogbookError, ValueError):
    """The log lacks what a replay needs."""


def decision(topic: str, p: dict[str, Any]) -> tuple[Any, ...] | None:
    """The comparable part of a decision message (None: not a decision)."""
    t = round(float(p.get("t_s", 0.0)), 2)
    if topic == "/task":
        return (topic, t, p.get("kind"), p.get("target"), p.get("state"), p.get("reason"))
    if topic == "/plan/brg":
        return (
            topic,
            t,
            p.get("kind"),
            p.get("target"),
            tuple(p.get("sequence", ())),
            tuple(p.get("support", ())),
        )
    if topic == "/dialogue" and p.get("kind") in ("said", "asked"):
        return (topic, t, p.get("kind"), p.get("act"), p.get("text"))
    if topic == "/work":
        return (topic, t, p.get("agent"), p.get("box"), p.get("action"), p.get("outcome"))
    if topic == "/faults":
        return (topic, t, p.get("kind"), p.get("state"))
    return None


@dataclass
class Recording:
    """What a replay needs from one recorded shift."""

    frames: list[Frame] = field(default_factory=list)
    operator: dict[float, dict[str, Any]] = field(default_factory=dict)
    suction: dict[float, dict[str, Any]] = field(default_factory=dict)
    heard: list[tuple[float, str]] = field(default_factory=list)
    inputs: list[tuple[float, str, str]] = field(default_factory=list)
    cell_config: dict[str, Any] = field(default_factory=dict)
    decisions: list[tuple[Any, ...]] = field(default_factory=list)
    ticks: int = 0
    tick_period_s: float = 0.1
    complete: bool = True


def _key(t_s: float) -> float:
    return round(t_s, 3)


def load_recording(path: str | Path) -> Recording:
    """Read a recorded shift (complete or truncated) for replay."""
    rec = Recording()
    colour: dict[float, np.ndarray] = {}
    depth: dict[float, np.ndarray] = {}
    info: dict[float, dict[str, Any]] = {}
    reader = LogReader(path)
    tick_times: list[float] = []
    for m in reader:
        p, k = m.payload, _key(m.t_s)
        if m.topic == "/hal/camera/color":
            colour[k] = decode_image(p)
        elif m.topic == "/hal/camera/depth":
            depth[k] = decode_image(p)
        elif m.topic == "/hal/camera/info":
            info[k] = p
        elif m.topic == "/hal/operator":
            rec.operator[k] = p
        elif m.topic == "/hal/suction":
            rec.suction[k] = p
        elif m.topic == "/dialogue" and p.get("kind") == "heard" and p.get("source") == "speech":
            rec.heard.append((float(p["t_s"]), str(p["text"])))
        elif m.topic == "/input":
            rec.inputs.append((float(p["t_s"]), str(p["kind"]), str(p.get("text", ""))))
        elif m.topic == "/cell/config":
            rec.cell_config = dict(p)
        elif m.topic == "/bt/tick":
            rec.ticks += 1
            tick_times.append(m.t_s)
        if m.topic in DECISION_TOPICS:
            d = decision(m.topic, p)
            if d is not None:
                rec.decisions.append(d)
    rec.complete = reader.info.complete
    if not rec.ticks or not rec.cell_config:
        raise ReplayError(
            f"{path}: no /bt/tick or /cell/config messages: not a shift recorded by the tree"
        )
    if len(tick_times) > 1:
        rec.tick_period_s = round(float(np.median(np.diff(sorted(tick_times)))), 6)
    for k, p in sorted(info.items()):
        if k not in colour or k not in depth:
            continue  # the crash took the images of the last capture
        rec.frames.append(
            Frame(
                color=colour[k],
                depth_m=depth[k].astype(np.float32),
                intrinsics=Intrinsics.from_dict(p["intrinsics"]),
                T_shelf_cam=np.asarray(p["T_shelf_cam"], dtype=np.float64),
                t_s=float(p["t_s"]),
                seq=int(p["seq"]),
            )
        )
    rec.heard.sort()
    rec.inputs.sort()
    return rec


def _at(records: dict[float, dict[str, Any]], t_s: float) -> dict[str, Any] | None:
    """The record at ``t_s``, else the newest before it."""
    k = _key(t_s)
    if k in records:
        return records[k]
    before = [t for t in records if t <= k]
    return records[max(before)] if before else None


class ReplayCamera(RGBDCamera):
    """Recorded frames, each at the time it was captured."""

    def __init__(self, frames: Iterable[Frame], clock: Clock) -> None:
        super().__init__()
        self.frames = sorted(frames, key=lambda f: f.t_s)
        self.clock = clock

    def read(self) -> Frame:
        with self._lock:
            self._require_active("read")
            now = self.clock.now()
            before = [f for f in self.frames if f.t_s <= now + 1e-6]
            if not before:
                raise NoFrameError(f"replay camera: no frame recorded before t={now:.2f} s")
            return before[-1]

    def read_latest(self, max_age_s: float) -> Frame:
        frame = self.read()
        age = self.clock.now() - frame.t_s
        if age > max_age_s:
            raise StaleFrameError(f"replay camera: newest frame is {age:.3f} s old")
        return frame


class ReplaySuction(Suction):
    """The recorded grip, tick by tick."""

    def __init__(self, records: dict[float, dict[str, Any]], clock: Clock) -> None:
        super().__init__()
        self.records = records
        self.clock = clock
        self._vacuum = False
        self._released_at: float | None = None
        self._latch = FaultLatch()

    def state(self) -> SuctionState:
        with self._lock:
            self._require_configured("state")
            now = self.clock.now()
            r = _at(self.records, now) or {}
            holding = bool(r.get("holding")) and self._released_at != now
            return SuctionState(
                t_s=now,
                vacuum_on=self._vacuum,
                holding=holding,
                held_box=r.get("held_box"),
                fault=self._latch.name,
            )

    def on(self) -> None:
        with self._lock:
            self._require_active("on")
            self._vacuum = True

    def release(self) -> None:
        with self._lock:
            self._require_active("release")
            self._vacuum, self._released_at = False, self.clock.now()

    def check(self) -> None:
        with self._lock:
            self._require_configured("check")
            r = _at(self.records, self.clock.now()) or {}
            if r.get("fault") and self._latch.error is None:
                self._latch.set(VacuumLost(f"suction (recorded): {r['fault']}"))
            self._latch.check()

    def reset_fault(self) -> None:
        self._latch.clear()


class ReplayOperator(Operator):
    """The person as recorded: what they said, the open task and their answers."""

    def __init__(
        self, records: dict[float, dict[str, Any]], heard: list[tuple[float, str]], clock: Clock
    ) -> None:
        super().__init__()
        self.records = records
        self.clock = clock
        self._heard = list(heard)
        self._ids = itertools.count(1)
        self.commands: list[tuple[float, str, Any]] = []

    def state(self) -> OperatorState:
        with self._lock:
            self._require_configured("state")
            now = self.clock.now()
            r = _at(self.records, now) or {}
            task = r.get("task")
            answers = tuple(
                TaskAnswer(
                    int(a["task_id"]),
                    str(a["kind"]),
                    int(a["box_id"]),
                    str(a["outcome"]),
                    float(a["t_s"]),
                    str(a.get("source", "kiosk")),
                )
                for a in r.get("answers", ())
            )
            open_task = None
            if task:
                open_task = PersonTask(
                    int(task.get("task_id", 0)), task["kind"], int(task["box_id"]), 0.0
                )
            return OperatorState(t_s=now, task=open_task, answers=answers)

    def _note(self, what: str, arg: Any) -> None:
        with self._lock:
            self._require_active(what)
            self.commands.append((self.clock.now(), what, arg))

    def give(
        self, kind: str, box_id: int, *, at_m: tuple[float, float, float] | None = None
    ) -> PersonTask:
        self._note(kind, box_id)
        return PersonTask(next(self._ids), kind, box_id, self.clock.now(), at_m)

    def withdraw(self) -> PersonTask | None:
        self._note("withdraw", None)
        return None

    def tell(self, act: RobotAct) -> None:
        self._note("tell", act)

    def show(self, box_id: int | None, *, at_m: tuple[float, float, float] | None = None) -> None:
        self._note("show", box_id)

    def heard(self) -> list[Utterance]:
        with self._lock:
            self._require_configured("heard")
            now = self.clock.now()
            due = [(t, s) for t, s in self._heard if t <= now + 1e-6]
            self._heard = self._heard[len(due) :]
            return [Utterance(t, s, "speech") for t, s in due]
