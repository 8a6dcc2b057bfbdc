"""The Box Relations Graph by simulation: which boxes hold up which.

Remove each box from the settled twin, simulate, and record which other boxes
move more than ``move_threshold_m``: each such box depends on the removed one.
The result is the dependency dictionary ``D[b]`` = the boxes that support b.

Modes (costs measured by ``shelfmate bench plan``; see docs/planning.md):

- ``naive`` — the paper's method: for every box, a freshly built and settled
  twin, the box deleted, a full-length simulation (``naive_duration_s``).
- ``fast`` (default) — same edges, less work: one settled twin whose state is
  saved and restored, resting boxes asleep; boxes that touch no other box are
  skipped (not boxes that only rest on others: a top box can be the counterweight
  that keeps the stack under it in balance); a simulation ends as soon as its
  outcome is decided; the boxes are handed to two forked worker processes.
- ``extract`` — the box is pulled straight out toward the front at the robot's
  speed with the suction cup's force limit, so friction can drag or topple
  neighbours.
- ``robust`` — ``fast`` repeated on scenes perturbed in pose and friction;
  every edge gets the fraction of samples it appeared in, and edges seen in at
  least ``edge_probability`` of them are kept (a conservative graph).
- ``static`` — no simulation: static equilibrium of the repaired scene
  (:mod:`sim.statics`); a box depends on b when it cannot be balanced without b.
  Blind to knock-ons and to tilts that do not end in a fall.
- ``hybrid`` — ``static`` where the statics are clear; the removals where they are
  not (a decision that changes when the contact patches shrink or grow by
  ``hybrid_margin_m`` and friction by ``hybrid_friction_spread``, a slender tower,
  a tilted box or one the model cannot balance nearby) are simulated as in ``fast``.
- ``robust-static`` — ``static`` on ``robust_static_samples`` perturbed copies;
  edges seen in at least ``edge_probability`` of them are kept.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pybullet

from core.repair import repair_scene
from core.scene import Scene, Shelf
from sim.forked import fork_map
from sim.statics import (
    Body,
    StaticModel,
    StaticsConfig,
    bodies_of_scene,
    static_dependencies,
)
from sim.twin import Outcome, Twin, TwinConfig, UnstableSceneError
from sim.world import ShelfWorld

MODES = ("naive", "fast", "extract", "robust", "static", "hybrid", "robust-static")
#: Modes that need no simulation for most removals (and none at all for ``static``).
STATIC_MODES = ("static", "hybrid", "robust-static")


@dataclass(frozen=True, kw_only=True)
class BrgConfig:
    """How the BRG is computed. Validated on construction."""

    mode: str = "fast"
    move_threshold_m: float = 0.01
    naive_duration_s: float = 2.0
    max_s: float = 2.0
    workers: int = 2
    extract_speed_mps: float = 0.25
    robust_samples: int = 8
    robust_pose_sigma_m: float = 0.002
    robust_yaw_sigma_deg: float = 0.5
    robust_friction_spread: float = 0.2
    robust_seed: int = 0
    edge_probability: float = 0.25
    #: Faces closer than this touch, in the static model.
    static_gap_m: float = 0.002
    #: Hybrid: a removal is clear when shrinking and growing every contact patch by
    #: this much (and friction by the spread) gives the same boxes falling.
    hybrid_margin_m: float = 0.005
    hybrid_friction_spread: float = 0.2
    #: Hybrid: a removal next to a box this slender (height above its board over the
    #: narrowest base under it) is simulated: tall towers tilt without falling.
    hybrid_slender: float = 3.0
    robust_static_samples: int = 64
    twin: TwinConfig = field(default_factory=TwinConfig)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode {self.mode!r} is not one of {', '.join(MODES)}")
        if not self.move_threshold_m > 0:
            raise ValueError("move_threshold_m must be > 0")
        if self.workers < 1 or self.robust_samples < 1:
            raise ValueError("workers and robust_samples must be >= 1")
        if not 0 < self.edge_probability <= 1:
            raise ValueError("edge_probability must be within (0, 1]")
        if self.robust_static_samples < 1:
            raise ValueError("robust_static_samples must be >= 1")
        for name in ("static_gap_m", "hybrid_margin_m", "hybrid_slender"):
            if not getattr(self, name) > 0:
                raise ValueError(f"BrgConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if not 0 <= self.hybrid_friction_spread < 1:
            raise ValueError("BrgConfig.hybrid_friction_spread must be within [0, 1)")


@dataclass(frozen=True)
class BrgResult:
    """The measured graph: ``dependencies[b]`` lists the boxes that support b."""

    mode: str
    dependencies: dict[int, tuple[int, ...]]
    probabilities: dict[tuple[int, int], float]
    seconds: float
    simulations: int
    sim_seconds: float
    repairs: tuple[str, ...] = ()
    #: (supporter, dependant) -> seconds after the supporter's removal the dependant
    #: started to move: late onsets are knock-on effects (a falling box hit it).
    onset_s: dict[tuple[int, int], float] = field(default_factory=dict)
    #: (supporter, dependant) -> how far the dependant moved (m), where simulated.
    displacement_m: dict[tuple[int, int], float] = field(default_factory=dict)
    #: Box -> how far the resultant of its load lies inside its support polygon (mm),
    #: and the fraction of the friction coefficient its group needs (static modes).
    margins_mm: dict[int, float] = field(default_factory=dict)
    friction_use: dict[int, float] = field(default_factory=dict)
    #: Removals the hybrid mode handed to the simulation (and why).
    simulated: dict[int, str] = field(default_factory=dict)

    def edges(self) -> set[tuple[int, int]]:
        """(supporter, dependant) pairs: an edge d -> b when b depends on d."""
        return {(d, b) for b, ds in self.dependencies.items() for d in ds}


def compute_brg(scene: Scene, config: BrgConfig | None = None) -> BrgResult:
    """The BRG of a scene in the configured mode.

    Raises:
        UnstableSceneError: the scene's boxes fall by themselves.
    """
    cfg = config or BrgConfig()
    t0 = time.perf_counter()
    extra: dict[str, Any] = {}
    if cfg.mode == "naive":
        edges, sims, sim_s, repairs, extra["displacement_m"] = _naive(scene, cfg)
        probs = dict.fromkeys(edges, 1.0)
    elif cfg.mode == "robust":
        probs, onsets, sims, sim_s, repairs = _robust(scene, cfg)
        edges = {e: onsets[e] for e, p in probs.items() if p >= cfg.edge_probability}
    elif cfg.mode in STATIC_MODES:
        return _static_of_scene(scene, cfg, t0)
    else:
        with Twin(scene, cfg.twin) as twin:
            return brg_of_twin(twin, cfg, t0)
    return _result(
        cfg,
        scene.ids(),
        edges,
        probs=probs,
        sims=sims,
        sim_s=sim_s,
        repairs=repairs,
        t0=t0,
        **extra,
    )


def brg_of_twin(twin: Twin, config: BrgConfig, t0: float | None = None) -> BrgResult:
    """The BRG of an already built twin (``fast``, ``extract``, ``static``, ``hybrid``).

    The static modes work from the twin's settled poses, tilted boxes included.
    """
    if config.mode not in ("fast", "extract", "static", "hybrid"):
        raise ValueError(
            f"brg_of_twin needs mode fast, extract, static or hybrid, not {config.mode!r}"
        )
    t0 = time.perf_counter() if t0 is None else t0
    if config.mode in ("static", "hybrid"):
        bodies = bodies_of_world(twin.world)
        notes = [str(r) for r in twin.repairs]
        return _static_result(
            twin.world.shelf, bodies, config, t0=t0, notes=notes, twin=lambda: twin
        )
    todo = [i for i in twin.world.box_ids() if twin.contacts[i]]
    edges, sims, sim_s, disp = _simulate_boxes(twin, config, todo, extract=config.mode == "extract")
    repairs = [str(r) for r in twin.repairs]
    probs = dict.fromkeys(edges, 1.0)
    return _result(
        config,
        twin.world.box_ids(),
        edges,
        probs=probs,
        sims=sims,
        sim_s=sim_s,
        repairs=repairs,
        t0=t0,
        displacement_m=disp,
    )


def _result(
    cfg: BrgConfig,
    ids: list[int],
    edges: Edges,
    *,
    probs: dict[tuple[int, int], float],
    sims: int,
    sim_s: float,
    repairs: list[str],
    t0: float,
    **extra: Any,
) -> BrgResult:
    """The result; ``extra`` fills the optional fields (displacements, margins, ...)."""
    deps: dict[int, tuple[int, ...]] = dict.fromkeys(ids, ())
    for d, b in sorted(edges):
        deps[b] = (*deps[b], d)
    return BrgResult(
        mode=cfg.mode,
        dependencies=deps,
        probabilities=probs,
        seconds=time.perf_counter() - t0,
        simulations=sims,
        sim_seconds=sim_s,
        repairs=tuple(repairs),
        onset_s=dict(sorted(edges.items())),
        **extra,
    )


Edges = dict[tuple[int, int], float]  # (supporter, dependant) -> onset seconds


def _edges_of(box_id: int, outcome: Outcome, threshold_m: float) -> Edges:
    return {(box_id, m): outcome.onset_s.get(m, 0.0) for m in outcome.moved(threshold_m)}


def _naive(
    scene: Scene, cfg: BrgConfig
) -> tuple[Edges, int, float, list[str], dict[tuple[int, int], float]]:
    edges: Edges = {}
    disp: dict[tuple[int, int], float] = {}
    sim_s, repairs = 0.0, []
    for box in scene.boxes:
        with Twin(scene, cfg.twin) as twin:
            repairs = [str(r) for r in twin.repairs]
            out = twin.remove_for_good(box.id, duration_s=cfg.naive_duration_s)
            sim_s += twin.settle_s + out.sim_s
            new = _edges_of(box.id, out, cfg.move_threshold_m)
            edges |= new
            disp |= {e: round(out.displacement_m[e[1]], 4) for e in new}
    return edges, len(scene.boxes), sim_s, repairs, disp


# --- fast and extract: one twin, skipped boxes, early ends, worker processes ----------


def _one(twin: Twin, cfg: BrgConfig, extract: bool, box_id: int) -> Outcome:
    if extract:
        return twin.extract(
            box_id,
            max_s=cfg.max_s,
            threshold_m=cfg.move_threshold_m,
            speed_mps=cfg.extract_speed_mps,
        )
    return twin.remove(box_id, max_s=cfg.max_s, threshold_m=cfg.move_threshold_m)


def _simulate_removals(twin: Twin, cfg: BrgConfig, *, extract: bool) -> tuple[Edges, int, float]:
    # Only a box that touches no other box can be skipped: removing even a box that
    # merely rests on others can unbalance them (a top box can be a counterweight).
    todo = [i for i in twin.world.box_ids() if twin.contacts[i]]
    edges, n, sim_s, _ = _simulate_boxes(twin, cfg, todo, extract=extract)
    return edges, n, sim_s


def _simulate_boxes(
    twin: Twin, cfg: BrgConfig, todo: list[int], *, extract: bool = False
) -> tuple[Edges, int, float, dict[tuple[int, int], float]]:
    """Edges, simulations, simulated seconds and each edge's displacement (m)."""
    results = _map(twin, cfg, extract, todo) if todo else []
    edges: Edges = {}
    disp: dict[tuple[int, int], float] = {}
    for box_id, out in results:
        new = _edges_of(box_id, out, cfg.move_threshold_m)
        edges |= new
        disp |= {e: round(out.displacement_m[e[1]], 4) for e in new}
    return edges, len(results), sum(o.sim_s for _, o in results), disp


