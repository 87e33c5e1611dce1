"""A user's own gear in [state_space] form: the Appendix B gear written so (states reordered,
y in mm, rows reordered, torque in lbf*in, V in in/s) gives the built-in gear's numbers."""

from pathlib import Path

import numpy as np
import pytest

from shimmylib import ShimmyInputError, appendix_a_system, appendix_b, load_system
from shimmylib import multiple_scales as ms
from shimmylib.exact import limit_cycles, periodic_orbit
from shimmylib.linear import critical_speeds, linear_shimmy_speed

FILE = Path(__file__).parent / "data" / "appendix_b_state_space.toml"

#: Every setting of Figs. 1-5: (coulomb friction, freeplay, speed ratios).
SETTINGS = [
    ("100 lbf*in", "0 rad", (1.05, 1.5)),  # Fig. 1
    ("0 lbf*in", "1e-4 rad", (0.3, 0.92)),  # Fig. 2
    ("100 lbf*in", "1e-4 rad", (0.5, 0.92, 1.32)),  # Fig. 3
    ("25 lbf*in", "1e-4 rad", (0.5, 1.2)),  # Fig. 4
    ("50 lbf*in", "1e-4 rad", (0.5, 1.2)),
    ("500 lbf*in", "0.0005 rad", (0.5, 1.2)),  # Fig. 5
    ("500 lbf*in", "0.00075 rad", (0.5, 1.2)),
    ("500 lbf*in", "0.0010 rad", (0.5, 1.2)),
    ("500 lbf*in", "0.0015 rad", (0.5, 1.2)),
]
#: Allowed relative difference (the issue's acceptance bound): the two systems differ only by
#: the rounding of the unit conversions and of the row and state permutation.
RTOL = 1e-9


@pytest.fixture(scope="module")
def file_system():
    return load_system(FILE)


def _pair(file_system, coulomb, freeplay):
    mine = file_system.with_parameter("coulomb_friction", coulomb).with_parameter("freeplay", freeplay)
    built_in = appendix_a_system(appendix_b(), coulomb, freeplay)
    return mine, built_in


def _same_cycles(a, b, what):
    assert len(a) == len(b), what
    for x, y in zip(a, b):
        assert x.amplitude == pytest.approx(y.amplitude, rel=RTOL), what
        assert x.omega == pytest.approx(y.omega, rel=RTOL), what
        assert x.stable == y.stable, what


def test_the_file_reads_as_the_appendix_b_gear(file_system):
    s = file_system
    assert s.states == ("theta", "y", "theta_dot") and s.states[s.output] == "theta"
    assert s.state_units[1] == "m"  # SI inside
    assert [t.name for t in s.nonlinearities] == ["torque_link", "strut"]
    b = appendix_a_system(appendix_b(), "100 lbf*in", "1e-4 rad")
    perm = [1, 2, 0]  # built-in index of each file state
    for V in (1.0, 5.0, 30.0):
        # the same equations up to row order and scale: the same eigenvalues
        assert np.sort_complex(np.linalg.eigvals(s.state_matrix(V))) == pytest.approx(
            np.sort_complex(np.linalg.eigvals(b.state_matrix(V))), rel=1e-12)
    Q = np.array([[2e-4, 1e-5, 0.3], [5e-5, -2e-5, -0.1], [-3e-4, 0.0, 0.0]])
    Fb = b.nonlinear_force(Q[:, np.argsort(perm)])
    Fs = s.nonlinear_force(Q)
    # torque row: file row 2 in lbf*in vs built-in row 0 in N*m (both SI inside)
    assert Fs[:, 2] == pytest.approx(Fb[:, 0], rel=1e-12)


def test_v0_and_omega0_equal_the_built_in_gear(file_system):
    b = appendix_a_system(appendix_b())
    a = critical_speeds(file_system)
    c = critical_speeds(b)
    assert [x.speed for x in a] == pytest.approx([x.speed for x in c], rel=RTOL)
    assert [x.omega for x in a] == pytest.approx([x.omega for x in c], rel=RTOL)
    assert linear_shimmy_speed(file_system).speed == pytest.approx(4.985013233598139, rel=RTOL)


@pytest.mark.parametrize("coulomb, freeplay, ratios", SETTINGS)
def test_perturbation_cycles_equal_the_built_in_gear(file_system, coulomb, freeplay, ratios):
    mine, built_in = _pair(file_system, coulomb, freeplay)
    V0 = linear_shimmy_speed(built_in).speed
    for r in ratios:
        _same_cycles(ms.limit_cycles(mine, r * V0), ms.limit_cycles(built_in, r * V0), (coulomb, freeplay, r))
    a = ms.perturbation_branch(mine, 0.2 * V0, 2.0 * V0)
    b = ms.perturbation_branch(built_in, 0.2 * V0, 2.0 * V0)
    assert [t.speed for t in a.turning_points] == pytest.approx([t.speed for t in b.turning_points], rel=RTOL)


@pytest.mark.parametrize("coulomb, freeplay, ratios", SETTINGS)
def test_shooting_cycles_equal_the_built_in_gear(file_system, coulomb, freeplay, ratios):
    mine, built_in = _pair(file_system, coulomb, freeplay)
    V0 = linear_shimmy_speed(built_in).speed
    found = 0
    for r in ratios:
        b = limit_cycles(built_in, r * V0)
        a = limit_cycles(mine, r * V0)
        _same_cycles(a, b, (coulomb, freeplay, r))
        found += len(b)
        for x, y in zip(a, b):  # Floquet multipliers too (a similarity transform of the same monodromy)
            assert sorted(abs(m) for m in x.multipliers) == pytest.approx(sorted(abs(m) for m in y.multipliers),
                                                                            rel=1e-6, abs=1e-9)
    assert found, "the built-in gear has a cycle at one of these settings"


