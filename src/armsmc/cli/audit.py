"""``armsmc audit``: the Lyapunov audit of one trajectory, the Table 1 set (``--table1``),
the region check (``--region``) and the replay of a counterexample (``--replay``).

Argument parsing and printing only: the audits are :mod:`armsmc.analysis.audit` and
:mod:`armsmc.analysis.region`, their pages :mod:`armsmc.reports.audit` and
:mod:`armsmc.reports.region`.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from pathlib import Path

from ..analysis.audit import FAIL, AuditReport, audit, check_name, fmt, verdict_line
from ..analysis.region import replay, run
from ..analysis.region_problem import load_region
from ..errors import ParameterError
from ..io import derived_output, output_folder
from ..reports.audit import (
    check_files,
    dump_json,
    render_table1,
    report_markdown,
    write_report,
    write_table1,
)
from ..reports.region import check_report, num5, write_region
from .common import EXIT_CHECK_FAILED, EXIT_OK, UsageError, emit_json
from .scenario import add_scenario_args, scenario_from_args

#: Where ``armsmc audit`` writes by default (``runs/`` is not committed), and the committed
#: reports that ``--check`` checks and ``--table1 --out-dir reports/audit`` regenerates.
RUNS_OUT_DIR = Path("runs/audit")
COMMITTED_OUT_DIR = Path("reports/audit")


def register_cli(sub) -> None:
    """Add the ``audit`` subcommand to the ``armsmc`` parser."""
    p = sub.add_parser(
        "audit",
        help="audit the Lyapunov reaching condition along a trajectory and write a report",
        description="Simulate a controller, compute s and ṡ exactly along the trajectory "
        "(CasADi derivatives of the closed loop), check V̇ = sᵀṡ < 0 off the surface, audit "
        "the control law symbolically and the sliding-phase dynamics (python-control), and "
        "write <out-dir>/<name>.{md,json} and PNG plots. --table1 regenerates the committed "
        "reports for Table 1's presets under the paper scenario.",
    )
    add_scenario_args(p)
    g = p.add_argument_group("audit")
    g.add_argument("--band", type=float, help="surface band: on the surface when ‖s‖∞ <= band "
                   "(default φ for sat/tanh, 2·dt·max‖K_v B⁻¹ τ_s‖∞ for sign)")  # fmt: skip
    g.add_argument("--name", help="report name (default: preset/controller + reaching + "
                   "switching, plus a hash when the scenario is not the paper's)")  # fmt: skip
    g.add_argument("--out-dir", type=output_folder,
                   help=f"output folder (default {RUNS_OUT_DIR}; with --check {COMMITTED_OUT_DIR}, "
                   f"the committed reports: --table1 --out-dir {COMMITTED_OUT_DIR} regenerates "
                   "them)")  # fmt: skip
    g.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    g.add_argument("--strict", action="store_true", help="exit 1 when a verdict is fail")
    g.add_argument(
        "--table1",
        action="store_true",
        help="audit Table 1's presets under the paper scenario and write the index",
    )
    g.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 if the reports in --out-dir differ from a "
                   "fresh run (numbers within tolerance, timings and PNGs ignored)")  # fmt: skip
    _add_region_args(p.add_argument_group("region"))
    p.set_defaults(func=_cmd_audit)


_SCENARIO_OPTS = ("config", "preset", "controller", "gains", "gains_file", "reaching",
                  "switching", "phi", "noise_std", "seed", "dt", "horizon", "torque_limit",
                  "band", "name", "arm_param", "plant_param", "reference", "q0",
                  "dq0")  # fmt: skip


def _cmd_audit(args) -> int:
    if args.out_dir is None:
        args.out_dir = COMMITTED_OUT_DIR if args.check else RUNS_OUT_DIR
    rc = _cmd_region_or_replay(args)
    if rc is not None:
        return rc
    if args.band is not None and not (math.isfinite(args.band) and args.band > 0):
        raise UsageError(f"--band must be a positive number; got {args.band!r}")
    if args.name is not None:
        try:
            check_name(args.name)
        except ParameterError as exc:
            raise UsageError(str(exc)) from None
    if args.table1:
        given = [o for o in _SCENARIO_OPTS if getattr(args, o, None) is not None]
        if given:
            opts = ", ".join("--" + o.replace("_", "-") for o in given)
            raise UsageError(f"--table1 runs the paper scenario; it takes no {opts}")
        return _cmd_table1(args)

    scn, gains = scenario_from_args(args)
    rep = audit(scn, gains, band=args.band, name=args.name, backend=args.backend)
    failed = args.strict and rep.verdict == FAIL
    if args.check:
        md, js = report_markdown(rep), dump_json(rep.to_dict())
        files = {f"{rep.name}.md": md, f"{rep.name}.json": js}
        stale = check_files(files, args.out_dir)
        if args.json:
            emit_json({"check": "stale" if stale else "fresh", "stale": stale,
                       "verdict": rep.verdict})  # fmt: skip
        else:
            _print_check(stale, args.out_dir)
        return EXIT_CHECK_FAILED if stale or failed else EXIT_OK
    paths = write_report(rep, args.out_dir)
    if args.json:
        emit_json({**rep.to_dict(), "written": [str(p) for p in paths]})
    else:
        _print_report(rep)
        for path in paths:
            print(f"  wrote {path}")
    return EXIT_CHECK_FAILED if failed else EXIT_OK


def _cmd_table1(args) -> int:
    if args.check:
        reports, files = render_table1(backend=args.backend)
        stale = check_files(files, args.out_dir)
        failed = args.strict and any(r.verdict == FAIL for r in reports)
        if args.json:
            emit_json({"check": "stale" if stale else "fresh", "stale": stale})
        else:
            _print_check(stale, args.out_dir)
        return EXIT_CHECK_FAILED if stale or failed else EXIT_OK
    reports, paths = write_table1(args.out_dir, backend=args.backend)
    failed = args.strict and any(r.verdict == FAIL for r in reports)
    if args.json:
        emit_json({"reports": [r.summary() for r in reports],
                   "written": [str(p) for p in paths]})  # fmt: skip
    else:
        for r in reports:
            _print_report(r)
        print(f"wrote {len(paths)} files into {args.out_dir}")
    return EXIT_CHECK_FAILED if failed else EXIT_OK


def _print_check(stale: dict[str, list[str]], out_dir: Path) -> None:
    if not stale:
        print(f"fresh: the reports in {out_dir} match a fresh run")
        return
    print(
        f"stale: {', '.join(stale)} in {out_dir} differ from a fresh run; run "
        f"'armsmc audit --table1 --out-dir {out_dir}' (or the same audit) and commit the result",
        file=sys.stderr,
    )
    for fname, diffs in stale.items():
        for d in diffs[:5]:
            print(f"  {fname}: {d}", file=sys.stderr)


def _print_report(rep: AuditReport) -> None:
    f = rep.figures
    frac = f["fraction_vdot_negative"]
    print(f"{rep.name}: {verdict_line(rep, upper=True)}")
    for r in rep.reasons:
        print(f"  - {r}")
    print(
        f"  off-surface V̇ < 0: {'—' if frac is None else f'{100 * frac:.4g} %'}; worst V̇ "
        f"{fmt(f['worst_vdot'])}; η {fmt(f['eta'])}; violations {f['n_violations']}"
    )


# =========================================================================== region


def _add_region_args(g) -> None:
    """Options of ``armsmc audit`` for the region check and the replay."""
    g.add_argument(
        "--region",
        type=Path,
        metavar="FILE",
        help="check s_i ṡ_i <= -η|s_i| over the region of FILE's [region] table "
        "(falsify, certify, smallest K_s); writes region-*.{md,json,png}",
    )
    g.add_argument("--budget", type=int, help="boxes the region certification may evaluate")
    g.add_argument(
        "--no-answers",
        action="store_true",
        help="with --region: skip the K_s bisection and the analytic bound",
    )
    g.add_argument(
        "--max-d",
        action="store_true",
        help="with --region: also bisect for the largest certified disturbance bound D",
    )
    g.add_argument(
        "--sampled",
        action="store_true",
        help="with --region: also the sampled-data view (|s_k+1| < |s_k| outside the band)",
    )
    g.add_argument(
        "--replay",
        type=Path,
        metavar="FILE",
        help="re-evaluate a counterexample of a region report (FILE.json) exactly",
    )
    g.add_argument("--index", type=int, default=1, help="with --replay: which one (1-based)")


def _cmd_region_or_replay(args) -> int | None:
    """Run ``--replay`` / ``--region`` if given (else ``None``: the plain audit runs)."""
    if getattr(args, "replay", None) is not None:
        return _cmd_replay(args)
    if getattr(args, "region", None) is None:
        return None
    return _cmd_region(args)


def _cmd_replay(args) -> int:
    data = _read_replay(args.replay)
    region = data.get("region") if isinstance(data, dict) else None
    if region is not None and not isinstance(region, dict):
        raise UsageError(f"--replay: {args.replay}: region must be an object; got "
                         f"{type(region).__name__}")  # fmt: skip
    cexs = region.get("counterexamples") if region is not None else None
    if cexs is None and isinstance(data, dict) and "joint" in data:
        cexs = [data]
    if cexs is not None and not isinstance(cexs, list):
        raise UsageError(f"--replay: {args.replay}: region.counterexamples must be a list; "
                         f"got {type(cexs).__name__}")  # fmt: skip
    if not cexs:
        raise UsageError(f"--replay: {args.replay} holds no counterexamples")
    if not (1 <= args.index <= len(cexs)):
        raise UsageError(f"--index must lie in 1..{len(cexs)}; got {args.index}")
    cex = cexs[args.index - 1]
    try:
        out = replay(cex)
    except ParameterError as exc:
        raise UsageError(f"--replay {args.replay}: {exc}") from None
    recorded = cex.get("margin")
    if not (isinstance(recorded, (int, float)) and not isinstance(recorded, bool)):
        recorded = None
    if args.json:
        emit_json({"replay": out, "recorded_margin": recorded})
    else:
        print(
            f"joint {out['joint']}: margin {out['margin']:.6g} (recorded {recorded}); "
            f"{'violates' if out['violates'] else 'does not violate'} the condition"
        )
    return EXIT_OK if out["violates"] else EXIT_CHECK_FAILED


def _read_replay(path: Path) -> object:
    """The JSON of ``--replay FILE``: one line (exit 2) for a file that cannot be read, is
    not UTF-8 text, not JSON, or nested too deeply to be a region report."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"--replay: cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise UsageError(
            f"--replay: {path} is not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at "
            f"offset {exc.start}); give the JSON of a region report"
        ) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise UsageError(f"--replay: {path} is not JSON ({exc.msg})") from None
    except RecursionError:
        raise UsageError(f"--replay: {path} is nested too deeply to be a region report") from None


