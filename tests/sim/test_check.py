"""The geometric settled check finds floating and interpenetrating boxes."""

from __future__ import annotations

from core.contacts import check_settled, penetration_depth_m, supports_of
from core.scene import Box, Scene
from sim.check import check_stable
from tests.conftest import column_scene


def test_a_resting_column_passes_both_checks() -> None:
    scene = column_scene()
    assert check_settled(scene) == []
    assert check_stable(scene) == []


def test_a_box_in_the_air_is_floating() -> None:
    scene = Scene(boxes=(Box(id=1, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.15)),))
    issues = check_settled(scene)
    assert [(i.kind, i.box_ids) for i in issues] == [("floating", (1,))]


def test_overlapping_boxes_interpenetrate() -> None:
    scene = Scene(
        boxes=(
            Box(id=1, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.1)),
            Box(id=2, size=(0.2, 0.2, 0.2), position=(0.45, 0.1, 0.1)),
        )
    )
    issues = check_settled(scene)
    assert [(i.kind, i.box_ids) for i in issues] == [("interpenetration", (1, 2))]
    assert "overlap by 50.0 mm" in issues[0].detail


def test_yawed_boxes_use_their_real_footprint() -> None:
    a = Box(id=1, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.1), yaw_deg=45.0)
    b = Box(id=2, size=(0.2, 0.2, 0.2), position=(0.53, 0.29, 0.1))
    # Their axis-aligned extents overlap; the diamond's edge (x + y <= 0.6) misses b's corner.
    assert a.extent_x()[1] > b.extent_x()[0]
    assert a.extent_y()[1] > b.extent_y()[0]
    assert penetration_depth_m(a, b) < 0
    nudged = Box(id=2, size=(0.2, 0.2, 0.2), position=(0.47, 0.25, 0.1))
    assert penetration_depth_m(a, nudged) > 0


def test_supports_are_board_or_the_box_below() -> None:
    scene = column_scene()
    assert supports_of(scene.box(1), scene) == [0]
    assert supports_of(scene.box(3), scene) == [1]


def test_an_overhang_beyond_its_support_is_unstable() -> None:
    scene = Scene(
        boxes=(
            Box(id=1, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.1)),
            Box(id=2, size=(0.2, 0.2, 0.2), position=(0.45, 0.1, 0.3)),
        )
    )
    assert check_settled(scene) == []  # geometrically it rests on box 1...
    assert [i.box_ids for i in check_stable(scene)] == [(2,)]  # ...but it tips over
