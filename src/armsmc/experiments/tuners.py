"""A tuner comparison: every tuner × seed at one budget, success rates and rank tests.

``armsmc campaign --tuners gwo,egwo,egwo-polish,de,de-polish,cma,random --name tuners-30``
runs one tuning of the paper scenario per tuner and seed, each given the same budget of
rollout equivalents (``wolves × (iterations + 1)``, 2,020 at the paper's 20 × 100), through
the same batched objective (:class:`armsmc.tuning.tune.ArmObjective` via
:func:`armsmc.tuning.tune.tune`):

- ``gwo``, ``egwo``: the paper's optimizers;
- ``egwo-polish``: EGWO on 80 % of the budget, then bounded L-BFGS-B on the exact
  gradient (:mod:`armsmc.tuning.polish`) with the rest;
- ``de``, ``de-polish``, ``cma``, ``random``: the peers of :mod:`armsmc.tuning.peers`.

Runs are appended to ``runs.jsonl`` (one line each, a restart skips what is there; the
store and the process pool are the campaign's). ``summary.json`` holds the statistics of
:func:`armsmc.analysis.stats.compare_tuners` — success rate within 0.1 % of the best J any run
found, median and quartiles, rollouts to reach that target, a Friedman test and
Holm-corrected pairwise Wilcoxon signed-rank tests paired by seed — and ``README.md`` and
``convergence.png`` (median best J against rollouts, log axis) are rendered from it by
:mod:`armsmc.reports.tuners`. ``--check`` recomputes the statistics from ``runs.jsonl``
(:func:`check_tuners`) and the README from the summary.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..control.scenario import PAPER, Scenario
from ..control.scenario_file import scenario_from_dict
from ..errors import ParameterError, check_choice
from ..io import atomic_write_json
from .records import CampaignError, _inf, _num, _Store, check_results_files, read_jsonl
from .runners import _LocalRunner

TUNER_FORMAT = "armsmc.tuners.run/1"
SUMMARY_FORMAT = "armsmc.tuners.summary/1"
TUNERS = ("gwo", "egwo", "egwo-polish", "de", "de-polish", "cma", "random")
#: Success: within this relative distance of the best J any run found.
RTOL = 1e-3


@dataclass(frozen=True)
class TunerSpec:
    """What a tuner comparison runs."""

    name: str
    scenario: Scenario = PAPER
    tuners: tuple[str, ...] = TUNERS
    seeds: tuple[int, ...] = tuple(range(30))
    wolves: int = 20
    iterations: int = 100

    def __post_init__(self) -> None:
        if not self.tuners:
            raise ParameterError(f"--tuners: give at least one of {', '.join(TUNERS)}")
        for t in self.tuners:
            check_choice("--tuners", t, TUNERS)
        if len(set(self.tuners)) != len(self.tuners):
            raise ParameterError("--tuners: each at most once")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ParameterError("seeds: at least one, each at most once")
        self.settings(self.tuners[0], self.seeds[0])  # validates wolves and iterations

    @property
    def budget(self) -> int:
        return self.wolves * (self.iterations + 1)

    def settings(self, tuner: str, seed: int):
        from ..tuning.tune import TuneSettings

        method = "egwo" if tuner == "egwo-polish" else tuner
        return TuneSettings(
            method=method,
            wolves=self.wolves,
            iterations=self.iterations,
            seed=seed,
            polish=tuner == "egwo-polish",
            budget=self.budget if tuner == "egwo-polish" else None,
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "scenario": self.scenario.to_dict(),
            "tuners": list(self.tuners),
            "seeds": list(self.seeds),
            "wolves": self.wolves,
            "iterations": self.iterations,
            "budget": self.budget,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TunerSpec:
        return cls(
            name=d["name"],
            scenario=scenario_from_dict(d["scenario"]),
            tuners=tuple(d["tuners"]),
            seeds=tuple(d["seeds"]),
            wolves=d["wolves"],
            iterations=d["iterations"],
        )


@dataclass(frozen=True)
class TunerTask:
    tuner: str
    seed: int
    scenario: Scenario = field(repr=False)
    settings: Any = field(repr=False)


def run_tuner(task: TunerTask) -> dict[str, Any]:
    """One tuning run inside a worker → its line of ``runs.jsonl``."""
    from ..tuning.polish import GRAD_COST
    from ..tuning.tune import tune

    r = tune(task.scenario, task.settings, executor="serial")
    s = task.settings
    # The best J after each batch (or gradient) and the rollout equivalents spent by then.
    if r.nfev_history is not None:  # a peer: its first entry is the initial population
        hist = [r.initial_J, *r.history.tolist()]
        nfev = list(r.nfev_history)
    else:
        hist = [r.initial_J, *r.history.tolist()]
        nfev = [s.wolves * (k + 1) for k in range(len(hist))]
        if r.polish is not None:
            for j, v in enumerate(r.polish["history"]):
                hist.append(min(hist[-1], v))
                nfev.append(r.nfev + GRAD_COST * (j + 1))
    return {
        "format": TUNER_FORMAT,
        "tuner": task.tuner,
        "seed": task.seed,
        "J": _num(r.J),
        "gains": r.gains.as_dict(),
        "rollout_equivalents": r.rollout_equivalents,
        "history": [_num(v) for v in hist],
        "nfev_history": nfev,
        "scenario_digest": task.scenario.digest(),
        "armsmc_version": __version__,
        "wall_time": r.wall_time,
    }


def summarize(spec: TunerSpec, records: list[dict[str, Any]]) -> dict[str, Any]:
    """Statistics of the runs (:func:`armsmc.analysis.stats.compare_tuners`), in a JSON-safe
    dict."""
    from ..analysis.stats import compare_tuners

    by = {(r["tuner"], r["seed"]): r for r in records}
    runs = {
        t: {
            s: {
                "J": _inf(by[t, s]["J"]),
                "history": [_inf(v) for v in by[t, s]["history"]],
                "nfev_history": by[t, s]["nfev_history"],
            }
            for s in spec.seeds
        }
        for t in spec.tuners
    }
    stats = compare_tuners(runs, rtol=RTOL)
    curves = {}
    grid = np.unique(np.concatenate([[spec.wolves], np.linspace(spec.wolves, spec.budget, 60)]))
    for t in spec.tuners:
        rows = []
        for s in spec.seeds:
            h = np.array(runs[t][s]["history"], float)
            n = np.array(runs[t][s]["nfev_history"], float)
            idx = np.searchsorted(n, grid, side="right") - 1
            rows.append(np.where(idx >= 0, h[np.clip(idx, 0, None)], np.inf))
        med = np.median(np.array(rows), axis=0)
        curves[t] = [_num(v) for v in med]
    return {"stats": stats, "curve_rollouts": grid.tolist(), "median_curves": curves}


def _records(folder: Path) -> list[dict[str, Any]]:
    return read_jsonl(folder / "runs.jsonl", TUNER_FORMAT)[0]


def inputs(spec: TunerSpec) -> dict[str, Any]:
    import casadi

    from ..control.laws import LawSpec
    from ..sim.codegen import BuildKey, code_fingerprint, generate_source

    law = LawSpec.for_rollout(spec.scenario, "nsmc")
    code = {  # without the comments: the header's words do not make the comparison stale
        name: code_fingerprint(generate_source(BuildKey(law, sensitivities=sens)))
        for name, sens in (("rollout", False), ("sensitivities", True))
    }
    return {
        "spec": spec.to_dict(),
        "armsmc_version": __version__,
        "casadi_version": casadi.__version__,
        "code": code,
    }


def run_tuners(
    spec: TunerSpec, out_dir: Path, *, workers: int | None = None, progress: bool = True
) -> dict[str, Any]:
    """Run what is missing, then write ``summary.json`` (its README and figure:
    :func:`armsmc.reports.tuners.write_pages`)."""
    import sys

    folder = Path(out_dir) / spec.name
    folder.mkdir(parents=True, exist_ok=True)
    check_results_files(folder)
    manifest = folder / "campaign.json"
    if manifest.is_file():
        old = json.loads(manifest.read_text(encoding="utf-8"))
        if old != spec.to_dict():
            raise CampaignError(
                f"{folder} holds another tuner comparison ({manifest} differs); use another "
                "--name or delete the folder"
            )
    else:
        atomic_write_json(manifest, spec.to_dict(), follow_links=False)
    store = _Store(folder / "runs.jsonl", TUNER_FORMAT)
    t0 = time.perf_counter()
    try:
        done = {(r["tuner"], r["seed"]) for r in store.open()}
        todo = [(t, s) for t in spec.tuners for s in spec.seeds if (t, s) not in done]
        runner = _LocalRunner(workers)
        try:
            for t, s in todo:
                task = TunerTask(t, s, spec.scenario, spec.settings(t, s))
                runner.submit((t, s), run_tuner, task)
            for k, ((t, s), rec) in enumerate(runner.completed(), start=1):
                store.append(rec)
                if progress:
                    print(f"tuners {spec.name}: {k}/{len(todo)}: {t} seed {s} J = "
                          f"{_inf(rec['J']):.5g} ({rec['wall_time']:.1f} s)",
                          file=sys.stderr)  # fmt: skip
        finally:
            runner.close()
    finally:
        store.close()
    summary = {
        "format": SUMMARY_FORMAT,
        "inputs": inputs(spec),
        "results": summarize(spec, _records(folder)),
        "wall_time_s": time.perf_counter() - t0,
    }
    atomic_write_json(folder / "summary.json", summary, follow_links=False)
    return summary


def read_summary(folder: str | Path) -> tuple[dict[str, Any], TunerSpec]:
    """``(summary.json, its spec)`` of a tuner-comparison folder; :class:`CampaignError` with
    one line when it is missing or unreadable."""
    folder = Path(folder)
    try:
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        spec = TunerSpec.from_dict(summary["inputs"]["spec"])
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise CampaignError(f"{folder}/summary.json is unreadable ({exc})") from None
    return summary, spec


def check_tuners(folder: Path) -> list[str]:
    """What is stale in a tuner-comparison folder's data (empty: fresh); the README is
    checked by :func:`armsmc.reports.tuners.check_folder`, which adds it."""
    folder = Path(folder)
    try:
        summary, spec = read_summary(folder)
    except CampaignError as exc:
        return [str(exc)]
    stale = [f"inputs.{k}" for k, v in inputs(spec).items() if summary["inputs"].get(k) != v]
    try:
        res = summarize(spec, _records(folder))
    except KeyError:
        stale.append("runs.jsonl lacks runs of the comparison")
    else:
        if json.loads(json.dumps(res)) != summary.get("results"):
            stale.append("summary.json does not match runs.jsonl")
    return stale
