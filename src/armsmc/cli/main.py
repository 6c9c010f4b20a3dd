"""The ``armsmc`` command line: the parser of every command and the entry point.

Exit codes: 0 success, 1 a check that failed (``--check``, ``audit --strict``), 2 bad input
(one line on stderr, no traceback; ``--debug`` shows it). One module per command
(:data:`COMMANDS`); the shared options are in :mod:`.scenario`, the shared helpers in
:mod:`.common`.
"""

from __future__ import annotations

import argparse
import sys
import traceback
import warnings

from .. import __version__
from ..errors import ArmsmcError, ArmsmcNote
from .common import EXIT_BAD_INPUT, _Parser

#: One module per command, in the order of ``armsmc --help``: ``register_cli(sub)`` adds
#: its parser and sets ``func`` (the shared options are :mod:`.scenario`'s).
COMMANDS = (
    "derive",
    "codegen",
    "export",
    "simulate",
    "audit",
    "tune",
    "campaign",
    "reproduce",
    "bench",
    "cache",
)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (exposed for tests and documentation)."""
    parser = _Parser(
        prog="armsmc",
        description="Derive, verify and tune sliding-mode controllers for robot arms.",
    )
    parser.add_argument("--version", action="version", version=f"armsmc {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    import importlib

    for name in COMMANDS:
        importlib.import_module(f"armsmc.cli.{name}").register_cli(sub)
    return parser


def _show_note(message, category, filename, lineno, file=None, line=None) -> None:
    """armsmc's notes (:class:`~armsmc.errors.ArmsmcNote`: an arm file read in a stated way,
    a derivation not cached) as one line on stderr; other warnings as Python shows them."""
    if issubclass(category, ArmsmcNote):
        print(f"armsmc: note: {message}", file=sys.stderr if file is None else file)
    else:
        _SHOW_WARNING(message, category, filename, lineno, file, line)


_SHOW_WARNING = warnings.showwarning


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``armsmc`` console script; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    warnings.showwarning = _show_note
    debug = "--debug" in argv
    if debug:  # accepted anywhere on the line, before or after the subcommand
        argv = [a for a in argv if a != "--debug"]
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return EXIT_BAD_INPUT
        return int(args.func(args) or 0)
    except ArmsmcError as exc:
        if debug:
            traceback.print_exc()
        print(f"armsmc: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        # Unreadable or unwritable paths.
        if debug:
            traceback.print_exc()
        print(f"armsmc: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("armsmc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
