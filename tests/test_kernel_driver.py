"""The compiled event-driven driver (shimmylib.exact.kernel.drive) against the flow's Python loop.

The driver propagates the closed-form flows through tables of modes and switchings filled on
first sight; the Python loop of ``propagate`` (kept for the segments the kernel cannot do: a
defective mode, a mode without surfaces, the smooth flow) switches with ``_switch`` /
``_after_event`` / ``_speed_jump`` on the same segments. A flow class that overrides ``_step``
(here with the very same method) runs every segment through the Python loop, so the two event
handlers are held against each other on sliding, sticking, slipping, band crossings, extrema,
stops and long records; the saltation and the switching rule are mutated to show the checks can
fail.
"""

import numpy as np
import pytest

from shimmylib import ShimmyModel, nonlinearities_from
from shimmylib.exact import flow as flow_module
from shimmylib.exact import kernel
from shimmylib.exact.flow import STOP_MAX_EVENTS, STOP_REST, ZERO_UP, PiecewiseAffineFlow
from shimmylib.exact.shooting import periodic_orbit


class PythonLoopFlow(PiecewiseAffineFlow):
    """The same flow with every segment in the Python loop of ``propagate`` (``_step`` overridden)."""

    def _step(self, md, q, horizon, observe_zero, sides, Phi):
        return PiecewiseAffineFlow._step(self, md, q, horizon, observe_zero, sides, Phi)


def _stuck_start(m, factor):
    C = m.nonlinear.coulomb_friction
    th = factor * C / (m.k1 - m.k3 * m.k4)
    return [0.0, th, -m.k4 * th]


def _close(x, y, rtol=1e-12):
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    assert x.shape == y.shape
    scale = max(float(np.abs(y).max(initial=0.0)), 1e-300)
    assert float(np.abs(x - y).max(initial=0.0)) <= rtol * scale, (x, y)


def _same(a, b):
    """Two FlowResults: the same events, segments, end state, Phi, speed derivative, stop (to 1e-12)."""
    assert [e.kind for e in a.events] == [e.kind for e in b.events]
    assert [(e.term, e.peak) for e in a.events] == [(e.term, e.peak) for e in b.events]
    _close([e.time for e in a.events], [e.time for e in b.events])
    for ea, eb in zip(a.events, b.events):
        _close(ea.state, eb.state)
    assert [s[1] for s in a.segments] == [s[1] for s in b.segments]
    _close([s[0] for s in a.segments], [s[0] for s in b.segments])
    _close(a.q, b.q)
    assert a.t == pytest.approx(b.t, rel=1e-14)
    assert a.mode == b.mode and a.stopped == b.stopped and a.at_rest == b.at_rest
    for x, y in ((a.Phi, b.Phi), (a.dq_dspeed, b.dq_dspeed)):
        assert (x is None) == (y is None)
        if x is not None:
            _close(x, y)


CASES = {"friction": ("100 lbf*in", "0 rad"), "freeplay": ("0 lbf*in", "1e-4 rad"), "both": ("100 lbf*in", "1e-4 rad")}


def _model(case):
    return ShimmyModel(_gear(), nonlinearities_from(*CASES[case]))


def _gear():
    from shimmylib import appendix_b

    return appendix_b()


