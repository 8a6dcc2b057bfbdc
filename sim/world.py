"""The PyBullet shelf world: shelf geometry, boxes as rigid bodies, stepping and settling.

One :class:`ShelfWorld` owns one PyBullet DIRECT client, so the ground-truth world
(behind the simulated HAL) and the twin (the robot's belief) never share state.

Physics defaults follow the paper (lateral friction 0.75, spinning friction 0.01,
gravity 9.81 m/s^2) except box density: the paper's 1 kg/m^3 is lighter than air.
Mass cancels out for gravity-only stability but not once suction, a person's
hand or friction forces act, so boxes default to 150 kg/m^3 (a 0.2 m cube of
1.2 kg, a typical light parcel); see docs/architecture.md.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pybullet
from pybullet_utils.bullet_client import BulletClient

from core.scene import PALETTE_RGB, Box, Scene, SceneError, Shelf
from sim._quiet import quiet_c_output

BOARD_THICKNESS_M = 0.02
PANEL_THICKNESS_M = 0.02

SHELF_RGB = (0.30, 0.33, 0.38)
LABEL_RGB = (0.97, 0.97, 0.97)
#: Width (m) and shade (times the box colour) of the darker rim along a box front's edges.
RIM_M = 0.004
RIM_SHADE = 0.55
WALL_RGB = (0.80, 0.78, 0.72)
FLOOR_RGB = (0.55, 0.55, 0.53)
#: The lowest board stands 10 cm above the floor.
FLOOR_Z_M = -0.10


@dataclass(frozen=True, kw_only=True)
class PhysicsConfig:
    """Physics of a shelf world. Units in the names; validated on construction."""

    gravity_mps2: float = 9.81
    lateral_friction: float = 0.75
    spinning_friction: float = 0.01
    box_density_kgpm3: float = 150.0
    time_step_s: float = 1.0 / 240.0
    solver_iterations: int = 75

    def __post_init__(self) -> None:
        for name in ("gravity_mps2", "box_density_kgpm3", "time_step_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PhysicsConfig.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("lateral_friction", "spinning_friction"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"PhysicsConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if self.solver_iterations < 1:
            raise ValueError("PhysicsConfig.solver_iterations must be >= 1")


@dataclass(frozen=True)
class BodyPose:
    """A body's pose in the shelf frame: position (m) and quaternion (x, y, z, w)."""

    position_m: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]

    @property
    def yaw_deg(self) -> float:
        return math.degrees(_euler(self.quat_xyzw)[2])

    @property
    def tilt_deg(self) -> float:
        """Angle between the body's z axis and the world's z axis."""
        m = np.array(pybullet.getMatrixFromQuaternion(self.quat_xyzw)).reshape(3, 3)
        return math.degrees(math.acos(max(-1.0, min(1.0, float(m[2, 2])))))


