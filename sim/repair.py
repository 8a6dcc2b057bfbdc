"""Geometric repair of small inconsistencies in a scene (perceived scenes are slightly off).

Two rules, applied until nothing changes:

- **Snap**: a box whose bottom is within ``snap_m`` of a support below it (a board
  or the top of a box whose footprint overlaps it) is moved vertically onto the
  highest such support. This fixes small floating gaps and small vertical
  interpenetration alike.
- **Separate**: two boxes at overlapping heights whose footprints interpenetrate
  by at most ``push_m`` are pushed apart along x, half each, staying inside the
  shelf.

Every change is reported as a :class:`Repair`, so callers can say what was corrected.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from sim.check import CONTACT_TOL_M, MIN_CONTACT_AREA_M2, footprint_overlap_m2, penetration_depth_m
from sim.scene import Box, Scene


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
    scene: Scene, *, snap_m: float = 0.03, push_m: float = 0.02, tol_m: float = 0.001
) -> tuple[Scene, list[Repair]]:
    """Snap boxes onto their supports and separate small overlaps; returns the repairs."""
    boxes = {b.id: b for b in scene.boxes}
    repairs: list[Repair] = []
    for _ in range(8):
        changed = _snap_all(scene, boxes, repairs, snap_m, tol_m)
        changed |= _separate_all(scene, boxes, repairs, push_m, tol_m)
        if not changed:
            break
    fixed = scene.replace_boxes([boxes[b.id] for b in scene.boxes])
    return fixed, _merge(repairs)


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
    for other in boxes.values():
        if other.id == box.id or other.bottom_z >= box.bottom_z - CONTACT_TOL_M:
            continue  # only boxes that start below this one can carry it
        if (
            abs(other.top_z - box.bottom_z) <= snap_m
            and footprint_overlap_m2(box, other) >= MIN_CONTACT_AREA_M2
        ):
            candidates.append(other.top_z)
    return max(candidates) if candidates else None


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
