"""The lean paths of the first exact solve give what the general ones give, bit for bit.

* :meth:`PiecewiseAffineFlow.initial_mode` reads the terms' numbers once per system
  (``_mode_plan``) and takes the general algorithm (``_initial_mode_general``) only on a band
  edge: the two give the same mode on states on, next to and off the band edges, with the
  Coulomb state at 0 (the static force decides) or not, gated and ungated friction.
* :mod:`shimmylib.exact.common`'s ``eig``, ``eigvals``, ``solve``, ``solve1``, ``inv`` call numpy's
  gufuncs without numpy's wrappers: the same arrays (dtype, shape, bytes) as ``numpy.linalg``'s, and
  numpy's errors where numpy raises (a singular matrix, a non-finite entry), with warnings as errors.
* A whole first solve with the lean linear algebra equals one with numpy's functions, bit for bit.
"""

import warnings

import numpy as np
import pytest
from band_edge_states import state_near_band_edge
from hypothesis import example, given, settings
from hypothesis import strategies as st

from shimmylib import ShimmyModel, appendix_b, nonlinearities_from
from shimmylib.exact import common, periodic_orbit
from shimmylib.exact.flow import PiecewiseAffineFlow, clear_caches

#: the paper's three cases, and the friction not gated by the freeplay (Eq. 99 off)
CASES = {"friction": ("100 lbf*in", "0 rad", True), "freeplay": ("0 lbf*in", "1e-4 rad", True),
         "both": ("100 lbf*in", "1e-4 rad", True), "ungated": ("100 lbf*in", "1e-4 rad", False)}
V0 = 4.985013  # near the Appendix B gear's linear shimmy speed (m/s)
_FLOWS = {}


def _flow(case, ratio):
    key = (case, ratio)
    if key not in _FLOWS:
        cf, fp, gated = CASES[case]
        model = ShimmyModel(appendix_b(), nonlinearities_from(cf, fp, friction_gated_by_freeplay=gated))
        _FLOWS[key] = PiecewiseAffineFlow(model, ratio * V0)
    return _FLOWS[key]


# ---------------------------------------------------------------------------------------
# initial_mode: the plan of the terms against the general algorithm
# ---------------------------------------------------------------------------------------
@settings(max_examples=600, deadline=None)
@given(case=st.sampled_from(sorted(CASES)), ratio=st.sampled_from([0.5, 0.92, 1.5]),
       edge=st.sampled_from([-1.0, 1.0, 0.0, 3.0, -3.0]), ulps=st.integers(-3, 3),
       tol_mult=st.sampled_from([0.0, 0.5, 1.0, 2.0]),
       rate=st.one_of(st.just(0.0), st.just(-0.0), st.floats(-1.0, 1.0), st.floats(-1e-12, 1e-12)),
       y=st.one_of(st.just(0.0), st.floats(-1e-3, 1e-3)))
@example(case="both", ratio=0.92, edge=1.0, ulps=0, tol_mult=1.0, rate=0.0, y=0.0)
@example(case="both", ratio=0.92, edge=-1.0, ulps=1, tol_mult=1.0, rate=0.0, y=1e-4)
@example(case="ungated", ratio=0.5, edge=3.0, ulps=0, tol_mult=0.0, rate=0.0, y=-1e-3)
def test_initial_mode_plan_equals_the_general_algorithm(case, ratio, edge, ulps, tol_mult, rate, y):
    """States (theta_dot, theta, y) on a band edge, a tolerance or a few ulps off it, inside or far
    outside the band, with theta_dot = 0 (stuck or slipping by the static force) or not."""
    flow = _flow(case, ratio)
    q = state_near_band_edge(flow, edge, ulps, tol_mult, rate, y)
    assert flow._mode_plan() is not None  # the plan is what initial_mode reads here
    # expected: the general algorithm's mode (a tuple of regions and signs: equal or not, no tolerance)
    assert flow.initial_mode(q) == flow._initial_mode_general(q)


def test_initial_mode_plan_is_skipped_where_a_subclass_redefines_the_regions():
    """A flow whose region_tol differs takes the general algorithm (its tolerance decides)."""

    class WideEdges(PiecewiseAffineFlow):
        def region_tol(self, j):
            return 0.5 * self.terms[j].half_width

    base = _flow("both", 0.92)
    wide = WideEdges(base.system, base.speed)
    assert wide._mode_plan() is None
    h = base.terms[base.freeplay[0]].half_width
    q = np.array([1.0, 1.3 * h, 0.0])  # within the wide tolerance of the edge: the direction decides
    assert wide.initial_mode(q) == wide._initial_mode_general(q)
    assert base.initial_mode(q) == base._initial_mode_general(q)


