"""Scenario files: a TOML table (or a file of them) into a
:class:`~armsmc.control.scenario.Scenario`.

:func:`load_scenario` reads ``examples/paper.toml``-style files, :func:`scenario_from_dict`
builds from a parsed table (also the ``scenario`` recorded in every result file, which is
how gains replay), and :func:`mark_modified` labels a scenario changed by options. Every key
is checked; a wrong one is one line naming it (:class:`armsmc.errors.ConfigError`).
"""

from __future__ import annotations

from ..errors import ParameterError, shorten
from ..params import _MODIFIED_RE, ArmParams, arm_joints, arm_param_names, finite
from .family import family
from .registry import CONTROLLERS
from .scenario import Scenario, default_gains, default_scenario, preset, validate_bounds

_TOP_KEYS = (
    "name", "controller", "horizon", "dt", "reaching", "switching", "phi", "noise_std",
    "seed", "divergence_bound", "torque_limit", "arm", "plant", "reference", "initial",
    "gains", "bounds", "preset", "integrator", "control_period", "payload",
)  # fmt: skip


def _check_keys(where: str, table: object, allowed) -> dict:
    from ..errors import ConfigError, closest

    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a table; got {type(table).__name__}")
    for k in table:
        if k not in allowed:
            raise ConfigError(
                f"unknown key {where + '.' if where else ''}{k}{closest(k, allowed)}; "
                f"allowed: {', '.join(allowed)}"
            )
    return table


def _constant(where: str, value: object) -> float:
    """A number, or a constant expression such as ``"pi"`` or ``"-pi/2"``."""
    if isinstance(value, str):
        import casadi as ca

        from ..expr import parse

        t = ca.SX.sym("t")
        ex = parse(value, t, what=where)
        if ca.depends_on(ex, t):
            raise ParameterError(f"{where} must be a constant; got {shorten(value)} (depends on t)")
        return float(ca.evalf(ex))
    return finite("scenario", where, value)


def _joint_list(where: str, vals: object, n: int, convert) -> tuple:
    from ..errors import ConfigError

    if not isinstance(vals, list) or len(vals) != n:
        raise ConfigError(
            f"{where} must be a list of {n} values (one per joint); got {shorten(vals)}"
        )
    return tuple(convert(f"{where}[{i}]", v) for i, v in enumerate(vals))


def _arm_model(tab: dict, root) -> str:
    """The arm key of an ``[arm]`` table: ``model`` (a name or a file, relative to the
    scenario file's folder ``root``) with ``tip``/``base`` for a URDF chain; removes the
    three keys from ``tab``."""
    import os

    from ..errors import ConfigError
    from ..models.arm import arm_key

    model, tip, base = tab.pop("model"), tab.pop("tip", None), tab.pop("base", None)
    if not isinstance(model, str):
        raise ConfigError(f"arm.model must be an arm name or file; got {shorten(model)}")
    if (root is not None and "?" not in model and model.lower().endswith((".toml", ".urdf"))
            and not os.path.isabs(model)):  # fmt: skip
        model = os.path.join(os.fspath(root), model)
    return arm_key(model, tip, base)


#: Keys of ``[reference]`` for a table (a CSV file) instead of expressions.
_TABLE_KEYS = ("file", "interpolation", "sha256")


def _reference(table: object, base: Scenario, root) -> tuple:
    """The references of a ``[reference]`` table: expressions (``qd = [...]`` or
    ``qd1 … qdn``, over ``base``'s) or a CSV file (``file``, relative to ``root`` as
    ``[arm] model`` is; ``interpolation``; a recorded scenario's ``sha256``, which the file
    must still have)."""
    import os

    from ..errors import ConfigError
    from ..reftable import read_table

    n = base.n
    keys = tuple(f"qd{i}" for i in range(1, n + 1))
    tab = _check_keys("reference", table, ("qd", *keys, *_TABLE_KEYS))
    if "file" in tab:
        if set(tab) & {"qd", *keys}:
            raise ConfigError("reference: give either file = ... or expressions, not both")
        path = tab["file"]
        if not isinstance(path, str) or not path:
            raise ConfigError(f"reference.file must be a CSV file's path; got {shorten(path)}")
        if root is not None and not os.path.isabs(path):
            path = os.path.join(os.fspath(root), path)
        got = read_table(os.path.normpath(path), n, tab.get("interpolation", "cubic"))
        want = tab.get("sha256")
        if want is not None and want != got.digest:
            raise ConfigError(
                f"reference.file {got.path} changed since the scenario was recorded (sha256 "
                f"{shorten(want, 20)} there, {got.digest[:16]}… now)"
            )
        return got.columns()
    if set(tab) & set(_TABLE_KEYS):
        raise ConfigError("reference: interpolation and sha256 go with file = ...")
    ref = list(base.reference)
    if "qd" in tab:
        if set(tab) & set(keys):
            raise ConfigError("reference: give either qd = [...] or qd1 … qdn, not both")
        ref = list(_joint_list("reference.qd", tab["qd"], n, lambda w, v: v))
    for i, k in enumerate(keys):
        if k in tab:
            ref[i] = tab[k]
    return tuple(ref)


