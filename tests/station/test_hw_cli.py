"""`shelfmate hw ...` and `perceive --file` as a user runs them (no camera attached)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("pyrealsense2")


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "station.cli", *args], capture_output=True, text=True, check=False
    )


def test_hw_check_without_a_camera_says_what_to_check() -> None:
    r = _run("hw", "check", "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["cameras"] == []
    assert "udev rules" in data["hint"]


def test_a_simulated_shelf_recorded_and_perceived_through_the_driver(tmp_path: Path) -> None:
    out = tmp_path / "shelf.db3"
    r = _run("hw", "record-sim", "--seed", "2", "--frames", "2", "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    rec = json.loads(r.stdout)
    assert rec["frames"] == 2
    assert Path(rec["calibration"]).is_file()
    direct = _run("perceive", "--seed", "2", "--boxes", "10", "--json")
    played = _run("perceive", "--file", str(out), "--json")
    assert played.returncode == 0, played.stderr
    boxes = json.loads(played.stdout)["scene"]["boxes"]
    assert len(boxes) == len(json.loads(direct.stdout)["scene"]["boxes"])


def test_perceive_a_missing_recording_is_one_line(tmp_path: Path) -> None:
    r = _run("perceive", "--file", str(tmp_path / "none.db3"))
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0
    assert "no recording at" in r.stderr


def test_a_station_dry_run_plays_a_recording_through_the_driver(tmp_path: Path) -> None:
    from hal.realsense.camera import RealSenseCamera
    from station.camera_bench import record_sim
    from station.kiosk.config import config_from_mapping
    from station.kiosk.live import LiveStation

    path = tmp_path / "dry.db3"
    record_sim(path, seed=2, boxes=3, frames=2)
    config = config_from_mapping(
        {"seed": 2, "boxes": 3, "log_dir": "", "camera": {"recording": str(path)}}
    )
    station = LiveStation(config)
    station.start()
    try:
        camera = station.cell.rig.camera
        assert isinstance(camera, RealSenseCamera)
        deadline = time.monotonic() + 30
        seen = camera.read_latest(max_age_s=5.0).seq
        while seen <= 4:  # more frames than recorded: the recording loops
            assert time.monotonic() < deadline, "the recording did not loop"
            time.sleep(0.1)
            seen = camera.read_latest(max_age_s=5.0).seq
    finally:
        station.close()
    with pytest.raises(ValueError, match=r"camera\.recording: no file"):
        config_from_mapping({"camera": {"recording": str(tmp_path / "none.db3")}})
