"""A controller family as one object, and its gains.

A :class:`Family` owns everything armsmc needs to know about one kind of controller: its
parameter names for ``n`` joints (:meth:`Family.gain_names`), their defaults, the default
search box, the checks the law needs, the presets, the compiled law it uses (a key of
:data:`armsmc.control.laws.LAWS`) and the vector that law takes, the tuning vector (CT/LQR
tunes its LQR weights, the others their gains), and the condition the audit holds it to.
Each family is one module, ``control/<family>.py``; :mod:`armsmc.control.registry` is the
dict of them.

A family's parameters are a table of :class:`Param` (a root name such as ``kp``, per joint
or shared, a default, a box and a rule); most families need nothing else. A family whose
law takes another vector than its gains (SMC's ``λ`` becomes ``kp = λ, kd = 1``)
overrides :meth:`Family.law_vector`.

:class:`Gains` are ``(family, named values)``: ``Gains("nsmc", kp1=…, …)``, or the values
in the order of :meth:`Family.gain_names`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import ParameterError, closest, finite, nonnegative, positive, shorten
from .base import Law

#: The rules a parameter may follow (a check of :class:`Param`).
RULES = ("positive", "nonnegative", "atleast1", "finite")


@dataclass(frozen=True)
class Param:
    """One parameter of a family.

    Attributes
    ----------
    root : str
        The name without a joint index (``kp``; ``Ks`` for a shared one).
    per_joint : bool
        One value per joint (``kp1 … kpn``) or one shared by the joints.
    default : float
        The default value (every joint the same).
    box : (float, float)
        The default search box.
    rule : str
        ``positive`` (> 0), ``nonnegative`` (>= 0), ``atleast1`` (>= 1) or ``finite``.
    why : str
        Why the rule holds, said when a value breaks it.
    """

    root: str
    per_joint: bool
    default: float
    box: tuple[float, float]
    rule: str = "positive"
    why: str = ""

    def check(self, name: str, value: object) -> float:
        """``value`` checked against the rule (one line naming ``gains.name``)."""
        if self.rule == "positive":
            return positive("gains", name, value)
        if self.rule == "nonnegative":
            return nonnegative("gains", name, value)
        v = finite("gains", name, value)
        if self.rule == "atleast1" and v < 1.0:
            raise ParameterError(f"gains.{name} must be >= 1 ({self.why}); got {shorten(value)}")
        return v

    def box_ok(self, lo: float) -> str | None:
        """Why a box whose lower end is ``lo`` breaks the rule (None: it does not)."""
        if self.rule == "positive" and lo <= 0:
            return "must be > 0 (the law needs it positive)"
        if self.rule == "nonnegative" and lo < 0:
            return "must be >= 0"
        if self.rule == "atleast1" and lo < 1:
            return f"must lie in [1, inf) ({self.why})"
        return None


@dataclass(frozen=True)
class Family:
    """One controller family (see the module docstring).

    Attributes
    ----------
    name : str
        The controller's name (``--controller NAME``).
    summary : str
        One line: what it is.
    law : Law
        The compiled law it runs (:class:`armsmc.control.base.Law`).
    params : tuple of Param
        Its parameters, per-joint ones first (their names interleave per joint:
        ``kp1, kd1, kp2, kd2, …``), then the shared ones.
    condition : str
        What the audit checks along a trajectory: ``reaching`` (``s_i ṡ_i < 0`` off the
        surface), ``stsmc`` (the decrease of the super-twisting Lyapunov function) or
        ``tracking`` (no surface: the error dynamics only).
    presets_n2 : mapping
        Named gain values on the paper's 2-joint arm beyond the default (Table 1's).
    """

    name: str
    summary: str
    law: Law
    params: tuple[Param, ...]
    condition: str = "reaching"
    presets_n2: Mapping[str, Mapping[str, float]] = field(default_factory=dict)

    # ----------------------------------------------------------------- names
    @cached_property
    def _by_root(self) -> dict[str, Param]:
        return {p.root: p for p in self.params}

    def gain_names(self, n: int) -> tuple[str, ...]:
        """The names of its gains for ``n`` joints, in order."""
        per = [p.root for p in self.params if p.per_joint]
        shared = [p.root for p in self.params if not p.per_joint]
        return (*(f"{r}{i}" for i in range(1, n + 1) for r in per), *shared)

    def law_names(self, n: int) -> tuple[str, ...]:
        """The names of the vector its compiled law takes (:meth:`law_vector`)."""
        return self.law.param_names(n)

    def tuning_names(self, n: int) -> tuple[str, ...]:
        """The names of the vector ``armsmc tune`` searches (its gains)."""
        return self.gain_names(n)

    def user_names(self, n: int) -> tuple[str, ...]:
        """The names ``--gains`` and ``[gains]`` accept (its gains)."""
        return self.gain_names(n)

    def param(self, name: str) -> Param:
        """The :class:`Param` of a gain name (``kp3`` → ``kp``)."""
        root = name.rstrip("0123456789") if name.rstrip("0123456789") in self._by_root else name
        return self._by_root[root]

    def joints_of(self, names: Iterable[str]) -> int | None:
        """The joint count a set of gain names implies (the highest joint index; None when
        no name is per joint)."""
        idx = []
        for k in names:
            root = k.rstrip("0123456789")
            if root != k and root in self._by_root and self._by_root[root].per_joint:
                idx.append(int(k[len(root) :]))
        return max(idx) if idx else None

    def joints_of_size(self, size: int) -> int:
        """The joint count of a vector of ``size`` gains (one line if none fits)."""
        per = sum(p.per_joint for p in self.params)
        shared = len(self.params) - per
        n, rem = divmod(size - shared, per) if per else (0, 1)
        if n < 1 or rem:
            raise ParameterError(
                f"a {self.name} gain vector has {per}n + {shared} entries for n joints "
                f"({', '.join(self.gain_names(1))} for one); got {size}"
            )
        return n

    # ----------------------------------------------------------------- values
    def defaults(self, n: int) -> dict[str, float]:
        """Every gain at its default."""
        return {k: float(self.param(k).default) for k in self.gain_names(n)}

    def check(self, values: Mapping[str, object], n: int) -> dict[str, float]:
        """``values`` over the defaults, checked: known names, the rules; in
        :meth:`gain_names` order."""
        names = self.gain_names(n)
        out = self.defaults(n)
        for k, v in values.items():
            if k not in out:
                raise ParameterError(
                    f"gains.{shorten(k, quote=False)} is not a gain of {self.name} for {n} "
                    f"joint{'s' * (n != 1)}{closest(k, names)}; allowed: {', '.join(names)}"
                )
            out[k] = v
        return {k: self.param(k).check(k, out[k]) for k in names}

    def law_vector(self, values: Mapping[str, float], n: int) -> list[float]:
        """The compiled law's vector (:meth:`law_names`) of checked gains; by default the
        gains themselves."""
        return [float(values[k]) for k in self.gain_names(n)]

    def gains(self, values: Mapping[str, object] | None = None, n: int = 2) -> Gains:
        """:class:`Gains` of ``values`` (names of :meth:`gain_names`) over the defaults."""
        return Gains(self.name, n=n, **dict(values or {}))

    def from_user(self, values: Mapping[str, object], n: int, base: Gains | None = None) -> Gains:
        """Gains from user-given names (:meth:`user_names`) over ``base`` (when it is this
        family's, for ``n`` joints) or the defaults."""
        allowed = self.user_names(n)
        for k in values:
            if k not in allowed:
                raise ParameterError(
                    f"gain {shorten(k)} is not a gain of {self.name}{closest(k, allowed)}; "
                    f"allowed: {', '.join(allowed)}"
                )
        usable = base is not None and base.controller == self.name and base.n == n
        start = base.as_dict() if usable else self.defaults(n)
        return Gains(self.name, n=n, **{**start, **values})

    def from_record(self, values: Mapping[str, object], n: int | None = None) -> Gains:
        """Gains from a result file: its own names, or the compiled vector armsmc 0.1
        recorded for every controller (``kp1, kd1, …, Ks, gamma, mu``)."""
        values = dict(values)
        n = n or self.joints_of(values) or 2
        if set(values) <= set(self.user_names(n)):
            return self.from_user(values, n)
        return Gains(self.name, n=n, **self.legacy(values, n))

    def legacy(self, values: Mapping[str, object], n: int) -> dict[str, object]:
        """This family's gains from armsmc 0.1's compiled vector (every family's law took
        ``kp1, kd1, …, kpn, kdn, Ks, gamma, mu``): the names it shares with it."""
        own = set(self.gain_names(n))
        return {k: v for k, v in values.items() if k in own}

    # ----------------------------------------------------------------- tuning
    def default_box(self, n: int) -> dict[str, tuple[float, float]]:
        """The default search box of :meth:`tuning_names`."""
        return {k: tuple(map(float, self.param(k).box)) for k in self.tuning_names(n)}

    def box(self, n: int, overrides=None, base=None) -> dict[str, tuple[float, float]]:
        """The box over ``base`` (default :meth:`default_box`) with ``overrides``, checked:
        names of :meth:`tuning_names`, finite ``lo < hi``, and the rules the law needs."""
        names = self.tuning_names(n)
        out = dict(self.default_box(n))
        for src in (base, overrides):
            for k, v in dict(src or {}).items():
                if k not in out:
                    if src is base:
                        continue  # a scenario's box of another family's names
                    raise ParameterError(
                        f"bounds: {shorten(k)} is not a tuning parameter of {self.name}"
                        f"{closest(k, names)}; allowed: {', '.join(names)}"
                    )
                try:
                    lo, hi = (float(x) for x in v)
                except (TypeError, ValueError):
                    raise ParameterError(
                        f"bounds.{k} must be a pair [lo, hi]; got {shorten(v)}"
                    ) from None
                if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
                    raise ParameterError(f"bounds.{k} needs finite lo < hi; got [{lo:g}, {hi:g}]")
                out[k] = (lo, hi)
        for k, (lo, _) in out.items():
            why = self._box_rule(k, lo)
            if why:
                raise ParameterError(f"bounds.{k} {why}")
        return {k: out[k] for k in names}

    def _box_rule(self, name: str, lo: float) -> str | None:
        return self.param(name).box_ok(lo)

    def from_tuning(self, x, n: int) -> Gains:
        """The gains of a tuning vector (in :meth:`tuning_names` order)."""
        x = [float(v) for v in x]
        names = self.tuning_names(n)
        if len(x) != len(names):
            raise ParameterError(
                f"{self.name}: a tuning vector has {len(names)} entries ({', '.join(names)}); "
                f"got {len(x)}"
            )
        return Gains(self.name, n=n, **dict(zip(names, x, strict=True)))

    def tuning_vector(self, gains: Gains) -> list[float]:
        """The tuning vector of ``gains`` (inverse of :meth:`from_tuning`)."""
        if gains.controller != self.name:
            raise ParameterError(f"gains are {gains.controller}'s, not {self.name}'s")
        return [gains.as_dict()[k] for k in self.tuning_names(gains.n)]

    def law_rows(self, X: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Rows of tuning vectors → ``(rows of the compiled vector, valid)``; a row the
        family rejects (a non-positive gain, say) is marked invalid, not raised."""
        X = np.atleast_2d(np.asarray(X, float))
        width = len(self.law_names(n))
        out = np.full((len(X), width), np.nan)
        valid = np.zeros(len(X), bool)
        for i, row in enumerate(X):
            if not np.all(np.isfinite(row)):
                continue
            try:
                out[i] = self.from_tuning(row, n).law_vector()
                valid[i] = True
            except ParameterError:
                pass
        return out, valid

    # ----------------------------------------------------------------- presets
    def presets(self, n: int = 2) -> dict[str, Gains]:
        """The named gain sets for ``n`` joints: the default (named after the family) and,
        on the paper's 2-joint arm, the paper's (Table 1's ``nsmc-gwo``, ``nsmc-egwo``)."""
        out = {self.name: self.default_gains(n)}
        if n == 2:
            out.update({k: Gains(self.name, n=2, **v) for k, v in self.presets_n2.items()})
        return out

    def default_gains(self, n: int = 2) -> Gains:
        """The default gains for ``n`` joints."""
        return Gains(self.name, n=n)

    # ----------------------------------------------------------------- the law's gains
    def surface_gains(self, gains: Gains) -> tuple[np.ndarray, np.ndarray, float, float]:
        """``(K_e, K_v, γ, μ)`` of the surface ``s = K_e e + K_v ė + γ sig(e)^μ`` (for a
        family without a surface, the plot-only ``k_p e + k_d ė``)."""
        law = dict(zip(self.law_names(gains.n), gains.law_vector(), strict=True))
        n = gains.n
        Ke = np.array([law[f"kp{i}"] for i in range(1, n + 1)])
        Kv = np.array([law[f"kd{i}"] for i in range(1, n + 1)])
        return Ke, Kv, float(law.get("gamma", 0.0)), float(law.get("mu", 1.0))

    @property
    def has_surface(self) -> bool:
        """Whether the law has a sliding surface (it is a sliding-mode controller)."""
        return self.condition in ("reaching", "stsmc")


#: The families by name, filled by :mod:`armsmc.control.registry` (imported by the
#: package, so every ``armsmc.control`` import has them).
_REGISTRY: dict[str, Family] = {}


def register(*families: Family) -> dict[str, Family]:
    """Add families to the registry (by name, in order); returns the registry."""
    for f in families:
        _REGISTRY[f.name] = f
    return _REGISTRY


def family(name: object) -> Family:
    """The family called ``name`` (one line listing the allowed names otherwise)."""
    from ..errors import check_choice

    return _REGISTRY[check_choice("controller", name, list(_REGISTRY))]


def _gains_from(controller: str, n: int, values: dict) -> Gains:
    return Gains(controller, n=n, **values)


class Gains:
    """The gains of one controller: its family and its named values.

    ``Gains("nsmc", kp1=345.16, …)`` (names of the family's
    :meth:`~Family.gain_names`; missing ones take the family's defaults), or the values
    positionally in that order (their count gives the joint count). Immutable, validated by
    the family; values are read as attributes (``g.kp1``, ``g.Ks``).

    Examples
    --------
    >>> g = Gains("pd", 200.0, 30.0, 150.0, 20.0)
    >>> g.n, g.kp2, g.names
    (2, 150.0, ('kp1', 'kd1', 'kp2', 'kd2'))
    >>> Gains("smc", n=3).law_vector()[:2]     # SMC's s = ė + λ e as kp = λ, kd = 1
    [0.1, 1.0]
    """

    __slots__ = ("controller", "n", "_values")

    def __init__(self, controller: str = "nsmc", *values: float, n: int | None = None,
                 **named: float) -> None:  # fmt: skip
        fam = family(controller)
        if values:
            nv = fam.joints_of_size(len(values))
            if n is not None and n != nv:
                raise ParameterError(f"gains: {len(values)} values are not a {n}-joint vector")
            n = nv
            names = fam.gain_names(n)
            for k in named:
                if k in names[: len(values)]:
                    raise ParameterError(f"gains.{k} given twice")
            named = {**dict(zip(names, values, strict=True)), **named}
        elif n is None:
            n = fam.joints_of(named) or 2
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ParameterError(f"gains: the joint count must be an integer >= 1; got {n!r}")
        object.__setattr__(self, "controller", fam.name)
        object.__setattr__(self, "n", n)
        object.__setattr__(self, "_values", fam.check(named, n))

    @property
    def family(self) -> Family:
        """The :class:`Family` these gains belong to."""
        return family(self.controller)

    @property
    def names(self) -> tuple[str, ...]:
        """The gain names, in order."""
        return tuple(self._values)

    def as_dict(self) -> dict[str, float]:
        """The gains by name."""
        return dict(self._values)

    def values(self) -> list[float]:
        """The gains in :attr:`names` order."""
        return list(self._values.values())

    def law_vector(self) -> list[float]:
        """The vector the compiled law takes (:meth:`Family.law_vector`)."""
        return self.family.law_vector(self._values, self.n)

    def replace(self, **changes: float) -> Gains:
        """A copy with gains changed (validated again)."""
        return Gains(self.controller, n=self.n, **{**self._values, **changes})

    @classmethod
    def from_vector(cls, controller: str, x) -> Gains:
        """Gains from the values in :meth:`Family.gain_names` order."""
        return cls(controller, *[float(v) for v in x])

    def __getattr__(self, name: str) -> float:
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(f"{self.controller} gains have no {name!r}") from None

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("Gains are immutable; use replace()")

    def __eq__(self, other: object) -> bool:
        if type(other) is not Gains:
            return NotImplemented
        return (self.controller, self._values) == (other.controller, other._values)

    def __hash__(self) -> int:
        return hash((self.controller, tuple(self._values.items())))

    def __repr__(self) -> str:
        body = ", ".join(f"{k}={v!r}" for k, v in self._values.items())
        return f"Gains({self.controller!r}, {body})"

    def __reduce__(self):
        return (_gains_from, (self.controller, self.n, dict(self._values)))
