"""The `shelfmate` command line.

Every command that produces data takes ``--json`` (one JSON object on stdout and
nothing else); bad input exits non-zero with a one-line message on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from hal.errors import HalError
from sim.scene import SceneError


class UsageError(Exception):
    """Bad command-line input; printed as one line."""


def _cmd_world(args: argparse.Namespace) -> dict[str, Any]:
    from station.world import write_world

    result = write_world(
        seed=args.seed,
        n_boxes=args.boxes,
        out=Path(args.out),
        png=Path(args.png) if args.png else None,
    )
    if not args.json:
        print(f"scene: {result['scene']}")
        if result.get("png"):
            print(f"image: {result['png']}")
        print(
            f"{result['boxes']} boxes, seed {result['seed']}, settled and checked "
            f"(no floating, no interpenetration) in {result['seconds']:.2f} s"
        )
    return result


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="shelfmate", description="Human-robot collaborative shelf picking."
    )
    sub = p.add_subparsers(dest="command", required=True)
    w = sub.add_parser("world", help="generate a settled, seeded stack and render it")
    w.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    w.add_argument("--boxes", type=int, default=12, help="number of boxes, 1-40 (default 12)")
    w.add_argument("--out", default="out/scene.json", help="scene file to write")
    w.add_argument("--png", default=None, help="also write the simulated camera's colour image")
    w.add_argument("--json", action="store_true", help="print one JSON object")
    w.set_defaults(func=_cmd_world)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    func: Callable[[argparse.Namespace], dict[str, Any]] = args.func
    try:
        result = func(args)
    except (UsageError, SceneError, HalError, ValueError, OSError) as e:
        print(f"shelfmate {args.command}: {e}", file=sys.stderr)
        return 2
    if getattr(args, "json", False):
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
