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
``summary.json``, ``README.md``, ``convergence.png``, ``robustness.png``
    The statistics, the Markdown report and the figures, rewritten at the end of every
    session from the two results files. ``armsmc campaign --check`` verifies them.
"""

from __future__ import annotations

import argparse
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
from ..errors import ArmsmcError, ParameterError, check_choice, shorten
from ..io import atomic_write_json, atomic_write_text, output_folder, try_lock
from ..params import (
    GAIN_NAMES,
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
    DaskError,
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
    "register_cli",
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


def check_campaign(folder: str | Path) -> list[str]:
    """What is stale in a campaign folder (empty: fresh).

    The inputs recorded in ``summary.json`` are recomputed with this version of armsmc
    (versions, settings hashes, fingerprints of the generated code), the statistics are
    recomputed from ``runs.jsonl`` and ``robustness.jsonl``, and ``README.md`` is rendered
    again from ``summary.json``; each difference is one entry.
    """
    folder = Path(folder)
    check_results_files(folder)
    path = folder / "summary.json"
    if not path.is_file():
        return [f"{path} is missing"]
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
        recorded = summary["inputs"]
        spec = CampaignSpec.from_dict(recorded["spec"])
    except UnicodeDecodeError as exc:
        return [f"{path} is unreadable (not UTF-8 text: byte 0x{exc.object[exc.start]:02x} at "
                f"offset {exc.start})"]  # fmt: skip
    except RecursionError:
        return [f"{path} is unreadable (too deeply nested)"]
    except (json.JSONDecodeError, KeyError, TypeError, ArmsmcError) as exc:
        return [f"{path} is unreadable ({exc})"]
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
    readme = folder / "README.md"
    try:
        readme_text = readme.read_text(encoding="utf-8") if readme.is_file() else None
    except UnicodeDecodeError:
        readme_text = None  # not UTF-8: not what render_readme writes
    if readme_text != render_readme(summary):
        stale.append("README.md")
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
    plots: bool = True,
    dask_timeout: float = DASK_TIMEOUT,
) -> dict[str, Any]:
    """Run (or continue) a campaign and write its folder ``out_dir/spec.name``.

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
    plots : bool
        Write ``convergence.png`` and ``robustness.png``.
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
        pooled = _pooled(spec, rob)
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
        files = []
        if plots:
            files += write_figures(folder, summary, pooled)
        session["wall_time"] = time.perf_counter() - t0
        files.append(atomic_write_json(folder / "summary.json", summary))
        files.append(atomic_write_text(folder / "README.md", render_readme(summary)))
        return {**summary, "session": session, "files": [str(f) for f in files]}
    finally:
        if runner is not None:
            runner.close()
        runs_store.close()
        rob_store.close()


# --------------------------------------------------------------------------- figures


def _pooled(spec: CampaignSpec, rob: Mapping[tuple, Mapping[str, Any]]) -> dict:
    """(variant, optimizer) → every J of the sweep (runs × cases), for the figure."""
    if spec.mc.cases == 0:
        return {}
    mc_hash, out = spec.mc.digest(), {}
    for v in spec.variants:
        h = spec.settings_hash(v.label)
        for o in spec.optimizers:
            lines = [rob[(v.label, o, s, h, mc_hash)] for s in spec.seeds]
            out[(v.label, o)] = np.array([_inf(x) for r in lines for x in r["J"]])
    return out


def _log_axis(ax: Any) -> bool:
    """A log-scale y axis with plain numbers (minor ticks labelled 2 and 5 over wide ranges).

    Only when the axis holds finite positive data: otherwise (every run diverged, nothing
    plotted) the axis stays linear and ``False`` is returned.
    """
    from matplotlib.ticker import FuncFormatter

    lo, hi = ax.dataLim.intervaly
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > 0):
        return False
    ax.set_yscale("log")
    lo, hi = ax.get_ylim()
    wide = hi > 10 * lo

    def minor(y: float, _pos: int) -> str:
        lead = f"{y:.0e}"[0]
        return f"{y:g}" if not wide or lead in "25" else ""

    ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _pos: f"{y:g}"))
    ax.yaxis.set_minor_formatter(FuncFormatter(minor))
    return True


