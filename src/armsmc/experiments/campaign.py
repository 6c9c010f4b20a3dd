"""Campaigns: many tuning runs, their statistics and a robustness sweep (``armsmc campaign``).

A campaign tunes the NSMC gains once per optimizer × seed × scenario variant (each *run* is
one :func:`armsmc.tuning.tune.tune` of its own, computed entirely inside one worker), then sweeps
each run's best gains over ``--mc M`` Monte Carlo cases (disturbance seed, σ and plant
parameters perturbed around the nominal model), and writes statistics the way
metaheuristic papers report them: best, worst, mean, median and standard deviation of ``J``
per optimizer, a Wilcoxon rank-sum test EGWO vs GWO, convergence bands and robustness
distributions.

Executors
---------
``local`` (default)
    A :class:`concurrent.futures.ProcessPoolExecutor` on this machine (``forkserver``), one
    run per worker process at a time; a pool whose worker died is rebuilt and the lost
    tasks are submitted again (at most :data:`RETRIES` times each).
``dask``
    A Dask distributed cluster (:class:`armsmc.sim.executors.DaskExecutor`): the scheduler at
    ``--scheduler tcp://HOST:PORT``, or a ``LocalCluster`` on loopback. Tasks are submitted
    with ``retries``; a task whose worker dies is rescheduled by the scheduler. A lost
    scheduler, or a cluster with no worker and no finished task for ``--dask-timeout``
    seconds (default 300), ends the session with one line; what finished is kept.

Every worker builds or loads the compiled library itself from the generated source through
the content-hash cache (nothing binary is shipped) and evaluates its populations serially
(``executor="serial"`` of :func:`~armsmc.tuning.tune.tune`: no oversubscription when several runs
share a machine). The same seeds give the same numbers on every executor.

Files (``<out-dir>/<name>/``)
-----------------------------
``runs.jsonl``
    One JSON object per finished run, appended, flushed and fsynced as the run finishes:
    the key (``variant``, ``optimizer``, ``seed``, ``settings`` — a hash of everything else
    that determines the run: scenario, wolves, iterations, bounds, armsmc version), ``J``,
    ``initial_J``, ``gains``, ``history`` (best ``J`` after each iteration), ``nfev``,
    ``nit``, ``wall_time``. Non-finite numbers (a diverged rollout's ``J = inf``) are
    ``null``. A restart skips the runs already in the file; a torn last line (a kill while
    writing) is detected, cut off and its run done again.
``robustness.jsonl``
    Likewise, one object per run's sweep: the run's key, ``mc`` (a hash of the sweep's
    settings) and ``J`` per case.
``campaign.json``
    The settings the campaign was started with (scenario, wolves, iterations, bounds,
    armsmc version); a restart with others is refused. Seeds, optimizers, variants and the
    robustness sweep may change: runs already done are reused, the new ones are added.
``summary.json``
    The statistics, rewritten at the end of every session from the two results files.
``README.md``, ``convergence.png``, ``robustness.png``
    The Markdown report and the figures, rendered from ``summary.json`` (and
    ``robustness.jsonl``) by :mod:`armsmc.reports.campaign` after every session of
    ``armsmc campaign``. ``armsmc campaign --check`` verifies the statistics
    (:func:`check_campaign`) and the README.

The command line is :mod:`armsmc.cli.campaign`.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..analysis.optimizer_stats import ALPHA, _f, _finite_quantile, compare, describe_J
from ..control.scenario import Gains, gain_names
from ..errors import ArmsmcError, ParameterError, check_choice
from ..io import atomic_write_json
from ..sim.executors import (
    DASK_TIMEOUT,
    DaskExecutor,
    cpu_count,
)
from .campaign_spec import CampaignSpec, MonteCarlo, RobustnessTask, RunTask, Variant
from .records import (
    ROBUSTNESS_FORMAT,
    RUN_FORMAT,
    CampaignError,
    _index,
    _inf,
    _num,
    _rob_key,
    _run_key,
    _Store,
    check_results_files,
    duplicates,
    read_jsonl,
)
from .runners import _check_executor, _make_runner

__all__ = [
    "ALPHA",
    "CampaignError",
    "CampaignSpec",
    "MonteCarlo",
    "RunTask",
    "Variant",
    "check_campaign",
    "read_jsonl",
    "read_summary",
    "robustness_task",
    "run_campaign",
    "run_task",
    "summarize",
]

MANIFEST_FORMAT = "armsmc.campaign/1"
SUMMARY_FORMAT = "armsmc.campaign.summary/1"
DEFAULT_OUT_DIR = Path("reports/campaign")
#: Where ``armsmc campaign`` writes by default (``runs/`` is not committed); ``--check``
#: checks the committed campaigns in :data:`DEFAULT_OUT_DIR`, and ``--out-dir
#: reports/campaign`` writes there.
RUNS_OUT_DIR = Path("runs/campaign")
#: A run "finds the best" when its J is within this relative distance of the best J of any
#: run of its variant (the success rate of the summary table).
NEAR_BEST = 1e-3


# --------------------------------------------------------------------------- tasks


def run_task(task: RunTask) -> dict[str, Any]:
    """One tuning run inside a worker → its line of ``runs.jsonl``.

    The worker loads (or generates and compiles, once) the library through the content-hash
    cache and evaluates every population serially.
    """
    from ..tuning.tune import tune

    r = tune(task.scenario, task.settings, executor="serial", backend=task.backend)
    return {
        "format": RUN_FORMAT,
        **task.key_dict(),
        "J": _num(r.J),
        "initial_J": _num(r.initial_J),
        "gains": r.gains.as_dict(),
        "history": [_num(v) for v in r.history],
        "nfev": r.nfev,
        "nit": r.nit,
        "success": r.success,
        "scenario_digest": task.scenario.digest(),
        "armsmc_version": __version__,
        "wall_time": r.wall_time,
    }


def robustness_task(task: RobustnessTask) -> dict[str, Any]:
    """One run's sweep over the Monte Carlo cases → its line of ``robustness.jsonl``.

    Each case is one :func:`armsmc.sim.simulate.rollout` of the run's best gains.
    """
    from ..sim.simulate import rollout

    t0 = time.perf_counter()
    gains = Gains.from_vector("nsmc", task.gains)
    J = [
        rollout(task.mc.scenario(task.scenario, case), gains, backend=task.backend).J
        for case in task.mc.draw(task.scenario.arm)
    ]
    variant, optimizer, seed, settings = task.run_key
    return {
        "format": ROBUSTNESS_FORMAT,
        "variant": variant,
        "optimizer": optimizer,
        "seed": seed,
        "settings": settings,
        "mc": task.mc.digest(),
        "J": [_num(v) for v in J],
        "n_diverged": int(sum(not math.isfinite(v) for v in J)),
        "wall_time": time.perf_counter() - t0,
    }


# --------------------------------------------------------------------------- statistics


def summarize(
    spec: CampaignSpec,
    runs: Mapping[tuple, Mapping[str, Any]],
    robustness: Mapping[tuple, Mapping[str, Any]],
) -> dict[str, Any]:
    """The statistics of ``summary.json["results"]`` from the records of the two files.

    ``runs`` maps run keys to ``runs.jsonl`` records (every run of ``spec`` must be there),
    ``robustness`` maps robustness keys to ``robustness.jsonl`` records (every run's, when
    ``spec.mc.cases > 0``).
    """
    mc_hash = spec.mc.digest()
    groups, tests = [], []
    for v in spec.variants:
        h = spec.settings_hash(v.label)
        box = spec.tune_settings(v.label, spec.optimizers[0], 0).bounds
        per_opt = {}
        for o in spec.optimizers:
            lines = [runs[(v.label, o, s, h)] for s in spec.seeds]
            J = np.array([_inf(r["J"]) for r in lines])
            curves = np.array([[_inf(r["initial_J"]), *map(_inf, r["history"])] for r in lines])
            ib = int(np.argmin(J))
            g: dict[str, Any] = {
                "variant": v.label,
                "optimizer": o,
                "seeds": list(spec.seeds),
                "J_per_run": J.tolist(),
                "J": describe_J(J),
                "best_run": {
                    "seed": lines[ib]["seed"],
                    "J": float(J[ib]),
                    "gains": lines[ib]["gains"],
                    "at_bounds": at_bounds(lines[ib]["gains"], box),
                },
                "nfev_per_run": int(lines[0]["nfev"]),
                "run_wall_time": describe_J([r["wall_time"] for r in lines]),
                "convergence": {
                    "q1": _finite_quantile(curves, 0.25, axis=0).tolist(),
                    "median": _finite_quantile(curves, 0.5, axis=0).tolist(),
                    "q3": _finite_quantile(curves, 0.75, axis=0).tolist(),
                },
                "robustness": None,
            }
            if spec.mc.cases > 0:
                rob = [robustness[(v.label, o, s, h, mc_hash)] for s in spec.seeds]
                M = np.array([[_inf(x) for x in r["J"]] for r in rob])  # runs x cases
                per_run_median = _finite_quantile(M, 0.5, axis=1)
                g["robustness"] = {
                    "cases": spec.mc.cases,
                    "pooled": {
                        "n": int(M.size),
                        "n_diverged": int(np.sum(~np.isfinite(M))),
                        "q1": float(_finite_quantile(M, 0.25)),
                        "median": float(_finite_quantile(M, 0.5)),
                        "q3": float(_finite_quantile(M, 0.75)),
                        "worst": float(np.max(M)),
                    },
                    "per_run_median": describe_J(per_run_median),
                    "per_run_median_values": per_run_median.tolist(),
                }
            per_opt[o] = g
            groups.append(g)
        # Success rate: runs within NEAR_BEST of the best J any run of the variant found.
        best_any = min(g["J"]["best"] for g in per_opt.values())
        for g in per_opt.values():
            J = np.asarray(g["J_per_run"], dtype=float)
            g["near_best"] = {
                "rtol": NEAR_BEST,
                "J_best_any": best_any,
                "n": int(np.sum(np.isfinite(J) & (J <= best_any * (1.0 + NEAR_BEST)))),
            }
        if "egwo" in per_opt and "gwo" in per_opt:
            e, gw = per_opt["egwo"], per_opt["gwo"]
            t = {"variant": v.label, "J": compare(e["J_per_run"], gw["J_per_run"], "J")}
            if spec.mc.cases > 0:
                t["robustness"] = compare(
                    e["robustness"]["per_run_median_values"],
                    gw["robustness"]["per_run_median_values"],
                    "per-run median J over the Monte Carlo cases",
                )
            tests.append(t)
    return {"groups": groups, "tests": tests, "mc_cases": spec.mc.draw(spec.scenario.arm)}


def _ordered(gains: Mapping[str, float]) -> tuple[str, ...]:
    """The names of a recorded gain vector in the order of the compiled vector."""
    return gain_names((len(gains) - 3) // 2)


def at_bounds(
    gains: Mapping[str, float], box: Mapping[str, tuple[float, float]], rtol: float = 1e-3
) -> dict[str, str]:
    """The gains within ``rtol`` of the box's width from a bound: name → "lower"/"upper"."""
    out = {}
    for n in _ordered(gains):
        lo, hi = box[n]
        tol = rtol * (hi - lo)
        if gains[n] <= lo + tol:
            out[n] = "lower"
        elif gains[n] >= hi - tol:
            out[n] = "upper"
    return out


