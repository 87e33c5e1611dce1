"""Mutations that must turn the acceptance tests red, each proven by a test of its own.

The mutation is applied by monkeypatching (in this process, or in the notebook's kernel by a
cell inserted into a temporary copy of the notebook), and the run is expected to fail. The
third mutation (a Table B2 parameter of data/appendix_b.toml changed by 2 %) is
tests/test_claims.py::test_mutation_a_2_percent_change_fails_the_table_b2_test.
"""

from pathlib import Path

import nbformat
import papermill
import pytest
from papermill.exceptions import PapermillExecutionError

from shimmylib import claims
from shimmylib.multiple_scales import MultipleScales
from shimmylib.replication.assertions import Asserter

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"


def _assert_claim(claim_id):
    """What a notebook's assertion cell does for one claim, in this process."""
    C = claims.load_claims()
    c = C.by_id(claim_id)
    studies = {c.setting: claims.Study.from_setting(C.settings[c.setting])}
    rows = claims.scorecard([c], studies)
    Asserter(rows, [c], studies).check(claim_id)


def test_the_unmutated_assertion_passes():
    _assert_claim("fig2-frequency-perturbation-0.2")


def test_mutation_multiple_scales_frequency_shifted_1_percent_fails(monkeypatch):
    original = MultipleScales.frequency
    monkeypatch.setattr(MultipleScales, "frequency", lambda self, a, v: 1.01 * original(self, a, v))
    with pytest.raises(AssertionError, match="closed forms"):
        _assert_claim("fig2-frequency-perturbation-0.2")


def test_mutation_exact_numerics_raising_fails_the_assertion(monkeypatch):
    import shimmylib.orbits

    def boom(*args, **kwargs):
        raise RuntimeError("mutated: the exact numerics raise")

    monkeypatch.setattr(shimmylib.orbits, "limit_cycles", boom)
    with pytest.raises(RuntimeError, match="mutated"):
        _assert_claim("fig2-frequency-integration-0.2")


_RAISE = """
import shimmylib.orbits
def _boom(*args, **kwargs):
    raise RuntimeError("mutated: the exact numerics raise")
shimmylib.orbits.limit_cycles = _boom
shimmylib.orbits.continue_branch = _boom
"""


def test_mutation_exact_numerics_raising_fails_a_notebook(tmp_path):
    """Notebook 03 with the exact numerics made to raise (a cell after its parameters) fails."""
    nb = nbformat.read(NOTEBOOKS / "03_freeplay_only.ipynb", as_version=4)
    i = next(k for k, c in enumerate(nb.cells) if "parameters" in c.get("metadata", {}).get("tags", []))
    nb.cells.insert(i + 1, nbformat.v4.new_code_cell(_RAISE))
    src = tmp_path / "03_mutated.ipynb"
    nbformat.write(nb, src)
    with pytest.raises(PapermillExecutionError, match="mutated"):
        papermill.execute_notebook(str(src), str(tmp_path / "out.ipynb"), cwd=str(NOTEBOOKS), progress_bar=False)
