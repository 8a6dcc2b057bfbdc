"""Who removes which box when: a robot/person schedule for clearing a shelf.

Rules every schedule obeys:

- Precedence (from the BRG): a box is started only after every box that depends
  on it has been removed (finished).
- Separation: the robot and the person never work in the same or an adjacent
  column at the same time. Columns are stacks of boxes whose x extents overlap;
  neighbouring stacks stand a few centimetres apart. The rule is applied to the
  two boxes being worked on: their x extents must be at least ``min_gap_m`` apart
  (default 0.15 m: wider than the gap between neighbouring stacks, narrower than
  one box, so "not the same or the next column"). Unlike column numbers, a
  distance stays meaningful when bridges and brick patterns chain every box of a
  shelf into one overlapping group. ``min_gap_m = 0`` allows neighbours,
  a negative value switches the rule off.

The scheduler is HEFT-like (heterogeneous earliest finish time): boxes are taken
in order of rank (a box's mean work plus the longest chain of work it holds
up), and each goes to the agent that would finish it first, at the earliest
time the precedence and separation rules allow. Seeded random perturbations of
the ranks are tried as well, and 100 passes more in which one or two random boxes
go to the robot whatever it costs (finishing each box first never gives the
slower agent the box it could do while the other works elsewhere), placed
earliest-time-first so that a box waiting for the robot does not hold up the
person's next ones; the shortest makespan is kept, and a local search then
hands single boxes to the other agent while that shortens it. The result is
deterministic for a seed. The paper's Algorithm 3 allocation is scheduled with
the same rules for comparison (:func:`schedule_fixed`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

import networkx as nx
import numpy as np

from core.scene import Box, Scene

AGENTS = ("robot", "human")


@dataclass(frozen=True, kw_only=True)
class ScheduleConfig:
    """Scheduler settings."""

    min_gap_m: float = 0.15
    passes: int = 200
    #: Passes more, in each of which up to ``force_max`` random boxes go to the robot,
    #: fast or not (scheduled earliest-time-first).
    forced_passes: int = 100
    force_max: int = 2
    seed: int = 0

    def __post_init__(self) -> None:
        if self.passes < 0 or self.forced_passes < 0:
            raise ValueError("passes and forced_passes must be >= 0")
        if self.force_max < 0:
            raise ValueError("force_max must be >= 0")


@dataclass(frozen=True)
class Task:
    """One box removal in a schedule."""

    box: int
    agent: str
    start_s: float
    end_s: float

    def to_json(self) -> dict[str, object]:
        return {
            "box": self.box,
            "agent": self.agent,
            "start_s": round(self.start_s, 3),
            "end_s": round(self.end_s, 3),
        }


@dataclass(frozen=True)
class Schedule:
    tasks: tuple[Task, ...]

    @property
    def makespan_s(self) -> float:
        return max((t.end_s for t in self.tasks), default=0.0)

    def boxes_of(self, agent: str) -> list[int]:
        return [t.box for t in sorted(self.tasks, key=lambda t: t.start_s) if t.agent == agent]


class ScheduleError(ValueError):
    """No schedule exists (a box neither agent can do, or a dependency cycle)."""


def x_gap_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Horizontal gap between two x extents (negative when they overlap)."""
    return max(a[0], b[0]) - min(a[1], b[1])


def side_by_side(a: Box, b: Box, min_gap_m: float) -> bool:
    """Whether working ``a`` and ``b`` at once breaks the separation rule."""
    return x_gap_m(a.extent_x(), b.extent_x()) < min_gap_m


def ideal_parallel_bound_s(robot_s: Mapping[int, float], human_s: Mapping[int, float]) -> float:
    """T*: the work shared perfectly by both, ignoring precedence and separation."""
    total = 0.0
    for b, th in human_s.items():
        tr = robot_s[b]
        total += th if math.isinf(tr) else 1.0 / (1.0 / th + 1.0 / tr)
    return total


def rule_violations(
    s: Schedule,
    g: nx.DiGraph,
    scene: Scene,
    min_gap_m: float,
    *,
    seconds: Mapping[str, Mapping[int, float]] | None = None,
    tol_s: float = 1e-6,
) -> list[str]:
    """What in ``s`` breaks precedence, separation or one-task-at-a-time (empty: nothing).

    With ``seconds`` (per agent, per box) a task must also take its agent's time.
    """
    out = []
    start = {t.box: t.start_s for t in s.tasks}
    end = {t.box: t.end_s for t in s.tasks}
    if set(start) != set(g.nodes):
        out.append(f"boxes scheduled {sorted(start)} are not the graph's {sorted(g.nodes)}")
        return out
    if seconds is not None:
        out += [
            f"box {t.box} does not take the {t.agent}'s time"
            for t in s.tasks
            if not math.isclose(
                t.end_s - t.start_s,
                seconds.get(t.agent, {}).get(t.box, math.inf),
                rel_tol=1e-9,
                abs_tol=tol_s,
            )
        ]
    for d, b in g.edges:
        if end[b] > start[d] + tol_s:
            out.append(f"box {d} removed while box {b} still rested on it")
    box = {b.id: b for b in scene.boxes}
    for i, a in enumerate(s.tasks):
        for o in s.tasks[i + 1 :]:
            if not (a.start_s < o.end_s - tol_s and o.start_s < a.end_s - tol_s):
                continue
            if a.agent == o.agent:
                out.append(f"the {a.agent} works boxes {a.box} and {o.box} at once")
            elif side_by_side(box[a.box], box[o.box], min_gap_m):
                out.append(f"robot and person side by side at boxes {a.box} and {o.box}")
    return out