def _map(twin: Twin, cfg: BrgConfig, extract: bool, todo: list[int]) -> list[tuple[int, Outcome]]:
    """Simulate each box's removal, each in a child forked from the settled twin.

    A fresh child per removal (:mod:`sim.forked`): Bullet's restoreState does not
    restore contact caches and sleep states, so a what-if run after another can
    differ slightly from one run first; forked, every removal starts from the very
    same settled state, whatever the number of workers. Boxes low down (long
    collapses) go first.
    """
    longest_first = sorted(todo, key=lambda i: (twin.rest[i][2], i))
    results = fork_map(
        lambda i: _one(twin, cfg, extract, i), longest_first, max(1, min(cfg.workers, len(todo)))
    )
    return sorted(results, key=lambda r: r[0])


# --- robust ----------------------------------------------------------------------------


def _robust(
    scene: Scene, cfg: BrgConfig
) -> tuple[dict[tuple[int, int], float], Edges, int, float, list[str]]:
    rng = np.random.default_rng(cfg.robust_seed)
    counts: dict[tuple[int, int], int] = {}
    onsets: Edges = {}
    sims, sim_s, repairs = 0, 0.0, []
    for _ in range(cfg.robust_samples):
        noisy = perturb(scene, rng, cfg.robust_pose_sigma_m, cfg.robust_yaw_sigma_deg)
        base = cfg.twin.physics
        spread = cfg.robust_friction_spread
        physics = replace(
            base,
            lateral_friction=base.lateral_friction * float(rng.uniform(1 - spread, 1 + spread)),
        )
        twin_cfg = replace(cfg.twin, physics=physics)
        with Twin(noisy, twin_cfg) as twin:
            edges, n, s = _simulate_removals(twin, cfg, extract=False)
            repairs = [str(r) for r in twin.repairs]
        sims, sim_s = sims + n, sim_s + s
        for e, t in edges.items():
            counts[e] = counts.get(e, 0) + 1
            onsets[e] = min(t, onsets.get(e, t))
    probs = {e: c / cfg.robust_samples for e, c in counts.items()}
    return probs, onsets, sims, sim_s, repairs


