"""Benchmarks behind `shelfmate bench ...`: everything compared side by side in one run."""

from __future__ import annotations

import math
import multiprocessing
import statistics
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

from tqdm import tqdm

from core.repair import repair_scene
from core.scene import Scene, SceneError
from plan.graph import PlanError, top_first
from plan.holds import held_during, order_with_holds
from plan.optimal import optimal_schedule
from plan.pipeline import Brg, Clearing, PlanConfig, measure, plan_clearing
from sim.brg import MODES, BrgConfig, BrgResult, compute_brg
from sim.generator import generate_scene
from sim.statics import StaticModel, StaticsConfig, bodies_of_scene
from sim.twin import Twin

COLLAPSE_SIZES = (5, 10, 15, 20, 25)


def bench_plan(
    sizes: list[int],
    seeds: int,
    *,
    naive: bool = True,
    modes: Sequence[str] | None = None,
    first_seed: int = 0,
    stacks: int | None = None,
    optimal_time_limit_s: float = 30.0,
    schedule: bool = True,
    progress: bool = True,
) -> dict[str, Any]:
    """BRG seconds and edges of each mode against naive, and the four makespans per stack.

    Stacks: ``seeds`` per size from ``first_seed``; or, with ``stacks``, that many
    consecutive seeds from ``first_seed``, seed s having ``sizes[s % len(sizes)]`` boxes.
    Each mode's edges are compared with the reference (naive if run, else fast) and
    the reference's edges classified (:func:`classify_edges`). The schedule is planned
    on the fast mode's graph (or the first mode's), unless ``schedule`` is False.
    With ``optimal_time_limit_s`` > 0
    each stack's schedule is also compared with the best one the rules allow
    (:mod:`plan.optimal`).
    """
    run = list(modes) if modes is not None else (["naive", "fast"] if naive else ["fast"])
    unknown = [m for m in run if m not in MODES]
    if unknown or not run:
        raise ValueError(f"--modes: {', '.join(unknown) or 'none'} (modes: {', '.join(MODES)})")
    if stacks is not None:
        jobs = [(sizes[s % len(sizes)], s) for s in range(first_seed, first_seed + stacks)]
    else:
        jobs = [(n, first_seed + s) for n in sizes for s in range(seeds)]
    rows = []
    for n, seed in tqdm(jobs, desc="bench plan", disable=not progress or None):
        rows.append(_plan_row(n, seed, run, optimal_time_limit_s if schedule else None))
    return {"modes": run, "stacks": rows, "summary": _summary(rows, run)}


def _plan_row(
    n: int, seed: int, run: list[str], optimal_time_limit_s: float | None
) -> dict[str, Any]:
    """One stack: every mode's graph; the schedule unless ``optimal_time_limit_s`` is None."""
    scene = generate_scene(seed, n)
    cfg = PlanConfig()
    plan_mode = "fast" if "fast" in run else run[0]
    results: dict[str, BrgResult] = {}
    brg: Brg | None = None
    row: dict[str, Any] = {"boxes": n, "seed": seed}
    for mode in run:
        mode_cfg = replace(cfg.brg, mode=mode)
        try:
            if mode == plan_mode:
                brg = measure(scene, mode_cfg)
                results[mode] = brg.result
            else:
                results[mode] = compute_brg(scene, mode_cfg)
        except PlanError as e:  # a graph with a cycle of direct dependencies
            row.setdefault("errors", {})[mode] = str(e)
    ref = "naive" if "naive" in results else "fast" if "fast" in results else None
    reference = results[ref] if ref is not None else None
    classes = classify_edges(scene, reference) if reference is not None else None
    if classes is not None:
        row["reference"] = ref
        row["reference_edges"] = {k: sorted(v) for k, v in classes.items()}
    row["modes"] = {m: _mode_row(r, reference, classes) for m, r in results.items()}
    if "fast" in results:
        row["fast_s"] = round(results["fast"].seconds, 3)
    if "naive" in results and "fast" in results:
        slow, fast = results["naive"], results["fast"]
        row["naive_s"] = round(slow.seconds, 3)
        row["speedup"] = round(slow.seconds / fast.seconds, 2)
        row["fast_sim_s"] = round(fast.sim_seconds, 2)  # simulated seconds: no clock
        row["naive_sim_s"] = round(slow.sim_seconds, 2)
        row["identical_edges"] = slow.edges() == fast.edges()
        row["edges_only_naive"] = sorted(slow.edges() - fast.edges())
        row["edges_only_fast"] = sorted(fast.edges() - slow.edges())
    if brg is not None and optimal_time_limit_s is not None:
        row.update(_plan_columns(scene, cfg, brg, optimal_time_limit_s))
    return row


def _plan_columns(
    scene: Scene, cfg: PlanConfig, brg: Brg, optimal_time_limit_s: float
) -> dict[str, Any]:
    try:
        plan = plan_clearing(scene, cfg, brg)
    except PlanError as e:
        return {"plan_error": str(e)}
    clearing = plan.to_json()
    keys = (
        "makespan_s",
        "paper_allocation_makespan_s",
        "robot_only_s",
        "human_only_s",
        "ideal_parallel_s",
        "makespan_over_ideal",
        "makespan_over_human_only",
    )
    out: dict[str, Any] = {key: clearing[key] for key in keys}
    out["robot_boxes"] = len(clearing["robot_tasks"])
    if optimal_time_limit_s > 0:
        out.update(_optimum(scene, cfg, plan, optimal_time_limit_s))
    return out


