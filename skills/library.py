"""The robot's skills, each a list of phases: extract, stabilise, release, retreat, stow.

Geometry comes from what perception saw (a :class:`BoxTarget`), never from the
simulator's ground truth. Positions are metres in the shelf frame (x along the
shelf, y into it, z up); the tool always points into the shelf.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from core.motion import ExtractMotion
from core.scene import Box
from hal.errors import ConfigError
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

    #: The extract motion (also what the planner times: core.motion).
    motion: ExtractMotion = field(default_factory=ExtractMotion)
    #: How far past the perceived face the guarded approach may go before giving up.
    contact_overshoot_m: float = 0.025
    back_off_m: float = 0.10
    #: The cup's radius: a face point closer than this to an edge gives no seal.
    cup_radius_m: float = 0.025
    #: The depth taken for a box stowed after an interruption (its depth is not known).
    stow_depth_m: float = 0.32
    #: When stowing a box held at an unknown depth, pull it out this far first.
    stow_pull_m: float = 0.40

    def __post_init__(self) -> None:
        for name in ("contact_overshoot_m", "back_off_m", "cup_radius_m"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"SkillConfig.{name} must be > 0, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class BoxTarget:
    """A box as the robot saw it: id, where on its front face to grip, depth, and how
    far to lift it before the pull."""

    box_id: int
    face_m: Position
    depth_m: float
    size_m: Position = field(default=(0.0, 0.0, 0.0))
    lift_m: float = 0.0

    @classmethod
    def of(
        cls, box: Box, motion: ExtractMotion | None = None, *, loaded: bool = False
    ) -> BoxTarget:
        """The target on the box's front face where the motion grips it (near its top,
        ExtractMotion.grip_point). ``loaded``: a box rests on it (held there while
        this one comes out), so it is not lifted."""
        m = motion or ExtractMotion()
        return cls(box.id, m.grip_point(box), box.size[1], box.size, 0.0 if loaded else m.lift_m)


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
    pre = _offset(box.face_m, -cfg.motion.approach_m)
    near = _offset(box.face_m, -cfg.motion.guard_m)
    return [
        MoveLinear("approach", lambda fx: pre),
        MoveLinear("close in", lambda fx: near),
        VacuumOn(),
        GuardedApproach(
            "contact",
            box.box_id,
            _offset(box.face_m, cfg.contact_overshoot_m),
            cfg.motion.approach_speed_mps,
        ),
    ]


def drop_point(cfg: SkillConfig, depth_m: float) -> Position:
    """Where the cup releases a box ``depth_m`` deep (ExtractMotion.drop_point)."""
    return cfg.motion.drop_point(depth_m)


def _lifted(dz: float) -> Callable[[Effectors], Position]:
    def target(fx: Effectors) -> Position:
        x, y, z = fx.arm.state().tcp.position_m
        return (x, y, z + dz)

    return target


def _take_out(box: BoxTarget, cfg: SkillConfig) -> list[MoveLinear | ExpectHolding | Release]:
    """The box on the cup: lift it off its support, pull straight out, check it came
    along, carry, release."""
    drop = drop_point(cfg, box.depth_m)
    lift = (
        [MoveLinear("lift", _lifted(box.lift_m), cfg.motion.approach_speed_mps)]
        if box.lift_m > 0
        else []
    )
    return [
        *lift,
        MoveLinear("pull out", _from_tcp(-(box.depth_m + cfg.motion.pull_margin_m))),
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


def _homeward(fx: Effectors, c: SkillConfig) -> list[MoveLinear | MoveJoint]:
    """Straight out of the shelf, straight to the drop zone, then the joint move home
    (home is at the drop zone: that move stays in front of the shelf). A joint move
    from a point at the shelf sweeps the cup on a curve that can cut through boxes."""
    drop = drop_point(c, c.stow_depth_m)
    return [
        MoveLinear("back off", _out_of_shelf(c.stow_pull_m)),
        MoveLinear("to the drop zone", lambda fx: drop),
        MoveJoint("home", fx.arm.spec().home_q_rad),
    ]


def retreat_home_skill(fx: Effectors, cfg: SkillConfig | None = None) -> PhasedSkill:
    """To the arm's own home (ArmSpec.home_q_deg): a joint move from the drop zone,
    else out of the shelf and to the drop zone first."""
    c = cfg or SkillConfig()
    if at_drop_zone(fx.arm.state().tcp.position_m, c):
        return PhasedSkill("retreat home", fx, [MoveJoint("home", fx.arm.spec().home_q_rad)])
    return PhasedSkill("retreat home", fx, list(_homeward(fx, c)))


def stow_skill(fx: Effectors, cfg: SkillConfig | None = None) -> PhasedSkill:
    """After an interruption: put a box still on the cup in the drop zone, then go home.

    An empty cup already at the drop zone (where every extraction ends) stays there:
    it is out of the shelf and out of the way, and the next extraction starts from
    there anyway. An empty cup elsewhere (an approach was interrupted) turns its
    vacuum off before it moves, and leaves the shelf straight before it goes home.
    """
    c = cfg or SkillConfig()
    drop = drop_point(c, c.stow_depth_m)
    home = fx.arm.spec().home_q_rad
    phases: list[MoveLinear | MoveJoint | Release]
    if fx.suction.state().holding:
        phases = [
            MoveLinear("pull out", _out_of_shelf(c.stow_pull_m)),
            MoveLinear("carry", lambda fx: drop),
            Release(),
            MoveJoint("home", home),
        ]
    elif at_drop_zone(fx.arm.state().tcp.position_m, c):
        phases = []
    else:
        # A cup still sucking would grip whatever face it passes on the way out.
        release: list[Release] = [Release()] if fx.suction.state().vacuum_on else []
        phases = [*release, *_homeward(fx, c)]
    return PhasedSkill("stow", fx, phases)


def at_drop_zone(tcp_m: Position, cfg: SkillConfig, tol_m: float = 0.05) -> bool:
    """Whether the TCP is where the cup releases boxes (any depth's drop point)."""
    x, y, z = cfg.motion.drop_zone_m
    return abs(tcp_m[0] - x) <= tol_m and abs(tcp_m[2] - z) <= tol_m and tcp_m[1] <= y + tol_m


def take_away_skill(fx: Effectors, box: BoxTarget, cfg: SkillConfig | None = None) -> PhasedSkill:
    """The box already on the cup (after a hold): pull it straight out, carry, release."""
    c = cfg or SkillConfig()
    return PhasedSkill(
        f"take away box {box.box_id}",
        fx,
        [ExpectHolding("holding", box.box_id), *_take_out(box, c)],
    )