def test_a_parameter_of_an_entry_by_name(file_system):
    s = file_system.with_parameter("strut.level", "50 lbf*in")
    assert s.parameters["coulomb_friction"] == pytest.approx(50 * 0.1129848290276167, rel=1e-12)
    assert s.with_parameter("torque_link.half_width", 2e-4).parameters["freeplay"] == 2e-4


def _write(tmp_path, text):
    p = tmp_path / "gear.toml"
    p.write_text(text)
    return p


BASE = FILE.read_text()


@pytest.mark.parametrize(
    "edit, message",
    [
        (("    [0.0, 0.000260096, 0.0],\n", "    [0.0, 0.000260096],\n"), r"^params 'gear.toml': \[state_space\] mass: "),
        (('state = "theta_dot"', 'state = "phi_dot"'), r"^params 'gear.toml': nonlinearity 'strut' state: unknown state 'phi_dot'"),
        (('level = "100 lbf*in"', 'level = "100 lbf"'), r"^params 'gear.toml': nonlinearity 'strut' level: got '100 lbf' with dimension"),
        (('half_width = "1e-4 rad"', 'half_width = "1e-4 m"'), r"^params 'gear.toml': nonlinearity 'torque_link' half_width: got '1e-4 m' with dimension"),
        (("    [2268.0, 0.0, 189.0],\n", "    [0.0, 0.0, 0.0],\n"), r"^params 'gear.toml': \[state_space\] mass: the mass matrix is singular"),
        (('speed_unit = "in/s"', 'speed_unit = "in"'), r"^params 'gear.toml': \[state_space\] speed_unit:"),
        (('output     = "theta"', 'output     = "psi"'), r"^params 'gear.toml': \[state_space\] output:"),
        (('gated_by = "torque_link"', 'gated_by = "strut"'), r"^params 'gear.toml': nonlinearity 'strut' gated_by:"),
        # a table beside [state_space] is not ignored: a [nonlinear] table, a misspelt [[nonlinearity]]
        (("[state_space]\n", '[nonlinear]\nfreeplay = "1 rad"\n\n[state_space]\n'),
         r"^params 'gear.toml': \[nonlinear\]: not read beside \[state_space\]"),
        (("[[nonlinearity]]\n", "[[nonlinearty]]\n"), r"^params 'gear.toml': \[nonlinearty\]: not read beside"),
        # the output is the angle every answer reports in rad: not the tyre's deflection (in mm here)
        (('output     = "theta"', 'output     = "y"'), r"^params 'gear.toml': \[state_space\] output: 'y' is in mm; "
                                                       r"expected an angle"),
    ],
)
def test_bad_files_are_one_line_errors_naming_the_field(tmp_path, edit, message):
    text = BASE.replace(*edit)
    assert text != BASE
    with pytest.raises(ShimmyInputError, match=message) as exc:
        load_system(_write(tmp_path, text))
    assert "\n" not in str(exc.value)


def test_coulomb_on_a_state_no_row_determines(tmp_path):
    """Friction on theta_dot put in the tyre row (row 0, the only row with y'): with that row taking
    the friction force nothing determines y' -- a one-line error naming the entry and field."""
    text = BASE.replace('state = "theta_dot"\nrow = 2\nlevel = "100 lbf*in"', 'state = "theta_dot"\nrow = 0\nlevel = "1 m**2/s"')
    assert text != BASE
    with pytest.raises(ShimmyInputError, match=r"^params 'gear.toml': nonlinearity 'strut' state: no row determines"):
        load_system(_write(tmp_path, text))


def test_override_needs_a_single_entry(tmp_path):
    two = BASE + '\n[[nonlinearity]]\nname = "strut2"\nkind = "coulomb"\nstate = "theta_dot"\nrow = 2\nlevel = "5 lbf*in"\n'
    s = load_system(_write(tmp_path, two))
    with pytest.raises(ShimmyInputError, match=r"^coulomb_friction: the system has 2 coulomb entries \(strut, strut2\)"):
        s.with_parameter("coulomb_friction", "10 lbf*in")


def test_shimmy_limit_cycles_on_a_state_space_gear_with_the_damper(capsys):
    """`shimmy limit-cycles --params <state-space file with a damper>` by perturbation and by shooting."""
    import json

    from shimmylib.cli import main

    damper = FILE.parent / "appendix_b_state_space_damper.toml"
    system = load_system(damper)
    assert [t.kind for t in system.nonlinearities] == ["freeplay_spring", "coulomb", "quadratic_damper"]
    found = {}
    for method in ("perturbation", "shooting"):
        status = main(["limit-cycles", "--params", str(damper), "--speed-ratio", "0.92", "--method", method, "--json"])
        out = json.loads(capsys.readouterr().out)
        assert status == 0
        found[method] = out["limit_cycles"]
    # the same cycles as the library calls give (the CLI adds no numerics of its own)
    V = 0.92 * linear_shimmy_speed(system).speed
    (p,) = ms.limit_cycles(system, V)
    assert [c["amplitude_rad"] for c in found["perturbation"]] == pytest.approx([p.amplitude], rel=1e-12)
    first = found["shooting"][0]
    s = periodic_orbit(system, V, (first["amplitude_rad"], 2 * np.pi * first["frequency_hz"]))  # a fixed point
    assert [c["amplitude_rad"] for c in found["shooting"]] == pytest.approx([s.amplitude], rel=1e-9)
    assert all(c["stable"] for c in found["shooting"])
    # the damper damps: a smaller stable cycle than without it
    undamped = limit_cycles(load_system(FILE), V)
    assert found["shooting"][0]["amplitude_rad"] < undamped[0].amplitude
