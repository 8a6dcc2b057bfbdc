"""Static equilibrium of boxes on a shelf: which boxes can still stand when one is gone.

This module owns the static model behind the ``static`` and ``hybrid`` BRG modes
(:mod:`sim.brg`). It needs no physics engine: it works from settled poses (the
twin's, or a repaired scene's) and the shelf's geometry.

Model (docs/planning.md, "The static model"):

- **Contacts.** Two level boxes touch on a *stack* contact when one's top and the
  other's bottom are within ``gap_m`` (the patch is the overlap of their yawed
  footprints) and on a *side* contact when two vertical faces are within ``gap_m``
  (a rectangle: the part of the faces that meet, times their common height). A box
  touches a *board* (the footprint clipped to the board) and a *panel* (the shelf's
  left and right sides). The shelf has no back wall a box can touch (the wall behind
  it is only seen by the camera) and the top panel is not modelled as a support.
- **Forces.** At every vertex of a patch a force inside a friction pyramid (four
  edges, inside Coulomb's cone: cautious) of friction ``mu``; only compression.
- **Equilibrium.** Per box, six rows: the contact forces balance its weight and
  their moments about its centre of mass cancel (a linear program, HiGHS).
- **Iteration.** When a group cannot be balanced, the program's Farkas alternative
  (virtual displacements that open or slide every contact and let the boxes down)
  names the boxes that move: they fall, and so do the boxes left with nothing under
  or beside them; the rest is checked again, until everything left stands. A
  vertical load path (each box's load splits onto the patches under it) or a
  friction-free program proves most groups stand without the full program.

Boxes tilted by more than ``tilt_deg`` (a box leaning on another) are not modelled:
they are reported so that a caller can hand them to the simulation.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy import sparse
from scipy.optimize import linprog, nnls

from core.contacts import Polygon, clip_convex, convex_hull, polygon_area
from core.scene import Box, Scene, Shelf

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: The id of the shelf (boards and panels) in contacts; box ids are positive.
SHELF = 0
#: The onset (s) of an edge to a box knocked over by a falling one: later than a
#: loss of support (``plan.graph.DIRECT_ONSET_S``, 0.10 s; a box hit by one falling
#: 10 cm moves after 0.14 s), so that a cycle such an edge closes is cut.
KNOCK_ONSET_S = 0.15
#: Points this close outside a polygon count as on it (floating-point residue).
_EPS_M = 1e-7
#: A load split whose moment residual (m, per unit load) is this small is exact.
_SPLIT_TOL = 1e-9


@dataclass(frozen=True, kw_only=True)
class StaticsConfig:
    """The static model's physics and tolerances. Validated on construction.

    ``friction`` is the contact's Coulomb coefficient: Bullet multiplies the two
    bodies' lateral frictions, so the twin's 0.75 on boxes and shelf is 0.5625.
    ``shrink_m`` shrinks every contact patch (> 0: a cautious model, < 0: a
    generous one) to test how close a decision is.
    """

    friction: float = 0.5625
    gravity_mps2: float = 9.81
    density_kgpm3: float = 150.0
    gap_m: float = 0.002
    tilt_deg: float = 2.0
    shrink_m: float = 0.0
    slack_tol: float = 1e-5
    min_area_m2: float = 1e-6
    #: A box that loses a support (or load) and is left with its load's resultant
    #: closer to the edge than this angle, seen from the height of the load's centre
    #: of mass, tips with what it carries: a sudden removal rocks a hairline balance.
    tip_angle_deg: float = 1.0
    #: A standing box this slender (top above its board over the narrowest base under
    #: it) is knocked over, with the tower under and on it, when a box falls off or
    #: onto it.
    slender: float = 3.0
    #: Take slender towers to be knocked over by falling boxes (:meth:`StaticModel.
    #: knocked`). Off: on the plan benchmark it found the missed edges of four stacks
    #: but added about 700 edges the simulation does not have (docs/planning.md).
    knock_towers: bool = False

    def __post_init__(self) -> None:
        for name in (
            "gravity_mps2",
            "density_kgpm3",
            "gap_m",
            "tilt_deg",
            "slack_tol",
            "tip_angle_deg",
            "slender",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"StaticsConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if not self.friction >= 0:
            raise ValueError(f"StaticsConfig.friction must be >= 0, got {self.friction!r}")
        if not self.min_area_m2 >= 0:
            raise ValueError(f"StaticsConfig.min_area_m2 must be >= 0, got {self.min_area_m2!r}")
        if not abs(self.shrink_m) < 0.05:
            raise ValueError(f"StaticsConfig.shrink_m must be within +-0.05 m, got {self.shrink_m}")


@dataclass(frozen=True, kw_only=True)
class Body:
    """A settled box: id, own size (m), centre (m), yaw and tilt (deg).

    ``rotation`` (row-major 3 x 3, body to shelf frame) is needed only for a tilted
    box, to find what it touches.
    """

    id: int
    size_m: tuple[float, float, float]
    centre_m: tuple[float, float, float]
    yaw_deg: float = 0.0
    tilt_deg: float = 0.0
    rotation: tuple[float, ...] = ()

    def box(self) -> Box:
        """The level box at this pose (tilt dropped): its footprint and heights."""
        return Box(id=self.id, size=self.size_m, position=self.centre_m, yaw_deg=self.yaw_deg)

    def rotation_matrix(self) -> FloatArray:
        if self.rotation:
            return np.asarray(self.rotation, dtype=float).reshape(3, 3)
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def bodies_of_scene(scene: Scene) -> list[Body]:
    """The boxes of a scene (level by definition: scene format v1 holds yaw only)."""
    return [
        Body(id=b.id, size_m=b.size, centre_m=b.position, yaw_deg=b.yaw_deg) for b in scene.boxes
    ]


@dataclass(frozen=True)
class Contact:
    """One contact patch. The force on ``b`` points along ``normal``; ``a`` (a box or
    :data:`SHELF`) feels the opposite. ``kind``: stack, side, board or panel."""

    a: int
    b: int
    kind: str
    normal: tuple[float, float, float]
    vertices_m: FloatArray = field(compare=False)


@dataclass(frozen=True)
class Stability:
    """How well one box stands in the settled state.

    ``margin_mm``: how far the resultant of its weight and what it carries lies inside
    its support polygon (negative: outside; it is held by friction or a counterweight
    the load path does not see). ``friction_use``: the smallest fraction of the
    friction coefficient with which its contact group still balances (0: it stands on
    level supports alone). ``supporter``: the support whose edge is nearest.
    """

    margin_mm: float
    friction_use: float
    supporter: int | None


# --- geometry -----------------------------------------------------------------------


def _offset(poly: Polygon, shrink_m: float) -> Polygon:
    """A counter-clockwise convex polygon with every edge moved inward by ``shrink_m``."""
    if shrink_m == 0.0 or len(poly) < 3:
        return poly
    out = poly
    for i in range(len(poly)):
        (ax, ay), (bx, by) = poly[i], poly[(i + 1) % len(poly)]
        n = math.hypot(bx - ax, by - ay)
        if n == 0.0:
            continue
        nx, ny = -(by - ay) / n, (bx - ax) / n  # inward normal of a CCW edge
        a = (ax + nx * shrink_m, ay + ny * shrink_m)
        b = (bx + nx * shrink_m, by + ny * shrink_m)
        # A half-plane as a huge CCW polygon edge: clip against the one edge a -> b.
        far = 1e3
        d = ((b[0] - a[0]) * far, (b[1] - a[1]) * far)
        big = [
            (a[0] - d[0], a[1] - d[1]),
            (b[0] + d[0], b[1] + d[1]),
            (b[0] + d[0] + nx * far, b[1] + d[1] + ny * far),
            (a[0] - d[0] + nx * far, a[1] - d[1] + ny * far),
        ]
        out = clip_convex(out, big)
        if not out:
            return []
    return out


def inside_distance_m(p: tuple[float, float], poly: Polygon | FloatArray) -> float:
    """Signed distance from ``p`` to the edge of a CCW convex polygon (> 0 inside)."""
    if len(poly) < 3:
        return -math.inf
    pts = np.asarray(poly)
    e = np.roll(pts, -1, axis=0) - pts
    n = np.hypot(e[:, 0], e[:, 1])
    ok = n > 0
    cross = e[:, 0] * (p[1] - pts[:, 1]) - e[:, 1] * (p[0] - pts[:, 0])
    return float(np.min(cross[ok] / n[ok]))


def _footprints(bodies: Sequence[Body]) -> list[Polygon]:
    return [b.box().footprint_xy() for b in bodies]


def _stack_contacts(
    lower: Body, upper: Body, fp_l: Polygon, fp_u: Polygon, cfg: StaticsConfig
) -> Contact | None:
    z = 0.5 * (lower.centre_m[2] + lower.size_m[2] / 2 + upper.centre_m[2] - upper.size_m[2] / 2)
    patch = _offset(clip_convex(fp_l, fp_u), cfg.shrink_m)
    if len(patch) < 3 or polygon_area(patch) < cfg.min_area_m2:
        return None
    v = np.column_stack([np.asarray(patch), np.full(len(patch), z)])
    return Contact(lower.id, upper.id, "stack", (0.0, 0.0, 1.0), v)


def _side_contact(
    a: Body, b: Body, fp_a: Polygon, fp_b: Polygon, cfg: StaticsConfig
) -> Contact | None:
    """Two vertical faces within ``gap_m``: the separating axis of the footprints."""
    pa, pb = np.asarray(fp_a), np.asarray(fp_b)
    best: tuple[float, FloatArray] | None = None
    for poly in (pa, pb):
        for i in range(2):
            e = poly[i + 1] - poly[i]
            n = np.array([-e[1], e[0]]) / float(np.hypot(*e))
            la, lb = pa @ n, pb @ n
            sep_ab, sep_ba = lb.min() - la.max(), la.min() - lb.max()
            sep, axis = (sep_ab, n) if sep_ab >= sep_ba else (sep_ba, -n)
            if best is None or sep > best[0]:
                best = (float(sep), axis)
    assert best is not None
    sep, n = best
    if sep > cfg.gap_m or sep < -cfg.gap_m:
        return None  # apart, or overlapping (a stack contact or a repair's business)
    t = np.array([-n[1], n[0]])
    la, lb = pa @ n, pb @ n
    near_a = pa[la >= la.max() - cfg.gap_m] @ t
    near_b = pb[lb <= lb.min() + cfg.gap_m] @ t
    t0 = max(near_a.min(), near_b.min()) + cfg.shrink_m
    t1 = min(near_a.max(), near_b.max()) - cfg.shrink_m
    z0 = max(a.centre_m[2] - a.size_m[2] / 2, b.centre_m[2] - b.size_m[2] / 2) + cfg.shrink_m
    z1 = min(a.centre_m[2] + a.size_m[2] / 2, b.centre_m[2] + b.size_m[2] / 2) - cfg.shrink_m
    if t1 < t0 - _EPS_M or z1 <= z0:
        return None
    s = 0.5 * (la.max() + lb.min())
    return Contact(
        a.id, b.id, "side", (float(n[0]), float(n[1]), 0.0), _face(n, s, (t0, t1), (z0, z1))
    )


def _face(
    n: FloatArray, s: float, t_span: tuple[float, float], z_span: tuple[float, float]
) -> FloatArray:
    """Corners of a vertical rectangle at ``s`` along ``n``, spanning t and z."""
    (t0, t1), (z0, z1) = t_span, z_span
    t = np.array([-n[1], n[0]])
    ts = (t0, t1) if t1 - t0 > _EPS_M else (0.5 * (t0 + t1),)
    xy = [n * s + t * u for u in ts]
    return np.array([[*p, z] for z in (z0, z1) for p in xy])


def _board_contacts(body: Body, fp: Polygon, shelf: Shelf, cfg: StaticsConfig) -> list[Contact]:
    bottom = body.centre_m[2] - body.size_m[2] / 2
    out = []
    board = [(0.0, 0.0), (shelf.width, 0.0), (shelf.width, shelf.depth), (0.0, shelf.depth)]
    for z in shelf.boards:
        if abs(bottom - z) <= cfg.gap_m:
            patch = _offset(clip_convex(fp, board), cfg.shrink_m)
            if len(patch) >= 3 and polygon_area(patch) >= cfg.min_area_m2:
                v = np.column_stack([np.asarray(patch), np.full(len(patch), z)])
                out.append(Contact(SHELF, body.id, "board", (0.0, 0.0, 1.0), v))
    return out


def _panel_contacts(body: Body, fp: Polygon, shelf: Shelf, cfg: StaticsConfig) -> list[Contact]:
    pts = np.asarray(fp)
    z0 = body.centre_m[2] - body.size_m[2] / 2 + cfg.shrink_m
    z1 = body.centre_m[2] + body.size_m[2] / 2 - cfg.shrink_m
    out = []
    for x, n in ((0.0, np.array([1.0, 0.0])), (shelf.width, np.array([-1.0, 0.0]))):
        near = pts[np.abs(pts[:, 0] - x) <= cfg.gap_m]
        if len(near) == 0 or z1 <= z0:
            continue
        t = near @ np.array([-n[1], n[0]])
        t0, t1 = t.min() + cfg.shrink_m, t.max() - cfg.shrink_m
        if t1 < t0 - _EPS_M:
            continue
        v = _face(n, x * n[0], (t0, t1), (z0, z1))
        out.append(Contact(SHELF, body.id, "panel", (float(n[0]), float(n[1]), 0.0), v))
    return out


def _obb_separation_m(a: Body, b: Body) -> float:
    """Largest separation of two oriented boxes over the 15 separating axes (< 0: overlap)."""
    ra, rb = a.rotation_matrix(), b.rotation_matrix()
    ha, hb = np.asarray(a.size_m) / 2, np.asarray(b.size_m) / 2
    d = np.asarray(b.centre_m) - np.asarray(a.centre_m)
    axes = [ra[:, i] for i in range(3)] + [rb[:, i] for i in range(3)]
    axes += [np.cross(ra[:, i], rb[:, j]) for i in range(3) for j in range(3)]
    best = -math.inf
    for ax in axes:
        n = float(np.linalg.norm(ax))
        if n < 1e-9:
            continue
        u = ax / n
        reach = float(np.abs(ra.T @ u) @ ha + np.abs(rb.T @ u) @ hb)
        best = max(best, abs(float(d @ u)) - reach)
    return best


# --- the model ------------------------------------------------------------------------


class StaticModel:
    """The contacts and equilibrium equations of one settled shelf.

    Build it once per scene (and per ``StaticsConfig``); then :meth:`removal` answers
    "which boxes fall if this one goes", and :meth:`stability` how well each stands.
    """

    def __init__(self, shelf: Shelf, bodies: Sequence[Body], config: StaticsConfig) -> None:
        self.config = config
        self.shelf = shelf
        self.bodies = {b.id: b for b in bodies}
        self.tilted = frozenset(b.id for b in bodies if b.tilt_deg > config.tilt_deg)
        self.level = [b for b in bodies if b.id not in self.tilted]
        self.contacts = self._find_contacts()
        #: Box id -> the ids of the boxes it touches (tilted ones included).
        self.touching: dict[int, set[int]] = {i: set() for i in self.bodies}
        for c in self.contacts:
            if c.a != SHELF:
                self.touching[c.a].add(c.b)
                self.touching[c.b].add(c.a)
        self._link_tilted()
        #: Box id -> the stack and board patches under it.
        self.below: dict[int, list[Contact]] = {i: [] for i in self.bodies}
        self._xy: dict[int, FloatArray] = {}  # id(contact) -> its vertices in x, y
        for c in self.contacts:
            if c.kind in ("stack", "board"):
                self.below[c.b].append(c)
                self._xy[id(c)] = np.ascontiguousarray(c.vertices_m[:, :2])
        self.side_contacts = [c for c in self.contacts if c.kind in ("side", "panel")]
        self._build_generators()
        #: Box id -> the boxes resting on it (stack contacts).
        self.above: dict[int, set[int]] = {i: set() for i in self.bodies}
        for c in self.contacts:
            if c.kind == "stack":
                self.above[c.a].add(c.b)
        self.lp_solves = 0
        #: Box id -> its load's resultant and margin (m) in the settled state, on the
        #: vertical load path (boxes of groups without one are absent).
        self._rest: dict[int, tuple[tuple[float, float], float]] = {}
        for g in self.components(self.modelled_ids()):
            path = self._load_path(g)
            for i, r in (path or {}).items():
                self._rest[i] = (r, inside_distance_m(r, self.support_hull(i, g)))
        #: Boxes that cannot be balanced even with every box in place (the model's
        #: blind spots: the simulation says they stand). Removals do not blame them.
        self.unbalanced = frozenset(self.fallen(self.modelled_ids()))

    def modelled_ids(self) -> set[int]:
        return {b.id for b in self.level}

    # --- building ---------------------------------------------------------------
    def _find_contacts(self) -> list[Contact]:
        cfg, level = self.config, self.level
        fps = _footprints(level)
        out: list[Contact] = []
        for body, fp in zip(level, fps, strict=True):
            out += _board_contacts(body, fp, self.shelf, cfg)
            out += _panel_contacts(body, fp, self.shelf, cfg)
        if len(level) < 2:
            return out
        for i, j in _candidate_pairs(level, fps, cfg.gap_m):
            a, b = level[i], level[j]
            ztop_a, zbot_a = a.centre_m[2] + a.size_m[2] / 2, a.centre_m[2] - a.size_m[2] / 2
            ztop_b, zbot_b = b.centre_m[2] + b.size_m[2] / 2, b.centre_m[2] - b.size_m[2] / 2
            c: Contact | None = None
            if abs(ztop_a - zbot_b) <= cfg.gap_m:
                c = _stack_contacts(a, b, fps[i], fps[j], cfg)
            elif abs(ztop_b - zbot_a) <= cfg.gap_m:
                c = _stack_contacts(b, a, fps[j], fps[i], cfg)
            elif min(ztop_a, ztop_b) - max(zbot_a, zbot_b) > cfg.gap_m:
                c = _side_contact(a, b, fps[i], fps[j], cfg)
            if c is not None:
                out.append(c)
        return out

    def _link_tilted(self) -> None:
        for t in self.tilted:
            for other in self.bodies.values():
                if other.id != t and _obb_separation_m(self.bodies[t], other) <= self.config.gap_m:
                    self.touching[t].add(other.id)
                    self.touching[other.id].add(t)

    def _build_generators(self) -> None:
        """Every friction-pyramid edge at every patch vertex, as a scaled wrench column."""
        cfg = self.config
        mu = cfg.friction
        rows_a, rows_b, pts, forces = [], [], [], []
        vertical: list[bool] = []
        for c in self.contacts:
            n = np.asarray(c.normal)
            t1 = np.array([1.0, 0.0, 0.0]) if abs(n[2]) > 0.5 else np.array([0.0, 0.0, 1.0])
            t2 = np.cross(n, t1)
            gens = np.stack([n + mu * t1, n - mu * t1, n + mu * t2, n - mu * t2])
            k = len(c.vertices_m)
            forces.append(np.tile(gens, (k, 1)))
            pts.append(np.repeat(c.vertices_m, 4, axis=0))
            rows_a += [c.a] * 4 * k
            rows_b += [c.b] * 4 * k
            vertical += [
                c.kind in ("stack", "board") and g == 0 for _ in range(k) for g in range(4)
            ]
        #: True at the first generator of each vertex of a stack or board patch.
        self.gen_vertical = np.asarray(vertical, dtype=bool)
        self.gen_a = np.asarray(rows_a, dtype=np.int64)
        self.gen_b = np.asarray(rows_b, dtype=np.int64)
        force = np.concatenate(forces) if forces else np.zeros((0, 3))
        point = np.concatenate(pts) if pts else np.zeros((0, 3))
        self.weight_n = {
            b.id: cfg.density_kgpm3 * float(np.prod(b.size_m)) * cfg.gravity_mps2
            for b in self.bodies.values()
        }
        self.wrench_b = self._wrenches(self.gen_b, force, point)
        self.wrench_a = -self._wrenches(self.gen_a, force, point)

    def _wrenches(self, ids: IntArray, force: FloatArray, point: FloatArray) -> FloatArray:
        """Force and moment about the box's centre, in units of its weight (and size)."""
        known = sorted(self.bodies)
        centre = np.array([(0.0, 0.0, 0.0), *(self.bodies[i].centre_m for i in known)])
        scale = np.array([1.0, *(self.weight_n[i] for i in known)])
        arm = np.array([1.0, *(float(np.linalg.norm(self.bodies[i].size_m)) / 2 for i in known)])
        row = np.searchsorted(np.array([SHELF, *known]), ids)
        out = np.empty((len(ids), 6))
        out[:, :3] = force / scale[row, None]
        out[:, 3:] = np.cross(point - centre[row], force) / (scale[row] * arm[row])[:, None]
        out[ids == SHELF] = 0.0
        return out

    # --- what stands -------------------------------------------------------------
    def components(self, ids: Iterable[int]) -> list[set[int]]:
        """Groups of the given boxes connected by box-box contacts (tilted boxes apart)."""
        todo, out = set(ids), []
        while todo:
            seed = todo.pop()
            group, stack = {seed}, [seed]
            while stack:
                for j in self.touching[stack.pop()] & todo:
                    todo.discard(j)
                    group.add(j)
                    stack.append(j)
            out.append(group)
        return out

    def removal(self, box_id: int) -> set[int]:
        """The modelled boxes that fall when ``box_id`` is taken away (not itself)."""
        present = self.modelled_ids() - self.unbalanced - {box_id}
        affected: set[int] = set()
        for g in self.components(present | {box_id}):
            if box_id in g:
                affected |= g - {box_id}
        return self.fallen(affected)

    def fallen(self, ids: set[int]) -> set[int]:
        """Of these boxes (everything else gone), the ones that cannot stand."""
        fell = self._unsupported(ids)
        groups = self.components(ids - fell)
        while groups:
            g = groups.pop()
            path = self._load_path(g)
            if path is not None:
                tips = self._tipping(g, path)
                if tips:
                    fell |= tips
                    gone = self._unsupported(g - tips)
                    fell |= gone
                    groups += self.components(g - tips - gone)
                continue
            if self._stands_vertically(g):
                continue
            moving = self._mechanism(g)
            if moving:
                moving = moving - self._carried_along(g, moving) or moving
                fell |= moving
                left = g - moving
                gone = self._unsupported(left)
                fell |= gone
                groups += self.components(left - gone)
        return fell

    def _tipping(self, group: set[int], path: dict[int, tuple[float, float]]) -> set[int]:
        """Boxes of a standing group left in a hairline balance, with what they carry.

        Rigid statics keep a box whose load's resultant lies anywhere inside its
        support; the twin's contacts give a little when a support vanishes, and a tall
        load amplifies the rocking. A box whose resultant moved (it lost a support or a
        load) and now lies within ``tip_angle_deg`` of its support's edge, seen from
        the height of its load's centre of mass, tips with everything on it.
        A box no closer to the edge than in the settled state is kept: it stands there.
        """
        tan = math.tan(math.radians(self.config.tip_angle_deg))
        tips: set[int] = set()
        for i, r in path.items():
            rest = self._rest.get(i)
            if rest is not None and math.dist(rest[0], r) < 1e-6 and self._all_supports(i, group):
                continue  # the same load on the same supports as in the settled state
            margin = inside_distance_m(r, self.support_hull(i, group))
            if rest is not None and margin >= rest[1] - 1e-6:
                continue
            load = self._carried(i, group) | {i}
            if margin < tan * self._load_height_m(i, load):
                tips |= load
        return tips

    def _all_supports(self, box_id: int, group: set[int]) -> bool:
        """Every box this one rests on in the settled state is in the group."""
        return all(c.a == SHELF or c.a in group for c in self.below[box_id])

    def _carried(self, box_id: int, ids: set[int]) -> set[int]:
        """The boxes of ``ids`` resting on this one, directly or through others."""
        out: set[int] = set()
        todo = [box_id]
        while todo:
            for j in self.above[todo.pop()] & ids:
                if j not in out:
                    out.add(j)
                    todo.append(j)
        return out

    def _load_height_m(self, box_id: int, load: set[int]) -> float:
        """Height of the centre of mass of ``load`` above the bottom of this box."""
        w = sum(self.weight_n[k] for k in load)
        z = sum(self.weight_n[k] * self.bodies[k].centre_m[2] for k in load) / w
        b = self.bodies[box_id]
        return z - (b.centre_m[2] - b.size_m[2] / 2)

    def _unsupported(self, ids: set[int]) -> set[int]:
        """Boxes with nothing under or beside them, and the ones left so once those go."""
        fell: set[int] = set()
        while True:
            left = ids - fell
            new = {i for i in left if not self._has_support_in(i, left)}
            if not new:
                return fell
            fell |= new

    def _carried_along(self, group: set[int], moving: set[int]) -> set[int]:
        """Boxes of a mechanism that only moved to make room, and stand without the rest.

        Friction in the program's alternative is associated: a box that slides must
        also move away from the face it slides on, so a box falling between two
        neighbours pushes one of them aside. A moving box on which no moving box rests
        is kept if it stands once the others are gone (a beam that tips is not kept:
        what it carries moves with it).
        """
        kept: set[int] = set()
        for i in sorted(moving, key=lambda j: (self.bodies[j].centre_m[2], j)):
            if any(c.a == i and c.kind == "stack" and c.b in moving for c in self.contacts):
                continue
            trial = (group - moving) | kept | {i}
            mine = next(g for g in self.components(trial) if i in g)
            if self._stands(mine):
                kept.add(i)
        return kept

    def _stands(self, group: set[int]) -> bool:
        return (
            self._stands_by_load_path(group)
            or self._stands_vertically(group)
            or not self._mechanism(group)
        )

    def _mechanism(self, group: set[int]) -> set[int]:
        """The boxes of a group that can move while gravity does work (none: it stands).

        The Farkas alternative of the force program: no contact forces balance the
        group exactly when virtual displacements exist (one per box, each component
        within +-1) that open or slide every contact within its friction pyramid
        (A^T y >= 0) and let the boxes down (b^T y < 0). The boxes that move in the
        one found fall together: a beam that tips takes what rests on it, whereas a
        slack on each row (tried first) could remove the weights on a balanced beam
        instead of tipping the beam.
        """
        ids = sorted(group)
        cols = self._columns(ids)
        r, c_, data = self._matrix(ids, cols, self.wrench_b[cols], self.wrench_a[cols])
        n_rows = 6 * len(ids)
        # A^T y >= 0  as  -A^T y <= 0 (columns of A become rows).
        a_ub = sparse.csc_array((-data, (c_, r)), shape=(len(cols), n_rows))
        b = np.tile(np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), len(ids))
        self.lp_solves += 1
        res = linprog(b, A_ub=a_ub, b_ub=np.zeros(len(cols)), bounds=(-1.0, 1.0), method="highs")
        if res.status != 0:  # bounded and y = 0 is feasible: a solver failure
            raise RuntimeError(f"static LP failed on boxes {ids}: {res.message}")
        if res.fun > -self.config.slack_tol:
            return set()
        y = np.abs(res.x.reshape(len(ids), 6)).max(axis=1)
        return {i for i, v in zip(ids, y, strict=True) if v > self.config.slack_tol}

    def _has_support_in(self, box_id: int, left: set[int]) -> bool:
        """Something under it, or a face beside it, is still there (a board, a panel)."""
        here = left | {SHELF}
        if any(c.a in here for c in self.below[box_id]):
            return True
        return any(
            (c.b == box_id and c.a in here) or (c.a == box_id and c.b in left)
            for c in self.side_contacts
        )

    def _stands_by_load_path(self, group: set[int]) -> bool:
        """A vertical load path exists: every box's load splits onto the patches under it."""
        return self._load_path(group) is not None

    def _load_path(self, group: set[int]) -> dict[int, tuple[float, float]] | None:
        """Each box's resultant (x, y) when loads go straight down, or None if one cannot.

        Top-down, a box's load (its weight at its centre and the forces of the boxes
        it carries) is split into non-negative vertical forces on the patches under it
        (non-negative least squares: at the patches' centroids if they can take it,
        else anywhere on them). A split that reproduces the load exactly, for every
        box, is an equilibrium without friction: the group stands.
        """
        load: dict[int, list[tuple[float, float, float]]] = {i: [] for i in group}
        out: dict[int, tuple[float, float]] = {}
        for i in sorted(group, key=lambda j: (-self.bodies[j].centre_m[2], j)):
            b = self.bodies[i]
            pts = np.array([(b.centre_m[0], b.centre_m[1], self.weight_n[i]), *load[i]])
            w = float(pts[:, 2].sum())
            r = (float(pts[:, 0] @ pts[:, 2]) / w, float(pts[:, 1] @ pts[:, 2]) / w)
            out[i] = r
            under = [c for c in self.below[i] if c.a == SHELF or c.a in group]
            forces = _split(r, [self._xy[id(c)] for c in under])
            if forces is None:
                return None
            for c, (x, y, f) in zip(under, forces, strict=True):
                if c.a != SHELF and f > 0:
                    load[c.a].append((x, y, w * f))
        return out

    def support_hull(self, box_id: int, present: Iterable[int]) -> Polygon:
        """The convex hull of the patches this box rests on (boards and present boxes)."""
        here = set(present) | {SHELF}
        pts = [
            (float(v[0]), float(v[1]))
            for c in self.below[box_id]
            if c.a in here
            for v in c.vertices_m
        ]
        return convex_hull(pts)

    def _columns(self, ids: list[int], vertical: bool = False) -> IntArray:
        """Generators acting between these boxes (or one of them and the shelf).

        ``vertical``: one per vertex of the stack and board patches (its pyramid's first).
        """
        ok = np.isin(self.gen_b, ids) & (np.isin(self.gen_a, ids) | (self.gen_a == SHELF))
        if vertical:
            ok &= self.gen_vertical
        return np.flatnonzero(ok)

    def _matrix(
        self, ids: list[int], cols: IntArray, wb: FloatArray, wa: FloatArray, n_extra: int = 0
    ) -> tuple[IntArray, IntArray, FloatArray]:
        """Triplets (row, column, value) of the wrench columns; rows 6 per box."""
        row = {i: k for k, i in enumerate(ids)}
        rb = np.array([row[int(i)] for i in self.gen_b[cols]], dtype=np.int64)
        ra_ok = self.gen_a[cols] != SHELF
        ra = np.array([row[int(i)] for i in self.gen_a[cols][ra_ok]], dtype=np.int64)
        k6 = np.arange(6)
        r = np.concatenate([(6 * rb[:, None] + k6).ravel(), (6 * ra[:, None] + k6).ravel()])
        cix = np.arange(len(cols))
        c_ = np.concatenate([np.repeat(cix, 6), np.repeat(cix[ra_ok], 6)])
        data = np.concatenate([wb.ravel(), wa[ra_ok].ravel()])
        return r, c_, data

    def _stands_vertically(self, group: set[int]) -> bool:
        """Vertical forces on the stack and board patches alone can balance the group.

        A smaller program than :meth:`_slack` (no friction, three rows per box, no
        slack) that proves a group stands when the greedy load path missed a split.
        """
        ids = sorted(group)
        cols = self._columns(ids, vertical=True)
        if len(cols) == 0:
            return False
        wb, wa = self._normal_wrenches(cols)
        r, c_, data = self._matrix(ids, cols, wb, wa)
        keep = np.isin(r % 6, (2, 3, 4))  # vertical forces: no fx, fy or mz
        r, c_, data = r[keep], c_[keep], data[keep]
        r = 3 * (r // 6) + (r % 6 - 2)
        a_eq = sparse.csc_array((data, (r, c_)), shape=(3 * len(ids), len(cols)))
        b_eq = np.tile(np.array([1.0, 0.0, 0.0]), len(ids))
        self.lp_solves += 1
        res = linprog(np.zeros(len(cols)), A_eq=a_eq, b_eq=b_eq, bounds=(0, None), method="highs")
        return bool(res.status == 0)

    def _slack(self, group: set[int], friction_scale: float = 1.0) -> dict[int, float]:
        """Per box, the force and moment the contacts cannot supply (in its weights)."""
        ids = sorted(group)
        self.lp_solves += 1
        cols = self._columns(ids)
        if friction_scale != 1.0:
            wb, wa = self._rescale_friction(cols, friction_scale)
        else:
            wb, wa = self.wrench_b[cols], self.wrench_a[cols]
        r, c_, data = self._matrix(ids, cols, wb, wa)
        n_rows, n_cols = 6 * len(ids), len(cols)
        # The slack columns (+ and -, one pair per row) go in the same triplets.
        rows = np.arange(n_rows)
        r = np.concatenate([r, rows, rows])
        c_ = np.concatenate([c_, n_cols + rows, n_cols + n_rows + rows])
        data = np.concatenate([data, np.ones(n_rows), -np.ones(n_rows)])
        a_eq = sparse.csc_array((data, (r, c_)), shape=(n_rows, n_cols + 2 * n_rows))
        b_eq = np.tile(np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), len(ids))
        cost = np.concatenate([np.zeros(n_cols), np.ones(2 * n_rows)])
        res = linprog(cost, A_eq=a_eq, b_eq=b_eq, bounds=(0, None), method="highs")
        if res.status != 0:  # cannot happen with slack; a solver failure is not "stands"
            raise RuntimeError(f"static LP failed on boxes {ids}: {res.message}")
        s = res.x[n_cols : n_cols + n_rows] + res.x[n_cols + n_rows :]
        return {i: float(s[6 * k : 6 * k + 6].sum()) for k, i in enumerate(ids)}

    def _normal_wrenches(self, cols: IntArray) -> tuple[FloatArray, FloatArray]:
        """The wrenches of the normal force alone at each generator's vertex."""
        return self._rescale_friction(cols, 0.0)

    def _rescale_friction(self, cols: IntArray, scale: float) -> tuple[FloatArray, FloatArray]:
        """The generator wrenches with the friction part scaled (for friction use)."""
        # Each generator is n + mu d; its normal part is the mean of its pyramid's four.
        wb, wa = self.wrench_b[cols].copy(), self.wrench_a[cols].copy()
        for w, full in ((wb, self.wrench_b), (wa, self.wrench_a)):
            base = (cols // 4) * 4
            normal = sum(full[base + k] for k in range(4)) / 4
            w[:] = normal + scale * (full[cols] - normal)
        return wb, wa

    # --- how well each box stands ---------------------------------------------------
    def stability(self) -> dict[int, Stability]:
        """Margin and friction use of every modelled box in the settled state.

        The margin is measured on the vertical load path (:meth:`_load_path`); where
        none exists (a group that needs friction), on the box's own weight alone.
        """
        present = self.modelled_ids() - self.unbalanced
        resultant: dict[int, tuple[float, float]] = {}
        for g in self.components(present):
            path = self._load_path(g)
            resultant |= path or {i: self.bodies[i].centre_m[:2] for i in g}
        use = self._friction_use(present)
        out: dict[int, Stability] = {}
        for box_id in sorted(present):
            hull = self.support_hull(box_id, present)
            r = resultant[box_id]
            margin = inside_distance_m(r, hull)
            out[box_id] = Stability(
                margin_mm=round(margin * 1000, 1) if math.isfinite(margin) else -math.inf,
                friction_use=round(use.get(box_id, 0.0), 3),
                supporter=self._nearest_supporter(box_id, r, present),
            )
        return out

    def _friction_use(self, present: set[int]) -> dict[int, float]:
        """Per group that needs the LP: the smallest friction fraction it balances with."""
        out: dict[int, float] = {}
        for g in self.components(present - self.unbalanced):
            if self._stands_by_load_path(g):
                continue
            lo, hi = 0.0, 1.0
            if max(self._slack(g, 0.0).values()) <= self.config.slack_tol:
                hi = 0.0
            for _ in range(7 if hi > 0 else 0):
                mid = 0.5 * (lo + hi)
                if max(self._slack(g, mid).values()) <= self.config.slack_tol:
                    hi = mid
                else:
                    lo = mid
            out |= dict.fromkeys(g, hi)
        return out

    def _nearest_supporter(
        self, box_id: int, r: tuple[float, float], present: set[int]
    ) -> int | None:
        best: tuple[float, int] | None = None
        for c in self.contacts:
            if c.b == box_id and c.kind in ("stack", "board") and c.a in present | {SHELF}:
                d = min(math.dist(r, (float(v[0]), float(v[1]))) for v in c.vertices_m)
                if best is None or d < best[0]:
                    best = (d, c.a)
        return None if best is None else best[1]

    def knocked(self, box_id: int, falls: set[int]) -> set[int]:
        """Slender towers a falling box knocks over when ``box_id`` goes (cautious).

        A box that tips off a standing box pivots on its edge, and the boxes that rested
        on the removed one drop onto the box under it; statics see neither load. A
        standing box hit so (one it rested on, or the one under the removed box) that is
        more slender than ``slender`` falls with its tower: the boxes under it down to
        the one on the board (which stays) and everything they carry. Repeated for the
        boxes that falls. Knock-ons never act in a dependants-first order (the falling
        boxes go first), which is why their edges get :data:`KNOCK_ONSET_S`.
        """
        if not self.config.knock_towers:
            return set()
        if not hasattr(self, "_slender"):
            self._slender = self.slenderness()
        present = self.modelled_ids() - self.unbalanced - {box_id} - falls
        under: dict[int, set[int]] = {i: set() for i in self.bodies}
        for c in self.contacts:
            if c.kind == "stack":
                under[c.b].add(c.a)
        dropped = bool(self.above[box_id] & falls)  # boxes on it drop onto what was under it
        left = present
        hit = {i for i in left if self.above[i] & falls}
        if dropped:
            hit |= under[box_id] & left
        new: set[int] = set()
        for i in sorted(hit):
            if self._slender[i] <= self.config.slender:
                continue
            tower, todo = {i}, [i]
            while todo:  # down to the box on the board
                for j in under[todo.pop()] & left:
                    if under[j] and j not in tower:
                        tower.add(j)
                        todo.append(j)
            for j in list(tower):
                tower |= self._carried(j, left)
            new |= tower
        return new

    # --- shape of the stack ---------------------------------------------------------
    def slenderness(self) -> dict[int, float]:
        """Height of each box's top above its board over the narrowest base under it."""
        below: dict[int, set[int]] = {i: set() for i in self.bodies}
        for c in self.contacts:
            if c.kind == "stack":
                below[c.b].add(c.a)
        base: dict[int, tuple[float, float]] = {}  # (narrowest width, board z)

        def walk(i: int) -> tuple[float, float]:
            if i not in base:
                b = self.bodies[i]
                own = (min(b.size_m[0], b.size_m[1]), b.centre_m[2] - b.size_m[2] / 2)
                parts = [walk(j) for j in below[i]]
                base[i] = (
                    min([own[0], *(p[0] for p in parts)]),
                    min([own[1], *(p[1] for p in parts)]),
                )
            return base[i]

        out = {}
        for i, b in self.bodies.items():
            width, floor = walk(i)
            out[i] = (b.centre_m[2] + b.size_m[2] / 2 - floor) / width
        return out


def _split(
    r: tuple[float, float], patches: list[FloatArray]
) -> list[tuple[float, float, float]] | None:
    """Shares (x, y, fraction) of a unit vertical load at ``r`` over support patches.

    None when no non-negative split reproduces the load's point (it lies outside
    their hull, or there are no patches).
    """
    if not patches:
        return None
    if len(patches) == 1:  # all of it on the one patch, where the load is
        inside = inside_distance_m(r, patches[0]) >= -_EPS_M
        return [(r[0], r[1], 1.0)] if inside else None
    target = np.array([r[0], r[1], 1.0])
    cents = np.array([p.mean(axis=0) for p in patches])
    w, res = nnls(np.vstack([cents.T, np.ones(len(cents))]), target)
    if res <= _SPLIT_TOL:
        return [(float(c[0]), float(c[1]), float(f)) for c, f in zip(cents, w, strict=True)]
    verts = np.vstack(patches)
    w, res = nnls(np.vstack([verts.T, np.ones(len(verts))]), target)
    if res > _SPLIT_TOL:
        return None
    out, k = [], 0
    for p in patches:
        f = w[k : k + len(p)]
        k += len(p)
        total = float(f.sum())
        x, y = (f @ p / total) if total > 0 else p.mean(axis=0)
        out.append((float(x), float(y), total))
    return out


def _candidate_pairs(
    bodies: Sequence[Body], footprints: Sequence[Polygon], gap_m: float
) -> list[tuple[int, int]]:
    """Index pairs whose bounding boxes come within ``gap_m`` (broadcast, not a loop)."""
    fp = [np.asarray(p) for p in footprints]
    lo = np.array(
        [[*p.min(axis=0), b.centre_m[2] - b.size_m[2] / 2] for p, b in zip(fp, bodies, strict=True)]
    )
    hi = np.array(
        [[*p.max(axis=0), b.centre_m[2] + b.size_m[2] / 2] for p, b in zip(fp, bodies, strict=True)]
    )
    sep = np.maximum(lo[None, :, :] - hi[:, None, :], lo[:, None, :] - hi[None, :, :]).max(axis=2)
    i, j = np.nonzero(np.triu(sep <= gap_m, k=1))
    return list(zip(i.tolist(), j.tolist(), strict=True))


def static_dependencies(model: StaticModel) -> dict[tuple[int, int], float]:
    """Edges (removed, fallen) -> onset (s) of every modelled removal, and unmodelled boxes'.

    Boxes that lose their support start at once (0 s); slender towers knocked over by
    the falling boxes (:meth:`StaticModel.knocked`) at :data:`KNOCK_ONSET_S`.

    A tilted box, or one the model cannot balance in the settled state, is taken to
    fall when anything it touches goes (cautious); its own removal is judged on the
    other boxes without it.
    """
    edges: dict[tuple[int, int], float] = {}
    for b in sorted(model.bodies):
        if not model.touching[b]:
            continue
        falls = model.removal(b)
        for f in falls:
            edges[(b, f)] = 0.0
        for f in model.knocked(b, falls):
            edges[(b, f)] = KNOCK_ONSET_S
    for t in model.tilted | model.unbalanced:
        for other in model.touching[t]:
            edges[(other, t)] = 0.0
    return edges
