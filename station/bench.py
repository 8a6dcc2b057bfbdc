"""Benchmarks behind `shelfmate bench ...`: everything compared side by side in one run."""

from __future__ import annotations

import multiprocessing
import time
from dataclasses import replace
from typing import Any

from tqdm import tqdm

from core.scene import Scene, SceneError
from plan.graph import PlanError, clearing_order, top_first
from plan.optimal import optimal_schedule
from plan.pipeline import Clearing, PlanConfig, measure, plan_clearing
from sim.brg import BrgConfig, compute_brg
from sim.generator import generate_scene
from sim.twin import Twin

COLLAPSE_SIZES = (5, 10, 15, 20, 25)


def bench_plan(
    sizes: list[int],
    seeds: int,
    *,
    naive: bool = True,
    optimal_time_limit_s: float = 30.0,
    progress: bool = True,
) -> dict[str, Any]:
    """BRG seconds (naive vs fast), edge identity, and the four makespans per stack.

    With ``optimal_time_limit_s`` > 0 each stack's schedule is also compared with the
    best one the rules allow (:mod:`plan.optimal`), which tells a heuristic falling
    short of T* from a shelf on which nothing can reach it.
    """
    rows = []
    jobs = [(n, s) for n in sizes for s in range(seeds)]
    for n, seed in tqdm(jobs, desc="bench plan", disable=not progress or None):
        scene = generate_scene(seed, n)
        cfg = PlanConfig()
        brg = measure(scene, cfg.brg)
        row: dict[str, Any] = {"boxes": n, "seed": seed, "fast_s": round(brg.result.seconds, 3)}
        if naive:
            slow = compute_brg(scene, replace(cfg.brg, mode="naive"))
            row["naive_s"] = round(slow.seconds, 3)
            row["speedup"] = round(slow.seconds / brg.result.seconds, 2)
            row["fast_sim_s"] = round(brg.result.sim_seconds, 2)  # simulated seconds: no clock
            row["naive_sim_s"] = round(slow.sim_seconds, 2)
            row["identical_edges"] = slow.edges() == brg.result.edges()
            row["edges_only_naive"] = sorted(slow.edges() - brg.result.edges())
            row["edges_only_fast"] = sorted(brg.result.edges() - slow.edges())
        plan = plan_clearing(scene, cfg, brg)
        clearing = plan.to_json()
        for key in (
            "makespan_s",
            "paper_allocation_makespan_s",
            "robot_only_s",
            "human_only_s",
            "ideal_parallel_s",
            "makespan_over_ideal",
            "makespan_over_human_only",
        ):
            row[key] = clearing[key]
        row["robot_boxes"] = len(clearing["robot_tasks"])
        if optimal_time_limit_s > 0:
            row.update(_optimum(scene, cfg, plan, optimal_time_limit_s))
        rows.append(row)
    return {"stacks": rows, "summary": _summary(rows)}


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


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {
        "together_beats_person_alone": all(r["makespan_over_human_only"] < 1.0 for r in rows),
        "worst_makespan_over_ideal": max(r["makespan_over_ideal"] for r in rows),
    }
    if rows and "optimal_s" in rows[0]:
        out["worst_makespan_over_optimal"] = max(r["makespan_over_optimal"] for r in rows)
        out["worst_lower_bound_over_ideal"] = max(r["lower_bound_over_ideal"] for r in rows)
        out["all_optima_proven"] = all(r["optimal_proven"] for r in rows)
    if rows and "naive_s" in rows[0]:
        out["all_edges_identical"] = all(r["identical_edges"] for r in rows)
        for n in sorted({r["boxes"] for r in rows}):
            of_n = [r for r in rows if r["boxes"] == n]
            out[f"speedup_{n}"] = round(
                sum(r["naive_s"] for r in of_n) / sum(r["fast_s"] for r in of_n), 2
            )
            out[f"fast_s_{n}"] = round(max(r["fast_s"] for r in of_n), 3)
    return out


def _execute_one(job: tuple[int, str]) -> dict[str, Any]:
    """Plan on the twin, execute in a separate ground-truth world; report collapses."""
    seed, removal = job
    n = COLLAPSE_SIZES[seed % len(COLLAPSE_SIZES)]
    scene = generate_scene(seed, n)
    cfg = replace(BrgConfig(), workers=1)
    try:
        brg = measure(scene, cfg)
        order = clearing_order(brg.graph, top_first(scene))
    except (PlanError, SceneError) as e:  # no plan: nothing is executed, and it is reported
        return {"seed": seed, "boxes": n, "removals": 0, "incidents": [], "no_plan": str(e)}
    incidents = []
    with Twin(scene, cfg.twin) as truth:
        for step, box in enumerate(order):
            out = truth.execute(
                box, extract=removal == "extract", max_s=cfg.max_s, threshold_m=cfg.move_threshold_m
            )
            moved = out.moved(cfg.move_threshold_m)
            if moved:
                incidents.append({"step": step, "removed": box, "moved": moved})
    return {"seed": seed, "boxes": n, "removals": len(order), "incidents": incidents}


def bench_collapses(
    stacks: int,
    *,
    first_seed: int = 1000,
    removal: str = "vanish",
    workers: int = 2,
    progress: bool = True,
) -> dict[str, Any]:
    """Execute the planned clearing order of each stack in the ground truth; count collapses."""
    if stacks < 1:
        raise ValueError("--stacks must be >= 1")
    t0 = time.perf_counter()
    jobs = [(first_seed + k, removal) for k in range(stacks)]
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
        "removal": removal,
        "removals": sum(r["removals"] for r in results),
        "collapses": sum(len(i["moved"]) for r in bad for i in r["incidents"]),
        "stacks_with_collapse": len(bad),
        "incidents": [
            {"seed": r["seed"], "boxes": r["boxes"], **i} for r in bad for i in r["incidents"]
        ],
        "seconds": round(time.perf_counter() - t0, 1),
    }