def perturb(
    scene: Scene, rng: np.random.Generator, pose_sigma_m: float, yaw_sigma_deg: float
) -> Scene:
    """The scene with Gaussian noise on each box's x, y and yaw (z is re-snapped by the twin)."""
    boxes = []
    for b in scene.boxes:
        dx, dy = rng.normal(0.0, pose_sigma_m, size=2)
        yaw = float(np.clip(b.yaw_deg + rng.normal(0.0, yaw_sigma_deg), -180, 180))
        x, y, z = b.position
        moved = replace(b, position=(x + float(dx), y + float(dy), z), yaw_deg=yaw)
        x0, x1 = moved.extent_x()  # keep it between the side panels
        shift = max(0.0, -x0) - max(0.0, x1 - scene.shelf.width)
        boxes.append(replace(moved, position=(x + float(dx) + shift, y + float(dy), z)))
    return scene.replace_boxes(boxes)


# --- static, hybrid and robust-static ---------------------------------------------------


def statics_config(
    cfg: BrgConfig, *, shrink_m: float = 0.0, friction_scale: float = 1.0
) -> StaticsConfig:
    """The static model of the twin's physics (Bullet multiplies the two frictions)."""
    p = cfg.twin.physics
    return StaticsConfig(
        friction=p.lateral_friction**2 * friction_scale,
        gravity_mps2=p.gravity_mps2,
        density_kgpm3=p.box_density_kgpm3,
        gap_m=cfg.static_gap_m,
        shrink_m=shrink_m,
    )


