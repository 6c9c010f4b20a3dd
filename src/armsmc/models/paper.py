"""The 2-DOF arm's equations of motion, derived with SymPy from its Lagrangian.

Stage 1 of the pipeline (``armsmc derive``). Point masses ``M1, M2`` sit at the tips of
links of length ``L1, L2``; joint angles are measured from the upward vertical (the paper's
Appendix A). The Euler–Lagrange equations give

    B(q) q̈ + C(q, q̇) q̇ + G(q) = τ,

with ``C`` kept as the Christoffel-symbol matrix so that ``Ḃ − 2C`` is skew-symmetric.

The module also holds Appendix A *as printed* and a term-by-term comparison with the
derivation, the export to ``symbolic/`` (JSON + Markdown) and the SymPy → CasADi translation
used by every later stage.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import sympy as sp

from .. import __version__
from ..io import stale_files, write_files
from .sympy_tree import expr_from_tree, expr_to_tree  # noqa: F401  (re-exported)

#: Symbol names of the exported model, in the order the compiled code takes them.
STATE_NAMES = ("q1", "q2", "dq1", "dq2")
PARAM_NAMES = ("M1", "M2", "L1", "L2", "g")

_SYMBOL_DOC = {
    "q1": "joint 1 angle from the upward vertical [rad] (the paper's θ1)",
    "q2": "joint 2 angle relative to link 1 [rad] (θ2)",
    "dq1": "joint 1 velocity [rad/s] (θ̇1)",
    "dq2": "joint 2 velocity [rad/s] (θ̇2)",
    "M1": "tip mass of link 1 [kg]",
    "M2": "tip mass of link 2 [kg]",
    "L1": "length of link 1 [m]",
    "L2": "length of link 2 [m]",
    "g": "gravitational acceleration [m/s²]",
}


def symbols() -> dict[str, sp.Symbol]:
    """The model's symbols by name (all real; parameters positive)."""
    out = {n: sp.Symbol(n, real=True) for n in STATE_NAMES}
    out.update({n: sp.Symbol(n, positive=True) for n in PARAM_NAMES})
    return out


@dataclass(frozen=True)
class ArmModel:
    """Equations of motion ``B q̈ + C q̇ + G = τ`` as immutable SymPy matrices.

    Attributes
    ----------
    B : sympy.ImmutableMatrix
        2×2 inertia matrix.
    C : sympy.ImmutableMatrix
        2×2 Coriolis/centrifugal matrix built from Christoffel symbols.
    G : sympy.ImmutableMatrix
        2×1 gravity vector.
    T, P : sympy.Expr
        Kinetic and potential energy.
    syms : dict
        The symbols, by name.
    """

    B: sp.ImmutableMatrix
    C: sp.ImmutableMatrix
    G: sp.ImmutableMatrix
    T: sp.Expr
    P: sp.Expr
    syms: dict

    @property
    def q(self) -> sp.ImmutableMatrix:
        return sp.ImmutableMatrix([self.syms["q1"], self.syms["q2"]])

    @property
    def dq(self) -> sp.ImmutableMatrix:
        return sp.ImmutableMatrix([self.syms["dq1"], self.syms["dq2"]])

    @property
    def Cqdot(self) -> sp.ImmutableMatrix:
        """The product ``C(q, q̇) q̇``."""
        return sp.ImmutableMatrix((self.C * self.dq).applyfunc(_simp))

    def forward_dynamics(self, tau: sp.Matrix) -> sp.Matrix:
        """``q̈ = B⁻¹ (τ − C q̇ − G)`` (symbolic; for tests and small checks)."""
        return self.B.LUsolve(sp.Matrix(tau) - self.C * self.dq - self.G)


def _simp(expr: sp.Expr) -> sp.Expr:
    """Canonical simplified form used for export (deterministic for a SymPy version)."""
    return sp.factor_terms(sp.expand(sp.trigsimp(sp.expand(expr))))


