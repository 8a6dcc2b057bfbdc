"""`shelfmate replay LOG`: run the tree again on a recorded shift and compare decisions."""

from __future__ import annotations

import argparse
from typing import Any

from station.commands import SubParsers


def register(sub: SubParsers) -> None:
    r = sub.add_parser("replay", help="run the tree again on a recorded shift's inputs")
    r.add_argument("log", help="MCAP log of one scenario (a segment, or its stem)")
    r.add_argument("--json", action="store_true", help="print one JSON object")
    r.set_defaults(func=run_replay)


def run_replay(args: argparse.Namespace) -> dict[str, Any]:
    from station.replay import replay

    result = replay(args.log)
    if not args.json:
        print(
            f"{result['ticks']} ticks replayed; {result['matching']} of "
            f"{max(result['decisions_recorded'], result['decisions_replayed'])} decisions "
            f"reproduced ({result['reproduced'] * 100:.1f}%)"
        )
        d = result["first_divergence"]
        if d is not None:
            print(f"first divergence at decision {d['index']}:")
            print(f"  recorded: {d['recorded']}")
            print(f"  replayed: {d['replayed']}")
        if not result["log_complete"]:
            print("(the log is truncated: replayed up to its last tick)")
    return result
