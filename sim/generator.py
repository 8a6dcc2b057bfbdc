"""Seeded stack generator: plausible shelves of 1-40 boxes, settled by physics.

A layout is planned on a skyline (every box rests on a board or on the tops of
boxes below it, with its centre of mass inside its supports and a small gap to
its neighbours): columns, bridges (a long box across two stacks), pyramids (a box
across the gap between two boxes), offsets and small yaw. The boxes are then
placed in a PyBullet world a hair above their supports, dropped and settled, and
what is emitted is the settled scene, checked by :mod:`sim.check`.

Same seed and arguments, same scene, byte for byte: the generator owns its
``numpy.random.Generator`` and PyBullet is deterministic for a fixed sequence of
calls.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from core.catalogue import OTHER_SIZES, PAPER_SIZES
from core.contacts import check_settled
from core.scene import COLORS, Box, Scene, Shelf
from sim.check import check_stable
from sim.world import PhysicsConfig, ShelfWorld

MAX_BOXES = 40
_COLOR_WEIGHTS = (0.45, 0.12, 0.09, 0.08, 0.08, 0.07, 0.05, 0.06)

WALL_GAP_M = 0.008
MIN_GAP_M = 0.006
#: Tops closer than this are one level (float sums of box heights).
LEVEL_TOL_M = 1e-6
SUPPORT_MARGIN_M = 0.03
MIN_SUPPORT_OVERLAP_M = 0.04
DROP_GAP_M = 0.0005
TOP_CLEARANCE_M = 0.01
#: Towers taller than this many times their narrowest base rock in physics (and
#: in a warehouse): along x (width) and y (depth into the shelf).
SLENDER_X = 10.0
SLENDER_Y = 5.0
#: A settled box may drift this far from its planned pose before the layout is rejected.
MAX_SETTLE_DRIFT_M = 0.006


class GeneratorError(RuntimeError):
    """The generator could not build the requested stack."""


@dataclass(frozen=True)
class _Style:
    """Per-scene randomised taste: how tall, how aligned, how messy."""

    height_scale_m: float
    w_align: float
    w_straddle: float
    w_side: float
    offset_max_m: float
    yaw_max_deg: float
    p_yaw: float
    p_repeat: float  # reuse the last box's size: equal neighbours make bridges possible


@dataclass(frozen=True)
class _Placement:
    size: tuple[float, float, float]
    x: float
    y: float
    z: float
    yaw_deg: float
    ext: tuple[float, float]  # x extent after yaw
    base_w: float  # narrowest width of the column this box stands on (itself included)
    base_d: float  # shallowest depth of that column

    @property
    def top(self) -> float:
        return self.z + self.size[2] / 2

    @property
    def bottom(self) -> float:
        return self.z - self.size[2] / 2


def generate_scene(
    seed: int,
    n_boxes: int,
    *,
    shelf: Shelf | None = None,
    physics: PhysicsConfig | None = None,
) -> Scene:
    """A settled, seeded stack of ``n_boxes`` boxes.

    Raises:
        ValueError: ``n_boxes`` outside 1-40 or a negative seed.
        GeneratorError: no stable layout was found (not seen for the default shelf).
    """
    if not 1 <= n_boxes <= MAX_BOXES:
        raise ValueError(f"n_boxes must be within 1-{MAX_BOXES}, got {n_boxes}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    shelf = shelf or Shelf()
    rng = np.random.default_rng(seed)
    for _attempt in range(40):
        layout = _plan_layout(rng, shelf, n_boxes)
        if len(layout) < n_boxes:
            continue
        scene = _settle(rng, shelf, layout, physics)
        if scene is not None:
            return scene
    raise GeneratorError(f"no stable layout of {n_boxes} boxes found for seed {seed}")


# --- layout planning ----------------------------------------------------------


def _style(rng: np.random.Generator, n: int) -> _Style:
    dense = n > 25  # near capacity: fill flat and tidy, or the boxes do not fit
    return _Style(
        height_scale_m=float(rng.uniform(0.08, 0.25) if dense else rng.uniform(0.12, 0.8)),
        w_align=float(rng.uniform(0.2, 1.0)),
        w_straddle=float(rng.uniform(0.0, 1.0)),
        w_side=float(rng.uniform(0.2, 1.0)),
        offset_max_m=float(rng.choice([0.0, 0.01, 0.03])),
        yaw_max_deg=float(rng.choice([0.0, 3.0, 6.0])),
        p_yaw=float(rng.uniform(0.0, 0.5)),
        p_repeat=float(rng.uniform(0.3, 0.7)),
    )


def _pick_size(
    rng: np.random.Generator, free_area_m2: float, remaining: int, misses: int
) -> tuple[float, float, float]:
    """A box size whose front area suits the room left for the boxes still to place.

    After repeated misses (nowhere to put the box) the pool shrinks to small boxes.
    """
    target = 0.5 * free_area_m2 / max(1, remaining) / (1 + misses / 4)
    pool = [*PAPER_SIZES, *OTHER_SIZES]
    fits = [s for s in pool if s[0] * s[2] <= target] or [min(pool, key=lambda s: s[0] * s[2])]
    size = fits[int(rng.integers(len(fits)))]
    if size in PAPER_SIZES:
        return size
    # Heights stay nominal so that neighbouring stacks reach equal tops (bridges).
    jitter = rng.uniform(-0.005, 0.005, size=2)
    return (round(size[0] + float(jitter[0]), 3), round(size[1] + float(jitter[1]), 3), size[2])


def _free_area(shelf: Shelf, placed: list[_Placement]) -> float:
    """Front area still free below the height that stable towers reach."""
    used = sum(p.size[0] * p.size[2] for p in placed)
    usable_height = min(shelf.height, SLENDER_Y * 0.25)
    return max(0.0, shelf.width * usable_height - used)


def _candidate_xs(
    rng: np.random.Generator, placed: list[_Placement], half: float, style: _Style
) -> list[tuple[float, float]]:
    """Candidate centres (x, kind weight): beside a box, on a box, across two boxes."""
    cands = [(WALL_GAP_M + half + float(rng.uniform(0, 0.02)), style.w_side)]
    for p in placed:
        gap = MIN_GAP_M + float(rng.uniform(0, 0.025))
        cands.append((p.ext[1] + gap + half, style.w_side))
        cands.append((p.ext[0] - gap - half, style.w_side * 0.5))
        off = float(rng.uniform(-style.offset_max_m, style.offset_max_m))
        cands.append((p.x + off, style.w_align))
    tops = sorted(placed, key=lambda p: p.x)
    for a, b in itertools.pairwise(tops):
        if abs(a.top - b.top) < LEVEL_TOL_M:
            cands.append(((a.x + b.x) / 2, style.w_straddle))
    return cands


def _evaluate(
    x: float,
    size: tuple[float, float, float],
    ext_half: float,
    placed: list[_Placement],
    shelf: Shelf,
) -> tuple[float, float, float] | None:
    """(bottom, base width, base depth) for a box centred at ``x``, or None if it can't go there."""
    lo, hi = x - ext_half, x + ext_half
    if lo < WALL_GAP_M - 1e-9 or hi > shelf.width - WALL_GAP_M + 1e-9:
        return None
    under = [p for p in placed if p.ext[0] < hi and p.ext[1] > lo]
    bottom = max((p.top for p in under), default=0.0)
    top = bottom + size[2]
    if top > shelf.height - TOP_CLEARANCE_M:
        return None
    for p in placed:  # lateral clearance to neighbours at the same height
        near = p.ext[0] < hi + MIN_GAP_M and p.ext[1] > lo - MIN_GAP_M
        if near and p.bottom < top - 1e-9 and p.top > bottom + 1e-9:
            return None
    if bottom == 0.0:
        return (bottom, size[0], size[1])
    supports = [p for p in under if abs(p.top - bottom) < LEVEL_TOL_M]
    spans = [(max(lo, p.ext[0]), min(hi, p.ext[1])) for p in supports]
    spans = [s for s in spans if s[1] - s[0] >= MIN_SUPPORT_OVERLAP_M]
    if not spans:
        return None
    s_lo, s_hi = min(s[0] for s in spans), max(s[1] for s in spans)
    if not s_lo + SUPPORT_MARGIN_M <= x <= s_hi - SUPPORT_MARGIN_M:
        return None
    base_w = min(size[0], max(p.base_w for p in supports))
    base_d = min(size[1], *(p.base_d for p in supports))
    if top > SLENDER_X * base_w or top > SLENDER_Y * base_d:
        return None
    return (bottom, base_w, base_d)


