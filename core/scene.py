"""Scene format v1: the one description of a shelf's boxes.

Perception produces it, the planner consumes it, the simulator builds it, logs
carry it and tests share it. See docs/scene-format.md for the format itself.

Frame: origin at the front-left corner of the lowest board's top surface; x to
the right along the shelf as seen from the front, y into the shelf (0 at the
front edge), z up. Metres and degrees.

Errors::

    ValueError
    └── SceneError          any invalid scene; the message names the field by path
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

SCENE_VERSION = 1
#: RGB in 0..1 of each scene colour (what the simulated camera sees).
PALETTE_RGB: dict[str, tuple[float, float, float]] = {
    "brown": (0.62, 0.45, 0.28),
    "white": (0.92, 0.92, 0.90),
    "blue": (0.15, 0.30, 0.75),
    "red": (0.78, 0.13, 0.12),
    "green": (0.16, 0.58, 0.22),
    "yellow": (0.93, 0.80, 0.15),
    "black": (0.08, 0.08, 0.08),
    "gray": (0.50, 0.50, 0.52),
}
COLORS: tuple[str, ...] = tuple(PALETTE_RGB)
#: Tolerance for "inside the shelf" checks: perception and physics both leave
#: sub-millimetre residue at the walls and boards.
BOUNDS_TOL_M = 0.002

_SHELF_KEYS = ("width", "depth", "height", "boards")
_BOX_KEYS = ("id", "size", "position", "yaw_deg", "color", "label")
_SCENE_KEYS = ("version", "shelf", "boxes")


class SceneError(ValueError):
    """A scene that does not follow scene format v1; the message names the field."""


@dataclass(frozen=True, kw_only=True)
class Shelf:
    """Shelf dimensions in metres; ``boards`` are board top heights, lowest first (0.0)."""

    width: float = 1.0
    depth: float = 0.30
    height: float = 1.60
    boards: tuple[float, ...] = (0.0,)


@dataclass(frozen=True, kw_only=True)
class Box:
    """One box: centre ``position`` and ``size`` (own x, y, z extents before yaw), metres."""

    id: int
    size: tuple[float, float, float]
    position: tuple[float, float, float]
    yaw_deg: float = 0.0
    color: str = "brown"
    label: bool = False

    @property
    def bottom_z(self) -> float:
        return self.position[2] - self.size[2] / 2

    @property
    def top_z(self) -> float:
        return self.position[2] + self.size[2] / 2

    def footprint_xy(self) -> list[tuple[float, float]]:
        """Corners of the box's footprint in the shelf's x-y plane, counter-clockwise."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        hx, hy = self.size[0] / 2, self.size[1] / 2
        cx, cy = self.position[0], self.position[1]
        corners = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
        return [(cx + c * u - s * v, cy + s * u + c * v) for u, v in corners]

    def extent_x(self) -> tuple[float, float]:
        xs = [p[0] for p in self.footprint_xy()]
        return min(xs), max(xs)

    def extent_y(self) -> tuple[float, float]:
        ys = [p[1] for p in self.footprint_xy()]
        return min(ys), max(ys)

    def front_overlap(self, other: Box) -> float:
        """The fraction of this box's front (its x-z extent) that ``other``'s covers."""
        (ax0, ax1), (bx0, bx1) = self.extent_x(), other.extent_x()
        dx = min(ax1, bx1) - max(ax0, bx0)
        dz = min(self.top_z, other.top_z) - max(self.bottom_z, other.bottom_z)
        return max(dx, 0.0) * max(dz, 0.0) / ((ax1 - ax0) * self.size[2])


