"""Grazing and sticking events (shimmylib.exact.grazing): located exactly, continued past, in two parameters."""

import numpy as np
import pytest

from shimmylib import ShimmyInputError, ShimmyModel, api, appendix_b, nonlinearities_from
from shimmylib.exact.grazing import GRAZING, EventChain, branch_end_event, event_curve, event_margins, locate_event
from shimmylib.exact.simulation import ConvergenceError
from shimmylib.linear import linear_shimmy_speed
from shimmylib.maps import with_parameter
from shimmylib.orbits import continue_branch, grazing_margins, periodic_orbit


def _model(c, f):
    return ShimmyModel(appendix_b(), nonlinearities_from(c, f))


@pytest.fixture(scope="module")
def fig3_down():
    """The Fig. 3 exact branch from 0.9 V0 down to its grazing end (past_events=1)."""
    m = _model("100 lbf*in", "1e-4 rad")
    V0 = linear_shimmy_speed(m).speed
    return m, V0, api.full_branch(m, 0.9 * V0, 0.3 * V0)


def _extrapolated_zero(speeds, margins):
    """The speed where a margin (linear in V near the event) reaches 0: a quadratic fit through the points."""
    return float(np.polyval(np.polyfit(margins, speeds, 2), 0.0))


def test_fig3_grazing_speed_equals_the_shooting_margins_extrapolated_to_zero(fig3_down):
    """The event chain's grazing speed against an independent estimate: shooting cycles just
    above it, whose band-entry rate (the band margin) falls linearly to 0 at the grazing."""
    m, V0, br = fig3_down
    (ev,) = br.events
    assert ev.kind == GRAZING and ev.exact and ev.term == "torque_link"
    assert ev.speed / V0 == pytest.approx(0.7710445260885, abs=1e-9)  # ours (the branch stopped at 0.771092)
    speeds, margins, guess = [], [], br.points[-1]
    for d in (3e-5, 1e-5, 3e-6, 1e-6):
        v = ev.speed * (1 + d)
        lc, info = periodic_orbit(m, v, guess, half_period=True, full_output=True)
        speeds.append(v)
        margins.append(grazing_margins(m, info.events)["band"])
        guess = lc
    assert margins == sorted(margins, reverse=True) and margins[-1] < 1e-5
    assert _extrapolated_zero(speeds, margins) == pytest.approx(ev.speed, rel=1e-9)
    # the same event from three different points of the branch
    for p in br.points[-8:-1:3]:
        assert locate_event(m, p, "grazing").speed == pytest.approx(ev.speed, rel=1e-12)


def test_grazing_obeys_the_similarity_law(fig3_down):
    """C_cf and theta_fp scaled together by 5: the same grazing speed, every amplitude x5."""
    a, V0, br = fig3_down  # the same branch (100 lbf*in, 1e-4 rad) from 0.9 V0 down
    b = _model("500 lbf*in", "5e-4 rad")
    ea = branch_end_event(a, br)
    eb = branch_end_event(b, continue_branch(b, 0.9 * V0, 0.3 * V0))
    assert eb.speed == pytest.approx(ea.speed, rel=1e-9)
    assert eb.amplitude == pytest.approx(5 * ea.amplitude, rel=1e-9)


