"""A box the segmenter misses in plain view: the depth image still shows it."""

from __future__ import annotations

import numpy as np
import pytest

from core.frames import Frame
from core.scene import Box, Scene
from hal.factory import RigConfig, create_rig
from perception.coverage import unexplained_px
from perception.geometry import project
from perception.perceive import Perceiver, PerceptionConfig
from perception.segment import Detection, GeometricSegmenter

#: A narrower brown box on a wide brown one, their fronts 1 cm apart, and two others.
STACKED = Scene(
    boxes=(
        Box(id=1, size=(0.2, 0.2, 0.2), position=(0.13, 0.10, 0.10), color="red"),
        Box(id=2, size=(0.5, 0.17, 0.17), position=(0.62, 0.098, 0.085)),
        Box(id=3, size=(0.4, 0.25, 0.14), position=(0.59, 0.127, 0.24)),
        Box(id=4, size=(0.2, 0.2, 0.2), position=(0.13, 0.10, 0.30), color="white"),
    )
)
UPPER = STACKED.box(3)


@pytest.fixture(scope="module")
def frame() -> Frame:
    with create_rig(RigConfig(), scene=STACKED) as rig:
        return rig.camera.read()


class _MissesOne:
    """The depth segmenter, but the mask over ``box``'s front is dropped: a segmenter
    that missed a box in plain view."""

    name = "misses-one"

    def __init__(self, box: Box) -> None:
        self.inner = GeometricSegmenter()
        self.box = box

    def segment(self, frame: Frame) -> list[Detection]:
        x, y, z = self.box.position
        u, v = project(frame, np.array([x, y - self.box.size[1] / 2, z]))[0]
        return [d for d in self.inner.segment(frame) if not d.mask[round(v), round(u)]]


def _perceived(frame: Frame, segmenter: _MissesOne, max_px: int = 6000) -> Scene:
    config = PerceptionConfig(unexplained_max_px=max_px)
    return Perceiver(config, segmenter=segmenter).perceive(frame).scene


def _has(scene: Scene, box: Box) -> bool:
    return any(np.linalg.norm(np.subtract(b.position, box.position)) < 0.04 for b in scene.boxes)


def test_the_true_boxes_leave_nothing_of_the_shelf_unexplained(frame: Frame) -> None:
    perceived = Perceiver(segmenter=GeometricSegmenter()).perceive(frame)
    assert unexplained_px(perceived.points, STACKED) < 1000


def test_a_missing_box_leaves_a_patch_of_its_size_unexplained(frame: Frame) -> None:
    points = Perceiver(segmenter=GeometricSegmenter()).perceive(frame).points
    without = STACKED.replace_boxes([b for b in STACKED.boxes if b.id != UPPER.id])
    assert unexplained_px(points, without) > PerceptionConfig().unexplained_max_px


def test_a_box_the_segmenter_missed_is_found_by_the_depth_segmenter(frame: Frame) -> None:
    misses = _MissesOne(UPPER)
    assert not _has(_perceived(frame, misses, max_px=0), UPPER)  # the premise, unchecked
    perceived = Perceiver(PerceptionConfig(), segmenter=misses).perceive(frame)
    assert _has(perceived.scene, UPPER)
    assert perceived.segmenter == "geometric"
    assert any("left" in n and "in no box" in n for n in perceived.notes)
    assert perceived.to_json()["corrections"][0] == perceived.notes[0]