def _nothing_finite(ax: Any, what: str) -> None:
    """Say on an empty axis that there is nothing to plot (every value diverged)."""
    ax.text(0.5, 0.5, f"{what}:\nnothing finite to plot", ha="center", va="center",
            transform=ax.transAxes, fontsize=9, color="0.3")  # fmt: skip


def write_figures(
    folder: Path, summary: Mapping[str, Any], pooled: Mapping[tuple[str, str], np.ndarray]
) -> list[Path]:
    """``convergence.png`` and (with a sweep) ``robustness.png``.

    ``pooled`` maps (variant, optimizer) to the J of every Monte Carlo case of every run.
    """
    from matplotlib.figure import Figure

    from ..reports.figures import save_figure

    groups = summary["results"]["groups"]
    variants = list(dict.fromkeys(g["variant"] for g in groups))
    colors = {"gwo": "tab:blue", "egwo": "tab:red"}
    rows = len(variants)
    files = []

    # Convergence: the whole run on a log scale, and the end of it zoomed in.
    fig = Figure(figsize=(11, 3.8 * rows))
    for i, v in enumerate(variants):
        axes = (fig.add_subplot(rows, 2, 2 * i + 1), fig.add_subplot(rows, 2, 2 * i + 2))
        tail_lo, tail_hi = math.inf, -math.inf
        for g in (g for g in groups if g["variant"] == v):
            c = g["convergence"]
            med, q1, q3 = (np.array([_inf(x) for x in c[k]]) for k in ("median", "q1", "q3"))
            it = np.arange(med.size)
            ok = np.isfinite(med) & np.isfinite(q1) & np.isfinite(q3)
            start = min(10, med.size - 1)
            tail = ok & (it >= start)
            if tail.any():
                tail_lo, tail_hi = min(tail_lo, q1[tail].min()), max(tail_hi, q3[tail].max())
            name, col = g["optimizer"].upper(), colors.get(g["optimizer"])
            for ax, sel in zip(axes, (ok, tail), strict=True):
                ax.plot(it[sel], med[sel], color=col, lw=1.6,
                        label=f"{name} median ({g['J']['n']} runs)")  # fmt: skip
                ax.fill_between(it[sel], q1[sel], q3[sel], color=col, alpha=0.2,
                                label=f"{name} quartiles")  # fmt: skip
        if not _log_axis(axes[0]):
            for ax in axes:
                _nothing_finite(ax, "every run diverged (J = ∞)")
        axes[0].set_title(f"{summary['name']}, variant {v}: best J so far, median and "
                          "quartiles over the runs", fontsize=9)  # fmt: skip
        axes[1].set_title(f"the same from iteration {start} on", fontsize=9)
        if math.isfinite(tail_lo) and tail_hi > tail_lo:
            pad = 0.05 * (tail_hi - tail_lo)
            axes[1].set_ylim(tail_lo - pad, tail_hi + pad)
        for ax in axes:
            ax.set_xlabel("iteration (0: initial population)")
            ax.set_ylabel("best J so far")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
    fig.tight_layout()
    files.append(save_figure(fig, folder / "convergence.png"))

    if not pooled or not all(g["robustness"] for g in groups):
        return files
    # Robustness: the tuned J per run, and J over every Monte Carlo case of every run.
    fig = Figure(figsize=(11, 3.8 * rows))
    for i, v in enumerate(variants):
        gs = [g for g in groups if g["variant"] == v]
        ax1, ax2 = fig.add_subplot(rows, 2, 2 * i + 1), fig.add_subplot(rows, 2, 2 * i + 2)
        nominal = [np.array([_inf(x) for x in g["J_per_run"]]) for g in gs]
        fin = [a[np.isfinite(a)] for a in nominal]
        ax1.boxplot(fin, showmeans=True)
        for k, vals in enumerate(fin):
            jitter = np.linspace(-0.15, 0.15, vals.size) if vals.size > 1 else np.zeros(vals.size)
            ax1.plot(k + 1 + jitter, vals, ".", color="0.35", ms=4)
        ax1.set_xticks(range(1, len(gs) + 1), [
            f"{g['optimizer'].upper()}\n{int(np.sum(~np.isfinite(a)))}/{a.size} diverged"
            for g, a in zip(gs, nominal, strict=True)])  # fmt: skip
        if not any(f.size for f in fin):
            _nothing_finite(ax1, "every run diverged (J = ∞)")
        ax1.set_ylabel("J of the tuned gains (tuning scenario)")
        ax1.set_title(f"variant {v}: tuned J, one point per run (triangle: mean)", fontsize=9)
        mc = [np.asarray(pooled.get((v, g["optimizer"]), []), dtype=float) for g in gs]
        fin = [m[np.isfinite(m)] for m in mc]
        ax2.boxplot(fin, whis=(5, 95), showmeans=True, flierprops={"markersize": 2})
        ax2.set_xticks(range(1, len(gs) + 1), [
            f"{g['optimizer'].upper()}\n{int(np.sum(~np.isfinite(m)))}/{m.size} diverged"
            for g, m in zip(gs, mc, strict=True)])  # fmt: skip
        if not any(f.size for f in fin):
            _nothing_finite(ax2, "every case diverged (J = ∞)")
        elif all(f.size for f in fin) and max(f.max() for f in fin) > 5 * min(f.min() for f in fin):
            _log_axis(ax2)
        cases = gs[0]["robustness"]["cases"]
        ax2.set_ylabel("J in the Monte Carlo cases")
        ax2.set_title(f"variant {v}: {cases} cases × {gs[0]['J']['n']} runs (whiskers 5-95 %)",
                      fontsize=9)  # fmt: skip
        for ax in (ax1, ax2):
            ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    files.append(save_figure(fig, folder / "robustness.png"))
    return files


