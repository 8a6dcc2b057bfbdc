"""The phases skills are made of: straight and joint moves, a guarded approach, the vacuum.

Every phase starts its work in ``begin()`` and reports in ``poll()``; a move is
done when the arm reports its motion finished *and* the TCP is where it was
sent (the arm's feedback, not the command, is what is checked).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from core.frames import Pose
from hal.kinematics import TOOL_INTO_SHELF
from skills.base import Effectors, Phase, Status

Position = tuple[float, float, float]
#: A move arrives when the TCP is within this of its target (m).
ARRIVED_M = 0.005


class MoveLinear(Phase):
    """A straight TCP move, tool into the shelf, to a point computed when the phase begins."""

    def __init__(
        self, name: str, target: Callable[[Effectors], Position], speed_mps: float | None = None
    ) -> None:
        self.name = name
        self.target = target
        self.speed_mps = speed_mps
        self._id = -1
        self._goal: Position = (0.0, 0.0, 0.0)

    def begin(self, fx: Effectors) -> None:
        self._goal = self.target(fx)
        self._id = fx.arm.move_linear(Pose(self._goal, TOOL_INTO_SHELF), speed_mps=self.speed_mps)

    def poll(self, fx: Effectors) -> tuple[Status, str | None]:
        st = fx.arm.state()
        if st.moving or st.motion_id != self._id:
            return Status.RUNNING, None
        off = float(np.linalg.norm(np.subtract(st.tcp.position_m, self._goal)))
        if off > ARRIVED_M:
            return Status.FAILURE, f"stopped {off * 1000:.0f} mm short of its target"
        return Status.SUCCESS, None


class MoveJoint(Phase):
    """A joint move to fixed angles (home)."""

    def __init__(self, name: str, q_rad: tuple[float, ...], speed_frac: float = 1.0) -> None:
        self.name = name
        self.q_rad = q_rad
        self.speed_frac = speed_frac
        self._id = -1

    def begin(self, fx: Effectors) -> None:
        self._id = fx.arm.move_joint(self.q_rad, speed_frac=self.speed_frac)

    def poll(self, fx: Effectors) -> tuple[Status, str | None]:
        st = fx.arm.state()
        if st.moving or st.motion_id != self._id:
            return Status.RUNNING, None
        err = float(np.max(np.abs(np.subtract(st.q_rad, self.q_rad))))
        if err > 0.01:
            return Status.FAILURE, f"stopped {np.degrees(err):.1f} deg short of its target"
        return Status.SUCCESS, None


class GuardedApproach(Phase):
    """Move toward a face with the vacuum on until the cup grips; stop there.

    Fails with cause ``"no_grip"`` when the motion ends without a seal."""

    cause = "no_grip"

    def __init__(self, name: str, box_id: int, target: Position, speed_mps: float) -> None:
        self.name = name
        self.box_id = box_id
        self.goal = target
        self.speed_mps = speed_mps
        self._id = -1

    def begin(self, fx: Effectors) -> None:
        self._id = fx.arm.move_linear(Pose(self.goal, TOOL_INTO_SHELF), speed_mps=self.speed_mps)

    def poll(self, fx: Effectors) -> tuple[Status, str | None]:
        if fx.suction.state().holding:
            fx.arm.stop()
            return Status.SUCCESS, None
        st = fx.arm.state()
        if st.moving or st.motion_id != self._id:
            return Status.RUNNING, None
        return Status.FAILURE, f"no vacuum at the face of box {self.box_id}"


class VacuumOn(Phase):
    name = "vacuum on"

    def begin(self, fx: Effectors) -> None:
        fx.suction.on()

    def poll(self, fx: Effectors) -> tuple[Status, str | None]:
        return Status.SUCCESS, None


class Release(Phase):
    """Vacuum off; done when the cup reports it holds nothing."""

    name = "release"

    def begin(self, fx: Effectors) -> None:
        fx.suction.release()

    def poll(self, fx: Effectors) -> tuple[Status, str | None]:
        st = fx.suction.state()
        if st.holding:
            return Status.RUNNING, None
        return Status.SUCCESS, None


class ExpectHolding(Phase):
    """A check: the cup still holds the box (vacuum sensed)."""

    def __init__(self, name: str, box_id: int) -> None:
        self.name = name
        self.box_id = box_id

    def begin(self, fx: Effectors) -> None:
        pass

    def poll(self, fx: Effectors) -> tuple[Status, str | None]:
        if fx.suction.state().holding:
            return Status.SUCCESS, None
        return Status.FAILURE, f"lost box {self.box_id} (no vacuum)"
