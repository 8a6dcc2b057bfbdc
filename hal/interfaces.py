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
from hal.lifecycle import Device
from hal.types import ArmState, OperatorState, SuctionState, Utterance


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
    """The person beside the robot, as the system can address them."""

    name = "operator"

    @abc.abstractmethod
    def state(self) -> OperatorState: ...

    @abc.abstractmethod
    def extract(self, box_id: int, *, at_m: tuple[float, float, float] | None = None) -> None:
        """Ask the person to take a box off the shelf.

        ``box_id`` is the system's id (what the kiosk shows); ``at_m`` the centre of
        the box's front face as perceived, so the person can find the box meant.
        """

    @abc.abstractmethod
    def hold(self, box_id: int, *, at_m: tuple[float, float, float] | None = None) -> None:
        """Ask the person to hold a box in place (``at_m`` as for :meth:`extract`)."""

    @abc.abstractmethod
    def release_hold(self) -> None:
        """Ask the person to let go of the box they hold."""

    @abc.abstractmethod
    def point_at(self, box_id: int | None) -> None:
        """Point at a box (None: lower the arm)."""

    @abc.abstractmethod
    def say(self, text: str) -> None:
        """The person says a sentence."""

    @abc.abstractmethod
    def tell(self, text: str) -> None:
        """The robot says a sentence to the person (speech and the kiosk)."""

    @abc.abstractmethod
    def show(self, box_id: int | None, *, at_m: tuple[float, float, float] | None = None) -> None:
        """Highlight a box for the person (the kiosk's overlay); None clears it."""

    @abc.abstractmethod
    def heard(self) -> list[Utterance]:
        """Sentences said since the last call (drained)."""