@pytest.mark.parametrize(
    "case, ratio, q0, T, kinds, options",
    [
        ("both", 0.92, [0.01, 5e-4, 0.0], 0.2, {"reversal", "band_entry", "band_exit"}, {}),
        ("friction", 1.5, [-0.003, 2e-4, 0.0], 0.09, {"reversal", "stick", "unstick"}, {}),
        ("friction", 0.9, "slips", 0.5, {"unstick"}, {}),
        ("freeplay", 0.5, [0.01, 5e-4, 0.0], 0.2, {"extremum", "band_entry", "band_exit"}, {}),
        ("both", 0.92, [0.01, 5e-4, 0.0], 2.0, {"zero_up", "zero_down"}, {"observe_zero": True}),  # > 64 events
        ("both", 0.92, [0.01, 5e-4, 0.0], 2.0, {"zero_up"}, {"observe_zero": True, "stop_on": (ZERO_UP,)}),
        ("both", 0.92, [0.01, 5e-4, 0.0], 2.0, {"band_exit"}, {"max_events": 3}),
    ],
)
def test_compiled_driver_equals_the_python_loop(case, ratio, q0, T, kinds, options):
    m = _model(case)
    V = ratio * 4.985013  # near the Appendix B gear's V0
    if q0 == "slips":  # stuck with |T| < C, slips when the relaxing tyre's torque reaches C
        C = m.nonlinear.coulomb_friction
        th = 2.0 * C / (m.k1 - m.k3 * m.k4)
        q0 = [0.0, th, (-m.k1 * th + 0.5 * C) / m.k3]
    q0 = np.array(q0)
    kw = dict(jacobian=True, speed_derivative=True, record=True, **options)
    a = PiecewiseAffineFlow(m, V).propagate(q0, T, **kw)
    b = PythonLoopFlow(m, V).propagate(q0, T, **kw)
    assert kinds <= {e.kind for e in a.events}
    _same(a, b)
    if "stop_on" in options:
        assert a.stopped == ZERO_UP and a.t < T
    if "max_events" in options:
        assert a.stopped == STOP_MAX_EVENTS and len(a.events) == 3
    if T == 2.0 and not options.get("stop_on") and "max_events" not in options:
        assert len(a.events) > 64  # the driver's event buffer was emptied and resumed


def test_compiled_driver_at_rest_equals_the_python_loop():
    m = _model("friction")
    q0 = np.array(_stuck_start(m, 0.5))
    for stop_on in ((), (STOP_REST,)):
        a = PiecewiseAffineFlow(m, 0.9 * 4.985013).propagate(q0, 1.0, jacobian=True, stop_on=stop_on)
        b = PythonLoopFlow(m, 0.9 * 4.985013).propagate(q0, 1.0, jacobian=True, stop_on=stop_on)
        assert a.at_rest and a.events == []
        assert a.stopped == (STOP_REST if stop_on else None)
        _same(a, b)


def test_shooting_with_the_compiled_driver_equals_the_python_loop(monkeypatch):
    """A whole Newton solve (7 propagations with the Jacobian) and its monodromy matrix."""
    m = _model("both")
    V = 0.92 * 4.985013
    lc_a, info_a = periodic_orbit(m, V, (2.55e-4, 53.3), full_output=True)
    monkeypatch.setattr("shimmylib.exact.section.PiecewiseAffineFlow", PythonLoopFlow)
    lc_b, info_b = periodic_orbit(m, V, (2.55e-4, 53.3), full_output=True)
    assert lc_a.amplitude == pytest.approx(lc_b.amplitude, rel=1e-12)
    assert lc_a.omega == pytest.approx(lc_b.omega, rel=1e-12)
    _close(info_a.monodromy, info_b.monodromy, 1e-10)


def test_driver_table_growth_and_renewal_keep_the_numbers(monkeypatch):
    """Flows at many speeds fill one system table past its first allocation; with a tiny row limit
    every few speeds start a new table: the motion is the same."""
    m = _model("both")
    q0 = np.array([0.01, 5e-4, 0.0])
    speeds = np.linspace(3.0, 6.0, 40)
    ref = [PythonLoopFlow(m, V).propagate(q0, 0.2, jacobian=True) for V in speeds]
    flow_module.clear_caches()
    for limit in (flow_module._Table.MAX_ROWS, 3):
        monkeypatch.setattr(flow_module._Table, "MAX_ROWS", limit)
        flow_module.clear_caches(systems=False)
        tables = []
        for V, b in zip(speeds, ref):
            f = PiecewiseAffineFlow(m, V)
            _same(f.propagate(q0, 0.2, jacobian=True), b)
            tables.append(f._table(False).tab)
        if limit == 3:
            assert len({id(t) for t in tables}) >= 4  # renewed every speed or two
        else:
            assert len({id(t) for t in tables}) == 1 and tables[0].cap > 128  # grown past its first allocation


def _fd_error(Phi, FD):
    return float((np.abs(FD - Phi).max(axis=0) / np.maximum(np.abs(Phi).max(axis=0), 1e-300)).max())


