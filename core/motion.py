"""The robot's extract motion: the one set of distances and speeds the skills perform
and the planner times (``skills.library`` and ``plan.timing`` both read it).

Positions are metres in the shelf frame; speeds m/s.
"""

from __future__ import annotations

from dataclasses import dataclass

from core.scene import Box

Position = tuple[float, float, float]


@dataclass(frozen=True, kw_only=True)
class ExtractMotion:
    """A straight move to ``approach_m`` in front of the face, full speed to ``guard_m``
    from it, the guarded approach at ``approach_speed_mps``, grip, a lift by ``lift_m``
    (when nothing rests on the box), a straight pull by the box's depth plus
    ``pull_margin_m``, a carry to the drop zone, release."""

    approach_m: float = 0.10
    #: Full speed up to this far in front of the face as seen; then the guarded approach.
    guard_m: float = 0.03
    approach_speed_mps: float = 0.04
    pull_margin_m: float = 0.05
    #: Before the pull, the cup lifts the box this far off its support (at
    #: ``approach_speed_mps``): a pull a millimetre lower than planned (the arm's
    #: calibration) would press the box into its support and drag that out with it.
    lift_m: float = 0.005
    #: Where the cup releases a carried box.
    drop_zone_m: Position = (1.15, -0.40, 0.45)
    #: A box hangs behind the cup by its depth: a deep one is carried further out, so
    #: that its centre is released at least this far in front of the shelf (the tote).
    drop_clear_y_m: float = -0.28
    #: The cup grips the front face at most this far below the box's top (else at its
    #: centre): when what looks like one tall box is two boxes of one colour stacked
    #: flush, the cup then takes the upper one.
    grip_below_top_m: float = 0.06

    def __post_init__(self) -> None:
        for name in ("approach_m", "guard_m", "approach_speed_mps", "pull_margin_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ExtractMotion.{name} must be > 0, got {getattr(self, name)!r}")
        if not 0 <= self.lift_m <= 0.05:
            raise ValueError(f"ExtractMotion.lift_m must be within [0, 0.05], got {self.lift_m!r}")
        if not self.guard_m < self.approach_m:
            raise ValueError("ExtractMotion.guard_m must be less than approach_m")

    def grip_point(self, box: Box) -> Position:
        """Where on ``box``'s front face the cup grips (shelf frame)."""
        z = max(box.position[2], box.top_z - self.grip_below_top_m)
        return (box.position[0], box.extent_y()[0], z)

    def drop_point(self, depth_m: float) -> Position:
        """Where the cup releases a box ``depth_m`` deep: the drop zone, or further out
        until the box's centre is in front of ``drop_clear_y_m``."""
        x, y, z = self.drop_zone_m
        return (x, min(y, self.drop_clear_y_m - depth_m / 2), z)
