"""Simulated suction cup: grips a box only when the cup touches a face and vacuum is on.

The grip is a PyBullet fixed constraint between the box and the arm's TCP with a
limited force (the cup's holding force), so a stuck or heavy box tears free and
friction can drag neighbours. Faults: ``vacuum_loss_after_s`` drops the box
after holding it that long; a box torn more than ``tear_off_m`` from the cup is
lost too. Both latch VacuumLost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pybullet

from hal.errors import ConfigError, VacuumLost
from hal.faults import FaultConfig
from hal.interfaces import Arm, FaultLatch, Suction
from hal.kinematics import Vec, matrix_to_quat, quat_to_matrix
from hal.sim.arm import SimArm
from hal.sim.runtime import SimRuntime
from hal.types import SuctionState


@dataclass(frozen=True, kw_only=True)
class SimSuctionConfig:
    """Simulated cup. Distances in metres, force in newtons."""

    cup_radius_m: float = 0.025
    contact_tol_m: float = 0.01
    max_tilt_deg: float = 20.0
    grip_force_n: float = 300.0
    tear_off_m: float = 0.03
    #: Injected: the vacuum is lost this long after a grip ...
    vacuum_loss_after_s: float | None = None
    #: ... of the N-th grip only (1 = the first; None: every grip).
    vacuum_loss_on_grip: int | None = None
    #: Injected: the N-th time the vacuum is switched on (1 = the first), the cup builds
    #: no seal and grips nothing until it is released (a torn cup, a porous box).
    no_seal_on: int | None = None
    #: Injected: boxes (ground-truth ids) the cup never seals on (porous, wet, torn).
    porous_boxes: tuple[int, ...] = ()
    faults: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        for name in ("cup_radius_m", "contact_tol_m", "grip_force_n", "tear_off_m"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)!r}")
        v = self.vacuum_loss_after_s
        if v is not None and v < 0:
            raise ConfigError("vacuum_loss_after_s must be >= 0")
        for name in ("vacuum_loss_on_grip", "no_seal_on"):
            g = getattr(self, name)
            if g is not None and g < 1:
                raise ConfigError(f"{name} must be >= 1 (or unset), got {g}")


class SimSuction(Suction):
    """A suction cup at a :class:`SimArm`'s TCP."""

    needs = ("runtime", "arm")
    simulated = True

    def __init__(self, config: SimSuctionConfig, runtime: SimRuntime, arm: Arm) -> None:
        if not isinstance(arm, SimArm):
            raise ConfigError(
                f"the simulated suction cup needs the simulated arm, not {type(arm).__name__}"
            )
        super().__init__(config.faults)
        self.config = config
        self.runtime = runtime
        self.arm = arm
        self._vacuum = False
        self._held: int | None = None
        self._constraint: int | None = None
        self._grip_t: float | None = None
        self._grips = 0  # grips built so far (the current one included)
        self._switched_on = 0  # times the vacuum was switched on
        self._no_seal = False  # this time on, the cup seals on nothing (injected)
        self._grip_local: Vec = np.zeros(3)
        self._latch = FaultLatch()

    def _on_configure(self) -> None:
        self.runtime.add_hook(self._on_step)

    def _on_cleanup(self) -> None:
        self.runtime.remove_hook(self._on_step)

    def _on_shutdown(self) -> None:
        with self.runtime.lock:
            self._drop()
            self._vacuum = False

    # --- API -----------------------------------------------------------------
    def state(self) -> SuctionState:
        with self._lock:
            self._require_configured("state")
            self.runtime.sync()
            return SuctionState(
                t_s=self.runtime.clock.now(),
                vacuum_on=self._vacuum,
                holding=self._held is not None,
                held_box=self._held,
                fault=self._latch.name,
            )

    def on(self) -> None:
        with self._lock:
            self._require_active("on")
            self.runtime.sync()
            self._latch.check()
            with self.runtime.lock:
                if not self._vacuum:
                    self._switched_on += 1
                    self._no_seal = self._switched_on == self.config.no_seal_on
                self._vacuum = True
                self._try_grip(self.runtime.time_s)

    def release(self) -> None:
        with self._lock:
            self._require_active("release")
            self.runtime.sync()
            with self.runtime.lock:
                self._vacuum = False
                self._drop()

    def check(self) -> None:
        with self._lock:
            self._require_configured("check")
            self.runtime.sync()
            self._latch.check()

    def reset_fault(self) -> None:
        with self._lock:
            self._latch.clear()

    # --- physics ------------------------------------------------------------------
    def _on_step(self, t: float) -> None:
        if not self._vacuum or self._latch.error is not None:  # a lost vacuum grips nothing
            return
        if self._held is None:
            self._try_grip(t)
            return
        world = self.runtime.world
        if self._held not in world.box_ids():  # someone took it off the cup
            self._drop()
            return
        T = self.arm.tcp_at(t)
        assert self._constraint is not None
        world.wake([self._held])  # a sleeping body ignores the constraint pulling it
        world.client.changeConstraint(
            self._constraint,
            jointChildPivot=T[:3, 3].tolist(),
            jointChildFrameOrientation=matrix_to_quat(T[:3, :3]),
            maxForce=self.config.grip_force_n,
        )
        lost = self.config.vacuum_loss_after_s
        this_grip = self.config.vacuum_loss_on_grip in (None, self._grips)
        if lost is not None and this_grip and self._grip_t is not None and t - self._grip_t >= lost:
            self._lose(
                f"suction: vacuum lost after holding box {self._held} for {lost:.1f} s (injected)"
            )
        elif self._torn_off(T):
            self._lose(f"suction: box {self._held} tore off the cup")

    def _torn_off(self, T: Vec) -> bool:
        world = self.runtime.world
        assert self._held is not None
        pose = world.pose(self._held)
        Rb = quat_to_matrix(pose.quat_xyzw)
        grip_world = np.asarray(pose.position_m) + Rb @ self._grip_local
        return float(np.linalg.norm(grip_world - T[:3, 3])) > self.config.tear_off_m

    def _lose(self, why: str) -> None:
        if self._held is not None:
            # Dropped, not delivered: if it falls off the shelf now, it fell.
            self.runtime.gripped.discard(self._held)
        self._drop()
        self._latch.set(VacuumLost(why))

    def _drop(self) -> None:
        if self._constraint is not None:
            self.runtime.world.client.removeConstraint(self._constraint)
        if self._held is not None:
            self.runtime.on_cup.discard(self._held)
        self._constraint, self._held, self._grip_t = None, None, None

    def _try_grip(self, t: float) -> None:
        if self._no_seal:
            return
        T = self.arm.tcp_at(t)
        found = self._face_under_cup(T)
        if found is None:
            return
        box_id, p_local = found
        if box_id in self.config.porous_boxes:
            return
        world = self.runtime.world
        pose = world.pose(box_id)
        Rb = quat_to_matrix(pose.quat_xyzw)
        R_rel = Rb.T @ T[:3, :3]
        self._grip_local = p_local
        self._constraint = int(
            world.client.createConstraint(
                world.body_of(box_id),
                -1,
                -1,
                -1,
                pybullet.JOINT_FIXED,
                (0, 0, 0),
                parentFramePosition=p_local.tolist(),
                childFramePosition=T[:3, 3].tolist(),
                parentFrameOrientation=matrix_to_quat(R_rel),
                childFrameOrientation=matrix_to_quat(T[:3, :3]),
            )
        )
        world.client.changeConstraint(self._constraint, maxForce=self.config.grip_force_n)
        self._held, self._grip_t = box_id, t
        self._grips += 1
        self.runtime.gripped.add(box_id)
        self.runtime.on_cup.add(box_id)

    def _face_under_cup(self, T: Vec) -> tuple[int, Vec] | None:
        """The box whose face the cup touches, and the cup point in the box's frame."""
        world = self.runtime.world
        p, axis = T[:3, 3], T[:3, 2]
        cos_max = math.cos(math.radians(self.config.max_tilt_deg))
        for box_id in world.box_ids():
            pose = world.pose(box_id)
            Rb = quat_to_matrix(pose.quat_xyzw)
            half = np.asarray(world.box_spec(box_id).size) / 2
            p_local = Rb.T @ (p - np.asarray(pose.position_m))
            a_local = Rb.T @ axis
            for k in range(3):
                for sign in (-1.0, 1.0):
                    # Outward normal sign*e_k; the cup must face it (axis against the normal).
                    if -sign * a_local[k] < cos_max:
                        continue
                    gap = sign * p_local[k] - half[k]
                    if not -0.005 <= gap <= self.config.contact_tol_m:
                        continue
                    others = [j for j in range(3) if j != k]
                    r = self.config.cup_radius_m
                    if all(abs(p_local[j]) <= half[j] - r for j in others):
                        face_point = p_local.copy()
                        face_point[k] = sign * half[k]
                        return box_id, face_point
        return None
