"""Notebook 01 runs through papermill with another tyre, without edits (issue 2, item 7)."""

import csv
from pathlib import Path

import papermill
import pytest

from shimmylib import ShimmyModel, appendix_b
from shimmylib.linear import critical_speeds

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "01_linear_shimmy_speed.ipynb"


def test_notebook_01_with_another_tyre(tmp_path):
    tyre = {"relaxation_length": "14 in", "lateral_stiffness": "5000 lbf/in"}
    papermill.execute_notebook(
        str(NOTEBOOK), str(tmp_path / "out.ipynb"), cwd=str(NOTEBOOK.parent), progress_bar=False,
        parameters={"overrides": tyre, "output_dir": str(tmp_path / "files")},
    )
    with open(tmp_path / "files" / "critical_speeds.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    expected = critical_speeds(ShimmyModel(appendix_b().with_values(**tyre)), (0.5, 300.0))
    assert [float(r["V (m/s)"]) for r in rows] == pytest.approx([c.speed for c in expected], rel=1e-12)
    assert expected[0].speed != pytest.approx(4.985013, rel=1e-3)  # another tyre, another V0
    assert (tmp_path / "files" / "eigenvalues_vs_speed.svg").is_file()