@dataclass(frozen=True, kw_only=True)
class Scene:
    """A shelf and the boxes on it. Immutable; ``replace_boxes`` makes a changed copy."""

    shelf: Shelf = field(default_factory=Shelf)
    boxes: tuple[Box, ...] = ()
    version: int = SCENE_VERSION

    def __post_init__(self) -> None:
        _check_scene(self)

    def box(self, box_id: int) -> Box:
        """The box with this id; raises KeyError naming the ids present."""
        for b in self.boxes:
            if b.id == box_id:
                return b
        raise KeyError(f"no box {box_id} in the scene (ids: {self.ids()})")

    def ids(self) -> list[int]:
        return [b.id for b in self.boxes]

    def replace_boxes(self, boxes: Sequence[Box]) -> Scene:
        return replace(self, boxes=tuple(boxes))

    def without(self, box_id: int) -> Scene:
        self.box(box_id)
        return self.replace_boxes([b for b in self.boxes if b.id != box_id])

    # --- serialisation -------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "version": self.version,
            "shelf": {
                "width": self.shelf.width,
                "depth": self.shelf.depth,
                "height": self.shelf.height,
                "boards": list(self.shelf.boards),
            },
            "boxes": [
                {
                    "id": b.id,
                    "size": list(b.size),
                    "position": list(b.position),
                    "yaw_deg": b.yaw_deg,
                    "color": b.color,
                    "label": b.label,
                }
                for b in self.boxes
            ],
        }

    def dumps(self) -> str:
        """Canonical JSON text (same scene, same bytes)."""
        return json.dumps(self.to_dict(), indent=2) + "\n"

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(self.dumps(), encoding="utf-8")
        return p

    @classmethod
    def from_dict(cls, data: object) -> Scene:
        """Validate and build a scene; raises SceneError naming the bad field by path."""
        d = _mapping(data, "scene", _SCENE_KEYS)
        version = d.get("version")
        if version != SCENE_VERSION:
            raise SceneError(
                f"version: unsupported scene version {version!r}; this shelfmate reads version 1"
            )
        shelf = _parse_shelf(d.get("shelf"))
        raw_boxes = d.get("boxes")
        if not isinstance(raw_boxes, list):
            raise SceneError("boxes must be a list")
        boxes = tuple(_parse_box(b, f"boxes[{i}]") for i, b in enumerate(raw_boxes))
        return cls(shelf=shelf, boxes=boxes)

    @classmethod
    def loads(cls, text: str) -> Scene:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise SceneError(f"not JSON: {e.msg} at line {e.lineno} column {e.colno}") from e
        return cls.from_dict(data)

    @classmethod
    def load(cls, path: str | Path) -> Scene:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as e:
            raise SceneError(f"cannot read scene file {p}: {e.strerror}") from e
        except UnicodeDecodeError as e:
            raise SceneError(f"scene file {p} is not UTF-8 text") from e
        try:
            return cls.loads(text)
        except SceneError as e:
            raise SceneError(f"{p}: {e}") from e


# --- parsing --------------------------------------------------------------


def _mapping(
    value: object, path: str, allowed: Sequence[str], optional: Sequence[str] = ()
) -> Mapping[str, object]:
    if not isinstance(value, Mapping):
        raise SceneError(f"{path} must be an object")
    for key in value:
        if key not in allowed:
            raise SceneError(f"{path}: unknown field {key!r} (allowed: {', '.join(allowed)})")
    for key in allowed:
        if key not in value and key not in optional:
            raise SceneError(f"{path}.{key} is missing")
    return value


