"""Physical consistency of a scene in PyBullet: nothing falls by itself.

:func:`check_stable` builds the scene and reports boxes that move on their own; the
geometric checks (nothing floats, nothing interpenetrates) are in
:mod:`core.contacts`.
"""

from __future__ import annotations

import math

from core.contacts import Issue
from core.scene import Scene
from sim.world import PhysicsConfig, ShelfWorld


def check_stable(
    scene: Scene,
    *,
    duration_s: float = 1.0,
    tol_m: float = 0.005,
    physics: PhysicsConfig | None = None,
) -> list[Issue]:
    """Physics check: build the scene, simulate ``duration_s``, report boxes that moved."""
    with ShelfWorld.from_scene(scene, physics) as world:
        world.step(max(1, round(duration_s / world.physics.time_step_s)))
        issues = []
        for box in scene.boxes:
            moved = math.dist(world.pose(box.id).position_m, box.position)
            if moved > tol_m:
                issues.append(
                    Issue(
                        "unstable",
                        (box.id,),
                        f"moved {moved * 1000:.1f} mm in {duration_s:.1f} s by itself",
                    )
                )
        return issues
