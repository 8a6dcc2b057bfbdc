"""`shelfmate world` as a user runs it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2

from core.scene import Scene


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "station.cli", *args], capture_output=True, text=True, check=False
    )


def test_world_writes_a_scene_and_a_png(tmp_path: Path) -> None:
    out, png = tmp_path / "scene.json", tmp_path / "view.png"
    r = _run("world", "--seed", "2", "--boxes", "9", "--out", str(out), "--png", str(png))
    assert r.returncode == 0, r.stderr
    assert f"scene: {out}" in r.stdout
    assert len(Scene.load(out).boxes) == 9
    img = cv2.imread(str(png))
    assert img is not None
    assert img.shape == (640, 480, 3)
    assert img.std() > 20  # a picture, not a blank


def test_world_json_is_one_object_on_stdout(tmp_path: Path) -> None:
    r = _run("world", "--seed", "1", "--boxes", "4", "--out", str(tmp_path / "s.json"), "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["boxes"] == 4
    assert data["scene"] == str(tmp_path / "s.json")


def test_bad_input_is_one_line_and_non_zero(tmp_path: Path) -> None:
    r = _run("world", "--boxes", "99", "--out", str(tmp_path / "s.json"))
    assert r.returncode == 2
    assert (
        r.stderr.strip().splitlines()[-1] == "shelfmate world: n_boxes must be within 1-40, got 99"
    )
    assert r.stdout == ""
