"""The geometric repair of perceived scenes: snap, level, separate."""

from __future__ import annotations

import pytest

from core.contacts import check_settled
from core.repair import repair_scene
from core.scene import Box, Scene


def _stack(left_h: float, right_h: float, top_x: float) -> Scene:
    """Two boxes side by side and a cube across them, its centre over ``top_x``."""
    return Scene(
        boxes=(
            Box(id=1, size=(0.3, 0.25, left_h), position=(0.15, 0.13, left_h / 2)),
            Box(id=2, size=(0.2, 0.2, right_h), position=(0.40, 0.10, right_h / 2)),
            Box(id=3, size=(0.2, 0.2, 0.2), position=(top_x, 0.10, max(left_h, right_h) + 0.1)),
        )
    )


def test_a_box_that_cannot_balance_on_the_taller_support_levels_the_lower_one() -> None:
    # Measured 13 mm apart, the two supports were one height: the cube, drawn level,
    # has its centre over the left box, so it must rest on both.
    scene, repairs = repair_scene(_stack(0.196, 0.209, top_x=0.26))
    left = scene.box(1)
    assert left.top_z == pytest.approx(0.209, abs=1e-6)
    assert left.bottom_z == pytest.approx(0.0, abs=1e-6)
    assert [(r.box_id, r.kind) for r in repairs] == [(1, "level")]
    assert "carry box 3 level" in str(repairs[0])
    assert check_settled(scene) == []


def test_a_box_balanced_on_the_taller_support_leaves_the_lower_one_alone() -> None:
    # The cube's centre is over the right box: it rests there, the left box need not
    # reach it (a real gap under one side of a balanced box).
    scene, repairs = repair_scene(_stack(0.196, 0.209, top_x=0.38))
    assert scene.box(1).top_z == pytest.approx(0.196)
    assert not [r for r in repairs if r.kind == "level"]


def test_a_support_too_far_below_is_not_stretched_to_level() -> None:
    # 40 mm is not measurement noise: physics decides (the cube falls).
    _, repairs = repair_scene(_stack(0.17, 0.21, top_x=0.26))
    assert not [r for r in repairs if r.kind == "level"]
