"""Subcommands of `shelfmate`: one module per command group, each with ``register(subparsers)``.

``station.cli`` discovers every module here, so a new command group is a new
file. A command's handler returns a dict (printed as JSON with ``--json``) and
raises a typed error on bad input (printed as one line, exit status 2).
"""