# --------------------------------------------------------------------------- README


def _f(x: Any, digits: int = 5) -> str:
    if x is None:
        return "—"
    x = float(x)
    if math.isnan(x):
        return "—"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    return f"{x:.{digits}g}"


def _fi(x: Any, digits: int = 5) -> str:
    """A ``J`` statistic read back from ``summary.json``, where ``null`` is ``J = inf``."""
    return _f(_inf(x), digits)


def _p(x: Any) -> str:
    return "—" if x is None else f"{float(x):.3g}"


def _z(x: Any) -> str:
    """A test statistic, or "not computed" (``None``/nan: nothing to rank)."""
    return "not computed" if x is None or math.isnan(float(x)) else f"{float(x):.3f}"


def _seeds_text(seeds: Sequence[int]) -> str:
    s = list(seeds)
    if s == list(range(s[0], s[0] + len(s))) and len(s) > 2:
        return f"{s[0]}–{s[-1]}"
    return ", ".join(map(str, s))


def scenario_flags(scn: Mapping[str, Any]) -> list[str]:
    """The command-line options that turn the paper scenario into ``scn`` (a
    :meth:`Scenario.to_dict`); ``--config SCENARIO.toml`` when options cannot say it."""
    paper = PAPER.to_dict()
    parts: list[str] = []
    opts = {
        "horizon": "--horizon",
        "dt": "--dt",
        "reaching": "--reaching",
        "switching": "--switching",
        "phi": "--phi",
        "noise_std": "--noise-std",
        "seed": "--noise-seed",
    }
    for k, opt in opts.items():
        if scn.get(k) != paper.get(k):
            parts.append(f"{opt} {scn[k]:g}" if isinstance(scn[k], float) else f"{opt} {scn[k]}")
    if scn.get("torque_limit"):
        tl = scn["torque_limit"]
        parts.append(f"--torque-limit {','.join(f'{x:g}' for x in dict.fromkeys(tl))}")
    flags = ("torque_limit", "arm", "plant", "reference", "initial")
    if scn.get("arm") != paper["arm"]:
        arm = {k: v for k, v in scn["arm"].items() if v != paper["arm"][k]}
        parts.append("--arm-param " + ",".join(f"{k}={v!r}" for k, v in arm.items()))
    if scn.get("plant") is not None:
        plant = {k: v for k, v in scn["plant"].items() if v != scn["arm"][k]}
        parts.append("--plant-param " + ",".join(f"{k}={v!r}" for k, v in plant.items()))
    if scn.get("reference") != paper["reference"]:
        ref = scn["reference"]
        parts.append(f"--reference '{ref['qd1']}; {ref['qd2']}'")
    for key, opt in (("q", "--q0"), ("dq", "--dq0")):
        if scn["initial"][key] != paper["initial"][key]:
            parts.append(f"{opt} " + ",".join(repr(float(x)) for x in scn["initial"][key]))
    # The name of a scenario changed by these options, "paper (modified: ...)", comes back
    # with them; any other difference needs the scenario file.
    rest = {k: v for k, v in scn.items() if k not in (*opts, *flags)}
    if rest.get("name", "").startswith(f"{paper['name']} (modified: "):
        rest["name"] = paper["name"]
    if rest != {k: v for k, v in paper.items() if k not in (*opts, *flags)}:
        parts.append("--config SCENARIO.toml  # the scenario recorded in summary.json")
    return parts


