"""Unit conversions at the Doosan boundary: HAL poses <-> the controller's posx.

The HAL speaks metres and quaternions (x, y, z, w) in the shelf frame; the
controller speaks millimetres and intrinsic ZYZ Euler angles in degrees in its
base frame (posx = [x, y, z, a, b, c], R = Rz(a) Ry(b) Rz(c)). At b = 0 or 180
degrees only a + c (or a - c) is defined: the conversion returns one valid triple,
and the round trip through a matrix is exact either way.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from core.frames import Pose
from hal.kinematics import Vec


def posx_to_matrix(posx: list[float] | tuple[float, ...]) -> Vec:
    """4x4 transform (metres) of a posx (mm, ZYZ degrees)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("ZYZ", posx[3:6], degrees=True).as_matrix()
    T[:3, 3] = np.asarray(posx[:3], dtype=np.float64) / 1000.0
    return T


def matrix_to_posx(T: Vec) -> list[float]:
    """posx (mm, ZYZ degrees) of a 4x4 transform (metres)."""
    with warnings.catch_warnings():  # gimbal lock (b = 0 or 180): one valid triple is fine
        warnings.simplefilter("ignore", UserWarning)
        abc = Rotation.from_matrix(T[:3, :3]).as_euler("ZYZ", degrees=True)
    return [*(float(v) * 1000.0 for v in T[:3, 3]), *(float(v) for v in abc)]


def pose_to_posx(pose: Pose, T_shelf_base: Vec) -> list[float]:
    """A shelf-frame HAL pose as the controller's posx in its base frame."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(pose.quat_xyzw).as_matrix()
    T[:3, 3] = pose.position_m
    return matrix_to_posx(np.linalg.inv(T_shelf_base) @ T)


def posx_to_pose(posx: list[float] | tuple[float, ...], T_shelf_base: Vec) -> Pose:
    """The controller's posx (base frame) as a shelf-frame HAL pose."""
    T = T_shelf_base @ posx_to_matrix(posx)
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    return Pose(
        (float(T[0, 3]), float(T[1, 3]), float(T[2, 3])),
        (float(q[0]), float(q[1]), float(q[2]), float(q[3])),
    )
