"""Calibration of a cell: where the camera and the arm stand in the shelf frame.

A calibration file (JSON, ``"version": 1``) holds:

- ``T_shelf_cam``: 4x4 pose of the camera's optical frame (x right, y down, z forward)
  in the shelf frame;
- ``intrinsics``: the camera's pinhole and lens distortion (:class:`Intrinsics`);
- ``T_shelf_base``: 4x4 pose of the arm's base frame in the shelf frame;
- ``tcp_offset_m``: the suction cup's tip in the arm's flange frame (x, y, z);
- ``residuals``: what the solve left (``camera_px``, ``camera_mm``, ``arm_mm``: RMS),
  and ``source``: how each part was obtained (free text, e.g. the command line).

Positions are metres. :func:`load` validates every field and names the bad one
(``calibration.T_shelf_cam[1][3] must be a number``); rotations must be proper
(orthonormal, determinant +1, within 1e-6).

Solvers: :func:`solve_camera` (T_shelf_cam from shelf points seen at pixels: a
PnP solve with OpenCV, then the reprojection residual) and :func:`solve_base`
(T_shelf_base from points the cup touched: the least-squares rigid transform of
Kabsch and Umeyama, then the residual).

Errors::

    ValueError
    └── CalibrationError     a bad file or field (named), or points that cannot be solved
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from core.camera import Intrinsics

FloatArray = npt.NDArray[np.float64]
CALIBRATION_VERSION = 1
_KEYS = ("version", "T_shelf_cam", "intrinsics", "T_shelf_base", "tcp_offset_m", "residuals")
_OPTIONAL = ("source",)


class CalibrationError(ValueError):
    """A calibration that cannot be used; the message names the field or the problem."""


@dataclass(frozen=True, kw_only=True)
class Calibration:
    """The cell's geometry as measured (defaults: the simulated cell's design)."""

    T_shelf_cam: tuple[tuple[float, ...], ...]
    intrinsics: Intrinsics = field(default_factory=Intrinsics)
    T_shelf_base: tuple[tuple[float, ...], ...] = (
        (1.0, 0.0, 0.0, 0.5),
        (0.0, 1.0, 0.0, -0.95),
        (0.0, 0.0, 1.0, 0.40),
        (0.0, 0.0, 0.0, 1.0),
    )
    tcp_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    residuals: Mapping[str, float] = field(default_factory=dict)
    source: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _check_pose(self.T_shelf_cam, "calibration.T_shelf_cam")
        _check_pose(self.T_shelf_base, "calibration.T_shelf_base")

    @property
    def T_cam(self) -> FloatArray:
        return np.array(self.T_shelf_cam, dtype=np.float64)

    @property
    def T_base(self) -> FloatArray:
        return np.array(self.T_shelf_base, dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        return {
            "version": CALIBRATION_VERSION,
            "T_shelf_cam": [list(r) for r in self.T_shelf_cam],
            "intrinsics": self.intrinsics.to_dict(),
            "T_shelf_base": [list(r) for r in self.T_shelf_base],
            "tcp_offset_m": list(self.tcp_offset_m),
            "residuals": dict(self.residuals),
            "source": dict(self.source),
        }

    def save(self, path: Path) -> None:
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")

    def with_camera(
        self, T_shelf_cam: FloatArray, residuals: Mapping[str, float], source: str
    ) -> Calibration:
        return replace(
            self,
            T_shelf_cam=as_rows(T_shelf_cam),
            residuals={**self.residuals, **residuals},
            source={**self.source, "camera": source},
        )

    def with_base(
        self, T_shelf_base: FloatArray, residuals: Mapping[str, float], source: str
    ) -> Calibration:
        return replace(
            self,
            T_shelf_base=as_rows(T_shelf_base),
            residuals={**self.residuals, **residuals},
            source={**self.source, "arm": source},
        )


def as_rows(T: npt.ArrayLike) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in np.asarray(T, dtype=np.float64))


# --- reading ---------------------------------------------------------------------------


def load(path: Path) -> Calibration:
    """Read and validate a calibration file.

    Raises:
        CalibrationError: the file is missing or not JSON, or a field is wrong (named).
    """
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as e:
        raise CalibrationError(f"cannot read calibration file {path}: {e.strerror}") from e
    except json.JSONDecodeError as e:
        raise CalibrationError(f"{path} is not JSON: {e.msg} at line {e.lineno}") from e
    return from_dict(data)


def from_dict(data: object) -> Calibration:
    if not isinstance(data, Mapping):
        raise CalibrationError("calibration must be a JSON object")
    unknown = sorted(set(data) - set(_KEYS) - set(_OPTIONAL))
    if unknown:
        raise CalibrationError(f"calibration.{unknown[0]} is not a field (fields: {_KEYS})")
    missing = [k for k in _KEYS if k not in data]
    if missing:
        raise CalibrationError(f"calibration.{missing[0]} is missing")
    if data["version"] != CALIBRATION_VERSION:
        raise CalibrationError(
            f"calibration.version {data['version']!r} is not supported (this is version "
            f"{CALIBRATION_VERSION})"
        )
    try:
        intrinsics = Intrinsics.from_dict(_mapping(data["intrinsics"], "calibration.intrinsics"))
    except (TypeError, ValueError) as e:
        raise CalibrationError(f"calibration.intrinsics: {e}") from e
    residuals = _mapping(data["residuals"], "calibration.residuals")
    source = _mapping(data.get("source", {}), "calibration.source")
    return Calibration(
        T_shelf_cam=_matrix(data["T_shelf_cam"], "calibration.T_shelf_cam"),
        intrinsics=intrinsics,
        T_shelf_base=_matrix(data["T_shelf_base"], "calibration.T_shelf_base"),
        tcp_offset_m=_vector3(data["tcp_offset_m"], "calibration.tcp_offset_m"),
        residuals={str(k): _number(v, f"calibration.residuals.{k}") for k, v in residuals.items()},
        source={str(k): str(v) for k, v in source.items()},
    )


def _mapping(value: object, path: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise CalibrationError(f"{path} must be an object")
    return value


def _number(value: object, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise CalibrationError(f"{path} must be a finite number, got {value!r}")
    return float(value)


def _vector3(value: object, path: str) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise CalibrationError(f"{path} must be a list of 3 numbers")
    x, y, z = (_number(v, f"{path}[{i}]") for i, v in enumerate(value))
    return (x, y, z)


def _matrix(value: object, path: str) -> tuple[tuple[float, ...], ...]:
    if not isinstance(value, list) or len(value) != 4:
        raise CalibrationError(f"{path} must be a 4x4 matrix (a list of 4 rows)")
    rows = []
    for i, row in enumerate(value):
        if not isinstance(row, list) or len(row) != 4:
            raise CalibrationError(f"{path}[{i}] must be a row of 4 numbers")
        rows.append(tuple(_number(v, f"{path}[{i}][{j}]") for j, v in enumerate(row)))
    return tuple(rows)


def _check_pose(T: Sequence[Sequence[float]], path: str) -> None:
    M = np.asarray(T, dtype=np.float64)
    if M.shape != (4, 4):
        raise CalibrationError(f"{path} must be 4x4")
    if not np.allclose(M[3], (0.0, 0.0, 0.0, 1.0), atol=1e-9):
        raise CalibrationError(f"{path}[3] must be [0, 0, 0, 1]")
    R = M[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise CalibrationError(
            f"{path}: the rotation is not a proper rotation (orthonormal, det +1)"
        )


# --- solving ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Solved:
    """A solved pose and what it left: RMS residuals, and the worst point's."""

    T: FloatArray
    rms: float
    worst: float
    unit: str


