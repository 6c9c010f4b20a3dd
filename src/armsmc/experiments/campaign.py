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

import errno
import hashlib
import json
import math
import multiprocessing
import os
import re
import stat
import sys
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import ArmsmcError, ParameterError, check_choice
from ..io import atomic_write_json, try_lock
from ..params import (
    PAPER,
    ArmParams,
    Gains,
    Scenario,
    gain_names,
    scenario_from_dict,
)
from ..sim.executors import (
    DASK_TIMEOUT,
    START_METHODS,
    DaskExecutor,
    _worker_init,
    cpu_count,
    dask_failure,
)
from ..tuning.optimize import METHODS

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

RUN_FORMAT = "armsmc.campaign.run/1"
ROBUSTNESS_FORMAT = "armsmc.campaign.robustness/1"
MANIFEST_FORMAT = "armsmc.campaign/1"
SUMMARY_FORMAT = "armsmc.campaign.summary/1"
DEFAULT_OUT_DIR = Path("reports/campaign")
#: Where ``armsmc campaign`` writes by default (``runs/`` is not committed); ``--check``
#: checks the committed campaigns in :data:`DEFAULT_OUT_DIR`, and ``--out-dir
#: reports/campaign`` writes there.
RUNS_OUT_DIR = Path("runs/campaign")
#: Significance level of the reported tests.
ALPHA = 0.05
#: A run "finds the best" when its J is within this relative distance of the best J of any
#: run of its variant (the success rate of the summary table).
NEAR_BEST = 1e-3
#: Times a task may lose its worker (local pool) or raise (Dask) before the campaign stops.
RETRIES = 3
#: Plant parameters the Monte Carlo sweep perturbs (gravity stays nominal).
PERTURBED = ("M1", "M2", "L1", "L2")


def perturbed(arm: ArmParams) -> tuple[str, ...]:
    """The parameters the robustness sweep perturbs: every mass and length of ``arm``
    (``M1 … Mn, L1 … Ln``; :data:`PERTURBED` for the paper's arm), not ``g``."""
    return tuple(k for k in arm.names() if k != "g")


EXECUTOR_NAMES = ("local", "dask")
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,79}$")
_LABEL_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,39}$")


class CampaignError(ArmsmcError, ValueError):
    """A campaign cannot start or continue as asked (bad results file, other settings)."""


# --------------------------------------------------------------------------- settings