def _clean(obj: Any) -> Any:
    """JSON-able copy: non-finite floats as None, tuples as lists."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return _num(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


# --------------------------------------------------------------------------- inputs, check


def code_fingerprints(spec: CampaignSpec) -> dict[str, dict[str, str]]:
    """SHA-256 (16 hex digits) of the generated C of each variant's closed loop, without its
    comments (:func:`armsmc.sim.codegen.code_fingerprint`): the one the tuning runs use and
    the general one of the robustness sweep (the source does not depend on the machine, the
    horizon or the thread count). It changes with the laws, the model, code generation or
    the CasADi version, not with the words of the header."""
    from ..control.laws import LawSpec
    from ..sim.codegen import BuildKey, code_fingerprint, generate_source

    out = {}
    for v in spec.variants:
        scn = spec.variant_scenario(v.label)
        tune_key = BuildKey(LawSpec.for_rollout(scn, "nsmc"))
        d = {"tuning": code_fingerprint(generate_source(tune_key))}
        if spec.mc.cases > 0:
            mscn = spec.mc.scenario(scn, spec.mc.draw(scn.arm)[0])
            rob_key = BuildKey(LawSpec.for_rollout(mscn, "nsmc"))
            d["robustness"] = code_fingerprint(generate_source(rob_key))
        out[v.label] = d
    return out


def campaign_inputs(spec: CampaignSpec) -> dict[str, Any]:
    """What ``summary.json["inputs"]`` records and ``--check`` compares with this version.

    NumPy's and SciPy's versions are recorded in ``summary.json["environment"]`` instead: a
    change of theirs that alters a number shows up as statistics that no longer match the
    results files.
    """
    import casadi

    return _clean(
        {
            "spec": spec.to_dict(),
            "armsmc_version": __version__,
            "casadi_version": casadi.__version__,
            "settings_hashes": {v.label: spec.settings_hash(v.label) for v in spec.variants},
            "mc_hash": spec.mc.digest(),
            "code": code_fingerprints(spec),
        }
    )


def read_summary(folder: str | Path) -> tuple[dict[str, Any], CampaignSpec]:
    """``(summary.json, its spec)`` of a campaign folder; :class:`CampaignError` with one
    line when the file is missing or unreadable."""
    path = Path(folder) / "summary.json"
    if not path.is_file():
        raise CampaignError(f"{path} is missing")
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
        recorded = summary["inputs"]
        spec = CampaignSpec.from_dict(recorded["spec"])
    except UnicodeDecodeError as exc:
        raise CampaignError(
            f"{path} is unreadable (not UTF-8 text: byte "
            f"0x{exc.object[exc.start]:02x} at offset {exc.start})"
        ) from None
    except RecursionError:
        raise CampaignError(f"{path} is unreadable (too deeply nested)") from None
    except (json.JSONDecodeError, KeyError, TypeError, ArmsmcError) as exc:
        raise CampaignError(f"{path} is unreadable ({exc})") from None
    return summary, spec


def check_campaign(folder: str | Path) -> list[str]:
    """What is stale in a campaign folder's data (empty: fresh).

    The inputs recorded in ``summary.json`` are recomputed with this version of armsmc
    (versions, settings hashes, fingerprints of the generated code) and the statistics are
    recomputed from ``runs.jsonl`` and ``robustness.jsonl``; each difference is one entry.
    (The README is checked by :func:`armsmc.reports.campaign.check_folder`, which adds it.)
    """
    folder = Path(folder)
    check_results_files(folder)
    try:
        summary, spec = read_summary(folder)
    except CampaignError as exc:
        return [str(exc)]
    recorded = summary["inputs"]
    stale = []
    now = campaign_inputs(spec)
    for k, v in now.items():
        if recorded.get(k) != v:
            stale.append(f"inputs.{k}")
    try:
        run_lines = read_jsonl(folder / "runs.jsonl", RUN_FORMAT)[0]
        rob_lines = read_jsonl(folder / "robustness.jsonl", ROBUSTNESS_FORMAT)[0]
        for lines, key, name in ((run_lines, _run_key, "runs.jsonl"),
                                 (rob_lines, _rob_key, "robustness.jsonl")):  # fmt: skip
            repeated, conflicting = duplicates(lines, key, name)
            stale += conflicting + repeated
        runs = _index(run_lines, _run_key)
        rob = _index(rob_lines, _rob_key)
        results = _clean(summarize(spec, runs, rob))
    except KeyError:
        stale.append("runs.jsonl/robustness.jsonl lack runs of the campaign")
    except CampaignError as exc:
        stale.append(str(exc))
    else:
        if results != summary.get("results"):
            stale.append("summary.json does not match runs.jsonl/robustness.jsonl")
    return stale


# --------------------------------------------------------------------------- the campaign


class _Progress:
    """Lines on stderr: runs done / total and an ETA (nothing when disabled)."""

    def __init__(
        self, enabled: bool, name: str, total: int, todo: int, rob_total: int, rob_todo: int
    ) -> None:
        self.enabled, self.name = enabled, name
        self.total, self.todo, self.done = total, todo, total - todo
        self.rob_total, self.rob_todo, self.rob_done = rob_total, rob_todo, rob_total - rob_todo
        self.t0 = time.perf_counter()
        self.new_runs = self.new_rob = 0

    def say(self, msg: str) -> None:
        if self.enabled:
            print(f"campaign {self.name}: {msg}", file=sys.stderr, flush=True)

    def _eta(self, done: int, todo: int) -> str:
        if done == 0 or todo <= done:
            return ""
        left = (time.perf_counter() - self.t0) / done * (todo - done)
        return f", ETA {_duration(left)}"

    def run(self, line: Mapping[str, Any]) -> None:
        self.done += 1
        self.new_runs += 1
        v = "" if line["variant"] == "base" else f" [{line['variant']}]"
        self.say(
            f"runs {self.done}/{self.total}: {line['optimizer']} seed {line['seed']}{v} "
            f"J = {_f(_inf(line['J']))} ({line['wall_time']:.1f} s)"
            f"{self._eta(self.new_runs, self.todo)}"
        )

    def rob(self, line: Mapping[str, Any]) -> None:
        self.rob_done += 1
        self.new_rob += 1
        if self.new_runs >= self.todo:  # after the runs, report the sweeps too
            self.say(f"robustness {self.rob_done}/{self.rob_total}")


def _duration(s: float) -> str:
    if s < 90:
        return f"{s:.0f} s"
    if s < 5400:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"


def _previous_sessions(path: Path) -> list[dict[str, Any]]:
    """The sessions recorded in an existing ``summary.json`` (those that computed runs)."""
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, RecursionError):
        return []
    if not isinstance(old, dict):
        return []
    sessions = old.get("sessions")
    if sessions is None and isinstance(old.get("session"), dict):  # format of 8cc2986
        s = old["session"]
        sessions = [s] if s.get("runs_computed") or s.get("robustness_computed") else []
    if not isinstance(sessions, list):
        return []
    return [dict(s) for s in sessions if isinstance(s, dict)]


def _check_manifest(folder: Path, spec: CampaignSpec) -> None:
    path = folder / "campaign.json"
    now = _clean(spec.settings_dict())
    if path.exists():
        try:
            rec = json.loads(path.read_text(encoding="utf-8"))
            old = rec["settings"]
            if not isinstance(old, dict):
                raise TypeError(old)
        except (json.JSONDecodeError, KeyError, TypeError, UnicodeDecodeError, RecursionError):
            raise CampaignError(f"{path} is unreadable; delete the folder to start over") from None
        if old != now:
            diff = []
            for k in now:
                if old.get(k) != now[k]:
                    if isinstance(now[k], dict) and isinstance(old.get(k), dict):
                        sub = [f"{k}.{s}" for s in now[k] if old[k].get(s) != now[k][s]]
                        diff += sub or [k]
                    else:
                        diff.append(k)
            raise CampaignError(
                f"campaign {spec.name} in {folder} was started with other settings "
                f"({', '.join(diff)} differ); use another --name, or delete the folder"
            )
        return
    atomic_write_json(
        path,
        {"format": MANIFEST_FORMAT, "name": spec.name, "settings": now},
        follow_links=False,
    )


def run_campaign(
    spec: CampaignSpec,
    out_dir: str | Path = RUNS_OUT_DIR,
    *,
    executor: str | DaskExecutor = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    backend: str = "auto",
    progress: bool = False,
    dask_timeout: float = DASK_TIMEOUT,
) -> dict[str, Any]:
    """Run (or continue) a campaign and write its data in the folder ``out_dir/spec.name``:
    ``runs.jsonl``, ``robustness.jsonl``, ``campaign.json`` and ``summary.json``
    (:func:`armsmc.reports.campaign.write_pages` then writes its README and figures).

    Parameters
    ----------
    spec : CampaignSpec
    out_dir : path, default ``runs/campaign`` (the committed campaigns are in
        ``reports/campaign``)
    executor : {"local", "dask", "inline"} or DaskExecutor
        ``local``: a process pool on this machine; ``dask``: a Dask cluster (``scheduler``
        or a LocalCluster); ``inline``: every task in this process, one after the other (no
        worker to lose; for tests and debugging); a :class:`DaskExecutor` is used and left
        open.
    workers : int, optional
        Processes of the local pool or the LocalCluster (default: the cores available).
    scheduler : str, optional
        Dask scheduler address (``executor="dask"`` only).
    backend : {"auto", "c", "vm"}
    progress : bool
        Runs done / total and an ETA on stderr.
    dask_timeout : float, default 300
        ``executor="dask"``: seconds with no worker in the cluster and no task finished
        before the campaign gives up (:class:`~armsmc.sim.executors.DaskError`).

    Returns
    -------
    dict
        The contents of ``summary.json`` plus ``"session"`` (this session: executor, wall
        time, runs computed and reused) and ``"files"``.

    Raises
    ------
    CampaignError
        Another campaign holds the folder, it was started with other settings, a results
        file has a corrupt line (other than a torn last one), or a task kept losing its
        worker.
    KeyboardInterrupt
        Propagated; every run finished before it is in ``runs.jsonl``.

    Examples
    --------
    >>> from armsmc.params import PAPER
    >>> spec = CampaignSpec("demo", scenario=PAPER.replace(horizon=0.2), seeds=(0, 1),
    ...                     wolves=4, iterations=2, mc=MonteCarlo(cases=2))
    >>> s = run_campaign(spec, "campaigns", executor="inline")  # doctest: +SKIP
    >>> [(g["optimizer"], g["J"]["median"]) for g in s["results"]["groups"]]  # doctest: +SKIP
    """
    from ..sim.codegen import BACKENDS

    t0 = time.perf_counter()
    load_at_start = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    if not isinstance(spec, CampaignSpec):
        raise ParameterError(f"spec must be a CampaignSpec; got {type(spec).__name__}")
    check_choice("backend", backend, BACKENDS)
    _check_executor(executor, workers, scheduler)
    folder = Path(out_dir) / spec.name
    folder.mkdir(parents=True, exist_ok=True)
    check_results_files(folder)
    runs_store = _Store(folder / "runs.jsonl", RUN_FORMAT)
    rob_store = _Store(folder / "robustness.jsonl", ROBUSTNESS_FORMAT)
    try:
        runs, rob, repeated = _open_results(folder, spec, runs_store, rob_store)
        plan = _Plan(spec, runs, rob, backend)
        bar = _Progress(progress, spec.name, len(plan.tasks), len(plan.todo), plan.n_rob,
                        plan.n_rob_todo)  # fmt: skip
        for msg in repeated:
            bar.say(f"note: {msg}; the first is used")
        for store in (runs_store, rob_store):
            if store.repaired:
                bar.say(f"cut off a torn last line ({store.repaired} bytes) of {store.path.name}")
        if plan.todo or plan.rob_todo:
            runner = _make_runner(executor, workers, scheduler, backend, dask_timeout)
            try:
                computed = _execute(plan, runner, runs_store, rob_store, bar)
                description = runner.describe()
            finally:
                runner.close()
        else:
            bar.say(f"all {len(plan.tasks)} runs are in runs.jsonl; writing the report")
            computed = {"runs": 0, "robustness": 0}
            description = {"executor": "none (every run was already done)"}
        results = summarize(spec, runs, rob)
        session = _clean(
            {
                "executor": description,
                "wall_time": time.perf_counter() - t0,
                "runs_computed": computed["runs"],
                "runs_reused": len(plan.tasks) - computed["runs"],
                "robustness_computed": computed["robustness"],
                "cpu_count": cpu_count(),
                "load_average_at_start": load_at_start,
            }
        )
        summary = _summary(folder, spec, results, session)
        session["wall_time"] = time.perf_counter() - t0
        files = [atomic_write_json(folder / "summary.json", summary, follow_links=False)]
        return {**summary, "session": session, "files": [str(f) for f in files]}
    finally:
        runs_store.close()
        rob_store.close()


def _open_results(
    folder: Path, spec: CampaignSpec, runs_store: _Store, rob_store: _Store
) -> tuple[dict[tuple, dict[str, Any]], dict[tuple, dict[str, Any]], list[str]]:
    """Lock and read the two results files and check the settings: ``(runs, robustness,
    notes on repeated records)``; :class:`CampaignError` on conflicting records."""
    old_runs = runs_store.open()
    old_rob = rob_store.open()
    _check_manifest(folder, spec)
    repeated = []
    for lines, key, store in ((old_runs, _run_key, runs_store),
                              (old_rob, _rob_key, rob_store)):  # fmt: skip
        same, conflicting = duplicates(lines, key, store.path.name)
        if conflicting:
            raise CampaignError(
                f"{conflicting[0]} in {folder}"
                + (f" (and {len(conflicting) - 1} more)" if len(conflicting) > 1 else "")
                + "; delete the wrong lines (or the file) and run again"
            )
        repeated += same
    return _index(old_runs, _run_key), _index(old_rob, _rob_key), repeated


class _Plan:
    """What a session has to do: every run of the spec, those not yet in ``runs``, and the
    robustness sweeps of finished runs not yet in ``rob``."""

    def __init__(
        self,
        spec: CampaignSpec,
        runs: Mapping[tuple, Mapping[str, Any]],
        rob: Mapping[tuple, Mapping[str, Any]],
        backend: str,
    ) -> None:
        self.spec, self.runs, self.rob, self.backend = spec, runs, rob, backend
        self.tasks = spec.run_tasks(backend)
        self.by_key = {t.key: t for t in self.tasks}
        self.todo = [t for t in self.tasks if t.key not in runs]
        self.mc_on = spec.mc.cases > 0
        self.rob_todo = []
        if self.mc_on:
            self.rob_todo = [
                self.rob_task(t.key, runs[t.key])
                for t in self.tasks
                if t.key in runs and (*t.key, spec.mc.digest()) not in rob
            ]
        self.n_rob = len(self.tasks) if self.mc_on else 0
        self.n_rob_todo = len(self.rob_todo) + sum(
            self.mc_on and (*t.key, spec.mc.digest()) not in rob for t in self.todo
        )

    def rob_task(self, key: tuple, line: Mapping[str, Any]) -> RobustnessTask:
        gains = tuple(float(line["gains"][n]) for n in _ordered(line["gains"]))
        return RobustnessTask(key, self.by_key[key].scenario, gains, self.spec.mc, self.backend)


def _execute(plan: _Plan, runner: Any, runs_store: _Store, rob_store: _Store, bar: _Progress):
    """Run the plan's tasks on ``runner``, each result appended to its file as it comes
    (a finished run's sweep is submitted then); returns the counts computed."""
    spec, runs, rob = plan.spec, plan.runs, plan.rob
    computed = {"runs": 0, "robustness": 0}
    bar.say(
        f"{len(plan.todo)} of {len(plan.tasks)} runs to do ({len(plan.tasks) - len(plan.todo)} "
        f"already in runs.jsonl), {len(plan.rob_todo) + len(plan.todo) * plan.mc_on} "
        f"robustness sweeps of {spec.mc.cases} cases; executor "
        f"{runner.describe()['executor']} with {runner.describe()['workers']} workers"
    )
    if getattr(runner, "profiler", None) in ("on", "mixed"):
        bar.say(
            "note: the Dask workers run Dask's statistical profiler, which made tuning "
            "runs about 25 % longer on a 2-core machine; start them with "
            "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False"
        )
    for t in plan.todo:
        runner.submit(("run", t.key), run_task, t)
    for rt in plan.rob_todo:
        runner.submit(("rob", rt.key), robustness_task, rt)
    for (kind, key), line in runner.completed():
        if kind == "run":
            runs_store.append(line)
            runs[key] = line
            computed["runs"] += 1
            bar.run(line)
            if plan.mc_on and (*key, spec.mc.digest()) not in rob:
                rt = plan.rob_task(key, line)
                runner.submit(("rob", rt.key), robustness_task, rt)
        else:
            rob_store.append(line)
            rob[key] = line
            computed["robustness"] += 1
            bar.rob(line)
    return computed


def _summary(
    folder: Path, spec: CampaignSpec, results: dict[str, Any], session: dict[str, Any]
) -> dict[str, Any]:
    """The contents of ``summary.json``: inputs, environment, the statistics ``results`` and
    the sessions (this one added when it computed something)."""
    import scipy

    sessions = _previous_sessions(folder / "summary.json")
    if session["runs_computed"] or session["robustness_computed"]:
        sessions.append(session)  # a session that only rewrote the report is not one
    return _clean(
        {
            "format": SUMMARY_FORMAT,
            "name": spec.name,
            "inputs": campaign_inputs(spec),
            "environment": {
                "numpy_version": np.__version__,
                "scipy_version": scipy.__version__,
            },  # fmt: skip
            "results": results,
            "sessions": sessions,
        }
    )


# --------------------------------------------------------------------------- the sweep's J


def pooled_J(folder: str | Path, spec: CampaignSpec) -> dict[tuple[str, str], np.ndarray]:
    """(variant, optimizer) → every J of the sweep (runs × cases) of ``spec``, read from the
    folder's ``robustness.jsonl`` (for the robustness figure)."""
    records = read_jsonl(Path(folder) / "robustness.jsonl", ROBUSTNESS_FORMAT)[0]
    return _pooled(spec, _index(records, _rob_key))


def _pooled(spec: CampaignSpec, rob: Mapping[tuple, Mapping[str, Any]]) -> dict:
    """(variant, optimizer) → every J of the sweep (runs × cases)."""
    if spec.mc.cases == 0:
        return {}
    mc_hash, out = spec.mc.digest(), {}
    for v in spec.variants:
        h = spec.settings_hash(v.label)
        for o in spec.optimizers:
            lines = [rob[(v.label, o, s, h, mc_hash)] for s in spec.seeds]
            out[(v.label, o)] = np.array([_inf(x) for r in lines for x in r["J"]])
    return out