def solve_camera(
    shelf_points_m: npt.ArrayLike,
    pixels: npt.ArrayLike,
    intrinsics: Intrinsics,
) -> Solved:
    """T_shelf_cam from known shelf points (N, 3) seen at pixels (N, 2); N >= 4.

    A PnP solve (OpenCV: IPPE for points on one plane, else EPnP; then iterative
    refinement), with the lens model. The residual is the reprojection error in pixels.
    """
    import cv2

    P = np.asarray(shelf_points_m, dtype=np.float64).reshape(-1, 3)
    uv = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    if len(P) != len(uv):
        raise CalibrationError(f"{len(P)} shelf points but {len(uv)} pixels")
    if len(P) < 4:
        raise CalibrationError(f"the camera needs at least 4 points, got {len(P)}")
    if np.linalg.matrix_rank(P - P.mean(axis=0)) < 2:
        raise CalibrationError("the shelf points lie on a line: use corners of two boards")
    K = np.array(
        [[intrinsics.fx, 0, intrinsics.cx], [0, intrinsics.fy, intrinsics.cy], [0, 0, 1]],
        dtype=np.float64,
    )
    # OpenCV's model is brown_conrady; an inverse model's points are undistorted first.
    if intrinsics.model == "inverse_brown_conrady":
        xn, yn = intrinsics.normalised(uv[:, 0], uv[:, 1])
        uv = np.stack([intrinsics.fx * xn + intrinsics.cx, intrinsics.fy * yn + intrinsics.cy], -1)
        dist = np.zeros(5)
    else:
        dist = np.asarray(intrinsics.coeffs, dtype=np.float64)
    # Points on one plane (the shelf's front) have an exact solution (IPPE); EPnP's is
    # poorly conditioned there and the refinement can end in a wrong minimum.
    spread = np.linalg.svd(P - P.mean(axis=0), compute_uv=False)
    planar = spread[2] < 1e-6 * max(spread[0], 1e-12)
    first = cv2.SOLVEPNP_IPPE if planar else cv2.SOLVEPNP_EPNP
    ok, rvec, tvec = cv2.solvePnP(P, uv, K, dist, flags=first)
    if not ok:
        raise CalibrationError("the camera pose cannot be solved from these points")
    ok, rvec, tvec = cv2.solvePnP(
        P, uv, K, dist, rvec, tvec, useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE
    )
    R_cam_shelf, _ = cv2.Rodrigues(rvec)
    T_cam_shelf = np.eye(4)
    T_cam_shelf[:3, :3], T_cam_shelf[:3, 3] = R_cam_shelf, np.asarray(tvec).ravel()
    T = np.linalg.inv(T_cam_shelf).astype(np.float64)
    p_cam = (T_cam_shelf[:3, :3] @ P.T).T + T_cam_shelf[:3, 3]
    if (p_cam[:, 2] <= 0).any():
        raise CalibrationError("the solved camera has points behind it: check the pairs")
    err = np.linalg.norm(
        intrinsics.project_points(p_cam) - np.asarray(pixels).reshape(-1, 2), axis=1
    )
    return Solved(T=T, rms=float(np.sqrt(np.mean(err**2))), worst=float(err.max()), unit="px")


