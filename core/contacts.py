"""Contacts between boxes, by geometry alone: who rests on whom, who overlaps whom.

:func:`check_settled` checks any scene without physics: every box rests on a board
or on the top of a box below it, and no two boxes overlap by more than a tolerance.
Footprints of yawed boxes are compared by polygon clipping and the separating-axis
test. (:func:`sim.check.check_stable` is the physics check.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from core.scene import Box, Scene

Polygon = list[tuple[float, float]]

#: Default geometric tolerance: physics leaves sub-millimetre residue at contacts.
CONTACT_TOL_M = 0.002
MIN_CONTACT_AREA_M2 = 1e-4


@dataclass(frozen=True)
class Issue:
    """One physical inconsistency. ``kind`` is floating, interpenetration or unstable."""

    kind: str
    box_ids: tuple[int, ...]
    detail: str

    def __str__(self) -> str:
        return f"{self.kind} ({', '.join(f'box {i}' for i in self.box_ids)}): {self.detail}"


def _clip(subject: Polygon, clip: Polygon) -> Polygon:
    """Sutherland-Hodgman: ``subject`` clipped by the convex, counter-clockwise ``clip``."""
    out = subject
    for i in range(len(clip)):
        a, b = clip[i], clip[(i + 1) % len(clip)]
        if not out:
            break

        def inside(
            p: tuple[float, float], a: tuple[float, float] = a, b: tuple[float, float] = b
        ) -> bool:
            return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= 0

        def cross(
            p: tuple[float, float],
            q: tuple[float, float],
            a: tuple[float, float] = a,
            b: tuple[float, float] = b,
        ) -> tuple[float, float]:
            dx1, dy1 = q[0] - p[0], q[1] - p[1]
            dx2, dy2 = b[0] - a[0], b[1] - a[1]
            den = dx1 * dy2 - dy1 * dx2
            t = ((a[0] - p[0]) * dy2 - (a[1] - p[1]) * dx2) / den
            return (p[0] + t * dx1, p[1] + t * dy1)

        src, out = out, []
        for j in range(len(src)):
            p, q = src[j], src[(j + 1) % len(src)]
            if inside(q):
                if not inside(p):
                    out.append(cross(p, q))
                out.append(q)
            elif inside(p):
                out.append(cross(p, q))
    return out


def clip_convex(subject: Polygon, clip: Polygon) -> Polygon:
    """The part of ``subject`` inside the convex, counter-clockwise polygon ``clip``."""
    return _clip(subject, clip)


def polygon_area(poly: Polygon) -> float:
    return 0.5 * abs(
        sum(
            poly[i][0] * poly[(i + 1) % len(poly)][1] - poly[(i + 1) % len(poly)][0] * poly[i][1]
            for i in range(len(poly))
        )
    )


def overlap_polygon(a: Box, b: Box) -> Polygon:
    """The intersection of two boxes' x-y footprints (empty when they do not overlap)."""
    return _clip(a.footprint_xy(), b.footprint_xy())


def convex_hull(points: Polygon) -> Polygon:
    """Counter-clockwise convex hull (Andrew's monotone chain)."""
    pts = sorted(set(points))
    if len(pts) < 3:
        return pts

    def turn(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: Polygon = []
    upper: Polygon = []
    for p in pts:
        while len(lower) >= 2 and turn(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and turn(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def inside_convex(p: tuple[float, float], poly: Polygon, margin_m: float = 0.0) -> bool:
    """``p`` lies in the counter-clockwise convex ``poly``, at least ``margin_m`` inside."""
    if len(poly) < 3:
        return False
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        ex, ey = b[0] - a[0], b[1] - a[1]
        n = math.hypot(ex, ey)
        if n == 0.0:
            continue
        if (ex * (p[1] - a[1]) - ey * (p[0] - a[0])) / n < margin_m:
            return False
    return True


def footprint_overlap_m2(a: Box, b: Box) -> float:
    """Area of the intersection of two boxes' x-y footprints."""
    poly = _clip(a.footprint_xy(), b.footprint_xy())
    return polygon_area(poly) if len(poly) >= 3 else 0.0


def penetration_depth_m(a: Box, b: Box) -> float:
    """Smallest translation that separates two yawed boxes when they overlap.

    Separating-axis test over z and the four footprint edge normals. When the boxes
    are apart the result is <= 0 but not how far apart they are: the test stops at
    the first axis that separates them (most pairs of a shelf are on other levels, and
    this runs for every pair at every perception).
    """
    depth = min(a.top_z, b.top_z) - max(a.bottom_z, b.bottom_z)
    if depth <= 0:
        return depth
    pa, pb = a.footprint_xy(), b.footprint_xy()
    for poly in (pa, pb):
        for i in range(2):
            ex, ey = poly[i + 1][0] - poly[i][0], poly[i + 1][1] - poly[i][1]
            n = math.hypot(ex, ey)
            ax, ay = -ey / n, ex / n
            proj_a = [p[0] * ax + p[1] * ay for p in pa]
            proj_b = [p[0] * ax + p[1] * ay for p in pb]
            depth = min(depth, min(max(proj_a), max(proj_b)) - max(min(proj_a), min(proj_b)))
            if depth <= 0:
                return depth
    return depth


def supports_of(box: Box, scene: Scene, tol_m: float = CONTACT_TOL_M) -> list[int]:
    """Ids of boxes whose top touches this box's bottom over some area (0 = a board)."""
    out = [0] if any(abs(box.bottom_z - z) <= tol_m for z in scene.shelf.boards) else []
    for other in scene.boxes:
        if other.id == box.id or abs(other.top_z - box.bottom_z) > tol_m:
            continue
        if footprint_overlap_m2(box, other) >= MIN_CONTACT_AREA_M2:
            out.append(other.id)
    return out


def check_settled(scene: Scene, tol_m: float = CONTACT_TOL_M) -> list[Issue]:
    """Geometric check: no floating boxes, no interpenetration beyond ``tol_m``."""
    issues: list[Issue] = []
    for box in scene.boxes:
        if not supports_of(box, scene, tol_m):
            issues.append(
                Issue(
                    "floating", (box.id,), f"its bottom at z={box.bottom_z:.4f} m rests on nothing"
                )
            )
    boxes = scene.boxes
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            d = penetration_depth_m(a, b)
            if d > tol_m:
                issues.append(
                    Issue("interpenetration", (a.id, b.id), f"they overlap by {d * 1000:.1f} mm")
                )
    return issues