class _Timeline:
    """Tasks placed so far, with the precedence and separation rules."""

    def __init__(self, g: nx.DiGraph, scene: Scene, min_gap_m: float) -> None:
        self.g = g
        self.box = {b.id: b for b in scene.boxes}
        self.min_gap_m = min_gap_m
        self.tasks: dict[str, list[Task]] = {a: [] for a in AGENTS}
        self.end: dict[int, float] = {}

    def earliest_start(self, box: int, agent: str, duration: float) -> float:
        free = self.tasks[agent][-1].end_s if self.tasks[agent] else 0.0
        t = max([free, *(self.end[s] for s in self.g.successors(box))])
        other = self.tasks[AGENTS[1 - AGENTS.index(agent)]]
        moved = True
        while moved:  # slide past every conflicting task of the other agent
            moved = False
            for o in other:
                overlaps = o.start_s < t + duration - 1e-9 and t < o.end_s - 1e-9
                if overlaps and side_by_side(self.box[box], self.box[o.box], self.min_gap_m):
                    t, moved = o.end_s, True
        return t

    def place(self, task: Task) -> None:
        self.tasks[task.agent].append(task)
        self.end[task.box] = task.end_s

    def schedule(self) -> Schedule:
        tasks = [t for a in AGENTS for t in self.tasks[a]]
        return Schedule(tuple(sorted(tasks, key=lambda k: (k.start_s, k.agent))))


def check_inputs(g: nx.DiGraph, robot_s: Mapping[int, float], human_s: Mapping[int, float]) -> None:
    """Raise ScheduleError when no schedule can exist (a box nobody can do, a cycle)."""
    for b in g.nodes:
        if math.isinf(robot_s[b]) and math.isinf(human_s[b]):
            raise ScheduleError(f"neither the robot nor the person can remove box {b}")
    if not nx.is_directed_acyclic_graph(g):
        raise ScheduleError("the boxes' dependencies form a cycle; no order exists without a hold")


def _ranks(g: nx.DiGraph, work: Mapping[int, float]) -> dict[int, float]:
    """Work of a box plus the longest chain of work it holds up (its supporters, below it)."""
    rank: dict[int, float] = {}
    for b in nx.topological_sort(g):  # supporters come first
        rank[b] = work[b] + max((rank[p] for p in g.predecessors(b)), default=0.0)
    return rank


def _by_rank(g: nx.DiGraph, rank: Mapping[int, float]) -> list[int]:
    """Boxes by decreasing rank, which never puts a box before one resting on it."""
    return sorted(g.nodes, key=lambda b: (-rank[b], b))


def _heft(
    g: nx.DiGraph,
    scene: Scene,
    order: Sequence[int],
    dur: Mapping[str, Mapping[int, float]],
    min_gap_m: float,
    *,
    owner: Mapping[int, str] | None = None,
) -> Schedule:
    """Place boxes in ``order``, each with the agent finishing it first (or its ``owner``,
    for the boxes ``owner`` names)."""
    tl = _Timeline(g, scene, min_gap_m)
    for b in order:
        best: Task | None = None
        for cand in _options(tl, b, dur, owner or {}):
            if best is None or cand.end_s < best.end_s - 1e-9:
                best = cand
        assert best is not None
        tl.place(best)
    return tl.schedule()


def _options(
    tl: _Timeline, box: int, dur: Mapping[str, Mapping[int, float]], owner: Mapping[int, str]
) -> Iterator[Task]:
    """The box placed as early as the rules allow, by its owner or else by each agent
    that can remove it."""
    for agent in (owner[box],) if box in owner else AGENTS:
        d = dur[agent][box]
        if not math.isinf(d):
            start = tl.earliest_start(box, agent, d)
            yield Task(box, agent, start, start + d)


def _etf(
    g: nx.DiGraph,
    scene: Scene,
    rank: Mapping[int, float],
    dur: Mapping[str, Mapping[int, float]],
    min_gap_m: float,
    *,
    owner: Mapping[int, str],
) -> Schedule:
    """Earliest time first: of the boxes whose dependants are placed, and the agents
    that may take them (a box's ``owner``, else both), the pair that can start soonest
    goes next (then the earlier finish, then rank). Unlike a fixed order, a box
    waiting for a slow task of the other agent does not hold up the boxes that could
    go meanwhile."""
    tl = _Timeline(g, scene, min_gap_m)
    waiting = {b: g.out_degree(b) for b in g.nodes}  # dependants not yet placed
    ready = {b for b, n in waiting.items() if n == 0}
    while ready:
        best: Task | None = None
        for b in sorted(ready, key=lambda b: (-rank[b], b)):
            for cand in _options(tl, b, dur, owner):
                if best is None or (cand.start_s, cand.end_s) < (best.start_s, best.end_s):
                    best = cand
        assert best is not None
        tl.place(best)
        ready.discard(best.box)
        for p in g.predecessors(best.box):
            waiting[p] -= 1
            if waiting[p] == 0:
                ready.add(p)
    return tl.schedule()