def _euler(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    r, p, y = pybullet.getEulerFromQuaternion(q)
    return (float(r), float(p), float(y))


class ShelfWorld:
    """A shelf and its boxes in one PyBullet DIRECT client.

    Thread safety: every method takes the world's lock, so devices on other
    threads (camera, arm, operator) can share one world.
    """

    def __init__(self, shelf: Shelf, physics: PhysicsConfig | None = None) -> None:
        self.shelf = shelf
        self.physics = physics or PhysicsConfig()
        self.lock = threading.RLock()
        with quiet_c_output():
            self.client = BulletClient(connection_mode=pybullet.DIRECT)
        self.client.setGravity(0, 0, -self.physics.gravity_mps2)
        self.client.setTimeStep(self.physics.time_step_s)
        self.client.setPhysicsEngineParameter(
            numSolverIterations=self.physics.solver_iterations, deterministicOverlappingPairs=1
        )
        self.time_s = 0.0
        self._bodies: dict[int, int] = {}  # box id -> body id
        self._boxes: dict[int, Box] = {}
        self.floor_body = -1
        #: Static bodies: boards, side and top panels, the floor, the wall behind.
        self.shelf_bodies: list[int] = self._build_shelf()

    @classmethod
    def from_scene(cls, scene: Scene, physics: PhysicsConfig | None = None) -> ShelfWorld:
        world = cls(scene.shelf, physics)
        for box in scene.boxes:
            world.add_box(box)
        return world

    def close(self) -> None:
        with self.lock:
            if self.client is not None:
                self.client.disconnect()

    def __enter__(self) -> ShelfWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- building -------------------------------------------------------
    def _static_box(
        self,
        half: tuple[float, float, float],
        centre: tuple[float, float, float],
        rgb: tuple[float, float, float] = SHELF_RGB,
    ) -> int:
        c = self.client
        col = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half)
        vis = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=half, rgbaColor=(*rgb, 1))
        body = int(c.createMultiBody(0, col, vis, basePosition=centre))
        c.changeDynamics(
            body,
            -1,
            lateralFriction=self.physics.lateral_friction,
            spinningFriction=self.physics.spinning_friction,
        )
        return body

    def _build_shelf(self) -> list[int]:
        s, t, p = self.shelf, BOARD_THICKNESS_M, PANEL_THICKNESS_M
        bodies = [
            self._static_box(
                (s.width / 2, s.depth / 2, t / 2), (s.width / 2, s.depth / 2, z - t / 2)
            )
            for z in s.boards
        ]
        z0, z1 = -t, s.height + t
        for x in (-p / 2, s.width + p / 2):
            bodies.append(
                self._static_box(
                    (p / 2, s.depth / 2, (z1 - z0) / 2), (x, s.depth / 2, (z0 + z1) / 2)
                )
            )
        bodies.append(
            self._static_box(
                (s.width / 2 + p, s.depth / 2, t / 2), (s.width / 2, s.depth / 2, s.height + t / 2)
            )
        )
        # The floor the shelf stands on: boxes that fall off the shelf land and lie still.
        self.floor_body = self._static_box(
            (1.5, 1.5, t / 2), (s.width / 2, s.depth / 2, FLOOR_Z_M - t / 2), FLOOR_RGB
        )
        bodies.append(self.floor_body)
        # The warehouse wall behind the shelf: only seen by the camera, never touched.
        wall = self.client.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=(1.2, 0.01, 1.3), rgbaColor=(*WALL_RGB, 1)
        )
        bodies.append(
            int(
                self.client.createMultiBody(
                    0, -1, wall, basePosition=(s.width / 2, s.depth + 0.4, 0.8)
                )
            )
        )
        return bodies

    def add_box(self, box: Box) -> int:
        """Add a box as one body (with its rim and label drawn on its front face).

        The rim and label are extra visual shapes of the box's own body: no links,
        no joints, no mass. (As fixed links of 0.1 g they made tall stacks rock for
        seconds and cost every simulated step some 10 %.)
        """
        with self.lock:
            if box.id in self._bodies:
                raise SceneError(f"box {box.id} is already in the world")
            c = self.client
            half = tuple(v / 2 for v in box.size)
            col = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half)
            shapes = [(half, (0.0, 0.0, 0.0), PALETTE_RGB[box.color]), *_face_plates(box)]
            vis = c.createVisualShapeArray(
                shapeTypes=[pybullet.GEOM_BOX] * len(shapes),
                halfExtents=[h for h, _, _ in shapes],
                visualFramePositions=[pos for _, pos, _ in shapes],
            )
            mass = self.physics.box_density_kgpm3 * box.size[0] * box.size[1] * box.size[2]
            quat = pybullet.getQuaternionFromEuler((0, 0, math.radians(box.yaw_deg)))
            body = int(
                c.createMultiBody(
                    mass,
                    col,
                    vis,
                    basePosition=box.position,
                    baseOrientation=quat,
                )
            )
            for k, (_, _, rgb) in enumerate(shapes):
                c.changeVisualShape(body, -1, shapeIndex=k, rgbaColor=(*rgb, 1))
            # Sleeping: a box that has been still for a while costs nothing until
            # something touches it (Bullet's deactivation). wake() undoes it.
            c.changeDynamics(
                body,
                -1,
                lateralFriction=self.physics.lateral_friction,
                spinningFriction=self.physics.spinning_friction,
                activationState=pybullet.ACTIVATION_STATE_ENABLE_SLEEPING,
            )
            self._bodies[box.id] = body
            self._boxes[box.id] = box
            return body

    def remove_box(self, box_id: int) -> None:
        """Delete a box; every other box wakes up (it may have rested on this one)."""
        with self.lock:
            body = self.body_of(box_id)
            self.client.removeBody(body)
            del self._bodies[box_id]
            del self._boxes[box_id]
            self.wake(self.box_ids())

    def pin(self, box_id: int, force_n: float) -> int:
        """Hold a box where it is with a force-limited fixed constraint (a hand, a cup).

        Returns the constraint id; ``client.removeConstraint`` lets go.
        """
        with self.lock:
            pose = self.pose(box_id)
            cid = int(
                self.client.createConstraint(
                    self.body_of(box_id),
                    -1,
                    -1,
                    -1,
                    pybullet.JOINT_FIXED,
                    (0, 0, 0),
                    (0, 0, 0),
                    pose.position_m,
                    childFrameOrientation=pose.quat_xyzw,
                )
            )
            self.client.changeConstraint(cid, maxForce=force_n)
            self.wake([box_id])  # a sleeping body ignores its constraint
            return cid

    def wake(self, box_ids: list[int]) -> None:
        """Wake sleeping boxes (Bullet does not wake a box whose support vanished)."""
        with self.lock:
            for box_id in box_ids:
                self.client.changeDynamics(
                    self.body_of(box_id), -1, activationState=pybullet.ACTIVATION_STATE_WAKE_UP
                )

    # --- queries ----------------------------------------------------------
    def box_ids(self) -> list[int]:
        with self.lock:
            return sorted(self._bodies)

    def body_of(self, box_id: int) -> int:
        try:
            return self._bodies[box_id]
        except KeyError:
            raise KeyError(f"no box {box_id} in the world (ids: {sorted(self._bodies)})") from None

    def box_of_body(self) -> dict[int, int]:
        """Body id -> box id (for reading the segmentation buffer)."""
        with self.lock:
            return {b: i for i, b in self._bodies.items()}

    def box_spec(self, box_id: int) -> Box:
        return self._boxes[box_id]

    def pose(self, box_id: int) -> BodyPose:
        with self.lock:
            pos, quat = self.client.getBasePositionAndOrientation(self.body_of(box_id))
            return BodyPose(tuple(float(v) for v in pos), tuple(float(v) for v in quat))  # type: ignore[arg-type]

    def poses(self) -> dict[int, BodyPose]:
        with self.lock:
            return {i: self.pose(i) for i in sorted(self._bodies)}

    # --- stepping ---------------------------------------------------------
    def step(self, n: int = 1) -> None:
        with self.lock:
            for _ in range(n):
                self.client.stepSimulation()
                self.time_s += self.physics.time_step_s

    def settle(
        self, *, max_s: float = 3.0, speed_tol_mps: float = 2e-3, calm_s: float = 0.25
    ) -> float:
        """Step until, over the last ``calm_s``, every box moved slower than ``speed_tol_mps``.

        Judged on displacement over the window (its average speed), not on the
        instantaneous velocity: resting contacts jitter at a few mm/s while the box
        stays within a tenth of a millimetre, and a creep still shows as displacement.

        Returns:
            The simulated seconds it took (``max_s`` when the stack never calmed).
        """
        with self.lock:
            dt = self.physics.time_step_s
            every = max(1, round(calm_s / dt / 10))
            window: deque[npt.NDArray[np.float64]] = deque(maxlen=10 + 1)
            band_m = speed_tol_mps * calm_s
            steps = 0
            while steps * dt < max_s:
                self.step(every)
                steps += every
                window.append(self._positions())
                if len(window) == window.maxlen:
                    spread = np.ptp(np.stack(window), axis=0)  # per box and axis
                    if float(np.linalg.norm(spread, axis=1).max(initial=0.0)) < band_m:
                        break
            return steps * dt

    def _positions(self) -> npt.NDArray[np.float64]:
        """Every box's position (m), one row per box, in box-id order."""
        return np.array(
            [self.client.getBasePositionAndOrientation(b)[0] for b in self._bodies.values()]
        ).reshape(-1, 3)

    @contextmanager
    def saved(self) -> Iterator[None]:
        """Restore the world's physics state (not added/removed bodies) on exit."""
        with self.lock:
            state = self.client.saveState()
            t = self.time_s
            try:
                yield
            finally:
                self.client.restoreState(stateId=state)
                self.client.removeState(state)
                self.time_s = t

    def to_scene(self, *, decimals: int = 4) -> Scene:
        """The world's boxes as a scene (positions rounded to ``decimals`` places of a metre).

        Raises:
            SceneError: a box is tilted (scene format v1 carries yaw only) or left the shelf.
        """
        with self.lock:
            boxes = []
            for box_id in sorted(self._bodies):
                pose = self.pose(box_id)
                if pose.tilt_deg > 2.0:
                    raise SceneError(
                        f"box {box_id} is tilted by {pose.tilt_deg:.1f} deg; "
                        "scene format v1 only holds upright boxes"
                    )
                spec = self._boxes[box_id]
                boxes.append(
                    Box(
                        id=box_id,
                        size=spec.size,
                        position=tuple(round(v, decimals) for v in pose.position_m),  # type: ignore[arg-type]
                        yaw_deg=_wrap_yaw(pose.yaw_deg),
                        color=spec.color,
                        label=spec.label,
                    )
                )
            return Scene(shelf=self.shelf, boxes=tuple(boxes))