def test_a_wrong_saltation_sign_in_the_driver_is_caught(monkeypatch, transition_by_central_differences):
    """Mutation: the driver's saltation with the wrong sign (run interpreted, so the mutated source
    is what runs): the monodromy no longer matches finite differences, nor the Python loop."""
    m = _model("both")
    flow = PiecewiseAffineFlow(m, 0.92 * 4.985013)
    q0 = np.array([0.01, 5e-4, 0.0])
    FD = transition_by_central_differences(flow, q0, 0.2)
    good = flow.propagate(q0, 0.2, jacobian=True).Phi
    assert _fd_error(good, FD) < 1e-6

    right = getattr(kernel.saltate, "py_func", kernel.saltate)

    def wrong(Phi, fm, fp, c):
        right(Phi, fp, fm, c)  # (f- - f+) instead of (f+ - f-)

    with kernel.interpreted():
        monkeypatch.setattr(kernel, "saltate", wrong)
        flow_module.clear_caches(systems=False)
        bad = PiecewiseAffineFlow(m, 0.92 * 4.985013).propagate(q0, 0.2, jacobian=True).Phi
        monkeypatch.undo()
    assert _fd_error(bad, FD) > 1e-3
    with pytest.raises(AssertionError):
        _close(bad, good)


def test_a_wrong_switching_rule_in_the_driver_is_caught(monkeypatch):
    """Mutation: the driver's Coulomb outcome rule ignoring the static force (every reversal, stick
    and graze of one surface and side alike): the events differ from the Python loop's."""
    m = _model("friction")
    q0 = np.array([0.0, 5e-4, 0.0])  # below V0: reversals on one surface, then a stick there, at rest
    V = 0.9 * 4.985013
    ref = PythonLoopFlow(m, V).propagate(q0, 2.0)
    assert ref.at_rest and ref.events[-1].kind == "stick" and [e.kind for e in ref.events].count("reversal") > 2
    right = getattr(kernel._outcome, "py_func", kernel._outcome)

    def wrong(rule, tau, tau0, level, s_new, gate, unit, A, b, c, q):
        return 0 if rule == 1 else right(rule, tau, tau0, level, s_new, gate, unit, A, b, c, q)  # static force ignored

    with kernel.interpreted():
        monkeypatch.setattr(kernel, "_outcome", wrong)
        flow_module.clear_caches()
        bad = PiecewiseAffineFlow(m, V).propagate(q0, 2.0, max_events=len(ref.events) + 5)  # it chatters
        monkeypatch.undo()
    flow_module.clear_caches()
    assert [e.kind for e in bad.events] != [e.kind for e in ref.events]
    _same(PiecewiseAffineFlow(m, V).propagate(q0, 2.0), ref)


def test_a_python_segment_after_a_compiled_row_keeps_phi_and_the_speed_derivative(monkeypatch,
                                                                                  transition_by_central_differences):
    """The hand-over from the compiled driver to the Python loop (PYSEG): with every mode whose
    eigenvectors have condition > 1 treated as defective, the 'friction' gear's stuck mode runs in
    the Python loop (matrix exponential) after the driver's sliding rows. The driver's saltation into
    it reads the stuck mode's field from the table: left unfilled, Phi was wrong by 2x (found in
    review). Phi and dq/dV equal the closed-form path's to 1e-12 and Phi central differences to 1e-6."""
    m = _model("friction")
    V, q0 = 0.92 * 4.985013, np.array([0.01, 5e-4, 0.0])
    flow_module.clear_caches()
    ref = PiecewiseAffineFlow(m, V).propagate(q0, 0.3, jacobian=True, speed_derivative=True)
    monkeypatch.setattr(flow_module, "DEFECTIVE_COND", 1.0)
    flow_module.clear_caches()
    flow = PiecewiseAffineFlow(m, V)
    got = flow.propagate(q0, 0.3, jacobian=True, speed_derivative=True)
    tab = flow._table(False).tab
    assert tab.m_py[: len(tab.modes)].any() and not tab.m_py[: len(tab.modes)].all()  # both paths ran
    assert {"stick", "unstick"} <= {e.kind for e in got.events}
    _close(got.q, ref.q)
    _close(got.Phi, ref.Phi)
    _close(got.dq_dspeed, ref.dq_dspeed, rtol=1e-10)
    assert _fd_error(got.Phi, transition_by_central_differences(flow, q0, 0.3)) < 1e-6
    flow_module.clear_caches()


