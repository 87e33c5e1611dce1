"""The first solve's shortcuts against what they replace, bit for bit.

A first solve at a new speed (``periodic_orbit`` after the speed's tables are forgotten) picks
the linear mode's oscillatory eigenvalue and pivot by Python loops, places a (float, float) guess
on the section through Python floats, reuses the last Newton evaluation when it is at the
solution's own array, and makes the ShootingResult's events only when they are read. Each is held
here against the expression it replaces (the numpy selection, ``x_of(section_state(...))``,
``finish`` from the materialized FlowResult), to the last bit; the deferred events against the
events of an independent full propagation of the cycle, also after the problem is evaluated
elsewhere (its event arrays rewritten) and through pickling.
"""

import dataclasses
import pickle

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from shimmylib import ShimmyModel, appendix_b, nonlinearities_from
from shimmylib.cycles import LimitCycle
from shimmylib.errors import ShimmyInputError
from shimmylib.exact import shooting
from shimmylib.exact.common import oscillatory_eigenvector
from shimmylib.exact.flow import clear_caches
from shimmylib.exact.section import ShootingProblem

V0 = 4.985013  # near the Appendix B gear's linear shimmy speed (m/s)
BOTH = ("100 lbf*in", "1e-4 rad")
FREEPLAY, FRICTION = ("0 lbf*in", "1e-4 rad"), ("100 lbf*in", "0 rad")
#: (terms, V/V0, guess (amplitude rad, omega rad/s)) of cycles the bench and the figures solve
SOLVES = [(BOTH, 0.92, (2 * 1.276e-4, 44.6)), (FREEPLAY, 0.92, (2 * 3.3e-4, 44.6)), (BOTH, 1.32, (2.0e-3, 50.0)),
          (FREEPLAY, 0.51, (6e-4, 40.0)), (FRICTION, 1.5, (1e-3, 50.0))]


def _model(cf="100 lbf*in", fp="1e-4 rad"):
    return ShimmyModel(appendix_b(), nonlinearities_from(cf, fp))


class _Duck:
    output = 1


def _reference_pick(lam, vec, out):
    """oscillatory_eigenvector's selection as it was written (numpy)."""
    osc = np.flatnonzero(lam.imag > 1e-9)
    if len(osc) == 0:
        return None
    k = osc[np.argmax(lam[osc].imag)]
    return lam[k], vec[:, k] / vec[out, k]


_parts = st.sampled_from([0.0, -0.0, 1e-9, 2e-9, 1.0, -1.0, 3.5, 3.5, 44.6, float("nan"), float("inf"), -3.5])


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(_parts, _parts), min_size=1, max_size=6), st.integers(0, 2**31 - 1))
@example([(0.0, 3.5), (1.0, 3.5), (0.0, -3.5)], 0)  # a tie: the first of the highest
@example([(0.0, 1e-9), (0.0, -1e-9)], 0)  # none above 1e-9 rad/s
def test_the_oscillatory_pick_is_numpys_first_maximum(parts, seed):
    lam = np.array([complex(a, b) for a, b in parts])
    n = len(lam)
    vec = np.random.default_rng(seed).normal(size=(max(n, 2), n)) + 1j * np.random.default_rng(seed + 1).normal(
        size=(max(n, 2), n))
    want = _reference_pick(lam, vec, _Duck.output)
    if want is None:
        try:
            oscillatory_eigenvector(_Duck(), 1.0, eig=(lam, vec))
        except ShimmyInputError as exc:
            assert "speed" in str(exc)
        else:
            raise AssertionError("no oscillatory eigenvalue: a ShimmyInputError expected")
        return
    got = oscillatory_eigenvector(_Duck(), 1.0, eig=(lam, vec))
    assert got[0].tobytes() == want[0].tobytes() and got[1].tobytes() == want[1].tobytes()


def _reference_pivot(p):
    A = p.flow.linear_state_matrix()
    _, u = oscillatory_eigenvector(p.system, p.speed, A)
    row, ul = A[p.out].tolist(), u.tolist()
    return max(p.others, key=lambda j: abs(row[j] * ul[j]))


def test_the_guess_goes_to_the_section_as_x_of_section_state_bit_for_bit():
    for ratio in (0.8, 0.92, 1.3):
        for guess in [(2.5e-4, 44.6), (1e-3, float("nan")), (np.float64(3e-4), np.float64(50.0)), (6e-4, -1.0)]:
            for half in (True, False):
                p = ShootingProblem(_model(), ratio * V0, half=half)
                x = shooting._guess_to_x(p, guess)
                assert p.pivot == _reference_pivot(p)
                amp, omega = float(guess[0]), float(guess[1])
                omega = omega if omega > 0 and np.isfinite(omega) else p.omega_lin
                T = 2 * np.pi / omega
                want = p.x_of(p.section_state(amp, omega), T / 2 if half else T)
                assert x.dtype == want.dtype and x.tobytes() == want.tobytes()
                # the array path (a list guess) gives the same x
                assert shooting._guess_to_x(p, list(guess)).tobytes() == want.tobytes()


