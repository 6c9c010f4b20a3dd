"""``armsmc derive``: the equations of motion into ``symbolic/``."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ArmsmcError
from ..io import output_folder
from .common import EXIT_OK, UsageError, emit_json, report_check


def register_cli(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "derive",
        help="derive the arm's equations of motion and write symbolic/",
        description="Derive B, C, G from the Lagrangian with SymPy, compare them with the "
        "paper's Appendix A term by term, and write symbolic/arm2dof.{json,md}; with "
        "--arm planar-N, write symbolic/planar-N.{json,md} instead.",
    )
    p.add_argument("--arm", default="paper", help="paper (default) or planar-1 … planar-6")
    p.add_argument("--out", type=output_folder, default=Path("symbolic"), help="output folder")
    p.add_argument(
        "--check",
        action="store_true",
        help="write nothing; exit 1 if the files in --out differ from a fresh derivation",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_derive)


def _cmd_derive(args: argparse.Namespace) -> int:
    from ..models import paper as model
    from ..params import arm_joints

    try:
        n = arm_joints(args.arm)
    except ArmsmcError as exc:
        raise UsageError(f"--arm: {exc}") from None
    if args.arm != "paper":
        return _derive_planar(args, n)
    rows = model.compare_appendix_a()
    mismatches = [r for r in rows if not r["matches"]]
    if args.check:
        return report_check(
            args,
            model.check_symbolic(args.out),
            fresh=f"fresh: {args.out} matches a fresh derivation",
            hint="a fresh derivation; run 'armsmc derive' and commit the result",
            extra={"out": args.out},
        )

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


def _derive_planar(args: argparse.Namespace, n: int) -> int:
    """``derive --arm planar-N``: write or check ``symbolic/planar-N.{json,md}``."""
    from ..models import export

    if args.check:
        return report_check(
            args,
            export.check(n, args.out),
            fresh=f"fresh: {args.out}/planar-{n}.* match a fresh derivation",
            hint=f"a fresh derivation; run 'armsmc derive --arm {args.arm}' and commit the result",
            extra={"out": args.out},
        )
    written = export.write(n, args.out)
    if args.json:
        emit_json({"written": written})
        return EXIT_OK
    for path in written:
        print(f"wrote {path}")
    return EXIT_OK
