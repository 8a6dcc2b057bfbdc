"""Deterministic resolution of a referring expression against a Scene.

Owns the resolver's rules (docs/interaction.md, "Resolver"): attributes filter
first (box number, colour, label, relation to another box, size relative to
the remaining boxes), then position picks among what is left (ordinal column,
left/right/centre column, top/bottom/middle within it), then a pointed point,
if any, picks the candidate nearest to it. What remains is the candidate set:
one box is the target; none or several make a clarifying question.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from core.scene import Box, Scene
from interaction import spatial
from interaction.parser import Ordinal, RefExpr, Relation

Point = tuple[float, float, float]
#: A pointed point farther than this from every candidate's surface points at none.
POINT_MAX_DISTANCE_M = 0.35
#: Two centres this close along x are "equally left".
X_TIE_M = 0.03


@dataclass(frozen=True, kw_only=True)
class Resolution:
    """The boxes a referring expression may mean.

    Attributes:
        candidates: ids still possible, in scene order (one: resolved).
        ask_to_point: deictic words and several candidates, but no pointed point.
        missing: why nothing matched ("box 9", "orange box"), empty when something did.
    """

    candidates: tuple[int, ...]
    ask_to_point: bool = False
    missing: str = ""


def resolve(
    ref: RefExpr,
    scene: Scene,
    *,
    point: Point | None = None,
    within: Sequence[int] | None = None,
    last_target: int | None = None,
) -> Resolution:
    """Resolve ``ref`` in ``scene``; ``within`` restricts the head to pending candidates."""
    pool = list(scene.boxes)
    if within is not None:
        allowed = set(within)
        pool = [b for b in pool if b.id in allowed]
    if ref.pronoun and last_target is not None and last_target in scene.ids():
        return Resolution(candidates=(last_target,))
    boxes, missing = _filter(ref, scene, pool, point)
    ex = ref.exclude
    if boxes and ex is not None and (ex.has_constraints() or point is not None):
        # Left out, judged among the boxes in question ("not the top one" of the two
        # asked about; "the blue one, not the big one": the big boxes of the shelf).
        left_out = {b.id for b in _filter(ex, scene, pool, point)[0]}
        boxes = [b for b in boxes if b.id not in left_out]
        missing = missing or "box other than that"
    if not boxes:
        return Resolution(candidates=(), missing=missing)
    if len(boxes) > 1 and point is not None:
        near = _nearest(boxes, point)
        if near is not None:
            return Resolution(candidates=(near.id,))
        if ref.deictic or ref.pronoun:
            return Resolution(candidates=_ids(boxes), ask_to_point=True)
    if len(boxes) > 1 and (ref.deictic or ref.pronoun):
        return Resolution(candidates=_ids(boxes), ask_to_point=True)
    return Resolution(candidates=_ids(boxes))


def candidates_of(ref: RefExpr, scene: Scene, point: Point | None = None) -> list[Box]:
    """All boxes ``ref`` may mean (an anchor of a relation: no clarification needed)."""
    boxes, _ = _filter(ref, scene, list(scene.boxes), point)
    if len(boxes) > 1 and point is not None and (ref.deictic or ref.pronoun):
        near = _nearest(boxes, point)
        if near is not None:
            return [near]
    return boxes


def _ids(boxes: Sequence[Box]) -> tuple[int, ...]:
    return tuple(sorted(b.id for b in boxes))


def _filter(
    ref: RefExpr, scene: Scene, pool: list[Box], point: Point | None
) -> tuple[list[Box], str]:
    if ref.ids:
        # A number said out loud wins over pending candidates: the person changed their mind.
        named = [b for b in scene.boxes if b.id in set(ref.ids)]
        if not named:
            return [], " and ".join(f"box {i}" for i in ref.ids)
        pool = named
    if ref.colours:
        pool = [b for b in pool if b.color in ref.colours]
        if not pool:
            return [], f"{' or '.join(ref.colours)} box"
    if ref.label is not None:
        pool = [b for b in pool if b.label == ref.label]
        if not pool:
            return [], "box with a label" if ref.label else "box without a label"
    if ref.relation is not None:
        pool = _related(ref.relation, scene, pool, point)
        if not pool:
            return [], "box in that place"
    if ref.size is not None:
        pool = _by_size(pool, ref.size)
    if ref.ordinal is not None and ref.ordinal.axis == "x":
        pool = _counted(_by_ordinal_x, pool, scene, ref.ordinal)
        if not pool:
            return [], "column that far along"
    if ref.h is not None:
        pool = _by_h(pool, ref.h)
    if ref.ordinal is not None and ref.ordinal.axis == "z":
        pool = _counted(_by_ordinal_z, pool, scene, ref.ordinal)
        if not pool:
            return [], "box that high up"
    if ref.v is not None:
        pool = _by_v(pool, ref.v)
    if ref.middle and ref.h is None and ref.v is None:
        pool = _by_h(pool, "center")
        if len(pool) > 1:
            pool = _by_v(pool, "middle")
    return pool, ""


def _nearest(boxes: Sequence[Box], point: Point) -> Box | None:
    ranked = sorted(boxes, key=lambda b: spatial.point_distance(b, point))
    if spatial.point_distance(ranked[0], point) > POINT_MAX_DISTANCE_M:
        return None
    return ranked[0]


def _related(rel: Relation, scene: Scene, pool: list[Box], point: Point | None) -> list[Box]:
    anchors = candidates_of(rel.anchor, scene, point)
    anchor_ids = {a.id for a in anchors}
    pool = [b for b in pool if b.id not in anchor_ids]
    if not anchors:
        return []
    if rel.kind == "on":
        direct = [b for b in pool if any(spatial.rests_on(b, a) for a in anchors)]
        if direct:
            return direct
        return [
            b
            for b in pool
            if any(
                spatial.overlap(b.extent_x(), a.extent_x()) > spatial.FOOTPRINT_OVERLAP_M
                and b.bottom_z >= a.top_z - spatial.REST_TOL_M
                for a in anchors
            )
        ]
    if rel.kind == "under":
        direct = [b for b in pool if any(spatial.rests_on(a, b) for a in anchors)]
        if direct:
            return direct
        return [
            b
            for b in pool
            if any(
                spatial.overlap(b.extent_x(), a.extent_x()) > spatial.FOOTPRINT_OVERLAP_M
                and b.top_z <= a.bottom_z + spatial.REST_TOL_M
                for a in anchors
            )
        ]
    if rel.kind in ("left_of", "right_of"):
        left = rel.kind == "left_of"

        def gap(b: Box, a: Box) -> float:
            bx, ax = b.extent_x(), a.extent_x()
            return ax[0] - bx[1] if left else bx[0] - ax[1]

        def beside(b: Box, a: Box) -> bool:
            side_ok = b.position[0] < a.position[0] if left else b.position[0] > a.position[0]
            return side_ok and gap(b, a) > -spatial.COLUMN_OVERLAP_M

        def z_share(b: Box, a: Box) -> float:
            ov = spatial.overlap(spatial.z_extent(b), spatial.z_extent(a))
            return ov / min(b.size[2], a.size[2])

        # Same height first (half the lower box's height shared), then any overlap, then any.
        level = [b for b in pool if any(beside(b, a) and z_share(b, a) >= 0.5 for a in anchors)]
        touching = [b for b in pool if any(beside(b, a) and z_share(b, a) > 0.05 for a in anchors)]
        chosen = level or touching or [b for b in pool if any(beside(b, a) for a in anchors)]
        if not chosen:
            return []
        best = {b.id: min(gap(b, a) for a in anchors if beside(b, a)) for b in chosen}
        g0 = min(best.values())
        return [b for b in chosen if best[b.id] <= g0 + X_TIE_M]
    # next_to: side by side at the same height, or touching above/below as a last resort.
    side = [
        b
        for b in pool
        if any(
            spatial.overlap(spatial.z_extent(b), spatial.z_extent(a)) > 0.01
            and -spatial.overlap(b.extent_x(), a.extent_x()) <= spatial.NEXT_TO_GAP_M
            for a in anchors
        )
    ]
    return side


def _by_size(pool: list[Box], size: str) -> list[Box]:
    groups = spatial.size_groups(pool)
    if len(groups) <= 1:
        return pool
    if size == "small":
        return groups[0]
    if size == "large":
        return groups[-1]
    middle = [b for g in groups[1:-1] for b in g]
    return middle or pool


def _counted(
    by: Callable[[list[Box], Ordinal], list[Box]], pool: list[Box], scene: Scene, o: Ordinal
) -> list[Box]:
    """The ordinal counted among the described boxes ("the second blue box from the
    left"); if they do not reach that far and the ordinal names a place on the shelf
    (``of_shelf``), counted over the whole shelf and kept to the described boxes ("the
    red box third from the left": the red one in column three)."""
    picked = by(pool, o)
    if picked or not o.of_shelf or len(pool) == len(scene.boxes):
        return picked
    ids = {b.id for b in pool}
    return [b for b in by(list(scene.boxes), o) if b.id in ids]


def _by_ordinal_x(pool: list[Box], o: Ordinal) -> list[Box]:
    cols = spatial.columns(pool)
    if o.side == "right":
        cols = cols[::-1]
    k = o.k or 1
    if k > len(cols):
        return []
    return cols[k - 1]


def _by_ordinal_z(pool: list[Box], o: Ordinal) -> list[Box]:
    k = o.k or 1
    cols = spatial.columns(pool)
    if len(cols) == 1:
        ordered = sorted(pool, key=lambda b: b.position[2], reverse=o.side == "top")
        return [ordered[k - 1]] if k <= len(ordered) else []
    lv = spatial.levels(pool)
    if o.side == "top":
        lv = lv[::-1]
    return lv[k - 1] if k <= len(lv) else []


def _by_h(pool: list[Box], h: str) -> list[Box]:
    if not pool:
        return pool
    cols = spatial.columns(pool)
    if len(cols) == 1:
        if len(pool) <= 1:
            return pool
        # One column: "the left one" still means the one whose centre is further left.
        xs = sorted(pool, key=lambda b: b.position[0])
        if h == "left" and xs[1].position[0] - xs[0].position[0] > X_TIE_M:
            return [xs[0]]
        if h == "right" and xs[-1].position[0] - xs[-2].position[0] > X_TIE_M:
            return [xs[-1]]
        return pool
    if h == "left":
        return cols[0]
    if h == "right":
        return cols[-1]
    if len(cols) % 2 == 1:
        return cols[len(cols) // 2]
    lo = min(b.extent_x()[0] for b in pool)
    hi = max(b.extent_x()[1] for b in pool)
    mid = (lo + hi) / 2

    def centre(c: list[Box]) -> float:
        return (min(b.extent_x()[0] for b in c) + max(b.extent_x()[1] for b in c)) / 2

    ranked = sorted(cols, key=lambda c: abs(centre(c) - mid))
    if abs(abs(centre(ranked[0]) - mid) - abs(centre(ranked[1]) - mid)) <= X_TIE_M:
        return ranked[0] + ranked[1]
    return ranked[0]


def _by_v(pool: list[Box], v: str) -> list[Box]:
    if len(pool) <= 1:
        return pool
    if v == "top":
        top = max(b.top_z for b in pool)
        return [b for b in pool if b.top_z >= top - spatial.HEIGHT_TIE_M]
    if v == "bottom":
        low = min(b.bottom_z for b in pool)
        return [b for b in pool if b.bottom_z <= low + spatial.HEIGHT_TIE_M]
    ordered = sorted(pool, key=lambda b: b.position[2])
    n = len(ordered)
    if n == 2:
        return ordered
    if n % 2 == 1:
        return [ordered[n // 2]]
    return ordered[n // 2 - 1 : n // 2 + 1]
