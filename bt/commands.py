"""The arm as the tree commands it: every command also goes to the log (/hal/arm/command).

:class:`LoggedArm` wraps the rig's arm for the skills and the safety behaviours;
reads pass straight through. The wrapper is not a device of its own: the rig
owns the arm's lifecycle.

A motion command that fails with a device error (a timeout, a lost link, an error
reply) leaves the arm's motion unknown: it may have started. So the wrapper stops
the arm and latches the ``arm_fault`` hazard, and nothing moves again until a person
resumes. An unreachable pose is a refusal (nothing moved), not a fault.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from bt.services import Hazards, Outbox
from core.frames import Pose
from hal.clock import Clock
from hal.errors import DeviceError, UnreachableError
from hal.interfaces import Arm
from hal.kinematics import ArmSpec
from hal.lifecycle import State
from hal.types import ArmState


class LoggedArm(Arm):
    """Delegates to ``arm``; logs each command with its outcome; a motion command's
    device error stops the arm and latches ``arm_fault`` in ``hazards``."""

    def __init__(self, arm: Arm, outbox: Outbox, clock: Clock, hazards: Hazards) -> None:
        super().__init__()
        self._arm = arm
        self._outbox = outbox
        self._clock = clock
        self._hazards = hazards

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
        return self._motion(
            "move_linear",
            lambda: self._arm.move_linear(target, speed_mps=speed_mps),
            target_m=list(target.position_m),
            speed=speed_mps,
        )

    def move_joint(self, q_rad: tuple[float, ...], *, speed_frac: float = 1.0) -> int:
        return self._motion(
            "move_joint",
            lambda: self._arm.move_joint(q_rad, speed_frac=speed_frac),
            q_rad=list(q_rad),
            speed=speed_frac,
        )

    def _motion(self, kind: str, command: Callable[[], int], **fields: Any) -> int:
        try:
            motion_id = command()
        except UnreachableError as e:  # refused before anything moved
            self._log(kind, error=f"{type(e).__name__}: {e}", **fields)
            raise
        except DeviceError as e:
            why = f"{type(e).__name__}: {e}"
            self._arm.stop()  # the motion may have started: stop it, hold for a person
            self._hazards.raise_("arm_fault", f"{kind} failed ({why}); its motion is unknown",
                                 self._clock.now())  # fmt: skip
            self._log(kind, error=why, **fields)
            raise
        self._log(kind, **fields)
        return motion_id

    def stop(self) -> None:
        self._arm.stop()  # first: a stop is never delayed by its log entry
        self._log("stop")

    def check(self) -> None:
        self._arm.check()

    def reset_fault(self) -> None:
        self._arm.reset_fault()
