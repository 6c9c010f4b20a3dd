"""``armsmc derive``: the equations of motion into ``symbolic/``."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ArmsmcError
from ..io import output_folder
from .common import EXIT_OK, UsageError, add_arm_args, arm_from_args, emit_json, report_check


def register_cli(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "derive",
        help="derive the arm's equations of motion and write symbolic/",
        description="Derive B, C, G from the Lagrangian with SymPy, compare them with the "
        "paper's Appendix A term by term, and write symbolic/arm2dof.{json,md}; with "
        "--arm planar-N, write symbolic/planar-N.{json,md} instead.",
    )
    add_arm_args(p)
    p.add_argument("--out", type=output_folder, default=Path("symbolic"), help="output folder")
    p.add_argument(
        "--check",
        action="store_true",
        help="write nothing; exit 1 if the files in --out differ from a fresh derivation",
    )
    p.add_argument(
        "--sympy-budget",
        metavar="SECONDS[,MB]",
        default=None,
        help="what the SymPy closed form of a described arm (URDF, TOML, ur5, panda) may "
        "spend, estimated before it is expanded (default 120,2000: 120 s and 2000 MB; 0 skips "
        "it); past it the closed form is skipped with one line and the two CasADi "
        "derivations are still compared",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_derive)


def _cmd_derive(args: argparse.Namespace) -> int:
    from ..models import paper as model
    from ..params import arm_joints

    key = arm_from_args(args) or "paper"
    args.arm = args.arm or "paper"
    try:
        n = arm_joints(key)
    except ArmsmcError as exc:
        raise UsageError(f"--arm: {exc}") from None
    from ..models.arm import describe

    if not describe(key).closed_form:
        return _derive_described(args, key)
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


def _derive_described(args: argparse.Namespace, key: str) -> int:
    """``derive --arm FILE|NAME`` of a described arm: the derivations compared, and the
    readable SymPy export when the arm is small enough."""
    from ..models import crosscheck
    from ..models.rigid import SympyBudget

    budget = None
    if args.sympy_budget is not None:
        try:
            budget = SympyBudget.parse(args.sympy_budget)
        except ArmsmcError as exc:
            raise UsageError(str(exc)) from None
    rep = crosscheck.compare(key, budget=budget)
    if args.check:
        return report_check(
            args,
            crosscheck.check(key, args.out),
            fresh=f"fresh: {args.out} matches a fresh derivation of {rep['arm']}",
            hint="a fresh derivation; run 'armsmc derive "
            + _arm_options(args)
            + "' and commit the result",
            extra={"out": args.out},
        )
    written = crosscheck.write(key, args.out)
    if args.json:
        emit_json({**rep, "written": written})
        return EXIT_OK
    print(crosscheck.summary(rep))
    for path in written:
        print(f"wrote {path}")
    return EXIT_OK


def _arm_options(args: argparse.Namespace) -> str:
    return " ".join(f"--{k} {getattr(args, k)}" for k in ("arm", "tip", "base")
                    if getattr(args, k, None))  # fmt: skip