def command_line(spec_d: Mapping[str, Any]) -> str:
    """The ``armsmc campaign`` command that reruns a recorded campaign (from its spec)."""
    seeds = list(spec_d["seeds"])
    parts = ["armsmc campaign"]
    if seeds == list(range(len(seeds))):
        parts.append(f"--runs {len(seeds)}")
    else:
        parts.append(f"--seeds {','.join(map(str, seeds))}")
    parts.append(f"--optimizers {','.join(spec_d['optimizers'])}")
    parts.append(f"--wolves {spec_d['wolves']} --iterations {spec_d['iterations']}")
    if spec_d.get("bounds"):
        parts.append(
            "--bounds " + ",".join(f"{k}={v[0]:g}:{v[1]:g}" for k, v in spec_d["bounds"].items())
        )
    parts += scenario_flags(spec_d["scenario"])
    for v in spec_d["variants"]:
        if v["label"] != "base" or v["overrides"]:
            ov = ",".join(f"{k}={x}" for k, x in v["overrides"].items())
            parts.append(f"--variant {v['label']}" + (f":{ov}" if ov else ""))
    mc = spec_d["mc"]
    parts.append(
        f"--mc {mc['cases']} --mc-sigma {mc['sigma']:g} --mc-perturb "
        f"{mc['perturb']:g} --mc-seed {mc['seed']}"
    )
    parts.append(f"--name {spec_d['name']}")
    return " ".join(parts)


