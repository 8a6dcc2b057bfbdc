"""Geometric repair of small inconsistencies in a scene (perceived scenes are slightly off).

Three rules, applied until nothing changes:

- **Snap**: a box whose bottom is within ``snap_m`` of a support below it (a board
  or the top of a box whose footprint overlaps it) is moved vertically onto the
  highest such support. This fixes small floating gaps and small vertical
  interpenetration alike.
- **Level**: a box (drawn level: a scene has no tilt) that rests on supports it
  cannot balance on, with other supports at most ``level_m`` below it that would
  carry it, rests on those too: their tops are raised to its bottom. Heights are
  measured to a few mm, and a level box on boxes of unequal height would tilt.
- **Separate**: two boxes at overlapping heights whose footprints interpenetrate
  by at most ``push_m`` are pushed apart along x, half each, staying inside the
  shelf.

Every change is reported as a :class:`Repair`, so callers can say what was corrected.

:func:`infer_hidden_supports` is a third rule for perceived scenes only: a box that
still rests on nothing stands on something the camera did not tell apart (most
often a box of the same colour right under it, whose faces merge into one), so a
box is inferred in the gap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from core.contacts import (
    CONTACT_TOL_M,
    MIN_CONTACT_AREA_M2,
    convex_hull,
    footprint_overlap_m2,
    inside_convex,
    overlap_polygon,
    penetration_depth_m,
)
from core.scene import Box, Scene

#: How far inside its supports' polygon a box's centre must be to count as balanced.
BALANCE_MARGIN_M = 0.01


@dataclass(frozen=True)
class Repair:
    """One correction: which box, what kind (snap or separate), by how much (metres)."""

    box_id: int
    kind: str
    delta_m: tuple[float, float, float]
    detail: str

    def __str__(self) -> str:
        return f"box {self.box_id}: {self.detail}"


def repair_scene(
    scene: Scene,
    *,
    snap_m: float = 0.03,
    push_m: float = 0.02,
    level_m: float = 0.015,
    tol_m: float = 0.001,
) -> tuple[Scene, list[Repair]]:
    """Snap boxes onto their supports, level them, separate small overlaps; returns
    the repairs."""
    boxes = {b.id: b for b in scene.boxes}
    repairs: list[Repair] = []
    for _ in range(8):
        changed = _snap_all(scene, boxes, repairs, snap_m, tol_m)
        changed |= _level_all(scene, boxes, repairs, level_m, tol_m)
        changed |= _separate_all(scene, boxes, repairs, push_m, tol_m)
        if not changed:
            break
    fixed = scene.replace_boxes([boxes[b.id] for b in scene.boxes])
    return fixed, _merge(repairs)


def infer_hidden_supports(
    scene: Scene,
    *,
    min_height_m: float = 0.04,
    extend_ratio: float = 0.5,
    held: frozenset[int] = frozenset(),
    tol_m: float = CONTACT_TOL_M,
    previous: Scene | None = None,
    match_m: float = 0.08,
) -> tuple[Scene, list[Repair]]:
    """Fill the gap under every box that rests on nothing with an inferred box.

    The inferred box has the floating box's footprint (no yaw), the floating box's
    colour, and spans from the highest support under that footprint (a board or a
    box top) to the floating box's bottom. A gap thinner than ``min_height_m`` is
    closed by lowering the box, and one smaller than ``extend_ratio`` times the box's
    own height by extending the box down (its mask most likely missed a strip at the
    bottom, rather than a whole box). Lowest boxes are handled first, so a stack of
    merged boxes is filled from the bottom. Boxes in ``held`` (a cup or a hand holds
    them) are left as they are.

    With ``previous`` (the last look), an inferred box takes the id of a box of it
    that is not in ``scene`` and stood within ``match_m`` of its centre (the box
    inferred last time), and a new id follows every id of both scenes.
    """
    boxes = {b.id: b for b in scene.boxes}
    repairs: list[Repair] = []
    before = [b for b in (previous.boxes if previous else ()) if b.id not in boxes]
    next_id = max([*boxes, *(b.id for b in before)], default=0) + 1
    for box_id in sorted(boxes, key=lambda i: (boxes[i].bottom_z, i)):
        box = boxes[box_id]
        if box_id in held or box.bottom_z <= tol_m:
            continue
        if _support_height(box, boxes, scene, tol_m) is not None:
            continue
        floor = _highest_below(box, boxes, scene)
        gap = box.bottom_z - floor
        if gap < min_height_m:
            x, y, z = box.position
            boxes[box.id] = replace(box, position=(x, y, round(z - gap, 6)))
            repairs.append(
                Repair(
                    box.id,
                    "snap",
                    (0.0, 0.0, -gap),
                    f"lowered {gap * 1000:.1f} mm onto its support",
                )
            )
            continue
        if gap < extend_ratio * box.size[2]:
            x, y, z = box.position
            w, d, h = box.size
            boxes[box.id] = replace(
                box, size=(w, d, round(h + gap, 6)), position=(x, y, round(z - gap / 2, 6))
            )
            repairs.append(
                Repair(
                    box.id,
                    "extend",
                    (0.0, 0.0, -gap),
                    f"extended {gap * 100:.0f} cm down onto its support",
                )
            )
            continue
        x0, x1 = box.extent_x()
        y0, y1 = box.extent_y()
        centre = (box.position[0], round((y0 + y1) / 2, 6), round(floor + gap / 2, 6))
        same = [b for b in before if math.dist(b.position, centre) <= match_m]
        if same:
            new_id = min(same, key=lambda b: math.dist(b.position, centre)).id
            before = [b for b in before if b.id != new_id]
        else:
            new_id, next_id = next_id, next_id + 1
        boxes[new_id] = Box(
            id=new_id,
            size=(round(x1 - x0, 6), round(y1 - y0, 6), round(gap, 6)),
            position=centre,
            yaw_deg=0.0,
            color=box.color,
        )
        repairs.append(
            Repair(
                new_id,
                "infer",
                (0.0, 0.0, gap),
                f"inferred under box {box.id}, which rests on nothing seen "
                f"({gap * 100:.0f} cm gap)",
            )
        )
    return scene.replace_boxes(list(boxes.values())), repairs


def _boxes_below(box: Box, boxes: dict[int, Box]) -> list[Box]:
    """Boxes that start lower than this one and overlap its footprint: what may carry it."""
    return [
        other
        for other in boxes.values()
        if other.id != box.id
        and other.bottom_z < box.bottom_z - CONTACT_TOL_M
        and _near_xy(box, other)
        and footprint_overlap_m2(box, other) >= MIN_CONTACT_AREA_M2
    ]


def _near_xy(a: Box, b: Box) -> bool:
    """The circles around the two footprints meet (a cheap test before clipping them)."""
    reach = (math.hypot(a.size[0], a.size[1]) + math.hypot(b.size[0], b.size[1])) / 2
    return math.dist(a.position[:2], b.position[:2]) <= reach


def _highest_below(box: Box, boxes: dict[int, Box], scene: Scene) -> float:
    """Top of the highest board, or box that starts lower, under this box's footprint.

    It may be above this box's bottom (the two interpenetrate).
    """
    tops = [z for z in scene.shelf.boards if z <= box.bottom_z + CONTACT_TOL_M]
    tops += [other.top_z for other in _boxes_below(box, boxes)]
    return max(tops, default=0.0)


def _snap_all(
    scene: Scene, boxes: dict[int, Box], out: list[Repair], snap_m: float, tol_m: float
) -> bool:
    changed = False
    for box_id in sorted(boxes, key=lambda i: (boxes[i].bottom_z, i)):
        box = boxes[box_id]
        support = _support_height(box, boxes, scene, snap_m)
        if support is None:
            continue
        dz = support - box.bottom_z
        if abs(dz) > tol_m:
            x, y, z = box.position
            boxes[box.id] = replace(box, position=(x, y, round(z + dz, 6)))
            what = "lifted" if dz > 0 else "lowered"
            out.append(
                Repair(
                    box.id,
                    "snap",
                    (0.0, 0.0, dz),
                    f"{what} {abs(dz) * 1000:.1f} mm onto its support",
                )
            )
            changed = True
    return changed


def _support_height(box: Box, boxes: dict[int, Box], scene: Scene, snap_m: float) -> float | None:
    """Highest board or box top within ``snap_m`` above or below this box's bottom."""
    candidates = [z for z in scene.shelf.boards if abs(z - box.bottom_z) <= snap_m]
    candidates += [
        o.top_z for o in _boxes_below(box, boxes) if abs(o.top_z - box.bottom_z) <= snap_m
    ]
    return max(candidates) if candidates else None


