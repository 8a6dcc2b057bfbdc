"""Where on a box's front face a suction cup can seal, from the depth and colour seen.

The skills grip a box near the top of its front face as perception measured it.
When that face was measured wrong (two flush boxes of one colour taken for one,
a label, a seam), the cup can land on an edge, a gap or the wrong box and builds no
vacuum. :func:`grip_point` looks at the pixels again: the points inside the box's
front rectangle that lie on its front plane, minus steps in depth (the seam between
two flush boxes, an edge) and patches of another colour (a label, a neighbour's
face), split into flat patches; the cup goes to the point of the highest patch
farthest from every patch edge, if the cup's disc fits there (patches apart by a
seam are likely two boxes, and the one on top comes off first).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from core.scene import Box
from perception.geometry import FloatArray


@dataclass(frozen=True, kw_only=True)
class GripConfig:
    """Lengths in metres; colour distance in CIELAB units."""

    #: Points this close to the face's plane (along y) are on it.
    plane_tol_m: float = 0.015
    #: A depth step this large between pixels four apart is a seam or an edge.
    step_m: float = 0.003
    #: Pixels this far in colour from the patch's median are not the box's face.
    colour_tol: float = 18.0
    #: Depth is median filtered over this many pixels first (stereo noise).
    median_px: int = 5


@dataclass(frozen=True)
class GripPoint:
    """A point on a flat patch of the face (shelf frame), and how far it is from the
    patch's nearest edge."""

    point_m: tuple[float, float, float]
    clearance_m: float
    patch_area_m2: float


def grip_point(
    points: FloatArray,
    lab: FloatArray,
    box: Box,
    *,
    cup_radius_m: float,
    config: GripConfig | None = None,
) -> GripPoint | None:
    """The centre of the highest flat patch of ``box``'s front face with room for the
    cup, or None when none has (``points``: (H, W, 3) shelf frame; ``lab``: (H, W, 3)).

    The highest, not the largest: patches apart by a seam are likely two boxes, one
    on the other, and the box underneath must not be pulled out from under the other.
    """
    cfg = config or GripConfig()
    on_face = _on_face(points, box, cfg)
    if on_face.sum() < 10:
        return None
    rows, cols = np.nonzero(on_face)
    crop = np.s_[rows.min() : rows.max() + 1, cols.min() : cols.max() + 1]
    points, lab, on_face = points[crop], lab[crop], on_face[crop]
    # Off the face, the face's own median depth: a median there adds no step.
    y = np.where(on_face, points[..., 1], np.nanmedian(points[..., 1][on_face]))
    smooth = ndimage.median_filter(y, size=cfg.median_px, mode="nearest")
    edges = _joined(_steps(smooth, cfg.step_m) | ~on_face)
    flat = on_face & ~edges & _same_colour(lab, on_face, cfg.colour_tol)
    patches, n = ndimage.label(flat)
    m_per_px = _pixel_size_m(points, flat)
    best: GripPoint | None = None
    best_top = -np.inf
    for k in range(1, n + 1):
        patch = patches == k
        dist_px = ndimage.distance_transform_edt(patch)
        r, c = np.unravel_index(int(np.argmax(dist_px)), dist_px.shape)
        clearance_m = float(dist_px[r, c]) * m_per_px
        top = float(np.nanmax(points[..., 2][patch]))
        if clearance_m < cup_radius_m or top <= best_top:
            continue
        x, _, z = (float(v) for v in points[r, c])
        y_face = float(np.nanmedian(points[..., 1][patch]))
        best = GripPoint((x, y_face, z), clearance_m, float(patch.sum()) * m_per_px**2)
        best_top = top
    return best


def _on_face(points: FloatArray, box: Box, cfg: GripConfig) -> np.ndarray:
    """Pixels inside the box's front rectangle (x, z) and on its front plane (y)."""
    x0, x1 = box.extent_x()
    y0 = box.extent_y()[0]
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    with np.errstate(invalid="ignore"):
        inside = (x >= x0) & (x <= x1) & (z >= box.bottom_z) & (z <= box.top_z)
        return np.asarray(inside & (np.abs(y - y0) <= cfg.plane_tol_m))


def _steps(y: FloatArray, step_m: float, span_px: int = 2) -> np.ndarray:
    """Pixels where the depth changes by more than ``step_m`` from ``span_px`` pixels on
    one side to ``span_px`` on the other (the median filter spreads a step over a few)."""
    k = span_px
    out = np.zeros(y.shape, dtype=bool)
    dv = np.abs(y[2 * k :, :] - y[: -2 * k, :]) > step_m
    du = np.abs(y[:, 2 * k :] - y[:, : -2 * k]) > step_m
    out[k:-k, :] |= dv
    out[:, k:-k] |= du
    return out


def _joined(edges: np.ndarray, gap_px: int = 9) -> np.ndarray:
    """Edges with gaps of up to ``gap_px`` closed along rows and columns, and grown by a
    pixel: noise breaks a seam into dashes, and a seam may stop short of the outline."""
    rows = ndimage.binary_closing(edges, structure=np.ones((1, gap_px), dtype=bool))
    cols = ndimage.binary_closing(edges, structure=np.ones((gap_px, 1), dtype=bool))
    return np.asarray(ndimage.binary_dilation(rows | cols | edges))


def _same_colour(lab: FloatArray, on_face: np.ndarray, tol: float) -> np.ndarray:
    """Pixels of the face's dominant colour (not a label, not a neighbour's face)."""
    median = np.median(lab[on_face], axis=0)
    return np.asarray(np.linalg.norm(lab - median, axis=-1) <= tol)


def _pixel_size_m(points: FloatArray, patch: np.ndarray) -> float:
    """Metres per pixel across the patch (x from one column to the next, median)."""
    both = patch[:, 1:] & patch[:, :-1]
    dx = np.abs(points[:, 1:, 0] - points[:, :-1, 0])[both]
    return float(np.median(dx)) if dx.size else 0.0
