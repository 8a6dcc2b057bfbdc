"""Task durations for scheduling: the robot's from the simulated arm's motion model.

A robot extraction is what the extract skill does: a straight move from the drop
zone (where the previous box went; home for the first) to 10 cm in front of the
box's front face, at full speed to 3 cm from it, the guarded approach at 4 cm/s
to the face, grip, a straight pull-out by the box's depth plus 5 cm, a straight
carry to the drop zone (further out for a deep box), release; plus one tick per
move (the tree sees a move end at its next tick). `tests/plan/test_schedule.py`
runs the skill and compares. Each motion's time comes from
:mod:`hal.sim.kinematics` (the H2515's joint-speed limits and the collaborative
TCP cap), exactly as the simulated arm would take it. The person's time per box
comes from configuration (default 4 s).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.scene import Box, Scene
from hal.sim.arm import SimArmConfig
from hal.sim.kinematics import TOOL_INTO_SHELF, ArmModel, Vec, linear_move_path, quat_to_matrix

APPROACH_M = 0.10
GUARD_M = 0.03
GUARD_SPEED_MPS = 0.04
PULL_MARGIN_M = 0.05
#: Moves of the extract skill; the tree notices each one's end at its next tick.
EXTRACT_PHASES = 5


@dataclass(frozen=True, kw_only=True)
class TimingConfig:
    """Durations. Seconds in the names; the arm's limits come from its config."""

    arm: SimArmConfig = field(default_factory=SimArmConfig)
    human_extract_s: float = 4.0
    grip_s: float = 0.5
    release_s: float = 0.5
    drop_zone_m: tuple[float, float, float] = (1.15, -0.40, 0.45)
    drop_clear_y_m: float = -0.28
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
    model = ArmModel(
        base_m=cfg.arm.base_m,
        joint_speed_deg_s=cfg.arm.joint_speed_deg_s,
        tcp_speed_cap_mps=cfg.arm.tcp_speed_cap_mps,
    )
    cap = cfg.arm.tcp_speed_cap_mps
    # Where the cup releases this box (skills.drop_point: a deep box further out);
    # the previous box is taken to have been as deep as this one.
    x, y, z = cfg.drop_zone_m
    drop = np.array([x, min(y, cfg.drop_clear_y_m - box.size[1] / 2), z])
    q = model.ik(_pose(drop), np.radians(cfg.arm.home_q_deg))
    if q is None:
        return None
    face = np.array([box.position[0], box.extent_y()[0], box.position[2]])
    waypoints = [
        (face - np.array([0.0, APPROACH_M, 0.0]), cap),
        (face - np.array([0.0, GUARD_M, 0.0]), cap),
        (face, min(cap, GUARD_SPEED_MPS)),
        (face - np.array([0.0, box.size[1] + PULL_MARGIN_M, 0.0]), cap),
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
