"""Calibration: the file is validated field by field, and the solvers find known poses."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.calibration import (
    Calibration,
    CalibrationError,
    load,
    perturbed,
    shelf_corners,
    solve_base,
    solve_camera,
)
from core.camera import CameraPose, Intrinsics

TRUE_CAM = CameraPose(eye_m=(0.47, -1.02, 0.83), target_m=(0.52, 0.0, 0.78)).T_shelf_cam()


def _angle_deg(A: np.ndarray, B: np.ndarray) -> float:
    R = A[:3, :3] @ B[:3, :3].T
    return math.degrees(math.acos(max(-1.0, min(1.0, (float(np.trace(R)) - 1) / 2))))


def _seen(k: Intrinsics, P: np.ndarray, T: np.ndarray) -> np.ndarray:
    p_cam = (np.linalg.inv(T) @ np.c_[P, np.ones(len(P))].T).T[:, :3]
    return k.project_points(p_cam)


def test_a_calibration_file_round_trips(tmp_path: Path) -> None:
    k = Intrinsics(model="inverse_brown_conrady", coeffs=(-0.05, 0.06, 0.0, 0.0, -0.02))
    cal = Calibration(T_shelf_cam=tuple(map(tuple, TRUE_CAM)), intrinsics=k)
    cal = cal.with_base(perturbed(cal.T_base, 0.002, 0.1, np.random.default_rng(1)), {}, "x")
    cal.save(tmp_path / "c.json")
    back = load(tmp_path / "c.json")
    assert back == cal
    assert back.intrinsics.model == "inverse_brown_conrady"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.pop("T_shelf_base"), r"calibration.T_shelf_base is missing"),
        (lambda d: d.update(version=2), r"calibration.version 2 is not supported"),
        (lambda d: d.update(colour="red"), r"calibration.colour is not a field"),
        (lambda d: d["T_shelf_cam"][1].__setitem__(3, "far"), r"T_shelf_cam\[1\]\[3\] must be"),
        (lambda d: d["T_shelf_cam"].pop(), r"T_shelf_cam must be a 4x4 matrix"),
        (lambda d: d["T_shelf_base"][0].__setitem__(0, 2.0), r"T_shelf_base: the rotation is not"),
        (lambda d: d.update(tcp_offset_m=[0, 0]), r"tcp_offset_m must be a list of 3 numbers"),
        (lambda d: d["intrinsics"].update(model="fisheye"), r"intrinsics: .*'fisheye' is unknown"),
    ],
)
def test_a_bad_calibration_names_the_field(tmp_path: Path, change: object, message: str) -> None:
    data = Calibration(T_shelf_cam=tuple(map(tuple, TRUE_CAM))).to_dict()
    change(data)  # type: ignore[operator]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(CalibrationError, match=message):
        load(path)


@pytest.mark.parametrize("model", ["none", "brown_conrady", "inverse_brown_conrady"])
def test_the_camera_pose_is_found_from_shelf_corners(model: str) -> None:
    coeffs = (0.0,) * 5 if model == "none" else (-0.06, 0.07, 0.0005, -0.0003, -0.02)
    k = Intrinsics(model=model, coeffs=coeffs)
    P = shelf_corners(1.0, (0.0, 0.4, 0.8, 1.2), 1.6)
    exact = solve_camera(P, _seen(k, P, TRUE_CAM), k)
    assert np.allclose(exact.T, TRUE_CAM, atol=1e-6)
    assert exact.rms < 1e-4
    noisy_uv = _seen(k, P, TRUE_CAM) + np.random.default_rng(0).normal(0, 0.5, (len(P), 2))
    noisy = solve_camera(P, noisy_uv, k)
    assert np.linalg.norm(noisy.T[:3, 3] - TRUE_CAM[:3, 3]) < 0.008
    assert _angle_deg(noisy.T, TRUE_CAM) < 0.4
    assert 0.2 < noisy.rms < 1.0


def test_the_arm_base_is_found_from_touched_points() -> None:
    T = perturbed(np.eye(4), 0.3, 20.0, np.random.default_rng(4))
    P = np.array([[x, 0.0, z] for x in (0.1, 0.5, 0.9) for z in (0.3, 1.1)])
    tcp = (np.linalg.inv(T) @ np.c_[P, np.ones(len(P))].T).T[:, :3]
    solved = solve_base(P, tcp)
    assert np.allclose(solved.T, T, atol=1e-9)
    with pytest.raises(CalibrationError, match="not on a line"):
        solve_base(P[:2], tcp[:2])


def test_calibrate_cli_writes_both_parts_and_refuses_bad_points(tmp_path: Path) -> None:
    P = shelf_corners(1.0, (0.0, 0.8), 1.6)
    uv = _seen(Intrinsics(), P, TRUE_CAM)
    points = {"points": [{"shelf_m": list(p), "px": list(u)} for p, u in zip(P, uv, strict=True)]}
    (tmp_path / "cam.json").write_text(json.dumps(points))
    out = tmp_path / "cal.json"
    cmd = [sys.executable, "-m", "station.cli", "calibrate"]
    r = subprocess.run(
        [*cmd, "camera", "--points", str(tmp_path / "cam.json"), "--out", str(out), "--json"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["rms"] < 0.01
    r = subprocess.run(
        [*cmd, "arm", "--sim", "--calibration", str(out), "--json"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    arm = json.loads(r.stdout)
    assert arm["truth_error_mm"] < 3.0
    r = subprocess.run(
        [*cmd, "camera", "--sim", "--seed", "5", "--out", str(tmp_path / "sim.json"), "--json"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    cam = json.loads(r.stdout)
    assert cam["truth_error_mm"] < 8.0
    assert cam["truth_error_deg"] < 0.4
    cal = load(out)
    assert np.allclose(cal.T_cam, TRUE_CAM, atol=1e-5)  # the camera part was kept
    assert set(cal.residuals) == {"camera_px", "arm_mm"}
    points["points"][2]["px"] = [1.0]
    (tmp_path / "bad.json").write_text(json.dumps(points))
    r = subprocess.run(
        [*cmd, "camera", "--points", str(tmp_path / "bad.json")],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0
    assert "points[2].px must be 2 numbers" in r.stderr


def test_the_station_loads_its_calibration_and_the_simulated_cell_believes_it(
    tmp_path: Path,
) -> None:
    from hal.errors import ConfigError
    from hal.factory import create_rig
    from sim.generator import generate_scene
    from station.kiosk.config import config_from_mapping
    from station.kiosk.live import LiveStation

    cal = Calibration(T_shelf_cam=tuple(map(tuple, TRUE_CAM)))
    base = cal.T_base.copy()
    base[:3, 3] += (0.004, -0.002, 0.001)
    cal = cal.with_base(base, {"arm_mm": 0.7}, "test")
    cal.save(tmp_path / "cal.json")
    config = config_from_mapping({"calibration": str(tmp_path / "cal.json")})
    with create_rig(LiveStation(config)._rig_config(), scene=generate_scene(2, 3)) as rig:
        assert np.allclose(rig.camera.read().T_shelf_cam, TRUE_CAM)
        assert np.allclose(rig.arm.spec().base_m, base[:3, 3])
    (tmp_path / "bad.json").write_text('{"version": 1}')
    with pytest.raises(ConfigError, match=r"calibration: calibration\.T_shelf_cam is missing"):
        config_from_mapping({"calibration": str(tmp_path / "bad.json")})