def _cmd_region(args) -> int:
    if getattr(args, "table1", False):
        raise UsageError("--region does not take --table1 (it writes its own report)")
    if args.name is not None:
        try:
            check_name(args.name)  # a file stem: the report stays inside --out-dir
        except ParameterError as exc:
            raise UsageError(str(exc)) from None
    scn, gains = scenario_from_args(args)
    try:
        region, settings = load_region(args.region, scn.arm)
        if args.budget is not None:
            if args.budget < 1:
                raise ParameterError(f"--budget must be >= 1; got {args.budget}")
            settings = replace(settings, budget=args.budget)
        name = args.name or f"region-{args.preset or gains.controller}-{scn.reaching}"
        if not getattr(args, "check", False):  # the report's files, before any work
            for suffix in (".json", ".md", *(f"-slice{i + 1}.png" for i in range(scn.n))):
                derived_output(args.out_dir, f"{name}{suffix}", what="the region report")
        rep = run(
            scn,
            gains,
            region,
            settings,
            name=name,
            answers=not args.no_answers,
            max_d=args.max_d,
            sampled=args.sampled,
        )
    except ParameterError as exc:
        raise UsageError(str(exc)) from None
    if getattr(args, "check", False):
        stale = check_report(rep, args.out_dir)
        if args.json:
            emit_json({"check": "stale" if stale else "fresh", "stale": stale})
        elif stale:
            first = "; ".join(f"{k}: {v[0]}" for k, v in stale.items())
            print(f"stale: {first}; rerun the same command without --check and commit "
                  f"{args.out_dir}", file=sys.stderr)  # fmt: skip
        else:
            print(f"fresh: {rep.name} in {args.out_dir} matches a fresh region check")
        return EXIT_CHECK_FAILED if stale else EXIT_OK
    paths = write_region(rep, args.out_dir)
    if args.json:
        emit_json({**rep.to_dict(), "written": [str(x) for x in paths]})
    else:
        d = rep.to_dict()["region"]
        print(
            f"{rep.name}: {rep.verdict.upper()}; certified {100 * d['certified_fraction']:.4g} %"
            f", {len(rep.counterexamples)} counterexample(s)"
        )
        if rep.min_ks:
            print(
                f"  smallest certified K_s {num5(rep.min_ks['Ks'])}; analytic bound "
                f"{num5((rep.analytic or {}).get('Ks'))}"
            )
        for x in paths:
            print(f"  wrote {x}")
    failed = args.strict and rep.verdict != "certified"
    return EXIT_CHECK_FAILED if failed else EXIT_OK