def _plan_layout(rng: np.random.Generator, shelf: Shelf, n: int) -> list[_Placement]:
    style = _style(rng, n)
    placed: list[_Placement] = []
    misses = 0
    for _ in range(60 * n):
        if len(placed) == n:
            break
        if placed and misses == 0 and rng.random() < style.p_repeat:
            size = placed[-1].size
        else:
            size = _pick_size(rng, _free_area(shelf, placed), n - len(placed), misses)
        yaw = (
            float(rng.uniform(-style.yaw_max_deg, style.yaw_max_deg))
            if rng.random() < style.p_yaw
            else 0.0
        )
        c, s = abs(math.cos(math.radians(yaw))), abs(math.sin(math.radians(yaw)))
        ext_half = (size[0] * c + size[1] * s) / 2
        ext_y = size[0] * s + size[1] * c
        options: list[tuple[float, float, float, float, float]] = []  # x, bottom, w, base w, d
        for x, w in _candidate_xs(rng, placed, ext_half, style):
            found = _evaluate(x, size, ext_half, placed, shelf)
            if found is not None and w > 0:
                bottom, base_w, base_d = found
                options.append(
                    (x, bottom, w * math.exp(-bottom / style.height_scale_m), base_w, base_d)
                )
        under_support = _depth_ok(size, ext_y, placed, options, rng) if options else None
        if under_support is None:
            misses += 1
            continue
        misses = 0
        x, bottom, y, base_w, base_d = under_support
        placed.append(
            _Placement(
                size=size,
                x=x,
                y=y,
                z=bottom + size[2] / 2,
                yaw_deg=yaw,
                ext=(x - ext_half, x + ext_half),
                base_w=base_w,
                base_d=base_d,
            )
        )
    return placed


