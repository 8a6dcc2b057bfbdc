"""The `shelfmate` command line.

Every command that produces data takes ``--json`` (one JSON object on stdout and
nothing else); bad input exits with status 2 and a one-line message on stderr.
Command groups live in :mod:`station.commands`, one module each.
"""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import sys
from collections.abc import Callable, Sequence
from typing import Any

import station.commands
from core.scene import SceneError
from hal.errors import HalError
from interaction.errors import InteractionError
from perception.errors import PerceptionError
from plan.graph import PlanError


class UsageError(ValueError):
    """Bad command-line input; printed as one line."""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="shelfmate", description="Human-robot collaborative shelf picking."
    )
    sub = p.add_subparsers(dest="command", required=True)
    for info in sorted(pkgutil.iter_modules(station.commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"station.commands.{info.name}")
        module.register(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    func: Callable[[argparse.Namespace], dict[str, Any]] = args.func
    try:
        result = func(args)
    except (
        SceneError,
        HalError,
        PlanError,
        PerceptionError,
        InteractionError,
        ValueError,
        OSError,
        KeyError,
    ) as e:
        message = e.args[0] if isinstance(e, KeyError) and e.args else e
        print(f"shelfmate {args.command}: {message}", file=sys.stderr)
        return 2
    if getattr(args, "json", False):
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
