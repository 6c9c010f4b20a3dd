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
from ..limits import MEMORY_ENV, set_memory_limit
from .common import EXIT_BAD_INPUT, UsageError, _Parser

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
    parser.add_argument(
        "--memory-limit",
        metavar="GB",
        help="refuse requests whose estimated memory exceeds this many GB (default: the "
        f"memory available; also {MEMORY_ENV}=GB); accepted anywhere on the line",
    )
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
        argv = _memory_limit(argv)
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
    except MemoryError:  # last resort: a request the estimates (armsmc.limits) did not foresee
        if debug:
            traceback.print_exc()
        print(
            "armsmc: error: out of memory; ask for less (fewer steps, wolves, runs, samples or "
            "boxes) or run on a machine with more memory",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    except RecursionError:  # last resort: an input nested deeper than any reader expected
        if debug:
            traceback.print_exc()
        print(
            "armsmc: error: an input is nested too deeply to be read (a JSON or TOML file, or "
            "an expression); give a flatter one",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT


def _memory_limit(argv: list[str]) -> list[str]:
    """Take ``--memory-limit GB`` (or ``--memory-limit=GB``) out of ``argv``, wherever it
    is, and set it (:func:`armsmc.limits.set_memory_limit`, inherited by the processes a
    command starts)."""
    out, value, it = [], None, iter(argv)
    for a in it:
        if a == "--memory-limit":
            value = next(it, None)
            if value is None:
                raise UsageError("--memory-limit needs a number of GB (e.g. --memory-limit 64)")
        elif a.startswith("--memory-limit="):
            value = a.partition("=")[2]
        else:
            out.append(a)
    if value is not None:
        set_memory_limit(value)
    return out


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
