"""Drawing of a perception result over the colour image (masks, ids, the pointed point)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from core.frames import Frame
from perception.geometry import project
from perception.perceive import Perception
from perception.pointing import PointingResult


def draw_perception(
    frame: Frame, result: Perception, pointing: PointingResult | None, path: Path
) -> Path:
    """Write a PNG: face masks tinted per box with their ids, the arm, the pointed point."""
    img = frame.color[:, :, ::-1].astype(np.float64).copy()
    rng = np.random.default_rng(0)
    for p in result.boxes:
        colour = rng.integers(60, 255, 3).astype(np.float64)
        m = p.measurement.face_mask
        img[m] = 0.55 * img[m] + 0.45 * colour
    if result.arm is not None:
        m = result.arm.mask
        img[m] = 0.5 * img[m] + 0.5 * np.array([0.0, 0.0, 255.0])
    out = np.clip(img, 0, 255).astype(np.uint8)
    for p in result.boxes:
        v, u = np.nonzero(p.measurement.face_mask)
        if u.size:
            cv2.putText(
                out,
                str(p.box.id),
                (int(u.mean()) - 6, int(v.mean()) + 5),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.5,
                (255, 255, 255),
                2,
            )
    if pointing is not None and pointing.point_m is not None:
        uv = project(frame, np.asarray([pointing.point_m]))[0]
        cv2.drawMarker(out, (int(uv[0]), int(uv[1])), (0, 255, 255), cv2.MARKER_CROSS, 18, 2)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), out)
    return path