# ---------------------------------------------------------------------------------------
# common.eig, ...: numpy's gufuncs without the wrappers
# ---------------------------------------------------------------------------------------
def _same(a, b):
    """The same arrays (tuples of arrays) bit for bit: dtype, shape and bytes."""
    if isinstance(a, tuple):
        return isinstance(b, tuple) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), stack=st.sampled_from([(), (1,), (2,), (3,)]), n=st.integers(1, 5),
       kind=st.sampled_from(["general", "triangular", "symmetric", "scaled"]))
def test_lean_linear_algebra_equals_numpy_bit_for_bit(seed, stack, n, kind):
    rng = np.random.default_rng(seed)
    a = rng.standard_normal(stack + (n, n))
    if kind == "triangular":
        a = np.triu(a)  # real eigenvalues: numpy's eig gives real arrays
    elif kind == "symmetric":
        a = a + np.swapaxes(a, -1, -2)
    elif kind == "scaled":
        a = a * 10.0 ** rng.integers(-200, 200)
    b = rng.standard_normal(stack + (n, 3))
    assert _same(common.eig(a), tuple(np.linalg.eig(a)))
    assert _same(common.eigvals(a), np.linalg.eigvals(a))
    assert _same(common.solve(a, b), np.linalg.solve(a, b))
    assert _same(common.inv(a), np.linalg.inv(a))
    ac = a.astype(complex)
    assert _same(common.inv(ac), np.linalg.inv(ac))
    if not stack:
        b1 = b[:, 0].copy()
        assert _same(common.solve1(a, b1), np.linalg.solve(a, b1))


def test_lean_linear_algebra_raises_numpys_errors_without_a_warning():
    """A singular matrix and a NaN: numpy's LinAlgError (its message), no RuntimeWarning first."""
    singular = np.zeros((3, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for call in (lambda: common.solve(singular, np.ones((3, 2))), lambda: common.solve1(singular, np.ones(3)),
                     lambda: common.inv(singular)):
            with pytest.raises(np.linalg.LinAlgError, match="Singular matrix"):
                call()
        for call in (common.eig, common.eigvals):
            with pytest.raises(np.linalg.LinAlgError, match="infs or NaNs"):
                call(np.full((3, 3), np.nan))


def test_first_solve_with_the_lean_linear_algebra_equals_numpys(monkeypatch):
    """The 'both' cycle of the bench (V/V0 = 0.92, twice the perturbation amplitude; the values of the
    test_kernel_newton cases) solved as a first solve twice: through the gufuncs, then with numpy's
    functions (common._LEAN off): the same cycle, monodromy matrix and events, bit for bit."""
    model = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))
    V, guess = 0.92 * V0, (2 * 3.2e-4, 25.0)

    def solve():
        clear_caches(systems=False)
        lc, info = periodic_orbit(model, V, guess, full_output=True)
        return lc, info

    lc_lean, info_lean = solve()
    monkeypatch.setattr(common, "_LEAN", False)
    lc_np, info_np = solve()
    assert lc_lean == lc_np  # every field of the LimitCycle (floats compared exactly)
    assert info_lean.monodromy.tobytes() == info_np.monodromy.tobytes()
    assert info_lean.x.tobytes() == info_np.x.tobytes() and info_lean.residual == info_np.residual
    assert [(e.time, e.kind, e.state.tobytes()) for e in info_lean.events] == \
        [(e.time, e.kind, e.state.tobytes()) for e in info_np.events]


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), ratio=st.sampled_from([0.5, 0.92, 1.5]))
def test_stuck_field_reads_no_column_of_a_pinned_state(seed, ratio):
    """stuck_field zeroes the stiffness columns of the pinned states (they multiply states held at 0):
    any numbers there give the same field and static force, bit for bit."""
    from shimmylib.exact.flow import STUCK, stuck_field

    flow = _flow("both", ratio)
    mode = (STUCK, 1)  # the friction stuck, the freeplay spring engaged above the band
    K, b = flow._affine_sum(mode)
    stuck = [flow.terms[i] for i in flow.coulomb]
    A, bs, static = stuck_field(flow.M, K, b, stuck)
    K2 = K.copy()
    K2[:, [t.state for t in stuck]] = np.random.default_rng(seed).standard_normal((len(b), len(stuck)))
    A2, bs2, static2 = stuck_field(flow.M, K2, b, stuck)
    assert A.tobytes() == A2.tobytes() and bs.tobytes() == bs2.tobytes()
    assert [(tau.tobytes(), tau0) for tau, tau0 in static] == [(tau.tobytes(), tau0) for tau, tau0 in static2]
