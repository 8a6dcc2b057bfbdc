"""The committed YOLO11n-seg weights load offline from the package and find the boxes."""

from __future__ import annotations

import json
import socket

import pytest

from core.scene import Box, Scene
from hal.factory import RigConfig, create_rig
from hal.sim.camera import SimCamera
from perception.segment import DEFAULT_WEIGHTS, YoloSegmenter, load_yolo

SCENE = Scene(
    boxes=(
        Box(id=1, size=(0.23, 0.31, 0.25), position=(0.20, 0.155, 0.125), color="brown"),
        Box(id=2, size=(0.30, 0.25, 0.20), position=(0.52, 0.13, 0.10), color="blue", label=True),
        Box(id=3, size=(0.20, 0.20, 0.20), position=(0.52, 0.10, 0.30), color="red"),
    )
)


def test_weights_ship_in_the_package_with_their_metadata() -> None:
    assert DEFAULT_WEIGHTS.is_file()
    assert DEFAULT_WEIGHTS.stat().st_size <= 10_000_000
    meta = json.loads(DEFAULT_WEIGHTS.with_suffix(".json").read_text())
    assert meta["classes"] == ["box", "arm"]


def test_weights_load_with_the_network_closed(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kwargs: object) -> None:
        raise OSError("network access during weights loading")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket, "getaddrinfo", refuse)
    model = load_yolo(DEFAULT_WEIGHTS)
    assert model.names == {0: "box", 1: "arm"}


def test_yolo_segmenter_finds_the_boxes_of_a_rendered_frame() -> None:
    with create_rig(RigConfig(), scene=SCENE) as rig:
        cam = rig.camera
        assert isinstance(cam, SimCamera)
        frame = cam.read()
        truth = cam.truth().copy()
    dets = [d for d in YoloSegmenter().segment(frame) if d.cls == "box" and d.score >= 0.4]
    for box_id in (1, 2, 3):
        gt = truth == box_id
        best_iou = max(float((d.mask & gt).sum() / (d.mask | gt).sum()) for d in dets)
        assert best_iou > 0.7, f"box {box_id}: best mask IoU {best_iou:.2f}"


def test_perceived_scene_from_yolo_masks_has_the_three_boxes() -> None:
    from perception.perceive import Perceiver, PerceptionConfig
    from perception.segment import SegmenterConfig

    with create_rig(RigConfig(), scene=SCENE) as rig:
        frame = rig.camera.read()
    perceiver = Perceiver(PerceptionConfig(segmenter=SegmenterConfig(kind="yolo")))
    scene = perceiver.perceive(frame).scene
    assert sorted(b.color for b in scene.boxes) == ["blue", "brown", "red"]