def _depth_ok(
    size: tuple[float, float, float],
    ext_y: float,
    placed: list[_Placement],
    options: list[tuple[float, float, float, float, float]],
    rng: np.random.Generator,
) -> tuple[float, float, float, float, float] | None:
    """Choose an option; reject it if the box's centre would lie behind its supports."""
    weights = np.array([o[2] for o in options])
    i = int(rng.choice(len(options), p=weights / weights.sum()))
    x, bottom, _, base_w, base_d = options[i]
    y = ext_y / 2 + float(rng.uniform(0.0, 0.015))
    if bottom > 0.0:
        half = (x - size[0] / 2, x + size[0] / 2)
        supports = [
            p
            for p in placed
            if abs(p.top - bottom) < LEVEL_TOL_M and p.ext[0] < half[1] and p.ext[1] > half[0]
        ]
        back = min(p.y + p.size[1] / 2 for p in supports)
        if y > back - SUPPORT_MARGIN_M:
            return None
    return (x, bottom, y, base_w, base_d)


# --- physics -------------------------------------------------------------------


def _settle(
    rng: np.random.Generator, shelf: Shelf, layout: list[_Placement], physics: PhysicsConfig | None
) -> Scene | None:
    ordered = sorted(layout, key=lambda p: (round(p.bottom, 3), p.x))
    colors = rng.choice(len(COLORS), size=len(ordered), p=_COLOR_WEIGHTS)
    labels = rng.random(len(ordered)) < 0.4
    planned = [
        Box(
            id=i + 1,
            size=p.size,
            position=(round(p.x, 4), round(p.y, 4), round(p.z + DROP_GAP_M, 4)),
            yaw_deg=round(p.yaw_deg, 2),
            color=COLORS[int(colors[i])],
            label=bool(labels[i]),
        )
        for i, p in enumerate(ordered)
    ]
    plan_scene = Scene(shelf=shelf, boxes=tuple(planned))
    with ShelfWorld.from_scene(plan_scene, physics) as world:
        world.settle(max_s=4.0)
        for box in planned:
            pose = world.pose(box.id)
            drift = math.dist(pose.position_m[:2], box.position[:2])
            if drift > MAX_SETTLE_DRIFT_M or pose.tilt_deg > 1.0:
                return None
        scene = world.to_scene()
    # What is emitted must stand by itself when rebuilt from the file.
    if check_settled(scene) or check_stable(scene, physics=physics):
        return None
    return scene
