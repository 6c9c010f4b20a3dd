"""Tuning the NSMC gains with GWO / EGWO over the compiled rollout (``armsmc tune``).

The objective is ``J`` of eq. 27 (``sqrt(∫e1²) + sqrt(∫e2²)`` over the horizon) of the NSMC
closed loop, for the tuning vector ``X = [kp1, kd1, kp2, kd2, Ks, gamma, mu]``; a diverged
rollout has ``J = inf`` and ranks last. A whole population is evaluated per call into the
compiled library, by an executor of :mod:`armsmc.sim.executors` (serial, threads or processes:
the same seed gives the same result on every one).

Files
-----
``result.json`` (``--out``, default ``runs/tune-result.json`` under the current folder)
    One JSON object, the schema of :meth:`TuneResult.to_dict`: ``controller`` ("nsmc") and
    ``gains`` by name (what ``armsmc simulate --gains-file`` reads), ``J``, ``initial_J``,
    ``history`` (best ``J`` after each iteration), ``nfev``, ``nit``, ``seed``,
    ``optimizer`` (method, wolves, iterations, emphasis, bounds), ``executor``,
    ``scenario_digest`` and ``scenario``, ``armsmc_version``, ``wall_time`` [s] and
    ``evaluations_per_second``. Non-finite numbers are written as ``null``.
``<out stem>.png``
    The convergence plot, beside the result (:mod:`armsmc.reports.tune`).
checkpoint (``--checkpoint``, default ``<out stem>.checkpoint.json``)
    Written atomically after the initial population and after every iteration: the solver
    state (:meth:`armsmc.tuning.optimize.GreyWolfSolver.get_state`: positions, leaders, iteration,
    RNG state), the tuning settings and the scenario. ``--resume`` continues from it and
    ends with exactly the result of an uninterrupted run (Ctrl-C or ``kill -9`` at any
    moment). The default checkpoint is deleted when the run completes; one named with
    ``--checkpoint`` is kept.

The command line is :mod:`armsmc.cli.tune`.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..control.registry import controller as controller_entry
from ..control.scenario import Gains, Scenario
from ..errors import ArmsmcError, ParameterError
from ..io import atomic_write_json, derived_output, distinct_outputs
from ..sim.executors import EXECUTORS, Executor, make_executor
from .optimize import GreyWolfSolver
from .peers import PEER_METHODS
from .polish import GRAD_COST, polish
from .settings import (
    OPTIMIZERS,
    POLISH_SHARE,
    TUNED_CONTROLLER,
    TuneSettings,
    parse_bounds,
    tuning_bounds,
)

__all__ = [
    "OPTIMIZERS",
    "POLISH_SHARE",
    "TUNED_CONTROLLER",
    "ArmObjective",
    "TuneError",
    "TuneResult",
    "TuneSettings",
    "default_checkpoint",
    "parse_bounds",
    "read_checkpoint",
    "tune",
    "tuning_bounds",
    "write_result",
]

RESULT_FORMAT = "armsmc.tune.result/1"
CHECKPOINT_FORMAT = "armsmc.tune.checkpoint/1"
DEFAULT_OUT = Path("runs/tune-result.json")  # runs/ is not committed


class TuneError(ArmsmcError, ValueError):
    """A tuning run cannot start or resume as asked (bad checkpoint, other settings)."""


# --------------------------------------------------------------------------- objective


class ArmObjective:
    """Batch objective of the optimizer: ``J`` of eq. 27 for every row of a population.

    Parameters
    ----------
    scn : Scenario
        The experiment (horizon, step, reference, disturbance, ...).
    executor : Executor
        Where the rollouts run.
    controller : str, default "nsmc"

    Attributes
    ----------
    nfev : int
        Rollouts done by this object.
    seconds : float
        Wall time spent in the executor.

    Examples
    --------
    >>> import numpy as np
    >>> from armsmc.sim.executors import make_executor
    >>> from armsmc.params import PAPER, preset
    >>> fun = ArmObjective(PAPER.replace(horizon=0.2), make_executor("serial"))
    >>> fun(np.array([preset("nsmc-egwo").law_vector()])).shape
    (1,)
    """

    def __init__(self, scn: Scenario, executor: Executor, controller: str = TUNED_CONTROLLER):
        self.scn = scn
        self.executor = executor
        self.controller = controller
        self.nfev = 0
        self.seconds = 0.0

    def __call__(self, X: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        J = self.executor.map_population(self.scn, self.controller, X)
        self.seconds += time.perf_counter() - t0
        self.nfev += len(J)
        return J


def _fun_grad(scn: Scenario, backend: str) -> Callable[[np.ndarray], tuple[float, np.ndarray]]:
    """``x -> (J, dJ/dx)`` of the tuned controller under ``scn`` (compiled sensitivities)."""
    from ..sim.simulate import rollout_grad

    def fg(x: np.ndarray) -> tuple[float, np.ndarray]:
        if not _accepted(x):  # outside what the law accepts
            return math.inf, np.full(len(x), math.nan)
        r, g = rollout_grad(scn, Gains.from_vector(TUNED_CONTROLLER, x), backend=backend)
        return r.J, g

    return fg


def _accepted(x: np.ndarray) -> bool:
    """Whether the NSMC vector ``x`` (``kp, kd`` per joint, then ``Ks, γ, μ``) is one the
    law accepts: finite, ``kp, kd, Ks > 0``, ``γ >= 0``, ``μ >= 1``."""
    m = len(x) - 3
    return bool(np.all(np.isfinite(x)) and x[m + 2] >= 1.0 and np.all(x[: m + 1] > 0)
                and x[m + 1] >= 0)  # fmt: skip


def _gains_of(scn: Scenario, settings: TuneSettings, x) -> Gains:
    """The :class:`Gains` of the tuned vector ``x``."""
    return controller_entry(settings.controller).from_tuning(x, scn.n)


class CostObjective(ArmObjective):
    """:class:`ArmObjective` with the optional terms of :class:`TuneSettings`: every row is
    simulated with its torque (:func:`armsmc.sim.simulate.simulate`, serially) and scored
    ``J + w_e Σ∫τ² dt + w_c Σ TV(τ)/T``, or ``inf`` when it saturates more than allowed."""

    def __init__(self, scn: Scenario, executor: Executor, settings: TuneSettings):
        super().__init__(scn, executor, settings.controller)
        self.settings = settings

    def __call__(self, X: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        out = np.array([cost_terms(self.scn, row, self.settings)["objective"] for row in X])
        self.seconds += time.perf_counter() - t0
        self.nfev += len(out)
        return out


def saturation_fraction(sim) -> float:
    """Share of the samples at which the applied torque sits on the limit (any joint)."""
    lim = sim.scenario.effective_torque_limit
    if lim is None:
        return 0.0
    on = np.abs(sim.tau) >= np.asarray(lim, float) * (1 - 1e-12)
    return float(np.mean(np.any(on, axis=1)))


def cost_terms(scn: Scenario, x, settings: TuneSettings, *, backend: str = "auto") -> dict:
    """J, effort, chattering, peak torque and saturation of the gains ``x`` (one simulated
    trajectory), and the objective ``tune`` minimises with ``settings``' weights."""
    from ..sim.metrics import chattering, control_effort, peak_torque
    from ..sim.simulate import simulate

    x = np.asarray(x, float)
    try:
        gains = _gains_of(scn, settings, x)
    except ParameterError:  # outside what the law accepts
        return {"objective": math.inf, "J": math.inf}
    if gains.controller == TUNED_CONTROLLER and not _accepted(x):
        return {"objective": math.inf, "J": math.inf}
    sim = simulate(scn, gains, backend=backend)
    effort, chat = sum(control_effort(sim)), sum(chattering(sim))
    sat = saturation_fraction(sim)
    obj = sim.J + settings.effort_weight * effort + settings.chattering_weight * chat
    if settings.max_saturation is not None and sat > settings.max_saturation:
        obj = math.inf
    if not math.isfinite(obj):
        obj = math.inf
    return {
        "objective": obj,
        "J": sim.J,
        "effort_total": effort,
        "chattering_total": chat,
        "peak_torque": peak_torque(sim),
        "saturation": sat,
    }