#: A dependant that moved less than this (m) tilted or shifted but did not fall.
TILT_M = 0.03


def classify_edges(scene: Scene, reference: BrgResult) -> dict[str, set[tuple[int, int]]]:
    """The reference's edges as support, tilt or knock-on.

    For each removal, the boxes that moved and are linked to the removed box by a
    chain of contacts (in the repaired scene's geometry) through moved boxes are the
    group that lost its support: an edge to one of them is **support**, or **tilt**
    when the box moved less than :data:`TILT_M` (it tipped or shifted but did not
    fall). An edge to a moved box with no such chain is **knock-on** (a falling box
    hit it).
    """
    repaired, _ = repair_scene(scene)
    touching = StaticModel(repaired.shelf, bodies_of_scene(repaired), StaticsConfig()).touching
    moved: dict[int, set[int]] = {}
    for d, b in reference.edges():
        moved.setdefault(d, set()).add(b)
    out: dict[str, set[tuple[int, int]]] = {"support": set(), "tilt": set(), "knock_on": set()}
    for removed, boxes in moved.items():
        group: set[int] = set()
        frontier = touching.get(removed, set()) & boxes
        while frontier:
            group |= frontier
            frontier = {j for i in frontier for j in touching[i] & boxes} - group
        for b in boxes:
            e = (removed, b)
            if b not in group:
                out["knock_on"].add(e)
            elif reference.displacement_m.get(e, math.inf) < TILT_M:
                out["tilt"].add(e)
            else:
                out["support"].add(e)
    return out


def _mode_row(
    result: BrgResult,
    reference: BrgResult | None,
    classes: dict[str, set[tuple[int, int]]] | None,
) -> dict[str, Any]:
    edges = result.edges()
    row: dict[str, Any] = {
        "seconds": round(result.seconds, 4),
        "simulations": result.simulations,
        "edges": len(edges),
    }
    if result.simulated:
        row["simulated"] = {str(b): why for b, why in result.simulated.items()}
    if reference is None or classes is None:
        return row
    ref = reference.edges()
    row["only_reference"] = sorted(ref - edges)
    row["only_mode"] = sorted(edges - ref)  # cautious extras
    for kind, of_kind in classes.items():
        row[f"missed_{kind}"] = sorted(of_kind - edges)
    boxes = reference.dependencies.keys()
    falls_ref = {d for d, _ in ref}
    falls = {d for d, _ in edges}
    disagree = sorted(b for b in boxes if (b in falls_ref) != (b in falls))
    row["removals"] = len(boxes)
    row["falls_disagree"] = disagree
    return row


def _optimum(scene: Scene, cfg: PlanConfig, plan: Clearing, time_limit_s: float) -> dict[str, Any]:
    """The MILP optimum of the same time model and rules, beside the heuristic's makespan."""
    t0 = time.perf_counter()
    best = optimal_schedule(
        plan.brg.graph,
        scene,
        plan.robot_s,
        plan.human_s,
        min_gap_m=cfg.schedule.min_gap_m,
        time_limit_s=time_limit_s,
        incumbent=plan.schedule,
    )
    ours, opt_s = plan.schedule.makespan_s, best.schedule.makespan_s
    return {
        "optimal_s": round(opt_s, 2),
        "optimal_proven": best.proven,
        "optimal_solve_s": round(time.perf_counter() - t0, 2),
        "optimal_lower_bound_s": round(best.lower_bound_s, 2),
        "makespan_over_optimal": round(ours / opt_s, 3),
        "optimal_over_ideal": round(opt_s / plan.ideal_s, 3),
        "lower_bound_over_ideal": round(best.lower_bound_s / plan.ideal_s, 3),
    }


