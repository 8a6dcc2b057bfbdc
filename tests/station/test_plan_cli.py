"""`shelfmate plan` as a user runs it: JSON keys, and one-line errors for bad scenes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from core.scene import Box, Scene


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "station.cli", *args], capture_output=True, text=True, check=False
    )


def _column(tmp_path: Path) -> Path:
    boxes = tuple(
        Box(id=i + 1, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.1 + 0.2 * i)) for i in range(3)
    )
    extra = Box(id=4, size=(0.2, 0.2, 0.2), position=(0.75, 0.1, 0.1))
    return Scene(boxes=(*boxes, extra)).save(tmp_path / "column.json")


def test_plan_target_prints_the_issue_keys(tmp_path: Path) -> None:
    r = _run("plan", str(_column(tmp_path)), "--target", "1", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert {"target", "dependencies", "sequence", "support_candidates", "seconds"} <= out.keys()
    assert out["sequence"] == [3, 2, 1]
    assert out["dependencies"]["3"] == [1, 2]
    assert out["support_candidates"][0] == 2  # hold the box on the target, and the column stays


def test_plan_clear_prints_schedule_and_comparisons(tmp_path: Path) -> None:
    r = _run("plan", str(_column(tmp_path)), "--clear", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    keys = {"sequence", "robot_tasks", "human_tasks", "schedule", "makespan_s"}
    keys |= {"paper_allocation_makespan_s", "robot_only_s", "human_only_s"}
    assert keys <= out.keys()
    assert sorted(out["robot_tasks"] + out["human_tasks"]) == [1, 2, 3, 4]
    assert out["makespan_s"] <= out["human_only_s"]


def test_a_malformed_scene_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    shelf = {"width": 1.0, "depth": 0.3, "height": 1.6, "boards": [0.0]}
    bad.write_text(json.dumps({"version": 1, "shelf": shelf, "boxes": [{"id": 1}]}))
    r = _run("plan", str(bad), "--target", "1")
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0
    assert "boxes[0].size is missing" in r.stderr


def test_an_unstable_scene_gets_a_message_not_a_plan(tmp_path: Path) -> None:
    tipping = Scene(
        boxes=(
            Box(id=1, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.1)),
            Box(id=2, size=(0.2, 0.2, 0.2), position=(0.46, 0.1, 0.3)),
        )
    ).save(tmp_path / "tipping.json")
    r = _run("plan", str(tipping), "--clear")
    assert r.returncode == 2
    assert "not stable" in r.stderr
    assert r.stdout == ""


def test_an_unknown_target_names_the_boxes(tmp_path: Path) -> None:
    r = _run("plan", str(_column(tmp_path)), "--target", "9")
    assert r.returncode == 2
    assert "no box 9" in r.stderr


def test_boxes_that_hold_each_other_up_get_a_plan_with_a_hold(tmp_path: Path) -> None:
    # A lever on box 1, balanced by box 3 standing on its far end: each holds the other up.
    scene = Scene(
        boxes=(
            Box(id=1, size=(0.2, 0.2, 0.2), position=(0.3, 0.1, 0.1)),
            Box(id=2, size=(0.36, 0.2, 0.04), position=(0.46, 0.1, 0.22)),
            Box(id=3, size=(0.16, 0.2, 0.30), position=(0.34, 0.1, 0.39)),
        )
    ).save(tmp_path / "lever.json")
    r = _run("plan", str(scene), "--target", "2", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    (hold,) = out["holds"]
    assert set(hold["group"]) == {2, 3}
    assert set(out["sequence"]) == {2, 3}
    assert out["sequence"][-1] == hold["box"]  # the holder takes the held box away last
    r = _run("plan", str(scene), "--clear")
    assert r.returncode == 0, r.stderr
    assert "holds box" in r.stdout