def _balanced(box: Box, supports: list[Box]) -> bool:
    """The box's centre lies over the polygon of its contacts with ``supports``."""
    corners = [p for s in supports for p in overlap_polygon(box, s)]
    centre = (box.position[0], box.position[1])
    return inside_convex(centre, convex_hull(corners), BALANCE_MARGIN_M)


def _level_all(
    scene: Scene, boxes: dict[int, Box], out: list[Repair], level_m: float, tol_m: float
) -> bool:
    changed = False
    for box_id in sorted(boxes, key=lambda i: (boxes[i].bottom_z, i)):
        box = boxes[box_id]
        if any(abs(z - box.bottom_z) <= tol_m for z in scene.shelf.boards):
            continue  # a board carries any box
        below = _boxes_below(box, boxes)
        resting = [o for o in below if abs(o.top_z - box.bottom_z) <= tol_m]
        lower = [o for o in below if tol_m < box.bottom_z - o.top_z <= level_m]
        if not resting or not lower or _balanced(box, resting):
            continue
        if not _balanced(box, resting + lower):
            continue  # levelling would not carry it either: physics will say it falls
        for o in lower:
            dz = box.bottom_z - o.top_z
            height = o.size[2] + dz
            x, y, _ = o.position
            boxes[o.id] = replace(
                o,
                size=(o.size[0], o.size[1], round(height, 6)),
                position=(x, y, round(o.bottom_z + height / 2, 6)),
            )
            out.append(
                Repair(
                    o.id,
                    "level",
                    (0.0, 0.0, dz),
                    f"raised {dz * 1000:.1f} mm to carry box {box.id} level",
                )
            )
        changed = True
    return changed


