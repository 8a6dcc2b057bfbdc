"""Box features from a mask and the depth image: size, pose, colour, label.

Owns the measurement of one box from its instance mask: the front face (a
vertical plane fitted to the mask's nearest points, which gives the yaw), its
width and height (the face pixels' rays cut with that plane, so edge pixels with
mixed depth do not matter), the depth extent (a visible top or side face, else a
prior: a known parcel size matching width and height, else the shelf depth),
the centre (front-face centre + half the depth along the face normal), the
distance from the camera, the colour name (median CIE Lab of the face without its
label, nearest calibrated palette colour) and the label flag (a bright, near-white
rectangular patch on the face).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
import numpy.typing as npt
from scipy import ndimage

from core.catalogue import OTHER_SIZES, PAPER_SIZES
from core.frames import Frame
from core.scene import COLORS, Shelf
from perception.errors import ConfigError
from perception.geometry import FloatArray, mask_bbox, pixel_rays

#: Front-face colour of each palette colour as the simulated camera renders it
#: (CIE Lab, L 0-100), measured on rendered frames with the default light
#: (docs/perception.md). The palette's RGB (core.scene.PALETTE_RGB) is darker on camera.
PALETTE_LAB: dict[str, tuple[float, float, float]] = {
    "brown": (42.4, 10.0, 26.0),
    "white": (77.3, -1.0, 2.0),
    "blue": (29.8, 25.0, -54.0),
    "red": (34.9, 53.0, 37.0),
    "green": (44.3, -42.0, 33.0),
    "yellow": (68.6, -3.0, 66.0),
    "black": (4.7, 0.0, 0.0),
    "gray": (43.9, 1.0, -2.0),
}
#: Parcel sizes the warehouse stocks (width, depth, height), used only for a hidden depth.
DEFAULT_CATALOG: tuple[tuple[float, float, float], ...] = (*PAPER_SIZES, *OTHER_SIZES)


@dataclass(frozen=True, kw_only=True)
class FeatureConfig:
    """Feature-extraction settings (metres unless named otherwise)."""

    plane_tol_m: float = 0.006
    min_face_px: int = 60
    depth_prior: str = "catalog"  # "catalog" or "shelf"
    catalog: tuple[tuple[float, float, float], ...] = DEFAULT_CATALOG
    catalog_tol_m: float = 0.015
    label_min_fraction: float = 0.03
    #: A face also grows over pixels of its own colour (Lab distance below this) on its
    #: plane that no other mask holds, connected to it: a mask cut short on a wide box
    #: is completed up to the box's darker rim. 0 turns it off.
    grow_delta_e: float = 8.0
    palette_lab: dict[str, tuple[float, float, float]] = field(
        default_factory=lambda: dict(PALETTE_LAB)
    )

    def __post_init__(self) -> None:
        if not self.plane_tol_m > 0:
            raise ConfigError(f"FeatureConfig.plane_tol_m must be > 0, got {self.plane_tol_m}")
        if self.depth_prior not in ("catalog", "shelf"):
            raise ConfigError(
                f"FeatureConfig.depth_prior {self.depth_prior!r} is unknown "
                "(allowed: catalog, shelf)"
            )
        if self.min_face_px < 10:
            raise ConfigError("FeatureConfig.min_face_px must be >= 10")
        if self.grow_delta_e < 0:
            raise ConfigError("FeatureConfig.grow_delta_e must be >= 0")
        unknown = set(self.palette_lab) - set(COLORS)
        if unknown:
            raise ConfigError(f"FeatureConfig.palette_lab has unknown colours {sorted(unknown)}")


@dataclass(frozen=True)
class FaceMeasurement:
    """What one mask says about its box (shelf frame, metres, degrees)."""

    width_m: float
    height_m: float
    depth_m: float
    depth_source: str  # "top", "side", "catalog" or "shelf"
    face_centre_m: tuple[float, float, float]
    centre_m: tuple[float, float, float]
    yaw_deg: float
    distance_m: float
    color: str
    color_delta_e: float
    label: bool
    face_px: int
    face_mask: npt.NDArray[np.bool_] = field(repr=False, compare=False)
    top_depth_m: float | None = None
    side_depth_m: float | None = None


def lab_image(rgb: npt.NDArray[np.uint8]) -> FloatArray:
    """CIE Lab (L 0-100, a and b signed) of an RGB uint8 image."""
    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB).astype(np.float64)
    lab[..., 0] *= 100.0 / 255.0
    lab[..., 1:] -= 128.0
    return lab


def nearest_color(
    lab: FloatArray, palette: dict[str, tuple[float, float, float]]
) -> tuple[str, float]:
    """Palette name nearest to a Lab colour (CIE76 distance) and that distance."""
    names = list(palette)
    refs = np.asarray([palette[n] for n in names])
    d = np.linalg.norm(refs - lab[None, :], axis=1)
    i = int(np.argmin(d))
    return names[i], float(d[i])


def _fit_face(pts: FloatArray, tol: float) -> tuple[float, float, npt.NDArray[np.bool_]] | None:
    """Vertical plane y = a x + c through the nearest points of a box; (a, c, inliers)."""
    y = pts[:, 1]
    if y.size < 10:
        return None
    # The front face is the densest, nearest depth: a 3 mm histogram's mode among the
    # nearer half (top and side faces spread out behind it).
    lo, hi = float(np.min(y)), float(np.percentile(y, 60))
    bins = max(1, math.ceil((hi - lo) / 0.003))
    hist, edges = np.histogram(y, bins=bins, range=(lo, max(hi, lo + 0.003)))
    k = int(np.argmax(hist))
    y_mode = 0.5 * (edges[k] + edges[k + 1])
    inl = np.abs(y - y_mode) < 2.5 * tol
    a, c = 0.0, y_mode
    for _ in range(3):
        if inl.sum() < 10:
            return None
        A = np.stack([pts[inl, 0], np.ones(int(inl.sum()))], axis=1)
        sol, *_ = np.linalg.lstsq(A, pts[inl, 1], rcond=None)
        a, c = float(sol[0]), float(sol[1])
        inl = np.abs(pts[:, 1] - (a * pts[:, 0] + c)) < tol
    return a, c, inl


def measure_box(  # noqa: PLR0915 - one measurement, read top to bottom
    frame: Frame,
    *,
    points: FloatArray,
    lab: FloatArray,
    mask: npt.NDArray[np.bool_],
    claimed: npt.NDArray[np.int32],
    shelf: Shelf,
    config: FeatureConfig,
) -> FaceMeasurement | None:
    """Measure one box from its mask; None when the mask holds no usable front face.

    Args:
        points: (H, W, 3) shelf-frame points of the frame (NaN without depth).
        lab: (H, W, 3) Lab image of the frame.
        mask: this box's instance mask.
        claimed: per pixel, how many box masks hold it (this one included), +1000 for
            the arm; the face may not grow into pixels other masks hold.
    """
    c = config
    bb = mask_bbox(mask)
    if bb is None:
        return None
    # The window: the mask's box, and half its width again at each side (room to grow).
    my, mx = 4, 4 + (bb[3] - bb[2]) // 2
    y0, y1 = max(0, bb[0] - my), min(mask.shape[0], bb[1] + my)
    x0, x1 = max(0, bb[2] - mx), min(mask.shape[1], bb[3] + mx)
    m = mask[y0:y1, x0:x1]
    if int(m.sum()) < c.min_face_px:
        return None
    others = (claimed[y0:y1, x0:x1] - m) > 0
    P = points[y0:y1, x0:x1]
    valid = np.isfinite(P[..., 1])
    core = cv2.erode(m.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=2) > 0
    sel = core & valid
    if sel.sum() < c.min_face_px:
        sel = m & valid
    fit = _fit_face(P[sel], c.plane_tol_m)
    if fit is None:
        return None
    a, cc, _ = fit
    # Face pixels: the mask, grown by 2 px where nobody else claims the pixel, whose
    # depth lies on the plane.
    grown = cv2.dilate(m.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    grown &= ~others | m
    with np.errstate(invalid="ignore"):
        on_plane = valid & (np.abs(P[..., 1] - (a * P[..., 0] + cc)) < c.plane_tol_m)
        # Board fronts lie in the same plane as the boxes standing on them.
        on_plane &= P[..., 2] > 0.003
        for b in shelf.boards[1:]:
            on_plane &= ~((P[..., 2] > b - 0.021) & (P[..., 2] < b + 0.003))
    face = grown & on_plane
    if c.grow_delta_e > 0:
        face |= _same_colour_reach(lab[y0:y1, x0:x1], m, sel, on_plane & (~others | m), c)
    n, lbl = cv2.connectedComponents(face.astype(np.uint8), connectivity=4)
    if n <= 1:
        return None
    # The component that holds most of the mask (growing may add unconnected patches);
    # the largest when none holds any of it.
    counts = np.bincount(lbl[m & (lbl > 0)], minlength=n)[1:]
    if not counts.any():
        counts = np.bincount(lbl[lbl > 0], minlength=n)[1:]
    big = 1 + int(np.argmax(counts))
    # Depth noise leaves pinholes in the face; the label plate stands 1 mm proud of it.
    face = ndimage.binary_fill_holes(lbl == big)
    if face.sum() < c.min_face_px:
        return None
    theta = math.atan(a)
    along = np.array([math.cos(theta), math.sin(theta), 0.0])
    inward = np.array([-math.sin(theta), math.cos(theta), 0.0])
    # Cut each face pixel's ray with the plane: exact face coordinates.
    fv, fu = np.nonzero(face)
    origin, d = pixel_rays(frame, (fu + x0).astype(np.float64), (fv + y0).astype(np.float64))
    denom = a * d[:, 0] - d[:, 1]
    t = (origin[1] - a * origin[0] - cc) / np.where(np.abs(denom) > 1e-9, denom, 1e-9)
    q = origin[None, :] + t[:, None] * d
    s = q @ along
    z = q[:, 2]
    pitch = float(np.median(t)) / frame.intrinsics.fx
    width, s_mid = _span(fv, s, pitch)
    height, z_mid = _span(fu, z, pitch)
    # Face centre: on the plane at along-coordinate s_mid and height z_mid.
    base = np.array([0.0, cc, 0.0])  # a point of the plane (x = 0)
    face_centre = base + along * (s_mid - float(base @ along)) + np.array([0.0, 0.0, z_mid])
    top_z, bottom_z = z_mid + height / 2, z_mid - height / 2
    # Visible top face (boxes below the camera) and side faces.
    ring = cv2.dilate(face.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
    ring &= ~others | m
    ring &= valid & ~face
    rp = P[ring]
    top_d = side_d = None
    if rp.size:
        rel = rp - face_centre[None, :]
        ra, ri = rel @ along, rel @ inward
        on_top = (np.abs(rp[:, 2] - top_z) < 0.008) & (ri > 0.01) & (np.abs(ra) < width / 2)
        if on_top.sum() >= 30:
            top_d = float(np.percentile(ri[on_top], 98)) + pitch
        half = width / 2
        on_side = (
            (np.abs(np.abs(ra) - half) < 0.008)
            & (ri > 0.01)
            & (rp[:, 2] > bottom_z + 0.01)
            & (rp[:, 2] < top_z - 0.01)
        )
        if on_side.sum() >= 30:
            side_d = float(np.percentile(ri[on_side], 98)) + pitch
    depth, source = _depth(width=width, height=height, top_d=top_d, side_d=side_d, shelf=shelf, c=c)
    centre = face_centre + inward * depth / 2
    cam = np.asarray(frame.T_shelf_cam)[:3, 3]
    color, de, label = _color_and_label(lab[y0:y1, x0:x1], face, c)
    full = np.zeros(mask.shape, dtype=bool)
    full[y0:y1, x0:x1] = face
    return FaceMeasurement(
        width_m=width,
        height_m=height,
        depth_m=depth,
        depth_source=source,
        face_centre_m=(float(face_centre[0]), float(face_centre[1]), float(face_centre[2])),
        centre_m=(float(centre[0]), float(centre[1]), float(centre[2])),
        yaw_deg=math.degrees(theta),
        distance_m=float(np.linalg.norm(face_centre - cam)),
        color=color,
        color_delta_e=de,
        label=label,
        face_px=int(face.sum()),
        face_mask=full,
        top_depth_m=top_d,
        side_depth_m=side_d,
    )


def _same_colour_reach(
    lab: FloatArray,
    mask: npt.NDArray[np.bool_],
    sel: npt.NDArray[np.bool_],
    allowed: npt.NDArray[np.bool_],
    c: FeatureConfig,
) -> npt.NDArray[np.bool_]:
    """Pixels of the face's own colour, on its plane, that continue one of the mask's rows
    through such pixels only. Along rows only: the masks that end short are those of wide
    boxes, cut at a side; the darker rim at the face's side stops the run, and a run can
    never climb onto the box above or below (whose face may share the colour and, seen at
    the seam, the plane)."""
    px = lab[sel]
    own = np.median(px[:: max(1, len(px) // 2000)], axis=0)  # a sample is enough
    same = allowed.copy()
    where = np.nonzero(allowed)
    same[where] = ((lab[where] - own[None, :]) ** 2).sum(axis=1) < c.grow_delta_e**2
    runs, n = ndimage.label(same, structure=np.array([[0, 0, 0], [1, 1, 1], [0, 0, 0]]))
    keep = np.zeros(n + 1, dtype=bool)
    keep[runs[mask & same]] = True
    keep[0] = False
    out: npt.NDArray[np.bool_] = keep[runs]
    return out


def _span(groups: npt.NDArray[np.intp], coord: FloatArray, pitch: float) -> tuple[float, float]:
    """Extent of ``coord`` within each image row (or column), robust over groups.

    Returns the 90th-percentile span plus one pixel pitch and the midpoint of the
    groups whose span is near that size.
    """
    order = np.argsort(groups, kind="stable")
    g, v = groups[order], coord[order]
    starts = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    mins = np.minimum.reduceat(v, starts)
    maxs = np.maximum.reduceat(v, starts)
    spans = maxs - mins
    full = float(np.percentile(spans, 90))
    near = spans >= 0.95 * full
    mid = 0.5 * (float(np.median(mins[near])) + float(np.median(maxs[near])))
    return full + pitch, mid


def _depth(
    *,
    width: float,
    height: float,
    top_d: float | None,
    side_d: float | None,
    shelf: Shelf,
    c: FeatureConfig,
) -> tuple[float, str]:
    # A known parcel size beats a measured top or side face: those faces are seen at
    # grazing angles, often cut short by a neighbour, and come out short.
    if c.depth_prior == "catalog" and c.catalog:
        best = min(c.catalog, key=lambda s: abs(s[0] - width) + abs(s[2] - height))
        if abs(best[0] - width) <= c.catalog_tol_m and abs(best[2] - height) <= c.catalog_tol_m:
            return best[1], "catalog"
    seen = [(d, k) for d, k in ((top_d, "top"), (side_d, "side")) if d is not None]
    seen = [(d, k) for d, k in seen if 0.08 <= d <= shelf.depth + 0.06]
    if seen:
        d, k = max(seen)
        return d, k
    return shelf.depth, "shelf"


def _color_and_label(
    lab: FloatArray, face: npt.NDArray[np.bool_], c: FeatureConfig
) -> tuple[str, float, bool]:
    inner = cv2.erode(face.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=2) > 0
    if inner.sum() < 20:
        inner = face
    px = lab[inner]
    med = np.median(px, axis=0)
    # Label: bright, nearly colourless pixels clearly off the face's own colour.
    de = np.linalg.norm(lab - med[None, None, :], axis=-1)
    chroma = np.hypot(lab[..., 1], lab[..., 2])
    cand = inner & (de > 1.5) & (lab[..., 0] > med[0] + 1.0) & (lab[..., 0] > 60) & (chroma < 10)
    label = False
    if cand.sum() >= c.label_min_fraction * inner.sum():
        n, _lbl, stats, _ = cv2.connectedComponentsWithStats(cand.astype(np.uint8), connectivity=4)
        if n > 1:
            i = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
            area = stats[i, cv2.CC_STAT_AREA]
            box_area = stats[i, cv2.CC_STAT_WIDTH] * stats[i, cv2.CC_STAT_HEIGHT]
            label = area >= c.label_min_fraction * inner.sum() and area >= 0.7 * box_area
    body = inner & ~cand
    if body.sum() >= 20:
        med = np.median(lab[body], axis=0)
    name, dist = nearest_color(med, c.palette_lab)
    return name, dist, bool(label)
