"""One export: its inputs, its files, the measured bounds, the manifest.

:func:`render` turns :class:`ExportInputs` (a scenario, gains, the precision and the
prefix) into the text of every file; :func:`export` measures the exported code against its
golden rows (compiled with the host's compiler), sets the tolerances of the golden test
from the measurement (double: the fixed ``1e-12``; float: 8 times the measured bound,
rounded up), and writes the files and ``manifest.json`` atomically. The manifest records
the inputs (the scenario, the gains, the result file's digest, the measurement) and the
digest of each file, so that ``armsmc export --check`` can render the export again from
them and compare (:mod:`armsmc.sim.export.check`).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from ... import __version__
from ...control.family import Gains
from ...control.scenario import Scenario
from ...errors import BuildError, ParameterError, check_choice
from ...io import write_files
from .emit import PRECISIONS, check_prefix, identifier
from .golden import Golden, golden_table
from .law import ExportLaw, arm_digest, export_law
from .readme import readme
from .render import Stamp, Tolerances, cmakelists, header, makefile, source
from .testc import test_source
from .toolchain import compiler_name, golden_run

#: The manifest's format.
FORMAT = "armsmc.export/1"
#: The float tolerances are this many times the measured bound, rounded up.
FLOAT_MARGIN = 8.0


@dataclass(frozen=True)
class ExportInputs:
    """What an export is made from."""

    scenario: Scenario
    gains: Gains
    precision: str = "double"
    prefix: str = "armsmc_ctrl"
    gains_file: dict | None = None

    def __post_init__(self) -> None:
        check_choice("precision", self.precision, list(PRECISIONS))
        check_prefix(self.prefix)
        if self.gains.n != self.scenario.n:
            raise ParameterError(
                f"gains are for {self.gains.n} joints; the scenario's arm has {self.scenario.n}"
            )


@dataclass(frozen=True)
class Rendered:
    """The files of an export (name → text) and what they were made of."""

    files: dict[str, str]
    law: ExportLaw
    golden: Golden
    tolerances: Tolerances
    measured: dict | None


def default_prefix(controller: str) -> str:
    """``armsmc_<controller>``."""
    return f"armsmc_{controller}"


def stamp(inp: ExportInputs) -> Stamp:
    """The version stamp of an export."""
    from ...models.arm import describe

    scn = inp.scenario
    d = describe(scn.arm.model)
    model = scn.arm.model if d.closed_form else identifier(d.name, "arm")
    return Stamp(__version__, model, arm_digest(scn), scn.digest(), inp.precision,
                 tuple(inp.gains.as_dict().items()))  # fmt: skip


def tolerances(precision: str, measured: dict | None) -> Tolerances:
    """The golden test's bounds: double ``1e-12`` each; float ``FLOAT_MARGIN`` times the
    measured bound, rounded up to one significant digit."""
    if precision == "double" or not measured:
        return Tolerances()

    def up(x: float) -> float:
        x = max(float(x) * FLOAT_MARGIN, 1e-7)
        e = math.floor(math.log10(x))
        return float(f"{math.ceil(x / 10**e - 1e-9)}e{e}")

    return Tolerances(up(measured["tau"]), up(measured["reference"]), up(measured["state"]))


def render(inp: ExportInputs, measured: dict | None = None, *, law=None, golden=None) -> Rendered:
    """Every file of the export but the manifest."""
    law = law or export_law(inp.scenario, inp.gains)
    golden = golden or golden_table(inp.scenario, inp.gains, law, inp.precision)
    P, st = inp.prefix, stamp(inp)
    tol = tolerances(inp.precision, measured)
    summary = inp.gains.family.summary
    files = {
        f"{P}.h": header(P, law, inp.precision, __version__),
        f"{P}.c": source(P, law, inp.precision, st),
        "golden.csv": golden.to_csv(),
        "test_golden.c": test_source(P, law, golden.columns, tol),
        "Makefile": makefile(P),
        "CMakeLists.txt": cmakelists(P),
        "README.md": readme(
            P, law, golden, st, tol, measured, tuple(inp.scenario.reference), summary
        ),  # fmt: skip
    }
    return Rendered(files, law, golden, tol, measured)


def measure(files: dict[str, str], prefix: str) -> dict:
    """The worst ``|Δx|/(1 + |x|)`` of the exported code over its golden rows (torque,
    reference, state), with every tolerance lifted; the compiler's name."""
    U = prefix.upper()
    lift = tuple(f"{U}_TOL_{k}=1e300" for k in ("TAU", "REF", "STATE"))
    run = golden_run(files, prefix, defines=lift)
    if run.worst is None:
        raise BuildError(f"the golden test did not run: {run.output.strip()[:800]}")
    from ..codegen import compiler

    tau, ref, state = run.worst
    return {"tau": tau, "reference": ref, "state": state, "compiler": compiler_name(compiler())}


def sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def manifest(inp: ExportInputs, rendered: Rendered) -> dict:
    """``manifest.json``: the inputs and the digest of every file."""
    scn = inp.scenario.replace(controller=inp.gains.controller, gains=inp.gains)
    return {
        "format": FORMAT,
        "armsmc_version": __version__,
        "casadi_version": ca.__version__,
        "prefix": inp.prefix,
        "precision": inp.precision,
        "controller": inp.gains.controller,
        "gains": inp.gains.as_dict(),
        "scenario": scn.to_dict(),
        "scenario_digest": scn.digest(),
        "arm_digest": arm_digest(scn),
        "gains_file": inp.gains_file,
        "measured": rendered.measured,
        "tolerances": vars(rendered.tolerances),
        "golden_rows": len(rendered.golden.rows),
        "files": {k: sha256(v) for k, v in rendered.files.items()},
    }


def build(inp: ExportInputs) -> tuple[Rendered, dict]:
    """Render, measure (with a host compiler; a double export without one is not measured,
    a float export needs one), render again with the tolerances: the files and the
    manifest."""
    first = render(inp)
    try:
        measured = measure(first.files, inp.prefix)
    except BuildError as exc:
        if inp.precision == "float":
            raise BuildError(
                f"a float export measures its error bound by compiling it: {exc}"
            ) from None
        measured = None
    if inp.precision == "double" and measured and measured["tau"] > Tolerances().tau:
        raise BuildError(
            f"the exported law differs from the compiled closed loop by {measured['tau']:.3g} "
            "(relative) on its golden rows; expected at most 1e-12"
        )
    rendered = render(inp, measured, law=first.law, golden=first.golden)
    return rendered, manifest(inp, rendered)


def export(inp: ExportInputs, out: str | Path) -> tuple[list[Path], Rendered, dict]:
    """Write the export of ``inp`` into the folder ``out`` (created; every file atomically,
    the manifest last)."""
    rendered, man = build(inp)
    written = write_files(out, rendered.files)
    written += write_files(out, {"manifest.json": json.dumps(man, indent=2) + "\n"})
    return written, rendered, man


def inputs_from_manifest(man: dict) -> ExportInputs:
    """The :class:`ExportInputs` a manifest records (one line if it is not one)."""
    from ...control.family import family
    from ...control.scenario_file import scenario_from_dict

    if not isinstance(man, dict) or man.get("format") != FORMAT:
        raise ParameterError(f"not an armsmc export manifest (format {FORMAT})")
    try:
        scn = scenario_from_dict(man["scenario"])
        gains = family(man["controller"]).from_record(man["gains"], scn.n)
        return ExportInputs(scn, gains, man["precision"], man["prefix"], man.get("gains_file"))
    except (KeyError, TypeError) as exc:
        raise ParameterError(f"the manifest lacks or mangles {exc}") from None
