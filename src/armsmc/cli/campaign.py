"""``armsmc campaign``: the command line of campaigns and tuner comparisons.

Argument parsing only: the runs, statistics and checks are :mod:`armsmc.experiments.campaign`
and :mod:`armsmc.experiments.tuners`, the README and figures :mod:`armsmc.reports.campaign`
and :mod:`armsmc.reports.tuners`.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path
from typing import Any

from ..errors import ParameterError, check_choice, shorten
from ..experiments.campaign import DEFAULT_OUT_DIR, RUNS_OUT_DIR, _duration, run_campaign
from ..experiments.campaign_spec import (
    _NAME_RE,
    VARIANT_FIELDS,
    CampaignSpec,
    MonteCarlo,
    Variant,
)
from ..experiments.records import CampaignError, _inf, read_jsonl
from ..experiments.runners import EXECUTOR_NAMES
from ..experiments.tuners import TunerSpec, run_tuners
from ..io import output_folder
from ..limits import check_memory, runs_bytes
from ..reports import campaign as campaign_pages
from ..reports import tuners as tuner_pages
from ..reports.campaign import write_pages
from ..sim.executors import DASK_TIMEOUT, DaskError
from ..text import num
from ..tuning.optimize import METHODS
from .common import EXIT_CHECK_FAILED, EXIT_OK, UsageError, emit_json
from .scenario import add_scenario_args, scenario_from_args

__all__ = ["parse_seeds", "register_cli", "spec_from_args"]


def _fi(x: Any) -> str:
    """A ``J`` statistic read back from a summary, where ``null`` is ``J = inf``."""
    return num(_inf(x), 5)


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0-4,10"`` → ``(0, 1, 2, 3, 4, 10)``.

    Examples
    --------
    >>> parse_seeds("0-2, 7")
    (0, 1, 2, 7)
    """
    ranges: list[range] = []
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            continue
        lo, dash, hi = item.partition("-")
        try:
            if len(item) > 40:  # no seed or range that long is usable
                raise ValueError
            rng = range(int(lo), int(hi) + 1) if dash else range(int(lo), int(lo) + 1)
        except ValueError:
            raise ParameterError(
                f"--seeds: expected integers and ranges such as 0-29,40; got {shorten(item)}"
            ) from None
        if dash and int(hi) < int(lo):
            raise ParameterError(f"--seeds: range {item} is empty")
        ranges.append(rng)
    count = sum(len(r) for r in ranges)  # before any list is made
    check_memory(f"--seeds {shorten(text, quote=False)} ({count} seeds)", runs_bytes(count),
                 reduce="fewer seeds")  # fmt: skip
    out = [s for r in ranges for s in r]
    if not out:
        raise ParameterError(f"--seeds: expected integers and ranges such as 0-29; got {text!r}")
    if any(s < 0 for s in out):
        raise ParameterError(f"--seeds: seeds must be >= 0; got {text!r}")
    if len(set(out)) != len(out):
        raise ParameterError(f"--seeds: a seed appears twice in {text!r}")
    return tuple(out)


