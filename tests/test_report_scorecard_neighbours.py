"""The scorecard's allowed error: its neighbouring exact cycles (speed ratio +- half a unit, the Table B2
half-unit gears) are the claim's cycle continued by Newton shooting; they must be the cycles the full
limit_cycles (section-map scans) selects, and a failed continuation must fall back to it."""

import dataclasses

import pytest

from shimmylib import claims
from shimmylib.replication import scorecard
from shimmylib.replication.data import _default_rules
from shimmylib.replication.table_b2 import half_units


@pytest.fixture(scope="module")
def fig3():
    c = claims.load_claims()
    claim = next(x for x in c.claims if x.id == "fig3-frequency-integration-1.32")
    study = claims.Study.from_setting(c.settings[claim.setting])
    return claim, study


def test_the_continued_neighbours_are_the_cycles_the_full_search_selects(fig3):
    claim, study = fig3
    assert claim.compare == "exact" and claim.kind == "value"
    seed = study.cycle(claim.speed_ratio, "exact", claim.cycle)
    h = _default_rules().ratio_half_unit
    names = sorted(half_units())
    neighbours = [(study, claim.speed_ratio + h), (study, claim.speed_ratio - h),
                  (study.variant(names[0], half_units()[names[0]]), claim.speed_ratio),
                  (study.variant(names[-1], half_units()[names[-1]]), claim.speed_ratio)]
    for st, r in neighbours:
        near = scorecard._near_point(st, claim, "exact", r, seed=seed)
        full = scorecard._point(st, claim, "exact", r)
        assert near == pytest.approx(full, rel=1e-11, abs=0), (r, near, full)  # the same cycle (Newton's own tolerance)
        assert abs(near - scorecard._point(study, claim, "exact")) > 0  # a neighbour, not the seed again


def test_a_continuation_that_fails_falls_back_to_the_full_search(fig3, monkeypatch):
    from shimmylib import cache

    claim, study = fig3
    seed = study.cycle(claim.speed_ratio, "exact", claim.cycle)
    r = claim.speed_ratio + _default_rules().ratio_half_unit
    full = scorecard._point(study, claim, "exact", r)
    monkeypatch.setattr(cache, "continued_cycle", lambda model, speed, seed: None)
    assert scorecard._near_point(study, claim, "exact", r, seed=seed) == full
    # a continued cycle of the other stability is not taken either
    other = dataclasses.replace(seed, stable=not seed.stable, amplitude=2 * seed.amplitude)
    monkeypatch.setattr(cache, "continued_cycle", lambda model, speed, s: other)
    assert scorecard._near_point(study, claim, "exact", r, seed=seed) == full
