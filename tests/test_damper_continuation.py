"""Continuation on a gear with an orifice damper (its DOP853 flow): the corrector converges to the
accuracy of that flow, not to a residual below it.

Before, the corrector asked every branch point for |R| <= BRANCH_TOL (1e-11), which the exact flow
meets to rounding but a DOP853 flow at rtol 1e-11 does not: on the Fig. 3 gear with a damper of
c = 20 lbf*in*s^2/rad^2 (the README's state-space gear file) its Newton stalled at 2e-11 to
1.4e-10, the step fell to ds_min and the continuation stopped at V/V0 = 0.9649 (`shimmy branch`: at
0.956; c = 5 and 10: at 0.900 and 0.904-0.908), on the small stable cycle, far from anything special."""

from pathlib import Path

import numpy as np
import pytest

from shimmylib.api import system_from_file
from shimmylib.exact import periodic_orbit
from shimmylib.exact.continuation import END_FAILED, continue_branch
from shimmylib.exact.smooth import SmoothFlow
from shimmylib.exact.tolerances import BRANCH_TOL

V0 = 4.985013233598139


DAMPER_FILE = Path(__file__).parent / "data" / "appendix_b_state_space_damper.toml"  # c = 50 lbf*in*s^2/rad^2


def _gear(c):
    """The README's state-space gear file with the damper (theta_dot in row 2) at c lbf*in*s^2/rad^2."""
    system, _ = system_from_file(DAMPER_FILE)
    return system.with_parameter("damper.coefficient", f"{c} lbf*in*s**2/rad**2")


@pytest.fixture(scope="module")
def branch20():
    return continue_branch(_gear(20.0), 0.9 * V0, 2 * V0)


@pytest.mark.parametrize("c", [5.0, 10.0])
def test_weaker_dampers_continue_until_the_amplitude_leaves_the_model(c):
    """c = 5 and 10: the damper limits the cycle only past 1 rad (its equivalent damping 8 c omega X /
    (3 pi) grows with X, and is too weak below), so the branch ends there, not in a failure at 0.90 V0."""
    br = continue_branch(_gear(c), 0.9 * V0, 2 * V0)
    assert br.end_reason.startswith("amplitude without bound"), br.end_reason
    assert len(br.turning_points) == 2


def test_the_damper_branch_runs_through_to_the_end_of_the_range(branch20):
    assert not branch20.end_reason.startswith(END_FAILED), branch20.end_reason
    assert branch20.end_reason == "range asked for (reached V/V0 = 2)"
    # the fold of the small cycles (near the exact flow's 1.6867 V0 without the damper: the damper's
    # 8 c omega X / (3 pi) is small at 3.4e-4 rad) and the damper's fold of the large ones
    folds = sorted(tp.speed / V0 for tp in branch20.turning_points)
    assert len(folds) == 2 and folds[1] == pytest.approx(1.6869, abs=1e-3) and 1.0 < folds[0] < 1.1


@pytest.mark.parametrize("ratio", [0.95, 1.3])
def test_a_branch_point_is_the_cycle_shooting_finds_at_its_speed(branch20, ratio):
    """Independent: Newton shooting at the speed of the branch point nearest to V/V0 = ratio on the
    small stable cycles, from a guess 1 % off; the two agree to the accuracy of the DOP853 flow
    (1e-9 relative: the residuals of both are about 1e-10)."""
    small = [p for p in branch20.points if p.stable and p.amplitude < 1e-3]
    point = min(small, key=lambda p: abs(p.speed / V0 - ratio))
    assert abs(point.speed / V0 - ratio) < 0.05
    lc = periodic_orbit(_gear(20.0), point.speed, (1.01 * point.amplitude, point.omega))
    assert lc.amplitude == pytest.approx(point.amplitude, rel=1e-8)
    assert lc.omega == pytest.approx(point.omega, rel=1e-8)


def test_the_accuracy_of_a_damper_propagation_is_its_steps_times_its_tolerances():
    """SmoothFlow.accuracy: the bound the corrector uses, from the steps of one half period (tens of
    steps at rtol 1e-11: a few 1e-10, above BRANCH_TOL, below the 1e-9 the numbers are held to)."""
    flow = SmoothFlow(_gear(20.0), 1.2 * V0)
    before = flow.steps_taken
    flow.propagate(np.array([0.0, 2e-4, 0.0]), 0.07)  # about half a period
    steps = flow.steps_taken - before
    assert 10 < steps < 200
    assert flow.accuracy(steps) == steps * (flow.rtol + flow.atol)
    assert BRANCH_TOL < flow.accuracy(steps) < 1e-8