@lru_cache(maxsize=1)
def derive() -> ArmModel:
    """Derive the model (see :func:`derive_uncached`), reusing a cached derivation.

    The derivation takes a few seconds of SymPy; its result is cached in the armsmc cache
    folder (:func:`armsmc.io.private_cache_dir`) under a key that is the hash of this
    module's source and the SymPy version, so a change of either derives afresh. The cache
    file holds each expression as a JSON tree (:func:`expr_to_tree`), rebuilt from a
    whitelist of SymPy classes (:func:`expr_from_tree`) without parsing any text; a file
    whose content hash does not match, or that is not a private file of ours, or that
    holds anything outside the whitelist, is ignored and rewritten.

    Raises
    ------
    CacheError
        The cache folder is not private (see :func:`armsmc.io.private_cache_dir`).
    """
    from . import expr_cache

    path = expr_cache.cache_file("model", Path(__file__).read_bytes() + sp.__version__.encode())
    s = symbols()
    hit = expr_cache.load(path, s, 2, matrices=("B", "C"), vectors=("G",), scalars=("T", "P"))
    if hit is not None:
        return ArmModel(syms=s, **hit)
    m = derive_uncached()
    expr_cache.store(path, matrices={"B": m.B, "C": m.C}, vectors={"G": m.G},
                     scalars={"T": m.T, "P": m.P})  # fmt: skip
    return m


def derive_uncached() -> ArmModel:
    """Derive ``B``, ``C`` and ``G`` from ``L = T − P`` with the Euler–Lagrange equations.

    The derivation works with joint angles as functions of time, forms
    ``d/dt ∂L/∂q̇ − ∂L/∂q``, and reads ``B`` off as the coefficient of ``q̈`` and ``G`` as
    the part that remains at rest. ``C`` is built from the Christoffel symbols of ``B``, and
    the function checks that ``C q̇`` equals the velocity part of the Euler–Lagrange
    equations, so the two routes to the Coriolis terms agree by construction.

    Returns
    -------
    ArmModel

    Examples
    --------
    >>> m = derive()
    >>> m.B[1, 1]
    L2**2*M2
    """
    s = symbols()
    M1, M2, L1, L2, g = (s[n] for n in PARAM_NAMES)
    t = sp.Symbol("t", real=True)
    th = [sp.Function("theta1")(t), sp.Function("theta2")(t)]
    dth = [sp.diff(x, t) for x in th]

    # Tip positions: x to the right, y up; angles from the upward vertical.
    x1, y1 = L1 * sp.sin(th[0]), L1 * sp.cos(th[0])
    x2, y2 = x1 + L2 * sp.sin(th[0] + th[1]), y1 + L2 * sp.cos(th[0] + th[1])
    v1sq = sp.diff(x1, t) ** 2 + sp.diff(y1, t) ** 2
    v2sq = sp.diff(x2, t) ** 2 + sp.diff(y2, t) ** 2
    T = sp.Rational(1, 2) * M1 * v1sq + sp.Rational(1, 2) * M2 * v2sq
    P = M1 * g * y1 + M2 * g * y2
    L = T - P

    el = [sp.diff(sp.diff(L, dth[k]), t) - sp.diff(L, th[k]) for k in range(2)]

    # Replace the time functions by plain symbols (accelerations first).
    ddq = sp.symbols("ddq1 ddq2", real=True)
    q = [s["q1"], s["q2"]]
    dq = [s["dq1"], s["dq2"]]
    rep = {sp.diff(th[k], t, 2): ddq[k] for k in range(2)}
    rep2 = {dth[k]: dq[k] for k in range(2)}
    rep3 = {th[k]: q[k] for k in range(2)}

    def plain(e: sp.Expr) -> sp.Expr:
        return sp.expand(e.subs(rep).subs(rep2).subs(rep3))

    el = [plain(e) for e in el]
    T_s, P_s = _simp(plain(T)), _simp(plain(P))

    B = sp.Matrix(2, 2, lambda i, j: _simp(sp.diff(el[i], ddq[j])))
    rest = [sp.expand(el[i] - sum(B[i, j] * ddq[j] for j in range(2))) for i in range(2)]
    at_rest = {dq[0]: 0, dq[1]: 0}
    G = sp.Matrix([_simp(r.subs(at_rest)) for r in rest])
    cq_el = [sp.expand(rest[i] - G[i]) for i in range(2)]

    # Christoffel symbols of the first kind: C_kj = Σ_i c_ijk q̇_i.
    C = sp.zeros(2, 2)
    for k in range(2):
        for j in range(2):
            C[k, j] = _simp(
                sum(
                    sp.Rational(1, 2)
                    * (sp.diff(B[k, j], q[i]) + sp.diff(B[k, i], q[j]) - sp.diff(B[i, j], q[k]))
                    * dq[i]
                    for i in range(2)
                )
            )
    for i in range(2):
        diff = sp.simplify(sp.expand(sum(C[i, j] * dq[j] for j in range(2))) - cq_el[i])
        if diff != 0:  # pragma: no cover - a bug in this function, not a user error
            raise AssertionError(f"Christoffel C q̇ disagrees with Euler–Lagrange: {diff}")

    return ArmModel(
        B=sp.ImmutableMatrix(B),
        C=sp.ImmutableMatrix(C),
        G=sp.ImmutableMatrix(G),
        T=T_s,
        P=P_s,
        syms=s,
    )


