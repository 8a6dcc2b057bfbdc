"""`shelfmate calibrate`: solve where the camera and the arm stand, and write the file.

- ``calibrate camera --points FILE``: T_shelf_cam from shelf points seen at pixels
  (``{"points": [{"shelf_m": [x, y, z], "px": [u, v]}, ...]}``, at least 4, e.g. the
  front corners of the boards, as :func:`core.calibration.shelf_corners` lists them);
  the intrinsics come from ``--calibration`` (a camera's own) or the default.
  The shelf's front plane gives them: board and top corners, marks on the side
  panels' front edges (core.calibration.shelf_corners).
- ``calibrate arm --points FILE``: T_shelf_base from points the cup touched
  (``{"points": [{"shelf_m": [x, y, z], "tcp_base_m": [x, y, z]}, ...]}``, at least 3).
- ``--sim``: the same on the simulated cell, with the clicks / touches made there
  (corner pixels projected through the true camera pose with ``--noise-px`` of
  clicking error; touches by the true arm with ``--noise-mm`` of jogging error):
  the result is compared with the truth.
- ``calibrate show FILE``: print a calibration file (validated).

Writes ``--out`` (default: the ``--calibration`` file, else calibration.json),
keeping the other part of an existing calibration.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from core.calibration import (
    Calibration,
    CalibrationError,
    Solved,
    as_rows,
    load,
    shelf_corners,
    solve_base,
    solve_camera,
)
from core.camera import CameraPose


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    c = sub.add_parser("calibrate", help="solve the camera's and the arm's pose on the shelf")
    what = c.add_subparsers(dest="what", required=True)
    for name, helptext in (
        ("camera", "T_shelf_cam from shelf points seen at pixels"),
        ("arm", "T_shelf_base from points the cup touched"),
    ):
        p = what.add_parser(name, help=helptext)
        src = p.add_mutually_exclusive_group(required=True)
        src.add_argument("--points", help="JSON file of point pairs")
        src.add_argument("--sim", action="store_true", help="on the simulated cell")
        p.add_argument("--seed", type=int, default=0, help="the simulated cell's seed (--sim)")
        p.add_argument("--noise-px", type=float, default=0.5, help="clicking error (--sim)")
        p.add_argument("--noise-mm", type=float, default=0.5, help="jogging error (--sim)")
        p.add_argument("--calibration", help="start from this calibration file")
        p.add_argument("--out", help="file to write (default: --calibration or calibration.json)")
        p.add_argument("--json", action="store_true", help="print one JSON object")
        p.set_defaults(func=run)
    s = what.add_parser("show", help="print a calibration file")
    s.add_argument("file")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    if args.what == "show":
        shown = load(Path(args.file)).to_dict()
        if not args.json:
            print(json.dumps(shown, indent=2))
        return shown
    base = load(Path(args.calibration)) if args.calibration else None
    if args.what == "camera":
        result, calibration = _camera(args, base)
    else:
        result, calibration = _arm(args, base)
    out = Path(args.out or args.calibration or "calibration.json")
    calibration.save(out)
    result["file"] = str(out)
    if not args.json:
        print(
            f"{args.what}: {result['points']} points, residual RMS {result['rms']:.2f} "
            f"{result['unit']} (worst {result['worst']:.2f}); wrote {out}"
        )
        if "truth_error_mm" in result:
            print(
                f"  against the simulated truth: {result['truth_error_mm']:.2f} mm, "
                f"{result['truth_error_deg']:.3f} deg"
            )
    return result


def _read_points(path: str, keys: tuple[str, str]) -> tuple[np.ndarray, np.ndarray]:
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise CalibrationError(f"{path} is not JSON: {e.msg} at line {e.lineno}") from e
    points = data.get("points") if isinstance(data, dict) else None
    if not isinstance(points, list) or not points:
        raise CalibrationError(f"{path}: 'points' must be a non-empty list")
    cols: list[list[list[float]]] = [[], []]
    for i, p in enumerate(points):
        for j, key in enumerate(keys):
            n = 2 if key == "px" else 3
            cols[j].append(_numbers(p.get(key) if isinstance(p, dict) else None, n, path, i, key))
    return np.array(cols[0]), np.array(cols[1])


def _numbers(v: object, n: int, path: str, i: int, key: str) -> list[float]:
    if not isinstance(v, list) or len(v) != n:
        raise CalibrationError(f"{path}: points[{i}].{key} must be {n} numbers")
    out = []
    for x in v:
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise CalibrationError(f"{path}: points[{i}].{key} must be {n} numbers")
        out.append(float(x))
    return out


def _summary(solved: Solved, n: int) -> dict[str, Any]:
    return {
        "points": n,
        "rms": round(solved.rms, 3),
        "worst": round(solved.worst, 3),
        "unit": solved.unit,
        "T": [[round(float(v), 6) for v in row] for row in solved.T],
    }


def _pose_error(T: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    d_mm = float(np.linalg.norm(T[:3, 3] - T_true[:3, 3])) * 1000
    R = T[:3, :3] @ T_true[:3, :3].T
    angle = math.degrees(math.acos(max(-1.0, min(1.0, (float(np.trace(R)) - 1) / 2))))
    return d_mm, angle


def _camera(
    args: argparse.Namespace, base: Calibration | None
) -> tuple[dict[str, Any], Calibration]:
    intrinsics = base.intrinsics if base is not None else None
    truth = None
    if args.sim:
        from core.camera import Intrinsics
        from core.scene import Shelf

        k = intrinsics or Intrinsics()
        shelf = Shelf()  # the simulated cell's shelf
        P = shelf_corners(shelf.width, shelf.boards, shelf.height, side_marks=3)
        truth = CameraPose().T_shelf_cam()
        p_cam = (np.linalg.inv(truth) @ np.c_[P, np.ones(len(P))].T).T[:, :3]
        rng = np.random.default_rng(args.seed)
        uv = k.project_points(p_cam) + rng.normal(0.0, args.noise_px, (len(P), 2))
        source = f"simulated clicks on {len(P)} shelf corners, {args.noise_px} px"
    else:
        from core.camera import Intrinsics

        k = intrinsics or Intrinsics()
        P, uv = _read_points(args.points, ("shelf_m", "px"))
        source = f"{len(P)} points from {args.points}"
    solved = solve_camera(P, uv, k)
    result = _summary(solved, len(P))
    if truth is not None:
        result["truth_error_mm"], result["truth_error_deg"] = _pose_error(solved.T, truth)
    start = base or Calibration(T_shelf_cam=as_rows(solved.T), intrinsics=k)
    calibration = start.with_camera(solved.T, {"camera_px": solved.rms}, source)
    return result, calibration


def _arm(args: argparse.Namespace, base: Calibration | None) -> tuple[dict[str, Any], Calibration]:
    truth = None
    if args.sim:
        from hal.sim.arm import SimArmConfig, true_base

        truth = true_base(SimArmConfig(seed=args.seed))
        # Marks on the shelf's front edge and side panels the cup can reach.
        P = np.array(
            [[x, 0.0, z] for x in (0.15, 0.5, 0.85) for z in (0.30, 0.75, 1.20)], dtype=np.float64
        )
        rng = np.random.default_rng(args.seed)
        tcp_base = (np.linalg.inv(truth) @ np.c_[P, np.ones(len(P))].T).T[:, :3]
        tcp_base += rng.normal(0.0, args.noise_mm / 1000.0, tcp_base.shape)
        source = f"simulated touches of {len(P)} marks, {args.noise_mm} mm"
    else:
        P, tcp_base = _read_points(args.points, ("shelf_m", "tcp_base_m"))
        source = f"{len(P)} points from {args.points}"
    solved = solve_base(P, tcp_base)
    result = _summary(solved, len(P))
    if truth is not None:
        result["truth_error_mm"], result["truth_error_deg"] = _pose_error(solved.T, truth)
    start = base or Calibration(T_shelf_cam=as_rows(CameraPose().T_shelf_cam()))
    calibration = start.with_base(solved.T, {"arm_mm": solved.rms}, source)
    return result, calibration
