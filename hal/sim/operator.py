"""The simulated person beside the robot: extracts and holds boxes, points, speaks.

Tasks take time on the clock (``extract_s``, ``hold_s``); an extraction removes
the box from the world when it is done, a hold pins the box with a limited force
(a hand, not a weld) until released. Pointing puts an arm in the camera's view:
a straight arm from the shoulder toward the box's front face, stopping short of
it. What the person says is queued for the system to hear.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pybullet

from hal.errors import ConfigError, TaskRefused
from hal.faults import FaultConfig
from hal.interfaces import Operator
from hal.sim.runtime import SimRuntime
from hal.types import OperatorState, OperatorTask, Utterance

SKIN_RGBA = (0.87, 0.67, 0.53, 1.0)
SLEEVE_RGBA = (0.20, 0.35, 0.55, 1.0)


@dataclass(frozen=True, kw_only=True)
class SimOperatorConfig:
    """Time model and body of the simulated person (seconds, metres, newtons)."""

    extract_s: float = 4.0
    hold_s: float = 2.0
    hold_force_n: float = 150.0
    shoulder_height_m: float = 1.40
    stand_y_m: float = -0.60
    arm_length_m: float = 0.65
    faults: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        for name in ("extract_s", "hold_s", "hold_force_n", "arm_length_m"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.stand_y_m >= 0:
            raise ConfigError("stand_y_m must be < 0 (in front of the shelf)")


class SimOperator(Operator):
    """The person, on the simulated cell."""

    def __init__(self, config: SimOperatorConfig, runtime: SimRuntime) -> None:
        super().__init__(config.faults)
        self.config = config
        self.runtime = runtime
        self._task: OperatorTask | None = None
        self._done: list[OperatorTask] = []
        self._holding: int | None = None
        self._hold_constraint: int | None = None
        self._pointing: int | None = None
        self._arm_bodies: list[int] = []
        self._heard: list[Utterance] = []

    def _on_configure(self) -> None:
        self.runtime.add_hook(self._on_step)

    def _on_cleanup(self) -> None:
        self.runtime.remove_hook(self._on_step)

    def _on_shutdown(self) -> None:
        with self.runtime.lock:
            self._let_go()
            self._lower_arm()

    # --- API -------------------------------------------------------------------
    def state(self) -> OperatorState:
        with self._lock:
            self._require_configured("state")
            self.runtime.sync()
            return OperatorState(
                t_s=self.runtime.clock.now(),
                task=self._task,
                holding=self._holding,
                pointing_at=self._pointing,
                done=tuple(self._done),
            )

    def extract(self, box_id: int) -> None:
        self._start("extract", box_id, self.config.extract_s)

    def hold(self, box_id: int) -> None:
        self._start("hold", box_id, self.config.hold_s)

    def release_hold(self) -> None:
        with self._lock:
            self._require_active("release_hold")
            self.runtime.sync()
            with self.runtime.lock:
                self._let_go()

    def point_at(self, box_id: int | None) -> None:
        with self._lock:
            self._require_active("point_at")
            self.runtime.sync()
            with self.runtime.lock:
                self._lower_arm()
                if box_id is not None:
                    self._raise_arm(box_id)

    def say(self, text: str) -> None:
        with self._lock:
            self._require_active("say")
            self._heard.append(Utterance(self.runtime.clock.now(), text))

    def heard(self) -> list[Utterance]:
        with self._lock:
            self._require_configured("heard")
            out, self._heard = self._heard, []
            return out

    # --- internals ---------------------------------------------------------------
    def _start(self, kind: str, box_id: int, duration_s: float) -> None:
        with self._lock:
            self._require_active(kind)
            self.runtime.sync()
            if self._task is not None:
                raise TaskRefused(
                    f"operator: busy with {self._task.kind} of box {self._task.box_id}"
                )
            if box_id not in self.runtime.world.box_ids():
                raise TaskRefused(f"operator: there is no box {box_id} on the shelf")
            if kind == "hold" and self._holding is not None:
                raise TaskRefused(f"operator: already holding box {self._holding}")
            now = self.runtime.clock.now()
            self._task = OperatorTask(kind, box_id, now, now + duration_s)

    def _on_step(self, t: float) -> None:
        task = self._task
        if task is None or t < task.done_s:
            return
        world = self.runtime.world
        if task.box_id in world.box_ids():
            if task.kind == "extract":
                if self._holding == task.box_id:
                    self._let_go()
                world.remove_box(task.box_id)
            else:
                self._pin(task.box_id)
        self._done.append(task)
        self._task = None

    def _pin(self, box_id: int) -> None:
        self._hold_constraint = self.runtime.world.pin(box_id, self.config.hold_force_n)
        self._holding = box_id

    def _let_go(self) -> None:
        if self._hold_constraint is not None:
            self.runtime.world.client.removeConstraint(self._hold_constraint)
        self._hold_constraint, self._holding = None, None

    def _raise_arm(self, box_id: int) -> None:
        world = self.runtime.world
        box = world.box_spec(box_id)
        pos = np.asarray(world.pose(box_id).position_m)
        face = pos - np.array([0.0, box.size[1] / 2, 0.0])
        side = -0.35 if pos[0] < world.shelf.width / 2 else 0.35
        shoulder = np.array([pos[0] + side, self.config.stand_y_m, self.config.shoulder_height_m])
        direction = face - shoulder
        dist = float(np.linalg.norm(direction))
        direction /= dist
        length = min(self.config.arm_length_m, dist - 0.12)
        sleeve = 0.6 * length
        self._arm_bodies = [
            self._capsule(shoulder, direction, sleeve, 0.045, SLEEVE_RGBA),
            self._capsule(
                shoulder + direction * sleeve, direction, length - sleeve, 0.035, SKIN_RGBA
            ),
        ]
        self.runtime.overlay_bodies.update(self._arm_bodies)
        self._pointing = box_id

    def _capsule(
        self,
        start: np.ndarray,
        direction: np.ndarray,
        length: float,
        radius: float,
        rgba: tuple[float, ...],
    ) -> int:
        c = self.runtime.world.client
        vis = c.createVisualShape(
            pybullet.GEOM_CAPSULE, radius=radius, length=length, rgbaColor=rgba
        )
        # Capsules lie along their local z: rotate z onto the pointing direction.
        z = np.array([0.0, 0.0, 1.0])
        axis = np.cross(z, direction)
        angle = math.acos(float(np.clip(np.dot(z, direction), -1, 1)))
        n = float(np.linalg.norm(axis))
        quat = (
            (0.0, 0.0, 0.0, 1.0)
            if n < 1e-9
            else pybullet.getQuaternionFromAxisAngle(axis / n, angle)
        )
        centre = start + direction * length / 2
        return int(
            c.createMultiBody(0, -1, vis, basePosition=centre.tolist(), baseOrientation=quat)
        )

    def _lower_arm(self) -> None:
        for body in self._arm_bodies:
            self.runtime.world.client.removeBody(body)
            self.runtime.overlay_bodies.discard(body)
        self._arm_bodies, self._pointing = [], None
