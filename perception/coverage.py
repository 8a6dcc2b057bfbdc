"""How much of what the camera sees on the shelf the perceived scene leaves unexplained.

A segmenter can miss a box in plain view (two brown boxes stacked, their fronts
nearly flush: the masks cover both boxes partly and the second is dropped as a
duplicate). The scene without it may stand, so the twin does not object, and
taking the box under it brings it down. What the depth image says does not depend
on the segmenter: every point on the shelf in front of its back wall belongs to a
box (or to an arm, the robot's or a person's). :func:`unexplained_px` counts, in
the largest connected patch, the pixels whose point lies in no perceived box.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from core.scene import Scene

#: Points this close to a box (m) belong to it: perceived sizes and poses are a few
#: centimetres off, and a visible top or side lies on the box's surface.
NEAR_BOX_M = 0.025
#: Points within this of the back wall, a side wall or a board (m) are the shelf.
SHELF_MARGIN_M = 0.03
#: Points this far in front of the shelf's front edge (m) still count (a box that
#: stands out a little); a box carried further out is not on the shelf.
FRONT_MARGIN_M = 0.03
#: Every this many pixels in each direction: enough for patches of a box's size.
STRIDE_PX = 2


def unexplained_px(
    points: npt.NDArray[np.float64],
    scene: Scene,
    ignore: npt.NDArray[np.bool_] | None = None,
) -> int:
    """Pixels (full resolution) of the largest connected patch of shelf points that lie
    in no box of ``scene``. ``points``: (H, W, 3) shelf-frame points, NaN without
    depth; ``ignore``: (H, W) pixels that are not boxes (an arm, the robot)."""
    s = STRIDE_PX
    p = points[::s, ::s]
    on_shelf = _on_shelf(p, scene)
    if ignore is not None:
        on_shelf &= ~ignore[::s, ::s]
    free = on_shelf & ~_in_boxes(p, scene)
    if not free.any():
        return 0
    n, _labels, stats, _c = cv2.connectedComponentsWithStats(free.astype(np.uint8), connectivity=8)
    areas = np.asarray(stats)[1:, cv2.CC_STAT_AREA]
    biggest = int(areas.max()) if n > 1 else 0
    return biggest * s * s


def _on_shelf(p: npt.NDArray[np.float64], scene: Scene) -> npt.NDArray[np.bool_]:
    shelf, m = scene.shelf, SHELF_MARGIN_M
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    with np.errstate(invalid="ignore"):
        inside = (
            (x > m)
            & (x < shelf.width - m)
            & (y > -FRONT_MARGIN_M)
            & (y < shelf.depth - m)
            & (z < shelf.height - m)
        )
        for board_z in shelf.boards:
            inside &= ~((z > board_z - m) & (z < board_z + m))
        inside &= z > shelf.boards[0]
    return inside


def _in_boxes(p: npt.NDArray[np.float64], scene: Scene) -> npt.NDArray[np.bool_]:
    """Points within :data:`NEAR_BOX_M` of a box (its yaw taken into account)."""
    hit = np.zeros(p.shape[:2], bool)
    for b in scene.boxes:
        c = np.asarray(b.position)
        yaw = np.radians(b.yaw_deg)
        d = p - c
        # Into the box's own axes: turn by -yaw about z.
        u = np.cos(yaw) * d[..., 0] + np.sin(yaw) * d[..., 1]
        v = -np.sin(yaw) * d[..., 0] + np.cos(yaw) * d[..., 1]
        half = np.asarray(b.size) / 2 + NEAR_BOX_M
        with np.errstate(invalid="ignore"):
            hit |= (np.abs(u) < half[0]) & (np.abs(v) < half[1]) & (np.abs(d[..., 2]) < half[2])
    return hit
