"""Poses and camera frames: the values that cross from devices to everything else.

All positions are metres in the shelf frame unless the name says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from core.camera import Intrinsics


@dataclass(frozen=True)
class Pose:
    """A TCP pose: position (m, shelf frame) and orientation quaternion (x, y, z, w)."""

    position_m: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True, eq=False)
class Frame:
    """An aligned RGB-D frame.

    Attributes:
        color: (H, W, 3) uint8 RGB.
        depth_m: (H, W) float32 z-depth in metres; NaN where the sensor has no depth.
        intrinsics: of both images (depth is aligned to colour).
        T_shelf_cam: 4x4 pose of the optical frame (x right, y down, z forward) in the
            shelf frame, from calibration.
        t_s: capture time on the rig's clock.
        seq: frame sequence number, strictly increasing per camera.
        device_t_ms: the camera's own timestamp (ms), when it has one (for the log).
    """

    color: npt.NDArray[np.uint8]
    depth_m: npt.NDArray[np.float32]
    intrinsics: Intrinsics
    T_shelf_cam: npt.NDArray[np.float64]
    t_s: float
    seq: int
    device_t_ms: float | None = None