def bodies_of_world(world: ShelfWorld) -> list[Body]:
    """The settled poses of a world's boxes, tilt and all."""
    out = []
    for i in world.box_ids():
        pose = world.pose(i)
        rotation = tuple(float(v) for v in pybullet.getMatrixFromQuaternion(pose.quat_xyzw))
        out.append(
            Body(
                id=i,
                size_m=world.box_spec(i).size,
                centre_m=pose.position_m,
                yaw_deg=pose.yaw_deg,
                tilt_deg=pose.tilt_deg,
                rotation=rotation,
            )
        )
    return out


def _static_of_scene(scene: Scene, cfg: BrgConfig, t0: float) -> BrgResult:
    """Static modes on the repaired scene; the hybrid mode builds a twin only if it must."""
    repaired, repairs = repair_scene(scene, snap_m=cfg.twin.snap_m, push_m=cfg.twin.push_m)
    notes = [str(r) for r in repairs]
    if cfg.mode == "robust-static":
        return _robust_static(repaired, cfg, t0, notes)
    built: list[Twin] = []

    def twin() -> Twin:
        if not built:
            built.append(Twin(scene, cfg.twin))
        return built[0]

    try:
        return _static_result(
            repaired.shelf, bodies_of_scene(repaired), cfg, t0=t0, notes=notes, twin=twin
        )
    finally:
        for t in built:
            t.close()