def _int(what: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ParameterError(f"{what} must be an integer >= {minimum}; got {value!r}")
    return int(value)


def _real(what: str, value: object, lo: float, hi: float = math.inf, hi_open: bool = False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
        raise ParameterError(f"{what} must be a number; got {value!r}")
    v = float(value)
    bad = not math.isfinite(v) or v < lo or (v >= hi if hi_open else v > hi)
    if bad:
        allowed = f"[{lo:g}, {hi:g}{')' if hi_open else ']'}"
        raise ParameterError(f"{what} must lie in {allowed}; got {value!r}")
    return v


#: Scenario fields a variant may change: user name -> (Scenario field, parser).
VARIANT_FIELDS: dict[str, tuple[str, Callable[[str], Any]]] = {
    "reaching": ("reaching", str),
    "switching": ("switching", str),
    "phi": ("phi", float),
    "noise_std": ("noise_std", float),
    "noise_seed": ("seed", int),
    "dt": ("dt", float),
    "horizon": ("horizon", float),
    "torque_limit": ("torque_limit", float),
}


@dataclass(frozen=True)
class Variant:
    """A scenario variant: the campaign's scenario with some fields changed.

    Attributes
    ----------
    label : str
        Its name in the results (letters, digits, ``._+-``).
    overrides : tuple of (str, value)
        Changes by the names of :data:`VARIANT_FIELDS` (``noise_seed`` is the scenario's
        disturbance seed; ``torque_limit`` applies to both joints).

    Examples
    --------
    >>> Variant.parse("noisy:noise_std=2,noise_seed=7").overrides
    (('noise_std', 2.0), ('noise_seed', 7))
    """

    label: str = "base"
    overrides: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.label, str) or not _LABEL_RE.match(self.label):
            raise ParameterError(
                f"variant label must be 1-40 letters, digits or ._+- ; got {self.label!r}"
            )
        items = tuple((str(k), v) for k, v in dict(self.overrides).items())
        for k, _ in items:
            check_choice(f"variant {self.label}: field", k, VARIANT_FIELDS)
        object.__setattr__(self, "overrides", items)

    @classmethod
    def parse(cls, text: str) -> Variant:
        """``LABEL`` or ``LABEL:field=value,field=value`` (the ``--variant`` syntax)."""
        label, sep, rest = str(text).partition(":")
        label = label.strip()
        items: dict[str, Any] = {}
        if sep:
            for item in rest.split(","):
                item = item.strip()
                if not item:
                    continue
                k, eq, v = item.partition("=")
                k, v = k.strip(), v.strip()
                if not eq or not k or not v:
                    raise ParameterError(
                        f"--variant: expected LABEL:field=value,...; got {text!r} (fields: "
                        f"{', '.join(VARIANT_FIELDS)})"
                    )
                check_choice(f"--variant {label}: field", k, VARIANT_FIELDS)
                if k in items:
                    raise ParameterError(f"--variant {label}: {k} is given twice")
                try:
                    items[k] = VARIANT_FIELDS[k][1](v)
                except ValueError:
                    raise ParameterError(
                        f"--variant {label}: {k} needs a {VARIANT_FIELDS[k][1].__name__}; got {v!r}"
                    ) from None
        return cls(label, tuple(items.items()))

    def apply(self, base: Scenario) -> Scenario:
        """``base`` with the overrides (validated; errors name the variant)."""
        changes: dict[str, Any] = {}
        for k, v in self.overrides:
            fld = VARIANT_FIELDS[k][0]
            changes[fld] = (v, v) if fld == "torque_limit" else v
        try:
            return base.replace(**changes) if changes else base
        except ArmsmcError as exc:
            raise ParameterError(f"variant {self.label}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        return {"label": self.label, "overrides": dict(self.overrides)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Variant:
        return cls(d["label"], tuple(dict(d.get("overrides", {})).items()))


@dataclass(frozen=True)
class MonteCarlo:
    """The robustness sweep: every run's best gains over ``cases`` Monte Carlo cases.

    Case ``k`` draws, from ``numpy.random.default_rng([seed, k])``, a disturbance seed and a
    factor ``1 + u`` with ``u ~ U(-perturb/100, perturb/100)`` for each of the plant's
    ``M1, M2, L1, L2`` (``g`` stays nominal); the plant is the scenario's nominal arm times
    those factors while the controller keeps the nominal model, and the disturbance has
    ``σ = sigma``. Every run meets the same cases.

    Attributes
    ----------
    cases : int
        ``M`` >= 0 (0: no sweep).
    sigma : float
        σ of the disturbance of eq. 29 in every case (>= 0; the paper's 2).
    perturb : float
        Half-width of the plant perturbation in percent, in [0, 100).
    seed : int
        Seed of the cases.
    """

    cases: int = 100
    sigma: float = 2.0
    perturb: float = 10.0
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "cases", _int("mc (cases)", self.cases, 0))
        object.__setattr__(self, "sigma", _real("mc-sigma", self.sigma, 0.0))
        object.__setattr__(self, "perturb", _real("mc-perturb", self.perturb, 0.0, 100.0, True))
        object.__setattr__(self, "seed", _int("mc-seed", self.seed, 0))

    def draw(self, arm: ArmParams | None = None) -> list[dict[str, Any]]:
        """The cases: ``{"case": k, "noise_seed": int, "factors": {M1: .., ...}}`` for the
        parameters :func:`perturbed` of ``arm`` (default the paper's)."""
        names = perturbed(arm) if arm is not None else PERTURBED
        out = []
        for k in range(self.cases):
            rng = np.random.default_rng([self.seed, k])
            noise_seed = int(rng.integers(0, 2**31 - 1))
            u = rng.uniform(-1.0, 1.0, size=len(names)) * (self.perturb / 100.0)
            factors = {n: float(1.0 + x) for n, x in zip(names, u, strict=True)}
            out.append({"case": k, "noise_seed": noise_seed, "factors": factors})
        return out

    def scenario(self, base: Scenario, case: Mapping[str, Any]) -> Scenario:
        """The scenario of one case (a plant that differs from the nominal model runs the
        general compiled closed loop automatically)."""
        plant = None
        if self.perturb > 0:
            arm = base.arm.as_dict()
            plant = base.arm.replace(**{n: arm[n] * f for n, f in case["factors"].items()})
        return base.replace(noise_std=self.sigma, seed=int(case["noise_seed"]), plant=plant)

    def as_dict(self) -> dict[str, Any]:
        return {
            "cases": self.cases,
            "sigma": self.sigma,
            "perturb": self.perturb,
            "seed": self.seed,
        }

    def digest(self) -> str:
        """Hash of the sweep's settings (the ``mc`` key of ``robustness.jsonl``)."""
        return _hash({"format": ROBUSTNESS_FORMAT, "armsmc": __version__, **self.as_dict()})


def _hash(obj: object) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class RunTask:
    """One tuning run, as shipped to a worker (plain, picklable data)."""

    variant: str
    optimizer: str
    seed: int
    scenario: Scenario
    settings: Any  # a resolved armsmc.tuning.tune.TuneSettings
    settings_hash: str
    backend: str = "auto"

    @property
    def key(self) -> tuple[str, str, int, str]:
        return (self.variant, self.optimizer, self.seed, self.settings_hash)

    def key_dict(self) -> dict[str, Any]:
        return {
            "variant": self.variant,
            "optimizer": self.optimizer,
            "seed": self.seed,
            "settings": self.settings_hash,
        }


@dataclass(frozen=True)
class RobustnessTask:
    """One run's robustness sweep, as shipped to a worker."""

    run_key: tuple[str, str, int, str]
    scenario: Scenario
    gains: tuple[float, ...]
    mc: MonteCarlo
    backend: str = "auto"

    @property
    def key(self) -> tuple:
        return (*self.run_key, self.mc.digest())


@dataclass(frozen=True)
class CampaignSpec:
    """What a campaign runs (validated on construction).

    Attributes
    ----------
    name : str
        The folder under the output directory (letters, digits, ``._+-``).
    scenario : Scenario
        The tuning scenario (the paper's by default); variants change it.
    optimizers : tuple of str
        Names of :data:`armsmc.tuning.optimize.METHODS` (``gwo``, ``egwo``).
    seeds : tuple of int
        Optimizer seeds; a run per optimizer × seed × variant.
    wolves, iterations : int
        Per run (paper: 20 × 100).
    bounds : dict or None
        Search box overrides (name → (lo, hi)) over the scenario's bounds.
    variants : tuple of Variant
        At least one (default: the scenario itself, labelled ``base``).
    mc : MonteCarlo
        The robustness sweep.
    """

    name: str
    scenario: Scenario = PAPER
    optimizers: tuple[str, ...] = ("gwo", "egwo")
    seeds: tuple[int, ...] = tuple(range(30))
    wolves: int = 20
    iterations: int = 100
    bounds: Mapping[str, tuple[float, float]] | None = None
    variants: tuple[Variant, ...] = (Variant(),)
    mc: MonteCarlo = field(default_factory=MonteCarlo)

    def __post_init__(self) -> None:
        from ..tuning.tune import TuneSettings

        if not isinstance(self.name, str) or not _NAME_RE.match(self.name):
            raise ParameterError(
                f"name must be 1-80 letters, digits or ._+- (a folder name, no '/'); got "
                f"{self.name!r}"
            )
        if not isinstance(self.scenario, Scenario):
            raise ParameterError("scenario must be a Scenario")
        opts = tuple(self.optimizers)
        if not opts:
            raise ParameterError("optimizers: give at least one of " + ", ".join(METHODS))
        for o in opts:
            check_choice("optimizers", o, METHODS)
        if len(set(opts)) != len(opts):
            raise ParameterError(f"optimizers: each at most once; got {','.join(opts)}")
        object.__setattr__(self, "optimizers", opts)
        seeds = tuple(_int("seeds", s, 0) for s in self.seeds)
        if not seeds:
            raise ParameterError("seeds: give at least one seed (--runs N or --seeds)")
        if len(set(seeds)) != len(seeds):
            raise ParameterError("seeds: each seed at most once")
        object.__setattr__(self, "seeds", seeds)
        # TuneSettings validates wolves, iterations and bounds with the tuner's messages.
        TuneSettings(wolves=self.wolves, iterations=self.iterations, bounds=self.bounds)
        object.__setattr__(self, "wolves", int(self.wolves))
        object.__setattr__(self, "iterations", int(self.iterations))
        if self.bounds is not None:
            b = {str(k): (float(v[0]), float(v[1])) for k, v in dict(self.bounds).items()}
            object.__setattr__(self, "bounds", b)
        variants = tuple(self.variants)
        if not variants or not all(isinstance(v, Variant) for v in variants):
            raise ParameterError("variants: give at least one Variant")
        labels = [v.label for v in variants]
        if len(set(labels)) != len(labels):
            raise ParameterError(f"variants: labels must differ; got {', '.join(labels)}")
        object.__setattr__(self, "variants", variants)
        if not isinstance(self.mc, MonteCarlo):
            raise ParameterError("mc must be a MonteCarlo")
        for v in variants:
            v.apply(self.scenario)  # errors name the variant

    # ----------------------------------------------------------------- derived
    def variant_scenario(self, label: str) -> Scenario:
        return next(v for v in self.variants if v.label == label).apply(self.scenario)

    def tune_settings(self, variant: str, optimizer: str, seed: int):
        """The resolved :class:`~armsmc.tuning.tune.TuneSettings` of one run."""
        from ..tuning.tune import TuneSettings

        scn = self.variant_scenario(variant)
        return TuneSettings(
            method=optimizer,
            wolves=self.wolves,
            iterations=self.iterations,
            seed=seed,
            bounds=self.bounds,
        ).resolve(scn)

    def settings_hash(self, variant: str) -> str:
        """Hash of what determines a run besides optimizer and seed (the ``settings`` key)."""
        s = self.tune_settings(variant, self.optimizers[0], 0)
        return _hash(
            {
                "format": RUN_FORMAT,
                "armsmc": __version__,
                "scenario": self.variant_scenario(variant).digest(),
                "wolves": s.wolves,
                "iterations": s.iterations,
                "bounds": s.as_dict()["bounds"],
            }
        )

    def run_tasks(self, backend: str = "auto") -> list[RunTask]:
        """Every run, in the order variant, optimizer, seed."""
        out = []
        for v in self.variants:
            scn, h = self.variant_scenario(v.label), self.settings_hash(v.label)
            for o in self.optimizers:
                for s in self.seeds:
                    out.append(
                        RunTask(v.label, o, s, scn, self.tune_settings(v.label, o, s), h, backend)
                    )
        return out

    def settings_dict(self) -> dict[str, Any]:
        """What must not change when a campaign is continued (``campaign.json``)."""
        return {
            "armsmc_version": __version__,
            "scenario": self.scenario.to_dict(),
            "wolves": self.wolves,
            "iterations": self.iterations,
            "bounds": None if self.bounds is None else {k: list(v) for k, v in self.bounds.items()},
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            **self.settings_dict(),
            "variants": [v.to_dict() for v in self.variants],
            "optimizers": list(self.optimizers),
            "seeds": list(self.seeds),
            "mc": self.mc.as_dict(),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CampaignSpec:
        """The inverse of :meth:`to_dict` (``armsmc_version`` is not used)."""
        bounds = d.get("bounds")
        return cls(
            name=d["name"],
            scenario=scenario_from_dict(d["scenario"]),
            optimizers=tuple(d["optimizers"]),
            seeds=tuple(d["seeds"]),
            wolves=d["wolves"],
            iterations=d["iterations"],
            bounds=None if bounds is None else {k: tuple(v) for k, v in bounds.items()},
            variants=tuple(Variant.from_dict(v) for v in d["variants"]),
            mc=MonteCarlo(**d["mc"]),
        )


# --------------------------------------------------------------------------- tasks


def _num(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _inf(v: float | None) -> float:
    return math.inf if v is None else float(v)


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


def _run_key(line: Mapping[str, Any]) -> tuple[str, str, int, str]:
    return (line["variant"], line["optimizer"], line["seed"], line["settings"])


def _rob_key(line: Mapping[str, Any]) -> tuple:
    return (*_run_key(line), line["mc"])


# --------------------------------------------------------------------------- results files


#: Fields every record of a results file has (besides ``format``).
_REQUIRED = {
    RUN_FORMAT: ("variant", "optimizer", "seed", "settings", "J", "initial_J", "gains",
                 "history", "nfev", "wall_time"),
    ROBUSTNESS_FORMAT: ("variant", "optimizer", "seed", "settings", "mc", "J", "wall_time"),
    "armsmc.tuners.run/1": ("tuner", "seed", "J", "gains", "history", "nfev_history",
                            "wall_time"),
}  # fmt: skip


def _parse_lines(path: Path, data: bytes, fmt: str) -> list[dict[str, Any]]:
    out = []
    for i, raw in enumerate(data.splitlines(), start=1):
        if not raw.strip():
            continue
        try:
            obj = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
            obj = None
        ok = isinstance(obj, dict) and obj.get("format") == fmt
        ok = ok and all(k in obj for k in _REQUIRED[fmt])
        if not ok:
            raise CampaignError(
                f"{path} line {i} is not a {fmt} record; repair or delete the file (a torn "
                "last line is repaired automatically, other lines are not)"
            )
        out.append(obj)
    return out


#: The files of a campaign folder: each must be a regular file (not a symbolic link, device
#: or FIFO) or not exist yet.
RESULTS_FILES = ("runs.jsonl", "robustness.jsonl", "campaign.json", "summary.json",
                 "README.md", "convergence.png", "robustness.png")  # fmt: skip


def _check_regular(path: Path) -> bool:
    """Whether ``path`` exists (False: it does not); raises :class:`CampaignError` when it is
    anything but a regular file (a symbolic link included: it is never followed)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return False
    except OSError as exc:
        raise CampaignError(f"cannot read {path}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        what = "a symbolic link" if stat.S_ISLNK(st.st_mode) else "not a regular file"
        raise CampaignError(
            f"{path} is {what}; the results files of a campaign must be regular files in its "
            "folder (move it away, or use another --name)"
        )
    return True


def check_results_files(folder: str | Path) -> None:
    """Refuse (:class:`CampaignError`) a campaign folder with a file of
    :data:`RESULTS_FILES` that is not a regular file; nothing is changed."""
    for name in RESULTS_FILES:
        _check_regular(Path(folder) / name)


def read_jsonl(path: str | Path, fmt: str = RUN_FORMAT) -> tuple[list[dict[str, Any]], int]:
    """Read a results file without changing it: ``(records, bytes of a torn last line)``.

    A last line without its newline is a write that a kill interrupted; it is not returned.
    A symbolic link or another non-regular file is refused (:class:`CampaignError`).
    """
    path = Path(path)
    if not _check_regular(path):
        return [], 0
    data = path.read_bytes()
    cut = data.rfind(b"\n") + 1
    return _parse_lines(path, data[:cut], fmt), len(data) - cut


class _Store:
    """An append-only JSON Lines file owned by one campaign process (``flock``)."""

    def __init__(self, path: Path, fmt: str):
        self.path, self.fmt = path, fmt
        self.fh: Any = None
        self.repaired = 0

    def open(self) -> list[dict[str, Any]]:
        """Lock the file, cut off a torn last line, and return its records."""
        _check_regular(self.path)
        # O_NOFOLLOW: a symbolic link put there since the check is not followed either.
        flags = os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK
        try:
            fd = os.open(self.path, flags, 0o666)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                _check_regular(self.path)  # raises: a symbolic link
            raise CampaignError(f"cannot open {self.path}: {exc.strerror or exc}") from None
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise CampaignError(
                f"{self.path} is not a regular file; the results files of a campaign must be "
                "regular files in its folder (move it away, or use another --name)"
            )
        self.fh = open(fd, "a+b")  # noqa: SIM115 - held for the whole session
        if not try_lock(self.fh.fileno()):
            self.fh.close()
            self.fh = None
            raise CampaignError(
                f"{self.path} is in use by another 'armsmc campaign'; wait for it to finish "
                "or use another --name"
            ) from None
        self.fh.seek(0)
        data = self.fh.read()
        cut = data.rfind(b"\n") + 1
        records = _parse_lines(self.path, data[:cut], self.fmt)
        if cut < len(data):
            self.repaired = len(data) - cut
            self.fh.truncate(cut)
            self.fh.flush()
            os.fsync(self.fh.fileno())
        return records

    def append(self, record: Mapping[str, Any]) -> None:
        line = json.dumps(record, allow_nan=False, separators=(",", ":")) + "\n"
        self.fh.write(line.encode("utf-8"))
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        if self.fh is not None:
            self.fh.close()  # releases the lock
            self.fh = None


# --------------------------------------------------------------------------- runners


class _InlineRunner:
    """Tasks run one after the other in this process (for tests and debugging)."""

    def __init__(self) -> None:
        self._queue: list[tuple[Any, Callable, Any]] = []

    def submit(self, tag: Any, fn: Callable, arg: Any) -> None:
        self._queue.append((tag, fn, arg))

    def completed(self) -> Iterator[tuple[Any, Any]]:
        while self._queue:
            tag, fn, arg = self._queue.pop(0)
            yield tag, fn(arg)

    def close(self) -> None:
        self._queue.clear()

    def describe(self) -> dict[str, Any]:
        return {"executor": "inline", "workers": 1, "inner": "serial"}


class _LocalRunner:
    """A process pool on this machine; a pool that lost a worker is rebuilt and its
    unfinished tasks are submitted again (each at most :data:`RETRIES` times)."""

    def __init__(self, workers: int | None = None, retries: int = RETRIES) -> None:
        self.workers = workers or cpu_count()
        self.retries = retries
        available = multiprocessing.get_all_start_methods()
        self.start_method = next(m for m in START_METHODS if m in available)
        self._pool: ProcessPoolExecutor | None = None
        self._tasks: dict[Future, tuple[Any, Callable, Any, int]] = {}
        self._deferred: list[tuple[Any, Callable, Any, int]] = []
        self.restarts = 0

    def _get_pool(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=multiprocessing.get_context(self.start_method),
                initializer=_worker_init,
                initargs=(os.getpid(),),
            )
        return self._pool

    def submit(self, tag: Any, fn: Callable, arg: Any, attempts: int = 0) -> None:
        if not self._deferred:
            try:
                self._tasks[self._get_pool().submit(fn, arg)] = (tag, fn, arg, attempts)
                return
            except BrokenProcessPool:
                pass
        self._deferred.append((tag, fn, arg, attempts))  # for the next pool

    def completed(self) -> Iterator[tuple[Any, Any]]:
        while self._tasks or self._deferred:
            lost = bool(self._deferred)
            done = wait(list(self._tasks), return_when=FIRST_COMPLETED)[0] if self._tasks else ()
            for fut in done:
                tag, fn, arg, attempts = self._tasks[fut]
                try:
                    result = fut.result()
                except BrokenProcessPool:
                    lost = True
                    continue
                del self._tasks[fut]
                yield tag, result
            if lost:
                self._restart()

    def _restart(self) -> None:
        """A worker died: every unfinished task of the broken pool goes to a new pool."""
        pending = [*self._tasks.values(), *self._deferred]
        self._tasks.clear()
        self._deferred.clear()
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
        self.restarts += 1
        for tag, fn, arg, attempts in pending:
            if attempts >= self.retries:
                raise CampaignError(
                    f"task {tag} lost its worker process {attempts + 1} times (a crash in "
                    "the compiled code, or the machine ran out of memory?)"
                )
            self.submit(tag, fn, arg, attempts + 1)

    def close(self) -> None:
        self._tasks.clear()
        self._deferred.clear()
        if self._pool is not None:
            procs = list(getattr(self._pool, "_processes", {}).values())
            self._pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:  # an interrupted campaign does not wait for running tasks
                if p.is_alive():
                    p.terminate()
            self._pool = None

    def describe(self) -> dict[str, Any]:
        return {
            "executor": "local",
            "workers": self.workers,
            "start_method": self.start_method,
            "inner": "serial",
        }


def _worker_profiler() -> bool:
    """Whether Dask's statistical profiler is on in this (worker) process."""
    import dask

    return bool(dask.config.get("distributed.worker.profile.enabled", True))


class _DaskRunner:
    """Tasks on a Dask cluster (an :class:`~armsmc.sim.executors.DaskExecutor`'s client)."""

    def __init__(self, executor: DaskExecutor, own: bool, retries: int = RETRIES) -> None:
        from distributed import as_completed

        self.executor, self.own, self.retries = executor, own, retries
        self.client = executor.client
        self._ac = as_completed(loop=self.client.loop)
        self._tags: dict[str, Any] = {}
        try:
            flags = set(self.client.run(_worker_profiler).values())
        except Exception:  # noqa: BLE001 - informational only
            flags = set()
        self.profiler = {frozenset([True]): "on", frozenset([False]): "off"}.get(
            frozenset(flags), "mixed" if flags else "unknown"
        )

    def submit(self, tag: Any, fn: Callable, arg: Any) -> None:
        key = f"armsmc-{fn.__name__}-{uuid.uuid4().hex}"
        fut = self.client.submit(fn, arg, key=key, pure=False, retries=self.retries)
        self._tags[fut.key] = tag
        self._ac.add(fut)

    def completed(self) -> Iterator[tuple[Any, Any]]:
        """Finished tasks as they come; :class:`~armsmc.sim.executors.DaskError` when the
        scheduler is lost or the cluster has had no worker for the executor's
        ``progress_timeout`` (what finished before is already in the results files)."""
        from distributed import KilledWorker

        watch = self.executor.stall_watch()
        address = self.executor.describe()["scheduler"]
        while not self._ac.is_empty():
            if not self._ac.has_ready():
                watch.check()
                time.sleep(0.05)
                continue
            fut = next(self._ac)
            watch.progress()
            tag = self._tags.pop(fut.key)
            try:
                result = fut.result()
            except KilledWorker as exc:
                raise CampaignError(
                    f"task {tag} killed its Dask worker too often ({exc}); a crash in the "
                    "compiled code, or a worker out of memory?"
                ) from None
            except Exception as exc:
                lost = dask_failure(exc, address)
                if lost is None:
                    raise
                raise lost from None
            fut.release()
            yield tag, result

    def close(self) -> None:
        futures = list(self._ac.futures) if hasattr(self._ac, "futures") else []
        try:
            if futures:
                self.client.cancel(futures)
        except Exception:  # noqa: BLE001 - the scheduler may be gone; nothing to cancel
            pass
        if self.own:
            self.executor.close()

    def describe(self) -> dict[str, Any]:
        d = self.executor.describe()
        return {
            "executor": "dask",
            "workers": d["workers"],
            "scheduler": d["scheduler"],
            "worker_profiler": self.profiler,
            "inner": "serial",
        }


def _check_executor(executor: Any, workers: int | None, scheduler: str | None) -> None:
    """Validate the execution options before anything is written."""
    if isinstance(executor, DaskExecutor):
        if workers is not None or scheduler is not None:
            raise ParameterError("workers and scheduler belong to the DaskExecutor given")
        return
    check_choice("executor", executor, (*EXECUTOR_NAMES, "inline"))
    if executor == "dask":
        from ..sim.executors import _distributed

        _distributed()  # the one-line install hint when the dask extra is missing
    if scheduler is not None and executor != "dask":
        raise ParameterError(f"scheduler needs executor 'dask'; got executor {executor!r}")
    if workers is not None:
        _int("workers", workers, 1)
        if executor == "inline" and workers != 1:
            raise ParameterError(f"workers must be 1 with executor 'inline'; got {workers}")
        if scheduler is not None:
            raise ParameterError(
                "workers must not be given with a scheduler (the cluster has its own)"
            )


def _make_runner(
    executor: Any,
    workers: int | None,
    scheduler: str | None,
    backend: str,
    dask_timeout: float = DASK_TIMEOUT,
):
    if isinstance(executor, DaskExecutor):
        return _DaskRunner(executor, own=False)
    if executor == "inline":
        return _InlineRunner()
    if executor == "local":
        return _LocalRunner(workers)
    ex = DaskExecutor(workers, backend=backend, scheduler=scheduler, progress_timeout=dask_timeout)
    return _DaskRunner(ex, own=True)


# --------------------------------------------------------------------------- statistics


def _finite_quantile(a: np.ndarray, q: float, axis: int | None = None) -> np.ndarray:
    """``numpy.quantile`` where an interpolation between two ``inf`` is ``inf``, not nan."""
    with np.errstate(invalid="ignore"):
        out = np.quantile(a, q, axis=axis)
    out = np.asarray(out, dtype=float)
    return np.where(np.isnan(out), np.inf, out)


def describe_J(values: Sequence[float]) -> dict[str, Any]:
    """Best, worst, mean, median and sample standard deviation (``ddof=1``) of ``J``.

    A diverged run counts with ``J = inf`` (so ``worst`` and ``mean`` are then ``inf`` and
    ``std`` undefined); ``n_diverged`` counts them. A statistic that is undefined (``std``
    of one value or of values with a diverged one; everything when no value is given) is
    ``nan`` and named, with the reason, in ``"undefined"`` (present only then).
    """
    a = np.asarray(values, dtype=float).ravel()
    n_div = int(np.sum(~np.isfinite(a)))
    out: dict[str, Any] = {"n": int(a.size), "n_diverged": n_div}
    if a.size == 0:
        out.update(best=math.nan, worst=math.nan, mean=math.nan, median=math.nan, std=math.nan)
        out["undefined"] = {"best, worst, mean, median, std": "no values"}
        return out
    with np.errstate(invalid="ignore"):
        std = float(np.std(a, ddof=1)) if a.size > 1 and n_div == 0 else math.nan
        mean = float(np.mean(a))
    out.update(
        best=float(np.min(a)),
        worst=float(np.max(a)),
        mean=mean,
        median=float(_finite_quantile(a, 0.5)),
        std=std,
    )
    if math.isnan(std):
        out["undefined"] = {
            "std": "one value only"
            if a.size == 1 and n_div == 0
            else ("every run diverged" if n_div == a.size else "a run diverged (J = inf)")
        }
    return out


def _verdict(p: float, med_egwo: float, med_gwo: float, n: int) -> str:
    if not math.isfinite(p):
        return "not computed"
    if p < ALPHA:
        better = "EGWO" if med_egwo < med_gwo else "GWO"
        return (
            f"significant at α = {ALPHA:g}: the two optimizers' J differ (p = {p:.3g}); "
            f"{better} has the lower median J ({_f(med_egwo)} EGWO vs {_f(med_gwo)} GWO)"
        )
    return (
        f"not significant at α = {ALPHA:g} (p = {p:.3g}): these {n} runs per optimizer "
        f"give no evidence that EGWO's J differs from GWO's (medians {_f(med_egwo)} EGWO vs "
        f"{_f(med_gwo)} GWO)"
    )


def compare(egwo: Sequence[float], gwo: Sequence[float], what: str) -> dict[str, Any]:
    """Wilcoxon rank-sum test (``scipy.stats.ranksums``) of EGWO's values against GWO's.

    Two-sided (H0: same distribution; H1: one tends to be larger) for the verdict, and
    one-sided ``alternative="less"`` (H1: EGWO's values tend to be smaller, i.e. EGWO is
    better — the paper's claim). Also, because the two optimizers' runs with the same seed
    start from the same population, the paired signed-rank test (``scipy.stats.wilcoxon``,
    two-sided) when every value is finite and not every pair is tied.

    When no value of either side is finite (every run diverged) or a side is empty, there is
    nothing to rank: the statistic and p-values are ``nan`` and the verdict says why.
    """
    from scipy import stats

    x, y = np.asarray(egwo, dtype=float), np.asarray(gwo, dtype=float)
    if x.size == 0 or y.size == 0 or not (np.isfinite(x).any() or np.isfinite(y).any()):
        why = (
            "no runs"
            if x.size == 0 or y.size == 0
            else "every run of both optimizers diverged (J = ∞)"
        )
        nan = math.nan
        return {
            "what": what,
            "test": "wilcoxon rank-sum (scipy.stats.ranksums)",
            "x": "egwo",
            "y": "gwo",
            "n_egwo": int(x.size),
            "n_gwo": int(y.size),
            "statistic": nan,
            "pvalue_two_sided": nan,
            "pvalue_egwo_less": nan,
            "alpha": ALPHA,
            "significant": False,
            "median_egwo": float(_finite_quantile(x, 0.5)) if x.size else nan,
            "median_gwo": float(_finite_quantile(y, 0.5)) if y.size else nan,
            "verdict": f"not computed: {why}, so there is nothing to rank",
            "paired": {
                "test": "wilcoxon signed-rank (paired by seed)",
                "alternative": "two-sided",
                "statistic": None,
                "pvalue": None,
                "note": f"not computed ({why})",
            },
        }
    two = stats.ranksums(x, y, alternative="two-sided")
    less = stats.ranksums(x, y, alternative="less")
    paired: dict[str, Any] = {
        "test": "wilcoxon signed-rank (paired by seed)",
        "alternative": "two-sided",
    }
    if x.size == y.size and np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.any(x != y):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # small samples: scipy warns about the approximation
            w = stats.wilcoxon(x, y, alternative="two-sided")
        paired.update(statistic=float(w.statistic), pvalue=float(w.pvalue))
    else:
        paired.update(statistic=None, pvalue=None, note="not computed (diverged runs or all ties)")
    med_x, med_y = float(_finite_quantile(x, 0.5)), float(_finite_quantile(y, 0.5))
    return {
        "what": what,
        "test": "wilcoxon rank-sum (scipy.stats.ranksums)",
        "x": "egwo",
        "y": "gwo",
        "n_egwo": int(x.size),
        "n_gwo": int(y.size),
        "statistic": float(two.statistic),
        "pvalue_two_sided": float(two.pvalue),
        "pvalue_egwo_less": float(less.pvalue),
        "alpha": ALPHA,
        "significant": bool(two.pvalue < ALPHA),
        "median_egwo": med_x,
        "median_gwo": med_y,
        "verdict": _verdict(float(two.pvalue), med_x, med_y, min(x.size, y.size)),
        "paired": paired,
    }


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
    """SHA-256 (16 hex digits) of the generated C of each variant's closed loop: the one the
    tuning runs use and the general one of the robustness sweep (the source does not depend
    on the machine, the horizon or the thread count). It changes with the laws, the model,
    code generation or the CasADi version."""
    from ..control.laws import LawSpec
    from ..sim.codegen import BuildKey, generate_source

    out = {}
    for v in spec.variants:
        scn = spec.variant_scenario(v.label)
        tune_key = BuildKey(LawSpec.for_rollout(scn, "nsmc"))
        d = {"tuning": hashlib.sha256(generate_source(tune_key).encode()).hexdigest()[:16]}
        if spec.mc.cases > 0:
            mscn = spec.mc.scenario(scn, spec.mc.draw(scn.arm)[0])
            rob_key = BuildKey(LawSpec.for_rollout(mscn, "nsmc"))
            d["robustness"] = hashlib.sha256(generate_source(rob_key).encode()).hexdigest()[:16]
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


def _index(records: list[dict[str, Any]], key: Callable) -> dict[tuple, dict[str, Any]]:
    out: dict[tuple, dict[str, Any]] = {}
    for r in records:
        out.setdefault(key(r), r)  # the first record of a key wins
    return out


#: Fields of a record that may differ between two computations of one task (timing).
_TIMING = ("wall_time",)


def duplicates(records: list[dict[str, Any]], key: Callable, name: str) -> tuple[list, list]:
    """``(repeated, conflicting)``: one message per task recorded more than once in the
    results file ``name``, with the same results (timing aside) or with different ones."""
    seen: dict[tuple, list[dict[str, Any]]] = {}
    for r in records:
        seen.setdefault(key(r), []).append(r)
    repeated, conflicting = [], []
    for k, group in seen.items():
        if len(group) < 2:
            continue
        first = {f: v for f, v in group[0].items() if f not in _TIMING}
        same = all({f: v for f, v in r.items() if f not in _TIMING} == first for r in group)
        what = f"{name} records run {'/'.join(str(p) for p in k[:3])} {len(group)} times"
        if same:
            repeated.append(f"{what} (the same results)")
        else:
            conflicting.append(f"{what} with different results")
    return repeated, conflicting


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
    atomic_write_json(path, {"format": MANIFEST_FORMAT, "name": spec.name, "settings": now})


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
    import scipy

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
    runner = None
    try:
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
        runs = _index(old_runs, _run_key)
        rob = _index(old_rob, _rob_key)
        tasks = spec.run_tasks(backend)
        by_key = {t.key: t for t in tasks}
        todo = [t for t in tasks if t.key not in runs]
        mc_on = spec.mc.cases > 0

        def rob_task(key: tuple, line: Mapping[str, Any]) -> RobustnessTask:
            gains = tuple(float(line["gains"][n]) for n in _ordered(line["gains"]))
            return RobustnessTask(key, by_key[key].scenario, gains, spec.mc, backend)

        rob_todo = []
        if mc_on:
            rob_todo = [
                rob_task(t.key, runs[t.key])
                for t in tasks
                if t.key in runs and (*t.key, spec.mc.digest()) not in rob
            ]
        n_rob = len(tasks) if mc_on else 0
        n_rob_todo = len(rob_todo) + sum(
            mc_on and (*t.key, spec.mc.digest()) not in rob for t in todo
        )
        bar = _Progress(progress, spec.name, len(tasks), len(todo), n_rob, n_rob_todo)
        for msg in repeated:
            bar.say(f"note: {msg}; the first is used")
        for store in (runs_store, rob_store):
            if store.repaired:
                bar.say(f"cut off a torn last line ({store.repaired} bytes) of {store.path.name}")
        computed = {"runs": 0, "robustness": 0}
        if todo or rob_todo:
            runner = _make_runner(executor, workers, scheduler, backend, dask_timeout)
            bar.say(
                f"{len(todo)} of {len(tasks)} runs to do ({len(tasks) - len(todo)} already in "
                f"runs.jsonl), {len(rob_todo) + len(todo) * mc_on} robustness sweeps of "
                f"{spec.mc.cases} cases; executor {runner.describe()['executor']} with "
                f"{runner.describe()['workers']} workers"
            )
            if getattr(runner, "profiler", None) in ("on", "mixed"):
                bar.say(
                    "note: the Dask workers run Dask's statistical profiler, which made tuning "
                    "runs about 25 % longer on a 2-core machine; start them with "
                    "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False"
                )
            for t in todo:
                runner.submit(("run", t.key), run_task, t)
            for rt in rob_todo:
                runner.submit(("rob", rt.key), robustness_task, rt)
            for (kind, key), line in runner.completed():
                if kind == "run":
                    runs_store.append(line)
                    runs[key] = line
                    computed["runs"] += 1
                    bar.run(line)
                    if mc_on and (*key, spec.mc.digest()) not in rob:
                        rt = rob_task(key, line)
                        runner.submit(("rob", rt.key), robustness_task, rt)
                else:
                    rob_store.append(line)
                    rob[key] = line
                    computed["robustness"] += 1
                    bar.rob(line)
            description = runner.describe()
        else:
            bar.say(f"all {len(tasks)} runs are in runs.jsonl; writing the report")
            description = {"executor": "none (every run was already done)"}
        results = summarize(spec, runs, rob)
        session = _clean(
            {
                "executor": description,
                "wall_time": time.perf_counter() - t0,
                "runs_computed": computed["runs"],
                "runs_reused": len(tasks) - computed["runs"],
                "robustness_computed": computed["robustness"],
                "cpu_count": cpu_count(),
                "load_average_at_start": load_at_start,
            }
        )
        sessions = _previous_sessions(folder / "summary.json")
        if computed["runs"] or computed["robustness"]:
            sessions.append(session)  # a session that only rewrote the report is not one
        summary = _clean(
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
        session["wall_time"] = time.perf_counter() - t0
        files = [atomic_write_json(folder / "summary.json", summary)]
        return {**summary, "session": session, "files": [str(f) for f in files]}
    finally:
        if runner is not None:
            runner.close()
        runs_store.close()
        rob_store.close()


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


# --------------------------------------------------------------------------- text


def _f(x: Any, digits: int = 5) -> str:
    """A number in a verdict or a progress line: ``armsmc.reports.format.num(x, digits)``,
    written here because computation does not import the reports."""
    if x is None:
        return "—"
    x = float(x)
    if math.isnan(x):
        return "—"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    return f"{x:.{digits}g}"