def _rows(view):
    """{mode key: {table array: the row's values}} of a speed's rows (switchings as (kind, snap, target key))."""
    tab = view.tab
    names = [n for n in vars(tab) if n.startswith("m_") and n != "m_tr_id"]
    out = {}
    for key, i in view.ids.items():
        row = {n: getattr(tab, n)[i].copy() for n in names}
        sw = {}
        for idx in zip(*np.nonzero(tab.m_tr_id[i] >= 0)):
            t = tab.m_tr_id[i][idx]
            sw[idx] = (int(tab.tr_kind[t]), int(tab.tr_snap[t]), tab.keys[tab.tr_target[t]], tab.tr_side[t].copy())
        out[key] = (row, sw)
    return out


@pytest.mark.parametrize("case, ratio", [("both", 0.92), ("both", 0.8), ("friction", 1.5), ("freeplay", 0.5)])
def test_a_new_speed_starts_with_the_rows_of_the_known_modes_equal_to_first_sight(case, ratio, monkeypatch):
    """A flow at a new speed of a system whose modes are known builds their rows and switchings at
    once (``_TableView._rows_of_known_modes``): bit for bit the rows and switchings that first sight
    builds at that speed, the driver needs no round trip for them, and the cycle is the same."""
    m = _model(case)
    V = ratio * 4.985013
    guess = {"both": (2.55e-4, 53.3), "friction": (6e-3, 50.0), "freeplay": (2e-3, 50.0)}[case]
    flow_module.clear_caches()
    lc_first = periodic_orbit(m, V, guess)
    first = _rows(PiecewiseAffineFlow(m, V)._table(False))
    flow_module.clear_caches()
    periodic_orbit(m, 1.03 * V, guess)  # another speed: the system's modes and switchings become known
    flow_module.clear_caches(systems=False)
    view = PiecewiseAffineFlow(m, V)._table(False)
    known = _rows(view)
    assert known and set(known) <= set(first)
    for key, (row, sw) in known.items():
        ref_row, ref_sw = first[key]
        for name, values in row.items():
            assert np.array_equal(values, ref_row[name], equal_nan=values.dtype.kind in "fc"), (key, name)
        assert sw.keys() <= ref_sw.keys()
        for idx, (kind, snap, target, side) in sw.items():
            assert (kind, snap, target) == ref_sw[idx][:3]
            assert np.array_equal(side, ref_sw[idx][3], equal_nan=True)
    misses = []
    add_switch = flow_module._TableView.add_switch
    monkeypatch.setattr(flow_module._TableView, "add_switch", lambda self, *a: (misses.append(a), add_switch(self, *a)))
    lc_known = periodic_orbit(m, V, guess)
    if (case, ratio) == ("both", 0.92):  # this cycle meets only switchings known from 1.03 V
        assert misses == []
    assert lc_known.amplitude == lc_first.amplitude and lc_known.omega == lc_first.omega


def test_known_modes_rows_with_the_zero_of_the_output_equal_first_sight():
    """The same for the table with the zero of the output watched (the section scans' propagations):
    rows and switchings bit for bit first sight's, and the propagation the same to the last bit."""
    m = _model("both")
    q0 = np.array([0.01, 5e-4, 0.0])
    kw = dict(jacobian=True, observe_zero=True, record=False)
    V = 0.92 * 4.985013
    flow_module.clear_caches()
    a = PiecewiseAffineFlow(m, V).propagate(q0, 0.5, **kw)
    first = _rows(PiecewiseAffineFlow(m, V)._table(True))
    flow_module.clear_caches()
    PiecewiseAffineFlow(m, 1.05 * V).propagate(q0, 0.5, **kw)
    flow_module.clear_caches(systems=False)
    view = PiecewiseAffineFlow(m, V)._table(True)
    known = _rows(view)
    assert len(known) >= 3 and set(known) <= set(first)
    for key, (row, sw) in known.items():
        for name, values in row.items():
            assert np.array_equal(values, first[key][0][name], equal_nan=values.dtype.kind in "fc"), (key, name)
        assert all(v[:3] == first[key][1][idx][:3] for idx, v in sw.items())
    b = PiecewiseAffineFlow(m, V).propagate(q0, 0.5, **kw)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.Phi, b.Phi) and [e.kind for e in a.events] == [
        e.kind for e in b.events]


