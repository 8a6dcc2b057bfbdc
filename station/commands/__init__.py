"""Subcommands of `shelfmate`: one module per command group, each with ``register(subparsers)``.

``station.cli`` discovers every module here, so a new command group is a new
file. A command's handler returns a dict (printed as JSON with ``--json``) and
raises a typed error on bad input (printed as one line, exit status 2).
Commands that several modules extend (``bench ...``) are made with :func:`group`.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    SubParsers = argparse._SubParsersAction[argparse.ArgumentParser]
else:  # not subscriptable at run time before Python 3.12
    SubParsers = argparse._SubParsersAction


def group(sub: SubParsers, name: str, help_text: str) -> SubParsers:
    """The sub-subcommands of ``shelfmate NAME``, created by the first module that asks."""
    if name in sub.choices:
        parser = sub.choices[name]
    else:
        parser = sub.add_parser(name, help=help_text)
        parser.set_defaults(_group=parser.add_subparsers(dest=f"{name}_target", required=True))
    action: SubParsers = parser.get_default("_group")
    return action
