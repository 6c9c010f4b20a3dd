"""Limits of a request, checked before anything is allocated.

Every size a user can ask for — joints, integration steps, a population (``--wolves``), a
campaign's runs and seeds, a region check's samples and boxes — is turned into an estimate
of the memory it needs by one function here, and :func:`check_memory` refuses the request
(one line, :class:`LimitError`, exit 2) when the estimate exceeds the memory available,
quoting both. The estimates are deliberately simple (bytes per step, per wolf, per run, per
sample, per box, measured on the paper's arm and planar-6 and rounded up); they are there to
stop requests that are orders of magnitude too large before they allocate, not to
budget memory to the last megabyte.

The memory available is ``MemAvailable`` of ``/proc/meminfo`` (else
``os.sysconf("SC_AVPHYS_PAGES")`` pages), or the limit set with ``armsmc --memory-limit GB``
or the environment variable ``ARMSMC_MEMORY_LIMIT`` (in GB, 10⁹ bytes; what a command sets
is inherited by the processes it starts).

Fixed limits, whatever the memory:

- :data:`MAX_JOINTS` joints: the expanded SX graph of one RK4 step grows as about n³ and
  the C compiler's time and memory with it (measured on a URDF chain, building and
  compiling the first library: 20 joints 44 s and 0.53 GB, 30 joints 92 s and 0.72 GB,
  40 joints 36 s before compiling and then several minutes; 200 joints did not finish in
  600 s at 21 GB);
- :data:`MAX_STEPS` integration steps per rollout;
- the physical ranges of arm parameters (:func:`check_physical`): masses up to
  :data:`MAX_MASS`, lengths up to :data:`MAX_LENGTH`, inertias up to :data:`MAX_INERTIA`,
  gravity up to :data:`MAX_GRAVITY` — beyond them the model's numbers overflow or lose
  all precision before any physics is left.
"""

from __future__ import annotations

import math
import os

from .errors import ParameterError

#: Most joints an arm may have (see the module docstring for the measurements).
MAX_JOINTS = 32
#: Most integration steps one rollout may take.
MAX_STEPS = 2_000_000
#: Physical ranges of arm parameters: mass [kg], length [m], inertia [kg m²], gravity [m/s²].
MAX_MASS, MAX_LENGTH, MAX_INERTIA, MAX_GRAVITY = 1e6, 1e4, 1e8, 1e4

#: The environment variable that sets the memory limit, in GB (10⁹ bytes).
MEMORY_ENV = "ARMSMC_MEMORY_LIMIT"
GB = 1e9


class LimitError(ParameterError):
    """A request exceeds a limit (memory, joints, steps): one line with the estimate."""


# --------------------------------------------------------------------------- memory


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation: ``MemAvailable`` of /proc/meminfo,
    else the free physical pages of ``os.sysconf``; ``None`` when neither is known."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):
        return None


def parse_gb(text: object, what: str = f"{MEMORY_ENV}") -> float:
    """A memory limit in GB: a finite number > 0.

    >>> parse_gb("1.5")
    1.5
    """
    try:
        gb = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        gb = math.nan
    if not (math.isfinite(gb) and gb > 0):
        from .errors import shorten

        raise LimitError(f"{what} must be a number of GB > 0 (e.g. 64); got {shorten(text)}")
    return gb


def set_memory_limit(gb: float) -> None:
    """Set the memory limit of this process and of the processes it starts (``--memory-limit``)."""
    os.environ[MEMORY_ENV] = repr(parse_gb(gb, "--memory-limit"))


def memory_limit() -> tuple[float | None, str]:
    """``(bytes, where it comes from)``: :data:`MEMORY_ENV` when set, else
    :func:`available_memory` (``None``: unknown, nothing is refused)."""
    env = os.environ.get(MEMORY_ENV)
    if env:
        return parse_gb(env) * GB, f"the limit set ({env} GB, --memory-limit/{MEMORY_ENV})"
    avail = available_memory()
    return (None, "") if avail is None else (float(avail), "the memory available")


