"""The ``facl-nav`` command.

Each subcommand lives in the module that owns its job; this file only collects them.
A module contributes subcommands through a ``register(subparsers)`` function.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: Modules that contribute subcommands, in the order they appear in ``--help``.
COMMAND_MODULES = (
    "facl_nav.agents.commands",  # train, eval
    "facl_nav.bench.commands",  # bench
    "facl_nav.p2os.commands",  # p2os-sim, run
    "facl_nav.envs.commands",  # render
)


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="facl-nav", description="FACL navigation for the Pioneer P2-DX."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # the module itself is not there (yet)
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
