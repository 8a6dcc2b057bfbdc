"""Task durations for scheduling: the robot's from the arm's spec and the skills' motion.

A robot extraction is what the extract skill does, with the same settings
(:class:`core.motion.ExtractMotion`, which the cell hands to both): a straight move
from the drop zone (where the previous box went) to ``approach_m`` in front of the
box's front face, at full speed to ``guard_m`` from it, the guarded approach to the
face, grip, a lift by ``lift_m``, a straight pull-out by the box's depth plus
``pull_margin_m``, a
straight carry to the drop point, release; plus one tick per move (the tree sees a
move end at its next tick). `tests/plan/test_schedule.py` runs the skill and
compares. Each motion's time comes from the arm's spec (:class:`hal.kinematics.ArmSpec`:
where it stands, its joint-speed limits, the collaborative TCP cap), which the arm
backend supplies. The person's time per box comes from configuration (default 4 s).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.motion import ExtractMotion
from core.scene import Box, Scene
from hal.kinematics import TOOL_INTO_SHELF, ArmSpec, Vec, linear_move_path, quat_to_matrix

#: Moves of the extract skill; the tree notices each one's end at its next tick. (A box
#: something rests on is not lifted: its extraction is one move and ~0.2 s shorter.)
EXTRACT_PHASES = 6


@dataclass(frozen=True, kw_only=True)
class TimingConfig:
    """Durations. Seconds in the names; the arm and the motion are the cell's own."""

    arm: ArmSpec = field(default_factory=ArmSpec)
    motion: ExtractMotion = field(default_factory=ExtractMotion)
    human_extract_s: float = 4.0
    grip_s: float = 0.5
    release_s: float = 0.5
    tick_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("human_extract_s", "grip_s", "release_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"TimingConfig.{name} must be >= 0")


def _pose(p: Vec) -> Vec:
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(TOOL_INTO_SHELF)
    T[:3, 3] = p
    return T


def robot_extract_s(box: Box, config: TimingConfig | None = None) -> float | None:
    """Seconds to fetch ``box`` from the drop zone and drop it there; None if out of reach."""
    cfg = config or TimingConfig()
    model, motion = cfg.arm.model(), cfg.motion
    cap = cfg.arm.tcp_speed_cap_mps
    # Where the cup releases this box (a deep box further out); the previous box is
    # taken to have been as deep as this one.
    drop = np.array(motion.drop_point(box.size[1]))
    q = model.ik(_pose(drop), np.radians(cfg.arm.home_q_deg))
    if q is None:
        return None
    face = np.array(motion.grip_point(box))
    waypoints = [
        (face - np.array([0.0, motion.approach_m, 0.0]), cap),
        (face - np.array([0.0, motion.guard_m, 0.0]), cap),
        (face, min(cap, motion.approach_speed_mps)),
        (face + np.array([0.0, 0.0, motion.lift_m]), min(cap, motion.approach_speed_mps)),
        (face + np.array([0.0, -(box.size[1] + motion.pull_margin_m), motion.lift_m]), cap),
        (drop, cap),
    ]
    total = cfg.grip_s + cfg.release_s + EXTRACT_PHASES * cfg.tick_s
    for p, speed in waypoints:
        move = linear_move_path(model, q, _pose(p), speed)
        if move is None:
            return None
        q = move[0][-1]
        total += move[2].duration_s
    return total


def robot_times(scene: Scene, config: TimingConfig | None = None) -> dict[int, float]:
    """Robot seconds per box; a box the arm cannot reach gets infinity (the person's job)."""
    out = {}
    for box in scene.boxes:
        t = robot_extract_s(box, config)
        out[box.id] = float("inf") if t is None else t
    return out
