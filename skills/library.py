"""The robot's skills, each a list of phases: extract, stabilise, release, retreat, stow.

Geometry comes from what perception saw (a :class:`BoxTarget`), never from the
simulator's ground truth. Positions are metres in the shelf frame (x along the
shelf, y into it, z up); the tool always points into the shelf.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from core.scene import Box
from hal.errors import ConfigError
from hal.sim.arm import HOME_Q_DEG
from skills.base import Effectors, PhasedSkill
from skills.phases import (
    ExpectHolding,
    GuardedApproach,
    MoveJoint,
    MoveLinear,
    Position,
    Release,
    VacuumOn,
)


@dataclass(frozen=True, kw_only=True)
class SkillConfig:
    """Distances in metres, speeds in m/s."""

    approach_m: float = 0.10
    #: Full speed up to this far in front of the face as seen; then the guarded approach.
    guard_m: float = 0.03
    approach_speed_mps: float = 0.04
    #: How far past the perceived face the guarded approach may go before giving up.
    contact_overshoot_m: float = 0.025
    pull_margin_m: float = 0.05
    back_off_m: float = 0.10
    #: Where the cup releases a carried box.
    drop_zone_m: Position = (1.15, -0.40, 0.45)
    #: A box hangs behind the cup by its depth: a deep one is carried further out, so
    #: that its centre is released at least this far in front of the shelf (the tote).
    drop_clear_y_m: float = -0.28
    #: The depth taken for a box stowed after an interruption (its depth is not known).
    stow_depth_m: float = 0.32
    home_q_deg: tuple[float, ...] = HOME_Q_DEG
    #: When stowing a box held at an unknown depth, pull it out this far first.
    stow_pull_m: float = 0.40

    def __post_init__(self) -> None:
        for name in (
            "approach_m",
            "guard_m",
            "approach_speed_mps",
            "contact_overshoot_m",
            "back_off_m",
        ):
            if not getattr(self, name) > 0:
                raise ConfigError(f"SkillConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if len(self.home_q_deg) != 6:
            raise ConfigError("SkillConfig.home_q_deg must have 6 angles")

    @property
    def home_q_rad(self) -> tuple[float, ...]:
        return tuple(math.radians(v) for v in self.home_q_deg)


@dataclass(frozen=True)
class BoxTarget:
    """A box as the robot saw it: id, centre of its front face, depth."""

    box_id: int
    face_m: Position
    depth_m: float
    size_m: Position = field(default=(0.0, 0.0, 0.0))

    @classmethod
    def of(cls, box: Box, grip_below_top_m: float = 0.06) -> BoxTarget:
        """The target on the box's front face, near its top (at most ``grip_below_top_m``
        below the top edge, else the centre): when what looks like one tall box is two
        boxes of one colour stacked flush, the cup then takes the upper one."""
        y_front = box.extent_y()[0]
        z = max(box.position[2], box.top_z - grip_below_top_m)
        return cls(box.id, (box.position[0], y_front, z), box.size[1], box.size)


def _offset(p: Position, dy: float) -> Position:
    return (p[0], p[1] + dy, p[2])


def _from_tcp(dy: float) -> Callable[[Effectors], Position]:
    def target(fx: Effectors) -> Position:
        x, y, z = fx.arm.state().tcp.position_m
        return (x, y + dy, z)

    return target


def _out_of_shelf(y_front_m: float) -> Callable[[Effectors], Position]:
    def target(fx: Effectors) -> Position:
        x, y, z = fx.arm.state().tcp.position_m
        return (x, min(y, -y_front_m), z)

    return target


def _approach(box: BoxTarget, cfg: SkillConfig) -> list[MoveLinear | VacuumOn | GuardedApproach]:
    """Straight to 10 cm in front of the face, at full speed to ``guard_m`` from it, then
    slowly with the vacuum on until the cup grips (the face may be a little off)."""
    pre = _offset(box.face_m, -cfg.approach_m)
    near = _offset(box.face_m, -cfg.guard_m)
    return [
        MoveLinear("approach", lambda fx: pre),
        MoveLinear("close in", lambda fx: near),
        VacuumOn(),
        GuardedApproach(
            "contact",
            box.box_id,
            _offset(box.face_m, cfg.contact_overshoot_m),
            cfg.approach_speed_mps,
        ),
    ]


def drop_point(cfg: SkillConfig, depth_m: float) -> Position:
    """Where the cup releases a box ``depth_m`` deep: the drop zone, or further out until
    the box's centre is in front of ``drop_clear_y_m``."""
    x, y, z = cfg.drop_zone_m
    return (x, min(y, cfg.drop_clear_y_m - depth_m / 2), z)