def register_cli(sub: argparse._SubParsersAction) -> None:
    """Add ``armsmc campaign`` to the subcommands of the ``armsmc`` parser."""
    p = sub.add_parser(
        "campaign",
        help="many tuning runs (optimizers × seeds), statistics, significance, robustness",
        description="Tune the NSMC gains once per optimizer × seed (× scenario variant), each "
        "run inside one worker (a local process pool or a Dask cluster), then sweep every "
        "run's best gains over Monte Carlo cases (disturbance, plant ±x %). Writes "
        "<out-dir>/<name>/: runs.jsonl and robustness.jsonl (one line per finished task; a "
        "restart skips what is there), summary.json, README.md (best/worst/mean/median/std "
        "of J, Wilcoxon rank-sum EGWO vs GWO), convergence.png and robustness.png.",
    )
    add_scenario_args(p, gains=False)
    r = p.add_argument_group("runs")
    seeds = r.add_mutually_exclusive_group()
    seeds.add_argument("--runs", type=int, help="seeds 0..N-1 (default 30)")
    seeds.add_argument("--seeds", help="optimizer seeds, e.g. 0-29 or 1,5,9")
    r.add_argument(
        "--optimizers", default="gwo,egwo", help="comma list of gwo, egwo (default both)"
    )
    r.add_argument(
        "--tuners",
        help="a tuner comparison instead (armsmc.experiments.tuners): comma list of gwo, egwo, "
        "egwo-polish, de, de-polish, cma, random, each given the budget wolves x "
        "(iterations + 1); success rates, Friedman and Holm-corrected Wilcoxon tests",
    )
    r.add_argument("--wolves", type=int, default=20, help="population size (default 20)")
    r.add_argument("--iterations", type=int, default=100, help="iterations (default 100)")
    r.add_argument(
        "--bounds", help="search box as name=lo:hi pairs, e.g. kp1=1:500 (default: the scenario's)"
    )
    r.add_argument(
        "--variant",
        action="append",
        metavar="LABEL[:field=value,...]",
        help="a scenario variant (repeatable), e.g. noisy:noise_std=2 or tanh:switching=tanh; "
        f"fields: {', '.join(VARIANT_FIELDS)} (default: the scenario as given)",
    )
    m = p.add_argument_group("robustness sweep")
    m.add_argument(
        "--mc", type=int, default=100, help="Monte Carlo cases per run (default 100; 0: none)"
    )
    m.add_argument(
        "--mc-sigma", type=float, default=2.0, help="disturbance σ of the cases (default 2)"
    )
    m.add_argument(
        "--mc-perturb",
        default="10",
        help="every plant parameter but g perturbed uniformly by ±this %% (default 10), or "
        "only some, each by its own: m3=10%%,m6=20%%",
    )
    m.add_argument("--mc-seed", type=int, default=0, help="seed of the cases (default 0)")
    e = p.add_argument_group("execution and output")
    e.add_argument("--executor", default="local", help="local (default: a process pool) or dask")
    e.add_argument(
        "--scheduler",
        help="Dask scheduler address tcp://HOST:PORT (--executor dask; default: a LocalCluster "
        "on loopback)",
    )
    e.add_argument(
        "--workers", type=int, help="processes of the pool or LocalCluster (default: all cores)"
    )
    e.add_argument(
        "--dask-timeout",
        type=float,
        default=DASK_TIMEOUT,
        metavar="SECONDS",
        help="--executor dask: give up (exit 2, finished runs kept) after this long with no "
        f"worker in the cluster and no task finished (default {DASK_TIMEOUT:g})",
    )
    e.add_argument("--name", help="campaign folder name (default <scenario>-<runs>, e.g. paper-30)")
    e.add_argument(
        "--out-dir",
        type=output_folder,
        help=f"parent folder (default {RUNS_OUT_DIR}; with --check {DEFAULT_OUT_DIR}, the "
        f"committed campaigns, which --out-dir {DEFAULT_OUT_DIR} regenerates)",
    )
    e.add_argument(
        "--check",
        action="store_true",
        help="run nothing; exit 1 if the campaign's recorded inputs, generated code or "
        "statistics differ from what this version computes",
    )
    e.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    e.add_argument("--quiet", action="store_true", help="no progress and no summary")
    p.set_defaults(func=_cmd_campaign)


def _mc_perturb(text: str) -> tuple[float, tuple]:
    """``--mc-perturb``: one percentage for every parameter, or ``name=pct[%],…``."""
    text = str(text).strip()
    try:
        return float(text.rstrip("%")), ()
    except ValueError:
        pass
    each = []
    for part in text.split(","):
        name, eq, pct = part.partition("=")
        try:
            value = float(pct.strip().rstrip("%"))
        except ValueError:
            value = None
        if not eq or not name.strip() or value is None:
            raise UsageError(
                f"--mc-perturb: expected a percentage or name=percent pairs such as "
                f"m3=10%,m6=20%; got {text!r}"
            )
        each.append((name.strip(), value))
    return 10.0, tuple(each)