def _wrap_yaw(yaw_deg: float) -> float:
    """Into [-180, 180), rounded to 0.01 degree, with no negative zero."""
    y = round((yaw_deg + 180.0) % 360.0 - 180.0, 2)
    return 0.0 if y == 0.0 else y


Plate = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


def _face_plates(box: Box) -> list[Plate]:
    """Thin visual plates on the front face (-y): (half extents, centre, colour).

    The front face's edges are drawn darker (four strips): a real box's rounded, worn
    edges and the seam between two boxes are visible to a camera; a flat-coloured
    cuboid's are not, and two flush boxes of one colour would look like one. A
    labelled box also gets a white label in the middle.
    """
    w, d, h = box.size
    r = min(RIM_M, w / 6, h / 6)
    y, t = -d / 2 - 0.0003, 0.0001
    red, green, blue = PALETTE_RGB[box.color]
    rim = (red * RIM_SHADE, green * RIM_SHADE, blue * RIM_SHADE)
    plates: list[Plate] = [
        ((w / 2, t, r / 2), (0.0, y, h / 2 - r / 2), rim),
        ((w / 2, t, r / 2), (0.0, y, -h / 2 + r / 2), rim),
        ((r / 2, t, h / 2 - r), (-w / 2 + r / 2, y, 0.0), rim),
        ((r / 2, t, h / 2 - r), (w / 2 - r / 2, y, 0.0), rim),
    ]
    if box.label:
        lw, lh = min(0.12, w * 0.6), min(0.08, h * 0.45)
        plates.append(((lw / 2, 0.0005, lh / 2), (0.0, -d / 2 - 0.0006, 0.0), LABEL_RGB))
    return plates
