"""``armsmc codegen``: the generated C into ``generated/``."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ArmsmcError
from ..io import output_folder
from .common import EXIT_OK, UsageError, add_arm_args, arm_from_args, emit_json, report_check


def register_cli(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "codegen",
        help="generate C for the paper scenario into generated/",
        description="Generate C (CasADi) for the model, the laws, one RK4 step and the "
        "N-step rollout of the paper scenario, and write it to generated/ (--arm planar-N: "
        "that arm's default scenario, into runs/generated/planar-N/).",
    )
    p.add_argument(
        "--out", type=output_folder, help="output folder (default generated/ for the paper)"
    )
    add_arm_args(p)
    p.add_argument("--check", action="store_true", help="exit 1 if --out is stale")
    p.add_argument("--compile", action="store_true", help="also compile into the cache")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_codegen)


def _folder(arm: str) -> str:
    """A folder name for the arm: its name (a file's stem, and its tip)."""
    from ..models.arm import describe

    d = describe(arm)
    tip = arm.partition("?tip=")[2].partition("&")[0]
    import re

    name = arm if d.closed_form else d.name + (f"-{tip}" if tip else "")
    return re.sub(r"[^A-Za-z0-9._-]", "_", name)


def _arm_options(args: argparse.Namespace) -> str:
    return " ".join(f"--{k} {getattr(args, k)}" for k in ("arm", "tip", "base")
                    if getattr(args, k, None))  # fmt: skip


def _cmd_codegen(args: argparse.Namespace) -> int:
    from ..control.scenario import default_scenario
    from ..sim import codegen, generated

    arm = arm_from_args(args) or "paper"
    try:
        scn = default_scenario(arm)
    except ArmsmcError as exc:
        raise UsageError(f"--arm: {exc}") from None
    if args.out is None:
        args.out = Path("generated") if arm == "paper" else Path("runs/generated") / _folder(arm)
    if args.check:
        again = "" if arm == "paper" else " " + _arm_options(args)
        return report_check(
            args,
            generated.check_generated(args.out, scn),
            fresh=f"fresh: {args.out} matches fresh code generation",
            hint=f"fresh code generation; run 'armsmc codegen{again}' and commit the result",
        )
    written = generated.write_generated(args.out, scn)
    libs = []
    if args.compile:
        for key in generated.paper_keys(scn):
            lib = codegen.load(key, "c")
            libs.append(str(lib.path))
    if args.json:
        emit_json({"written": written, "compiled": libs})
    else:
        for path in written:
            print(f"wrote {path}")
        for lib in libs:
            print(f"compiled {lib}")
    return EXIT_OK