def _payload(table: object, model: str) -> tuple[str, float, str]:
    """``(arm key, mass, applies_to)`` of a ``[payload]`` table (``mass`` [kg], ``com`` [m]
    and ``inertia`` [kg m², about its com] in the tip's frame, ``applies_to`` ``both``,
    ``plant`` or ``model``; :mod:`armsmc.models.payload`) on the arm ``model``."""
    from ..errors import ConfigError, check_choice
    from ..models.arm import arm_key
    from ..models.payload import APPLIES_TO, Payload

    tab = _check_keys("payload", table, ("mass", "com", "inertia", "applies_to"))
    if "mass" not in tab:
        raise ConfigError("payload.mass is needed (kg, > 0)")
    applies = check_choice("payload.applies_to", tab.get("applies_to", "both"), APPLIES_TO)
    zero = ((0.0, 0.0, 0.0),) * 3
    p = Payload(tab["mass"], tab.get("com", (0.0, 0.0, 0.0)), tab.get("inertia", zero))
    return arm_key(model, payload=p), p.mass, applies


def _apply_payload(kw: dict, base: Scenario, payload: tuple, data: dict) -> None:
    """The payload's mass in the controller's model and the plant as ``applies_to`` says,
    where ``[arm]``/``[plant]`` do not name ``m_payload`` themselves."""
    from ..models.payload import PARAM

    _, mass, applies = payload
    if applies == "both":
        return

    def named(k: str) -> bool:
        return isinstance(data.get(k), dict) and PARAM in data[k]

    arm = kw.get("arm", base.arm)
    plant = kw.get("plant", base.plant)
    plant = arm if plant is None else plant
    if not named("plant"):
        plant = plant.replace(**{PARAM: mass if applies == "plant" else 0.0})
    if applies == "plant" and not named("arm"):
        kw["arm"] = arm.replace(**{PARAM: 0.0})
    kw["plant"] = plant