def _clean_costs(c: dict) -> dict:
    from ..text import finite_or_none

    return {k: (finite_or_none(v) if isinstance(v, float) else v) for k, v in c.items()}


def _objective(scn: Scenario, ex: Executor, settings: TuneSettings) -> ArmObjective:
    if settings.has_costs:
        return CostObjective(scn, ex, settings)
    return ArmObjective(scn, ex, settings.controller)


# --------------------------------------------------------------------------- result


def _none_to_inf(v: float | None) -> float:
    return math.inf if v is None else float(v)


@dataclass
class TuneResult:
    """Outcome of :func:`tune` (written by :func:`write_result`, schema in :meth:`to_dict`).

    Attributes
    ----------
    gains : Gains
        The best gains found (alpha), of the tuned controller.
    J : float
        Their objective (``inf`` if no rollout stayed finite).
    history : ndarray (nit,)
        Best ``J`` after each iteration; ``initial_J`` is the best of the initial population.
    nfev, nit : int
        Rollouts and iterations done (``nfev = wolves * (nit + 1)``).
    success : bool
        All iterations done and ``J`` finite.
    message : str
    settings : TuneSettings
        Resolved settings (the seed actually used, the emphasis and every bound).
    scenario : Scenario
    wall_time : float
        Seconds of computation over all sessions of the run (an interrupted session counts
        up to its last checkpoint).
    sessions : int
        1 for an uninterrupted run, plus one per resume.
    executor : dict
        :meth:`armsmc.sim.executors.Executor.describe` of the last session.
    evaluations_per_second : float
        Rollouts per second over the iterations of the last session (start-up, compiling
        and the initial population not counted; checkpoint writes counted); ``nan`` if it
        did no iteration.
    """

    gains: Gains
    J: float
    initial_J: float
    history: np.ndarray
    nfev: int
    nit: int
    success: bool
    message: str
    settings: TuneSettings
    scenario: Scenario
    wall_time: float
    sessions: int = 1
    executor: dict = field(default_factory=dict)
    evaluations_per_second: float = math.nan
    polish: dict | None = None
    nfev_history: list[int] | None = None
    costs: dict | None = None

    @property
    def controller(self) -> str:
        return self.gains.controller

    @property
    def rollout_equivalents(self) -> float:
        """What the run cost: its rollouts plus the polish's gradients at their cost."""
        return self.nfev + (self.polish["cost"] if self.polish else 0.0)

    @property
    def tuned_vector(self) -> dict[str, float]:
        """The tuned vector by name (the controller's own: NSMC's gains, PD's ``kp, kd``, …;
        CT/LQR's weights are not recoverable from its gains, so its gains are given)."""
        reg = controller_entry(self.controller)
        try:
            vec = reg.tuning_vector(self.gains)
        except ParameterError:  # CT/LQR: its weights do not follow from its gains
            return {}
        return dict(zip(reg.tuning_names(self.gains.n), vec, strict=True))

    def at_bounds(self, rtol: float = 1e-6) -> dict[str, str]:
        """The gains that sit on an edge of the search box: name → ``"lower"``/``"upper"``
        (within ``rtol`` of the box width). An optimum on the edge says the box, not the
        objective, stopped the search."""
        out = {}
        own = self.tuned_vector
        for name, v in own.items():
            lo, hi = self.settings.bounds[name]
            tol = rtol * (hi - lo)
            if v <= lo + tol:
                out[name] = "lower"
            elif v >= hi - tol:
                out[name] = "upper"
        return out

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``result.json`` (non-finite numbers as ``None``)."""
        from ..text import finite_or_none

        s = self.settings
        return {
            "format": RESULT_FORMAT,
            "controller": self.controller,
            "gains": self.gains.as_dict(),
            "J": finite_or_none(self.J),
            "initial_J": finite_or_none(self.initial_J),
            "history": [finite_or_none(v) for v in self.history],
            "nfev": self.nfev,
            "nit": self.nit,
            "success": self.success,
            "message": self.message,
            "seed": s.seed,
            "optimizer": {
                "method": s.method,
                "wolves": s.wolves,
                "iterations": s.optimizer_iterations,
                "emphasis": list(s.emphasis) if s.emphasis else None,
                "bounds": s.as_dict()["bounds"],
            },
            "executor": dict(self.executor),
            "scenario_digest": self.scenario.digest(),
            "scenario": self.scenario.to_dict(),
            "armsmc_version": __version__,
            "wall_time": self.wall_time,
            "sessions": self.sessions,
            "evaluations_per_second": finite_or_none(self.evaluations_per_second),
            "at_bounds": self.at_bounds(),
            **({"costs": _clean_costs(self.costs)} if self.costs is not None else {}),
            **({"nfev_history": self.nfev_history} if self.nfev_history is not None else {}),
            **(
                {"polish": self.polish, "rollout_equivalents": self.rollout_equivalents}
                if self.polish is not None
                else {}
            ),
        }


def plot_path(out: str | Path) -> Path:
    """The convergence plot beside the result file ``out``: ``<stem>.png`` in its folder (a
    path armsmc derives: :func:`armsmc.io.derived_output`, never a symbolic link)."""
    out = Path(out)
    return derived_output(out.parent, f"{out.stem}.png", what="the convergence plot")


def write_result(result: TuneResult, path: str | Path, plot: bool = True) -> list[Path]:
    """Write ``result.json`` (atomically) and, with ``plot``, ``<stem>.png`` beside it.

    Raises
    ------
    OutputError
        The plot would be the result file itself (``--out r.png``), or its path is a
        symbolic link or not a regular file; checked before anything is written.
    """
    path = Path(path)
    png = None
    if plot:
        png = plot_path(path)
        distinct_outputs({"the result file": path, "the convergence plot beside it": png})
    written = [atomic_write_json(path, result.to_dict())]
    if png is not None:
        from ..reports.tune import plot_convergence

        written.append(plot_convergence(result, png, follow_links=False))
    return written


def default_checkpoint(out: str | Path) -> Path:
    """``<out stem>.checkpoint.json`` beside ``out``."""
    out = Path(out)
    return out.with_name(f"{out.stem}.checkpoint.json")


# --------------------------------------------------------------------------- checkpoints


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read and check a checkpoint written by :func:`tune`."""
    import json

    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise TuneError(f"no checkpoint at {path}") from None
    except OSError as exc:
        raise TuneError(f"cannot read checkpoint {path}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise TuneError(f"checkpoint {path} is not JSON ({exc.msg})") from None
    except UnicodeDecodeError as exc:
        raise TuneError(
            f"checkpoint {path} is not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at "
            f"offset {exc.start})"
        ) from None
    except RecursionError:
        raise TuneError(f"checkpoint {path} is too deeply nested to be a checkpoint") from None
    if not isinstance(data, dict) or data.get("format") != CHECKPOINT_FORMAT:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise TuneError(
            f"{path} is not a checkpoint of 'armsmc tune' (format {CHECKPOINT_FORMAT!r}); "
            f"got {got!r}"
        )
    for key in ("settings", "scenario_digest", "scenario", "solver"):
        if key not in data:
            raise TuneError(f"checkpoint {path} has no {key!r} entry")
    return data


def _flat(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _differences(saved: Mapping[str, Any], given: Mapping[str, Any]) -> list[str]:
    a, b = _flat(saved), _flat(given)
    return [
        f"{k} {a.get(k, '(none)')!r} (checkpoint) vs {b.get(k, '(none)')!r} (now)"
        for k in sorted(set(a) | set(b))
        if a.get(k) != b.get(k)
    ]


def _check_resume(path: Path, ckpt: Mapping[str, Any], settings: TuneSettings, scn: Scenario):
    """The resolved settings of this run, refusing anything that contradicts ``ckpt``."""
    saved = dict(ckpt["settings"])
    if settings.seed is None:  # not given: the checkpoint's
        seed = saved.get("seed")
        settings = replace(settings, seed=seed if isinstance(seed, int) else None)
    given = settings.resolve(scn).as_dict()
    diffs = _differences(saved, given)
    if scn.digest() != ckpt["scenario_digest"]:
        skip = {"gains", "controller"}
        a = {k: v for k, v in dict(ckpt["scenario"]).items() if k not in skip}
        b = {k: v for k, v in scn.to_dict().items() if k not in skip}
        diffs += [f"scenario.{d}" for d in _differences(a, b)] or ["scenario digest"]
    if diffs:
        raise TuneError(
            f"--resume: checkpoint {path} is of another run; give the same settings and "
            f"scenario options as the interrupted run ({'; '.join(diffs)})"
        )
    return TuneSettings(
        method=saved["method"],
        wolves=saved["wolves"],
        iterations=saved["iterations"],
        seed=saved["seed"],
        emphasis=tuple(saved["emphasis"]),
        bounds={k: tuple(v) for k, v in saved["bounds"].items()},
        polish=bool(saved.get("polish", False)),
        budget=saved.get("budget"),
        controller=saved.get("controller", TUNED_CONTROLLER),
        **(saved.get("costs") or {}),
    )


def _checkpoint_dict(
    settings: TuneSettings, scn: Scenario, state: dict[str, Any], initial_J: float,
    elapsed: float, sessions: int,
) -> dict[str, Any]:  # fmt: skip
    from ..text import finite_or_none

    return {
        "format": CHECKPOINT_FORMAT,
        "armsmc_version": __version__,
        "controller": settings.controller,
        "settings": settings.as_dict(),
        "scenario_digest": scn.digest(),
        "scenario": scn.to_dict(),
        "initial_J": finite_or_none(initial_J),
        "elapsed": elapsed,
        "sessions": sessions,
        "solver": state,
    }


# --------------------------------------------------------------------------- progress


class _Progress:
    """tqdm bar on stderr: iteration, best J, evaluations per second (or nothing)."""

    def __init__(self, enabled: bool, settings: TuneSettings, start: int):
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(
                total=settings.optimizer_iterations,
                initial=start,
                desc=settings.method.upper(),
                unit="it",
                file=sys.stderr,
                dynamic_ncols=True,
                leave=True,
            )

    def update(self, nit: int, best: float, rate: float) -> None:
        if self.bar is not None:
            self.bar.n = nit
            self.bar.set_postfix_str(f"best J={best:.6g}, {rate:.0f} eval/s", refresh=False)
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# --------------------------------------------------------------------------- tuning


def tune(
    scn: Scenario,
    settings: TuneSettings | None = None,
    *,
    executor: str | Executor = "threads",
    workers: int | None = None,
    backend: str = "auto",
    checkpoint: str | Path | None = None,
    resume: bool = False,
    progress: bool | None = False,
    callback: Callable[[Any], Any] | None = None,
) -> TuneResult:
    """Tune the NSMC gains under ``scn`` with GWO or EGWO over the compiled rollout.

    Parameters
    ----------
    scn : Scenario
        The experiment; its ``bounds`` are the default tuning bounds.
    settings : TuneSettings, optional
        Method, wolves, iterations, seed, emphasis, bounds (default: EGWO, 20 × 100).
    executor : str or Executor, default "threads"
        A name of :data:`armsmc.sim.executors.EXECUTORS` (created here with ``workers`` and
        ``backend`` and closed at the end) or an executor object (left open).
    workers : int, optional
        Threads or processes of a named executor (default: all cores).
    backend : {"auto", "c", "vm"}
    checkpoint : path, optional
        Write the state atomically here after the initial population and after every
        iteration.
    resume : bool
        Continue the run saved in ``checkpoint``. The settings and the scenario must be those
        of the saved run (a ``seed`` of None takes the saved one).
    progress : bool or None
        Progress bar on stderr; None: only when stderr is a terminal.
    callback : callable, optional
        ``callback(intermediate OptimizeResult)`` after every iteration; a true value stops.

    Returns
    -------
    TuneResult

    Raises
    ------
    TuneError
        ``resume`` without a usable checkpoint, or one of another run.
    KeyboardInterrupt
        Propagated; the checkpoint on disk then holds the last completed iteration.

    Examples
    --------
    >>> from armsmc.params import PAPER
    >>> r = tune(PAPER.replace(horizon=0.2), TuneSettings(wolves=5, iterations=3, seed=1),
    ...          executor="serial")
    >>> r.nfev, r.nit, r.history.shape
    (20, 3, (3,))
    """
    t_start = time.perf_counter()
    settings = settings or TuneSettings()
    if not isinstance(settings, TuneSettings):
        raise ParameterError(f"settings must be a TuneSettings; got {type(settings).__name__}")
    settings.check_memory(scn)  # before any population is drawn
    if settings.method in PEER_METHODS:
        if resume:
            raise TuneError(f"--resume: {settings.method} runs keep no checkpoint (rerun it)")
        return _tune_peer(scn, settings.resolve(scn), executor, workers, backend, t_start)
    ckpt_path = None if checkpoint is None else Path(checkpoint)
    settings, saved = _session_settings(scn, settings, resume, ckpt_path)

    own = isinstance(executor, str)
    ex = make_executor(executor, workers, backend=backend) if own else executor
    if not isinstance(ex, Executor):
        raise ParameterError(
            f"executor must be one of {', '.join(EXECUTORS)} or an Executor; got {executor!r}"
        )
    if progress is None:
        progress = sys.stderr.isatty()
    fun = _objective(scn, ex, settings)
    bar = None
    try:
        solver, initial_J, before, sessions = _solver_for(fun, settings, saved, ckpt_path)

        def elapsed() -> float:
            return before + (time.perf_counter() - t_start)

        def save(state: dict[str, Any]) -> None:
            if ckpt_path is not None:
                d = _checkpoint_dict(settings, scn, state, initial_J, elapsed(), sessions)
                atomic_write_json(ckpt_path, d)

        if saved is None:
            save(solver.get_state())
        bar = _Progress(bool(progress), settings, solver.nit)
        # Rate of the iterations proper (start-up, compiling and the initial population not
        # counted), checkpoints included.
        t_loop, nfev_loop = time.perf_counter(), fun.nfev

        def rate() -> float:
            n = fun.nfev - nfev_loop
            return n / (time.perf_counter() - t_loop) if n else math.nan

        def on_iteration(intermediate: Any) -> bool:
            bar.update(intermediate.nit, intermediate.fun, rate())
            return bool(callback(intermediate)) if callback is not None else False

        res = solver.solve(callback=on_iteration, checkpoint=save)
        x_best, J_best, pol = _polished(scn, settings, res, backend)
        wall = elapsed()
        return TuneResult(
            costs=cost_terms(scn, x_best, settings, backend=backend),
            gains=_gains_of(scn, settings, x_best),
            J=J_best,
            polish=pol,
            initial_J=float(initial_J),
            history=np.asarray(res.history, dtype=float),
            nfev=int(res.nfev),
            nit=int(res.nit),
            success=bool(res.success),
            message=str(res.message),
            settings=settings,
            scenario=scn,
            wall_time=wall,
            sessions=sessions,
            executor=ex.describe(),
            evaluations_per_second=rate(),
        )
    finally:
        if bar is not None:
            bar.close()
        if own:
            ex.close()


def _session_settings(
    scn: Scenario, settings: TuneSettings, resume: bool, ckpt_path: Path | None
) -> tuple[TuneSettings, dict[str, Any] | None]:
    """The resolved settings of this session and the checkpoint it resumes (None: a new run)."""
    if resume and ckpt_path is None:
        raise TuneError("resume needs a checkpoint file")
    if not resume:
        return settings.resolve(scn), None
    try:
        saved = read_checkpoint(ckpt_path)
    except TuneError as exc:
        raise TuneError(f"--resume: {exc}") from None
    return _check_resume(ckpt_path, saved, settings, scn), saved


def _solver_for(fun, settings: TuneSettings, saved: dict | None, ckpt_path: Path | None):
    """The solver of this session: restored from the checkpoint ``saved`` (checked against
    ``settings``) or a new one; with the initial J, the seconds of earlier sessions and the
    number of this session."""
    if saved is not None:
        try:
            solver = GreyWolfSolver.from_state(fun, saved["solver"], batch=True)
        except ParameterError as exc:
            raise TuneError(f"checkpoint {ckpt_path}: {exc}") from None
        same = (
            solver.method == settings.method
            and solver.n_agents == settings.wolves
            and solver.max_iter == settings.optimizer_iterations
            and tuple(solver.emphasis) == tuple(settings.emphasis)
            and solver.bounds.tolist() == [list(b) for b in settings.bounds_array]
        )
        if not same:
            raise TuneError(
                f"checkpoint {ckpt_path} is inconsistent: its solver state does not match "
                "its settings"
            )
        initial_J = _none_to_inf(saved.get("initial_J"))
        before = float(saved.get("elapsed", 0.0))
        sessions = int(saved.get("sessions", 1)) + 1
    else:
        solver = GreyWolfSolver(
            fun,
            settings.bounds_array,
            method=settings.method,
            n_agents=settings.wolves,
            max_iter=settings.optimizer_iterations,
            seed=settings.seed,
            emphasis=settings.emphasis,
            batch=True,
        )
        initial_J = solver.fun_value
        before, sessions = 0.0, 1
    return solver, initial_J, before, sessions


def _polished(scn: Scenario, settings: TuneSettings, res, backend: str):
    """The optimizer's best ``(x, J)``, or the gradient polish's from it when lower, and the
    record of the polish (None without one)."""
    x_best, J_best, pol = res.x, float(res.fun), None
    if settings.polish and math.isfinite(J_best):
        # Deterministic from the optimizer's result: a run killed here resumes (the
        # checkpoint holds the finished optimizer) and polishes to the same point.
        pol = polish(
            _fun_grad(scn, backend), res.x, settings.bounds_array,
            budget=settings.polish_budget,
        )  # fmt: skip
        if pol.fun < J_best:
            x_best, J_best = pol.x, float(pol.fun)
    if pol is None:
        return x_best, J_best, None
    record = {
        "J_before": float(res.fun),
        "J_after": min(float(res.fun), float(pol.fun)),
        "gradient_evaluations": int(pol.nfev),
        "cost": float(pol.cost),
        "grad_cost": GRAD_COST,
        "history": [float(v) for v in pol.history],
        "message": pol.message,
    }
    return x_best, J_best, record


def _tune_peer(
    scn: Scenario, settings: TuneSettings, executor, workers, backend, t_start: float
) -> TuneResult:
    """One run of a peer optimizer (:mod:`armsmc.tuning.peers`) in the same batched objective and
    budget (``settings.total_budget`` rollouts, ``wolves`` per batch)."""
    from .peers import minimize_peer

    own = isinstance(executor, str)
    ex = make_executor(executor, workers, backend=backend) if own else executor
    try:
        fun = _objective(scn, ex, settings)
        t_loop = time.perf_counter()
        res = minimize_peer(fun, settings.bounds_array, settings.method,
                            budget=settings.total_budget, seed=settings.seed,
                            popsize=settings.wolves)  # fmt: skip
        loop = time.perf_counter() - t_loop
        hist = np.asarray(res.history, dtype=float)
        return TuneResult(
            costs=cost_terms(scn, res.x, settings, backend=backend),
            gains=_gains_of(scn, settings, res.x),
            J=float(res.fun),
            initial_J=float(hist[0]) if hist.size else math.inf,
            history=hist[1:],
            nfev=int(res.nfev),
            nit=int(res.nit),
            success=bool(res.success),
            message=str(res.message),
            settings=settings,
            scenario=scn,
            wall_time=time.perf_counter() - t_start,
            executor=ex.describe(),
            evaluations_per_second=res.nfev / loop if loop > 0 else math.nan,
            nfev_history=[int(v) for v in res.nfev_history],
        )
    finally:
        if own:
            ex.close()