def _number(value: object, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SceneError(f"{path} must be a number, got {value!r}")
    f = float(value)
    if not math.isfinite(f):
        raise SceneError(f"{path} must be finite, got {value!r}")
    return f


def _vector3(value: object, path: str) -> tuple[float, float, float]:
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise SceneError(f"{path} must be a list of 3 numbers")
    x, y, z = (_number(v, f"{path}[{i}]") for i, v in enumerate(value))
    return (x, y, z)


def _parse_shelf(value: object) -> Shelf:
    d = _mapping(value, "shelf", _SHELF_KEYS)
    dims = {k: _number(d[k], f"shelf.{k}") for k in ("width", "depth", "height")}
    boards_raw = d["boards"]
    if not isinstance(boards_raw, list) or not boards_raw:
        raise SceneError("shelf.boards must be a non-empty list of board heights")
    boards = tuple(_number(v, f"shelf.boards[{i}]") for i, v in enumerate(boards_raw))
    return Shelf(boards=boards, **dims)


def _parse_box(value: object, path: str) -> Box:
    d = _mapping(value, path, _BOX_KEYS, optional=("yaw_deg", "label"))
    box_id = d["id"]
    if isinstance(box_id, bool) or not isinstance(box_id, int):
        raise SceneError(f"{path}.id must be a positive integer, got {box_id!r}")
    color = d["color"]
    if not isinstance(color, str):
        raise SceneError(f"{path}.color must be a string")
    label = d.get("label", False)
    if not isinstance(label, bool):
        raise SceneError(f"{path}.label must be true or false, got {label!r}")
    return Box(
        id=box_id,
        size=_vector3(d["size"], f"{path}.size"),
        position=_vector3(d["position"], f"{path}.position"),
        yaw_deg=_number(d.get("yaw_deg", 0.0), f"{path}.yaw_deg"),
        color=color,
        label=label,
    )


# --- semantic checks (also run on scenes built in code) ---------------------


def _check_scene(scene: Scene) -> None:
    if scene.version != SCENE_VERSION:
        raise SceneError(f"version: unsupported scene version {scene.version!r}")
    _check_shelf(scene.shelf)
    seen: dict[int, int] = {}
    for i, box in enumerate(scene.boxes):
        _check_box(box, f"boxes[{i}]", scene.shelf)
        if box.id in seen:
            raise SceneError(f"boxes[{i}].id {box.id} duplicates boxes[{seen[box.id]}].id")
        seen[box.id] = i


def _check_shelf(shelf: Shelf) -> None:
    for name in ("width", "depth", "height"):
        v = getattr(shelf, name)
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise SceneError(f"shelf.{name} must be > 0, got {v!r}")
    if not shelf.boards or shelf.boards[0] != 0.0:
        raise SceneError("shelf.boards[0] must be 0.0 (the frame's origin is the lowest board)")
    for i in range(1, len(shelf.boards)):
        if not shelf.boards[i - 1] < shelf.boards[i] < shelf.height:
            raise SceneError(
                f"shelf.boards[{i}] must be above shelf.boards[{i - 1}] and below shelf.height"
            )


def _check_box(box: Box, path: str, shelf: Shelf) -> None:
    if box.id <= 0:
        raise SceneError(f"{path}.id must be a positive integer, got {box.id}")
    for i, s in enumerate(box.size):
        if not (math.isfinite(s) and s > 0):
            raise SceneError(f"{path}.size[{i}] must be > 0, got {s!r}")
    for i, v in enumerate(box.position):
        if not math.isfinite(v):
            raise SceneError(f"{path}.position[{i}] must be finite, got {v!r}")
    if not (math.isfinite(box.yaw_deg) and -180.0 <= box.yaw_deg <= 180.0):
        raise SceneError(f"{path}.yaw_deg must be within [-180, 180], got {box.yaw_deg!r}")
    if box.color not in COLORS:
        raise SceneError(f"{path}.color {box.color!r} is not one of {', '.join(COLORS)}")
    _check_inside(box, path, shelf)


def _check_inside(box: Box, path: str, shelf: Shelf) -> None:
    where = f"{path} (id {box.id}) lies outside the shelf:"
    x0, x1 = box.extent_x()
    tol = BOUNDS_TOL_M
    if x0 < -tol:
        raise SceneError(f"{where} its left side is at x={x0:.3f} m, the shelf starts at 0")
    if x1 > shelf.width + tol:
        raise SceneError(
            f"{where} its right side is at x={x1:.3f} m, the shelf ends at {shelf.width:.3f} m"
        )
    if box.bottom_z < -tol:
        raise SceneError(f"{where} its bottom is at z={box.bottom_z:.3f} m, below the lowest board")
    if box.top_z > shelf.height + tol:
        raise SceneError(
            f"{where} its top is at z={box.top_z:.3f} m, above the shelf's "
            f"height {shelf.height:.3f} m"
        )
    # Boxes may overhang the front or back edge (the paper's 0.31 m deep box on a
    # 0.30 m shelf does), but their centre must lie over the boards.
    y = box.position[1]
    if not -tol <= y <= shelf.depth + tol:
        raise SceneError(
            f"{where} its centre is at y={y:.3f} m, off the boards (0 to {shelf.depth:.3f} m)"
        )
