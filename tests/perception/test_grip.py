"""Where the cup can seal: flat patches of a face, seams and the cup's room."""

from __future__ import annotations

import pytest

from core.scene import Box, Scene
from hal.factory import RigConfig, create_rig
from perception.features import lab_image
from perception.geometry import FloatArray
from perception.grip import grip_point
from perception.perceive import Perceiver, Perception

CUP_M = 0.025
#: Two black boxes whose fronts are 5 mm apart, the narrow one on the wide one: seen as
#: one black box, near whose top there is only the air right of the narrow box.
FLUSH = Scene(
    boxes=(
        Box(id=1, size=(0.4, 0.25, 0.14), position=(0.43, 0.135, 0.07), color="black"),
        Box(id=2, size=(0.2, 0.2, 0.2), position=(0.32, 0.105, 0.24), color="black"),
        Box(id=3, size=(0.2, 0.2, 0.2), position=(0.11, 0.10, 0.10), color="white", label=True),
        Box(id=4, size=(0.2, 0.2, 0.2), position=(0.82, 0.11, 0.10), color="blue"),
    )
)


Seen = tuple[Perception, FloatArray]


@pytest.fixture(scope="module")
def seen() -> Seen:
    with create_rig(RigConfig(), scene=FLUSH) as rig:
        frame = rig.camera.read()
    return Perceiver().perceive(frame, None, frozenset()), lab_image(frame.color)


def _inside_face(point: tuple[float, float, float], box: Box, margin_m: float) -> bool:
    (x0, x1), y0 = box.extent_x(), box.extent_y()[0]
    x, y, z = point
    in_x = x0 + margin_m <= x <= x1 - margin_m
    in_z = box.bottom_z + margin_m <= z <= box.top_z - margin_m
    return in_x and in_z and abs(y - y0) < 0.01


def test_a_face_that_is_two_flush_boxes_is_gripped_on_the_box_on_top(seen: Seen) -> None:
    perception, lab = seen
    (merged,) = [b for b in perception.scene.boxes if b.color == "black"]
    assert merged.size[2] > 0.25  # the premise: the two boxes were seen as one
    found = grip_point(perception.points, lab, merged, cup_radius_m=CUP_M)
    assert found is not None
    # On the narrow box on top, with room for the cup: never the one under it.
    assert _inside_face(found.point_m, FLUSH.box(2), CUP_M), found
    assert found.clearance_m >= CUP_M
    assert found.patch_area_m2 < 0.6 * merged.size[0] * merged.size[2]


@pytest.mark.parametrize("truth", [3, 4])
def test_a_plain_face_is_gripped_near_its_centre(seen: Seen, truth: int) -> None:
    perception, lab = seen
    want = FLUSH.box(truth)
    (box,) = [b for b in perception.scene.boxes if b.color == want.color]
    found = grip_point(perception.points, lab, box, cup_radius_m=CUP_M)
    assert found is not None
    assert _inside_face(found.point_m, want, CUP_M), found
    assert found.clearance_m > 0.06  # a 20 cm face: its middle is about 10 cm from an edge


def test_a_face_with_no_room_for_the_cup_gives_no_point(seen: Seen) -> None:
    perception, lab = seen
    (box,) = [b for b in perception.scene.boxes if b.color == "blue"]
    assert grip_point(perception.points, lab, box, cup_radius_m=0.2) is None
    nowhere = Box(id=9, size=(0.1, 0.2, 0.1), position=(0.5, 0.1, 1.2))
    assert grip_point(perception.points, lab, nowhere, cup_radius_m=CUP_M) is None
