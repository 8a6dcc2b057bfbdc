"""Perception on rendered frames with known ground truth: features, ids, pointing, errors."""

from __future__ import annotations

import math
import zipfile
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from core.frames import Frame, Pose
from core.scene import Box, Scene
from hal.clock import SimClock
from hal.factory import Rig, RigConfig, create_rig
from hal.kinematics import TOOL_INTO_SHELF, link_capsules
from hal.sim.camera import ARM_SEGMENT, SimCamera
from hal.sim.operator import SimOperator
from perception.dataset import yolo_label_lines
from perception.errors import FrameError, PerceptionError, WeightsCorruptError, WeightsMissingError
from perception.evaluate import ap_records, mask_ap
from perception.perceive import Perceiver, PerceptionConfig, _split_seams
from perception.segment import Detection, GeometricSegmenter, SegmenterConfig, load_yolo

SCENE = Scene(
    boxes=(
        Box(id=1, size=(0.23, 0.31, 0.25), position=(0.20, 0.155, 0.125), color="brown"),
        Box(id=2, size=(0.30, 0.25, 0.20), position=(0.52, 0.13, 0.10), color="blue", label=True),
        Box(id=3, size=(0.20, 0.20, 0.20), position=(0.82, 0.10, 0.10), color="red"),
        Box(id=4, size=(0.20, 0.20, 0.20), position=(0.52, 0.10, 0.30), color="yellow"),
    )
)


@pytest.fixture(scope="module")
def rig() -> Iterator[Rig]:
    with create_rig(RigConfig(), scene=SCENE) as r:
        yield r


@pytest.fixture(scope="module")
def still(rig: Rig) -> tuple[Frame, np.ndarray]:
    cam = rig.camera
    assert isinstance(cam, SimCamera)
    frame = cam.read()
    return frame, cam.truth().copy()


def _geometric() -> Perceiver:
    return Perceiver(PerceptionConfig(segmenter=SegmenterConfig(kind="geometric")))


def _truth_dets(truth: np.ndarray) -> list[Detection]:
    dets = [Detection(truth == i, "box", 1.0) for i in np.unique(truth) if i > 0]
    if (truth == ARM_SEGMENT).any():
        dets.append(Detection(truth == ARM_SEGMENT, "arm", 1.0))
    return dets


def test_features_from_true_masks_match_the_ground_truth(still: tuple[Frame, np.ndarray]) -> None:
    frame, truth = still
    result = _geometric().from_detections(frame, _truth_dets(truth))
    assert len(result.scene.boxes) == len(SCENE.boxes)
    for b in result.scene.boxes:
        t = min(SCENE.boxes, key=lambda t: math.dist(t.position, b.position))
        assert abs(b.size[0] - t.size[0]) < 0.012
        assert abs(b.size[2] - t.size[2]) < 0.012
        assert abs(b.yaw_deg - t.yaw_deg) < 2.0
        assert b.color == t.color
        assert b.label == t.label
        assert math.dist(b.position, t.position) < 0.03


def test_ids_run_left_to_right_bottom_to_top(still: tuple[Frame, np.ndarray]) -> None:
    frame, truth = still
    scene = _geometric().from_detections(frame, _truth_dets(truth)).scene
    xs_bottom = [b.position[0] for b in scene.boxes if b.bottom_z < 0.05]
    assert xs_bottom == sorted(xs_bottom)
    assert scene.box(len(scene.boxes)).bottom_z > 0.15  # the box on top is numbered last


def test_ids_stay_stable_against_a_previous_scene(still: tuple[Frame, np.ndarray]) -> None:
    frame, truth = still
    p = _geometric()
    first = p.from_detections(frame, _truth_dets(truth)).scene
    renumbered = first.replace_boxes([replace(b, id=b.id + 10) for b in first.boxes])
    again = p.from_detections(frame, _truth_dets(truth), previous=renumbered).scene
    assert sorted(again.ids()) == sorted(renumbered.ids())


