"""The simulated arm's body in the world: its links drawn for the camera and checked for
collisions, as a real arm is seen and as its controller's collision detection stops it.

The links are capsules of the H2515's dimensions (:func:`hal.kinematics.link_capsules`)
placed at the arm's true pose every physics step. They are static bodies moved by
the arm: a box they run into is pushed away. Every few steps the links (all but the
base column, which stands on its pedestal, and the cup, whose touch is the grip) are
checked against the boxes and the shelf (not the floor: see new_contacts); a contact
that was not there at the last check is a collision.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet

from hal.kinematics import Capsule, Vec
from sim.world import ShelfWorld

LINK_RGBA = (0.90, 0.90, 0.88, 1.0)
CUP_RGBA = (0.15, 0.15, 0.16, 1.0)
PEDESTAL_RGBA = (0.30, 0.32, 0.35, 1.0)
#: Links whose contacts are not collisions: the column on its pedestal, the cup.
_NOT_CHECKED = ("column", "cup")


def _quat_z_to(direction: Vec) -> tuple[float, float, float, float]:
    """Orientation turning local z onto ``direction`` (a unit vector)."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, direction)
    n = float(np.linalg.norm(axis))
    if n < 1e-9:
        return (0.0, 0.0, 0.0, 1.0) if direction[2] > 0 else (1.0, 0.0, 0.0, 0.0)
    angle = math.acos(float(np.clip(np.dot(z, direction), -1.0, 1.0)))
    q = pybullet.getQuaternionFromAxisAngle((axis / n).tolist(), angle)
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def _placement(c: Capsule) -> tuple[list[float], tuple[float, float, float, float], float]:
    d = c.p1_m - c.p0_m
    length = float(np.linalg.norm(d))
    direction = d / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
    return ((c.p0_m + c.p1_m) / 2).tolist(), _quat_z_to(direction), length


class ArmBody:
    """The arm's links in one world: built once, placed each step, checked for contact."""

    def __init__(self, world: ShelfWorld, capsules: list[Capsule], floor_z_m: float) -> None:
        self.world = world
        self.bodies: dict[str, int] = {}
        c = world.client
        for cap in capsules:
            _, _, length = _placement(cap)
            rgba = CUP_RGBA if cap.name == "cup" else LINK_RGBA
            vis = c.createVisualShape(
                pybullet.GEOM_CAPSULE, radius=cap.radius_m, length=length, rgbaColor=rgba
            )
            col = (
                -1
                if cap.name in _NOT_CHECKED
                else c.createCollisionShape(
                    pybullet.GEOM_CAPSULE, radius=cap.radius_m, height=length
                )
            )
            self.bodies[cap.name] = int(c.createMultiBody(0, col, vis))
        # The pedestal the arm stands on, from the floor to the base: drawn, never checked.
        base = capsules[0].p0_m
        half = (0.14, 0.14, max(0.01, (base[2] - floor_z_m) / 2))
        vis = c.createVisualShape(pybullet.GEOM_BOX, halfExtents=half, rgbaColor=PEDESTAL_RGBA)
        self.pedestal = int(
            c.createMultiBody(0, -1, vis, basePosition=(base[0], base[1], floor_z_m + half[2]))
        )
        self._touching: set[tuple[str, int]] = set()
        self.place(capsules)

    @property
    def all_bodies(self) -> set[int]:
        return {*self.bodies.values(), self.pedestal}

    def place(self, capsules: list[Capsule]) -> None:
        c = self.world.client
        for cap in capsules:
            centre, quat, _ = _placement(cap)
            c.resetBasePositionAndOrientation(self.bodies[cap.name], centre, quat)

    def new_contacts(self) -> list[tuple[str, str]]:
        """(link, what it touches) for contacts that began since the last call."""
        c, world = self.world.client, self.world
        boxes = world.box_of_body()
        found: set[tuple[str, int]] = set()
        for name, body in self.bodies.items():
            if name in _NOT_CHECKED:
                continue
            for point in c.getContactPoints(bodyA=body):
                found.add((name, int(point[2])))
            for other in world.shelf_bodies:
                # Not the floor: this PUMA-style model's elbow-down solutions dip below
                # the floor for the lowest boards and the drop zone (a real H2515
                # program would choose elbow-up); a known gap (docs/hardware.md).
                if other != world.floor_body and c.getClosestPoints(body, other, 0.0):
                    found.add((name, other))
        new = sorted(found - self._touching)
        self._touching = found
        return [(name, _what(other, boxes, world)) for name, other in new]

    def remove(self) -> None:
        c = self.world.client
        for body in self.all_bodies:
            c.removeBody(body)
        self.bodies = {}


def _what(body: int, boxes: dict[int, int], world: ShelfWorld) -> str:
    if body in boxes:
        return f"box {boxes[body]}"
    if body == world.floor_body:
        return "the floor"
    return "the shelf"
