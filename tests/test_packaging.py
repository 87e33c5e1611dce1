"""A library a host program can embed: the wheel carries data/, and pint is left to the host."""

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pint
import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_importing_shimmylib_leaves_the_host_registry_alone():
    code = (
        "import pint; host = pint.get_application_registry().get();"
        "import shimmylib; from shimmylib.units import ureg;"
        "after = pint.get_application_registry().get();"
        "print(after is host, after is not ureg)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["True", "True"]


def test_a_quantity_of_the_host_registry_is_accepted():
    from shimmylib.units import to_si, ureg

    host = pint.UnitRegistry()
    assert host is not ureg
    assert to_si(host.Quantity(100, "lbf*in"), "torque", "coulomb_friction") == pytest.approx(11.298482902761672, rel=1e-12)
    assert to_si(host.Quantity("1e-4 rad"), "angle", "freeplay") == pytest.approx(1e-4, rel=1e-15)


def test_the_data_files_are_package_resources():
    from importlib.resources import files

    from shimmylib.parameters import DATA_DIR

    names = {p.name for p in files("shimmylib.data").iterdir() if p.name.endswith(".toml")}
    assert {"appendix_b.toml", "claims.toml", "errata.toml"} <= names
    assert DATA_DIR.resolve() == (ROOT / "data").resolve()  # editable install: data/ of the checkout


def _source_files():
    py = {p.relative_to(ROOT).as_posix() for p in (ROOT / "shimmylib").rglob("*.py")}
    data = {f"shimmylib/data/{p.name}" for p in (ROOT / "data").glob("*.toml")}
    return py | data


#: The installer that ``make install`` puts beside the interpreter (uv: the wheel built and
#: installed in 1.5 s where pip takes 4.4 s); without it, pip.
UV = Path(sys.executable).with_name("uv")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """The wheel, built from a copy of the tree (no build/ or egg-info left in the checkout)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(ROOT / "shimmylib", src / "shimmylib", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "data", src / "data", ignore=shutil.ignore_patterns("__pycache__"))
    dist = tmp / "dist"
    build = ([str(UV), "build", "--wheel", "--quiet", "--out-dir", str(dist), str(src)] if UV.exists() else
             [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "--disable-pip-version-check",
              "-w", str(dist), str(src)])
    subprocess.run(build, check=True, capture_output=True, text=True, timeout=300)
    (whl,) = dist.glob("shimmylib-*.whl")
    return whl


def test_the_wheel_holds_every_module_and_data_file(wheel):
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
    missing = sorted(_source_files() - names)
    assert not missing, f"not in the wheel (add the package to [tool.setuptools] packages): {missing}"


def test_a_plain_install_works_from_any_directory(wheel, tmp_path):
    target = tmp_path / "site"
    install = ([str(UV), "pip", "install", "--no-deps", "--quiet", "--python", sys.executable] if UV.exists() else
               [sys.executable, "-m", "pip", "install", "--no-deps", "--quiet", "--disable-pip-version-check"])
    subprocess.run(install + ["--target", str(target), str(wheel)], check=True, capture_output=True, text=True,
                   timeout=300)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    # isolated mode (-I: no checkout, no PYTHONPATH, no user site); the installed package first,
    # then the test environment's dependencies (whose editable shimmylib comes after it)
    deps = [p for p in sys.path if p.endswith("site-packages")]
    code = "import sys; from shimmylib.cli import main; sys.exit(main(['critical', '--json']))"
    run = subprocess.run([sys.executable, "-I", "-c", f"import sys; sys.path[:0] = {[str(target), *deps]!r}; {code}"],
                         cwd=elsewhere, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    speeds = json.loads(run.stdout)["critical_speeds"]
    assert speeds[0]["speed_in_s"] == pytest.approx(196.260, abs=5e-4)
    where = subprocess.run([sys.executable, "-I", "-c", f"import sys; sys.path[:0] = {[str(target), *deps]!r}; "
                            "import shimmylib.parameters as p; print(p.DATA_DIR)"],
                           cwd=elsewhere, capture_output=True, text=True, timeout=60)
    assert Path(where.stdout.strip()).resolve() == (target / "shimmylib" / "data").resolve()