def spec_from_args(args: argparse.Namespace) -> CampaignSpec:
    """The :class:`CampaignSpec` of the ``armsmc campaign`` options."""
    from ..tuning.tune import parse_bounds

    scn, _ = scenario_from_args(args)
    if args.runs is not None:
        if args.runs < 1:
            raise UsageError(f"--runs must be an integer >= 1; got {args.runs}")
        check_memory(f"--runs {args.runs}", runs_bytes(args.runs), reduce="a smaller --runs")
        seeds = tuple(range(args.runs))
    elif args.seeds is not None:
        seeds = parse_seeds(args.seeds)
    else:
        seeds = tuple(range(30))
    optimizers = tuple(o.strip() for o in args.optimizers.split(",") if o.strip())
    for o in optimizers:
        check_choice("--optimizers", o, METHODS)
    variants = tuple(Variant.parse(t) for t in args.variant) if args.variant else (Variant(),)
    name = args.name
    if name is None:
        # A modified scenario's name, e.g. "paper (modified: horizon)", as a folder name.
        name = re.sub(r"[^A-Za-z0-9._+-]+", "-", scn.name).strip("-") + f"-{len(seeds)}"
        if not _NAME_RE.match(name):
            raise UsageError(f"give --name: the default {name!r} is not a folder name")
    elif not _NAME_RE.match(name):
        raise UsageError(f"--name must be 1-80 letters, digits or ._+- (no '/'); got {name!r}")
    perturb, each = _mc_perturb(args.mc_perturb)
    try:
        mc = MonteCarlo(
            cases=args.mc, sigma=args.mc_sigma, perturb=perturb, seed=args.mc_seed, each=each
        )
        mc.names(scn.arm)
    except ParameterError as exc:
        raise UsageError(f"--{exc}") from None
    return CampaignSpec(
        name=name,
        scenario=scn,
        optimizers=optimizers,
        seeds=seeds,
        wolves=args.wolves,
        iterations=args.iterations,
        bounds=parse_bounds(args.bounds) if args.bounds is not None else None,
        variants=variants,
        mc=mc,
    )


def _cmd_campaign(args: argparse.Namespace) -> int:
    if args.out_dir is None:
        args.out_dir = DEFAULT_OUT_DIR if args.check else RUNS_OUT_DIR
    if args.check:
        return _cmd_check(args)
    if args.tuners is not None:
        return _cmd_tuners(args)
    check_choice("--executor", args.executor, EXECUTOR_NAMES)
    if args.scheduler is not None and args.executor != "dask":
        raise UsageError("--scheduler needs --executor dask")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be an integer >= 1; got {args.workers}")
    if not 0 < args.dask_timeout < math.inf:
        raise UsageError(f"--dask-timeout must be a number of seconds > 0; got {args.dask_timeout}")
    if args.workers is not None and args.scheduler is not None:
        raise UsageError(
            "--workers does not apply with --scheduler (the cluster has its own workers)"
        )
    spec = spec_from_args(args)
    progress = not args.quiet and not args.json
    folder = Path(args.out_dir) / spec.name
    if args.executor == "dask":
        # Dask logs its own tracebacks when the scheduler goes away; the campaign reports
        # that as one line (DaskError) and keeps what finished.
        import logging

        try:
            import distributed  # noqa: F401 - its loggers exist once it is imported
        except ImportError:
            pass  # DaskExecutor says how to install it
        for name in ["distributed", *logging.root.manager.loggerDict]:
            if name == "distributed" or name.startswith("distributed."):
                logging.getLogger(name).setLevel(logging.CRITICAL)
    try:
        summary = run_campaign(
            spec,
            args.out_dir,
            executor=args.executor,
            workers=args.workers,
            scheduler=args.scheduler,
            backend=args.backend,
            progress=progress,
            dask_timeout=args.dask_timeout,
        )
        *figures, readme = write_pages(folder, summary)
        summary["files"] = [*map(str, figures), *summary["files"], str(readme)]
    except DaskError as exc:
        done, _ = read_jsonl(folder / "runs.jsonl")
        raise CampaignError(
            f"{exc}; {len(done)} finished runs are in {folder}/runs.jsonl; run the same "
            "command again to continue"
        ) from None
    except KeyboardInterrupt:
        done, _ = read_jsonl(folder / "runs.jsonl")
        print(
            f"armsmc: interrupted; {len(done)} finished runs are in {folder}/runs.jsonl; run "
            "the same command again to continue",
            file=sys.stderr,
        )
        return 130
    if args.json:
        emit_json(summary)
    elif not args.quiet:
        _print_summary(spec, summary, folder)
    return EXIT_OK


