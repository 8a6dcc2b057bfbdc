"""From a scene to a plan: BRG by simulation, planning graph, sequences, supports, schedule.

This is where :mod:`sim` (what the twin measured) meets the pure graph logic of
:mod:`plan.graph` and :mod:`plan.schedule`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import networkx as nx

from core.scene import Scene
from plan.graph import (
    CycleError,
    break_knock_on_cycles,
    build_graph,
    clearing_order,
    paper_allocation,
    paper_support_candidates,
    removal_set,
    top_first,
)
from plan.holds import HeldOrder, assign_holders, order_with_holds, window
from plan.schedule import (
    Schedule,
    ScheduleConfig,
    ideal_parallel_bound_s,
    schedule_clearing,
    schedule_fixed,
    schedule_single,
)
from plan.timing import TimingConfig, robot_times
from sim.brg import BrgConfig, BrgResult, compute_brg
from sim.twin import Twin


@dataclass(frozen=True, kw_only=True)
class PlanConfig:
    brg: BrgConfig = field(default_factory=BrgConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
    support_k: int = 2
    #: How many of the target's dependants are tried as holds in the twin.
    support_trials: int = 6


@dataclass(frozen=True)
class Brg:
    """The measured graph and the planning graph derived from it."""

    result: BrgResult
    graph: nx.DiGraph
    cut_edges: tuple[tuple[int, int], ...]


def measure(scene: Scene, config: BrgConfig) -> Brg:
    """Simulate the BRG, cut knock-on edges that close cycles, and check any cut in the twin.

    A cut is a guess (an edge judged a knock-on by its late onset). When one was
    made, the resulting clearing order is executed in the twin; every box that
    moves there gets its edge back, and the order is planned again, until the
    twin clears the shelf without a collapse. If putting the edges back closes a
    cycle again, :func:`~plan.graph.clearing_order` reports it (a hold is needed).
    """
    result = compute_brg(scene, config)
    measured = build_graph(result.dependencies)
    graph, cut = break_knock_on_cycles(measured, result.onset_s)
    for _ in range(len(cut)):
        if not cut:
            break
        try:
            order = clearing_order(graph, top_first(scene))
        except CycleError:
            break  # the edges put back close a cycle: the caller reports that a hold is needed
        misses = _collapses_in_twin(scene, order, config)
        if not misses:
            break
        graph.add_edges_from(misses)
        cut = [e for e in cut if e not in set(misses)]
    return Brg(result, graph, tuple(cut))


def _collapses_in_twin(scene: Scene, order: list[int], config: BrgConfig) -> list[tuple[int, int]]:
    """Execute an order in a fresh twin; the (removed, moved) pairs of every collapse."""
    misses: list[tuple[int, int]] = []
    with Twin(scene, config.twin) as twin:
        for box in order:
            out = twin.execute(
                box, extract=False, max_s=config.max_s, threshold_m=config.move_threshold_m
            )
            misses += [(box, m) for m in out.moved(config.move_threshold_m)]
    return misses


@dataclass(frozen=True)
class SupportChoice:
    """Holds tried in the twin: displacement of the other boxes when each is held."""

    ranked: tuple[int, ...]
    displacement_m: dict[int, float]


def simulate_supports(
    scene: Scene, target: int, candidates: list[int], config: PlanConfig
) -> SupportChoice:
    """Hold each candidate while the target is pulled out; least displacement first.

    The criterion of Motoda et al.'s slide-support planner: the hold that keeps
    the other boxes where they are.
    """
    disp: dict[int, float] = {}
    if candidates:
        with Twin(scene, config.brg.twin) as twin:
            for c in candidates:
                out = twin.extract(
                    target, max_s=config.brg.max_s, hold=c, speed_mps=config.brg.extract_speed_mps
                )
                disp[c] = round(out.total_m(), 4)
    ranked = tuple(sorted(disp, key=lambda c: (disp[c], c)))
    return SupportChoice(ranked, disp)


def plan_target(scene: Scene, target: int, config: PlanConfig | None = None) -> dict[str, Any]:
    """The safe sequence and support candidates for extracting ``target``."""
    cfg = config or PlanConfig()
    t0 = time.perf_counter()
    brg = measure(scene, cfg.brg)
    nodes = removal_set(brg.graph, target) | {target}
    held = order_with_holds(scene, brg.graph, nodes, top_first(scene), cfg.brg)
    sequence = list(held.order)
    paper = paper_support_candidates(brg.graph, target, cfg.support_k)
    related = removal_set(brg.graph, target)
    direct = sorted(set(brg.graph.successors(target)))
    trials = (direct + sorted(related - set(direct)))[: cfg.support_trials]
    choice = simulate_supports(scene, target, trials, cfg)
    return {
        "target": target,
        "dependencies": {str(b): list(d) for b, d in brg.result.dependencies.items()},
        "sequence": sequence,
        "holds": [h.to_json() for h in held.holds],
        "support_candidates": list(choice.ranked[: cfg.support_k]),
        "paper_support_candidates": paper,
        "support_displacement_m": {str(c): d for c, d in choice.displacement_m.items()},
        "knock_on_edges_cut": [list(e) for e in brg.cut_edges],
        "mode": brg.result.mode,
        "brg_seconds": round(brg.result.seconds, 3),
        "repairs": list(brg.result.repairs),
        "seconds": round(time.perf_counter() - t0, 3),
    }


@dataclass(frozen=True)
class Clearing:
    """A clearing plan and its comparisons."""

    sequence: list[int]
    schedule: Schedule
    paper: Schedule
    robot_only: Schedule
    human_only: Schedule
    ideal_s: float
    brg: Brg
    #: The order with its holds (boxes that hold each other up), and who holds each.
    held: HeldOrder
    holders: dict[int, str]
    #: The time model the schedules were made with: seconds per box, per agent.
    robot_s: dict[int, float]
    human_s: dict[int, float]

    def to_json(self) -> dict[str, Any]:
        return {
            "sequence": self.sequence,
            "robot_tasks": self.schedule.boxes_of("robot"),
            "human_tasks": self.schedule.boxes_of("human"),
            "schedule": [t.to_json() for t in self.schedule.tasks],
            "makespan_s": round(self.schedule.makespan_s, 2),
            "paper_allocation_makespan_s": round(self.paper.makespan_s, 2),
            "robot_only_s": round(self.robot_only.makespan_s, 2),
            "human_only_s": round(self.human_only.makespan_s, 2),
            "ideal_parallel_s": round(self.ideal_s, 2),
            "makespan_over_ideal": round(self.schedule.makespan_s / self.ideal_s, 3),
            "makespan_over_human_only": round(
                self.schedule.makespan_s / self.human_only.makespan_s, 3
            ),
            "dependencies": {str(b): list(d) for b, d in self.brg.result.dependencies.items()},
            "knock_on_edges_cut": [list(e) for e in self.brg.cut_edges],
            "holds": [
                {**h.to_json(), "holder": self.holders[h.box], "window": list(window(h, order))}
                for h in self.held.holds
                for order in ([t.box for t in self.schedule.tasks],)
            ],
        }


def plan_clearing(
    scene: Scene,
    config: PlanConfig | None = None,
    brg: Brg | None = None,
    *,
    holder: str = "robot",
) -> Clearing:
    """Clear the shelf: order, our schedule, and the paper's, robot-only and human-only ones.

    Boxes that hold each other up get a hold (:mod:`plan.holds`), by ``holder`` where
    it can. The single-agent comparisons use the same order and ignore that one agent
    alone cannot hold one box and take another.
    """
    cfg = config or PlanConfig()
    brg = brg or measure(scene, cfg.brg)
    held = order_with_holds(scene, brg.graph, brg.graph.nodes, top_first(scene), cfg.brg)
    graph, order = held.graph, list(held.order)
    robot_s = robot_times(scene, cfg.timing)
    human_s = {b.id: cfg.timing.human_extract_s for b in scene.boxes}
    ours = schedule_clearing(graph, scene, robot_s, human_s, cfg.schedule)
    holders: dict[int, str] = {}
    if held.holds:
        ours, holders = _schedule_holds(
            scene, held, ours, robot_s=robot_s, human_s=human_s, cfg=cfg, prefer=holder
        )
    owner = paper_allocation(graph, order)
    paper = schedule_fixed(
        graph,
        scene,
        owner=owner,
        order=order,
        robot_s=robot_s,
        human_s=human_s,
        config=cfg.schedule,
    )
    return Clearing(
        sequence=order,
        schedule=ours,
        paper=paper,
        robot_only=schedule_single(order, robot_s, "robot"),
        human_only=schedule_single(order, human_s, "human"),
        ideal_s=ideal_parallel_bound_s(robot_s, human_s),
        brg=brg,
        held=held,
        holders=holders,
        robot_s=dict(robot_s),
        human_s=human_s,
    )


def _schedule_holds(
    scene: Scene,
    held: HeldOrder,
    best: Schedule,
    *,
    robot_s: dict[int, float],
    human_s: dict[int, float],
    cfg: PlanConfig,
    prefer: str,
) -> tuple[Schedule, dict[int, str]]:
    """The schedule again with each hold's window given to the agent not holding.

    The best schedule's order is kept unless two windows overlap in it (then the
    held order, whose windows never do). The holder's last box before a window must
    be finished before the window opens (its hands go to the hold), and the holder
    does nothing else until it takes the held box away.
    """
    order = [t.box for t in sorted(best.tasks, key=lambda t: (t.start_s, t.box))]
    spans = [set(window(h, order)) | {h.box} for h in held.holds]
    if any(a & b for i, a in enumerate(spans) for b in spans[i + 1 :]):
        order = list(held.order)
    owner = {t.box: t.agent for t in best.tasks}
    seconds = {"robot": robot_s, "human": human_s}
    owner, holders = assign_holders(order, owner, held.holds, seconds, prefer)
    timed = held.graph.copy()
    for h in held.holds:
        first = window(h, order)[0]
        before = [b for b in order[: order.index(first)] if owner[b] == holders[h.box]]
        if before:
            timed.add_edge(first, before[-1])  # the window opens after the holder's last box
    fixed = schedule_fixed(
        timed,
        scene,
        owner=owner,
        order=order,
        robot_s=robot_s,
        human_s=human_s,
        config=cfg.schedule,
    )
    return fixed, holders
