"""cache.limit_cycles: the perturbation guesses are optional only where the method does not apply
(no V0); any other exception from them propagates (an exception is a failure, never 'no guesses')."""

import pytest

from shimmylib import ShimmyModel, appendix_b, cache, nonlinearities_from
from shimmylib import multiple_scales as ms

V0 = 4.985013233598139


def test_an_exception_from_the_perturbation_guess_propagates(monkeypatch):
    monkeypatch.delenv("SHIMMY_CACHE_DIR", raising=False)
    m = ShimmyModel(appendix_b(), nonlinearities_from("100 lbf*in", "1e-4 rad"))

    def broken(*args, **kwargs):
        raise RuntimeError("broken perturbation solver")

    monkeypatch.setattr(ms, "limit_cycles", broken)
    with pytest.raises(RuntimeError, match="broken perturbation solver"):
        cache.limit_cycles(m, 1.32 * V0, "exact")
