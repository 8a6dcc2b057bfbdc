"""The static model: contact patches, the equilibrium program and the falling boxes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.scene import Box, Scene, Shelf
from sim.statics import (
    SHELF,
    Body,
    StaticModel,
    StaticsConfig,
    bodies_of_scene,
    inside_distance_m,
    static_dependencies,
)


def cube(i: int, x: float, z_bottom: float, s: float = 0.2) -> Box:
    return Box(id=i, size=(s, s, s), position=(x, s / 2, z_bottom + s / 2))


def model(*boxes: Box, friction: float = 0.5625, shelf: Shelf | None = None) -> StaticModel:
    scene = Scene(shelf=shelf or Shelf(), boxes=boxes)
    return StaticModel(scene.shelf, bodies_of_scene(scene), StaticsConfig(friction=friction))


def patch(m: StaticModel, kind: str, a: int, b: int) -> np.ndarray:
    found = [c for c in m.contacts if c.kind == kind and c.a == a and c.b == b]
    assert len(found) == 1, f"expected one {kind} contact {a} -> {b}, got {found}"
    return found[0].vertices_m


def area_xy(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


# --- contact patches ------------------------------------------------------------------


def test_a_box_on_a_board_touches_it_over_its_whole_footprint() -> None:
    m = model(cube(1, 0.3, 0.0))
    v = patch(m, "board", SHELF, 1)
    assert area_xy(v) == pytest.approx(0.04)
    assert np.allclose(v[:, 2], 0.0)


def test_an_offset_box_on_another_touches_it_where_their_footprints_overlap() -> None:
    m = model(cube(1, 0.3, 0.0), cube(2, 0.38, 0.2))
    v = patch(m, "stack", 1, 2)
    assert area_xy(v) == pytest.approx(0.12 * 0.2)
    assert v[:, 0].min() == pytest.approx(0.28)
    assert v[:, 0].max() == pytest.approx(0.40)


def test_a_yawed_box_on_a_board_touches_it_over_its_rotated_footprint() -> None:
    yawed = Box(id=1, size=(0.2, 0.1, 0.1), position=(0.5, 0.15, 0.05), yaw_deg=30.0)
    v = patch(model(yawed), "board", SHELF, 1)
    assert area_xy(v) == pytest.approx(0.02)
    assert len(v) == 4


def test_a_box_overhanging_the_front_edge_touches_the_board_only_over_the_board() -> None:
    deep = Box(id=1, size=(0.2, 0.31, 0.1), position=(0.5, 0.14, 0.05))  # front at y = -0.015
    v = patch(model(deep), "board", SHELF, 1)
    assert v[:, 1].min() == pytest.approx(0.0)
    assert area_xy(v) == pytest.approx(0.2 * 0.295)


def test_boxes_a_millimetre_apart_touch_on_the_part_of_their_faces_that_meet() -> None:
    low = Box(id=2, size=(0.2, 0.2, 0.1), position=(0.601, 0.1, 0.05))  # 1 mm gap, half height
    m = model(cube(1, 0.4, 0.0), low)
    side = [c for c in m.contacts if c.kind == "side"]
    assert len(side) == 1
    v = side[0].vertices_m
    assert np.allclose(v[:, 0], 0.5005)
    assert (v[:, 2].min(), v[:, 2].max()) == pytest.approx((0.0, 0.1))
    assert (v[:, 1].min(), v[:, 1].max()) == pytest.approx((0.0, 0.2))
    assert abs(side[0].normal[0]) == pytest.approx(1.0)


def test_boxes_a_centimetre_apart_do_not_touch() -> None:
    m = model(cube(1, 0.3, 0.0), cube(2, 0.51, 0.0))
    assert not [c for c in m.contacts if c.kind == "side"]
    assert m.touching[1] == set()


def test_a_box_against_the_side_panel_touches_it() -> None:
    m = model(cube(1, 0.1005, 0.0))
    v = patch(m, "panel", SHELF, 1)
    assert np.allclose(v[:, 0], 0.0)


def test_a_shrunk_model_has_smaller_patches() -> None:
    scene = Scene(boxes=(cube(1, 0.3, 0.0),))
    small = StaticModel(scene.shelf, bodies_of_scene(scene), StaticsConfig(shrink_m=0.01))
    assert area_xy(patch(small, "board", SHELF, 1)) == pytest.approx(0.18 * 0.18)


def test_a_tilted_box_is_not_modelled_but_its_neighbours_are_known() -> None:
    c, s = math.cos(math.radians(10)), math.sin(math.radians(10))
    rot = (c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)  # 10 degrees about y
    hx, hz = 0.03, 0.2
    leaning = Body(
        id=2,
        size_m=(0.06, 0.2, 0.4),
        centre_m=(0.4 - (hx * c + hz * s) - 0.001, 0.1, hz * c + hx * s),
        tilt_deg=10.0,
        rotation=rot,
    )
    tall = Box(id=1, size=(0.2, 0.2, 0.45), position=(0.5, 0.1, 0.225))  # its left face at x 0.4
    upright = bodies_of_scene(Scene(boxes=(tall,)))
    m = StaticModel(Shelf(), [*upright, leaning], StaticsConfig())
    assert m.tilted == {2}
    assert m.touching[2] == {1}
    assert static_dependencies(m) == {(1, 2): 0.0}


# --- equilibrium -------------------------------------------------------------------------


def test_a_box_on_a_board_balances_with_its_centre_mid_footprint() -> None:
    m = model(cube(1, 0.3, 0.0))
    assert m.fallen({1}) == set()
    st = m.stability()[1]
    assert st.margin_mm == pytest.approx(100.0)
    assert st.friction_use == 0.0
    assert st.supporter == SHELF


def test_a_box_whose_centre_is_off_its_support_falls() -> None:
    # Box 2 overhangs box 1 by 12 cm: its centre is 2 cm beyond box 1's edge.
    m = model(cube(1, 0.3, 0.0), cube(2, 0.42, 0.2))
    assert m.unbalanced == {2}
    assert m.stability()[1].margin_mm == pytest.approx(100.0)


def test_a_box_just_inside_its_support_stands_and_says_by_how_much() -> None:
    m = model(cube(1, 0.3, 0.0), cube(2, 0.388, 0.2))
    assert m.unbalanced == set()
    st = m.stability()[2]
    assert st.margin_mm == pytest.approx(12.0)
    assert st.supporter == 1


def test_a_top_box_can_be_the_counterweight_of_the_box_under_it() -> None:
    lever = Box(id=2, size=(0.36, 0.2, 0.04), position=(0.46, 0.1, 0.22))
    weight = Box(id=3, size=(0.16, 0.2, 0.30), position=(0.34, 0.1, 0.39))
    m = model(cube(1, 0.3, 0.0), lever, weight)
    assert m.unbalanced == set()
    assert m.removal(3) == {2}  # without the weight the lever tips
    assert m.removal(2) == {3}
    assert m.removal(1) == {2, 3}
    assert m.stability()[2].margin_mm > 0  # with the weight on it, inside its support


def test_a_beam_that_tips_takes_what_it_carries_not_just_the_weights() -> None:
    # Removing box 4 unbalances the beam 2: the boxes that move are the beam and box
    # 3 on it (dropping box 3's weight alone would also "balance" what is left).
    beam = Box(id=2, size=(0.6, 0.2, 0.05), position=(0.5, 0.1, 0.225))
    m = model(cube(1, 0.5, 0.0), beam, cube(3, 0.25, 0.25), cube(4, 0.75, 0.25))
    assert m.removal(4) == {2, 3}
    assert m.removal(3) == {2, 4}


def test_a_falling_box_does_not_take_the_neighbour_it_slides_along() -> None:
    m = hanging(2.0)
    assert m.removal(3) == {2}  # box 1, which it slides along, stays
    assert hanging(0.3).unbalanced == {2}


def hanging(friction: float) -> StaticModel:
    """Box 2 hangs 5 cm above the board, pressed between boxes 1 and 3 (1 mm gaps)."""
    middle = Box(id=2, size=(0.2, 0.2, 0.2), position=(0.4, 0.1, 0.15))
    return model(cube(1, 0.1995, 0.0), middle, cube(3, 0.6005, 0.0), friction=friction)


def test_a_box_held_only_by_friction_on_its_sides_falls_when_friction_is_low() -> None:
    assert hanging(0.3).unbalanced == {2}


def test_a_box_held_only_by_friction_on_its_sides_stands_when_friction_is_high() -> None:
    m = hanging(2.0)
    assert m.unbalanced == set()
    assert m.stability()[2].friction_use > 0
    assert m.removal(1) == {2}


def test_boxes_resting_on_a_removed_box_fall_with_it_and_others_stay() -> None:
    m = model(cube(1, 0.2, 0.0), cube(2, 0.2, 0.2), cube(3, 0.6, 0.0))
    assert m.removal(1) == {2}
    assert m.removal(3) == set()
    assert m.removal(2) == set()


def bridge_with_tower(inside_m: float, tower: int) -> StaticModel:
    """Box 3 bridges boxes 1 and 2; its centre ``inside_m`` inside box 2's left edge.

    Boxes 4, 5, ... stand on box 3 in a column (``tower`` of them), centred over it.
    """
    low = [cube(1, 0.299, 0.0), cube(2, 0.5, 0.0)]
    edge = 0.4
    top = [
        Box(id=3 + k, size=(0.18, 0.2, 0.12), position=(edge + inside_m, 0.1, 0.26 + 0.12 * k))
        for k in range(tower + 1)
    ]
    return model(*low, *top)


def test_a_tall_load_left_in_a_hairline_balance_tips_when_a_support_goes() -> None:
    # Seeds 2049 and 2031 of the plan benchmark: box 5 bridges boxes 1 and 2 and
    # carries two boxes; without box 1 its load's resultant is 1 mm inside box 2's
    # edge, 0.28 degrees seen from the load's centre of mass. Rigid statics keep it;
    # the twin's contacts give and the column tips.
    m = bridge_with_tower(0.001, tower=2)
    assert m.removal(1) == {3, 4, 5}
    # Far enough inside the edge, the same column stands.
    assert bridge_with_tower(0.03, tower=2).removal(1) == set()


def test_a_box_in_a_hairline_balance_at_rest_is_not_blamed_on_other_removals() -> None:
    # Box 2 already stands 0.5 mm inside box 1's edge (the twin keeps it there):
    # removing box 3, which touches box 1's other side, changes nothing on box 2.
    m = model(cube(1, 0.4, 0.0), cube(2, 0.4995, 0.2), cube(3, 0.1995, 0.0))
    assert 3 in m.touching[1]
    assert m.unbalanced == set()
    assert m.removal(3) == set()


def test_a_slender_column_a_falling_box_drops_onto_is_knocked_over_when_asked() -> None:
    # Seeds 2060 and 2061: removing a box from the middle of a slender column drops
    # the boxes above it onto the box under it, and the twin's column falls.
    column = [
        Box(id=k, size=(0.12, 0.2, 0.15), position=(0.3, 0.1, 0.075 + 0.15 * (k - 1)))
        for k in range(1, 6)
    ]
    scene = Scene(shelf=Shelf(), boxes=tuple(column))
    cautious = StaticModel(scene.shelf, bodies_of_scene(scene), StaticsConfig(knock_towers=True))
    assert cautious.removal(4) == {5}
    assert cautious.knocked(4, {5}) == {2, 3}  # box 1, on the board, stays
    assert static_dependencies(cautious)[(4, 3)] > 0.10  # a late onset: cut in cycles
    assert model(*column).knocked(4, {5}) == set()  # off by default


def test_inside_distance_is_negative_outside_and_positive_inside() -> None:
    square = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    assert inside_distance_m((0.5, 0.5), square) == pytest.approx(0.5)
    assert inside_distance_m((1.2, 0.5), square) == pytest.approx(-0.2)


def test_a_bad_config_names_the_field() -> None:
    with pytest.raises(ValueError, match=r"StaticsConfig\.gap_m"):
        StaticsConfig(gap_m=0.0)
    with pytest.raises(ValueError, match=r"StaticsConfig\.friction"):
        StaticsConfig(friction=-0.1)
