"""The `ratess` command line: a thin layer over library functions.

Every subcommand module exposes ``register(subparsers)`` which adds its parser and sets
``func`` to a function taking the parsed namespace and returning an exit code.  Errors
that a user can cause (:class:`ratess.RatessError`) become one line on stderr and exit
code 2; nothing else is caught here, so a real bug still shows its traceback.
"""
from __future__ import annotations

import argparse
import sys

from ratess.errors import RatessError

EXIT_OK = 0
EXIT_VERIFY_FAILED = 1
EXIT_BAD_INPUT = 2


def build_parser() -> argparse.ArgumentParser:
    from . import check, info, mesh, paper

    parser = argparse.ArgumentParser(
        prog="ratess",
        description="STEP to watertight meshes within a guaranteed absolute tolerance.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in (mesh, info, check, paper):
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except RatessError as exc:
        print(f"ratess: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
