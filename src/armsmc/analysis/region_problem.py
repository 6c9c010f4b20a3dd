"""The region of a region check and the problem built on it (:mod:`armsmc.analysis.region`).

- :class:`Region`, :class:`Settings`, :func:`region_from_dict`, :func:`load_region`: the
  TOML region (boxes of ``e``, ``ė``, the reference or its time window, the plant parameters,
  the disturbance bound) and the search settings, validated;
- :class:`Problem` and :func:`build_problem`: the exact ``(s, ṡ)`` of the sliding law as one
  CasADi function of the region's scaled variables, in the *error form*
  (:func:`error_form_sdot`, the plant mismatch as SymPy-simplified differences) and, with
  ``lift=True``, the lifted superset; :func:`sliding_sdot` is the plain form the tests
  compare it with.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field, fields
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from ..control import laws
from ..control.scenario import GAIN_NAMES, Scenario
from ..errors import ParameterError, closest, shorten
from ..params import ArmParams
from .interval import IntervalFunction

#: Operations after which the graph is not Lipschitz in its inputs (no mean-value form).
_DISCONTINUOUS = {
    "sign",
    "floor",
    "ceil",
    "lt",
    "le",
    "eq",
    "ne",
    "not",
    "and",
    "or",
    "if_else_zero",
}

# =========================================================================== the region


def _pair(where: str, v) -> tuple[float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise ParameterError(f"region.{where} must be a pair [lo, hi]; got {shorten(v)}")
    lo, hi = (float(_num(x, where)) for x in v)
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise ParameterError(f"region.{where} needs finite lo <= hi; got [{lo}, {hi}]")
    return lo, hi


def _num(x, where: str) -> float:
    """A number of a region file: a TOML number, or ``"pi"``, ``"-pi"``, ``"k*pi"`` with
    ``k`` a decimal number."""
    if isinstance(x, bool):
        raise ParameterError(f"region.{where}: expected a number; got {x!r}")
    if isinstance(x, (int, float)):
        return float(x)
    if isinstance(x, str) and len(x) <= 64:
        t = x.strip().replace(" ", "")
        sign = -1.0 if t.startswith("-") else 1.0
        if t[:1] in ("+", "-"):
            t = t[1:]
        if t == "pi":
            return sign * math.pi
        if t.endswith("*pi") and _DECIMAL.fullmatch(t[:-3]):
            return sign * float(t[:-3]) * math.pi
    raise ParameterError(
        f"region.{where}: expected a number (or 'pi', 'k*pi' with k a number); got {shorten(x)}"
    )


#: ``k`` of ``"k*pi"``: a plain decimal number (no sign, no name, no expression).
_DECIMAL = re.compile(r"(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _boxes(where: str, v, n: int) -> tuple[tuple[float, float], ...]:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise ParameterError(
            f"region.{where} needs {n} pairs [lo, hi] (one per joint); got {shorten(v)}"
        )
    return tuple(_pair(f"{where}[{i}]", x) for i, x in enumerate(v))


@dataclass(frozen=True)
class Region:
    """The region a condition is checked over.

    Attributes
    ----------
    e, de : tuple of (lo, hi)
        Per joint, tracking error ``e = q − q_d`` [rad] and its rate [rad/s].
    t : (lo, hi) or None
        Time window of the scenario's reference; ``None`` when the reference is given by
        the boxes ``qd, dqd, ddqd`` instead.
    qd, dqd, ddqd : tuple of (lo, hi) or None
        Boxes of the reference and its derivatives (with ``t = None``).
    plant : dict
        Plant parameter name → (lo, hi) (absolute; ``±p %`` is resolved against the nominal
        arm by :func:`region_from_dict`). Names not given equal the nominal.
    D : float
        Disturbance bound ``|d_i| ≤ D`` on the acceleration (``q̈ = … + d``), >= 0.
    eta, eps : float
        η of the condition and the band ``|s_i| ≥ ε`` outside which it is checked.
    """

    e: tuple
    de: tuple
    t: tuple | None = (0.0, 10.0)
    qd: tuple | None = None
    dqd: tuple | None = None
    ddqd: tuple | None = None
    plant: dict = field(default_factory=dict)
    D: float = 0.0
    eta: float = 0.1
    eps: float = 1e-3

    def __post_init__(self) -> None:
        n = len(self.e)
        if len(self.de) != n:
            raise ParameterError("region.e and region.de need one pair per joint each")
        refs = (self.qd, self.dqd, self.ddqd)
        if self.t is None and any(r is None for r in refs):
            raise ParameterError("region: give either t = [t0, t1] or all of qd, dqd, ddqd")
        if self.t is not None and any(r is not None for r in refs):
            raise ParameterError("region: give either t or the boxes qd, dqd, ddqd, not both")
        for r in refs:
            if r is not None and len(r) != n:
                raise ParameterError("region.qd, dqd, ddqd need one pair per joint")
        for k in self.plant:
            if k not in ArmParams().names():
                raise ParameterError(
                    f"region.plant: {k!r} is not a parameter; allowed: "
                    f"{', '.join(ArmParams().names())}"
                )
        if not (math.isfinite(self.D) and self.D >= 0):
            raise ParameterError(f"region.D must be a finite number >= 0; got {self.D!r}")
        if not (math.isfinite(self.eta) and self.eta >= 0):
            raise ParameterError(f"region.eta must be >= 0; got {self.eta!r}")
        if not (math.isfinite(self.eps) and self.eps > 0):
            raise ParameterError(f"region.eps must be > 0; got {self.eps!r}")

    @property
    def n(self) -> int:
        return len(self.e)

    def to_dict(self) -> dict:
        out = {"e": [list(b) for b in self.e], "de": [list(b) for b in self.de]}
        if self.t is not None:
            out["t"] = list(self.t)
        else:
            out.update(
                qd=[list(b) for b in self.qd],
                dqd=[list(b) for b in self.dqd],
                ddqd=[list(b) for b in self.ddqd],
            )
        out["plant"] = {k: list(v) for k, v in self.plant.items()}
        out.update(D=self.D, eta=self.eta, eps=self.eps)
        return out


@dataclass(frozen=True)
class Settings:
    """Search and proof effort (``[region.search]``)."""

    samples: int = 4096
    starts: int = 8
    seed: int = 0
    budget: int = 20000
    batch: int = 1024
    ks_rtol: float = 0.02
    max_counterexamples: int = 10

    def __post_init__(self) -> None:
        for k in ("samples", "starts", "budget", "batch", "max_counterexamples"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ParameterError(f"region.search.{k} must be an integer >= 1; got {shorten(v)}")
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
            raise ParameterError(
                f"region.search.seed must be an integer in 0 … 2^63 - 1; got {shorten(seed)}"
            )
        r = self.ks_rtol
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not 0 < r < 1:
            raise ParameterError(f"region.search.ks_rtol must lie in (0, 1); got {shorten(r)}")


def region_from_dict(data: dict, arm: ArmParams, n: int = 2) -> tuple[Region, Settings]:
    """``(Region, Settings)`` from the ``[region]`` table of a TOML file.

    ``plant`` entries are a number (fixed), ``[lo, hi]`` (absolute) or ``"±p%"``/``"p%"``
    (relative to the nominal ``arm``).
    """
    if not isinstance(data, dict):
        raise ParameterError("region: expected a table [region]")
    allowed = {"e", "de", "t", "qd", "dqd", "ddqd", "plant", "D", "eta", "eps", "search"}
    for k in data:
        if k not in allowed:
            raise ParameterError(
                f"region: unknown key {k!r}; allowed: {', '.join(sorted(allowed))}"
            )
    kw: dict = {}
    for k in ("e", "de"):
        if k not in data:
            raise ParameterError(f"region.{k} is missing (one [lo, hi] per joint)")
        kw[k] = _boxes(k, data[k], n)
    kw["t"] = _pair("t", data["t"]) if "t" in data else None
    for k in ("qd", "dqd", "ddqd"):
        if k in data:
            kw[k] = _boxes(k, data[k], n)
    if kw["t"] is None and not any(k in data for k in ("qd", "dqd", "ddqd")):
        kw["t"] = (0.0, 10.0)
    nominal = arm.as_dict()
    plant = {}
    table = data.get("plant", {})
    if not isinstance(table, dict):
        raise ParameterError(
            f"region.plant must be a table of parameter = value, [lo, hi] or '±p%'; got "
            f"{shorten(table)}"
        )
    for k, v in table.items():
        if k not in nominal:
            raise ParameterError(
                f"region.plant: {k!r} is not a parameter; allowed: {', '.join(nominal)}"
            )
        if isinstance(v, str) and v.strip().endswith("%"):
            try:
                p = float(v.strip().rstrip("%").lstrip("±+").strip()) / 100.0
            except ValueError:
                raise ParameterError(f"region.plant.{k}: expected '±p%'; got {v!r}") from None
            if not (0 <= p < 1):
                raise ParameterError(f"region.plant.{k}: p must lie in [0, 100) %; got {v!r}")
            plant[k] = (nominal[k] * (1 - p), nominal[k] * (1 + p))
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            plant[k] = (float(v), float(v))
        else:
            plant[k] = _pair(f"plant.{k}", v)
        if plant[k][0] <= 0 and k != "g":
            raise ParameterError(f"region.plant.{k} must stay > 0; got {plant[k]}")
        for end in plant[k]:  # each end a plant the arm can have (finite, in range)
            try:
                arm.replace(**{k: end})
            except ParameterError as exc:
                raise ParameterError(f"region.plant.{k}: {exc}") from None
    kw["plant"] = plant
    for k in ("D", "eta", "eps"):
        if k in data:
            kw[k] = _num(data[k], k)
    search = data.get("search", {})
    if not isinstance(search, dict):
        raise ParameterError(f"region.search must be a table; got {shorten(search)}")
    allowed = tuple(f.name for f in fields(Settings))
    for k in search:
        if k not in allowed:
            raise ParameterError(
                f"region.search: unknown key {shorten(k)}{closest(k, allowed)}; allowed: "
                f"{', '.join(allowed)}"
            )
    return Region(**kw), Settings(**search)


def check_supported(arm: ArmParams) -> None:
    """Refuse an arm the region check does not support yet (it runs on the paper's arm:
    the error form of ṡ is derived from the paper's model).

    Raises
    ------
    ParameterError
        One line naming the arm.
    """
    if arm.model != "paper":
        raise ParameterError(
            f"the region check is not supported yet for arm {shorten(arm.model)}; region "
            "checks run on the paper's arm (--arm paper, the default)"
        )


def load_region(path: str | Path, arm: ArmParams | None = None) -> tuple[Region, Settings]:
    """Read the ``[region]`` table of a TOML file (every field checked: one line naming
    the field, :class:`~armsmc.errors.ParameterError`)."""
    path = Path(path)
    arm = arm or ArmParams()
    check_supported(arm)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ParameterError(f"--region: cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ParameterError(
            f"--region: {path} is not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at "
            f"offset {exc.start}); give a TOML file with a [region] table"
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"--region: {path} is not valid TOML ({exc})") from None
    except RecursionError:
        raise ParameterError(f"--region: {path} is nested too deeply to be a region file") from None
    if "region" not in data:
        raise ParameterError(f"--region: {path} has no [region] table")
    return region_from_dict(data["region"], arm)


# =========================================================================== the problem


@dataclass
class Problem:
    """ṡ over the region's variables: ``F(z, w, p) → (s, ṡ)``.

    ``z`` stacks the region's varying coordinates (names in :attr:`names`, bounds
    :attr:`lo`, :attr:`hi`), ``w`` the switching values per joint and ``p`` the gain vector.
    ``switching`` is ``sign`` (``w`` set by the branch) or ``sat``/``tanh`` (``w = W(s)``,
    continuous). ``decode(z)`` gives the replay record of a point.
    """

    F: ca.Function
    names: list[str]
    lo: np.ndarray
    hi: np.ndarray
    switching: str = "sign"
    phi: float = 0.05
    decode: object = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.n = self.F.size1_out(0)
        self.nz = self.F.size1_in(0)
        z, w, p = (ca.SX.sym(k, self.F.size1_in(i)) for i, k in enumerate(("z", "w", "p")))
        s, sdot = self.F(z, w, p)
        self.Fs = ca.Function("s", [z, p], [ca.substitute(s, w, ca.DM.zeros(self.n))])
        self.I = IntervalFunction(self.F)
        self.Is = IntervalFunction(self.Fs)
        self.smooth = not (self.I.ops() & _DISCONTINUOUS)
        if self.smooth:
            J = ca.densify(ca.jacobian(sdot, z))
            self.IJ = IntervalFunction(ca.Function("J", [z, w, p], [J]))
        self._z, self._w, self._p, self._s, self._sdot = z, w, p, s, sdot

    def w_of(self, s):
        """Switching value(s) of ``s`` (numbers)."""
        if self.switching == "sign":
            return np.sign(s)
        if self.switching == "sat":
            return np.clip(s / self.phi, -1.0, 1.0)
        return np.tanh(s / self.phi)

    def w_box(self, slo, shi):
        """Interval of ``w`` over an interval of ``s`` (monotone)."""
        if self.switching == "tanh":
            return np.nextafter(np.tanh(slo / self.phi), -2), np.nextafter(
                np.tanh(shi / self.phi), 2
            )
        return self.w_of(slo), self.w_of(shi)

    def eval(self, Z, p):
        """Exact (floating-point) ``s, ṡ`` at points ``Z`` (nz × N) with ``w = w(s)``."""
        Z = np.atleast_2d(np.asarray(Z, float).T).T
        s = np.array(self.Fs.map(Z.shape[1])(Z, p), float)
        w = self.w_of(s)
        _, sdot = self.F.map(Z.shape[1])(Z, w, p)
        return s, np.array(sdot, float)


def _ref_from_t(spec: laws.LawSpec):
    ref = laws.reference(tuple(spec.reference))
    return ref.t, ref.qd, ref.dqd, ref.ddqd


def sliding_sdot(e, de, qd, dqd, ddqd, p, arm, plant, d, w, reaching: str):
    """``(s, ṡ)`` of the sliding law with switching value ``w`` (2-joint arm).

    The same closed loop as :func:`armsmc.control.laws.control` +
    :func:`armsmc.control.laws.plant_accel`
    (no torque limit), with ``q = q_d + e``, ``q̇ = q̇_d + ė`` and the switching term's
    ``w(s)`` replaced by the input ``w``; ``ṡ = K_e ė + K_v (q̈ − q̈_d) + φ'(e) ė``.
    """
    x = ca.vertcat(qd + e, dqd + de)
    Ke, Kv, Ks, _, _ = laws.unpack_gains(p)
    nom = laws.arm_sx(x, arm)
    dphi = laws.dphi_de(e, p)
    tau_eq = nom.Cq + nom.G + ca.mtimes(nom.B, ddqd - (Ke * de + dphi * de) / Kv)
    if reaching == "decoupled":
        tau_s = -ca.mtimes(nom.B, Ks * w / Kv)
    elif reaching == "torque":
        tau_s = -Ks * w
    else:  # "paper": eq. 22 as printed, +K_s sign(s)
        tau_s = Ks * w
    ddq = laws.plant_accel(x, tau_eq + tau_s, plant, d)
    s = laws.surface(e, de, p)
    sdot = Ke * de + Kv * (ddq - ddqd) + dphi * de
    return s, sdot


@lru_cache(maxsize=8)
def _model_differences(arm: ArmParams, varying: tuple[str, ...]):
    """SymPy: ``(ΔB, ΔCq̇, ΔG, adj B_p, det B_p)`` with ``Δ = nominal − plant`` written in
    the parameter offsets ``δ = plant − nominal`` (expanded and collected in ``δ``, so each
    offset appears once per trigonometric coefficient) and ``det B_p`` factored (for the
    2-joint arm ``L1² L2² M2 (M1 + M2 sin² q2)``, never 0). Interval arithmetic on these
    forms sees the cancellations (``B_p⁻¹ B = I`` when ``δ = 0``) that it cannot see in
    ``B_p⁻¹ (τ − C_p q̇ − G_p)``."""
    import sympy as sp

    from ..models import paper as mdl

    m = mdl.derive()
    P = [m.syms[k] for k in mdl.PARAM_NAMES]
    nominal = [sp.nsimplify(v, rational=True) for v in arm.as_vector()]
    dl = {k: sp.Symbol(f"delta_{k}", real=True) for k in varying}
    sub_p = {P[j]: nominal[j] + dl.get(k, 0) for j, k in enumerate(mdl.PARAM_NAMES)}
    sub_n = {P[j]: nominal[j] for j in range(len(P))}
    syms = list(dl.values())

    def diff(M):
        return (M.subs(sub_n) - M.subs(sub_p)).applyfunc(
            lambda x: sp.collect(sp.expand(x), syms) if syms else sp.expand(x)
        )

    Bp = m.B.subs(sub_p)
    det = sp.factor(sp.trigsimp(sp.expand(Bp.det())))
    adj = Bp.adjugate().applyfunc(sp.expand)
    # B_p⁻¹ B (the gain of the switching term), each entry one cancelled fraction: cos² is
    # written as 1 − sin² so that the nominal case cancels to the identity exactly
    cos2 = {sp.cos(x) ** 2: 1 - sp.sin(x) ** 2 for x in m.syms.values()}

    def ratio(x):
        return sp.factor(sp.cancel(sp.expand(sp.expand(x).subs(cos2)) / det.subs(cos2)))

    gain = (Bp.adjugate() * m.B.subs(sub_n)).applyfunc(ratio)
    return m, dl, diff(m.B), diff(m.Cqdot), diff(m.G), adj, det, gain


def error_form_sdot(
    e, de, qd, dqd, ddqd, p, arm: ArmParams, plant_sx: dict, d, w, reaching: str, q=None
):
    """``(s, ṡ)`` of the sliding law in *error form* (the same function as
    :func:`sliding_sdot`, rearranged exactly):

    with ``a₀ = q̈_d − (K_e + φ'(e)) ė / K_v`` and ``Δ· = nominal − plant``,

    - ``decoupled``: ``ṡ = −K_s K_v (B_p⁻¹ B) K_v⁻¹ w + K_v B_p⁻¹ (ΔB a₀ + ΔCq̇ + ΔG) + K_v d``
      with ``B_p⁻¹ B`` simplified entry by entry (the identity on the nominal plant; for
      mass changes only its upper right entry is 0);
    - ``torque``/``paper``: ``ṡ = K_v B_p⁻¹ (ΔB a₀ + ΔCq̇ + ΔG + τ_s) + K_v d`` with
      ``τ_s = −K_s w`` / ``+K_s w``.

    ``plant_sx`` maps each varying parameter name to its SX symbol (the others are
    nominal). ``q`` replaces ``q_d + e`` in the model terms (the *lifted* problem).
    """
    from ..models import paper as mdl
    from ..models.symcas import matrix_to_casadi, to_casadi

    varying = [k for k in mdl.PARAM_NAMES if k in plant_sx]
    m, dl, dB, dC, dG, adj, det, gain = _model_differences(arm, tuple(varying))
    nominal = arm.as_dict()
    x = ca.vertcat(qd + e if q is None else q, dqd + de)
    env = {m.syms[k]: x[j] for j, k in enumerate(mdl.STATE_NAMES)}
    env.update({dl[k]: plant_sx[k] - nominal[k] for k in varying})
    Ke, Kv, Ks, _, _ = laws.unpack_gains(p)
    dphi = laws.dphi_de(e, p)
    a0 = ddqd - (Ke + dphi) * de / Kv
    dBm, dCv, dGv = (matrix_to_casadi(M, env) for M in (dB, dC, dG))
    Minv = matrix_to_casadi(adj, env) / to_casadi(det, env)
    if reaching == "decoupled":
        # −K_s w + K_v B_p⁻¹ ΔB (−K_s w / K_v) = −K_s K_v (B_p⁻¹ B) K_v⁻¹ w
        Gm = matrix_to_casadi(gain, env)
        sdot = (
            -Ks * Kv * ca.mtimes(Gm, w / Kv)
            + Kv * ca.mtimes(Minv, ca.mtimes(dBm, a0) + dCv + dGv)
            + Kv * d
        )
    else:
        tau_s = -Ks * w if reaching == "torque" else Ks * w
        sdot = Kv * ca.mtimes(Minv, ca.mtimes(dBm, a0) + dCv + dGv + tau_s) + Kv * d
    return laws.surface(e, de, p), sdot


def _plant_variables(region: Region, arm: ArmParams, var) -> tuple:
    """The plant parameter vector over ``region`` (``var(name, box)`` makes a varying one a
    variable) and ``{name: SX}`` of those that differ from the nominal ``arm``."""
    nominal = arm.as_dict()
    plant_vals = []
    plant_sx = {}
    for k in ArmParams().names():
        box = region.plant.get(k, (nominal[k], nominal[k]))
        if box[0] < box[1] or box[0] != nominal[k]:
            plant_sx[k] = var(f"plant.{k}", box) if box[0] < box[1] else ca.SX(box[0])
            plant_vals.append(plant_sx[k])
        else:
            plant_vals.append(ca.SX(box[0]))
    return ca.vertcat(*plant_vals), plant_sx


@dataclass
class _Decoder:
    """The replay record of a region point ``z``: ``q, dq, t`` (``None`` with reference
    boxes), the reference values, the plant parameters and ``d``."""

    fref: ca.Function
    n: int
    t_index: int | None

    def __call__(self, zv) -> dict:
        n = self.n
        qd_, dqd_, ddqd_, x_, pl_, d_ = (np.array(v, float).ravel() for v in self.fref(zv))
        rec = {"q": x_[:n].tolist(), "dq": x_[n:].tolist()}
        rec["t"] = float(zv[self.t_index]) if self.t_index is not None else None
        rec["reference"] = {"qd": qd_.tolist(), "dqd": dqd_.tolist(), "ddqd": ddqd_.tolist()}
        rec["plant"] = dict(zip(ArmParams().names(), pl_.tolist(), strict=True))
        rec["d"] = d_.tolist()
        return rec


def build_problem(
    region: Region,
    scn: Scenario,
    spec: laws.LawSpec | None = None,
    *,
    form: str = "error",
    lift: bool = False,
) -> Problem:
    """The :class:`Problem` of the scenario's sliding law over ``region`` (2-joint arm).

    ``form="error"`` (default) uses :func:`error_form_sdot`, ``"direct"``
    :func:`sliding_sdot` (the closed loop as simulated; the same function, much looser
    intervals). ``lift=True`` makes the joint angles ``q`` variables of their own, in the box
    that encloses ``q_d + e`` over the region: a superset of the region (so a certificate of
    the lifted problem certifies the region, while its points need not be region points)
    on which the model terms no longer couple ``t`` and ``e``.
    """
    check_supported(scn.arm)
    spec = spec or laws.LawSpec.for_scenario(scn)
    if spec.law != "sliding":
        raise ParameterError(
            f"the region check needs a sliding-mode controller; got law {spec.law!r}"
        )
    n = region.n
    if n != 2:
        raise ParameterError(f"the region check supports the 2-joint arm; got {n} joints")
    names: list[str] = []
    lo: list[float] = []
    hi: list[float] = []
    syms: dict[str, ca.SX] = {}

    def var(name, box):
        names.append(name)
        lo.append(box[0])
        hi.append(box[1])
        syms[name] = ca.SX.sym(name)
        return syms[name]

    e = ca.vertcat(*(var(f"e{i + 1}", b) for i, b in enumerate(region.e)))
    de = ca.vertcat(*(var(f"de{i + 1}", b) for i, b in enumerate(region.de)))
    if region.t is not None:
        tsym, qd_t, dqd_t, ddqd_t = _ref_from_t(spec)
        t = var("t", region.t)
        qd, dqd, ddqd = (ca.substitute(v, tsym, t) for v in (qd_t, dqd_t, ddqd_t))
    else:
        qd = ca.vertcat(*(var(f"qd{i + 1}", b) for i, b in enumerate(region.qd)))
        dqd = ca.vertcat(*(var(f"dqd{i + 1}", b) for i, b in enumerate(region.dqd)))
        ddqd = ca.vertcat(*(var(f"ddqd{i + 1}", b) for i, b in enumerate(region.ddqd)))
    q = None
    if lift:
        if form != "error":
            raise ParameterError("lift needs form='error'")
        zp = ca.vertcat(*(syms[k] for k in names))
        qbox = IntervalFunction(ca.Function("qbox", [zp], [qd + e]))
        ((qlo, qhi),) = qbox([(np.array(lo), np.array(hi))])
        q = ca.vertcat(*(var(f"q{i + 1}", (qlo[i], qhi[i])) for i in range(n)))
    plant, plant_sx = _plant_variables(region, scn.arm, var)
    if region.D > 0:
        d = ca.vertcat(*(var(f"d{i + 1}", (-region.D, region.D)) for i in range(n)))
    else:
        d = ca.SX.zeros(n)
    arm = ca.DM(scn.arm.as_vector())
    w = ca.SX.sym("w", n)
    p = ca.SX.sym("p", len(GAIN_NAMES))
    if form == "error":
        s, sdot = error_form_sdot(
            e, de, qd, dqd, ddqd, p, scn.arm, plant_sx, d, w, spec.reaching, q=q
        )
    elif form == "direct":
        s, sdot = sliding_sdot(e, de, qd, dqd, ddqd, p, arm, plant, d, w, spec.reaching)
    else:
        raise ParameterError(f"form must be 'error' or 'direct'; got {form!r}")
    z = ca.vertcat(*(syms[k] for k in names))
    F = ca.Function("region_sdot", [z, w, p], [s, sdot], ["z", "w", "p"], ["s", "sdot"])
    fref = ca.Function("ref", [z], [qd, dqd, ddqd, ca.vertcat(qd + e, dqd + de), plant, d])
    switching = "sign" if spec.reaching == "paper" else spec.switching
    decode = _Decoder(fref, n, names.index("t") if region.t is not None else None)
    return Problem(
        F,
        names,
        np.array(lo),
        np.array(hi),
        switching,
        scn.phi,
        decode,
        meta={
            "reaching": spec.reaching,
            "switching": switching,
            "reference": list(spec.reference),
            "lifted": lift,
        },
    )
