"""``armsmc tune``: the command line of :mod:`armsmc.tuning.tune` (argparse, the lock of
the checkpoint, the summary printed at the end)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..control.registry import CONTROLLERS
from ..errors import ParameterError, check_choice, shorten
from ..io import derived_output, distinct_outputs, lock_beside, output_file, output_problem
from ..sim.executors import EXECUTORS
from ..tuning.peers import PEER_METHODS
from ..tuning.polish import GRAD_COST
from ..tuning.tune import (
    DEFAULT_OUT,
    OPTIMIZERS,
    POLISH_SHARE,
    TUNED_CONTROLLER,
    TuneError,
    TuneSettings,
    default_checkpoint,
    parse_bounds,
    plot_path,
    read_checkpoint,
    tune,
    write_result,
)

__all__ = ["register_cli"]


def _parse_emphasis(text: str | None) -> tuple[float, float, float] | None:
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        vals = ()
    if len(vals) != 3:
        raise ParameterError(
            f"--emphasis: expected three numbers alpha_F,beta_F,delta_F (e.g. 1.1,1.0,0.9); "
            f"got {shorten(text)}"
        )
    return vals  # type: ignore[return-value]


def register_cli(sub: argparse._SubParsersAction) -> None:
    """Add ``armsmc tune`` to the subcommands of the ``armsmc`` parser."""
    from .scenario import add_scenario_args

    p = sub.add_parser(
        "tune",
        help="tune a controller's gains (default the NSMC's) with EGWO or GWO over the "
        "compiled rollout",
        description="Tune the gains of a controller (default the paper's NSMC, X = [kp1, "
        "kd1, …, kpn, kdn, Ks, gamma, mu]; --controller for another one's own vector) to "
        "minimise J = Σ_i sqrt(∫e_i²) (eq. 27) with the paper's EGWO or Mirjalili's GWO, "
        "evaluating each population in one call into the compiled rollout. Writes "
        "result.json (replay it with 'armsmc simulate --gains-file FILE' and the same "
        "scenario options) and a convergence PNG beside it; checkpoints after every "
        "iteration so that an interrupted run resumes exactly with --resume.",
    )
    add_scenario_args(p, gains=False)
    _add_optimizer_args(p.add_argument_group("optimizer"))
    e = p.add_argument_group("execution")
    e.add_argument(
        "--executor",
        default="threads",
        help=f"{', '.join(EXECUTORS)}: where the rollouts run (default threads: threads "
        "inside the compiled map)",
    )
    e.add_argument("--workers", type=int, help="threads or processes (default: all cores)")
    o = p.add_argument_group("output")
    o.add_argument(
        "--out",
        type=output_file,
        default=DEFAULT_OUT,
        help=f"result JSON (default {DEFAULT_OUT} under the current folder); the convergence "
        "plot goes beside it as <stem>.png",
    )
    o.add_argument(
        "--checkpoint",
        type=output_file,
        help="checkpoint file (default <out stem>.checkpoint.json, deleted when the run "
        "completes; a file named here is kept)",
    )
    o.add_argument("--resume", action="store_true", help="continue the run saved in the checkpoint")
    o.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    o.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(func=_cmd_tune)


def _add_optimizer_args(g) -> None:
    """The options of the ``optimizer`` group of ``armsmc tune``."""
    g.add_argument(
        "--controller",
        default=TUNED_CONTROLLER,
        help="whose gains: nsmc (default; kp_i, kd_i, Ks, gamma, mu), pdsmc (kp_i, kd_i, Ks), "
        "smc (lam_i, Ks), pd (kp_i, kd_i) or ctlqr (its LQR weights qe, qv), each in its "
        "own default box (README 'Tuning')",
    )
    g.add_argument(
        "--optimizer",
        default="egwo",
        help="egwo (default, the paper's), gwo, or a peer in the same budget: de, de-polish "
        "(scipy's differential_evolution without/with its polish), cma (CMA-ES), random",
    )
    g.add_argument("--wolves", type=int, default=20, help="population size (default 20)")
    g.add_argument("--iterations", type=int, default=100, help="iterations (default 100)")
    g.add_argument(
        "--seed",
        type=int,
        help="seed of the optimizer (default: a fresh random seed, recorded in the result)",
    )
    g.add_argument(
        "--emphasis", help="EGWO's alpha_F,beta_F,delta_F (default 1.1,1.0,0.9; gwo: 1,1,1)"
    )
    g.add_argument(
        "--bounds",
        help="search box as name=lo:hi pairs, e.g. kp1=1:500,mu=1:3 (default: the "
        "scenario's for nsmc, the controller's own box otherwise; names those of "
        "--controller's tuning vector)",
    )
    g.add_argument(
        "--polish",
        action="store_true",
        help="after the optimizer, bounded L-BFGS-B on the exact gradient of J from the best "
        f"wolf, with {POLISH_SHARE:.0%}% of the budget",
    )
    g.add_argument(
        "--effort-weight",
        type=float,
        default=0.0,
        help="add this times the control effort sum_j int tau_j^2 dt to J (default 0)",
    )
    g.add_argument(
        "--chattering-weight",
        type=float,
        default=0.0,
        help="add this times the chattering sum_j TV(tau_j)/T to J (default 0)",
    )
    g.add_argument(
        "--max-saturation",
        type=float,
        help="with --torque-limit: reject candidates whose torque is on the limit at more "
        "than this fraction of the samples",
    )
    g.add_argument(
        "--budget",
        type=int,
        help="rollout equivalents of the whole run (default wolves x (iterations + 1); a "
        f"gradient counts {GRAD_COST:g})",
    )


def _cmd_tune(args: argparse.Namespace) -> int:
    """``armsmc tune``, holding the lock of its checkpoint: a second ``armsmc tune`` on the
    same checkpoint (with ``--resume`` or not) is refused while this one runs."""
    out = Path(args.out)
    ckpt = Path(args.checkpoint) if args.checkpoint else default_checkpoint(out)
    busy = (
        f"checkpoint {ckpt} is in use by another 'armsmc tune'; wait for it to finish, or "
        "give another --out or --checkpoint"
    )
    with lock_beside(ckpt, busy):
        return _tune_command(args)


def _tune_command(args: argparse.Namespace) -> int:
    from .common import EXIT_OK, UsageError, emit_json
    from .scenario import scenario_from_args

    scn, _ = scenario_from_args(args)
    settings = _settings_from_args(args)
    if settings.max_saturation is not None and scn.effective_torque_limit is None:
        raise UsageError("--max-saturation needs a --torque-limit (nothing saturates without)")
    out = Path(args.out)
    ckpt = _checkpoint_for(args, out)
    progress = not args.quiet and not args.json and sys.stderr.isatty()
    try:
        result = tune(
            scn,
            settings,
            executor=args.executor,
            workers=args.workers,
            backend=args.backend,
            checkpoint=ckpt,
            resume=args.resume,
            progress=progress,
        )
    except KeyboardInterrupt:
        return _interrupted(ckpt)
    files = write_result(result, out)
    if args.checkpoint is None and ckpt.exists():
        ckpt.unlink()
    data = result.to_dict()
    if args.json:
        emit_json({**data, "files": [str(f) for f in files]})
        return EXIT_OK
    if args.quiet:
        return EXIT_OK
    _print_summary(result, scn, files, out)
    return EXIT_OK


def _settings_from_args(args: argparse.Namespace) -> TuneSettings:
    """The :class:`TuneSettings` of the command line (choices checked first)."""
    check_choice("--optimizer", args.optimizer, OPTIMIZERS)
    check_choice("--executor", args.executor, EXECUTORS)
    check_choice("--controller", args.controller, CONTROLLERS)
    settings = TuneSettings(
        controller=args.controller,
        method=args.optimizer,
        wolves=args.wolves,
        iterations=args.iterations,
        seed=args.seed,
        emphasis=_parse_emphasis(args.emphasis),
        bounds=parse_bounds(args.bounds) if args.bounds is not None else None,
        polish=args.polish,
        budget=args.budget,
        effort_weight=args.effort_weight,
        chattering_weight=args.chattering_weight,
        max_saturation=args.max_saturation,
    )
    return settings


def _checkpoint_for(args: argparse.Namespace, out: Path) -> Path:
    """The checkpoint of this run, refusing one that would clash with the outputs or hold an
    unfinished run without ``--resume`` (a finished run's is deleted: the new run replaces it)."""
    from .common import UsageError

    ckpt = Path(args.checkpoint) if args.checkpoint else default_checkpoint(out)
    # the files armsmc names beside --out: plain names in its folder, never a symbolic link,
    # never one of the other outputs (--out r.png would be overwritten by its own plot)
    derived = [plot_path(out)]
    if args.checkpoint is None:
        derived.append(derived_output(ckpt.parent, ckpt.name, what="the checkpoint beside --out"))
    distinct_outputs(
        {
            "--out": out,
            "the convergence plot (<stem of --out>.png)": derived[0],
            "--checkpoint" if args.checkpoint else "the checkpoint beside --out": ckpt,
        }
    )
    for path in derived:  # writable (--out itself is checked by argparse)
        problem = output_problem(path, folder=False)
        if problem:
            raise UsageError(problem)
    if not args.resume and ckpt.exists():
        try:
            old = read_checkpoint(ckpt)
            unfinished = old["solver"]["nit"] < old["solver"]["max_iter"]
        except (TuneError, KeyError, TypeError):
            unfinished = True
        if unfinished:
            raise UsageError(
                f"checkpoint {ckpt} holds an unfinished run; add --resume to continue it, or "
                "delete the file to start a new one"
            )
        ckpt.unlink()  # a finished run's: the new run replaces it
    return ckpt


def _interrupted(ckpt: Path) -> int:
    """Ctrl-C during the run: say what the checkpoint holds; exit code 130."""
    try:
        st = read_checkpoint(ckpt)["solver"]
        where = f"holds iteration {st['nit']} of {st['max_iter']}"
    except (TuneError, KeyError, TypeError):
        where = None
    if where is None:
        print("armsmc: interrupted before the first checkpoint; nothing to resume",
              file=sys.stderr)  # fmt: skip
    else:
        print(
            f"armsmc: interrupted; the checkpoint {ckpt} {where}; run the same command "
            "with --resume to continue",
            file=sys.stderr,
        )
    return 130


def _print_summary(result, scn, files: list[Path], out: Path) -> None:
    """The summary printed at the end of a run (without ``--json`` or ``--quiet``)."""
    s = result.settings
    print(
        f"{s.method.upper()} on scenario '{scn.name}' (T = {scn.horizon:g} s, dt = {scn.dt:g} "
        f"s): "
        + (
            f"{s.total_budget} rollouts in batches of {s.wolves}"
            if s.method in PEER_METHODS
            else f"{s.wolves} wolves x {s.optimizer_iterations} iterations"
        )
        + f", seed {s.seed}, executor "
        f"{result.executor.get('executor')} ({result.executor.get('workers')})"
    )
    if math.isfinite(result.J):
        what = "objective" if s.has_costs else "J"
        print(f"  {what} = {result.J:.10g}   (best initial wolf {result.initial_J:.6g})")
        c = result.costs or {}
        if c.get("peak_torque") is not None:
            pk = ", ".join(f"{v:.4g}" for v in c["peak_torque"])
            print(
                f"  tracking J {c['J']:.6g}; peak |tau| {pk} N m; effort "
                f"{c['effort_total']:.4g} N^2 m^2 s; chattering {c['chattering_total']:.4g} "
                f"N m/s" + (f"; on the torque limit {c['saturation']:.1%} of the time"
                            if scn.effective_torque_limit is not None else "")
            )  # fmt: skip
    else:
        print("  J = inf: every rollout diverged; try a smaller --dt or other --bounds")
    print(
        f"  nfev {result.nfev}, wall time {result.wall_time:.3g} s"
        + (f" over {result.sessions} sessions" if result.sessions > 1 else "")
        + (
            f", {result.evaluations_per_second:.0f} evaluations/s in the iterations"
            if math.isfinite(result.evaluations_per_second)
            else ""
        )
    )
    if result.polish is not None:
        p = result.polish
        print(
            f"  polish: J {p['J_before']:.10g} -> {p['J_after']:.10g} in "
            f"{p['gradient_evaluations']} gradient evaluations ({p['cost']:g} rollout "
            f"equivalents); whole run {result.rollout_equivalents:g} of budget "
            f"{s.total_budget}"
        )
    print("  gains: " + ", ".join(f"{k}={v:.6g}" for k, v in result.gains.as_dict().items()))
    edge = result.at_bounds()
    if edge:
        print(
            "  on the edge of the search box: "
            + ", ".join(f"{k} at its {side} bound" for k, side in edge.items())
            + " (widen --bounds to see whether J improves past it)"
        )
    for f in files:
        print(f"  wrote {f}")
    print(f"  replay: armsmc simulate --gains-file {out} (with the same scenario options)")