def _events_key(events):
    return [(e.kind, e.term, e.peak, float(e.time).hex(), e.state.tobytes()) for e in events]


def _full_propagation_events(model, V, info):
    """The events of the period by an independent propagation (the flow's Python-facing propagate)."""
    p = ShootingProblem(model, V, half=info.half)
    tau = info.x[-1]
    return p.flow.propagate(p.state_of(info.x), tau, jacobian=True, record=False).events


def test_the_events_made_when_read_are_the_propagations_events():
    for (cf, fp), ratio, guess in SOLVES:
        m = _model(cf, fp)
        V = ratio * V0
        clear_caches(systems=False)
        lc, info = shooting.periodic_orbit(m, V, guess, full_output=True)
        assert "_events_of" in info.__dict__  # deferred (the lean path)
        # the reference: finish from the FlowResult of residual() at the solution (its events made there)
        p = ShootingProblem(m, V, half=info.half)
        p.residual(info.x)
        lc_r, info_r = shooting.finish(p, info.x, info.residual)
        assert lc == lc_r and "_events_of" not in info_r.__dict__
        want = _events_key(_full_propagation_events(m, V, info))
        assert want and _events_key(info_r.events) == want
        # a deferred result's events are the same once its problem is evaluated elsewhere
        p2 = ShootingProblem(m, V, half=info.half)
        x2 = info.x.copy()
        p2.newton_eval(x2)
        lc2, info2 = shooting.finish(p2, x2, info.residual)
        assert lc2 == lc and "_events_of" in info2.__dict__
        p2.newton_eval(x2 * 1.1)  # rewrites p2's event arrays
        assert _events_key(info2.events) == want
        assert _events_key(info.events) == want and "_events_of" not in info.__dict__
        assert info["events"] is info.events
        # the largest |theta| at a peak event is the cycle's amplitude
        assert max(abs(e.state[p.out]) for e in info.events if e.peak) == lc.amplitude


def test_a_deferred_result_pickles_with_its_events():
    clear_caches(systems=False)
    _, info = shooting.periodic_orbit(_model(), 0.92 * V0, SOLVES[0][2], full_output=True)
    assert "_events_of" in info.__dict__
    back = pickle.loads(pickle.dumps(info))
    assert _events_key(back.events) == _events_key(info.events)
    assert back.x.tobytes() == info.x.tobytes() and back.period == info.period and back.half == info.half
    assert "ShootingResult(" in repr(back)


def test_finish_at_an_array_other_than_the_last_evaluation_propagates_again():
    """x equal to the last evaluation's but another array: array_equal decides (the same numbers);
    the full-period monodromy asked for: a fresh propagation."""
    m, V = _model(), 0.92 * V0
    p = ShootingProblem(m, V)
    x, rn = shooting._newton(p, shooting._guess_to_x(p, SOLVES[0][2]))
    lc, info = shooting.finish(p, x, rn)
    lc_copy, info_copy = shooting.finish(p, x.copy(), rn)
    assert "_events_of" in info.__dict__ and "_events_of" in info_copy.__dict__
    assert lc_copy == lc and _events_key(info_copy.events) == _events_key(info.events)
    lc_far, info_far = shooting.finish(p, x, rn, full_period=True)  # the whole period propagated
    assert "_events_of" not in info_far.__dict__ and len(info_far.events) > len(info.events)
    assert abs(lc_far.amplitude / lc.amplitude - 1) < 1e-9  # the symmetric cycle's other half (tolerance: rounding)


def test_the_shooting_limit_cycle_is_the_dataclasss_own():
    """finish makes its LimitCycle without the frozen dataclass's __init__: the same object."""
    assert tuple(f.name for f in dataclasses.fields(LimitCycle)) == shooting._LC_FIELDS
    assert not hasattr(LimitCycle, "__post_init__")
    args = (4.5, 1e-4, 44.6, True, (1 + 0j, 0.5 + 0.1j, 0.5 - 0.1j), (0.1, 0.0, 0.2))
    a, b = shooting._limit_cycle(*args), LimitCycle(*args[:4], "shooting", *args[4:])
    assert a == b and hash(a) == hash(b) and repr(a) == repr(b) and vars(a) == vars(b)
    assert pickle.loads(pickle.dumps(a)) == b
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.speed = 1.0
