"""The step count is an input of the compiled loop (memory does not grow with the horizon),
and any non-finite value in a step latches divergence."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from armsmc.cli.main import main
from armsmc.control.scenario import PAPER, preset
from armsmc.sim.simulate import rollout, simulate

from .conftest import ROOT


@pytest.mark.parametrize("expr", ["sqrt(0.5-t)", "1/(t-0.5)"])
@pytest.mark.parametrize("limit", [None, (50.0, 50.0)])
def test_non_finite_reference_latches_divergence(expr, limit):
    """A reference that turns NaN or infinite at t = 0.5 s: with a torque limit the clip used
    to turn the NaN torque into a finite one (J = nan or inf, 'not diverged'); now the step
    latches, J is inf and the diagnosis names the reference."""
    scn = PAPER.replace(horizon=1.0, reference=(expr, "0"), torque_limit=limit)
    r = rollout(scn, preset("nsmc-egwo"))
    assert r.diverged and r.J == math.inf
    assert 0.49 <= r.t_diverged <= 0.5 + 1e-12
    sim = simulate(scn, preset("nsmc-egwo"))
    assert sim.diverged and sim.J == math.inf and sim.t_diverged == r.t_diverged
    assert "reference" in sim.diagnosis
    assert np.isnan(sim.q[-1]).all()


def test_nan_torque_alone_latches(tmp_path, capsys):
    """The command of the report: J = nan and diverged = false before; now inf and true."""
    cfg = tmp_path / "r.toml"
    cfg.write_text('[reference]\nqd1 = "sqrt(0.5-t)"\n')
    rc = main(["simulate", "--config", str(cfg), "--horizon", "1", "--preset", "nsmc-egwo",
               "--torque-limit", "50", "--json"])  # fmt: skip
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["J"] == "inf" and out["diverged"] is True


def test_finite_runs_are_not_latched():
    """The latch does not fire on ordinary runs (torque limit active, noise)."""
    scn = PAPER.replace(horizon=1.0, torque_limit=(50.0, 50.0), noise_std=2.0)
    r = rollout(scn, preset("nsmc-egwo"))
    assert not r.diverged and math.isfinite(r.J)


def test_peak_memory_of_a_long_rollout_is_small(tmp_path):
    """2·10⁶ steps (the most a scenario allows) with no trajectory kept: peak RSS of the
    Python process below 300 MB and within 150 MB of a 10³-step rollout (the step count is
    an input: only the disturbance input grows, 24 bytes a step). It was 7 GB when the
    horizon was written into the source. Measured as ``VmHWM`` of fresh processes (the peak
    since ``exec``: ``ru_maxrss`` would count the forked pytest process; the compiler is a
    child, not counted), after a first process has filled the cache (a cold SymPy
    derivation alone peaks near 500 MB)."""
    code = textwrap.dedent(
        """
        import resource, sys
        from armsmc.control.scenario import PAPER, preset
        from armsmc.sim.simulate import rollout
        from armsmc.sim.simulate import library
        scn = PAPER.replace(horizon=float(sys.argv[1]))
        r = rollout(scn, preset("pd"))
        assert r.J > 0
        # VmHWM: this process's peak since exec (ru_maxrss would include the forked parent)
        hwm = [ln for ln in open("/proc/self/status") if ln.startswith("VmHWM:")]
        kb = int(hwm[0].split()[1]) if hwm else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print(library(scn, "pd").backend, kb)
        """
    )

    import os
    import shutil
    import tempfile

    # A cache of its own, warmed here, outside pytest's temporary folders (which another
    # pytest session on the machine may prune while this one runs).
    cache = tempfile.mkdtemp(prefix="armsmc-memtest-")
    env = {**os.environ, "ARMSMC_CACHE": cache}

    def peak_mb(horizon: str) -> float:
        out = subprocess.run([sys.executable, "-c", code, horizon], capture_output=True,
                             text=True, cwd=ROOT, check=True, env=env)  # fmt: skip
        backend, kb = out.stdout.split()[-2:]
        assert backend == "c", f"the compiled library did not load: {out.stderr[-500:]}"
        return int(kb) / 1024

    try:
        peak_mb("0.01")  # fills the cache (model, compiled library)
        short, long = peak_mb("1"), peak_mb("2000")
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    assert long < 300, f"peak RSS {long:.0f} MB at 2e6 steps"
    assert long - short < 150, f"{short:.0f} MB at 1e3 steps, {long:.0f} MB at 2e6"