def render_readme(summary: Mapping[str, Any]) -> str:
    """The Markdown report of a campaign from its ``summary.json`` (deterministic)."""
    inp, res, env = summary["inputs"], summary["results"], summary["environment"]
    spec = inp["spec"]
    scn = spec["scenario"]
    mc = spec["mc"]
    groups = res["groups"]
    n_runs = len(spec["seeds"])
    L: list[str] = []
    add = L.append
    add(
        f"# Campaign `{summary['name']}`: {' vs '.join(o.upper() for o in spec['optimizers'])}"
        f", {n_runs} seeds each"
    )
    add("")
    add(
        f"Generated by `armsmc campaign` (armsmc {inp['armsmc_version']}, CasADi "
        f"{inp['casadi_version']}, NumPy {env['numpy_version']}, SciPy "
        f"{env['scipy_version']}) from `runs.jsonl` and `robustness.jsonl` beside this "
        "file; do not edit. Rerun (finished runs are kept and skipped when `--out-dir` names "
        "the folder that holds this one: `reports/campaign` for a committed campaign, "
        "`runs/campaign` by default):"
    )
    add("")
    add("```sh")
    add(command_line(spec))
    add("```")
    add("")
    add(
        f"Check that it is fresh: `armsmc campaign --check --name {summary['name']}` "
        "(exit 1 if the recorded inputs, the generated code or the statistics differ from "
        "what this version computes)."
    )
    add("")
    add("## Setup")
    add("")
    ref = scn["reference"]
    add(
        f"- Scenario `{scn['name']}`: q_d = ({ref['qd1']}, {ref['qd2']}), q(0) = "
        f"({_f(scn['initial']['q'][0])}, {_f(scn['initial']['q'][1])}), T = {scn['horizon']:g} "
        f"s, RK4 dt = {scn['dt']:g} s, reaching `{scn['reaching']}`, switching "
        f"`{scn['switching']}`, disturbance σ = {scn['noise_std']:g} during tuning"
        + (f", torque limit {scn['torque_limit'][0]:g} N m" if scn.get("torque_limit") else "")
        + "."
    )
    arm = scn["arm"]
    add(
        f"- Arm (an assumption: the paper gives no values): M1 = {arm['M1']:g} kg, M2 = "
        f"{arm['M2']:g} kg, L1 = {arm['L1']:g} m, L2 = {arm['L2']:g} m, g = {arm['g']:g} m/s²."
    )
    bounds = spec.get("bounds") or {}
    box = {k: bounds.get(k, v) for k, v in scn["bounds"].items()}
    add(
        "- Tuned: the NSMC gains X = [kp1, kd1, kp2, kd2, Ks, γ, μ] minimising J = "
        "sqrt(∫e1²) + sqrt(∫e2²) (eq. 27), in the box "
        + ", ".join(f"{k} ∈ [{v[0]:g}, {v[1]:g}]" for k, v in box.items())
        + "."
    )
    add(
        f"- Each run: {spec['wolves']} wolves × {spec['iterations']} iterations "
        f"({spec['wolves'] * (spec['iterations'] + 1)} rollouts), seeds "
        f"{_seeds_text(spec['seeds'])}. GWO: emphasis (1, 1, 1); EGWO: (1.1, 1.0, 0.9). "
        "GWO and EGWO with the same seed start from the same initial population."
    )
    variants = spec["variants"]
    if len(variants) > 1 or variants[0]["overrides"]:
        add(
            "- Variants: "
            + "; ".join(
                f"`{v['label']}`"
                + (
                    " (" + ", ".join(f"{k} = {x}" for k, x in v["overrides"].items()) + ")"
                    if v["overrides"]
                    else " (the scenario as is)"
                )
                for v in variants
            )
            + "."
        )
    if mc["cases"]:
        add(
            f"- Robustness: each run's best gains over {mc['cases']} Monte Carlo cases (the "
            f"same cases for every run, seed {mc['seed']}): a disturbance of σ = "
            f"{mc['sigma']:g} (eq. 29) with its own seed, and a plant whose M1, M2, L1, L2 are "
            f"each the nominal value × (1 + u), u ~ U(−{mc['perturb']:g} %, "
            f"+{mc['perturb']:g} %), g nominal; the controller keeps the nominal model."
        )
    add("")
    add("## Tuned J per optimizer")
    add("")
    add(
        "J of each run's best gains on the tuning scenario (lower is better); std is the "
        "sample standard deviation (n − 1). A diverged run would count as J = ∞. The last "
        f"column counts the runs within {100 * NEAR_BEST:g} % of the best J that any run of "
        "the variant found (a success rate)."
    )
    add("")
    add("| variant | optimizer | runs | best | worst | mean | median | std | diverged "
        f"| within {100 * NEAR_BEST:g} % of the best |")  # fmt: skip
    add("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for g in groups:
        j = g["J"]
        std = "undefined" if "std" in (j.get("undefined") or {}) else _f(j["std"], 3)
        add(
            f"| {g['variant']} | {g['optimizer'].upper()} | {j['n']} | {_fi(j['best'])} | "
            f"{_fi(j['worst'])} | {_fi(j['mean'])} | {_fi(j['median'])} | {std} | "
            f"{j['n_diverged']} | {g['near_best']['n']} of {j['n']} |"
        )
    add("")
    all_div = [g for g in groups if g["J"]["n"] and g["J"]["n_diverged"] == g["J"]["n"]]
    if all_div and len(all_div) == len(groups):
        add(
            "**Every run of this campaign diverged** (J = ∞ for each of the "
            f"{sum(g['J']['n'] for g in groups)} runs): no gains the optimizers tried in the "
            "search box kept the closed loop bounded over the horizon. So best, worst, mean "
            "and median are ∞, the standard deviation is undefined, no run counts as finding "
            "the best, the rank-sum test is not computed, and the figures have nothing finite "
            "to plot. The gains below are those of a diverged run; widen or move the box."
        )
        add("")
    else:
        for g in all_div:
            pre = f"variant `{g['variant']}`, " if len(variants) > 1 else ""
            add(
                f"- {pre}{g['optimizer'].upper()}: every run diverged (J = ∞ for all "
                f"{g['J']['n']}); its statistics are ∞ and its std undefined."
            )
        if all_div:
            add("")
    if res["tests"]:
        add("## Is EGWO better than GWO? Wilcoxon rank-sum test")
        add("")
        add(
            "`scipy.stats.ranksums(J_EGWO, J_GWO)`: the verdict uses the two-sided "
            "alternative (H0: both optimizers' J come from the same distribution); the "
            "one-sided p tests the paper's claim (H1: EGWO's J tends to be lower). "
            f"α = {ALPHA:g}."
        )
        add("")
        add(
            "| variant | compared | z | p (two-sided) | p (H1: EGWO lower) | paired signed-rank p |"
        )
        add("|---|---|---:|---:|---:|---:|")
        for t in res["tests"]:
            for k in ("J", "robustness"):
                if k in t:
                    c = t[k]
                    add(
                        f"| {t['variant']} | {c['what']} | {_z(c['statistic'])} | "
                        f"{_p(c['pvalue_two_sided'])} | {_p(c['pvalue_egwo_less'])} | "
                        f"{_p(c['paired'].get('pvalue'))} |"
                    )
        add("")
        for t in res["tests"]:
            pre = f"`{t['variant']}`: " if len(variants) > 1 else ""
            add(f"- **Verdict ({pre}tuned J):** {t['J']['verdict']}.")
            if "robustness" in t:
                add(
                    f"- **Verdict ({pre}robustness, per-run median over the cases):** "
                    f"{t['robustness']['verdict']}."
                )
        add("")
        add(
            "The paired column is the Wilcoxon signed-rank test on the pairs of runs with the "
            "same seed (same initial population), two-sided; it is a second opinion, not "
            "the reported test."
        )
        add("")
    add("## Convergence")
    add("")
    add("![convergence: median and quartiles of the best J per iteration](convergence.png)")
    add("")
    add(
        "Median and interquartile band over the runs of the best J found after each "
        "iteration (iteration 0: the initial population)."
    )
    add("")
    add("| variant | optimizer | median J at iteration 0 | 10 | 25 | 50 | last |")
    add("|---|---|---:|---:|---:|---:|---:|")
    for g in groups:
        med = g["convergence"]["median"]
        pick = [_f(_inf(med[i])) if i < len(med) else "" for i in (0, 10, 25, 50)]
        last = _f(_inf(med[-1]))
        add(f"| {g['variant']} | {g['optimizer'].upper()} | {' | '.join(pick)} | {last} |")
    add("")
    if mc["cases"]:
        add("## Robustness")
        add("")
        add("![robustness: J per run and over the Monte Carlo cases](robustness.png)")
        add("")
        add(
            f"Each run's best gains over the {mc['cases']} cases. Pooled: all runs × cases "
            "together; per-run median: the median J of one run's gains over the cases, "
            "summarised over the runs. A diverged case counts as J = ∞."
        )
        add("")
        add(
            "| variant | optimizer | cases | diverged | pooled median [q1, q3] | pooled worst "
            "| per-run median: best | mean | median | worst |"
        )
        add("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
        for g in groups:
            r = g["robustness"]
            p, m = r["pooled"], r["per_run_median"]
            frac = p["n_diverged"] / p["n"] if p["n"] else 0.0
            add(
                f"| {g['variant']} | {g['optimizer'].upper()} | {p['n']} | {p['n_diverged']} "
                f"({100 * frac:.1f} %) | {_fi(p['median'])} [{_fi(p['q1'])}, {_fi(p['q3'])}] | "
                f"{_fi(p['worst'])} | {_fi(m['best'])} | {_fi(m['mean'])} | {_fi(m['median'])} | "
                f"{_fi(m['worst'])} |"
            )
        add("")
    add("## Best gains found")
    add("")
    names = _ordered(groups[0]["best_run"]["gains"]) if groups else GAIN_NAMES
    add("| variant | optimizer | seed | J | " + " | ".join(names) + " |")
    add("|---|---|---:|---:|" + "---:|" * len(names))
    for g in groups:
        b = g["best_run"]
        add(
            f"| {g['variant']} | {g['optimizer'].upper()} | {b['seed']} | {_fi(b['J'])} | "
            + " | ".join(_f(b["gains"][n], 6) for n in names)
            + " |"
        )
    add("")
    for g in groups:
        ab = g["best_run"]["at_bounds"]
        if ab:
            pre = f"{g['variant']}, " if len(variants) > 1 else ""
            add(f"- {pre}{g['optimizer'].upper()}: at a bound of the search box (within 0.1 % of "
                "its width): " + ", ".join(f"{n} ({w})" for n, w in ab.items()) + ".")  # fmt: skip
    if any(g["best_run"]["at_bounds"] for g in groups):
        add("")
        add("A gain at a bound means the box, not the optimizer, stopped the search there; "
            "a larger box may give a lower J.")  # fmt: skip
        add("")
    add(
        "Replay a best run with its gains in full (`--gains-file summary.json` replays the best "
        "of all runs and `summary.json#GROUP` a group's best, e.g. `#egwo`, on the scenario "
        "recorded here):"
    )
    add("")
    add("```sh")
    spec_obj = CampaignSpec.from_dict(spec)
    for g in groups:
        b = g["best_run"]
        flags = scenario_flags(spec_obj.variant_scenario(g["variant"]).to_dict())
        flags = [f.split("  #")[0] for f in flags]
        gains = ",".join(f"{n}={float(b['gains'][n])!r}" for n in _ordered(b["gains"]))
        pre = f"{g['variant']}, " if len(variants) > 1 else ""
        add(" ".join(["armsmc simulate --controller nsmc --gains", gains, *flags])
            + f"  # {pre}{g['optimizer'].upper()}, seed {b['seed']}, J = {_f(b['J'])}")  # fmt: skip
    add("```")
    add("")
    add("## Execution")
    add("")
    sessions = summary["sessions"]
    if not sessions:
        add("- No session information: `summary.json` was rebuilt without one that ran tasks.")
    for k, ses in enumerate(sessions, start=1):
        ex = ses["executor"]
        where = ex.get("executor", "?")
        if where == "dask":
            prof = ex.get("worker_profiler")
            where += f" (scheduler {ex.get('scheduler')}" + (
                f", Dask's worker profiler {prof})" if prof else ")"
            )
        load = ses.get("load_average_at_start")
        add(
            (f"- Session {k}: " if len(sessions) > 1 else "- ")
            + f"{ses['runs_computed']} runs and {ses['robustness_computed']} robustness sweeps "
            f"computed ({ses['runs_reused']} runs reused from `runs.jsonl`) by executor {where} "
            f"with {ex.get('workers', '—')} workers, each run serially inside its worker, on a "
            f"machine with {ses['cpu_count']} cores"
            + (f" (1-minute load average {load:.2f} at the start)" if load is not None else "")
            + f": wall time {_duration(ses['wall_time'])} ({ses['wall_time']:.1f} s)."
        )
    if len(sessions) > 1:
        total = sum(s["wall_time"] for s in sessions)
        add(f"- All sessions: {_duration(total)} ({total:.1f} s); a session that was killed "
            "records nothing, its finished runs count as reused in the next one.")  # fmt: skip
    per_run = [g["run_wall_time"]["mean"] for g in groups]
    add(
        "- One run took "
        + ", ".join(
            f"{_f(t, 3)} s ({g['optimizer'].upper()}"
            + (f", {g['variant']})" if len(variants) > 1 else ")")
            for t, g in zip(per_run, groups, strict=True)
        )
        + " on average (its own wall time, compiling included)."
    )
    add("")
    add("## Files")
    add("")
    add("- `runs.jsonl`: one line per run (key, J, gains, convergence history).")
    add("- `robustness.jsonl`: one line per run's sweep (J per case).")
    add("- `summary.json`: the inputs, the statistics of this page, the Monte Carlo cases.")
    add("- `campaign.json`: the settings the campaign was started with.")
    add("")
    return "\n".join(L)


# --------------------------------------------------------------------------- CLI


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0-4,10"`` → ``(0, 1, 2, 3, 4, 10)``.

    Examples
    --------
    >>> parse_seeds("0-2, 7")
    (0, 1, 2, 7)
    """
    out: list[int] = []
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            continue
        lo, dash, hi = item.partition("-")
        try:
            rng = range(int(lo), int(hi) + 1) if dash else range(int(lo), int(lo) + 1)
        except ValueError:
            raise ParameterError(
                f"--seeds: expected integers and ranges such as 0-29,40; got {item!r}"
            ) from None
        if dash and int(hi) < int(lo):
            raise ParameterError(f"--seeds: range {item} is empty")
        out += list(rng)
    if not out:
        raise ParameterError(f"--seeds: expected integers and ranges such as 0-29; got {text!r}")
    if any(s < 0 for s in out):
        raise ParameterError(f"--seeds: seeds must be >= 0; got {text!r}")
    if len(set(out)) != len(out):
        raise ParameterError(f"--seeds: a seed appears twice in {text!r}")
    return tuple(out)


def register_cli(sub: argparse._SubParsersAction) -> None:
    """Add ``armsmc campaign`` to the subcommands of the ``armsmc`` parser."""
    from ..cli.main import add_scenario_args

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
        type=float,
        default=10.0,
        help="plant M1, M2, L1, L2 perturbed uniformly by ±this %% (default 10)",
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


def spec_from_args(args: argparse.Namespace) -> CampaignSpec:
    """The :class:`CampaignSpec` of the ``armsmc campaign`` options."""
    from ..cli.main import UsageError, scenario_from_args
    from ..tuning.tune import parse_bounds

    scn, _ = scenario_from_args(args)
    if args.runs is not None:
        if args.runs < 1:
            raise UsageError(f"--runs must be an integer >= 1; got {args.runs}")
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
    try:
        mc = MonteCarlo(
            cases=args.mc, sigma=args.mc_sigma, perturb=args.mc_perturb, seed=args.mc_seed
        )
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
    from ..cli.main import EXIT_CHECK_FAILED, EXIT_OK, UsageError, emit_json

    if args.out_dir is None:
        args.out_dir = DEFAULT_OUT_DIR if args.check else RUNS_OUT_DIR
    if args.check:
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
        return EXIT_OK
    if args.quiet:
        return EXIT_OK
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
            f"{'undefined' if 'std' in (j.get('undefined') or {}) else _f(j['std'], 3):>9}"
        )
    if res["groups"] and all(g["J"]["n_diverged"] == g["J"]["n"] for g in res["groups"]):
        print("  every run diverged (J = ∞): std undefined, no test computed; see the report")
    for t in res["tests"]:
        print(f"  rank-sum EGWO vs GWO ({t['variant']}): {t['J']['verdict']}")
        if "robustness" in t:
            print(f"  robustness ({t['variant']}): {t['robustness']['verdict']}")
    print(f"  report: {folder / 'README.md'}")
    return EXIT_OK


def _check_any(folder: Path) -> list[str]:
    """:func:`check_campaign`, or :func:`armsmc.experiments.tuners.check_tuners` for a
    comparison."""
    try:
        fmt = json.loads((folder / "summary.json").read_text(encoding="utf-8")).get("format")
    except (OSError, ValueError, AttributeError, RecursionError):
        fmt = None
    if fmt == "armsmc.tuners.summary/1":
        from .tuners import check_tuners

        return check_tuners(folder)
    return check_campaign(folder)


def _cmd_tuners(args: argparse.Namespace) -> int:
    """``armsmc campaign --tuners ...``: a tuner comparison (:mod:`armsmc.experiments.tuners`)."""
    from ..cli.main import EXIT_OK, UsageError, emit_json, scenario_from_args
    from .tuners import TunerSpec, run_tuners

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
    if args.json:
        emit_json(summary)
    elif not args.quiet:
        for t, d in summary["results"]["stats"]["tuners"].items():
            print(f"  {t:<12} success {d['successes']}/{d['n']}, median J {d['median']:.6g}")
        print(f"  report: {Path(args.out_dir) / name / 'README.md'}")
    return EXIT_OK
