"""A perceived box that rests on nothing gets what must hold it up."""

from __future__ import annotations

import pytest

from sim.check import check_settled
from sim.repair import infer_hidden_supports
from sim.scene import Box, Scene


def _floating(bottom_m: float, height_m: float) -> Scene:
    return Scene(
        boxes=(
            Box(id=1, size=(0.2, 0.25, height_m), position=(0.3, 0.13, bottom_m + height_m / 2)),
        )
    )


def test_a_whole_missing_box_under_a_floating_one_is_inferred() -> None:
    scene, repairs = infer_hidden_supports(_floating(0.12, 0.10))
    assert [r.kind for r in repairs] == ["infer"]
    hidden = scene.box(2)
    assert hidden.bottom_z == pytest.approx(0.0)
    assert hidden.top_z == pytest.approx(0.12)
    assert check_settled(scene) == []


def test_a_strip_missed_at_the_bottom_extends_the_box() -> None:
    scene, repairs = infer_hidden_supports(_floating(0.06, 0.18))
    assert [r.kind for r in repairs] == ["extend"]
    assert scene.box(1).bottom_z == pytest.approx(0.0)
    assert scene.box(1).top_z == pytest.approx(0.24)
    assert check_settled(scene) == []


def test_a_box_on_the_board_is_left_alone() -> None:
    scene, repairs = infer_hidden_supports(_floating(0.0, 0.1))
    assert repairs == []
    assert scene == _floating(0.0, 0.1)
