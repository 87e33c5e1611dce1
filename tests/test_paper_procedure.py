import numpy as np
import pytest

from shimmylib import ShimmyInputError
from shimmylib.multiple_scales import limit_cycles as perturbation_cycles
from shimmylib.orbits import limit_cycles as exact_cycles
from shimmylib.paper_procedure import release_grows, trial_amplitude, trial_horizon


@pytest.fixture(scope="module")
def friction(case_model):
    return case_model("friction")


def test_release_threshold_is_not_the_cycle_peak(friction, V0):
    """From rest with y = 0 the threshold a0* lies above the unstable cycle's peak theta (1.83 V0)."""
    V = 1.83 * V0
    (cycle,) = exact_cycles(friction, V)
    assert not cycle.stable
    a0 = trial_amplitude(friction, V, (cycle.amplitude / 3, 3 * cycle.amplitude), rtol=1e-5)
    assert a0 > 1.02 * cycle.amplitude
    # converged in the run length: doubling it moves a0* by less than the bisection width
    longer = trial_amplitude(friction, V, (cycle.amplitude / 3, 3 * cycle.amplitude), rtol=1e-5,
                             horizon=2 * trial_horizon(friction, V))
    assert longer == pytest.approx(a0, rel=3e-5)


def test_the_paper_integrator_agrees_on_the_side(friction, V0):
    V = 1.83 * V0
    (p,) = perturbation_cycles(friction, V)
    a0 = trial_amplitude(friction, V, (p.amplitude / 3, 3 * p.amplitude))
    h = trial_horizon(friction, V)
    assert not release_grows(friction, V, 0.99 * a0, h, method="paper")
    assert release_grows(friction, V, 1.01 * a0, h, method="paper")


def test_threshold_scales_with_the_friction(gear, V0):
    """Friction only, the system is homogeneous of degree one in C_cf: so is a0*."""
    from shimmylib import ShimmyModel, nonlinearities_from

    V = 1.5 * V0
    a = [trial_amplitude(ShimmyModel(gear, nonlinearities_from(f"{c} lbf*in", "0 rad")), V, (1e-4 * c / 100, 1e-2 * c / 100))
         for c in (100, 250)]
    assert a[1] / a[0] == pytest.approx(2.5, rel=3e-4)


def test_bad_bracket(friction, V0):
    with pytest.raises(ShimmyInputError, match="bracket"):
        trial_amplitude(friction, 1.5 * V0, (1e-6, 2e-6))
    with pytest.raises(ShimmyInputError, match="bracket"):
        trial_amplitude(friction, 1.5 * V0, (1e-3, 1e-4))
    assert np.isfinite(trial_horizon(friction, 1.5 * V0))