def scenario_from_dict(data: dict, base: Scenario | None = None, root=None) -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML table (unknown keys are rejected).

    ``[arm] model = "planar-3"`` selects the arm; a model other than ``base``'s starts from
    :func:`default_scenario` of that model (its reference, initial state, gains and box),
    and the file's other tables apply over it. Per-joint values take one entry per joint
    (``[reference] qd = [...]`` or ``qd1 … qdn``, ``[initial] q = [...]``,
    ``torque_limit`` a number or a list). ``[arm] model`` may be a shipped arm or an arm
    file (relative to ``root``, the scenario file's folder), with ``tip``/``base`` for URDF.
    """
    from ..errors import ConfigError, check_choice

    base = base or Scenario()
    data = _check_keys("", data, _TOP_KEYS)
    model = base.arm.model
    if "arm" in data and isinstance(data["arm"], dict) and "model" in data["arm"]:
        data = {**data, "arm": dict(data["arm"])}
        model = _arm_model(data["arm"], root)
        arm_joints(model)  # a clear error for an unknown model
    payload = _payload(data["payload"], model) if "payload" in data else None
    model = model if payload is None else payload[0]
    if model != base.arm.model:
        base = default_scenario(model)
    n, model = base.n, base.arm.model
    kw: dict = {}
    for k in ("name", "controller", "reaching", "switching"):
        if k in data:
            kw[k] = data[k]
    for k in ("horizon", "dt", "phi", "noise_std", "divergence_bound", "integrator",
              "control_period"):  # fmt: skip
        if k in data:
            kw[k] = data[k]
    if "seed" in data:
        kw["seed"] = data["seed"]
    if "torque_limit" in data:
        tl = data["torque_limit"]
        if isinstance(tl, (int, float)) and not isinstance(tl, bool):
            kw["torque_limit"] = (tl,) * n
        else:
            kw["torque_limit"] = _joint_list("torque_limit", tl, n, lambda w, v: v)
    for k in ("arm", "plant"):
        if k in data:
            tab = dict(_check_keys(k, data[k], ("model", *arm_param_names(model))))
            if k == "plant" and "model" in tab:
                tab["model"] = _arm_model(tab, root) if isinstance(tab["model"], str) else None
                if payload is not None and tab["model"] == model.rpartition("payload=")[0][:-1]:
                    tab["model"] = model  # the plant's arm, with the [payload] of the file
            if tab.pop("model", model) != model:
                raise ConfigError(f"{k}.model must be the arm's model ({model})")
            try:
                start = kw.get("arm", base.arm) if k == "plant" else base.arm
                kw[k] = ArmParams(model, **{**start.as_dict(), **tab})
            except ParameterError as exc:
                raise ParameterError(str(exc).replace("arm.", f"{k}.", 1)) from None
    if payload is not None:
        _apply_payload(kw, base, payload, data)
    if "reference" in data:
        kw["reference"] = _reference(data["reference"], base, root)
    if "initial" in data:
        tab = _check_keys("initial", data["initial"], ("q", "dq"))
        for key, fld in (("q", "q0"), ("dq", "dq0")):
            if key in tab:
                kw[fld] = _joint_list(f"initial.{key}", tab[key], n, _constant)
    controller = check_choice("controller", kw.get("controller", base.controller), CONTROLLERS)
    if "preset" in data:
        g = preset(data["preset"], n)
        controller = g.controller
        kw["controller"] = controller
        kw["gains"] = g
    if "gains" in data:
        fam, tab = family(controller), data["gains"]
        own, legacy = set(fam.user_names(n)), set(family("nsmc").gain_names(n))
        if isinstance(tab, dict) and tab and not set(tab) <= own and set(tab) <= legacy:
            kw["gains"] = fam.from_record(tab, n)  # 0.1 recorded the compiled vector
        else:
            tab = _check_keys("gains", tab, fam.user_names(n))
            kw["gains"] = fam.from_user(tab, n, kw.get("gains", base.gains))
    elif "controller" in kw and "gains" not in kw and kw["controller"] != base.gains.controller:
        kw["gains"] = default_gains(kw["controller"], n)
    if "bounds" in data:
        tab = _check_keys("bounds", data["bounds"], family("nsmc").gain_names(n))
        kw["bounds"] = tuple(validate_bounds(tab, n).items())
    return base.replace(**kw)


#: Fields that do not make a scenario "modified": its label, its default gains, and the
#: law's reaching and switching options (report names carry those).
_NOT_MODIFYING = ("name", "controller", "gains", "reaching", "switching")


def mark_modified(scn: Scenario, base: Scenario) -> Scenario:
    """``scn``, renamed ``"<name> (modified: horizon, arm)"`` when it still carries the name
    of ``base`` but differs from it in a field the digest covers (other than reaching and
    switching), so that no output calls a changed scenario by the unchanged one's name.

    An unmodified scenario is returned as it is (its name, :meth:`Scenario.to_dict` and
    :meth:`Scenario.digest` unchanged); the digest ignores the added label, so a scenario
    has the same digest whether it was changed by options or built in Python.

    >>> from armsmc.control.scenario import PAPER
    >>> mark_modified(PAPER.replace(horizon=2.0), PAPER).name
    'paper (modified: horizon)'
    """
    import re

    if scn.name != base.name:
        return scn
    now, before = scn.to_dict(), base.to_dict()
    changed = [k for k in (*now, *(k for k in before if k not in now))
               if k not in _NOT_MODIFYING and now.get(k) != before.get(k)]  # fmt: skip
    if not changed:
        return scn
    root, earlier = base.name, []
    m = re.fullmatch(_MODIFIED_RE, base.name)
    if m:
        root, earlier = m.group(1), m.group(2).split(", ")
    names = [*earlier, *(k for k in changed if k not in earlier)]
    return scn.replace(name=f"{root} (modified: {', '.join(names)})")


def scenario_differences(recorded: Scenario, now: Scenario) -> list[str]:
    """The fields the digests of ``recorded`` and ``now`` cover that differ, each with both
    values (``horizon (0.2 there, 0.3 here)``; a table's entries by dotted name,
    ``arm.M2``, ``reference.qd1``), for a refused replay. The controller and its default
    gains are not compared (nor does the digest cover them), the name without its
    ``(modified: …)`` label.

    >>> from armsmc.control.scenario import PAPER
    >>> scenario_differences(PAPER.replace(horizon=0.2), PAPER.replace(horizon=0.3))
    ['horizon (0.2 there, 0.3 here)']
    """
    from ..params import unmarked_name

    def flat(scn: Scenario) -> dict:
        d = scn.to_dict()
        for k in ("gains", "controller"):
            d.pop(k, None)
        d["name"] = unmarked_name(scn.name)
        out = {}
        for k, v in d.items():
            if isinstance(v, dict):
                out.update({f"{k}.{sub}": x for sub, x in v.items()})
            else:
                out[k] = v
        return out

    a, b = flat(recorded), flat(now)
    keys = [*a, *(k for k in b if k not in a)]
    missing = "(none)"
    return [
        f"{k} ({shorten(a.get(k, missing), 40)} there, {shorten(b.get(k, missing), 40)} here)"
        for k in keys
        if a.get(k, missing) != b.get(k, missing)
    ]


def load_scenario(path) -> Scenario:
    """Read a scenario TOML file (see ``examples/paper.toml``)."""
    import tomllib
    from pathlib import Path

    from ..errors import ConfigError

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read config {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"config {path} is not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset "
            f"{exc.start})"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config {path} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"config {path} is too deeply nested to be a scenario") from None
    return mark_modified(scenario_from_dict(data, root=path.parent), Scenario())
