"""skills: non-blocking robot skills on the HAL (approach, extract, stabilise, release, retreat).

A skill is started, polled and cancelled; it never blocks. Each one is a short
list of phases (a motion, the vacuum, a check) run in order by one mechanism,
:class:`skills.base.PhasedSkill`, and each verifies its effect (vacuum sensed,
the box left its place) and fails with a reason a person can read.

May import hal and sim.
"""

from skills.base import Progress, Skill, Status
from skills.library import (
    BoxTarget,
    SkillConfig,
    extract_skill,
    release_skill,
    retreat_home_skill,
    stabilise_skill,
    stow_skill,
)

__all__ = [
    "BoxTarget",
    "Progress",
    "Skill",
    "SkillConfig",
    "Status",
    "extract_skill",
    "release_skill",
    "retreat_home_skill",
    "stabilise_skill",
    "stow_skill",
]
