"""A perceived box that rests on nothing gets what must hold it up."""

from __future__ import annotations

import pytest

from core.contacts import check_settled
from core.repair import infer_hidden_supports
from core.scene import Box, Scene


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


def test_the_box_inferred_last_look_keeps_its_id_and_new_ids_follow_both_looks() -> None:
    first, _ = infer_hidden_supports(_floating(0.12, 0.10))
    # Box 2 was inferred; box 7 was seen last time and is gone now.
    gone = Box(id=7, size=(0.2, 0.2, 0.2), position=(0.8, 0.1, 0.1))
    last = first.replace_boxes([*first.boxes, gone])
    _, repairs = infer_hidden_supports(_floating(0.12, 0.10), previous=last)
    assert [r.box_id for r in repairs] == [2]
    far = Scene(boxes=(Box(id=1, size=(0.2, 0.25, 0.1), position=(0.6, 0.13, 0.17)),))
    moved, repairs = infer_hidden_supports(far, previous=last)
    assert [r.box_id for r in repairs] == [8]  # not 2 (elsewhere), nor 7 (an old id)
    assert moved.box(8).position[0] == pytest.approx(0.6)