# --------------------------------------------------------------------------- Appendix A


def appendix_a() -> dict[str, sp.Expr]:
    """Appendix A of the paper, transcribed as printed (``θ`` → ``q``).

    Keys are the terms compared by :func:`compare_appendix_a`: ``B11, B12, B21, B22`` (the
    printed ``B`` is symmetric), ``Cqdot1, Cqdot2`` (the paper prints the *product*
    ``C(q, q̇) q̇``) and ``G1, G2``.
    """
    s = symbols()
    M1, M2, L1, L2, g = (s[n] for n in PARAM_NAMES)
    q1, q2, dq1, dq2 = (s[n] for n in STATE_NAMES)
    b12 = M2 * L2**2 + M2 * L1 * L2 * sp.cos(q2)
    return {
        "B11": (M1 + M2) * L1**2 + M2 * L2**2 + 2 * M2 * L1 * L2 * sp.cos(q2),
        "B12": b12,
        "B21": b12,
        "B22": M2 * L2**2,
        "Cqdot1": -M2 * L1 * L2 * sp.sin(q2) * (2 * dq1 * dq2 + dq2**2),
        "Cqdot2": -M2 * L1 * L2 * sp.sin(q2) * dq1 * dq2,
        "G1": -(M1 + M2) * g * L1 * sp.sin(q1) - M2 * g * L2 * sp.sin(q1 + q2),
        "G2": -M2 * g * L2 * sp.sin(q1 + q2),
    }


def derived_terms(model: ArmModel | None = None) -> dict[str, sp.Expr]:
    """The derived model's terms under the keys of :func:`appendix_a`."""
    m = model or derive()
    cq = m.Cqdot
    return {
        "B11": m.B[0, 0],
        "B12": m.B[0, 1],
        "B21": m.B[1, 0],
        "B22": m.B[1, 1],
        "Cqdot1": cq[0],
        "Cqdot2": cq[1],
        "G1": m.G[0],
        "G2": m.G[1],
    }


def compare_appendix_a(
    model: ArmModel | None = None, printed: dict[str, sp.Expr] | None = None
) -> list[dict]:
    """Compare the derivation with Appendix A as printed, term by term.

    Parameters
    ----------
    model : ArmModel, optional
        The derived model (default :func:`derive`).
    printed : dict, optional
        The printed terms (default :func:`appendix_a`); tests pass altered copies.

    Returns
    -------
    list of dict
        One row per term: ``term``, ``matches`` (bool), ``derived``, ``printed`` and
        ``difference`` (derived − printed, simplified), all as strings.
    """
    der = derived_terms(model)
    printed = appendix_a() if printed is None else printed
    rows = []
    for key in der:
        d = sp.simplify(sp.expand(sp.trigsimp(der[key] - printed[key])))
        rows.append(
            {
                "term": key,
                "matches": bool(d == 0),
                "derived": sp.sstr(der[key]),
                "printed": sp.sstr(printed[key]),
                "difference": sp.sstr(d),
            }
        )
    return rows


# --------------------------------------------------------------------------- export


def model_json(model: ArmModel | None = None) -> dict:
    """The model in the ``symbolic/arm2dof.json`` format of docs/architecture.md (Files)."""
    m = model or derive()

    def mat(M: sp.Matrix) -> list:
        return [[sp.sstr(M[i, j]) for j in range(M.shape[1])] for i in range(M.shape[0])]

    def vec(M: sp.Matrix) -> list:
        return [sp.sstr(M[i]) for i in range(M.shape[0])]

    return {
        "generator": f"armsmc derive {__version__} (sympy {sp.__version__})",
        "convention": "B(q) q'' + C(q, q') q' + G(q) = tau; angles from the upward vertical; "
        "point masses at the link tips; C from Christoffel symbols",
        "symbols": {n: _SYMBOL_DOC[n] for n in STATE_NAMES + PARAM_NAMES},
        "B": mat(m.B),
        "C": mat(m.C),
        "G": vec(m.G),
        "Cqdot": vec(m.Cqdot),
        "kinetic_energy": sp.sstr(m.T),
        "potential_energy": sp.sstr(m.P),
        "appendix_a_comparison": compare_appendix_a(m),
    }


