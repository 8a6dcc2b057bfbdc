"""The skill mechanism: phases run in order, each started once and then polled.

A :class:`Phase` starts its work in ``begin()`` (a motion command, the vacuum)
and reports in ``poll()``; it never waits. :class:`PhasedSkill` runs a list of
phases, fails on the first phase that fails (or overruns its time limit), and on
``cancel()`` stops the arm at once. The vacuum is left as it is on cancel: a
held box must not be dropped because motion stopped.
"""

from __future__ import annotations

import abc
import enum
from collections.abc import Sequence
from dataclasses import dataclass

from hal.errors import HalError
from hal.interfaces import Arm, Suction


class Status(enum.Enum):
    RUNNING = "running"
    SUCCESS = "success"
    FAILURE = "failure"


@dataclass(frozen=True)
class Progress:
    """Where a skill is: its status, the current phase, and why it failed."""

    status: Status
    phase: str
    reason: str | None = None
    #: What a failure means, for code that reacts to it (a phase's ``cause``): e.g.
    #: ``"no_grip"``, the cup found no face to seal on. None: any other failure.
    cause: str | None = None


@dataclass(frozen=True)
class Effectors:
    """What skills command: the arm, its suction cup, and the time source."""

    arm: Arm
    suction: Suction

    def now(self) -> float:
        return self.arm.state().t_s


class Phase(abc.ABC):
    """One step of a skill. ``poll()`` returns RUNNING, SUCCESS, or FAILURE with a reason."""

    name: str = "phase"
    #: A phase that takes longer than this (s, clock time) fails.
    timeout_s: float = 30.0
    #: What this phase's own failure (not a device error, not a timeout) means.
    cause: str | None = None

    @abc.abstractmethod
    def begin(self, fx: Effectors) -> None: ...

    @abc.abstractmethod
    def poll(self, fx: Effectors) -> tuple[Status, str | None]: ...


class Skill(abc.ABC):
    """Start, poll, cancel. ``poll()`` never blocks."""

    name: str = "skill"

    @abc.abstractmethod
    def start(self) -> None: ...

    @abc.abstractmethod
    def poll(self) -> Progress: ...

    @abc.abstractmethod
    def cancel(self) -> None: ...


class PhasedSkill(Skill):
    """A skill made of phases; the first failure ends it."""

    def __init__(self, name: str, fx: Effectors, phases: Sequence[Phase]) -> None:
        self.name = name
        self.fx = fx
        self.phases = list(phases)
        self._i = -1
        self._t_begin = 0.0
        self._result: Progress | None = None

    def start(self) -> None:
        self._i, self._result = -1, None
        self._next()

    def poll(self) -> Progress:
        if self._result is not None:
            return self._result
        if self._i < 0:
            return self._end(Status.FAILURE, f"{self.name}: polled before start()")
        phase = self.phases[self._i]
        cause = phase.cause
        try:
            self.fx.arm.check()
            self.fx.suction.check()
            status, reason = phase.poll(self.fx)
            if status is Status.RUNNING and self.fx.now() - self._t_begin > phase.timeout_s:
                status, reason = Status.FAILURE, f"took longer than {phase.timeout_s:.0f} s"
                cause = None
        except HalError as e:
            status, reason, cause = Status.FAILURE, f"{type(e).__name__}: {e}", None
        if status is Status.FAILURE:
            self.fx.arm.stop()
            return self._end(Status.FAILURE, f"{self.name}: {phase.name}: {reason}", cause)
        if status is Status.SUCCESS:
            return self._next()
        return Progress(Status.RUNNING, phase.name)

    def cancel(self) -> None:
        self.fx.arm.stop()
        if self._result is None:
            self._result = Progress(Status.FAILURE, self._phase_name(), f"{self.name}: cancelled")

    def _phase_name(self) -> str:
        return self.phases[self._i].name if 0 <= self._i < len(self.phases) else "done"

    def _end(self, status: Status, reason: str | None, cause: str | None = None) -> Progress:
        self._result = Progress(status, self._phase_name(), reason, cause)
        return self._result

    def _next(self) -> Progress:
        """Begin the next phase and poll it once (a vacuum switch is done at once)."""
        self._i += 1
        if self._i >= len(self.phases):
            return self._end(Status.SUCCESS, None)
        phase = self.phases[self._i]
        try:
            self._t_begin = self.fx.now()
            phase.begin(self.fx)
        except HalError as e:
            self.fx.arm.stop()
            return self._end(Status.FAILURE, f"{self.name}: {phase.name}: {type(e).__name__}: {e}")
        return self.poll()
