"""The ``armsmc`` command line.

Exit codes: 0 success, 1 a check that failed (``--check``, ``audit --strict``), 2 bad input
(one line on stderr, no traceback; ``--debug`` shows it).
"""

from __future__ import annotations

import argparse
import json
import sys
import traceback
from collections.abc import Callable
from pathlib import Path

from . import __version__
from .errors import ArmsmcError
from .io import jsonable as _jsonable
from .io import output_file, output_folder

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class UsageError(ArmsmcError, ValueError):
    """Bad command-line usage."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad usage as one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{message} (see '{self.prog} --help')")


def emit_json(obj: object) -> None:
    """Print one JSON object on stdout (non-finite floats as null-safe strings)."""
    print(json.dumps(_jsonable(obj), indent=2, allow_nan=False))


# --------------------------------------------------------------------------- derive


def _add_derive(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "derive",
        help="derive the arm's equations of motion and write symbolic/",
        description="Derive B, C, G from the Lagrangian with SymPy, compare them with the "
        "paper's Appendix A term by term, and write symbolic/arm2dof.{json,md}.",
    )
    p.add_argument("--out", type=output_folder, default=Path("symbolic"), help="output folder")
    p.add_argument(
        "--check",
        action="store_true",
        help="write nothing; exit 1 if the files in --out differ from a fresh derivation",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_derive)


def _cmd_derive(args: argparse.Namespace) -> int:
    from . import model

    rows = model.compare_appendix_a()
    mismatches = [r for r in rows if not r["matches"]]
    if args.check:
        stale = model.check_symbolic(args.out)
        result = {"check": "stale" if stale else "fresh", "stale": stale, "out": args.out}
        if args.json:
            emit_json(result)
        elif stale:
            print(
                f"stale: {', '.join(stale)} in {args.out} differ from a fresh derivation; "
                "run 'armsmc derive' and commit the result",
                file=sys.stderr,
            )
        else:
            print(f"fresh: {args.out} matches a fresh derivation")
        return EXIT_CHECK_FAILED if stale else EXIT_OK

    written = model.write_symbolic(args.out)
    if args.json:
        emit_json({"written": written, "appendix_a": rows, "mismatches": mismatches})
        return EXIT_OK
    print("Appendix A of the paper, term by term against the Euler–Lagrange derivation:")
    for r in rows:
        mark = "matches" if r["matches"] else "DIFFERS"
        print(f"  {r['term']:<7} {mark}")
        if not r["matches"]:
            print(f"      derived : {r['derived']}")
            print(f"      printed : {r['printed']}")
            print(f"      derived - printed = {r['difference']}")
    print(f"{len(rows) - len(mismatches)} of {len(rows)} terms match.")
    for path in written:
        print(f"wrote {path}")
    return EXIT_OK


# --------------------------------------------------------------------------- scenario options


def add_scenario_args(p: argparse.ArgumentParser, *, gains: bool = True) -> None:
    """Options shared by every command that runs the closed loop."""
    g = p.add_argument_group("scenario")
    g.add_argument("--config", type=Path, help="scenario TOML file (default: the paper's)")
    if gains:
        g.add_argument(
            "--preset",
            help="gains of a preset: pd, smc, pdsmc, nsmc, nsmc-gwo, nsmc-egwo (Table 1), ctlqr",
        )
        g.add_argument("--controller", help="pd, smc, pdsmc, nsmc or ctlqr (with --gains)")
        g.add_argument(
            "--gains",
            help="gains as name=value pairs, e.g. kp1=200,kd1=30 (smc: lam1,lam2,Ks; "
            "ctlqr: qe,qv,r)",
        )
        g.add_argument("--gains-file", type=Path, help="result.json of 'armsmc tune' to replay")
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
    g.add_argument("--torque-limit", type=float, help="per-joint |tau| limit [N m]")
    g.add_argument("--backend", default="auto", help="auto (default), c or vm")


def _parse_pairs(text: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        name, sep, val = item.partition("=")
        if not sep:
            raise UsageError(f"--gains: expected name=value, got {item!r}")
        try:
            out[name.strip()] = float(val)
        except ValueError:
            raise UsageError(f"--gains: {name.strip()} needs a number; got {val!r}") from None
    return out


def read_gains_file(path: Path) -> tuple[str, dict[str, float], dict]:
    """``(controller, gains, whole JSON)`` from a ``result.json`` of ``armsmc tune``."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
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
    if not isinstance(data, dict) or not isinstance(data.get("gains"), dict):
        raise UsageError(f"--gains-file: {path} has no 'gains' table")
    return str(data.get("controller", "nsmc")), data["gains"], data


