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
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from core.scene import Scene
from sim.forked import fork_map
from sim.twin import Outcome, Twin, TwinConfig

MODES = ("naive", "fast", "extract", "robust")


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
    if cfg.mode == "naive":
        edges, sims, sim_s, repairs = _naive(scene, cfg)
        probs = dict.fromkeys(edges, 1.0)
    elif cfg.mode == "robust":
        probs, onsets, sims, sim_s, repairs = _robust(scene, cfg)
        edges = {e: onsets[e] for e, p in probs.items() if p >= cfg.edge_probability}
    else:
        with Twin(scene, cfg.twin) as twin:
            return brg_of_twin(twin, cfg, t0)
    return _result(
        cfg, scene.ids(), edges, probs=probs, sims=sims, sim_s=sim_s, repairs=repairs, t0=t0
    )


def brg_of_twin(twin: Twin, config: BrgConfig, t0: float | None = None) -> BrgResult:
    """The BRG of an already built twin (``fast`` or ``extract`` mode)."""
    if config.mode not in ("fast", "extract"):
        raise ValueError(f"brg_of_twin needs mode fast or extract, not {config.mode!r}")
    t0 = time.perf_counter() if t0 is None else t0
    edges, sims, sim_s = _simulate_removals(twin, config, extract=config.mode == "extract")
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
) -> BrgResult:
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
    )


Edges = dict[tuple[int, int], float]  # (supporter, dependant) -> onset seconds


def _edges_of(box_id: int, outcome: Outcome, threshold_m: float) -> Edges:
    return {(box_id, m): outcome.onset_s.get(m, 0.0) for m in outcome.moved(threshold_m)}


def _naive(scene: Scene, cfg: BrgConfig) -> tuple[Edges, int, float, list[str]]:
    edges: Edges = {}
    sim_s, repairs = 0.0, []
    for box in scene.boxes:
        with Twin(scene, cfg.twin) as twin:
            repairs = [str(r) for r in twin.repairs]
            out = twin.remove_for_good(box.id, duration_s=cfg.naive_duration_s)
            sim_s += twin.settle_s + out.sim_s
            edges |= _edges_of(box.id, out, cfg.move_threshold_m)
    return edges, len(scene.boxes), sim_s, repairs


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
    results = _map(twin, cfg, extract, todo)
    edges: Edges = {}
    for box_id, out in results:
        edges |= _edges_of(box_id, out, cfg.move_threshold_m)
    return edges, len(results), sum(o.sim_s for _, o in results)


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
