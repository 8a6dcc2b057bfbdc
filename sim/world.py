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
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from sim._quiet import quiet_c_output
from sim.scene import PALETTE_RGB, Box, Scene, SceneError, Shelf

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
    solver_iterations: int = 100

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
        bodies.append(
            self._static_box(
                (1.5, 1.5, t / 2), (s.width / 2, s.depth / 2, FLOOR_Z_M - t / 2), FLOOR_RGB
            )
        )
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
        """Add a box as a dynamic body (with a visual label on its front face if any)."""
        with self.lock:
            if box.id in self._bodies:
                raise SceneError(f"box {box.id} is already in the world")
            c = self.client
            half = tuple(v / 2 for v in box.size)
            col = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half)
            vis = c.createVisualShape(
                pybullet.GEOM_BOX, halfExtents=half, rgbaColor=(*PALETTE_RGB[box.color], 1)
            )
            mass = self.physics.box_density_kgpm3 * box.size[0] * box.size[1] * box.size[2]
            quat = pybullet.getQuaternionFromEuler((0, 0, math.radians(box.yaw_deg)))
            links = [self._rim_link(box)] + ([self._label_link(box)] if box.label else [])
            link_args = _visual_links(links)
            body = int(
                c.createMultiBody(
                    mass, col, vis, basePosition=box.position, baseOrientation=quat, **link_args
                )
            )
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

    def _rim_link(self, box: Box) -> tuple[int, tuple[float, float, float]]:
        # The front face's edges, drawn darker: a real box's rounded, worn edges and
        # the seam between two boxes are visible to a camera; a flat-coloured cuboid's
        # are not, and two flush boxes of one colour would look like one.
        w, d, h = box.size
        r = min(RIM_M, w / 6, h / 6)
        y = -d / 2 - 0.0003
        outer = [(-w / 2, h / 2), (w / 2, h / 2), (w / 2, -h / 2), (-w / 2, -h / 2)]
        inner = [
            (-w / 2 + r, h / 2 - r),
            (w / 2 - r, h / 2 - r),
            (w / 2 - r, -h / 2 + r),
            (-w / 2 + r, -h / 2 + r),
        ]
        verts = [(x, y, z) for x, z in outer + inner]
        quads = [(0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
        tris: list[int] = []
        for a, b, c, e in quads:
            tris += [a, b, c, a, c, e, a, c, b, a, e, c]  # both sides
        rgb = tuple(v * RIM_SHADE for v in PALETTE_RGB[box.color])
        vis = self.client.createVisualShape(
            pybullet.GEOM_MESH, vertices=verts, indices=tris, rgbaColor=(*rgb, 1)
        )
        return int(vis), (0.0, 0.0, 0.0)

    def _label_link(self, box: Box) -> tuple[int, tuple[float, float, float]]:
        # A thin visual-only plate on the front face (-y side), no collision shape.
        lw, lh = min(0.12, box.size[0] * 0.6), min(0.08, box.size[2] * 0.45)
        vis = self.client.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=(lw / 2, 0.0005, lh / 2), rgbaColor=(*LABEL_RGB, 1)
        )
        return int(vis), (0.0, -box.size[1] / 2 - 0.0006, 0.0)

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

    def max_speed_mps(self) -> float:
        """Largest linear speed of any box (rotation counted at 0.1 m lever arm)."""
        with self.lock:
            best = 0.0
            for body in self._bodies.values():
                lin, ang = self.client.getBaseVelocity(body)
                best = max(best, float(np.linalg.norm(lin)), 0.1 * float(np.linalg.norm(ang)))
            return best

    # --- stepping ---------------------------------------------------------
    def step(self, n: int = 1) -> None:
        with self.lock:
            for _ in range(n):
                self.client.stepSimulation()
                self.time_s += self.physics.time_step_s

    def settle(
        self, *, max_s: float = 3.0, speed_tol_mps: float = 2e-3, calm_s: float = 0.25
    ) -> float:
        """Step until every box has been slower than ``speed_tol_mps`` for ``calm_s``.

        Returns:
            The simulated seconds it took (``max_s`` when the stack never calmed).
        """
        with self.lock:
            dt = self.physics.time_step_s
            calm_steps_needed = max(1, round(calm_s / dt))
            calm, steps = 0, 0
            while steps * dt < max_s:
                self.step()
                steps += 1
                calm = calm + 1 if self.max_speed_mps() < speed_tol_mps else 0
                if calm >= calm_steps_needed:
                    break
            return steps * dt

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


def _visual_links(links: list[tuple[int, tuple[float, float, float]]]) -> dict[str, list[object]]:
    """createMultiBody link arguments for visual-only plates (shape id, offset) fixed
    to the base: no collision shape, negligible mass."""
    n = len(links)
    return {
        "linkMasses": [1e-4] * n,
        "linkCollisionShapeIndices": [-1] * n,
        "linkVisualShapeIndices": [vis for vis, _ in links],
        "linkPositions": [pos for _, pos in links],
        "linkOrientations": [(0, 0, 0, 1)] * n,
        "linkInertialFramePositions": [(0, 0, 0)] * n,
        "linkInertialFrameOrientations": [(0, 0, 0, 1)] * n,
        "linkParentIndices": [0] * n,
        "linkJointTypes": [pybullet.JOINT_FIXED] * n,
        "linkJointAxis": [(0, 0, 1)] * n,
    }
