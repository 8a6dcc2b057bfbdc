"""Device interfaces: what every backend (simulated or real) of each device offers.

A device state read (``state()``, ``read_latest()``) never moves anything; a
command needs the device ACTIVE. ``stop()`` on the arm works in any configured
state and never raises for lifecycle reasons. Every device latches faults:
``check()`` raises the latched fault as its typed error, ``reset_fault()`` (a
person's decision) clears it.
"""

from __future__ import annotations

import abc

from core.frames import Frame, Pose
from hal.kinematics import ArmSpec
from hal.lifecycle import Device
from hal.types import (
    ArmState,
    OperatorState,
    PersonTask,
    RobotAct,
    SuctionState,
    Utterance,
)


class FaultLatch:
    """A latched device fault: the typed error to raise until reset."""

    def __init__(self) -> None:
        self.error: Exception | None = None

    def set(self, error: Exception) -> None:
        if self.error is None:
            self.error = error

    def check(self) -> None:
        if self.error is not None:
            raise self.error

    @property
    def name(self) -> str | None:
        return None if self.error is None else type(self.error).__name__

    def clear(self) -> None:
        self.error = None


class Arm(Device, abc.ABC):
    """A 6-axis arm with TCP pose moves, speed limits and stop()."""

    name = "arm"

    @abc.abstractmethod
    def state(self) -> ArmState:
        """The arm's timestamped state (configured)."""

    @abc.abstractmethod
    def spec(self) -> ArmSpec:
        """Where the arm stands, its speed limits and home (for planning; any state)."""

    @abc.abstractmethod
    def move_linear(self, target: Pose, *, speed_mps: float | None = None) -> int:
        """Start a straight-line TCP move; returns its motion id (active)."""

    @abc.abstractmethod
    def move_joint(self, q_rad: tuple[float, ...], *, speed_frac: float = 1.0) -> int:
        """Start a joint move to ``q_rad``; returns its motion id (active)."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Stop at once. Works in any configured state; never raises for state."""

    @abc.abstractmethod
    def check(self) -> None:
        """Raise the latched fault (ProtectiveStop, CommsLost...), if any."""

    @abc.abstractmethod
    def reset_fault(self) -> None:
        """A person clears a latched fault."""


class Suction(Device, abc.ABC):
    """A vacuum suction cup at the arm's TCP."""

    name = "suction"

    @abc.abstractmethod
    def state(self) -> SuctionState:
        """Vacuum and holding flags (configured)."""

    @abc.abstractmethod
    def on(self) -> None:
        """Turn the vacuum on; grips a box when the cup touches one of its faces."""

    @abc.abstractmethod
    def release(self) -> None:
        """Turn the vacuum off and let go."""

    @abc.abstractmethod
    def check(self) -> None:
        """Raise the latched fault (VacuumLost...), if any."""

    @abc.abstractmethod
    def reset_fault(self) -> None:
        """Clear a latched fault."""


class RGBDCamera(Device, abc.ABC):
    """An RGB-D camera giving aligned colour + depth frames."""

    name = "camera"

    @abc.abstractmethod
    def read(self) -> Frame:
        """Capture and return a new frame (active)."""

    @abc.abstractmethod
    def read_latest(self, max_age_s: float) -> Frame:
        """The newest frame; StaleFrameError when it is older than ``max_age_s``."""


class Operator(Device, abc.ABC):
    """The person beside the robot, as a station can address and observe them.

    Everything here is what a real station (kiosk, microphone, speaker) can do or
    see: give the person a task and learn how it ended (Done / Can't at the kiosk, or
    said), hear what they said or typed, tell them something (a structured robot act:
    spoken and shown), highlight a box. What the person did to the shelf is for the
    camera to see. One task is open at a time.
    """

    name = "operator"

    @abc.abstractmethod
    def state(self) -> OperatorState:
        """The open task, every answer so far, and what was told (configured)."""

    @abc.abstractmethod
    def give(
        self, kind: str, box_id: int, *, at_m: tuple[float, float, float] | None = None
    ) -> PersonTask:
        """Give the person a task (``extract`` or ``hold`` box ``box_id``) (active).

        Raises:
            TaskRefused: a task is still open, or the station cannot give this one.
        """

    @abc.abstractmethod
    def withdraw(self) -> PersonTask | None:
        """Take back the open task (a stop): it ends without an answer (active)."""

    @abc.abstractmethod
    def tell(self, act: RobotAct) -> None:
        """Say something to the person (speech and the kiosk) (active)."""

    @abc.abstractmethod
    def show(self, box_id: int | None, *, at_m: tuple[float, float, float] | None = None) -> None:
        """Highlight a box for the person (the kiosk's overlay); None clears it."""

    @abc.abstractmethod
    def heard(self) -> list[Utterance]:
        """What the person said or typed since the last call (drained)."""


class OperatorPanel(abc.ABC):
    """The station's side of the person: what the kiosk's buttons and microphone feed in.

    Implemented by the real station's person and by the simulated person in manual
    mode (a person at the kiosk of the simulated cell). Thread-safe.
    """

    @abc.abstractmethod
    def answer(self, task_id: int, outcome: str, *, source: str = "kiosk") -> PersonTask:
        """The person ended task ``task_id``: ``done`` or ``cant``.

        Raises:
            TaskRefused: ``task_id`` is not the open task (it was answered or withdrawn).
        """

    @abc.abstractmethod
    def hear(self, text: str, *, source: str = "speech") -> None:
        """The person said (``speech``) or typed (``text``) this."""
