"""Shared fixtures: the Appendix B gear and the paper's three nonlinear cases."""

import pytest

from shimmylib import ShimmyModel, appendix_b, nonlinearities_from
from shimmylib.linear import linear_shimmy_speed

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
