"""The report: papermill runs, the scorecard is collected, and the write is atomic."""

import os
import stat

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
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
fig = plt.figure(); plt.plot([0, 1]); fig.savefig(Path(output_dir) / "fig1.png")
from IPython.display import Markdown, display
display(Markdown(f'<a id="claim-{c.id}"></a>**{c.id}**'))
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
    # the swapped-in directory has the mode mkdir gives (the umask's), not mkdtemp's 0700
    mask = os.umask(0o022)
    os.umask(mask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o777 & ~mask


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


def _unresolved(out):
    """Relative links and images of index.html that do not resolve (file, and #anchor in its target)."""
    import re
    from urllib.parse import unquote

    index = (out / "index.html").read_text()
    bad = []
    for ref in re.findall(r"(?:href|src)='([^']+)'", index) + re.findall(r'(?:href|src)="([^"]+)"', index):
        if re.match(r"^[a-z]+:", ref):
            continue
        path, _, anchor = unquote(ref).partition("#")
        target = out / path if path else out / "index.html"
        if not target.is_file():
            bad.append(ref)
        elif anchor and f'id="{anchor}"' not in target.read_text(errors="replace") and f"id='{anchor}'" not in target.read_text(errors="replace"):
            bad.append(ref)
    return bad


def test_every_link_and_image_of_the_index_resolves(built):
    root, good, out, result = built
    index = (out / "index.html").read_text()
    assert "<img" in index and "#claim-" in index and "<details>" in index
    assert index.index("class='counts'") < index.index("<img")  # counts first, then the figures
    assert not _unresolved(out), _unresolved(out)


def test_a_broken_link_is_seen(built, tmp_path):
    import shutil

    root, good, out, result = built
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "01_good" / "fig1.png").unlink()
    assert _unresolved(copy)


def test_the_screenshot_is_rendered_or_skipped_saying_so(built):
    root, good, out, result = built
    if report.CHROMIUM.is_file():
        assert (out / "index.png").is_file(), result["screenshot"]
    else:
        assert "skipped" in result["screenshot"] and "chromium" in result["screenshot"]


REPORTS = report.NOTEBOOKS_DIR.parent / "reports"


@pytest.mark.skipif(not (REPORTS / "index.html").is_file(), reason="no report built (make report)")
def test_the_built_report_resolves():
    assert not _unresolved(REPORTS), _unresolved(REPORTS)


def test_index_table_shows_the_harmonic_balance_value_and_its_gap():
    r = dict({k: "" for k in claims.SCORECARD_COLUMNS}, claim_id="fig3-amplitude-1.32", figure="Fig. 3", kind="value", verdict="reproduced",
             harmonic_balance_value="0.00020489", harmonic_balance_gap="-0.0433")
    html_table = report._claims_table([r])
    assert "harmonic balance (gap to exact)" in html_table
    assert "0.00020489 (-4.3 %)" in html_table
    assert report._harmonic_balance_cell(dict(r, harmonic_balance_value="", harmonic_balance_gap="")) == ""
