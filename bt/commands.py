"""The arm as the tree commands it: every command also goes to the log (/hal/arm/command).

:class:`LoggedArm` wraps the rig's arm for the skills and the safety behaviours;
reads pass straight through. The wrapper is not a device of its own: the rig
owns the arm's lifecycle.
"""

from __future__ import annotations

from typing import Any

from bt.services import Outbox
from core.frames import Pose
from hal.clock import Clock
from hal.interfaces import Arm
from hal.kinematics import ArmSpec
from hal.lifecycle import State
from hal.types import ArmState


class LoggedArm(Arm):
    """Delegates to ``arm``; puts each command in the outbox first."""

    def __init__(self, arm: Arm, outbox: Outbox, clock: Clock) -> None:
        super().__init__()
        self._arm = arm
        self._outbox = outbox
        self._clock = clock

    @property
    def lifecycle(self) -> State:
        return self._arm.lifecycle

    def _log(self, kind: str, **fields: Any) -> None:
        payload = {
            "t_s": self._clock.now(),
            "kind": kind,
            "target_m": None,
            "q_rad": None,
            "speed": None,
        }
        payload.update(fields)
        self._outbox.put("/hal/arm/command", payload)

    def state(self) -> ArmState:
        return self._arm.state()

    def spec(self) -> ArmSpec:
        return self._arm.spec()

    def move_linear(self, target: Pose, *, speed_mps: float | None = None) -> int:
        self._log("move_linear", target_m=list(target.position_m), speed=speed_mps)
        return self._arm.move_linear(target, speed_mps=speed_mps)

    def move_joint(self, q_rad: tuple[float, ...], *, speed_frac: float = 1.0) -> int:
        self._log("move_joint", q_rad=list(q_rad), speed=speed_frac)
        return self._arm.move_joint(q_rad, speed_frac=speed_frac)

    def stop(self) -> None:
        self._arm.stop()  # first: a stop is never delayed by its log entry
        self._log("stop")

    def check(self) -> None:
        self._arm.check()

    def reset_fault(self) -> None:
        self._arm.reset_fault()
