"""The `ratess` command line: a thin layer over library functions.

Every subcommand module exposes ``register(subparsers)`` which adds its parser and sets
``func`` to a function taking the parsed namespace and returning an exit code.  Errors
that a user can cause (:class:`ratess.RatessError`) become one line on stderr and exit
code 2; nothing else is caught here, so a real bug still shows its traceback.  Ctrl-C
is exit code 130.  ``-v`` / ``-vv`` (before or after the subcommand) shows the library's
log (logger "ratess") at INFO / DEBUG on stderr; ``-q`` hides progress bars.
"""
from __future__ import annotations

import argparse
import logging
import os
import sys

from ratess.errors import RatessError

EXIT_OK = 0
EXIT_VERIFY_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_LIMIT = 3  # a file hit --timeout or --max-memory
EXIT_INTERRUPTED = 130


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
    for p in [parser, *sub.choices.values()]:
        _add_common(p, top=p is parser)
    return parser


def _add_common(p: argparse.ArgumentParser, top: bool) -> None:
    """-v/-q on the main parser and on every subcommand (SUPPRESS: a subcommand's
    default does not override what was given before it)."""
    kw = {} if top else {"default": argparse.SUPPRESS}
    have = p._option_string_actions  # a subcommand may define its own -v / -q: keep them
    if not {"-v", "--verbose"} & set(have):
        p.add_argument("-v", "--verbose", action="count", help="log to stderr (-v INFO, -vv DEBUG)",
                       **({"default": 0} if top else kw))
    if not {"-q", "--quiet"} & set(have):
        p.add_argument("-q", "--quiet", action="store_true", help="no progress bars", **kw)


def _setup_logging(verbose: int) -> None:
    logger = logging.getLogger("ratess")
    for h in list(logger.handlers):
        if getattr(h, "_ratess_cli", False):
            logger.removeHandler(h)
    if verbose <= 0:
        logger.setLevel(logging.NOTSET)
        return
    h = logging.StreamHandler(sys.stderr)
    h._ratess_cli = True
    h.setFormatter(logging.Formatter("ratess: %(levelname)s: %(name)s: %(message)s"))
    logger.addHandler(h)
    logger.setLevel(logging.INFO if verbose == 1 else logging.DEBUG)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _setup_logging(int(getattr(args, "verbose", 0) or 0))
    try:
        return int(args.func(args))
    except RatessError as exc:
        print(f"ratess: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("ratess: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader of stdout went away (`ratess info ... | head`): not an error; point
        # stdout at /dev/null so that the interpreter's final flush does not fail again
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