_TERM_LATEX = {
    "B11": "B_{11}",
    "B12": "B_{12}",
    "B21": "B_{21}",
    "B22": "B_{22}",
    "Cqdot1": r"(C\dot q)_1",
    "Cqdot2": r"(C\dot q)_2",
    "G1": "G_1",
    "G2": "G_2",
}


def _latex(expr: sp.Expr) -> str:
    names = {
        symbols()["q1"]: r"q_1",
        symbols()["q2"]: r"q_2",
        symbols()["dq1"]: r"\dot q_1",
        symbols()["dq2"]: r"\dot q_2",
    }
    return sp.latex(expr, symbol_names=names)


def model_markdown(model: ArmModel | None = None) -> str:
    """Human-readable ``symbolic/arm2dof.md`` (LaTeX that renders on GitHub)."""
    m = model or derive()
    rows = compare_appendix_a(m)
    bad = [r["term"] for r in rows if not r["matches"]]
    lines = [
        "# 2-DOF arm: equations of motion",
        "",
        f"Generated by `armsmc derive` ({__version__}, SymPy {sp.__version__}); do not edit.",
        "",
        "Point masses $M_1, M_2$ at the tips of links of length $L_1, L_2$; angles from the",
        "upward vertical ($q_2$ relative to link 1); derived from $L = T - P$ with the",
        "Euler–Lagrange equations. $C$ is built from Christoffel symbols, so"
        " $\\dot B - 2C$ is skew-symmetric.",
        "",
        "$$B(q)\\ddot q + C(q,\\dot q)\\dot q + G(q) = \\tau$$",
        "",
        "## Energies",
        "",
        f"$$T = {_latex(m.T)}$$",
        "",
        f"$$P = {_latex(m.P)}$$",
        "",
        "## Inertia matrix",
        "",
        f"$$B = {_latex(m.B)}$$",
        "",
        "## Coriolis and centrifugal terms",
        "",
        f"$$C = {_latex(m.C)}$$",
        "",
        f"$$C\\dot q = {_latex(m.Cqdot)}$$",
        "",
        "## Gravity",
        "",
        f"$$G = {_latex(m.G)}$$",
        "",
        "## Appendix A of the paper, checked term by term",
        "",
    ]
    if bad:
        lines.append(
            f"**{len(bad)} of {len(rows)} terms differ** from the derivation: "
            + ", ".join(f"${_TERM_LATEX[b]}$" for b in bad)
            + ". The derivation is the one armsmc uses."
        )
    else:
        lines.append(f"All {len(rows)} terms match the derivation.")
    lines += [
        "",
        "| term | matches | derived | printed in Appendix A | derived − printed |",
        "|---|---|---|---|---|",
    ]
    s = symbols()
    for r in rows:
        der = sp.sympify(r["derived"], locals=s)
        pr = sp.sympify(r["printed"], locals=s)
        dif = sp.sympify(r["difference"], locals=s)
        lines.append(
            f"| ${_TERM_LATEX[r['term']]}$ | {'yes' if r['matches'] else '**no**'} | "
            f"${_latex(der)}$ | ${_latex(pr)}$ | ${_latex(dif)}$ |"
        )
    lines.append("")
    return "\n".join(lines)


def render_symbolic() -> dict[str, str]:
    """File name → text of everything ``armsmc derive`` writes to ``symbolic/``."""
    m = derive()
    return {
        "arm2dof.json": json.dumps(model_json(m), indent=2, ensure_ascii=False) + "\n",
        "arm2dof.md": model_markdown(m),
    }


def write_symbolic(outdir: Path) -> list[Path]:
    """Write the ``symbolic/`` files atomically; return their paths."""
    return write_files(outdir, render_symbolic())


def check_symbolic(outdir: Path) -> list[str]:
    """Names of the files under ``outdir`` that differ from a fresh derivation."""
    return stale_files(outdir, render_symbolic())


def load_json(path: Path) -> dict[str, sp.Expr | sp.Matrix]:
    """Read ``arm2dof.json`` back into SymPy matrices ``B``, ``C``, ``G``, ``Cqdot``."""
    data = json.loads(Path(path).read_text(encoding="utf-8"))
    s = symbols()

    def parse(x: str) -> sp.Expr:
        return sp.sympify(x, locals=s)

    return {
        "B": sp.Matrix([[parse(x) for x in row] for row in data["B"]]),
        "C": sp.Matrix([[parse(x) for x in row] for row in data["C"]]),
        "G": sp.Matrix([parse(x) for x in data["G"]]),
        "Cqdot": sp.Matrix([parse(x) for x in data["Cqdot"]]),
    }
