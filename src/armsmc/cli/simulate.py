"""``armsmc simulate``: one closed-loop run, its numbers, CSV, plots and comparisons."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import ArmsmcError
from ..io import distinct_outputs, is_stream, output_file, output_stream_file
from ..limits import check_memory, trajectory_bytes
from ..reports.figures import plot_simulation
from .common import EXIT_OK, UsageError, emit_json
from .scenario import add_scenario_args, scenario_from_args


def register_cli(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate one controller on a scenario",
        description="Simulate a controller (a preset, --controller with --gains, or a "
        "--gains-file) through the compiled rollout and report the objective of eq. 27, "
        "peak torque, control effort, chattering, settling time and overshoot. "
        "--save-run keeps a run; --compare overlays saved runs with this one.",
    )
    add_scenario_args(p)
    p.add_argument(
        "--out", type=output_stream_file, help="write the trajectory as CSV (- for stdout)"
    )
    p.add_argument(
        "--plot",
        type=output_file,
        help="write tracking/error/torque (sliding controllers: also s(t) and the phase "
        "portrait) as PNG; with --compare, the overlaid tracking errors and torques",
    )
    p.add_argument(
        "--save-run",
        type=output_file,
        metavar="RUN.json",
        help="write this run (summary, scenario and trajectory) as JSON, for --compare",
    )
    p.add_argument(
        "--compare",
        type=Path,
        nargs="+",
        metavar="RUN.json",
        help="runs written by --save-run: --plot draws their tracking error and torque over "
        "this run's",
    )
    p.add_argument(
        "--integrator",
        choices=("rk4", "cvodes"),
        default="rk4",
        help="rk4 (default): the compiled fixed-step rollout; cvodes: a CVODES reference run "
        "of the same closed loop (adaptive, for checking a stiff case; output on the dt grid)",
    )
    p.add_argument(
        "--controller-precision",
        choices=("double", "float"),
        help="also run the closed loop with the law 'armsmc export' writes, compiled in this "
        "precision, against the double plant, and report its J beside the compiled closed "
        "loop's (README 'Deploy')",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_simulate)


def _fmt_pair(v, unit: str, *, inf: str = "inf", nan: str = "n/a") -> str:
    """Per-joint numbers with their unit (``inf``/``nan`` spelled out)."""

    def one(x: float) -> str:
        if x != x:
            return nan
        if x == float("inf"):
            return inf
        return f"{x:.4g} {unit}"

    return ", ".join(one(float(x)) for x in v)


def _position_notes(scn, res) -> list[str]:
    """The start, the reference and the run against the arm's position limits (URDF
    ``lower``/``upper``): one line per joint that leaves them."""
    from ..models.arm import describe

    desc = describe(scn.arm.model)
    if all(j.position_limit is None for j in desc.joints):  # a planar arm has no joints
        return []
    return desc.check_positions(scn.q0, res.qd, res.t) + desc.check_positions(
        None, res.q, res.t, what="the run"
    )


def _exported_law(scn, gains, precision: str) -> dict:
    """J of the closed loop with the exported law in ``precision`` (and in double)."""
    from ..sim.export.loop import simulate_exported

    runs = {p: simulate_exported(scn, gains, p) for p in dict.fromkeys(("double", precision))}
    r, held = runs[precision], scn.numerics.control_period is not None
    return {"precision": precision, "J": r.J, "J_double": runs["double"].J,
            "diverged": r.diverged, "t_diverged": r.t_diverged, "law_called": r.mode,
            "period": scn.numerics.control_period or scn.dt,
            "sampled_version": r.mode == "step" and not held}  # fmt: skip


def _print_exported(x: dict) -> None:
    how = ("at every RK4 stage" if x["law_called"] == "stage"
           else f"once per period {x['period']:g} s, its torque held")  # fmt: skip
    print(f"  exported law ({x['precision']}, {how}) against the double plant: "
          f"J = {x['J']:.10g}")  # fmt: skip
    if x["precision"] != "double":
        print(f"    the exported double law in the same loop: J = {x['J_double']:.10g} "
              f"({x['precision']} - double = {x['J'] - x['J_double']:.3g})")  # fmt: skip
    if x["sampled_version"]:
        print("    (a law with state runs as its sampled-data version: compare with "
              f"--control-period {x['period']:g})")  # fmt: skip


def _print_summary(scn, gains, res, m: dict, exported, compared) -> None:
    """The run's summary as lines on stdout (what ``--json`` prints as one object)."""
    arm = "" if scn.arm.model == "paper" else f", arm {scn.arm.model}"
    print(f"{gains.controller} on scenario '{scn.name}' (T = {scn.horizon:g} s, "
          f"dt = {scn.dt:g} s, backend {res.backend}{arm})")  # fmt: skip
    print("  gains: " + ", ".join(f"{k}={v:g}" for k, v in gains.as_dict().items()))
    if res.diverged:
        print(f"  J = inf — {res.diagnosis}")
    else:
        print(f"  J = {res.J:.10g}   ISE = " + ", ".join(f"{v:.6g}" for v in res.ise))
    if exported:
        _print_exported(exported)
    print(f"  peak |tau|: {_fmt_pair(m['peak_torque'], 'N m')}")
    print(f"  effort int tau^2 dt: {_fmt_pair(m['effort'], 'N^2 m^2 s')} "
          f"(total {m['effort_total']:.4g})")  # fmt: skip
    print(f"  chattering (total variation of tau per second): "
          f"{_fmt_pair(m['chattering'], 'N m/s')}")  # fmt: skip
    band = f"|e| <= {m['settle_band']:g} rad"
    print(f"  settling time ({band} from then on): "
          f"{_fmt_pair(m['settling_time'], 's', inf='never')}")  # fmt: skip
    print(f"  overshoot (largest |e| once inside {band}): "
          f"{_fmt_pair(m['overshoot'], 'rad', nan='never inside')}")  # fmt: skip
    if m["on_torque_limit"] is not None:
        print("  on the torque limit (share of the samples): " + ", ".join(
            f"joint {j + 1} " + ("no limit" if f is None else f"{100 * f:.3g} %")
            for j, f in enumerate(m["on_torque_limit"])))  # fmt: skip
    if m.get("velocity_limit_exceeded"):
        over = ", ".join(f"joint {i} ({m['peak_velocity'][i - 1]:.4g} > "
                         f"{m['velocity_limit'][i - 1]:g} rad/s)"
                         for i in m["velocity_limit_exceeded"])  # fmt: skip
        print(f"  velocity limit exceeded (reported, not enforced): {over}")
    for line in m["position_limits"]:
        print(f"  position limit (reported, not enforced): {line}")
    if m["arm_independent"]:
        print(f"  note: {m['arm_note']}")
    for f, run in compared:
        print(f"  compared with {f}: {run.get('controller', '?')}, J = {run['J']:.10g}")


