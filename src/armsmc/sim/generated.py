"""The committed generated C (``generated/``, ``armsmc codegen``): the paper scenario's
libraries and their manifest, written and checked for freshness."""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca

from ..control.laws import LawSpec
from ..io import stale_files, write_files
from .build import _sha256
from .codegen import _FUNCTION_NAMES, DRIVER_FUNCTIONS, BuildKey, _version, generate_source


def paper_keys(scn=None) -> list[BuildKey]:
    """The libraries of a scenario (default the paper's, committed under ``generated/``):
    its three laws, each in its general form (any plant, torque limits) and, where it
    exists, in the specialised form the scenario's rollouts run (plant = nominal model, no
    limit; see :meth:`LawSpec.for_rollout`)."""
    from ..control.scenario import PAPER

    scn = PAPER if scn is None else scn
    keys = []
    for c in ("nsmc", "pd", "ctlqr"):
        general = LawSpec.for_scenario(scn, c)
        fast = LawSpec.for_rollout(scn, c)
        keys += [BuildKey(s) for s in dict.fromkeys([general, fast])]
    return keys


def render_generated(scn=None) -> dict[str, str]:
    """File name → text of everything ``armsmc codegen`` writes for ``scn`` (default the
    paper scenario, into ``generated/``; another arm's files are named by its tag)."""
    files: dict[str, str] = {}
    manifest = {"generator": f"armsmc codegen {_version()} (casadi {ca.__version__})",
                "libraries": []}  # fmt: skip
    paper = scn is None or scn.arm.model == "paper"
    for key in paper_keys(scn):
        src = generate_source(key)
        fname = f"paper_{key.spec.tag}.c" if paper else f"{key.spec.tag}.c"
        files[fname] = src
        manifest["libraries"].append(
            {
                "file": fname,
                "law": key.spec.law,
                "reaching": key.spec.reaching,
                "switching": key.spec.switching,
                "nominal_plant": key.spec.nominal_plant,
                "reference": list(key.spec.reference),
                "functions": list(_FUNCTION_NAMES) + list(DRIVER_FUNCTIONS),
                "sha256": _sha256(src.encode()),
            }
        )
    files["MANIFEST.json"] = json.dumps(manifest, indent=2) + "\n"
    return files


def write_generated(outdir: Path, scn=None) -> list[Path]:
    """Write :func:`render_generated` of ``scn`` under ``outdir`` (atomically)."""
    return write_files(outdir, render_generated(scn))


def check_generated(outdir: Path, scn=None) -> list[str]:
    """Names of files under ``outdir`` that differ from fresh code generation."""
    fresh = render_generated(scn)
    stale = stale_files(outdir, fresh)
    if outdir.is_dir():
        stale += sorted(p.name for p in outdir.glob("*.c") if p.name not in fresh)
    return stale