def _summary(rows: list[dict[str, Any]], run: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    planned = [r for r in rows if "makespan_over_human_only" in r]
    if planned:
        out["together_beats_person_alone"] = all(
            r["makespan_over_human_only"] < 1.0 for r in planned
        )
        out["worst_makespan_over_ideal"] = max(r["makespan_over_ideal"] for r in planned)
    if planned and "optimal_s" in planned[0]:
        out["worst_makespan_over_optimal"] = max(r["makespan_over_optimal"] for r in planned)
        out["worst_lower_bound_over_ideal"] = max(r["lower_bound_over_ideal"] for r in planned)
        out["all_optima_proven"] = all(r["optimal_proven"] for r in planned)
    if rows and "naive_s" in rows[0]:
        out["all_edges_identical"] = all(r["identical_edges"] for r in rows)
        for n in sorted({r["boxes"] for r in rows}):
            of_n = [r for r in rows if r["boxes"] == n]
            out[f"speedup_{n}"] = round(
                sum(r["naive_s"] for r in of_n) / sum(r["fast_s"] for r in of_n), 2
            )
            out[f"fast_s_{n}"] = round(max(r["fast_s"] for r in of_n), 3)
    out["modes"] = {m: _mode_summary(rows, m) for m in run}
    return out


def _mode_summary(rows: list[dict[str, Any]], mode: str) -> dict[str, Any]:
    """Per size: median and worst seconds, speed-up on naive; edge comparison totals."""
    done = [r for r in rows if mode in r["modes"]]
    out: dict[str, Any] = {
        "stacks": len(done),
        "errors": sum(mode in r.get("errors", {}) for r in rows),
    }
    for n in sorted({r["boxes"] for r in done}):
        of_n = [r["modes"][mode]["seconds"] for r in done if r["boxes"] == n]
        size: dict[str, Any] = {
            "median_s": round(statistics.median(of_n), 4),
            "max_s": round(max(of_n), 4),
        }
        naive = [r for r in done if r["boxes"] == n and "naive" in r["modes"]]
        if naive:
            size["speedup_on_naive"] = round(
                sum(r["modes"]["naive"]["seconds"] for r in naive)
                / sum(r["modes"][mode]["seconds"] for r in naive),
                1,
            )
        out[f"boxes_{n}"] = size
    compared = [r["modes"][mode] for r in done if "only_reference" in r["modes"][mode]]
    if compared:
        removals = sum(m["removals"] for m in compared)
        disagree = sum(len(m["falls_disagree"]) for m in compared)
        out["identical_to_reference"] = sum(
            not m["only_reference"] and not m["only_mode"] for m in compared
        )
        for key in ("missed_support", "missed_tilt", "missed_knock_on", "only_mode"):
            out[key] = sum(len(m[key]) for m in compared)
        out["falls_agree"] = round(1 - disagree / removals, 4) if removals else 1.0
        out["simulations"] = sum(m["simulations"] for m in compared)
    return out


def _execute_one(job: tuple[int, str, str]) -> dict[str, Any]:
    """Plan on the twin, execute in a separate ground-truth world; report collapses."""
    seed, removal, mode = job
    n = COLLAPSE_SIZES[seed % len(COLLAPSE_SIZES)]
    scene = generate_scene(seed, n)
    cfg = replace(BrgConfig(mode=mode), workers=1)
    try:
        brg = measure(scene, cfg)
        held = order_with_holds(scene, brg.graph, brg.graph.nodes, top_first(scene), cfg)
    except (PlanError, SceneError) as e:  # no plan: nothing is executed, and it is reported
        return {"seed": seed, "boxes": n, "removals": 0, "incidents": [], "no_plan": str(e)}
    order = list(held.order)
    # Each held box is held from its window's first removal until it is taken itself.
    hold_of = held_during(order, held.holds)
    incidents = []
    with Twin(scene, cfg.twin) as truth:
        for step, box in enumerate(order):
            out = truth.execute(
                box,
                extract=removal == "extract",
                max_s=cfg.max_s,
                threshold_m=cfg.move_threshold_m,
                hold=hold_of.get(box),
            )
            moved = out.moved(cfg.move_threshold_m)
            if moved:
                incidents.append({"step": step, "removed": box, "moved": moved})
    return {
        "seed": seed,
        "boxes": n,
        "removals": len(order),
        "incidents": incidents,
        "holds": [h.to_json() for h in held.holds],
    }


def bench_collapses(
    stacks: int,
    *,
    first_seed: int = 1000,
    removal: str = "vanish",
    mode: str = "fast",
    workers: int = 2,
    progress: bool = True,
) -> dict[str, Any]:
    """Execute the planned clearing order of each stack in the ground truth; count collapses.

    The order is planned on the BRG of ``mode``.
    """
    if stacks < 1:
        raise ValueError("--stacks must be >= 1")
    if mode not in MODES:
        raise ValueError(f"--mode {mode!r} is not one of {', '.join(MODES)}")
    t0 = time.perf_counter()
    jobs = [(first_seed + k, removal, mode) for k in range(stacks)]
    results: list[dict[str, Any]] = []
    with multiprocessing.get_context("fork").Pool(max(1, workers)) as pool:
        for r in tqdm(
            pool.imap(_execute_one, jobs),
            total=len(jobs),
            desc="bench collapses",
            disable=not progress or None,
        ):
            results.append(r)
    bad = [r for r in results if r["incidents"]]
    no_plan = [
        {"seed": r["seed"], "boxes": r["boxes"], "why": r["no_plan"]}
        for r in results
        if "no_plan" in r
    ]
    return {
        "stacks": stacks,
        "no_plan": no_plan,
        "with_holds": [{"seed": r["seed"], "holds": r["holds"]} for r in results if r.get("holds")],
        "removal": removal,
        "mode": mode,
        "removals": sum(r["removals"] for r in results),
        "collapses": sum(len(i["moved"]) for r in bad for i in r["incidents"]),
        "stacks_with_collapse": len(bad),
        "incidents": [
            {"seed": r["seed"], "boxes": r["boxes"], **i} for r in bad for i in r["incidents"]
        ],
        "seconds": round(time.perf_counter() - t0, 1),
    }