def _print_summary(spec: CampaignSpec, summary: dict[str, Any], folder: Path) -> None:
    """The statistics of a finished session on stdout, and where the report is."""
    res, ses = summary["results"], summary["session"]
    print(
        f"campaign {spec.name}: {len(spec.seeds)} seeds × {', '.join(spec.optimizers)}, "
        f"{spec.wolves} wolves × {spec.iterations} iterations; wall time "
        f"{_duration(ses['wall_time'])} ({ses['runs_computed']} runs computed, "
        f"{ses['runs_reused']} reused)"
    )
    print(
        f"  {'variant':<10} {'opt':<5} {'best':>10} {'worst':>10} {'mean':>10} {'median':>10} "
        f"{'std':>9}"
    )
    for g in res["groups"]:
        j = g["J"]
        print(
            f"  {g['variant']:<10} {g['optimizer']:<5} {_fi(j['best']):>10} {_fi(j['worst']):>10} "
            f"{_fi(j['mean']):>10} {_fi(j['median']):>10} "
            f"{'undefined' if 'std' in (j.get('undefined') or {}) else num(j['std'], 3):>9}"
        )
    if res["groups"] and all(g["J"]["n_diverged"] == g["J"]["n"] for g in res["groups"]):
        print("  every run diverged (J = ∞): std undefined, no test computed; see the report")
    for t in res["tests"]:
        print(f"  rank-sum EGWO vs GWO ({t['variant']}): {t['J']['verdict']}")
        if "robustness" in t:
            print(f"  robustness ({t['variant']}): {t['robustness']['verdict']}")
    print(f"  report: {folder / 'README.md'}")


def _cmd_check(args: argparse.Namespace) -> int:
    """``armsmc campaign --check --name NAME``: exit 1 when the folder is stale."""
    if args.name is None:
        raise UsageError("--check needs --name (the campaign folder to check)")
    if not _NAME_RE.match(args.name):
        raise UsageError(
            f"--name must be 1-80 letters, digits or ._+- (no '/'); got {shorten(args.name)}"
        )
    folder = Path(args.out_dir) / args.name
    stale = _check_any(folder)
    if args.json:
        emit_json({"check": "stale" if stale else "fresh", "stale": stale, "folder": folder})
    elif stale:
        print(
            f"stale: {folder}: {'; '.join(stale)}; rerun the command in {folder}/README.md "
            f"with --out-dir {args.out_dir} (after deleting the folder if the inputs "
            "changed) and commit the result",
            file=sys.stderr,
        )
    else:
        print(f"fresh: {folder} records this version's inputs and its statistics match")
    return EXIT_CHECK_FAILED if stale else EXIT_OK


def _check_any(folder: Path) -> list[str]:
    """:func:`armsmc.reports.campaign.check_folder`, or
    :func:`armsmc.reports.tuners.check_folder` for a tuner comparison."""
    try:
        fmt = json.loads((folder / "summary.json").read_text(encoding="utf-8")).get("format")
    except (OSError, ValueError, AttributeError, RecursionError):
        fmt = None
    if fmt == "armsmc.tuners.summary/1":
        return tuner_pages.check_folder(folder)
    return campaign_pages.check_folder(folder)


def _cmd_tuners(args: argparse.Namespace) -> int:
    """``armsmc campaign --tuners ...``: a tuner comparison (:mod:`armsmc.experiments.tuners`)."""

    if args.executor != "local" or args.scheduler is not None:
        raise UsageError("--tuners runs on the local process pool (no --executor dask yet)")
    scn, _ = scenario_from_args(args)
    seeds = parse_seeds(args.seeds) if args.seeds else tuple(range(args.runs or 30))
    tuners = tuple(t.strip() for t in args.tuners.split(",") if t.strip())
    name = args.name or f"tuners-{len(seeds)}"
    if not _NAME_RE.match(name):
        raise UsageError(f"--name must be 1-80 letters, digits or ._+- (no '/'); got {name!r}")
    spec = TunerSpec(name=name, scenario=scn, tuners=tuners, seeds=seeds, wolves=args.wolves,
                     iterations=args.iterations)  # fmt: skip
    summary = run_tuners(spec, Path(args.out_dir), workers=args.workers,
                         progress=not (args.quiet or args.json))  # fmt: skip
    tuner_pages.write_pages(Path(args.out_dir) / name, summary)
    if args.json:
        emit_json(summary)
    elif not args.quiet:
        for t, d in summary["results"]["stats"]["tuners"].items():
            print(f"  {t:<12} success {d['successes']}/{d['n']}, median J {d['median']:.6g}")
        print(f"  report: {Path(args.out_dir) / name / 'README.md'}")
    return EXIT_OK
