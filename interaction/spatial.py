"""Scene geometry in the words people use: columns, levels, sizes, relations.

Owns the definitions (docs/interaction.md, "Spatial words"):

- A *column* is a group of boxes whose x extents overlap by more than
  :data:`COLUMN_OVERLAP_M`, closed transitively; columns are ordered by their left edge.
- A *level* is a group of boxes whose bottoms lie within :data:`LEVEL_TOL_M`.
- Box A *rests on* box B when A's bottom is within :data:`REST_TOL_M` of B's
  top and their footprints overlap (x and y).
- Size is volume; *size groups* split the boxes present where consecutive
  volumes differ by more than :data:`SIZE_STEP`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from core.scene import Box, Scene

COLUMN_OVERLAP_M = 0.02
LEVEL_TOL_M = 0.03
REST_TOL_M = 0.02
FOOTPRINT_OVERLAP_M = 0.01
#: Volumes within this ratio are one size ("the same size").
SIZE_STEP = 1.15
#: Boxes whose tops (bottoms) are this close are equally high (low).
HEIGHT_TIE_M = 0.02
#: Boxes side by side: a horizontal gap up to this counts as "next to".
NEXT_TO_GAP_M = 0.10


def overlap(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Length of the overlap of two intervals (negative: the gap between them)."""
    return min(a[1], b[1]) - max(a[0], b[0])


def z_extent(b: Box) -> tuple[float, float]:
    return b.bottom_z, b.top_z


def volume(b: Box) -> float:
    return b.size[0] * b.size[1] * b.size[2]


def columns(boxes: Sequence[Box]) -> list[list[Box]]:
    """Boxes grouped into columns (x extents overlap, transitively), left to right."""
    parent = list(range(len(boxes)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    ext = [b.extent_x() for b in boxes]
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            if overlap(ext[i], ext[j]) > COLUMN_OVERLAP_M:
                parent[find(i)] = find(j)
    groups: dict[int, list[Box]] = {}
    for i, b in enumerate(boxes):
        groups.setdefault(find(i), []).append(b)
    cols = list(groups.values())
    for c in cols:
        c.sort(key=lambda b: b.position[2])
    cols.sort(key=lambda c: (min(b.extent_x()[0] for b in c), min(b.position[0] for b in c)))
    return cols


def levels(boxes: Sequence[Box]) -> list[list[Box]]:
    """Boxes grouped by bottom height (within LEVEL_TOL_M), lowest first."""
    out: list[list[Box]] = []
    for b in sorted(boxes, key=lambda b: b.bottom_z):
        if out and b.bottom_z - out[-1][0].bottom_z <= LEVEL_TOL_M:
            out[-1].append(b)
        else:
            out.append([b])
    return out


def rests_on(a: Box, b: Box) -> bool:
    """True when ``a`` rests on ``b`` (bottom on top, footprints overlap)."""
    return (
        abs(a.bottom_z - b.top_z) <= REST_TOL_M
        and overlap(a.extent_x(), b.extent_x()) > FOOTPRINT_OVERLAP_M
        and overlap(a.extent_y(), b.extent_y()) > FOOTPRINT_OVERLAP_M
    )


def supports_of(scene: Scene) -> dict[int, tuple[int, ...]]:
    """For each box, the ids of the boxes it rests on (empty: on a board)."""
    return {
        a.id: tuple(b.id for b in scene.boxes if b.id != a.id and rests_on(a, b))
        for a in scene.boxes
    }


def point_distance(b: Box, p: tuple[float, float, float]) -> float:
    """Distance from ``p`` to the surface of ``b`` (0 inside), metres."""
    c, s = math.cos(math.radians(b.yaw_deg)), math.sin(math.radians(b.yaw_deg))
    dx, dy, dz = (p[0] - b.position[0], p[1] - b.position[1], p[2] - b.position[2])
    u, w = c * dx + s * dy, -s * dx + c * dy
    local = (u, w, dz)
    sq = 0.0
    for d, half in zip(local, (b.size[0] / 2, b.size[1] / 2, b.size[2] / 2), strict=True):
        excess = abs(d) - half
        if excess > 0:
            sq += excess * excess
    return math.sqrt(sq)


def size_groups(boxes: Sequence[Box]) -> list[list[Box]]:
    """Boxes grouped by volume, smallest group first (SIZE_STEP apart)."""
    out: list[list[Box]] = []
    for b in sorted(boxes, key=volume):
        if out and volume(b) <= volume(out[-1][-1]) * SIZE_STEP:
            out[-1].append(b)
        else:
            out.append([b])
    return out


def describe_position(b: Box, scene: Scene) -> str:
    """Where a box is on the shelf, in words: "at the top left", "in the centre"."""
    xs = [x for bb in scene.boxes for x in bb.extent_x()]
    zs = [z for bb in scene.boxes for z in z_extent(bb)]
    x0, x1 = min(xs), max(xs)
    z0, z1 = min(zs), max(zs)
    fx = (b.position[0] - x0) / (x1 - x0) if x1 > x0 else 0.5
    fz = (b.position[2] - z0) / (z1 - z0) if z1 > z0 else 0.5
    h = "left" if fx < 1 / 3 else ("right" if fx > 2 / 3 else "centre")
    single_level = len(levels(scene.boxes)) == 1
    v = "bottom" if single_level or fz < 1 / 3 else ("top" if fz > 2 / 3 else "middle")
    if v == "middle" and h == "centre":
        return "in the centre"
    if h == "centre":
        return f"at the {v} in the middle"
    return f"at the {v} {h}"