def test_perceived_scene_is_physically_consistent(still: tuple[Frame, np.ndarray]) -> None:
    frame, _ = still
    result = _geometric().perceive(frame)
    assert len(result.scene.boxes) >= 3
    assert result.issues == ()


def test_geometric_segmenter_separates_the_boxes(still: tuple[Frame, np.ndarray]) -> None:
    frame, truth = still
    dets = [d for d in GeometricSegmenter().segment(frame) if d.cls == "box"]
    records, n_gt = ap_records(dets, truth, [1, 2, 3, 4])
    ap50, _ = mask_ap(records, n_gt)
    assert ap50 > 0.7


def test_mask_ap_of_the_truth_itself_is_one(still: tuple[Frame, np.ndarray]) -> None:
    _, truth = still
    records, n_gt = ap_records(_truth_dets(truth), truth, [1, 2, 3, 4])
    assert mask_ap(records, n_gt) == (1.0, 1.0)


def _person(rig: Rig) -> SimOperator:
    person = rig.operator
    assert isinstance(person, SimOperator)
    return person


@pytest.mark.parametrize("method", ["fingertip", "ray"])
def test_pointing_at_the_middle_box_is_found(rig: Rig, method: str) -> None:
    p = _geometric()
    scene = p.perceive(rig.camera.read()).scene
    target = min(scene.boxes, key=lambda b: abs(b.position[0] - 0.52) + b.position[2])
    _person(rig).point_at(2)
    try:
        frame = rig.camera.read()
        result = p.perceive(frame)
        pointed = p.point(frame, replace(result, scene=scene), method)  # type: ignore[arg-type]
    finally:
        _person(rig).point_at(None)
    assert pointed.pointing
    if method == "ray":
        assert pointed.box_id == target.id


def test_boxes_the_segmenter_misses_behind_an_arm_are_kept_from_the_last_look(rig: Rig) -> None:
    p = _geometric()
    before = p.perceive(rig.camera.read()).scene
    _person(rig).point_at(1)
    try:
        frame = rig.camera.read()
    finally:
        _person(rig).point_at(None)
    cam = rig.camera
    assert isinstance(cam, SimCamera)
    # A segmenter that sees only the arm: every box is "not made out", but the
    # depth image shows their faces where they were.
    arm_only = [d for d in _truth_dets(cam.truth()) if d.cls == "arm"]
    assert arm_only
    result = p.from_detections(frame, arm_only, previous=before)
    assert sorted(result.scene.ids()) == sorted(before.ids())
    assert all(r.kind == "kept" for r in result.repairs if r.detail.startswith("not made out"))
    held = frozenset({before.ids()[0]})
    moved = p.from_detections(frame, arm_only, previous=before, held=held)
    assert before.ids()[0] not in moved.scene.ids()  # a held box moves with the cup


def test_a_box_that_is_gone_is_not_kept(rig: Rig) -> None:
    p = _geometric()
    before = p.perceive(rig.camera.read()).scene
    ghost = Box(id=99, size=(0.2, 0.2, 0.2), position=(0.52, 0.10, 0.62), color="red")
    with_ghost = before.replace_boxes([*before.boxes, ghost])
    result = p.perceive(rig.camera.read(), previous=with_ghost)
    assert 99 not in result.scene.ids()


def test_cross_check_perceives_with_the_depth_segmenter(still: tuple[Frame, np.ndarray]) -> None:
    frame, _ = still
    p = Perceiver(PerceptionConfig(segmenter=SegmenterConfig(kind="yolo")))
    assert p.perceive(frame).segmenter == "yolo"
    checked = p.perceive(frame, cross_check=True)
    assert checked.segmenter == "geometric"
    assert len(checked.scene.boxes) == len(SCENE.boxes)


