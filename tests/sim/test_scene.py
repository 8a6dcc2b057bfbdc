"""Scene format v1: validation names the bad field; save/load round-trips exactly."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from core.scene import Box, Scene, SceneError

GOOD: dict[str, Any] = {
    "version": 1,
    "shelf": {"width": 1.0, "depth": 0.30, "height": 1.60, "boards": [0.0]},
    "boxes": [
        {
            "id": 1,
            "size": [0.23, 0.31, 0.25],
            "position": [0.14, 0.155, 0.125],
            "yaw_deg": 0.0,
            "color": "brown",
            "label": False,
        },
        {
            "id": 4,
            "size": [0.2, 0.2, 0.2],
            "position": [0.5, 0.1, 0.1],
            "yaw_deg": 3.5,
            "color": "blue",
            "label": True,
        },
    ],
}


def _with(path: str, value: object) -> dict[str, Any]:
    d = copy.deepcopy(GOOD)
    target: Any = d
    keys = path.split(".")
    for k in keys[:-1]:
        target = target[int(k)] if k.isdigit() else target[k]
    last = keys[-1]
    if value is _DELETE:
        del target[last]
    elif last.isdigit():
        target[int(last)] = value
    else:
        target[last] = value
    return d


_DELETE = object()


def test_the_issue_example_loads() -> None:
    scene = Scene.from_dict(GOOD)
    assert scene.ids() == [1, 4]
    assert scene.box(4).label is True


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        ("boxes.1.size.1", 0.0, "boxes[1].size[1] must be > 0"),
        ("boxes.0.size.2", -0.1, "boxes[0].size[2] must be > 0"),
        ("boxes.0.size", [0.2, 0.2], "boxes[0].size must be a list of 3 numbers"),
        ("boxes.0.position.0", "left", "boxes[0].position[0] must be a number"),
        ("boxes.0.position.2", float("nan"), "boxes[0].position[2] must be finite"),
        ("boxes.1.color", "purple", "boxes[1].color 'purple' is not one of"),
        ("boxes.1.label", "yes", "boxes[1].label must be true or false"),
        ("boxes.0.id", 0, "boxes[0].id must be a positive integer"),
        ("boxes.0.id", True, "boxes[0].id must be a positive integer"),
        ("boxes.0.id", 4, "boxes[1].id 4 duplicates boxes[0].id"),
        ("boxes.0.yaw_deg", 400.0, "boxes[0].yaw_deg must be within [-180, 180]"),
        ("boxes.0.colour", "red", "boxes[0]: unknown field 'colour'"),
        ("boxes.0.size", _DELETE, "boxes[0].size is missing"),
        ("shelf.width", -1.0, "shelf.width must be > 0"),
        ("shelf.boards", [0.1], "shelf.boards[0] must be 0.0"),
        ("shelf.boards", [0.0, 0.8, 0.5], "shelf.boards[2] must be above shelf.boards[1]"),
        ("version", 2, "unsupported scene version 2"),
        ("boxes", {}, "boxes must be a list"),
        ("boxes.0.position.0", 0.95, "boxes[0] (id 1) lies outside the shelf: its right side"),
        ("boxes.0.position.0", 0.05, "boxes[0] (id 1) lies outside the shelf: its left side"),
        ("boxes.0.position.2", 1.55, "its top is at z=1.675 m, above the shelf's height"),
        ("boxes.0.position.2", 0.05, "its bottom is at z=-0.075 m, below the lowest board"),
        ("boxes.0.position.1", 0.40, "its centre is at y=0.400 m, off the boards"),
    ],
)
def test_invalid_scene_names_the_field(path: str, value: object, message: str) -> None:
    with pytest.raises(SceneError, match=_escape(message)):
        Scene.from_dict(_with(path, value))


def _escape(s: str) -> str:
    import re

    return re.escape(s)


def test_save_load_round_trips_exactly(tmp_path: Path) -> None:
    scene = Scene.from_dict(GOOD)
    path = scene.save(tmp_path / "s.json")
    again = Scene.load(path)
    assert again == scene
    assert again.dumps() == path.read_text()
    assert json.loads(path.read_text()) == GOOD


def test_not_json_and_missing_files_are_scene_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(SceneError, match="not JSON"):
        Scene.load(bad)
    with pytest.raises(SceneError, match="cannot read scene file"):
        Scene.load(tmp_path / "missing.json")


def test_scenes_built_in_code_are_validated_too() -> None:
    with pytest.raises(SceneError, match="outside the shelf"):
        Scene(boxes=(Box(id=1, size=(0.2, 0.2, 0.2), position=(1.5, 0.1, 0.1)),))


def test_box_lookup_names_the_ids_present() -> None:
    with pytest.raises(KeyError, match=r"no box 9 in the scene \(ids: \[1, 4\]\)"):
        Scene.from_dict(GOOD).box(9)
