"""Pinhole camera model and the TinyRenderer render of a shelf world.

Owns the maths between camera intrinsics and PyBullet's OpenGL-style matrices,
the conversion of the z-buffer to metres, and the default camera placement:
1.04 m in front of the shelf (as in the paper), at mid-height, looking along +y.

The default image is 480 x 640 (portrait): a D455 mounted on its side. At
1.04 m a landscape D455 image covers only about 1.3 m of height, and the shelf is
1.60 m tall; on its side the same sensor covers 1.28 m x 1.71 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pybullet

from sim.world import ShelfWorld


@dataclass(frozen=True, kw_only=True)
class Intrinsics:
    """Pinhole intrinsics in pixels (image x right, y down)."""

    width: int = 480
    height: int = 640
    fx: float = 390.0
    fy: float = 390.0
    cx: float = 240.0
    cy: float = 320.0

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise ValueError(
                f"Intrinsics width/height must be >= 1, got {self.width}x{self.height}"
            )
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError("Intrinsics.fx and fy must be > 0")

    def project(self, p_cam: npt.ArrayLike) -> tuple[float, float]:
        """Pixel (u, v) of a point in the camera's optical frame (x right, y down, z forward)."""
        x, y, z = np.asarray(p_cam, dtype=float)
        return (self.fx * x / z + self.cx, self.fy * y / z + self.cy)


@dataclass(frozen=True, kw_only=True)
class CameraPose:
    """Where the camera is (shelf frame, metres) and where it looks."""

    eye_m: tuple[float, float, float] = (0.5, -1.04, 0.8)
    target_m: tuple[float, float, float] = (0.5, 0.0, 0.8)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def T_shelf_cam(self) -> npt.NDArray[np.float64]:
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


@dataclass(frozen=True)
class Render:
    """One rendered image set: RGB uint8 (H, W, 3), z-depth in metres (H, W), body ids."""

    rgb: npt.NDArray[np.uint8]
    depth_m: npt.NDArray[np.float32]
    segmentation: npt.NDArray[np.int32]


def projection_matrix(k: Intrinsics, near_m: float, far_m: float) -> list[float]:
    """OpenGL projection (column-major, as PyBullet takes it) equivalent to ``k``."""
    w, h = k.width, k.height
    P = np.array(
        [
            [2 * k.fx / w, 0.0, 1 - 2 * k.cx / w, 0.0],
            [0.0, 2 * k.fy / h, 2 * k.cy / h - 1, 0.0],
            [
                0.0,
                0.0,
                -(far_m + near_m) / (far_m - near_m),
                -2 * far_m * near_m / (far_m - near_m),
            ],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )
    return [float(v) for v in P.flatten(order="F")]


def zbuffer_to_metres(
    zbuf: npt.NDArray[np.float32], near_m: float, far_m: float
) -> npt.NDArray[np.float32]:
    """Convert OpenGL's non-linear z-buffer to z-depth along the optical axis (metres)."""
    d = far_m * near_m / (far_m - (far_m - near_m) * zbuf.astype(np.float64))
    return d.astype(np.float32)


def render(
    world: ShelfWorld,
    k: Intrinsics,
    pose: CameraPose,
    *,
    near_m: float = 0.1,
    far_m: float = 5.0,
    light_direction: tuple[float, float, float] = (0.4, -1.0, 1.2),
    shadow: bool = True,
) -> Render:
    """Render colour, depth (metres, z-depth) and segmentation with TinyRenderer."""
    view = world.client.computeViewMatrix(pose.eye_m, pose.target_m, pose.up)
    proj = projection_matrix(k, near_m, far_m)
    with world.lock:
        _, _, rgba, zbuf, seg = world.client.getCameraImage(
            k.width,
            k.height,
            viewMatrix=view,
            projectionMatrix=proj,
            renderer=pybullet.ER_TINY_RENDERER,
            lightDirection=light_direction,
            shadow=int(shadow),
        )
    rgba_a = np.asarray(rgba, dtype=np.uint8).reshape(k.height, k.width, 4)
    z = np.asarray(zbuf, dtype=np.float32).reshape(k.height, k.width)
    depth = zbuffer_to_metres(z, near_m, far_m)
    depth[z >= 1.0] = np.nan  # nothing within range: no depth, as a real sensor
    segm = np.asarray(seg, dtype=np.int32).reshape(k.height, k.width)
    return Render(rgb=np.ascontiguousarray(rgba_a[:, :, :3]), depth_m=depth, segmentation=segm)


def horizontal_fov_deg(k: Intrinsics) -> float:
    return math.degrees(2 * math.atan(k.width / (2 * k.fx)))