def test_a_box_carried_in_front_of_the_shelf_is_not_on_it() -> None:
    with create_rig(RigConfig(), scene=SCENE) as r:
        # YOLO: the depth segmenter does not see a box this far in front at all.
        p = Perceiver(PerceptionConfig(segmenter=SegmenterConfig(kind="yolo")))
        before = p.perceive(r.camera.read()).scene
        assert r.runtime is not None
        world = r.runtime.world
        red = world.body_of(3)  # on the cup, carried 20 cm in front of the shelf
        (x, y, z), quat = world.client.getBasePositionAndOrientation(red)
        world.client.resetBasePositionAndOrientation(red, (x, y - 0.20, z + 0.05), quat)
        on_cup = min(before.boxes, key=lambda b: math.dist(b.position, SCENE.box(3).position))
        carried = p.perceive(r.camera.read(), previous=before, held=frozenset({on_cup.id}))
    assert len(carried.scene.boxes) == len(SCENE.boxes) - 1
    assert on_cup.id not in carried.scene.ids()
    assert not [r for r in carried.repairs if r.kind == "kept"]


def _nearest(scene: Scene, box_id: int) -> Box:
    return min(scene.boxes, key=lambda b: math.dist(b.position, SCENE.box(box_id).position))


def _shift(rig: Rig, box_id: int, dx: float, dy: float = 0.0, dz: float = 0.0) -> None:
    assert rig.runtime is not None
    world = rig.runtime.world
    body = world.body_of(box_id)
    (x, y, z), quat = world.client.getBasePositionAndOrientation(body)
    world.client.resetBasePositionAndOrientation(body, (x + dx, y + dy, z + dz), quat)


def test_a_box_partly_hidden_by_a_carried_box_keeps_its_last_pose() -> None:
    with create_rig(RigConfig(), scene=SCENE) as r:
        p = _geometric()
        before = p.perceive(r.camera.read()).scene
        brown, red = _nearest(before, 1), _nearest(before, 3)
        _shift(r, 3, -0.70, -0.20, 0.05)  # the red box carried across the brown one's left half
        frame = r.camera.read()
        held = frozenset({red.id})
        seen = p.perceive(frame, previous=before, held=held).scene
        naive = Perceiver(
            PerceptionConfig(segmenter=SegmenterConfig(kind="geometric"), partial_hidden_fraction=1)
        ).perceive(frame, previous=before, held=held)
    assert seen.box(brown.id).position == brown.position
    # Without the rule the half that shows puts the centre off by centimetres.
    assert math.dist(naive.scene.box(brown.id).position, brown.position) > 0.03


def test_a_box_that_moved_while_partly_hidden_gets_its_new_pose() -> None:
    with create_rig(RigConfig(), scene=SCENE) as r:
        p = _geometric()
        before = p.perceive(r.camera.read()).scene
        brown, red = _nearest(before, 1), _nearest(before, 3)
        _shift(r, 3, -0.70, -0.20, 0.05)
        _shift(r, 1, -0.05)  # and the brown box slid 5 cm to the left, behind it
        seen = p.perceive(r.camera.read(), previous=before, held=frozenset({red.id})).scene
    # Its right edge, in view, moved: not a partial view of the box where it was.
    now = min(seen.boxes, key=lambda b: math.dist(b.position, brown.position))
    assert now.position != brown.position
    assert now.extent_x()[1] < brown.extent_x()[1] - 0.03


def test_no_arm_in_view_is_not_pointing(still: tuple[Frame, np.ndarray]) -> None:
    frame, _ = still
    p = _geometric()
    pointed = p.point(frame, p.perceive(frame))
    assert not pointed.pointing
    assert pointed.box_id is None
    assert pointed.reason == "no arm in view"


def test_empty_shelf_gives_an_empty_scene() -> None:
    with create_rig(RigConfig(), scene=Scene()) as r:
        frame = r.camera.read()
    result = _geometric().perceive(frame)
    assert result.scene.boxes == ()
    assert not _geometric().point(frame, result).pointing


