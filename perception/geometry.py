"""Pixel <-> shelf-frame geometry of one RGB-D frame.

Owns back-projection (z-depth and intrinsics to optical-frame points, then
``T_shelf_cam`` to the shelf frame), the frame checks every perception entry
point runs, and ray casting through pixels.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from core.frames import Frame
from hal.kinematics import Capsule
from perception.errors import FrameError

FloatArray = npt.NDArray[np.float64]


def check_frame(frame: Frame) -> None:
    """Raise FrameError unless colour and depth are aligned images with some finite depth."""
    k = frame.intrinsics
    if frame.color.ndim != 3 or frame.color.shape[2] != 3 or frame.color.dtype != np.uint8:
        raise FrameError(
            f"colour must be (H, W, 3) uint8, got {frame.color.shape} {frame.color.dtype}"
        )
    if frame.depth_m is None or frame.depth_m.ndim != 2:
        raise FrameError("the frame has no depth image; perception needs RGB-D")
    if frame.depth_m.shape != frame.color.shape[:2]:
        raise FrameError(
            f"depth {frame.depth_m.shape} and colour {frame.color.shape[:2]} are not aligned"
        )
    if frame.depth_m.shape != (k.height, k.width):
        raise FrameError(
            f"image {frame.depth_m.shape[::-1]} does not match intrinsics {k.width}x{k.height}"
        )
    if np.asarray(frame.T_shelf_cam).shape != (4, 4):
        raise FrameError("T_shelf_cam must be a 4x4 pose")
    if not np.isfinite(frame.depth_m).any():
        raise FrameError("the frame's depth is NaN everywhere (no depth)")


def shelf_points(frame: Frame) -> FloatArray:
    """(H, W, 3) shelf-frame points of every pixel; NaN where there is no depth."""
    k = frame.intrinsics
    h, w = frame.depth_m.shape
    z = frame.depth_m.astype(np.float64)
    z = np.where(z > 0, z, np.nan)
    u = np.arange(w, dtype=np.float64)[None, :]
    v = np.arange(h, dtype=np.float64)[:, None]
    xn, yn = k.normalised(np.broadcast_to(u, (h, w)), np.broadcast_to(v, (h, w)))
    x, y = xn * z, yn * z
    T = np.asarray(frame.T_shelf_cam, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    pts: FloatArray = np.stack([x, y, z], axis=-1) @ R.T + t
    return pts


def pixel_rays(frame: Frame, us: FloatArray, vs: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Camera centre (3,) and unit ray directions (N, 3) in the shelf frame for pixels."""
    xn, yn = frame.intrinsics.normalised(us, vs)
    d = np.stack([xn, yn, np.ones_like(xn)], axis=-1)
    T = np.asarray(frame.T_shelf_cam, dtype=np.float64)
    d = d @ T[:3, :3].T
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return T[:3, 3].copy(), d


def project(frame: Frame, p_shelf: FloatArray) -> FloatArray:
    """Pixel coordinates (N, 2) of shelf-frame points (N, 3)."""
    T = np.linalg.inv(np.asarray(frame.T_shelf_cam, dtype=np.float64))
    p = np.atleast_2d(p_shelf) @ T[:3, :3].T + T[:3, 3]
    return frame.intrinsics.project_points(p)


def mask_bbox(mask: npt.NDArray[np.bool_]) -> tuple[int, int, int, int] | None:
    """(row0, row1, col0, col1), end-exclusive, of a mask's pixels; None when empty.

    Two reductions instead of ``np.nonzero`` over the whole frame: 10x faster.
    """
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask[rows[0] : rows[-1] + 1].any(axis=0))
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


def capsule_mask(
    frame: Frame, capsules: Sequence[Capsule], margin_px: int = 6
) -> npt.NDArray[np.bool_]:
    """Pixels of this frame where the capsules (shelf frame) are seen, grown by
    ``margin_px``: the robot's own silhouette from its joint state and calibration."""
    import cv2

    k = frame.intrinsics
    mask = np.zeros((k.height, k.width), np.uint8)
    T = np.linalg.inv(np.asarray(frame.T_shelf_cam, dtype=np.float64))
    for c in capsules:
        n = max(2, int(np.linalg.norm(c.p1_m - c.p0_m) / 0.02) + 1)
        pts = np.linspace(c.p0_m, c.p1_m, n) @ T[:3, :3].T + T[:3, 3]
        pts = pts[pts[:, 2] > 0.05]
        if not len(pts):
            continue
        uv = k.project_points(pts)
        radii = k.fx * c.radius_m / pts[:, 2] + margin_px
        for (u, v), r in zip(uv, radii, strict=True):
            if -r <= u < k.width + r and -r <= v < k.height + r:
                cv2.circle(mask, (round(float(u)), round(float(v))), int(np.ceil(r)), 1, -1)
    return mask.astype(bool)