def _take_out(box: BoxTarget, cfg: SkillConfig) -> list[MoveLinear | ExpectHolding | Release]:
    """The box on the cup: pull straight out, check it came along, carry, release."""
    drop = drop_point(cfg, box.depth_m)
    return [
        MoveLinear("pull out", _from_tcp(-(box.depth_m + cfg.pull_margin_m))),
        ExpectHolding("box left its place", box.box_id),
        MoveLinear("carry", lambda fx: drop),
        Release(),
    ]


def extract_skill(fx: Effectors, box: BoxTarget, cfg: SkillConfig | None = None) -> PhasedSkill:
    """Suction on the front face, pull straight out, carry to the drop zone, release."""
    c = cfg or SkillConfig()
    return PhasedSkill(
        f"extract box {box.box_id}",
        fx,
        [*_approach(box, c), *_take_out(box, c)],
    )


def stabilise_skill(fx: Effectors, box: BoxTarget, cfg: SkillConfig | None = None) -> PhasedSkill:
    """Press the cup on a box's front face and hold it (ends holding; release it later)."""
    c = cfg or SkillConfig()
    return PhasedSkill(
        f"stabilise box {box.box_id}",
        fx,
        [*_approach(box, c), ExpectHolding("holding", box.box_id)],
    )


def release_skill(fx: Effectors, cfg: SkillConfig | None = None) -> PhasedSkill:
    """Let go and back off straight out of the shelf."""
    c = cfg or SkillConfig()
    return PhasedSkill("release", fx, [Release(), MoveLinear("back off", _from_tcp(-c.back_off_m))])


def retreat_home_skill(fx: Effectors, cfg: SkillConfig | None = None) -> PhasedSkill:
    c = cfg or SkillConfig()
    return PhasedSkill("retreat home", fx, [MoveJoint("home", c.home_q_rad)])


def stow_skill(fx: Effectors, cfg: SkillConfig | None = None) -> PhasedSkill:
    """After an interruption: put a box still on the cup in the drop zone, then go home.

    An empty cup already at the drop zone (where every extraction ends) stays there:
    it is out of the shelf and out of the way, and the next extraction starts from
    there anyway.
    """
    c = cfg or SkillConfig()
    drop = drop_point(c, c.stow_depth_m)
    if fx.suction.state().holding:
        phases = [
            MoveLinear("pull out", _out_of_shelf(c.stow_pull_m)),
            MoveLinear("carry", lambda fx: drop),
            Release(),
            MoveJoint("home", c.home_q_rad),
        ]
    elif at_drop_zone(fx.arm.state().tcp.position_m, c):
        phases = []
    else:
        phases = [MoveJoint("home", c.home_q_rad)]
    return PhasedSkill("stow", fx, phases)


def at_drop_zone(tcp_m: Position, cfg: SkillConfig, tol_m: float = 0.05) -> bool:
    """Whether the TCP is where the cup releases boxes (any depth's drop point)."""
    x, y, z = cfg.drop_zone_m
    return abs(tcp_m[0] - x) <= tol_m and abs(tcp_m[2] - z) <= tol_m and tcp_m[1] <= y + tol_m


def take_away_skill(fx: Effectors, box: BoxTarget, cfg: SkillConfig | None = None) -> PhasedSkill:
    """The box already on the cup (after a hold): pull it straight out, carry, release."""
    c = cfg or SkillConfig()
    return PhasedSkill(
        f"take away box {box.box_id}",
        fx,
        [ExpectHolding("holding", box.box_id), *_take_out(box, c)],
    )