def test_frame_with_nan_depth_is_a_frame_error(still: tuple[Frame, np.ndarray]) -> None:
    frame, _ = still
    blind = replace(frame, depth_m=np.full_like(frame.depth_m, np.nan))
    with pytest.raises(FrameError, match="NaN everywhere"):
        _geometric().perceive(blind)


def test_frame_without_depth_is_a_frame_error(still: tuple[Frame, np.ndarray]) -> None:
    frame, _ = still
    flat = replace(frame, depth_m=np.zeros((2, 2, 2), dtype=np.float32))
    with pytest.raises(FrameError):
        _geometric().perceive(flat)


def test_partly_missing_depth_still_perceives(still: tuple[Frame, np.ndarray]) -> None:
    frame, _ = still
    holes = frame.depth_m.copy()
    holes[np.random.default_rng(0).random(holes.shape) < 0.05] = np.nan
    result = _geometric().perceive(replace(frame, depth_m=holes))
    assert len(result.scene.boxes) >= 3


def test_missing_weights_are_a_typed_one_line_error(tmp_path: Path) -> None:
    with pytest.raises(WeightsMissingError) as e:
        load_yolo(tmp_path / "nothing.pt")
    assert isinstance(e.value, FileNotFoundError)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("content", [b"", b"not a checkpoint at all", "zip"])
def test_corrupt_weights_are_a_typed_one_line_error(tmp_path: Path, content: object) -> None:
    path = tmp_path / "bad.pt"
    if content == "zip":
        with zipfile.ZipFile(path, "w") as z:
            z.writestr("archive/data.pkl", b"garbage")
    else:
        assert isinstance(content, bytes)
        path.write_bytes(content)
    with pytest.raises(WeightsCorruptError) as e:
        load_yolo(path)
    assert isinstance(e.value, PerceptionError)
    assert "\n" not in str(e.value).strip()


def test_auto_segmenter_falls_back_to_geometric_without_weights(tmp_path: Path) -> None:
    from perception.segment import YoloConfig, make_segmenter

    cfg = SegmenterConfig(kind="auto", yolo=YoloConfig(weights=tmp_path / "none.pt"))
    assert make_segmenter(cfg).name == "geometric"


def test_yolo_labels_are_normalised_polygons(still: tuple[Frame, np.ndarray]) -> None:
    _, truth = still
    lines = yolo_label_lines(truth)
    assert len(lines) == 4
    for line in lines:
        cls, *coords = line.split()
        assert cls == "0"
        values = [float(v) for v in coords]
        assert len(values) % 2 == 0
        assert len(values) >= 6
        assert all(0.0 <= v <= 1.0 for v in values)


def _cut_left(mask: np.ndarray, fraction: float) -> np.ndarray:
    cols = np.nonzero(mask.any(axis=0))[0]
    cut = mask.copy()
    cut[:, : cols[0] + int(fraction * (cols[-1] - cols[0]))] = False
    return cut


@pytest.mark.parametrize("grow", [True, False])
def test_a_mask_cut_short_grows_to_the_face_edge_only_when_growing(
    still: tuple[Frame, np.ndarray], grow: bool
) -> None:
    # The blue box's mask loses its left 30 %, as YOLO's masks of wide boxes sometimes
    # end short of the face; growing over the face's own colour gets the width back,
    # and stops at the rim (the yellow box on top and the neighbours keep their size).
    frame, truth = still
    dets = _truth_dets(truth)
    blue = SCENE.box(2)
    dets = [
        Detection(_cut_left(d.mask, 0.3), d.cls, d.score)
        if d.cls == "box" and (truth[d.mask] == 2).all()
        else d
        for d in dets
    ]
    features = replace(PerceptionConfig().features, grow_delta_e=8.0 if grow else 0.0)
    cfg = PerceptionConfig(segmenter=SegmenterConfig(kind="geometric"), features=features)
    scene = Perceiver(cfg).from_detections(frame, dets).scene
    got = min(
        scene.boxes,
        key=lambda b: abs(b.position[2] - blue.position[2]) + abs(b.position[0] - blue.position[0]),
    )
    if grow:
        assert abs(got.size[0] - blue.size[0]) < 0.012
        for b in scene.boxes:
            t = min(SCENE.boxes, key=lambda t: math.dist(t.position, b.position))
            assert abs(b.size[2] - t.size[2]) < 0.012
    else:
        assert got.size[0] < blue.size[0] - 0.05


