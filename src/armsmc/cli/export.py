"""``armsmc export``: a tuned controller as a standalone C library with golden vectors, and
``--check`` of such a folder."""

from __future__ import annotations

import argparse
import hashlib
from pathlib import Path

from ..errors import ArmsmcError
from ..io import output_folder
from .common import EXIT_CHECK_FAILED, EXIT_OK, UsageError, emit_json
from .scenario import add_scenario_args, scenario_from_args

#: Options that choose what to export, which ``--check DIR`` does not take.
_EXPORT_ONLY = (
    "config", "arm", "preset", "controller", "gains", "gains_file", "out", "name", "precision",
    "reference", "arm_param", "plant_param", "torque_limit", "dt", "horizon", "control_period",
    "q0", "dq0", "reaching", "switching", "phi", "noise_std", "noise_seed",
)  # fmt: skip


def register_cli(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="a tuned controller as a standalone C99 library with golden vectors",
        description="Write a folder that builds with nothing but a C99 compiler: PREFIX.h/.c "
        "(the control law with the gains and the nominal arm built in, the reference, the "
        "torque limits), golden.csv (at least 1000 rows evaluated by armsmc's compiled closed "
        "loop), test_golden.c, Makefile, CMakeLists.txt, README.md and manifest.json. "
        "--check DIR rebuilds it with -std=c99 -Wall -Wextra -Werror -pedantic, runs the "
        "golden test, times a call and compares the folder with a fresh export of the inputs "
        "its manifest records (exit 1 if anything differs or fails).",
    )
    add_scenario_args(p)
    p.add_argument("--out", type=output_folder,
                   help="output folder (default runs/export/PREFIX)")  # fmt: skip
    p.add_argument("--precision", choices=("double", "float"), default="double",
                   help="the C type of every number (default double)")  # fmt: skip
    p.add_argument("--name", metavar="PREFIX",
                   help="prefix of every symbol and file (a C identifier; default "
                   "armsmc_CONTROLLER)")  # fmt: skip
    p.add_argument("--check", metavar="DIR", type=Path,
                   help="check an export folder instead of writing one")  # fmt: skip
    p.add_argument(
        "--no-cross",
        action="store_true",
        help="--check: skip the Cortex-M7 size and the ARM Linux test under QEMU",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_export)


def _gains_file_record(path: Path | None) -> dict | None:
    """The result file's path as given and the SHA-256 of its bytes."""
    if path is None:
        return None
    real = path
    if not real.exists() and "#" in real.name:
        real = Path(str(path).rpartition("#")[0])
    try:
        digest = hashlib.sha256(real.read_bytes()).hexdigest()
    except OSError as exc:
        raise UsageError(f"--gains-file: cannot read {real}: {exc.strerror or exc}") from None
    return {"path": str(path), "sha256": digest}