def test_fig3_branch_continues_past_the_grazing_onto_a_stable_stick_slip_branch(fig3_down):
    m, V0, br = fig3_down
    (ev,) = br.events
    (past,) = br.continued
    assert past.points[0].speed < ev.speed and past.points[-1].speed < past.points[0].speed  # onward, down
    assert all(p.stable for p in past.points)
    mid = past.points[len(past.points) // 2]
    _, info = periodic_orbit(m, mid.speed, mid, full_output=True)
    kinds = [e.kind for e in info.events]
    assert "stick" in kinds and "unstick" in kinds  # a stick-slip (relaxation-type) cycle
    assert min(abs(x) for x in mid.multipliers) < 1e-10  # the stick phase collapses a direction
    # independent of shooting: long exact integration released at 2.4e-4 rad settles on it
    (settled,) = api.limit_cycles(m, mid.speed, method="integration", initial_amplitude=2.4e-4)
    assert settled.amplitude == pytest.approx(mid.amplitude, rel=1e-6)
    assert settled.omega == pytest.approx(mid.omega, rel=1e-6)
    # it ends at a grazing of its own (V/V0 = 0.6564 in our run), reported as such
    assert past.end_reason.startswith("grazing the freeplay band")


def test_a_grazing_from_inside_the_band_is_reported_not_a_failure():
    """At 50 lbf*in the branch down from 0.9 V0 stopped with "continuation failed": an extremum
    of theta inside the band touches its edge. It is located as a grazing; independently, the
    interior margin of shooting cycles above it falls linearly to 0 there."""
    m = _model("50 lbf*in", "1e-4 rad")
    V0 = linear_shimmy_speed(m).speed
    br = continue_branch(m, 0.9 * V0, 0.2 * V0)
    assert br.end_reason.startswith("continuation failed")
    ev = branch_end_event(m, br)
    assert ev.kind == GRAZING and ev.exact
    assert ev.speed / V0 == pytest.approx(0.30846836365, abs=1e-9)  # ours
    speeds, margins, guess = [], [], br.points[-1]
    for d in (3e-5, 1e-5, 3e-6, 1e-6):
        v = ev.speed * (1 + d)
        lc = periodic_orbit(m, v, guess, half_period=True)
        speeds.append(v)
        margins.append(event_margins(m, lc)["interior"])
        guess = lc
    assert margins == sorted(margins, reverse=True)
    assert _extrapolated_zero(speeds, margins) == pytest.approx(ev.speed, rel=1e-8)


def test_grazing_curve_passes_through_the_one_parameter_grazing_and_the_similarity_law(fig3_down):
    """The grazing curve in (V, C_cf), continued from 100 lbf*in, lands on 70 and 90 lbf*in:
    each point equals the grazing speed of the one-parameter branch at that friction (1e-6),
    and at (2 C_cf, 2 theta_fp) the curve's point is the same speed."""
    m, V0, br = fig3_down
    lbf_in = 0.1129848290276167
    stations = [70 * lbf_in, 90 * lbf_in]
    pts, why = event_curve(m, "coulomb_friction", 40 * lbf_in, 200 * lbf_in, br.points[-1], "grazing",
                           stations=stations)
    assert why
    values = [p.value for p in pts]
    assert values == sorted(values)
    for s in stations:
        (p,) = [q for q in pts if abs(q.value - s) < 1e-12 * s]
        # the one-parameter branch at that friction from 0.9 V0 (as Fig. 3's), down to its grazing end
        ms = with_parameter(m, "coulomb_friction", s)
        one = branch_end_event(ms, continue_branch(ms, 0.9 * V0, 0.3 * V0))
        assert one.kind == GRAZING and one.exact
        assert p.speed / V0 == pytest.approx(one.speed / V0, abs=1e-6)
        m2 = _model(f"{2 * s / lbf_in} lbf*in", "2e-4 rad")
        one2 = branch_end_event(m2, continue_branch(m2, 0.9 * V0, 0.3 * V0))
        assert one2.speed == pytest.approx(p.speed, rel=1e-9)
    # where the curve goes (ours): from about 64 lbf*in (V/V0 = 0.44) to about 158 lbf*in (1.32)
    assert values[0] / lbf_in == pytest.approx(64.06, abs=0.05) and pts[0].speed / V0 == pytest.approx(0.4425, abs=1e-3)
    assert values[-1] / lbf_in == pytest.approx(157.7, abs=0.1) and pts[-1].speed / V0 == pytest.approx(1.3195, abs=1e-3)


def test_event_chain_bad_kind_names_the_parameter(fig3_down):
    m, _, br = fig3_down
    with pytest.raises(ShimmyInputError, match="^kind:"):
        EventChain(m, br.points[-1].speed, br.points[-1], "touching")


def test_full_branch_without_past_events_stops_as_before(fig3_down):
    m, V0, br = fig3_down
    plain = api.full_branch(m, 0.9 * V0, 0.3 * V0, past_events=0)
    assert plain.events == [] and plain.continued == []
    assert plain.points[-1] == br.points[-1] and plain.end_reason == br.end_reason


def test_the_onset_of_sticking_on_the_stick_slip_branch_is_located_and_reported(fig3_down):
    """The stick-slip branch past the Fig. 3 grazing goes continuously through an onset of
    sticking (a friction reversal turns into a stick, |T| = C_cf there). interior_events locates
    it on the event chain; independently, the stick margin (|T| - C_cf) / C_cf at that reversal of
    shooting cycles above it falls linearly to 0 there."""
    from shimmylib.exact.grazing import STICKING, interior_events

    m, V0, br = fig3_down
    (past,) = br.continued
    events = interior_events(m, past)
    (ev,) = [e for e in events if e.kind == STICKING]
    assert ev.exact and ev.term == "strut_friction"
    assert ev.speed / V0 == pytest.approx(0.69078348901, abs=1e-9)  # ours
    above = min((p for p in past.points if p.speed > ev.speed), key=lambda p: p.speed)
    speeds, margins, guess = [], [], above
    for d in (1e-2, 3e-3, 1e-3, 3e-4):
        v = ev.speed * (1 + d)
        lc, info = periodic_orbit(m, v, guess, half_period=False, full_output=True)
        speeds.append(v)
        margins.append(grazing_margins(m, info.events)["stick"])
    assert margins == sorted(margins, reverse=True) and 0 < margins[-1] < 1e-2
    assert _extrapolated_zero(speeds, margins) == pytest.approx(ev.speed, rel=1e-7)


@pytest.fixture(scope="module")
def stick_slip_up():
    """The stick-slip branch below the Fig. 3 grazing, from 0.765 V0 up to its own grazing end."""
    m = _model("100 lbf*in", "1e-4 rad")
    V0 = linear_shimmy_speed(m).speed
    return m, V0, continue_branch(m, 0.765 * V0, 5.0 * V0, speed_range=(0.05 * V0, 9.0 * V0))


def test_a_piece_vanishing_at_the_grazing_is_removed_from_the_chain(stick_slip_up):
    """The stick-slip branch grazes where its second stick (theta frozen) lands on the band edge:
    the sliding piece from the stick to the band entry shrinks to nothing there (its duration
    ~ sqrt(V_g - V)) and its end condition is quadratic in it, so the full chain is singular
    (Newton linear, cond(J) doubling each step, stalled near 1e-9). Without that piece the
    chain is regular: the same grazing from three points of the branch (1e-12), the full
    chain's conditions met with the piece at zero duration (to its noise floor), and the
    reduced chain converging quadratically from the stalled iterate."""
    m, V0, br = stick_slip_up
    ev = branch_end_event(m, br)
    assert ev.exact and ev.kind == GRAZING and ev.term == "torque_link" and "removed" in ev.how
    assert ev.speed / V0 == pytest.approx(0.78078963, abs=1e-7)  # ours
    assert br.points[-1].speed < ev.speed
    for p in br.points[-5:-1:2]:
        assert locate_event(m, p, "grazing").speed == pytest.approx(ev.speed, rel=1e-12)
    full = EventChain(m, br.points[-1].speed, br.points[-1], GRAZING)
    with pytest.raises(ConvergenceError):
        full.solve()
    (k,) = full.vanishing(full.z_best)
    reduced, z = full.without(k, full.z_best)
    norms = []
    for _ in range(3):
        F = reduced.residual(z)
        norms.append(float(np.max(np.abs(F))))
        z = z + np.linalg.solve(reduced.jacobian(z, F), -F)
    assert norms[1] < 1e-3 * norms[0] and float(np.max(np.abs(reduced.residual(z)))) < 1e-13  # quadratic
    assert reduced.admissible(z) and reduced.cycle(z).speed == pytest.approx(ev.speed, rel=1e-12)
    nq = full.n - 1
    z_full = np.insert(z, nq + k, 0.0)
    assert float(np.max(np.abs(full.residual(z_full)))) < 1e-13


def test_cli_branch_to_end_reports_the_grazing_and_the_branch_past_it(capsys, stick_slip_up):
    """``shimmy branch --to-end --json``: the stick-slip branch at 0.765 V0 (Fig. 3 gear, below the
    symmetric branch's grazing) grazes on the way up; the event is located (the same speed as
    branch_end_event from a continuation of its own) and the branch past it is in ``continued``."""
    import json

    from shimmylib.cli import main

    status = main(["branch", "--coulomb", "100 lbf*in", "--freeplay", "1e-4 rad", "--from", "0.765", "--to", "0.9",
                   "--method", "shooting", "--to-end", "--json"])
    out, err = capsys.readouterr()
    assert status == 0, err
    data = json.loads(out)
    (ev,) = data["events"]
    assert ev["kind"] == "grazing" and ev["exact"] and ev["term"] == "torque_link"
    assert ev["speed_ratio"] == pytest.approx(0.78078963, abs=1e-7)  # ours
    m, V0, own = stick_slip_up
    last = data["points"][-1]
    assert data["points"][0]["speed_ratio"] < ev["speed_ratio"] and abs(ev["speed_ratio"] - last["speed_ratio"]) < 1e-3
    again = branch_end_event(m, own)
    assert ev["speed_m_s"] == pytest.approx(again.speed, rel=1e-12)
    assert data["continued"] and all(c["points"][0]["speed_ratio"] > ev["speed_ratio"] for c in data["continued"])


def test_sticking_curve_passes_through_the_one_parameter_onsets_and_the_similarity_law(fig3_down):
    """The onset of sticking on the stick-slip branch past the Fig. 3 grazing (V/V0 = 0.690783),
    continued in (V, C_cf) with event_curve(kind="sticking") from a shooting cycle just above it:
    its point at the gear's own 100 lbf*in and at 99 lbf*in is the sticking onset that
    interior_events finds on the one-parameter branch (continued from 0.9 V0 down, past its
    grazing) at that friction (1e-6 in V/V0); the curve in the gear with C_cf and theta_fp both
    doubled (from the cycle's state doubled) lands at 2 C_cf on the same speed (1e-9), twice the
    amplitude. (At 90 lbf*in the one-parameter stick-slip branch ends at a second grazing,
    V/V0 = 0.6255, above the curve's 0.6143, and is not continued past it: no comparison there.)"""
    import dataclasses

    from shimmylib.exact.grazing import STICKING, interior_events

    m, V0, br = fig3_down
    lbf_in = 0.1129848290276167
    (past,) = br.continued
    (ev,) = [e for e in interior_events(m, past) if e.kind == STICKING]
    above = min((p for p in past.points if p.speed > ev.speed), key=lambda p: p.speed)
    stations = [99 * lbf_in, 100 * lbf_in]
    pts, why = event_curve(m, "coulomb_friction", 60 * lbf_in, 150 * lbf_in, above, STICKING, stations=stations)
    assert why
    values = [p.value for p in pts]
    assert values == sorted(values)

    def at(points, s):
        found = [q for q in points if abs(q.value - s) < 1e-12 * s]
        assert found, s
        return found[0]

    p100, p99 = at(pts, 100 * lbf_in), at(pts, 99 * lbf_in)
    assert p100.speed / V0 == pytest.approx(ev.speed / V0, abs=1e-6)
    assert p100.speed / V0 == pytest.approx(0.69078348901, abs=1e-9)  # ours (the one-parameter test above)
    m99 = with_parameter(m, "coulomb_friction", 99 * lbf_in)
    (ev99,) = [e for b in api.full_branch(m99, 0.9 * V0, 0.3 * V0, past_events=2).continued for e in interior_events(m99, b)
               if e.kind == STICKING]
    assert ev99.exact and abs(ev99.speed - ev.speed) > 5e-3 * V0  # another onset, found on its own branch
    assert p99.speed / V0 == pytest.approx(ev99.speed / V0, abs=1e-6)
    # where the curve goes (ours): from about 88.24 lbf*in (V/V0 = 0.6003) to 100.65 lbf*in (0.6961),
    # each end where the cycle's event sequence changes
    assert values[0] / lbf_in == pytest.approx(88.245, abs=0.01) and values[-1] / lbf_in == pytest.approx(100.652, abs=0.01)
    # the similarity law: (2 C_cf, 2 theta_fp) leaves the sticking speed unchanged, doubles the amplitude
    m2 = _model("200 lbf*in", "2e-4 rad")
    above2 = dataclasses.replace(above, state=tuple(2 * x for x in above.state), amplitude=2 * above.amplitude)
    pts2, _ = event_curve(m2, "coulomb_friction", 170 * lbf_in, 230 * lbf_in, above2, STICKING,
                          stations=[2 * s for s in stations])
    for s, p in ((99 * lbf_in, p99), (100 * lbf_in, p100)):
        q = at(pts2, 2 * s)
        assert q.speed == pytest.approx(p.speed, rel=1e-9)
        assert q.amplitude == pytest.approx(2 * p.amplitude, rel=1e-9)