def schedule_clearing(
    g: nx.DiGraph,
    scene: Scene,
    robot_s: Mapping[int, float],
    human_s: Mapping[int, float],
    config: ScheduleConfig | None = None,
) -> Schedule:
    """The shortest schedule found for clearing the shelf with both agents."""
    cfg = config or ScheduleConfig()
    check_inputs(g, robot_s, human_s)
    dur = {"robot": dict(robot_s), "human": dict(human_s)}
    mean = {b: _mean(robot_s[b], human_s[b]) for b in g.nodes}
    rank = _ranks(g, mean)
    best = _heft(g, scene, _by_rank(g, rank), dur, cfg.min_gap_m)
    rng = np.random.default_rng(cfg.seed)
    reachable = [b for b in sorted(g.nodes) if math.isfinite(robot_s[b])]
    for k in range(cfg.passes + (cfg.forced_passes if reachable else 0)):
        noisy = {b: mean[b] * float(rng.uniform(0.3, 1.7)) for b in sorted(g.nodes)}
        # The forced passes hand a few boxes to the robot whatever it costs: finishing
        # each box first never gives the slower agent a box, even where that box is
        # the one thing it can do while the other works elsewhere.
        n = int(rng.integers(1, cfg.force_max + 1)) if k >= cfg.passes else 0
        if n:
            picks = rng.choice(reachable, size=min(n, len(reachable)), replace=False)
            forced = {int(b): "robot" for b in picks}
            cand = _etf(g, scene, _ranks(g, noisy), dur, cfg.min_gap_m, owner=forced)
        else:
            cand = _heft(g, scene, _by_rank(g, _ranks(g, noisy)), dur, cfg.min_gap_m)
        if cand.makespan_s < best.makespan_s - 1e-9:
            best = cand
    return _improve(g, scene, best, dur, min_gap_m=cfg.min_gap_m)


def _improve(
    g: nx.DiGraph,
    scene: Scene,
    best: Schedule,
    dur: Mapping[str, Mapping[int, float]],
    *,
    min_gap_m: float,
    rounds: int = 4,
) -> Schedule:
    """Local search: hand single boxes to the other agent while the makespan shrinks.

    Boxes keep the order of the schedule being improved (its start times respect
    precedence); each trial is placed as early as the rules allow.
    """
    owner = {t.box: t.agent for t in best.tasks}
    for _ in range(rounds):
        improved = False
        order = [t.box for t in sorted(best.tasks, key=lambda t: (t.start_s, t.box))]
        for b in sorted(owner):
            other = AGENTS[1 - AGENTS.index(owner[b])]
            if math.isinf(dur[other][b]):
                continue
            trial = {**owner, b: other}
            cand = _heft(g, scene, order, dur, min_gap_m, owner=trial)
            if cand.makespan_s < best.makespan_s - 1e-9:
                best, owner, improved = cand, trial, True
                order = [t.box for t in sorted(best.tasks, key=lambda t: (t.start_s, t.box))]
        if not improved:
            break
    return best


def _mean(a: float, b: float) -> float:
    finite = [v for v in (a, b) if math.isfinite(v)]
    return sum(finite) / len(finite)


def schedule_fixed(
    g: nx.DiGraph,
    scene: Scene,
    *,
    owner: Mapping[int, str],
    order: Sequence[int],
    robot_s: Mapping[int, float],
    human_s: Mapping[int, float],
    config: ScheduleConfig | None = None,
) -> Schedule:
    """A given allocation: each box goes to its owner, in ``order``, as early as the rules allow."""
    cfg = config or ScheduleConfig()
    check_inputs(g, robot_s, human_s)
    tl = _Timeline(g, scene, cfg.min_gap_m)
    dur = {"robot": robot_s, "human": human_s}
    for b in order:
        agent = owner[b]
        if math.isinf(dur[agent][b]):
            raise ScheduleError(f"the {agent} cannot remove box {b}")
        start = tl.earliest_start(b, agent, dur[agent][b])
        tl.place(Task(b, agent, start, start + dur[agent][b]))
    return tl.schedule()


def schedule_single(order: Sequence[int], seconds: Mapping[int, float], agent: str) -> Schedule:
    """One agent removes every box in ``order``."""
    t, tasks = 0.0, []
    for b in order:
        if math.isinf(seconds[b]):
            raise ScheduleError(f"the {agent} cannot remove box {b}")
        tasks.append(Task(b, agent, t, t + seconds[b]))
        t += seconds[b]
    return Schedule(tuple(tasks))