def test_a_deep_overlap_up_to_half_the_thinner_box_is_split_at_the_seam() -> None:
    # Box 2 reaches 4.5 cm into box 1 (a face measured too tall): the seam goes halfway
    # and box 3 on top stays where it was measured, instead of the stack being lifted.
    lower = Box(id=1, size=(0.30, 0.25, 0.185), position=(0.3, 0.125, 0.0925))
    upper = Box(id=2, size=(0.20, 0.25, 0.15), position=(0.3, 0.125, 0.14 + 0.075))
    top = Box(id=3, size=(0.20, 0.25, 0.15), position=(0.3, 0.125, 0.29 + 0.075))
    scene, notes = _split_seams(Scene(boxes=(lower, upper, top)), 0.03, 0.5)
    by_id = {b.id: b for b in scene.boxes}
    assert by_id[1].top_z == pytest.approx(0.1625)
    assert by_id[2].bottom_z == pytest.approx(0.1625)
    assert by_id[3].position == pytest.approx(top.position)
    assert by_id[3].size == pytest.approx(top.size)
    assert 2 in [n.box_id for n in notes]
    # Beyond half the thinner box it is not a seam: left to the generic repair.
    _, notes = _split_seams(Scene(boxes=(lower, upper, top)), 0.03, 0.2)
    assert 2 not in [n.box_id for n in notes]


def test_the_robots_own_silhouette_is_where_the_camera_sees_the_arm() -> None:
    from hal.sim.camera import ROBOT_SEGMENT
    from perception.geometry import capsule_mask
    from sim.generator import generate_scene

    scene = generate_scene(3, 8)
    top = max(scene.boxes, key=lambda b: b.top_z)
    with create_rig(RigConfig(), scene=scene) as rig:
        arm, cam = rig.arm, rig.camera
        assert isinstance(cam, SimCamera)
        arm.move_linear(
            Pose((top.position[0], top.extent_y()[0] - 0.15, top.position[2]), TOOL_INTO_SHELF)
        )
        clock = rig.clock
        assert isinstance(clock, SimClock)
        while arm.state().moving:
            clock.advance(0.1)
        frame = cam.read()
        seen = cam.truth() == ROBOT_SEGMENT
        q = np.asarray(arm.state().q_rad)
        mask = capsule_mask(frame, link_capsules(arm.spec().model().frames(q)))
    assert seen.sum() > 2000
    assert (seen & mask).sum() >= 0.97 * seen.sum()  # the silhouette covers what is seen
    assert mask.sum() <= 2.0 * seen.sum()  # and not much more


def test_a_measurement_larger_than_the_shelf_or_yawed_across_it_never_breaks_the_scene() -> None:
    from core.scene import BOUNDS_TOL_M, Shelf
    from perception.features import FaceMeasurement
    from perception.perceive import _to_box

    shelf = Shelf()
    m = FaceMeasurement(
        centre_m=(1.33, 0.30, 0.50),
        face_centre_m=(1.33, 0.0, 0.50),
        width_m=5.718,  # what a person measured as a box once gave
        depth_m=0.30,
        height_m=0.16,
        yaw_deg=-65.3,
        distance_m=1.0,
        depth_source="shelf",
        color="brown",
        color_delta_e=0.0,
        label=False,
        face_px=1000,
        face_mask=np.zeros((2, 2), bool),
    )
    box = _to_box(5, m, shelf)
    x0, x1 = box.extent_x()
    assert x0 >= -BOUNDS_TOL_M
    assert x1 <= shelf.width + BOUNDS_TOL_M
    Scene(shelf=shelf, boxes=(box,))  # valid: no SceneError
