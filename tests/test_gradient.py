"""Exact sensitivities of J (forward-mode AD through the RK4 steps, compiled) against
finite differences of the compiled rollout."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from armsmc.control.scenario import PAPER, Gains, preset
from armsmc.params import ArmParams
from armsmc.sim.simulate import load_sensitivities, rollout, rollout_grad

#: Gains near our tuned optimum (the surface is reached within a second), a smooth law.
TUNED = Gains("nsmc", 4.7, 1.5, 5.2, 1.4, 40.0, 0.5, 1.3)


def _richardson(scn, g: Gains, rel_h: float = 1e-3) -> np.ndarray:
    """Central differences extrapolated (error O(h⁴)) of the compiled rollout's J."""
    x = np.array(g.law_vector())
    out = []
    for i in range(len(x)):
        h = rel_h * max(1.0, abs(x[i]))

        def d(step, i=i):
            xp, xm = x.copy(), x.copy()
            xp[i] += step
            xm[i] -= step
            jp = rollout(scn, Gains.from_vector(g.controller, xp)).J
            jm = rollout(scn, Gains.from_vector(g.controller, xm)).J
            return (jp - jm) / (2 * step)

        out.append((4 * d(h / 2) - d(h)) / 3)
    return np.array(out)


@pytest.mark.parametrize(
    "scn, g",
    [
        (PAPER.replace(horizon=2.0, switching="tanh", phi=0.5), TUNED),
        # the general closed loop (a plant other than the nominal model) and another law
        (PAPER.replace(horizon=1.0, plant=ArmParams(M2=1.3)), preset("pd")),
    ],
    ids=["nsmc-tanh-nominal", "pd-mismatch"],
)
def test_gradient_matches_finite_differences(scn, g):
    res, grad = rollout_grad(scn, g)
    assert res.J == rollout(scn, g).J  # the same steps, bit for bit
    fd = _richardson(scn, g)
    scale = np.abs(fd).max()
    assert_allclose(grad, fd, rtol=1e-6, atol=1e-6 * scale)
    if g.controller == "pd":  # PD does not read Ks, gamma, mu
        assert np.all(grad[4:] == 0.0)


def test_gradient_library_is_compiled_cached_and_agrees_with_the_vm():
    scn = PAPER.replace(horizon=0.3, switching="tanh", phi=0.5, noise_std=1.0)
    lib = load_sensitivities(scn, "nsmc")
    assert lib.backend == "c" and lib.path.is_file()
    assert load_sensitivities(scn, "nsmc") is lib
    c = rollout_grad(scn, TUNED)[1]
    vm = rollout_grad(scn, TUNED, backend="vm")[1]
    assert_allclose(c, vm, rtol=1e-10, atol=1e-14)


def test_diverged_rollout_has_no_gradient():
    scn = PAPER.replace(horizon=0.01)
    res, grad = rollout_grad(scn, preset("nsmc"))  # Table 1's NSMC row: stiff, diverges
    assert res.diverged and np.isnan(grad).all()
