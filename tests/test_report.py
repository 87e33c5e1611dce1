"""The report: papermill runs, the scorecard is collected, and the write is atomic."""

import nbformat
import pytest

from shimmylib import claims, report


def _notebook(path, cells, parameters='output_dir = ""\nx = 1'):
    nb = nbformat.v4.new_notebook()
    p = nbformat.v4.new_code_cell(parameters)
    p.metadata["tags"] = ["parameters"]
    nb.cells = [nbformat.v4.new_markdown_cell("# test"), p] + [nbformat.v4.new_code_cell(c) for c in cells]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, str(path))
    return path


_WRITE_ROW = """
from pathlib import Path
from shimmylib import claims
c = claims.load_claims().claims[0]
row = {k: "" for k in claims.SCORECARD_COLUMNS}
row.update(claim_id=c.id, figure=c.figure, verdict="reproduced")
claims.write_scorecard([row], Path(output_dir) / "scorecard.csv")
(Path(output_dir) / "x.txt").write_text(str(x))
"""


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A good report of one notebook, built once for the tests of this module."""
    root = tmp_path_factory.mktemp("rep")
    good = _notebook(root / "01_good.ipynb", [_WRITE_ROW])
    out = root / "reports"
    out.mkdir()
    (out / ".gitkeep").touch()
    result = report.build_report(out, [good], parameters={"01_good": {"x": 5}}, progress=False)
    return root, good, out, result


def test_a_report_is_written(built):
    root, good, out, result = built
    for name in ("index.html", "scorecard.csv", "01_good.ipynb", "01_good.html", ".gitkeep"):
        assert (out / name).is_file(), name
    assert (out / "01_good" / "x.txt").read_text() == "5"  # papermill parameters reach the notebook
    rows = claims.read_scorecard(out / "scorecard.csv")
    assert [r["claim_id"] for r in rows] == [claims.load_claims().claims[0].id]
    assert tuple(rows[0]) == claims.SCORECARD_COLUMNS
    index = (out / "index.html").read_text()
    assert "01_good.html" in index and "Errata" in index and "not evaluated" in index
    assert result["counts"]["reproduced"] == 1
    assert not [p for p in root.iterdir() if p.name.startswith(".reports-")]  # no temporary left


def test_a_failing_notebook_leaves_the_last_good_report(built, capsys):
    root, good, out, _ = built
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    bad = _notebook(root / "02_bad.ipynb", ["y = 2", "assert y == 3, 'the deliberate failure'"])
    with pytest.raises(report.ReportError) as err:
        report.build_report(out, [good, bad], progress=False)
    message = str(err.value)
    assert "02_bad.ipynb" in message and "cell 3" in message and "the deliberate failure" in message
    assert err.value.notebook == "02_bad.ipynb" and err.value.cell == 3
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert not [p for p in root.iterdir() if p.name.startswith(".reports-")]
    # the command line: non-zero exit and one line naming the notebook and the cell
    code = report.main(["--output-dir", str(out), "--notebook", str(bad), "--quiet"])
    assert code == 1
    line = capsys.readouterr().err.strip()
    assert "02_bad.ipynb" in line and "cell 3" in line and len(line.splitlines()) == 1
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


def test_parameters_for_an_unknown_notebook_are_refused(built):
    root, good, out, _ = built
    with pytest.raises(report.ReportError, match="unknown notebook"):
        report.build_report(out, [good], parameters={"99_none": {}}, progress=False)


def test_default_notebooks_are_the_numbered_ones():
    names = [p.name for p in report.default_notebooks()]
    assert names == sorted(names)
    assert all(n[:2].isdigit() for n in names)