def _cmd_export(args: argparse.Namespace) -> int:
    if args.check is not None:
        given = [o for o in _EXPORT_ONLY if getattr(args, o, None) not in (None, "double")]
        if given:
            opts = ", ".join("--" + o.replace("_", "-") for o in given)
            raise UsageError(f"--check DIR takes no other inputs (it reads DIR/manifest.json); "
                             f"got {opts}")  # fmt: skip
        return _check(args)
    from ..sim.export.build import ExportInputs, default_prefix, export

    scn, gains = scenario_from_args(args)
    prefix = args.name or default_prefix(gains.controller)
    try:
        inp = ExportInputs(scn, gains, args.precision, prefix, _gains_file_record(args.gains_file))
    except ArmsmcError as exc:
        raise UsageError(str(exc)) from None
    out = args.out or Path("runs") / "export" / prefix
    written, rendered, man = export(inp, out)
    tol, m = rendered.tolerances, man["measured"]
    if args.json:
        emit_json({"folder": str(out), "written": [str(w) for w in written], "prefix": prefix,
                   "precision": args.precision, "controller": gains.controller,
                   "golden_rows": man["golden_rows"], "measured": m,
                   "tolerances": vars(tol), "manifest": man})  # fmt: skip
        return EXIT_OK
    print(f"{gains.controller} on scenario '{scn.name}' ({scn.arm.model}, {scn.n} joints), "
          f"{args.precision}: wrote {out}/")  # fmt: skip
    print("  " + ", ".join(Path(w).name for w in written))
    from ..sim.export.golden import KINDS

    kinds = ", ".join(f"{rendered.golden.count(k)} {k}" for k in KINDS if rendered.golden.count(k))
    print(f"  golden.csv: {man['golden_rows']} rows ({kinds}) evaluated by the compiled closed "
          "loop")  # fmt: skip
    if m:
        print(f"  measured max |dtau|/(1+|tau|) = {m['tau']:.3g} (golden test tolerance "
              f"{tol.tau:.3g}), reference {m['reference']:.3g} ({tol.reference:.3g})")  # fmt: skip
    else:
        print("  not measured: no C compiler here (the golden test's tolerance is 1e-12)")
    print(f"  check it: armsmc export --check {out}")
    return EXIT_OK


def _fmt_worst(w) -> str:
    if not w:
        return "n/a"
    return f"torque {w[0]:.3g}, reference {w[1]:.3g}, state {w[2]:.3g}"


def _check(args: argparse.Namespace) -> int:
    from ..sim.export.check import check_export

    rep = check_export(args.check, cross=not args.no_cross)
    if args.json:
        emit_json(rep.to_dict())
        return EXIT_OK if rep.passed else EXIT_CHECK_FAILED
    print(f"check {rep.folder} ({rep.prefix}, {rep.precision}): "
          f"{'PASS' if rep.passed else 'FAIL'}")  # fmt: skip
    if rep.edited:
        print(f"  edited: {', '.join(rep.edited)} (not the digest manifest.json records)")
    if rep.stale:
        verb = "differs" if len(rep.stale) == 1 else "differ"
        print(f"  stale: {', '.join(rep.stale)} {verb} from a fresh export of the manifest's "
              "inputs")  # fmt: skip
    if not rep.edited and not rep.stale:
        print("  files: as exported, and a fresh export of the manifest's inputs is the same")
    h = rep.host
    if "error" in h:
        print(f"  host build: FAIL: {h['error']}")
    else:
        print(f"  host: {h['command']}: golden {'PASS' if h['passed'] else 'FAIL'}, "
              f"max |d|/(1+|x|) {_fmt_worst(h['worst'])}")  # fmt: skip
        if h.get("ns_per_call") is not None:
            print(f"  time per call: {h['ns_per_call']:.1f} ns")
        if not h["passed"]:
            print("  " + h.get("output", "").strip().replace("\n", "\n  "))
    o = rep.objects
    if o.get("writable") or o.get("foreign"):
        print(f"  object: FAIL: writable data {o.get('writable')}, calls {o.get('foreign')}")
    elif "undefined" in o:
        print(f"  object: no writable data; calls {', '.join(o['undefined']) or 'nothing'}")
    for what, r in (("Cortex-M7", rep.cortex_m7), ("32-bit ARM Linux (qemu-arm)", rep.qemu_arm)):
        if not r:
            continue
        if "skipped" in r:
            print(f"  {what}: skipped, {r['skipped']}")
        elif "error" in r:
            print(f"  {what}: FAIL: {r['error']}")
        elif "text" in r:
            print(f"  {what}: text {r['text']} B, data {r['data']} B, bss {r['bss']} B "
                  f"({r['compiler']}, {r['flags']})")  # fmt: skip
        else:
            print(f"  {what}: golden {'PASS' if r['passed'] else 'FAIL'}, max |d|/(1+|x|) "
                  f"{_fmt_worst(r.get('worst'))}")  # fmt: skip
    return EXIT_OK if rep.passed else EXIT_CHECK_FAILED