def _check_gains_file(path: Path, data: dict, scn, any_scenario: bool) -> None:
    """Reject gains tuned on another scenario (unless allowed) or by another version."""
    made_by = data.get("version") or data.get("armsmc_version")
    if made_by is not None and str(made_by).split(".")[:2] != __version__.split(".")[:2]:
        raise UsageError(
            f"--gains-file {path} was written by armsmc {made_by}; this is armsmc "
            f"{__version__} (re-run 'armsmc tune' with this version)"
        )
    digest = data.get("scenario_digest")
    if digest is not None and digest != scn.digest() and not any_scenario:
        raise UsageError(
            f"--gains-file {path} was tuned on another scenario (digest {digest}, this run "
            f"{scn.digest()}); give the same --config/options, or --any-scenario to replay anyway"
        )


def scenario_from_args(args: argparse.Namespace):
    """``(Scenario, Gains)`` from the options of :func:`add_scenario_args`."""
    from .params import PAPER, Gains, load_scenario, preset, scenario_from_dict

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
        scn = PAPER
    changes = {}
    for opt, fld in (("reaching", "reaching"), ("switching", "switching"), ("phi", "phi"),
                     ("noise_std", "noise_std"), ("noise_seed", "seed"), ("dt", "dt"),
                     ("horizon", "horizon")):  # fmt: skip
        v = getattr(args, opt, None)
        if v is not None:
            changes[fld] = v
    if getattr(args, "torque_limit", None) is not None:
        changes["torque_limit"] = (args.torque_limit, args.torque_limit)
    if changes:
        scn = scn.replace(**changes)
    gains = scn.gains
    if hasattr(args, "preset"):
        chosen = [o for o in ("preset", "gains_file") if getattr(args, o, None)]
        if len(chosen) > 1:
            raise UsageError("give at most one of --preset and --gains-file")
        if args.preset:
            gains = preset(args.preset)
            if args.controller and args.controller != gains.controller:
                raise UsageError(
                    f"--preset {args.preset} is a {gains.controller} preset; "
                    f"it cannot be used with --controller {args.controller}"
                )
        elif gains_file is not None:
            ctrl, values, data = gains_file
            _check_gains_file(args.gains_file, data, scn, args.any_scenario)
            gains = Gains.from_user(ctrl, values)
        controller = args.controller or gains.controller
        if args.gains:
            gains = Gains.from_user(controller, _parse_pairs(args.gains), gains)
        elif controller != gains.controller:
            gains = Gains.from_user(controller, {})
    if gains.controller != scn.controller:
        scn = scn.replace(controller=gains.controller)
    return scn, gains


# --------------------------------------------------------------------------- codegen


def _add_codegen(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "codegen",
        help="generate C for the paper scenario into generated/",
        description="Generate C (CasADi) for the model, the laws, one RK4 step and the "
        "N-step rollout of the paper scenario, and write it to generated/.",
    )
    p.add_argument("--out", type=output_folder, default=Path("generated"), help="output folder")
    p.add_argument("--check", action="store_true", help="exit 1 if --out is stale")
    p.add_argument("--compile", action="store_true", help="also compile into the cache")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_codegen)


