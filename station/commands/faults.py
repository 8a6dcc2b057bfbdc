"""`shelfmate faults list` and `shelfmate faults run`: fault-injection campaigns."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any

from station.commands import SubParsers
from station.commands.demo import parse_seeds


def register(sub: SubParsers) -> None:
    f = sub.add_parser("faults", help="fault-injection campaigns on the simulated cell")
    fs = f.add_subparsers(dest="faults_command", required=True)
    ls = fs.add_parser("list", help="the fault classes: what each injects and proves")
    ls.add_argument("--json", action="store_true", help="print one JSON object")
    ls.set_defaults(func=run_list)
    r = fs.add_parser("run", help="run a campaign: classes x scenarios x seeds")
    r.add_argument("--classes", default="all", help="all, or a comma list (see faults list)")
    r.add_argument(
        "--scenarios",
        default="default",
        help="default (each class's first), all, or a comma list of extract,clear,assist",
    )
    r.add_argument("--seeds", default="0", help="A-B or a comma list (default 0)")
    r.add_argument(
        "--jobs", type=int, default=2, help="workers (processes, or Ray actors; default 2)"
    )
    r.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local: a process pool here; ray: a Ray cluster (started here unless --address)",
    )
    r.add_argument(
        "--address", default=None, help="join the Ray cluster at this address (ray backend)"
    )
    r.add_argument("--max-s", type=float, default=300.0, help="simulated seconds per run")
    r.add_argument("--out", default=None, help="write each run's MCAP log to this directory")
    r.add_argument(
        "--html", default=None, metavar="REPORT.html", help="also write the campaign's report"
    )
    r.add_argument("--json", action="store_true", help="print one JSON object")
    r.set_defaults(func=run_campaign_cmd)


def run_list(args: argparse.Namespace) -> dict[str, Any]:
    from station.faults.library import FAULTS

    classes = [fc.describe() for fc in FAULTS.values()]
    if not args.json:
        for c in classes:
            print(f"{c['name']} ({c['policy']}; {', '.join(c['scenarios'])})")
            print(f"  injects: {c['doc']}")
            print(f"  a safe run: {c['proves']}")
    return {"classes": classes}


def run_campaign_cmd(args: argparse.Namespace) -> dict[str, Any]:
    from tqdm import tqdm

    from station.faults.campaign import plan_jobs, run_campaign, summarize
    from station.faults.library import FAULTS

    names = list(FAULTS) if args.classes == "all" else [c for c in args.classes.split(",") if c]
    if args.jobs < 1 or args.max_s <= 0:
        raise ValueError("--jobs must be >= 1 and --max-s > 0")
    if args.address and args.backend != "ray":
        raise ValueError("--address needs --backend ray")
    jobs = plan_jobs(names, args.scenarios, parse_seeds(args.seeds))
    if not jobs:
        raise ValueError(f"no runs: none of {names} applies to the scenarios {args.scenarios!r}")
    with tqdm(total=len(jobs), desc="faults", disable=args.json or None) as bar:
        records = run_campaign(
            jobs,
            workers=args.jobs,
            max_s=args.max_s,
            log_dir=Path(args.out) if args.out else None,
            on_done=lambda _r: bar.update(1),
            backend=args.backend,
            address=args.address,
        )
    summary = summarize(records)
    if args.html:
        from station.faults.report import write_campaign_html

        command = shlex.join(["shelfmate", *sys.argv[1:]]) if sys.argv[1:] else ""
        write_campaign_html(args.html, records, summary, command=command)
    if not args.json:
        for name, s in summary.items():
            outcomes = ", ".join(f"{n} {o}" for o, n in s["outcomes"].items())
            print(
                f"{name}: {s['runs']} runs: {outcomes}; worst stop {s['max_ticks_to_stop']} "
                f"ticks; {s['motions_after_detection']} motions before a resume"
            )
            for b in s["bad"]:
                why = "; ".join(map(str, b["why"]))
                print(f"  {b['scenario']} seed {b['seed']}: {b['outcome']}: {why}")
    return {"summary": summary, "runs": records}
