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
from dataclasses import dataclass, replace

import cv2
import numpy as np
import numpy.typing as npt
import pybullet

from core.camera import CameraPose, Intrinsics
from sim.world import ShelfWorld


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
    """Render colour, depth (metres, z-depth) and segmentation with TinyRenderer.

    TinyRenderer draws a pinhole image; a lens with distortion (``k.model``) is drawn
    by rendering the pinhole image and resampling it where the lens maps each pixel.
    """
    if k.distorted:
        pinhole = render(
            world,
            replace(k, model="none", coeffs=(0.0, 0.0, 0.0, 0.0, 0.0)),
            pose,
            near_m=near_m,
            far_m=far_m,
            light_direction=light_direction,
            shadow=shadow,
        )
        return _distort(pinhole, k)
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


def _distort(pinhole: Render, k: Intrinsics) -> Render:
    """The images a distorting lens records, resampled from the pinhole ones."""
    u, v = np.meshgrid(np.arange(k.width, dtype=np.float64), np.arange(k.height, dtype=np.float64))
    xn, yn = k.normalised(u, v)
    map_u = (k.fx * xn + k.cx).astype(np.float32)
    map_v = (k.fy * yn + k.cy).astype(np.float32)
    rgb = cv2.remap(pinhole.rgb, map_u, map_v, cv2.INTER_LINEAR, borderValue=(0, 0, 0))
    depth = cv2.remap(pinhole.depth_m, map_u, map_v, cv2.INTER_NEAREST, borderValue=float("nan"))
    seg = cv2.remap(pinhole.segmentation, map_u, map_v, cv2.INTER_NEAREST, borderValue=-1)
    return Render(
        rgb=np.ascontiguousarray(rgb, dtype=np.uint8),
        depth_m=np.asarray(depth, dtype=np.float32),
        segmentation=np.asarray(seg, dtype=np.int32),
    )


def horizontal_fov_deg(k: Intrinsics) -> float:
    return math.degrees(2 * math.atan(k.width / (2 * k.fx)))