def _cmd_codegen(args: argparse.Namespace) -> int:
    from . import codegen

    if args.check:
        stale = codegen.check_generated(args.out)
        if args.json:
            emit_json({"check": "stale" if stale else "fresh", "stale": stale})
        elif stale:
            print(
                f"stale: {', '.join(stale)} in {args.out} differ from fresh code generation; "
                "run 'armsmc codegen' and commit the result",
                file=sys.stderr,
            )
        else:
            print(f"fresh: {args.out} matches fresh code generation")
        return EXIT_CHECK_FAILED if stale else EXIT_OK
    written = codegen.write_generated(args.out)
    libs = []
    if args.compile:
        for key in codegen.paper_keys():
            lib = codegen.load(key, "c")
            libs.append(str(lib.path))
    if args.json:
        emit_json({"written": written, "compiled": libs})
    else:
        for path in written:
            print(f"wrote {path}")
        for lib in libs:
            print(f"compiled {lib}")
    return EXIT_OK


# --------------------------------------------------------------------------- simulate


def _add_simulate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate one controller on a scenario",
        description="Simulate a controller (a preset, --controller with --gains, or a "
        "--gains-file) through the compiled rollout and report the objective of eq. 27.",
    )
    add_scenario_args(p)
    p.add_argument("--out", type=output_file, help="write the trajectory as CSV")
    p.add_argument("--plot", type=output_file, help="write tracking/error/torque as PNG")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_simulate)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from .simulate import simulate

    scn, gains = scenario_from_args(args)
    res = simulate(scn, gains, backend=args.backend)
    if args.out:
        res.to_csv(args.out)
    if args.plot:
        res.plot(args.plot)
    summary = res.summary()
    if args.json:
        emit_json(summary)
        return EXIT_OK
    print(f"{gains.controller} on scenario '{scn.name}' (T = {scn.horizon:g} s, "
          f"dt = {scn.dt:g} s, backend {res.backend})")  # fmt: skip
    print("  gains: " + ", ".join(f"{k}={v:g}" for k, v in gains.as_dict().items()))
    if res.diverged:
        print(f"  J = inf — {res.diagnosis}")
    else:
        print(f"  J = {res.J:.10g}   ISE = {res.ise[0]:.6g}, {res.ise[1]:.6g}")
    for f in (args.out, args.plot):
        if f:
            print(f"  wrote {f}")
    return EXIT_OK


# --------------------------------------------------------------------------- main

#: Subcommands defined here, each registered by one ``_add_*`` function.
_SUBCOMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_derive,
    _add_codegen,
    _add_simulate,
]

#: Subcommands owned by a pipeline module: ``armsmc.<module>.register_cli(sub)`` adds the
#: parser and sets ``func``; it may use :func:`add_scenario_args`, :func:`scenario_from_args`
#: and :func:`emit_json` from here.
_MODULE_COMMANDS = ("audit", "tune", "campaign", "reproduce", "bench")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (exposed for tests and documentation)."""
    parser = _Parser(
        prog="armsmc",
        description="Derive, verify and tune sliding-mode controllers for a 2-DOF robot arm.",
    )
    parser.add_argument("--version", action="version", version=f"armsmc {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for add in _SUBCOMMANDS:
        add(sub)
    import importlib

    for name in _MODULE_COMMANDS:
        try:
            mod = importlib.import_module(f"armsmc.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"armsmc.{name}":
                raise
            continue  # not written yet
        mod.register_cli(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``armsmc`` console script; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    if debug:  # accepted anywhere on the line, before or after the subcommand
        argv = [a for a in argv if a != "--debug"]
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help()
            return EXIT_BAD_INPUT
        return int(args.func(args) or 0)
    except ArmsmcError as exc:
        if debug:
            traceback.print_exc()
        print(f"armsmc: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        # Unreadable or unwritable paths.
        if debug:
            traceback.print_exc()
        print(f"armsmc: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("armsmc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
