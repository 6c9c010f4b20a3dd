"""The native references of ``armsmc bench`` (``benchmarks/paper_loop.c``, the hand-written
scalar C loop of the paper's closed loop; ``benchmarks/pinocchio_loop.cpp``, the UR5 loop in
Pinocchio's C++) give the J of the compiled rollout (1e-9)."""

from __future__ import annotations

import shutil
from importlib.resources import files

import pytest

from armsmc.control.scenario import PAPER, default_scenario, preset
from armsmc.experiments.arm_bench import heavy_plant
from armsmc.sim.simulate import rollout
from benchmarks import native


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                    reason="no C compiler")  # fmt: skip
@pytest.mark.parametrize("name", ["nsmc-egwo", "nsmc-gwo"])
def test_hand_written_c_loop_gives_our_J(tmp_path_factory, name):
    g = preset(name)
    ours = rollout(PAPER, g, backend="c").J
    r = native.paper_loop(tmp_path_factory.getbasetemp() / "native", 1, g.law_vector())
    assert r["J"] == pytest.approx(ours, rel=1e-9)
    assert r["median_ms"] > 0


@pytest.mark.slow  # the first build of Pinocchio's templates takes minutes
@pytest.mark.skipif(not native.pinocchio_available(), reason="needs g++, pin and its headers")
def test_pinocchio_cpp_loop_gives_our_J_on_the_ur5(tmp_path_factory):
    scn = heavy_plant(default_scenario("ur5"))
    ours = rollout(scn, scn.gains, backend="c").J
    urdf = str(files("armsmc") / "arms" / "ur5.urdf")
    r = native.pinocchio_loop(urdf, tmp_path_factory.getbasetemp() / "native", 1)
    assert r["J"] == pytest.approx(ours, rel=1e-9)