def solve_base(shelf_points_m: npt.ArrayLike, base_points_m: npt.ArrayLike) -> Solved:
    """T_shelf_base from points the cup touched: where they are on the shelf (N, 3) and
    where the arm reported its TCP in its base frame (N, 3); N >= 3, not on a line.

    The least-squares rigid transform (Kabsch/Umeyama, no scale); the residual is the
    distance between each shelf point and its transformed TCP, in millimetres.
    """
    A = np.asarray(base_points_m, dtype=np.float64).reshape(-1, 3)
    B = np.asarray(shelf_points_m, dtype=np.float64).reshape(-1, 3)
    if len(A) != len(B):
        raise CalibrationError(f"{len(B)} shelf points but {len(A)} arm points")
    if len(A) < 3 or np.linalg.matrix_rank(A - A.mean(axis=0)) < 2:
        raise CalibrationError("the arm needs at least 3 touched points that are not on a line")
    ca, cb = A.mean(axis=0), B.mean(axis=0)
    H = (A - ca).T @ (B - cb)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, cb - R @ ca
    err = np.linalg.norm((R @ A.T).T + T[:3, 3] - B, axis=1) * 1000.0
    return Solved(T=T, rms=float(np.sqrt(np.mean(err**2))), worst=float(err.max()), unit="mm")


def shelf_corners(
    width_m: float, boards_m: Sequence[float], height_m: float, *, side_marks: int = 2
) -> FloatArray:
    """Points on the shelf's front plane (shelf frame), left then right at each height:
    the front corners of each board and of the top panel, and ``side_marks`` marks
    evenly up the side panels' front edges between the lowest board and the top."""
    zs = sorted({*boards_m, height_m})
    lo, hi = zs[0], zs[-1]
    zs += [lo + (hi - lo) * (i + 1) / (side_marks + 1) for i in range(side_marks)]
    return np.array([[x, 0.0, z] for z in sorted(zs) for x in (0.0, width_m)], dtype=np.float64)


def perturbed(
    T: npt.ArrayLike, error_m: float, error_deg: float, rng: np.random.Generator
) -> FloatArray:
    """``T`` moved by ``error_m`` in a random direction and turned by ``error_deg`` about a
    random axis through its origin: a pose as a calibration of that accuracy gets it."""
    M = np.asarray(T, dtype=np.float64).copy()
    if error_m == 0 and error_deg == 0:
        return M
    d, axis = rng.normal(size=3), rng.normal(size=3)
    d *= error_m / max(float(np.linalg.norm(d)), 1e-12)
    axis /= max(float(np.linalg.norm(axis)), 1e-12)
    a = math.radians(error_deg)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K
    M[:3, :3] = R @ M[:3, :3]
    M[:3, 3] = M[:3, 3] + d
    return M
