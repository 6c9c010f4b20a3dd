"""``armsmc bench``: the command line of :mod:`armsmc.experiments.bench` (measurements)
and :mod:`armsmc.reports.bench` (the report)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..experiments import bench
from ..io import output_folder
from ..reports import bench as report
from .common import add_arm_args

__all__ = ["register_cli"]


#: The README's figures of a full run ("Findings", Speed), printed beside a quick run's.
README_CLAIMS = (
    "one rollout in C 3-4 ms; NumPy / C several hundred x; VM / C 4-5x "
    "(C is 4-5 times faster than the VM)"
)


def register_cli(sub: argparse._SubParsersAction) -> None:
    """Add ``armsmc bench`` to the subcommands of the ``armsmc`` parser."""
    p = sub.add_parser(
        "bench",
        help="benchmark rollouts and tuning: generated C vs the VM, NumPy and solve_ivp",
        description="Measure, in one process, on the paper scenario (NSMC, EGWO gains, "
        "T = 10 s, dt = 1 ms, RK4): the NumPy reference, scipy's solve_ivp on the same "
        "right-hand side, CasADi's VM and the generated C (one rollout, batches on one and "
        "on all cores, a full 20 x 100 EGWO tuning), per-machine compiler flags, the floor "
        "estimate and the scaling with horizon and population. Writes bench.json, "
        "README.md and scaling.png to --out-dir.",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument(
        "--quick",
        action="store_true",
        help="tiny horizon and few repeats (for tests); writes nothing unless --out-dir is given",
    )
    p.add_argument(
        "--out-dir",
        type=output_folder,
        help="output folder (default runs/bench; none with --quick); --out-dir reports/bench "
        "regenerates the committed report",
    )
    p.add_argument("--repeats", type=int, help="repeats of the fast measurements")
    add_arm_args(
        p,
        help="instead, how fast one arm runs on its default scenario (planar-1 … planar-6, "
        "'planar' for all six, a shipped arm such as ur5, a list such as ur5,panda, or an "
        "arm file): code size, cold start, rollouts in C and the VM, a 20 x 100 tuning, and "
        "for a URDF arm Pinocchio beside it; writes arms.json and README.md "
        "(default runs/bench/arms)",
    )
    p.set_defaults(func=_cmd_bench)


def _progress(msg: str) -> None:
    print(f"bench: {msg}", file=sys.stderr, flush=True)


def _cmd_bench(args: argparse.Namespace) -> int:
    from .common import EXIT_OK, emit_json

    if args.arm is not None:
        return _cmd_arms(args)
    cfg = bench.BenchConfig.make(quick=args.quick, repeats=args.repeats)
    out_dir = (
        args.out_dir if args.out_dir is not None else (None if args.quick else Path("runs/bench"))
    )
    result = bench.run(cfg, progress=_progress)
    written = report.write(result, out_dir) if out_dir is not None else []
    if args.json:
        emit_json({**result, "written": [str(p) for p in written]})
        return EXIT_OK
    q = result["ratios"]
    quick = result["config"]["quick"]
    tuning = "not measured (quick)" if quick else f"{q['tuning_wall_s']:.2f} s"
    if quick:
        c = result["config"]
        steps = round(c["horizon"] / 1e-3)
        print(f"quick: T = {c['horizon']:g} s ({steps} steps), {c['repeats']} repeats, a "
              f"population of {c['n_batch']}: a smoke test, where the cost of each call "
              "dominates; the README's figures are the full run's (armsmc bench):")  # fmt: skip
        print(f"  README (T = 10 s, idle core): {README_CLAIMS}")
        print("  this run, quick: ", end="")
    print(
        f"one rollout (C): {q['c_rollout_ms']:.3g} ms; NumPy / C = "
        f"{q.get('numpy_over_c', math.nan):.0f}x; VM / C = {q['vm_over_c']:.2f}x; "
        f"all cores / one core = {q['all_cores_over_one_core']:.2f}x; tuning "
        f"{tuning}"
    )
    for t in result["targets"]:
        bound = f"{'<=' if t['kind'] == 'max' else '>='} {t['target']:g}"
        if quick:  # the targets are for the full-scale run: a quick run does not measure them
            print(f"  not measured (quick): {t['what']} (target {bound})")
            continue
        print(f"  {'met' if t['met'] else 'NOT met'}: {t['what']} = {t['value']:.4g} ({bound})")
    for path in written:
        print(f"wrote {path}")
    return EXIT_OK


def _cmd_arms(args: argparse.Namespace) -> int:
    """``armsmc bench --arm NAME``: :mod:`armsmc.experiments.arm_bench`."""
    from ..experiments import arm_bench
    from .common import EXIT_OK, UsageError, arm_from_args, emit_json

    if args.arm == "paper":
        raise UsageError("--arm paper: the paper's arm is 'armsmc bench' without --arm")
    if args.arm == "planar":
        arms = arm_bench.ARMS
    elif "," in args.arm:  # several arms by name, e.g. ur5,panda
        if args.tip or args.base:
            raise UsageError("--tip/--base apply to one URDF arm, not to a list of arms")
        arms = tuple(arm_from_args(argparse.Namespace(arm=a.strip())) for a in args.arm.split(","))
    else:
        arms = (arm_from_args(args),)
    out_dir = args.out_dir if args.out_dir is not None else (
        None if args.quick else Path("runs/bench/arms"))  # fmt: skip
    result = arm_bench.run(arms, quick=args.quick, repeats=args.repeats, progress=_progress)
    written = report.write_arms(result, out_dir) if out_dir is not None else []
    if args.json:
        emit_json({**result, "written": [str(p) for p in written]})
        return EXIT_OK
    print(report.render_arms(result))
    for path in written:
        print(f"wrote {path}")
    return EXIT_OK
