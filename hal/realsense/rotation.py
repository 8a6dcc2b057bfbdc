"""Quarter turns of an image and of its intrinsics: the D455 stands on its side.

The sensor streams landscape (e.g. 640 x 480); mounted on its side, the driver turns
every image by the mount's rotation so that the shelf stands upright, and turns the
intrinsics with it (focal lengths swap, the principal point moves, the tangential
distortion terms turn; the radial ones do not change).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from core.camera import Intrinsics

#: Allowed mount rotations (degrees clockwise, as the image is turned).
ROTATIONS_DEG = (0, 90, 180, 270)


def quarter_turns(rotation_deg: int) -> int:
    """Clockwise quarter turns for a rotation in ``ROTATIONS_DEG``."""
    if rotation_deg not in ROTATIONS_DEG:
        allowed = ", ".join(str(r) for r in ROTATIONS_DEG)
        raise ValueError(f"rotation_deg must be one of {allowed}, got {rotation_deg!r}")
    return rotation_deg // 90


_CV_TURNS = {1: cv2.ROTATE_90_CLOCKWISE, 2: cv2.ROTATE_180, 3: cv2.ROTATE_90_COUNTERCLOCKWISE}


def rotate_image(image: npt.NDArray[Any], turns_cw: int) -> npt.NDArray[Any]:
    """The image turned clockwise by ``turns_cw`` quarter turns (a contiguous copy;
    OpenCV's turn, several times faster than numpy's rot90 and a copy)."""
    turns = turns_cw % 4
    if turns == 0:
        return np.array(image, copy=True)
    return np.asarray(cv2.rotate(image, _CV_TURNS[turns]))


def rotate_intrinsics(k: Intrinsics, turns_cw: int) -> Intrinsics:
    """Intrinsics of the image turned clockwise by ``turns_cw`` quarter turns.

    One clockwise turn maps pixel (u, v) of a W x H image to (H - 1 - v, u); in
    normalised coordinates x' = -y, y' = x, so (p1, p2) become (p2, -p1).
    """
    for _ in range(turns_cw % 4):
        k1, k2, p1, p2, k3 = k.coeffs
        k = replace(
            k,
            width=k.height,
            height=k.width,
            fx=k.fy,
            fy=k.fx,
            cx=k.height - 1 - k.cy,
            cy=k.cx,
            coeffs=(k1, k2, p2, -p1, k3),
        )
    return k