def fmt_bytes(n: float) -> str:
    """``52.2 GB``, ``340 MB``, ``12 kB``: a size for messages (powers of 10)."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} bytes"


def check_memory(what: str, nbytes: float, *, reduce: str) -> float:
    """Refuse ``what`` when its estimate ``nbytes`` exceeds :func:`memory_limit`.

    Parameters
    ----------
    what : str
        The request, as the user wrote it (``--wolves 1000000000``).
    nbytes : float
        Its estimated memory in bytes (one of the ``*_bytes`` estimates below).
    reduce : str
        What to make smaller (``a smaller --wolves``).

    Returns
    -------
    float
        ``nbytes``.

    Raises
    ------
    LimitError
        One line quoting the estimate and the limit, what to reduce and how to raise it.
    """
    limit, source = memory_limit()
    if limit is not None and not nbytes <= limit:
        raise LimitError(
            f"{what} needs about {fmt_bytes(nbytes)} of memory, more than {source} "
            f"({fmt_bytes(limit)}); use {reduce}, or raise the limit with "
            f"'armsmc --memory-limit GB' (or {MEMORY_ENV}=GB) if the machine has it"
        )
    return nbytes


def _count(x: float) -> float:
    return max(0.0, float(x))


def trajectory_bytes(n_steps: int, n_joints: int, *, csv: bool = False) -> float:
    """A recorded run of ``n_steps`` (``simulate``, ``audit``): the states, the signals
    at every sample and the disturbance, about ``8 (6 + 10 n)`` bytes per step; the CSV
    text adds about ``80 (1 + 6 n)`` (its lines as Python strings)."""
    per = 8 * (6 + 10 * n_joints) + (80 * (1 + 6 * n_joints) if csv else 0)
    return _count(n_steps + 1) * per


def rollout_input_bytes(n_steps: int, n_joints: int) -> float:
    """The inputs every rollout of a population shares: the times and the disturbance of
    every step, ``8 (1 + n)`` bytes per step, twice (drawn, then packed)."""
    return 2 * 8 * _count(n_steps) * (1 + n_joints)


def population_bytes(wolves: int, n_dim: int, n_joints: int, iterations: int = 1) -> float:
    """One tuning run of ``wolves`` candidates of ``n_dim`` gains: the optimizer's arrays
    (about 25 of ``n_dim`` doubles per wolf), the gain vectors and results of one batch and
    the history, about ``8 (25 n_dim + 3 n + 3) + 256`` bytes per wolf and 64 per
    iteration."""
    per_wolf = 8 * (25 * n_dim + 3 * n_joints + 3) + 256
    return _count(wolves) * per_wolf + 64 * _count(iterations)


def runs_bytes(runs: int, iterations: int = 100, mc_cases: int = 0) -> float:
    """The records of ``runs`` tuning runs of a campaign held at once (their settings,
    histories and robustness cases, read back for the statistics): about ``4 kB + 40 B``
    per iteration and per Monte Carlo case, per run, and 600 B per case drawn."""
    per_run = 4096 + 40 * _count(iterations) + 40 * _count(mc_cases)
    return _count(runs) * per_run + 600 * _count(mc_cases)


def region_bytes(
    nz: int,
    n_joints: int,
    *,
    samples: int,
    budget: int,
    batch: int,
    work: int = 4096,
    sampled: bool = False,
) -> float:
    """A region check over ``nz`` variables (measured on the paper's region, ``nz = 9``):
    the Sobol sample (rounded up to a power of 2) and the values of the falsification and
    of the analytic bound at every point, ``32 (nz + 12 n)`` bytes per point (``sampled``:
    3 kB more, the replay records of the sampled-data view); the boxes of the
    certification, each kept as a leaf, ``400 + 128 nz`` bytes per box of the budget; one
    batch of the interval evaluator, ``16 (work + 4 nz)`` bytes per box (``work``: the work
    vector of the interval program)."""
    points = 2.0 ** math.ceil(math.log2(max(2, samples)))
    per_point = 32 * (nz + 12 * n_joints) + (3072 if sampled else 0)
    boxes = _count(budget) * (400 + 128 * nz)
    evaluator = min(_count(batch), _count(budget)) * 16 * (_count(work) + 4 * nz)
    return points * per_point + boxes + evaluator


# --------------------------------------------------------------------------- fixed limits


def check_joints(n: int, what: str) -> int:
    """Refuse an arm of more than :data:`MAX_JOINTS` joints (before any graph is built).

    Raises
    ------
    LimitError
        One line naming the arm, its joint count and the limit.
    """
    if n > MAX_JOINTS:
        raise LimitError(
            f"{what} has {n} joints; armsmc supports at most {MAX_JOINTS} (the symbolic "
            "step and its compiled code grow as about n³: 30 joints take 1.5 min and 0.7 GB "
            "to build; docs/assumptions.md)"
        )
    return n


def check_physical(kind: str, where: str, value: float) -> float:
    """Refuse a parameter outside its physical range (``kind``: ``mass``, ``length``,
    ``inertia``, ``gravity``; :data:`MAX_MASS` …): beyond it the model's numbers overflow
    or lose their precision.

    Raises
    ------
    ParameterError
        One line naming ``where``, the range and the value.
    """
    top, unit = {
        "mass": (MAX_MASS, "kg"),
        "length": (MAX_LENGTH, "m"),
        "inertia": (MAX_INERTIA, "kg m²"),
        "gravity": (MAX_GRAVITY, "m/s²"),
    }[kind]
    if not abs(value) <= top:
        raise ParameterError(
            f"{where} = {value:g} is outside the physical range armsmc accepts for a {kind} "
            f"(|{kind}| <= {top:g} {unit}; beyond it the model's numbers overflow)"
        )
    return value


__all__ = [
    "GB", "MAX_GRAVITY", "MAX_INERTIA", "MAX_JOINTS", "MAX_LENGTH", "MAX_MASS", "MAX_STEPS",
    "MEMORY_ENV", "LimitError", "available_memory", "check_joints", "check_memory",
    "check_physical", "fmt_bytes", "memory_limit", "population_bytes", "region_bytes",
    "rollout_input_bytes", "runs_bytes", "set_memory_limit", "trajectory_bytes",
]  # fmt: skip