def _cmd_simulate(args: argparse.Namespace) -> int:
    from ..reports.figures import plot_comparison, read_run, write_run
    from ..sim.simulate import simulate

    to_stdout = args.out is not None and is_stream(args.out)
    if to_stdout and args.json:
        raise UsageError(f"--out {args.out} and --json both write to standard output; drop one")
    distinct_outputs({"--out": args.out, "--plot": args.plot, "--save-run": args.save_run})
    if args.compare and not args.plot:
        raise UsageError("--compare needs --plot FILE.png (the overlay is a figure)")
    compared = []
    for f in args.compare or ():
        try:
            compared.append((f, read_run(f)))
        except ArmsmcError as exc:
            raise UsageError(f"--compare: {exc}") from None
    if args.controller_precision and args.integrator == "cvodes":
        raise UsageError("--controller-precision runs the exported law in the RK4 loop; drop "
                         "--integrator cvodes")  # fmt: skip
    scn, gains = scenario_from_args(args)
    if args.out or args.save_run:  # the trajectory as text too (CSV, JSON)
        check_memory(
            f"writing a run of {scn.n_steps} steps of {scn.n} joints",
            trajectory_bytes(scn.n_steps, scn.n, csv=True),
            reduce="a shorter --horizon or a larger --dt",
        )
    if args.integrator == "cvodes":
        from ..sim.cvodes import simulate_cvodes

        res = simulate_cvodes(scn, gains)
    else:
        res = simulate(scn, gains, backend=args.backend)
    if args.out:
        res.to_csv(args.out)
    if args.save_run:
        write_run(res, args.save_run)
    if compared:
        runs = [(f"this run: {gains.controller}, J = {res.J:.4g}", res.t, res.e, res.tau)]
        for f, run in compared:
            tr = run["trajectory"]
            tau = tr["tau"].T if "tau" in tr else None
            runs.append((f"{f.name}: {run.get('controller', '?')}, J = {run['J']:.4g}",
                         tr["t"], tr["e"].T, tau))  # fmt: skip
        plot_comparison(runs, args.plot)
    elif args.plot:
        plot_simulation(res, args.plot)
    if to_stdout:  # standard output carries the CSV alone
        return EXIT_OK
    summary = res.summary()
    if compared:
        summary["compared"] = [
            {"file": str(f), "controller": r.get("controller"), "J": r["J"]} for f, r in compared
        ]
    summary["integrator"] = args.integrator
    summary["position_limits"] = _position_notes(scn, res)
    exported = None
    if args.controller_precision:
        exported = summary["exported_law"] = _exported_law(scn, gains, args.controller_precision)
    if args.json:
        emit_json(summary)
        return EXIT_OK
    _print_summary(scn, gains, res, summary, exported, compared)
    for f in (args.out, args.plot, args.save_run):
        if f:
            print(f"  wrote {f}")
    return EXIT_OK
