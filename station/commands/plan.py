"""`shelfmate plan` (safe sequence, supports, clearing schedule) and `shelfmate bench plan`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from station.commands import SubParsers, group


def register(sub: SubParsers) -> None:
    p = sub.add_parser("plan", help="BRG, safe sequence, support candidates or a clearing schedule")
    p.add_argument("scene", help="scene file (scene format v1)")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--target", type=int, help="box to extract")
    what.add_argument("--clear", action="store_true", help="plan clearing the whole shelf")
    p.add_argument(
        "--mode", choices=("fast", "naive", "extract", "robust"), default="fast", help="BRG mode"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_plan)

    b = group(sub, "bench", "benchmarks (measured side by side in one run)")
    bp = b.add_parser("plan", help="BRG naive vs fast, and the four makespans, on seeded stacks")
    bp.add_argument("--sizes", default="10,20,30,40", help="box counts (default 10,20,30,40)")
    bp.add_argument("--seeds", type=int, default=1, help="stacks per size (seeds 0..N-1)")
    bp.add_argument("--no-naive", action="store_true", help="skip the (slow) naive BRG")
    bp.add_argument(
        "--optimal-time-limit",
        type=float,
        default=30.0,
        metavar="S",
        help="seconds per stack for the MILP optimum of the schedule (0: skip it)",
    )
    bp.add_argument("--json", action="store_true", help="print one JSON object")
    bp.set_defaults(func=run_bench_plan)

    bc = b.add_parser("collapses", help="execute safe clearing orders in the ground-truth world")
    bc.add_argument("--stacks", type=int, default=500, help="number of seeded stacks")
    bc.add_argument("--first-seed", type=int, default=1000)
    bc.add_argument("--removal", choices=("vanish", "extract"), default="vanish")
    bc.add_argument("--workers", type=int, default=2)
    bc.add_argument("--json", action="store_true", help="print one JSON object")
    bc.set_defaults(func=run_bench_collapses)


def run_plan(args: argparse.Namespace) -> dict[str, Any]:
    from dataclasses import replace

    from core.scene import Scene
    from plan.pipeline import PlanConfig, plan_clearing, plan_target

    scene = Scene.load(Path(args.scene))
    cfg = PlanConfig()
    cfg = replace(cfg, brg=replace(cfg.brg, mode=args.mode))
    if args.clear:
        result = plan_clearing(scene, cfg).to_json()
        if not args.json:
            _print_clearing(result)
        return result
    if args.target not in scene.ids():
        raise ValueError(f"there is no box {args.target} in {args.scene} (boxes: {scene.ids()})")
    result = plan_target(scene, args.target, cfg)
    if not args.json:
        print(f"target: box {result['target']}")
        first = result["sequence"][:-1] or "nothing"
        print(f"remove first, in this order: {first}, then box {args.target}")
        print(f"support candidates (simulated holds): {result['support_candidates']}")
        print(f"support candidates (paper's Algorithm 4): {result['paper_support_candidates']}")
        print(
            f"BRG ({result['mode']}) {result['brg_seconds']:.2f} s, plan {result['seconds']:.2f} s"
        )
    return result


def _print_clearing(r: dict[str, Any]) -> None:
    print(f"clearing order: {r['sequence']}")
    print(f"robot: {r['robot_tasks']}")
    print(f"person: {r['human_tasks']}")
    print(f"makespan {r['makespan_s']:.1f} s")
    print(f"  paper's allocation {r['paper_allocation_makespan_s']:.1f} s")
    print(f"  robot alone {r['robot_only_s']:.1f} s, person alone {r['human_only_s']:.1f} s")
    print(f"  ideal parallel bound T* {r['ideal_parallel_s']:.1f} s")


def run_bench_plan(args: argparse.Namespace) -> dict[str, Any]:
    from station.bench import bench_plan

    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    if args.optimal_time_limit < 0:
        raise ValueError(f"--optimal-time-limit must be >= 0, got {args.optimal_time_limit}")
    result = bench_plan(
        sizes,
        args.seeds,
        naive=not args.no_naive,
        optimal_time_limit_s=args.optimal_time_limit,
        progress=True,
    )
    if not args.json:
        for row in result["stacks"]:
            print(_bench_line(row))
        print(f"summary: {result['summary']}")
    return result


def run_bench_collapses(args: argparse.Namespace) -> dict[str, Any]:
    from station.bench import bench_collapses

    result = bench_collapses(
        args.stacks,
        first_seed=args.first_seed,
        removal=args.removal,
        workers=args.workers,
        progress=True,
    )
    if not args.json:
        print(
            f"{result['stacks']} stacks, {result['removals']} removals ({args.removal}): "
            f"{result['collapses']} collapses in {result['stacks_with_collapse']} stacks, "
            f"{len(result['no_plan'])} stacks without a plan"
        )
    return result


def _bench_line(row: dict[str, Any]) -> str:
    line = f"{row['boxes']:>2} boxes seed {row['seed']}: BRG fast {row['fast_s']:.2f} s"
    if row.get("naive_s") is not None:
        line += f", naive {row['naive_s']:.2f} s ({row['speedup']:.1f}x"
        line += f", identical edges: {row['identical_edges']})"
    line += f"; makespan {row['makespan_s']:.1f} s = {row['makespan_over_ideal']:.2f} T*"
    line += f" = {row['makespan_over_human_only']:.2f} x person alone"
    line += (
        f" (paper {row['paper_allocation_makespan_s']:.1f} s, robot {row['robot_only_s']:.1f} s)"
    )
    if "optimal_s" in row:
        proven = "optimum" if row["optimal_proven"] else "best found"
        line += f"; {proven} {row['optimal_s']:.1f} s = {row['optimal_over_ideal']:.2f} T*"
    return line
