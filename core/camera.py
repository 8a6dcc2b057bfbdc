"""Camera intrinsics with lens distortion, and where a camera stands.

Pixels: u to the right, v down, (0, 0) at the centre of the top-left pixel. The
optical frame: x right, y down, z forward (metres).

Distortion models (coefficients in OpenCV's order ``k1, k2, p1, p2, k3``):

- ``none``: a pinhole.
- ``brown_conrady``: the polynomial maps undistorted normalised coordinates to the
  distorted ones the sensor records (OpenCV's model); projection applies it,
  deprojection inverts it by fixed-point iteration.
- ``inverse_brown_conrady``: the same polynomial maps distorted coordinates to
  undistorted ones (what librealsense reports for many colour sensors); deprojection
  applies it, projection inverts it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
DISTORTION_MODELS = ("none", "brown_conrady", "inverse_brown_conrady")
#: Fixed-point iterations to invert the distortion polynomial (converges to well under
#: 1e-6 px inside the image for the coefficients real lenses have).
_INVERT_ITERATIONS = 20


@dataclass(frozen=True, kw_only=True)
class Intrinsics:
    """Pinhole intrinsics in pixels and the lens distortion.

    The defaults are the project's simulated D455 on its side: 480 x 640, no
    distortion.
    """

    width: int = 480
    height: int = 640
    fx: float = 390.0
    fy: float = 390.0
    cx: float = 240.0
    cy: float = 320.0
    model: str = "none"
    coeffs: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise ValueError(
                f"Intrinsics width/height must be >= 1, got {self.width}x{self.height}"
            )
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError("Intrinsics.fx and fy must be > 0")
        if self.model not in DISTORTION_MODELS:
            valid = ", ".join(DISTORTION_MODELS)
            raise ValueError(f"Intrinsics.model {self.model!r} is unknown (valid: {valid})")
        if len(self.coeffs) != 5 or not all(math.isfinite(c) for c in self.coeffs):
            raise ValueError(
                f"Intrinsics.coeffs must be 5 finite numbers (k1, k2, p1, p2, k3), "
                f"got {self.coeffs!r}"
            )
        if self.model == "none" and any(self.coeffs):
            raise ValueError("Intrinsics.coeffs must be zero when model is 'none'")

    @property
    def distorted(self) -> bool:
        return self.model != "none" and any(self.coeffs)

    def project(self, p_cam: npt.ArrayLike) -> tuple[float, float]:
        """Pixel (u, v) of one point in the optical frame."""
        u, v = self.project_points(np.atleast_2d(np.asarray(p_cam, dtype=np.float64)))[0]
        return float(u), float(v)

    def project_points(self, p_cam: FloatArray) -> FloatArray:
        """Pixels (N, 2) of points (N, 3) in the optical frame (z > 0)."""
        p = np.atleast_2d(np.asarray(p_cam, dtype=np.float64))
        x, y = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
        if self.distorted:
            if self.model == "brown_conrady":
                x, y = _polynomial(x, y, self.coeffs)
            else:
                x, y = _invert(x, y, self.coeffs)
        return np.stack([self.fx * x + self.cx, self.fy * y + self.cy], axis=-1)

    def normalised(self, us: npt.ArrayLike, vs: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Undistorted normalised coordinates (x / z, y / z) of pixels (any shape)."""
        x = (np.asarray(us, dtype=np.float64) - self.cx) / self.fx
        y = (np.asarray(vs, dtype=np.float64) - self.cy) / self.fy
        if not self.distorted:
            return x, y
        if self.model == "inverse_brown_conrady":
            return _polynomial(x, y, self.coeffs)
        return _invert(x, y, self.coeffs)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Intrinsics:
        """From :meth:`to_dict`'s form; a mapping without ``model`` is a pinhole.

        Raises:
            ValueError: an unknown key or a bad value, by name.
        """
        allowed = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise ValueError(f"intrinsics: unknown keys {unknown} (allowed: {sorted(allowed)})")
        values = dict(data)
        if "coeffs" in values:
            values["coeffs"] = tuple(float(c) for c in values["coeffs"])
        return cls(**values)

    def to_dict(self) -> dict[str, object]:
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "model": self.model,
            "coeffs": list(self.coeffs),
        }


def _polynomial(
    x: FloatArray, y: FloatArray, c: tuple[float, float, float, float, float]
) -> tuple[FloatArray, FloatArray]:
    k1, k2, p1, p2, k3 = c
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return (
        x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
        y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y,
    )


def _invert(
    xd: FloatArray, yd: FloatArray, c: tuple[float, float, float, float, float]
) -> tuple[FloatArray, FloatArray]:
    """The (x, y) whose polynomial is (xd, yd): fixed-point iteration as cv2.undistortPoints."""
    k1, k2, p1, p2, k3 = c
    x, y = xd.copy(), yd.copy()
    for _ in range(_INVERT_ITERATIONS):
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        x, y = (xd - dx) / radial, (yd - dy) / radial
    return x, y


@dataclass(frozen=True, kw_only=True)
class CameraPose:
    """Where a camera is (shelf frame, metres) and where it looks."""

    eye_m: tuple[float, float, float] = (0.5, -1.04, 0.8)
    target_m: tuple[float, float, float] = (0.5, 0.0, 0.8)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def T_shelf_cam(self) -> FloatArray:
        """4x4 pose of the optical frame (x right, y down, z forward) in the shelf frame."""
        eye, target, up = (np.asarray(v, dtype=float) for v in (self.eye_m, self.target_m, self.up))
        z = target - eye
        z /= np.linalg.norm(z)
        x = np.cross(z, up)
        if np.linalg.norm(x) < 1e-9:
            raise ValueError("CameraPose.up is parallel to the viewing direction")
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
        return T
