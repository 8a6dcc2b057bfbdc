"""`shelfmate plan` (safe sequence, supports, clearing schedule) and `shelfmate bench plan`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from station.commands import SubParsers, group

#: sim.brg.MODES, spelled out so that the CLI starts without importing the physics.
BRG_MODES = ("fast", "naive", "extract", "robust", "static", "hybrid", "robust-static")


def register(sub: SubParsers) -> None:
    p = sub.add_parser("plan", help="BRG, safe sequence, support candidates or a clearing schedule")
    p.add_argument("scene", help="scene file (scene format v1)")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--target", type=int, help="box to extract")
    what.add_argument("--clear", action="store_true", help="plan clearing the whole shelf")
    p.add_argument("--mode", choices=BRG_MODES, default="fast", help="BRG mode")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_plan)

    b = group(sub, "bench", "benchmarks (measured side by side in one run)")
    bp = b.add_parser(
        "plan", help="BRG modes against naive, and the four makespans, on seeded stacks"
    )
    bp.add_argument("--sizes", default="10,20,30,40", help="box counts (default 10,20,30,40)")
    bp.add_argument(
        "--seeds", type=int, default=1, help="stacks per size (seeds from --first-seed)"
    )
    bp.add_argument("--first-seed", type=int, default=0, help="the first stack's seed (default 0)")
    bp.add_argument(
        "--stacks",
        type=int,
        default=None,
        metavar="N",
        help="N consecutive seeds instead, seed s with the (s mod len)-th of --sizes boxes",
    )
    bp.add_argument(
        "--modes",
        default="naive,fast",
        help="BRG modes to compare (naive, or else fast, is the reference): "
        + ", ".join(BRG_MODES),
    )
    bp.add_argument("--no-naive", action="store_true", help="skip the (slow) naive BRG")
    bp.add_argument(
        "--no-schedule", action="store_true", help="compare the graphs only (no schedules)"
    )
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
    bc.add_argument("--mode", choices=BRG_MODES, default="fast", help="BRG mode the plans use")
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
        print(f"remove first, in this order: {first}, then box {result['sequence'][-1]}")
        for h in result["holds"]:
            print(f"hold box {h['box']} while the rest of boxes {h['group']} come off")
        print(f"support candidates (simulated holds): {result['support_candidates']}")
        print(f"support candidates (paper's Algorithm 4): {result['paper_support_candidates']}")
        print(
            f"BRG ({result['mode']}) {result['brg_seconds']:.2f} s, plan {result['seconds']:.2f} s"
        )
    return result


def _print_clearing(r: dict[str, Any]) -> None:
    print(f"clearing order: {r['sequence']}")
    for h in r["holds"]:
        who = "the robot" if h["holder"] == "robot" else "the person"
        print(f"{who} holds box {h['box']} while boxes {h['window']} come off")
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
    if args.stacks is not None and args.stacks < 1:
        raise ValueError(f"--stacks must be >= 1, got {args.stacks}")
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    if args.no_naive:
        modes = [m for m in modes if m != "naive"]
    result = bench_plan(
        sizes,
        args.seeds,
        modes=modes,
        first_seed=args.first_seed,
        stacks=args.stacks,
        optimal_time_limit_s=args.optimal_time_limit,
        schedule=not args.no_schedule,
        progress=True,
    )
    if not args.json:
        for row in result["stacks"]:
            print(_bench_line(row))
            for mode, m in row["modes"].items():
                print(_mode_line(mode, m))
        print(f"summary: {result['summary']}")
    return result


def run_bench_collapses(args: argparse.Namespace) -> dict[str, Any]:
    from station.bench import bench_collapses

    result = bench_collapses(
        args.stacks,
        first_seed=args.first_seed,
        removal=args.removal,
        mode=args.mode,
        workers=args.workers,
        progress=True,
    )
    if not args.json:
        print(
            f"{result['stacks']} stacks, {result['removals']} removals ({args.removal}): "
            f"{result['collapses']} collapses in {result['stacks_with_collapse']} stacks, "
            f"{len(result['no_plan'])} stacks without a plan, "
            f"{len(result['with_holds'])} cleared with a hold"
        )
    return result


def _mode_line(mode: str, m: dict[str, Any]) -> str:
    line = f"    {mode:>13}: {m['seconds'] * 1000:8.1f} ms, {m['edges']} edges"
    if m["simulations"]:
        line += f", {m['simulations']} removals simulated"
    if "only_reference" in m:
        line += (
            f"; vs reference: {len(m['only_reference'])} missing"
            f" (support {len(m['missed_support'])}, tilt {len(m['missed_tilt'])},"
            f" knock-on {len(m['missed_knock_on'])}), {len(m['only_mode'])} extra,"
            f" falls disagree on {len(m['falls_disagree'])} of {m['removals']} removals"
        )
    return line


def _bench_line(row: dict[str, Any]) -> str:
    line = f"{row['boxes']:>2} boxes seed {row['seed']}:"
    if "fast_s" in row:
        line += f" BRG fast {row['fast_s']:.2f} s"
    if row.get("naive_s") is not None:
        line += f", naive {row['naive_s']:.2f} s ({row['speedup']:.1f}x"
        line += f", identical edges: {row['identical_edges']})"
    if "plan_error" in row:
        return line + f"; no plan: {row['plan_error']}"
    if "makespan_s" not in row:
        return line
    line += f"; makespan {row['makespan_s']:.1f} s = {row['makespan_over_ideal']:.2f} T*"
    line += f" = {row['makespan_over_human_only']:.2f} x person alone"
    line += (
        f" (paper {row['paper_allocation_makespan_s']:.1f} s, robot {row['robot_only_s']:.1f} s)"
    )
    if "optimal_s" in row:
        proven = "optimum" if row["optimal_proven"] else "best found"
        line += f"; {proven} {row['optimal_s']:.1f} s = {row['optimal_over_ideal']:.2f} T*"
    return line
