"""The ``armsmc`` command line.

Exit codes: 0 success, 1 a check that failed (``--check``, ``audit --strict``), 2 bad input
(one line on stderr, no traceback; ``--debug`` shows it).
"""

from __future__ import annotations

import argparse
import json
import sys
import traceback
from collections.abc import Callable
from pathlib import Path

from . import __version__
from .errors import ArmsmcError

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class UsageError(ArmsmcError, ValueError):
    """Bad command-line usage."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad usage as one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{message} (see '{self.prog} --help')")


def emit_json(obj: object) -> None:
    """Print one JSON object on stdout (non-finite floats as null-safe strings)."""
    print(json.dumps(_jsonable(obj), indent=2, allow_nan=False))


def _jsonable(obj: object) -> object:
    import math

    import numpy as np

    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        x = float(obj)
        if math.isnan(x):
            return None
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return x
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


# --------------------------------------------------------------------------- derive


def _add_derive(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "derive",
        help="derive the arm's equations of motion and write symbolic/",
        description="Derive B, C, G from the Lagrangian with SymPy, compare them with the "
        "paper's Appendix A term by term, and write symbolic/arm2dof.{json,md}.",
    )
    p.add_argument("--out", type=Path, default=Path("symbolic"), help="output folder")
    p.add_argument(
        "--check",
        action="store_true",
        help="write nothing; exit 1 if the files in --out differ from a fresh derivation",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_derive)


def _cmd_derive(args: argparse.Namespace) -> int:
    from . import model

    rows = model.compare_appendix_a()
    mismatches = [r for r in rows if not r["matches"]]
    if args.check:
        stale = model.check_symbolic(args.out)
        result = {"check": "stale" if stale else "fresh", "stale": stale, "out": args.out}
        if args.json:
            emit_json(result)
        elif stale:
            print(
                f"stale: {', '.join(stale)} in {args.out} differ from a fresh derivation; "
                "run 'armsmc derive' and commit the result",
                file=sys.stderr,
            )
        else:
            print(f"fresh: {args.out} matches a fresh derivation")
        return EXIT_CHECK_FAILED if stale else EXIT_OK

    written = model.write_symbolic(args.out)
    if args.json:
        emit_json({"written": written, "appendix_a": rows, "mismatches": mismatches})
        return EXIT_OK
    print("Appendix A of the paper, term by term against the Euler–Lagrange derivation:")
    for r in rows:
        mark = "matches" if r["matches"] else "DIFFERS"
        print(f"  {r['term']:<7} {mark}")
        if not r["matches"]:
            print(f"      derived : {r['derived']}")
            print(f"      printed : {r['printed']}")
            print(f"      derived - printed = {r['difference']}")
    print(f"{len(rows) - len(mismatches)} of {len(rows)} terms match.")
    for path in written:
        print(f"wrote {path}")
    return EXIT_OK


# --------------------------------------------------------------------------- main

#: Each subcommand registers itself through one ``_add_*`` function.
_SUBCOMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [_add_derive]


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (exposed for tests and documentation)."""
    parser = _Parser(
        prog="armsmc",
        description="Derive, verify and tune sliding-mode controllers for a 2-DOF robot arm.",
    )
    parser.add_argument("--version", action="version", version=f"armsmc {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for add in _SUBCOMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``armsmc`` console script; returns the exit code."""
    argv = sys.argv[1:] if argv is None else argv
    debug = "--debug" in argv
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