def _first_order_output_gear():
    """The Appendix B gear (no nonlinear terms) with a first-order state w' = -a w + g theta + h theta_dot
    as its output: the output's rate is not one state, so its extremum surface is a general row."""
    from shimmylib import appendix_a_system
    from shimmylib.system.system import ShimmySystem

    base = appendix_a_system(_gear(), 0.0, 0.0)
    n = base.n_states
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = base.mass
    M[n, n] = 1.0
    K0 = np.zeros((n + 1, n + 1))
    K0[:n, :n] = base.stiffness
    K0[n, n], K0[n, 1], K0[n, 0] = 2.6, -4.1, -0.9
    K1 = np.zeros((n + 1, n + 1))
    K1[:n, :n] = base.stiffness_per_speed
    return ShimmySystem(states=base.states + ("w",), state_units=base.state_units + ("rad",), mass=M, stiffness=K0,
                        stiffness_per_speed=K1, nonlinearities=(), output=n, row_units=base.row_units + ("rad/s",),
                        name="first-order output")


@pytest.mark.parametrize("flow_class", [PiecewiseAffineFlow, PythonLoopFlow])
def test_extrema_of_an_output_whose_rate_is_a_general_row_against_dense_integration(flow_class):
    """An output whose rate is a combination of states (a first-order state): its extrema are the zeros
    of that rate found by dense DOP853 (rtol 1e-12), one event each. The side after an extremum was the
    sign of the rate's second derivative instead of its first (in the driver's outcome rule 3 and in
    _switch_side): the same extremum was found again at the same instant until max_events (10^6 events
    for 0.3 s, 20 s of work)."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    s = _first_order_output_gear()
    V, T = 4.6, 0.3
    q0 = np.array([0.01, 5e-4, 0.0, 1e-4])
    res = flow_class(s, V).propagate(q0, T, jacobian=True, max_events=200)
    assert res.stopped is None
    A = np.linalg.solve(s.mass_matrix(), -s.stiffness_matrix(V))
    rate = A[s.output]
    sol = solve_ivp(lambda t, q: A @ q, (0.0, T), q0, method="DOP853", rtol=1e-12, atol=1e-16, dense_output=True)
    ts = np.linspace(0.0, T, 30001)
    g = rate @ sol.sol(ts)
    roots = [brentq(lambda t: rate @ sol.sol(t), a, b, xtol=1e-15)
             for a, b, ga, gb in zip(ts[:-1], ts[1:], g[:-1], g[1:]) if ga * gb < 0]
    times = [e.time for e in res.events if e.kind == "extremum"]
    assert len(times) == len(roots) >= 8
    np.testing.assert_allclose(times, roots, rtol=0, atol=1e-9)


def test_known_modes_rows_of_a_single_general_surface_equal_first_sight():
    """A mode whose only surface is a general row (the first-order output's extremum, no nonlinear
    terms): the rows of known modes equal first sight's bit for bit, at several speeds. (numpy
    multiplies a (1, n) row as a vector: on random rows the padded product differs in the last bits in
    about 45 % of cases, hence the single-surface path; for this gear both happen to agree, so this
    test holds the path, it does not show the difference.)"""
    s = _first_order_output_gear()
    q0 = np.array([0.01, 5e-4, 0.0, 1e-4])
    for V in (2.3, 3.1, 4.6, 5.5, 6.2, 7.9):
        flow_module.clear_caches()
        a = PiecewiseAffineFlow(s, V).propagate(q0, 0.1, jacobian=True, record=False)
        first = _rows(PiecewiseAffineFlow(s, V)._table(False))
        flow_module.clear_caches()
        PiecewiseAffineFlow(s, 1.07 * V).propagate(q0, 0.1, jacobian=True, record=False)
        flow_module.clear_caches(systems=False)
        known = _rows(PiecewiseAffineFlow(s, V)._table(False))
        assert set(known) == set(first) == {()}
        for name, values in known[()][0].items():
            assert np.array_equal(values, first[()][0][name], equal_nan=values.dtype.kind in "fc"), (V, name)
        b = PiecewiseAffineFlow(s, V).propagate(q0, 0.1, jacobian=True, record=False)
        assert np.array_equal(a.q, b.q) and np.array_equal(a.Phi, b.Phi)
