"""The scenario options every closed-loop command shares, and replaying gains from result files."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .. import __version__
from ..control.registry import CONTROLLERS
from ..errors import ArmsmcError, shorten
from .common import ARM_HELP, UsageError, add_arm_args, arm_from_args


def add_scenario_args(p: argparse.ArgumentParser, *, gains: bool = True) -> None:
    """Options shared by every command that runs the closed loop."""
    g = p.add_argument_group("scenario")
    g.add_argument(
        "--config",
        type=Path,
        help="scenario TOML file (default: the arm's default scenario, the paper's for the "
        "paper's arm)",
    )
    add_arm_args(
        g,
        help=ARM_HELP + ", on its default scenario; with --config the file's "
        "[arm] model must agree",
    )
    if gains:
        g.add_argument(
            "--preset",
            help="gains of a preset, per joint of the arm: pd, smc, pdsmc, nsmc, ctlqr; on the "
            "paper's arm also nsmc-gwo, nsmc-egwo (Table 1)",
        )
        g.add_argument(
            "--controller", help=f"{', '.join(CONTROLLERS)} (with --gains; README 'Tuning')"
        )
        g.add_argument(
            "--gains",
            help="gains as name=value pairs, one per joint where they are per joint, e.g. "
            "kp1=200,kd1=30 (nsmc: kp1 … kpn, kd1 … kdn, Ks, gamma, mu; smc: lam1 … lamn, Ks; "
            "ctlqr: qe,qv,r)",
        )
        g.add_argument(
            "--gains-file",
            type=Path,
            help="replay the gains of a result file: result.json of 'armsmc tune'; "
            "results.json#RUN of 'armsmc reproduce' (e.g. #nsmc-egwo-ours); summary.json of "
            "'armsmc campaign' (its best run; #OPTIMIZER for a group's best)",
        )
        g.add_argument(
            "--any-scenario",
            action="store_true",
            help="replay a --gains-file on a scenario other than the one it was tuned on",
        )
    g.add_argument("--reaching", help="decoupled (default), torque or paper (eq. 22 as printed)")
    g.add_argument("--switching", help="sign (default), sat or tanh")
    g.add_argument("--phi", type=float, help="boundary layer of sat/tanh (default 0.05)")
    g.add_argument("--noise-std", type=float, help="sigma of the disturbance d (eq. 29: 2)")
    g.add_argument("--noise-seed", type=int, help="seed of the disturbance generator")
    g.add_argument("--dt", type=float, help="RK4 step [s] (default 0.001)")
    g.add_argument("--horizon", type=float, help="T [s] (default 10)")
    g.add_argument(
        "--control-period",
        type=float,
        metavar="T",
        help="a sampled-data controller: the law evaluated every T seconds (a whole multiple "
        "of --dt) from the state then, its torque held in between (default: the law at every "
        "integration stage, a continuous-time controller)",
    )
    g.add_argument(
        "--torque-limit",
        help="|tau| limit [N m]: one number for every joint or one per joint, e.g. 50,80",
    )
    g.add_argument(
        "--arm-param",
        metavar="NAME=VALUE,...",
        help="the controller's nominal model ([arm]) by the arm's own parameter names: "
        "M1 … Mn, L1 … Ln, g for the paper's and the planar arms (e.g. M2=2.5,L1=1.5), "
        "m1 … mn, g for a URDF arm, an arm file's [parameters], m_payload with a [payload]; "
        "the simulated plant follows it unless --plant-param or [plant] sets it",
    )
    g.add_argument(
        "--plant-param",
        metavar="NAME=VALUE,...",
        help="the simulated plant only ([plant]), by the same names as --arm-param (e.g. "
        "M2=2.5, or m6=0.6879 on the UR5): the plant is the nominal arm with these values "
        "(model mismatch)",
    )
    g.add_argument(
        "--reference",
        metavar="QD1;QD2;...",
        help="q_d(t) per joint, one expression in t per joint separated by ';', e.g. "
        "'sin(t); 0.5*cos(t)'",
    )
    g.add_argument(
        "--q0",
        metavar="Q1,...,QN",
        help="initial joint positions [rad, m for a prismatic joint], one per joint of the "
        "arm, e.g. pi,-pi on the paper's arm",
    )
    g.add_argument(
        "--dq0",
        metavar="V1,...,VN",
        help="initial joint velocities [rad/s, m/s], one per joint of the arm, e.g. 0,0",
    )
    g.add_argument("--backend", default="auto", help="auto (default), c or vm")


def _parse_pairs(text: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        name, sep, val = item.partition("=")
        if not sep:
            raise UsageError(f"--gains: expected name=value, got {shorten(item)}")
        try:
            out[name.strip()] = float(val)
        except ValueError:
            raise UsageError(
                f"--gains: {shorten(name.strip(), quote=False)} needs a number; got {shorten(val)}"
            ) from None
    return out


def _numbers(opt: str, text: str, counts: tuple[int, ...], *, constants: bool = False):
    """Comma-separated numbers of ``opt`` (``pi``-style constants when ``constants``)."""
    from ..control.scenario_file import _constant

    items = [t.strip() for t in text.split(",")]
    want = " or ".join(map(str, counts))
    if len(items) not in counts or not all(items):
        raise UsageError(
            f"{opt} needs {want} comma-separated value{'s' if counts[-1] > 1 else ''} (one "
            f"per joint); got {text!r}"
        )
    out = []
    for i, item in enumerate(items):
        try:
            out.append(float(item))
            continue
        except ValueError:
            pass
        if not constants:
            raise UsageError(f"{opt}: value {i + 1} needs a number; got {item!r}")
        try:
            out.append(_constant(f"{opt}[{i}]", item))
        except ArmsmcError as exc:
            raise UsageError(f"{opt}: {exc}") from None
    return tuple(out)


def _arm_params(opt: str, text: str, start):
    """``start`` (an ArmParams) with the ``NAME=VALUE`` pairs of ``opt`` applied."""
    from ..errors import closest
    from ..params import ArmParams

    names = start.names()
    values: dict[str, float] = {}
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        name, sep, val = item.partition("=")
        name = name.strip()
        if not sep:
            raise UsageError(f"{opt}: expected NAME=VALUE, got {item!r}")
        if name not in names:
            raise UsageError(
                f"{opt}: {name!r} is not an arm parameter{closest(name, names)}; "
                f"allowed: {', '.join(names)}"
            )
        try:
            values[name] = float(val)
        except ValueError:
            raise UsageError(f"{opt}: {name} needs a number; got {val!r}") from None
    if not values:
        raise UsageError(f"{opt}: expected NAME=VALUE pairs, e.g. M2=2.5; got {text!r}")
    try:
        return ArmParams(start.model, **{**start.as_dict(), **values})
    except ArmsmcError as exc:
        raise UsageError(f"{opt}: {exc}") from None


def _scenario_option_changes(args: argparse.Namespace, scn) -> dict:
    """The Scenario fields set by the arm, plant, reference and initial-state options."""
    changes: dict = {}
    n = scn.n
    tl = getattr(args, "torque_limit", None)
    if tl is not None:
        lim = _numbers("--torque-limit", tl, (1, n) if n > 1 else (1,))
        changes["torque_limit"] = lim * n if len(lim) == 1 else lim
    arm = scn.arm
    if getattr(args, "arm_param", None) is not None:
        arm = changes["arm"] = _arm_params("--arm-param", args.arm_param, scn.arm)
    if getattr(args, "plant_param", None) is not None:
        start = scn.plant if scn.plant is not None else arm
        changes["plant"] = _arm_params("--plant-param", args.plant_param, start)
    if getattr(args, "reference", None) is not None:
        parts = [p.strip() for p in args.reference.split(";")]
        if len(parts) != n or not all(parts):
            raise UsageError(
                f"--reference needs {n} expressions in t separated by ';' (one per joint), "
                f"e.g. '{'; '.join(['sin(t)'] * n)}'; got {shorten(args.reference)}"
            )
        changes["reference"] = tuple(parts)
    for opt, fld in (("q0", "q0"), ("dq0", "dq0")):
        v = getattr(args, opt, None)
        if v is not None:
            changes[fld] = _numbers(f"--{opt}", v, (n,), constants=True)
    return changes


def read_gains_file(path: Path) -> tuple[str, dict[str, float], dict]:
    """``(controller, gains, replay data)`` from any result file that holds gains.

    - ``result.json`` of ``armsmc tune``: its gains;
    - ``results.json`` of ``armsmc reproduce``: one run, chosen as ``FILE#RUN``
      (e.g. ``results.json#nsmc-egwo-ours``);
    - ``summary.json`` of ``armsmc campaign``: the best run of all, or of one group as
      ``FILE#OPTIMIZER`` or ``FILE#VARIANT/OPTIMIZER``.

    The replay data carries the scenario the gains were found on (``scenario``,
    ``scenario_digest``) and the armsmc version that wrote them.
    """
    path = Path(path)
    pick = None
    if not path.exists() and "#" in path.name:
        name, _, pick = str(path).rpartition("#")
        path = Path(name)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise UsageError(f"--gains-file: cannot read {path}: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise UsageError(f"--gains-file: {path} is not JSON ({exc.msg})") from None
    except UnicodeDecodeError as exc:
        raise UsageError(
            f"--gains-file: {path} is not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at "
            f"offset {exc.start})"
        ) from None
    except RecursionError:
        raise UsageError(f"--gains-file: {path} is too deeply nested to be a result") from None
    if isinstance(data, dict) and isinstance(data.get("runs"), dict) and "inputs" in data:
        return _gains_from_reproduce(path, data, pick)
    if isinstance(data, dict) and isinstance(data.get("results"), dict) and "inputs" in data:
        return _gains_from_campaign(path, data, pick)
    if not isinstance(data, dict) or not isinstance(data.get("gains"), dict):
        raise UsageError(
            f"--gains-file: {path} has no 'gains' table (expected the result.json of 'armsmc "
            "tune', the results.json of 'armsmc reproduce' or the summary.json of 'armsmc "
            "campaign')"
        )
    if pick is not None:
        raise UsageError(f"--gains-file: {path} holds one result; drop '#{pick}'")
    return str(data.get("controller", "nsmc")), data["gains"], data


def _pick(path: Path, pick: str | None, names: list[str], what: str) -> str:
    from ..errors import closest

    if pick is None:
        raise UsageError(
            f"--gains-file: {path} holds several {what}s; choose one as {path}#NAME, one of: "
            f"{', '.join(names)}"
        )
    if pick not in names:
        raise UsageError(
            f"--gains-file: {path} has no {what} {pick!r}{closest(pick, names)}; available: "
            f"{', '.join(names)}"
        )
    return pick


def _replay(controller: str, gains: dict, scenario: dict, version, where: str) -> tuple:
    from ..control.scenario_file import scenario_from_dict

    try:
        digest = scenario_from_dict(scenario).digest()
    except ArmsmcError as exc:
        raise UsageError(f"--gains-file {where}: its scenario: {exc}") from None
    data = {"controller": controller, "gains": gains, "scenario": scenario,
            "scenario_digest": digest, "armsmc_version": version}  # fmt: skip
    return controller, gains, data


def _gains_from_reproduce(path: Path, data: dict, pick: str | None) -> tuple:
    """One run of ``armsmc reproduce``'s results.json, on the scenario it ran on."""
    runs = {k: v for k, v in data["runs"].items() if isinstance(v, dict) and "gains" in v}
    name = _pick(path, pick, list(runs), "run")
    run, inputs = runs[name], data["inputs"]
    scenario = dict(inputs["scenario"])
    if run.get("dt") is not None:
        scenario["dt"] = run["dt"]  # e.g. nsmc-dt1e-4 ran at a finer step
    return _replay(run["controller"], run["gains"], scenario, inputs.get("armsmc_version"),
                   f"{path}#{name}")  # fmt: skip


def _gains_from_campaign(path: Path, data: dict, pick: str | None) -> tuple:
    """The best run of an ``armsmc campaign`` (of all, or of one group)."""
    from ..experiments.campaign import CampaignSpec

    groups = [g for g in data["results"].get("groups", []) if g.get("best_run")]
    variants = {g["variant"] for g in groups}
    label = {(f"{g['variant']}/" if len(variants) > 1 else "") + g["optimizer"]: g
             for g in groups}  # fmt: skip
    label.update({f"{g['variant']}/{g['optimizer']}": g for g in groups})
    if not groups:
        raise UsageError(f"--gains-file: {path} holds no finished run")
    if pick is None:
        group = min(groups, key=lambda g: float(g["best_run"]["J"]))
    else:
        group = label[_pick(path, pick, list(label), "group")]
    try:
        spec = CampaignSpec.from_dict(data["inputs"]["spec"])
        scenario = spec.variant_scenario(group["variant"]).to_dict()
    except (ArmsmcError, KeyError, TypeError) as exc:
        raise UsageError(f"--gains-file {path}: its campaign spec: {exc}") from None
    return _replay("nsmc", group["best_run"]["gains"], scenario,
                   data["inputs"].get("armsmc_version"), str(path))  # fmt: skip


def _check_gains_file(path: Path, data: dict, scn, any_scenario: bool) -> None:
    """Reject gains tuned on another scenario (unless allowed) or by another version."""
    made_by = data.get("version") or data.get("armsmc_version")
    if made_by is not None and str(made_by).split(".")[:2] != __version__.split(".")[:2]:
        raise UsageError(
            f"--gains-file {path} was written by armsmc {made_by}; this is armsmc "
            f"{__version__} (re-run 'armsmc tune' with this version)"
        )
    digest, recorded = data.get("scenario_digest"), None
    if isinstance(data.get("scenario"), dict):
        # Recomputed from the recorded scenario: digests are taken over the canonical text
        # of the references (armsmc.expr.canonical), and a 0.1 file recorded the text as
        # the user wrote it, so its own digest may differ for the same scenario.
        from ..control.scenario_file import scenario_from_dict

        try:
            recorded = scenario_from_dict(data["scenario"])
            digest = recorded.digest()
        except ArmsmcError:
            pass  # keep the recorded digest: the scenario no longer builds (another arm file)
    if digest is not None and digest != scn.digest() and not any_scenario:
        from ..control.scenario_file import scenario_differences

        diff = scenario_differences(recorded, scn) if recorded is not None else []
        what = (f"{', '.join(diff[:6])}{f' and {len(diff) - 6} more' if len(diff) > 6 else ''}"
                f" differ{'s' if len(diff) == 1 else ''}") if diff else (
                f"digest {digest}, this run {scn.digest()}")  # fmt: skip
        raise UsageError(
            f"--gains-file {path} was tuned on another scenario: {what}; give the same "
            "--config/options, or --any-scenario to replay anyway"
        )


def scenario_from_args(args: argparse.Namespace):
    """``(Scenario, Gains)`` from the options of :func:`add_scenario_args`."""
    from ..control.family import family
    from ..control.scenario import OVERRIDES, default_scenario, override_changes, preset
    from ..control.scenario_file import load_scenario, mark_modified, scenario_from_dict

    gains_file = None
    if getattr(args, "gains_file", None) and not getattr(args, "preset", None):
        gains_file = read_gains_file(args.gains_file)
    if args.config:
        scn = load_scenario(args.config)
    elif gains_file is not None and isinstance(gains_file[2].get("scenario"), dict):
        # Replay on the scenario the gains were tuned on, unless told otherwise.
        try:
            scn = scenario_from_dict(gains_file[2]["scenario"])
        except ArmsmcError as exc:
            raise UsageError(f"--gains-file {args.gains_file}: its scenario: {exc}") from None
    else:
        scn = default_scenario(arm_from_args(args) or "paper")
    arm = arm_from_args(args)
    if arm is not None:
        if scn.arm.model != arm:
            raise UsageError(
                f"--arm {arm} disagrees with the scenario's arm {scn.arm.model} "
                f"({'--config' if args.config else '--gains-file'}); give one of them"
            )
    # The simple options are the overrides every channel shares (scenario.OVERRIDES).
    simple = {k: getattr(args, k) for k in OVERRIDES
              if k != "torque_limit" and getattr(args, k, None) is not None}  # fmt: skip
    changes = override_changes(scn, simple)
    changes.update(_scenario_option_changes(args, scn))
    if changes:
        base = scn
        try:
            scn = scn.replace(**changes)
        except ArmsmcError as exc:
            for fld in ("reference", "torque_limit"):  # name the option, not the field
                if fld in changes and f"{fld}" in str(exc):
                    raise UsageError(f"--{fld.replace('_', '-')}: {exc}") from None
            raise
        scn = mark_modified(scn, base)
    gains = scn.gains
    if hasattr(args, "preset"):
        chosen = [o for o in ("preset", "gains_file") if getattr(args, o, None)]
        if len(chosen) > 1:
            raise UsageError("give at most one of --preset and --gains-file")
        if args.preset:
            gains = preset(args.preset, scn.n)
            if args.controller and args.controller != gains.controller:
                raise UsageError(
                    f"--preset {args.preset} is a {gains.controller} preset; "
                    f"it cannot be used with --controller {shorten(args.controller, quote=False)}"
                )
        elif gains_file is not None:
            ctrl, values, data = gains_file
            _check_gains_file(args.gains_file, data, scn, args.any_scenario)
            try:  # its own names, or the compiled vector armsmc 0.1 recorded
                gains = family(ctrl).from_record(values, scn.n)
            except (ArmsmcError, TypeError, ValueError) as exc:
                raise UsageError(f"--gains-file {args.gains_file}: {exc}") from None
        controller = args.controller or gains.controller
        if args.gains:
            gains = family(controller).from_user(_parse_pairs(args.gains), scn.n, gains)
        elif controller != gains.controller:
            gains = family(controller).from_user({}, scn.n)
    if gains.controller != scn.controller:
        scn = scn.replace(controller=gains.controller)
    return scn, gains
