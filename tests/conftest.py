"""Shared fixtures: the Appendix B gear and the paper's three nonlinear cases."""

import os

import numpy as np
import pytest
from hypothesis import settings

from shimmylib import ShimmyModel, appendix_b, nonlinearities_from
from shimmylib.linear import linear_shimmy_speed

# The property tests draw the same examples in every run of `make test` (derandomized): a red run is
# reproducible, and no submission lands or fails by the luck of its draw. HYPOTHESIS_PROFILE=explore
# draws new examples (to look for counterexamples: a find becomes an @example of its test).
settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))

#: The paper's cases (Figs. 1-3): coulomb friction, freeplay.
CASES = {
    "friction": ("100 lbf*in", "0 rad"),
    "freeplay": ("0 lbf*in", "1e-4 rad"),
    "both": ("100 lbf*in", "1e-4 rad"),
}


@pytest.fixture(scope="session")
def gear():
    return appendix_b()


@pytest.fixture(scope="session")
def linear_model(gear):
    return ShimmyModel(gear)


@pytest.fixture(scope="session")
def V0(linear_model):
    return linear_shimmy_speed(linear_model).speed


@pytest.fixture(scope="session")
def case_model(gear):
    """``case_model("friction" | "freeplay" | "both")``: the Appendix B gear with that case's terms."""
    return lambda name: ShimmyModel(gear, nonlinearities_from(*CASES[name]))


#: Appendix B written in SI units (the same gear as data/appendix_b.toml).
SI_GEAR = """
[gear]
moment_of_inertia   = "21.354132686219558 kg*m**2"
torsional_damping   = "256.2495922346347 N*m*s/rad"
torsional_stiffness = "279535.7654972265 N*m/rad"
lateral_stiffness   = "1201.6152673601734 kN/m"
mechanical_trail    = "76.2 mm"
pneumatic_trail     = "0.14605 m"
contact_half_length = "17.0688 cm"
relaxation_length   = "0.260096 m"
"""


@pytest.fixture
def si_gear_file(tmp_path):
    path = tmp_path / "si_gear.toml"
    path.write_text(SI_GEAR)
    return path


def _transition_by_central_differences(flow, q0, T):
    """d q(T) / d q0 of ``flow.propagate`` by central differences, steps 1e-7 of each state's scale
    (1e-2, 1e-4, 1e-4 in SI units): the independent check of the exact transition with saltations."""
    FD = np.zeros((3, 3))
    sc = np.array([1e-2, 1e-4, 1e-4])
    for j in range(3):
        d = np.zeros(3)
        d[j] = 1e-7 * sc[j]
        FD[:, j] = (flow.propagate(q0 + d, T).q - flow.propagate(q0 - d, T).q) / (2 * d[j])
    return FD


@pytest.fixture(scope="session")
def transition_by_central_differences():
    """The function ``(flow, q0, T) -> d q(T) / d q0`` by central differences."""
    return _transition_by_central_differences
