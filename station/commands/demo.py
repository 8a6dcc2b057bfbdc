"""`shelfmate demo` (the paper's three scenarios on the simulated cell) and `eval demo`."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

from station.commands import SubParsers, group

SEGMENTERS = ("auto", "yolo", "geometric")


def _perceiver(kind: str) -> Any:
    from perception.perceive import Perceiver, PerceptionConfig
    from perception.segment import SegmenterConfig

    return Perceiver(PerceptionConfig(segmenter=SegmenterConfig(kind=kind)))  # type: ignore[arg-type]


def register(sub: SubParsers) -> None:
    d = sub.add_parser("demo", help="run a collaborative scenario on the simulated cell")
    d.add_argument(
        "--scenario",
        choices=("extract", "clear", "assist", "all"),
        default="all",
        help="which scenario (default: all three, one after the other)",
    )
    d.add_argument("--seed", type=int, default=0, help="scenario seed (default 0)")
    d.add_argument("--boxes", type=int, default=10, help="boxes on the shelf (default 10)")
    d.add_argument(
        "--no-compare",
        action="store_true",
        help="clear: skip the robot-only and human-only runs of the same seed",
    )
    d.add_argument(
        "--log",
        default=None,
        help="record to this MCAP file (with --scenario all: one file per scenario, "
        "FILE-extract.mcap, ...)",
    )
    d.add_argument(
        "--foxglove-live",
        type=int,
        nargs="?",
        const=8765,
        default=None,
        metavar="PORT",
        help="also serve the channels live to Foxglove on ws://127.0.0.1:PORT (default 8765); "
        "the run then keeps to the wall clock",
    )
    d.add_argument(
        "--segmenter",
        choices=SEGMENTERS,
        default="auto",
        help="perception's segmenter (default auto: YOLO, else the geometric one)",
    )
    d.add_argument(
        "--arm",
        choices=("sim", "doosan"),
        default="sim",
        help="sim: the simulated arm; doosan: the Doosan driver and the shipped DRL program "
        "on an emulated controller that moves the simulated arm (wall clock: real time)",
    )
    d.add_argument("--json", action="store_true", help="print one JSON object")
    d.set_defaults(func=run_demo_cmd)

    e = group(sub, "eval", "evaluations against the issue targets")
    ed = e.add_parser("demo", help="success rate of the scenarios over many seeds")
    ed.add_argument("--scenarios", default="extract,clear,assist")
    ed.add_argument("--seeds", default="0-49", help="seed range A-B or list (default 0-49)")
    ed.add_argument("--boxes", type=int, default=10)
    ed.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ed.add_argument("--segmenter", choices=SEGMENTERS, default="auto")
    ed.add_argument(
        "--no-compare",
        action="store_true",
        help="clear: skip the robot-only and human-only runs (no speed comparison)",
    )
    ed.add_argument("--json", action="store_true", help="print one JSON object")
    ed.add_argument("--worker", default="", help=argparse.SUPPRESS)
    ed.set_defaults(func=run_eval_demo)


def parse_seeds(text: str) -> list[int]:
    try:
        if "-" in text:
            a, b = (int(v) for v in text.split("-", 1))
            return list(range(a, b + 1))
        return [int(v) for v in text.split(",") if v]
    except ValueError as e:
        raise ValueError(f"--seeds must be A-B or a comma list, got {text!r}") from e


def run_demo_cmd(args: argparse.Namespace) -> dict[str, Any]:
    from station.scenarios import SCENARIOS

    names = list(SCENARIOS) if args.scenario == "all" else [args.scenario]
    perceiver = _perceiver(args.segmenter)
    live = None
    if args.foxglove_live is not None:
        from logbook.live import LiveView

        live = LiveView(args.foxglove_live)
        if not args.json:
            print(f"live view: ws://127.0.0.1:{live.port} (Foxglove: Open connection)")
    try:
        results = _run_all(args, names, perceiver, live)
    finally:
        if live is not None:
            live.close()
    if len(results) == 1:
        return results[0]
    return {"scenarios": results}


def _run_all(
    args: argparse.Namespace, names: list[str], perceiver: Any, live: Any
) -> list[dict[str, Any]]:
    from station.scenarios import make_scenario, run_demo

    results = []
    for name in names:
        if not args.json:
            sc = make_scenario(name, args.seed, boxes=args.boxes)
            print(f"== {name} (seed {args.seed}): {sc.describe}")
        r = run_demo(
            name,
            args.seed,
            perceiver=perceiver,
            compare=not args.no_compare,
            boxes=args.boxes,
            log=_log_path(args.log, name, len(names) > 1),
            live=live,
            arm=args.arm,
        )
        if not args.json:
            _print_result(r.to_json())
        results.append(r.to_json())
    return results


def _log_path(log: str | None, name: str, several: bool) -> Path | None:
    if log is None:
        return None
    p = Path(log)
    if p.suffix != ".mcap":
        raise ValueError(f"--log must name an .mcap file, got {log!r}")
    return p.with_name(f"{p.stem}-{name}.mcap") if several else p


def _print_result(r: dict[str, Any]) -> None:
    for text in r["heard"]:
        print(f'  person: "{text}"')
    for text in r["said"]:
        print(f'  robot:  "{text}"')
    for w in r["work"]:
        if w["outcome"] == "done":
            who = "robot " if w["agent"] == "robot" else "person"
            print(
                f"  {who} {w['action']:7s} box {w['box']:2d}  "
                f"{w['start_s']:6.1f} - {w['end_s']:6.1f} s"
            )
    verdict = "SUCCESS" if r["success"] else f"FAILED ({r['reason'] or 'see above'})"
    print(
        f"  {verdict}: {r['collapses']} collapses; boxes robot {r['boxes']['robot']}, "
        f"person {r['boxes']['human']}; {r['questions_asked']} questions; "
        f"{r['makespan_s']:.1f} s from request to done"
    )
    failed = r.get("comparison_failed", {})
    if r["robot_only_s"] is not None or r["human_only_s"] is not None or failed:
        parts = []
        for who, key in (("robot", "robot"), ("person", "human")):
            t = r[f"{key}_only_s"]
            why = f" ({failed[key]})" if key in failed else ""
            parts.append(f"{who} alone " + (f"{t:.1f} s" if t is not None else "failed") + why)
        print("  same shelf: " + ", ".join(parts))
    print(f"  {r['ticks']} ticks at 10 Hz, p99 tick {r['tick_p99_ms']:.1f} ms")
    if r.get("log"):
        print(f"  log: {r['log']}")


_PERCEIVER: Any = None


def _run_workers(
    jobs: list[str], n: int, args: argparse.Namespace, *, progress: bool
) -> list[dict[str, Any]]:
    """Run the jobs in ``n`` worker processes (each loads the model once).

    Each worker's output is read by its own thread: read one after the other, a
    worker whose pipe filled up would wait for the one before it to finish.
    """
    from tqdm import tqdm

    chunks = [jobs[i::n] for i in range(n) if jobs[i::n]]
    flags = ["--no-compare"] if args.no_compare else []
    procs = [
        subprocess.Popen(
            [
                *(sys.executable, "-m", "station.cli", "eval", "demo"),
                *("--boxes", str(args.boxes), "--segmenter", args.segmenter, *flags),
                *("--worker", ",".join(chunk), "--json"),
            ],
            stdout=subprocess.PIPE,
            text=True,
        )
        for chunk in chunks
    ]
    rows: list[dict[str, Any]] = []
    lock = threading.Lock()
    with tqdm(total=len(jobs), desc="eval demo", disable=not progress or None) as bar:

        def drain(p: subprocess.Popen[str]) -> None:
            assert p.stdout is not None
            for line in p.stdout:
                if line.startswith("{") and '"scenario"' in line:
                    with lock:
                        rows.append(json.loads(line))
                        bar.update(1)
            p.wait()

        readers = [threading.Thread(target=drain, args=(p,), daemon=True) for p in procs]
        for t in readers:
            t.start()
        for t in readers:
            t.join()
    order = {job: i for i, job in enumerate(jobs)}
    return sorted(rows, key=lambda r: order.get(f"{r['scenario']}:{r['seed']}", len(order)))


def _one(job: tuple[str, int, int], segmenter: str, *, compare: bool) -> dict[str, Any]:
    from station.scenarios import run_demo

    global _PERCEIVER  # noqa: PLW0603 - one model per worker process
    if _PERCEIVER is None:
        _PERCEIVER = _perceiver(segmenter)
    name, seed, boxes = job
    try:
        r = run_demo(name, seed, perceiver=_PERCEIVER, boxes=boxes, compare=compare).to_json()
    except Exception as e:  # noqa: BLE001 - a crash is a failed seed, reported with its reason
        return {
            "scenario": name,
            "seed": seed,
            "success": False,
            "collapses": 0,
            "reason": f"crashed: {type(e).__name__}: {e}",
            "tick_p99_ms": 0.0,
            "makespan_s": 0.0,
            "robot_only_s": None,
            "human_only_s": None,
        }
    row = {k: v for k, v in r.items() if k not in ("said", "heard", "work")}
    # Boxes held while others were taken (outside assist: boxes that hold each other up).
    row["holds"] = [w["box"] for w in r["work"] if w["action"] == "hold" and w["outcome"] == "done"]
    return row


def run_eval_demo(args: argparse.Namespace) -> dict[str, Any]:
    names = [n for n in args.scenarios.split(",") if n]
    jobs = [f"{n}:{s}" for n in names for s in parse_seeds(args.seeds)]
    if args.worker:  # a worker process: run these jobs here, one JSON line each
        for job in args.worker.split(","):
            name, seed = job.split(":")
            row = _one((name, int(seed), args.boxes), args.segmenter, compare=not args.no_compare)
            print(json.dumps(row), flush=True)
        return {}
    rows = _run_workers(jobs, max(1, args.jobs), args, progress=not args.json)
    summary: dict[str, Any] = {}
    for n in names:
        rs = [r for r in rows if r["scenario"] == n]
        ok = [r for r in rs if r["success"]]
        entry: dict[str, Any] = {
            "runs": len(rs),
            "success_rate": round(len(ok) / len(rs), 3) if rs else 0.0,
            "collapses": sum(r["collapses"] for r in rs),
            "tick_p99_ms_max": round(max((r["tick_p99_ms"] for r in rs), default=0.0), 2),
            "failed": [{"seed": r["seed"], "reason": r["reason"]} for r in rs if not r["success"]],
        }
        if n != "assist":  # assist holds a box by design; elsewhere a hold means a cycle
            # Seeds whose shelf needed a box held while others were taken.
            entry["held"] = {str(r["seed"]): r["holds"] for r in rs if r.get("holds")}
        if n == "clear" and not args.no_compare:
            pairs = [r for r in rs if r["human_only_s"]]
            # A failed run ended early: its makespan says nothing about speed.
            done = [r for r in pairs if r["success"]]
            wins = [r for r in done if r["makespan_s"] < r["human_only_s"]]
            entry["beats_human_only"] = f"{len(wins)}/{len(pairs)}"
            # Seeds the person alone could not clear (e.g. two boxes that hold each
            # other up need a hand): not in the ratio, listed.
            entry["person_alone_failed"] = [
                r["seed"] for r in rs if "human" in r.get("comparison_failed", {})
            ]
            if done:
                ratios = sorted(r["makespan_s"] / r["human_only_s"] for r in done)
                entry["makespan_over_human_only_median"] = round(ratios[len(ratios) // 2], 3)
                entry["makespan_over_human_only_max"] = round(ratios[-1], 3)
        summary[n] = entry
    if not args.json:
        for n, e in summary.items():
            line = (
                f"{n}: {e['success_rate'] * 100:.0f}% of {e['runs']} seeds, "
                f"{e['collapses']} collapses, worst tick p99 {e['tick_p99_ms_max']} ms"
            )
            if "beats_human_only" in e:
                ratio = e.get("makespan_over_human_only_median")
                line += f"; beats human-only on {e['beats_human_only']} (median ratio {ratio})"
                if e["person_alone_failed"]:
                    seeds = ", ".join(str(s) for s in e["person_alone_failed"])
                    line += f"; the person alone could not clear seeds {seeds}"
            print(line)
            if e.get("held"):
                held = ", ".join(
                    f"{s} (box {', '.join(map(str, b))})" for s, b in e["held"].items()
                )
                print(f"  held a box on seeds {held}")
            for f in e["failed"]:
                print(f"  seed {f['seed']}: {f['reason']}")
    return {"summary": summary, "runs": rows}