def _separate_all(
    scene: Scene, boxes: dict[int, Box], out: list[Repair], push_m: float, tol_m: float
) -> bool:
    changed = False
    ids = sorted(boxes)
    for i, a_id in enumerate(ids):
        for b_id in ids[i + 1 :]:
            a, b = boxes[a_id], boxes[b_id]
            depth = penetration_depth_m(a, b)
            vertical = min(a.top_z, b.top_z) - max(a.bottom_z, b.bottom_z)
            if depth <= tol_m or depth > push_m or vertical <= depth:
                continue  # apart, too deep to guess, or a vertical overlap (snap's job)
            left, right = (a, b) if a.position[0] <= b.position[0] else (b, a)
            shift = depth / 2 + tol_m / 2
            for box, push in ((left, -shift), (right, shift)):
                x0, x1 = box.extent_x()
                dx = min(max(push, -x0), scene.shelf.width - x1)
                x, y, z = box.position
                boxes[box.id] = replace(box, position=(round(x + dx, 6), y, z))
                out.append(
                    Repair(
                        box.id,
                        "separate",
                        (dx, 0.0, 0.0),
                        f"moved {abs(dx) * 1000:.1f} mm sideways",
                    )
                )
            changed = True
    return changed


def _merge(repairs: list[Repair]) -> list[Repair]:
    """One repair per box and kind, deltas summed."""
    merged: dict[tuple[int, str], Repair] = {}
    for r in repairs:
        key = (r.box_id, r.kind)
        if key in merged:
            d = tuple(a + b for a, b in zip(merged[key].delta_m, r.delta_m, strict=True))
            size = max(abs(v) for v in d) * 1000
            verb = merged[key].detail.split(" ")[0]
            rest = merged[key].detail.split("mm", 1)[1]
            merged[key] = Repair(r.box_id, r.kind, d, f"{verb} {size:.1f} mm{rest}")  # type: ignore[arg-type]
        else:
            merged[key] = r
    return list(merged.values())