def _static_result(
    shelf: Shelf,
    bodies: list[Body],
    cfg: BrgConfig,
    *,
    t0: float,
    notes: list[str],
    twin: Callable[[], Twin],
) -> BrgResult:
    model = StaticModel(shelf, bodies, statics_config(cfg))
    if model.unbalanced:
        _refuse_if_falling(shelf, bodies, cfg)
        notes = [
            *notes,
            *(f"box {i}: the static model cannot balance it" for i in model.unbalanced),
        ]
    edges = static_dependencies(model)
    sims, sim_s = 0, 0.0
    disp: dict[tuple[int, int], float] = {}
    simulated: dict[int, str] = {}
    if cfg.mode == "hybrid":
        simulated = unsure_removals(model, shelf, bodies, cfg)
        if simulated:
            sim_edges, sims, sim_s, disp = _simulate_boxes(twin(), cfg, sorted(simulated))
            edges = {e: t for e, t in edges.items() if e[0] not in simulated} | sim_edges
    stability = model.stability()
    return _result(
        cfg,
        sorted(model.bodies),
        edges,
        probs=dict.fromkeys(edges, 1.0),
        sims=sims,
        sim_s=sim_s,
        repairs=notes,
        t0=t0,
        displacement_m=disp,
        margins_mm={i: s.margin_mm for i, s in stability.items()},
        friction_use={i: s.friction_use for i, s in stability.items()},
        simulated=simulated,
    )


def _refuse_if_falling(shelf: Shelf, bodies: list[Body], cfg: BrgConfig) -> None:
    """Boxes that fall even with generous patches and friction: the scene cannot stand."""
    generous = StaticModel(
        shelf,
        bodies,
        statics_config(
            cfg, shrink_m=-cfg.hybrid_margin_m, friction_scale=1 + cfg.hybrid_friction_spread
        ),
    )
    if generous.unbalanced:
        raise UnstableSceneError(
            "the scene is not stable, boxes fall by themselves (statics): "
            + "; ".join(f"box {i} cannot be balanced" for i in sorted(generous.unbalanced))
        )


def unsure_removals(
    model: StaticModel, shelf: Shelf, bodies: list[Body], cfg: BrgConfig
) -> dict[int, str]:
    """The removals the statics cannot decide, each with the reason (the hybrid rule)."""
    spread, margin = cfg.hybrid_friction_spread, cfg.hybrid_margin_m
    cautious = StaticModel(
        shelf, bodies, statics_config(cfg, shrink_m=margin, friction_scale=1 - spread)
    )
    generous = StaticModel(
        shelf, bodies, statics_config(cfg, shrink_m=-margin, friction_scale=1 + spread)
    )
    odd = model.tilted | model.unbalanced | cautious.unbalanced
    slender = model.slenderness()
    held = {i for i, s in model.stability().items() if s.friction_use > 0}
    out: dict[int, str] = {}
    for b in sorted(model.bodies):
        near = model.touching[b]
        if not near:
            continue
        falls = model.removal(b)
        if near & odd:
            out[b] = "next to a tilted box or one the model cannot balance"
        elif cautious.removal(b) - odd != generous.removal(b) - odd:
            out[b] = "a close call: shrinking or growing the contacts changes what falls"
        else:
            stays = (near | {j for f in falls for j in model.touching[f]}) - falls - {b}
            if any(slender[i] > cfg.hybrid_slender for i in stays):
                out[b] = "next to a slender tower"
            elif stays & held:
                out[b] = "next to a box held by friction"
    return out


def _robust_static(scene: Scene, cfg: BrgConfig, t0: float, notes: list[str]) -> BrgResult:
    """``static`` on perturbed copies of the scene (pose and friction); edge probabilities."""
    rng = np.random.default_rng(cfg.robust_seed)
    counts: dict[tuple[int, int], int] = {}
    n = cfg.robust_static_samples
    spread = cfg.robust_friction_spread
    for _ in range(n):
        noisy = perturb(scene, rng, cfg.robust_pose_sigma_m, cfg.robust_yaw_sigma_deg)
        scale = float(rng.uniform(1 - spread, 1 + spread))
        model = StaticModel(
            noisy.shelf, bodies_of_scene(noisy), statics_config(cfg, friction_scale=scale)
        )
        for e in static_dependencies(model):
            counts[e] = counts.get(e, 0) + 1
    probs = {e: c / n for e, c in sorted(counts.items())}
    edges = {e: 0.0 for e, p in probs.items() if p >= cfg.edge_probability}
    return _result(cfg, scene.ids(), edges, probs=probs, sims=0, sim_s=0.0, repairs=notes, t0=t0)
