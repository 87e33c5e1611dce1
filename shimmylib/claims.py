"""The paper's claims (``data/claims.toml``) and their verdicts against our numbers.

Every quantitative statement of Secs. IV-V of Gordon (2002) and its figures is one entry
of ``data/claims.toml``; this module loads and validates that file, evaluates each claim
against our perturbation solution (:mod:`shimmylib.multiple_scales`) and our exact
numerics (:mod:`shimmylib.orbits`), and writes the scorecard.

Verdict rules (:func:`verdict`)
-------------------------------
Let ``P`` be our perturbation value and ``E`` our exact value of the quantity (peak
theta of the cycle, rad; its frequency, Hz; or the speed ratio of a turning point), and
``d = 100 (P - E) / E`` their relative difference in per cent, the quantity the paper's
percentages state ("the amplitude predicted by the perturbation solution is about 15.5 %
lower than that obtained from numerical integration" is ``d = -15.5``). ``X`` is the
paper's value and ``T`` the claim's tolerance (absolute, in the claim's unit).

``value`` (an absolute value: Hz, V/V0)
    ``reproduced`` if ``|ours - X| <= T``, where ``ours`` is ``P`` or ``E`` as the claim's
    ``compare`` says; else ``not_reproduced``.
``difference`` ("about X % lower / higher")
    ``reproduced`` if ``d`` has the stated sign (when the paper states one) and
    ``| |d| - X | <= T``: our difference reproduces the paper's difference.
    Otherwise ``within_bound`` if ``|d| <= X``: our perturbation solution is within the
    paper's stated error of our exact numerics, although the difference is not the
    paper's. Otherwise ``not_reproduced``.
``bound`` ("less than X %")
    ``reproduced`` if ``|d| < X + T`` and ``d`` has the stated sign (when stated);
    ``within_bound`` if the magnitude satisfies the bound but the sign is the other one;
    else ``not_reproduced``.
``qualitative``
    A named check (:data:`CHECKS`) evaluated for each of the claim's ``methods``;
    ``reproduced`` if it holds for every one of them, else ``not_reproduced``.

A claim that cannot be evaluated (no cycle of the stated stability, a solver failure) is
``not_reproduced`` with the reason. No rule is ever loosened to let a number pass: a claim
we do not reproduce is recorded with our value and the reason, and its ``expected_verdict``
in the data file says so, so that :func:`assert_expected_verdicts` sees any change.
"""

import csv
import html
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .errors import ShimmyInputError
from .parameters import DATA_DIR, appendix_b, load_gear, nonlinearities_from

__all__ = [
    "CLAIMS_FILE",
    "VERDICTS",
    "KINDS",
    "SCORECARD_COLUMNS",
    "CHECKS",
    "ClaimsFileError",
    "Setting",
    "Claim",
    "Claims",
    "Verdict",
    "Study",
    "load_claims",
    "relative_difference",
    "verdict",
    "select_cycle",
    "distinct_cycles",
    "paper_procedure_frequency",
    "prefetch",
    "evaluate",
    "scorecard",
    "paper_setting",
    "studies_for_figure",
    "write_scorecard",
    "read_scorecard",
    "summary",
    "expected_verdict_mismatches",
    "assert_expected_verdicts",
    "table_html",
]

CLAIMS_FILE = DATA_DIR / "claims.toml"

VERDICTS = ("reproduced", "within_bound", "not_reproduced")
#: Verdict of a row computed with parameters other than the paper's (not in the scorecard).
NOT_COMPARED = "not_compared"
KINDS = ("difference", "bound", "value", "qualitative")
QUANTITIES = ("amplitude", "frequency", "turning_point", "existence", "trend", "stability")
DIRECTIONS = ("lower", "higher", "unstated")
METHODS = ("perturbation", "exact")

SCORECARD_COLUMNS = (
    "claim_id",
    "figure",
    "quantity",
    "speed_ratio",
    "paper_value",
    "perturbation_value",
    "exact_value",
    "verdict",
    "our_value",
    "unit",
    "value_unit",
    "kind",
    "direction",
    "tolerance",
    "expected_verdict",
    "reason",
    "explanation",
)

#: Slack for floating-point representation of decimal tolerances (per cent, Hz, V/V0).
_EPS = 1e-9


class ClaimsFileError(ValueError):
    """The claims file does not follow its schema; the message names the claim and field."""


# ------------------------------------------------------------------------------------------
# The data file
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Setting:
    """The gear and nonlinear terms of one figure of the paper (a ``[settings.*]`` table).

    Attributes
    ----------
    name : str
        The key, e.g. ``"fig3"``.
    figure : str
    gear : str
        ``"appendix_b"`` or a path to a gear TOML file.
    coulomb_friction, freeplay : str
        Pint strings, e.g. ``"100 lbf*in"``, ``"1.0e-4 rad"``.
    """

    name: str
    figure: str
    gear: str
    coulomb_friction: str
    freeplay: str

    def gear_parameters(self):
        """The :class:`~shimmylib.parameters.GearParameters` of the setting."""
        return appendix_b() if self.gear == "appendix_b" else load_gear(self.gear)

    def nonlinearities(self):
        """The :class:`~shimmylib.parameters.Nonlinearities` of the setting."""
        return nonlinearities_from(self.coulomb_friction, self.freeplay)

    def model(self):
        """The :class:`~shimmylib.model.ShimmyModel` of the setting."""
        from .model import ShimmyModel

        return ShimmyModel(self.gear_parameters(), self.nonlinearities())


@dataclass(frozen=True)
class Claim:
    """One statement of the paper (a ``[[claim]]`` entry); see the header of the data file."""

    id: str
    figure: str
    section: str
    quantity: str
    kind: str
    quote: str
    setting: str = ""
    settings: tuple = ()
    cycle: str = ""
    speed_ratio: float = None
    speed_ratios: tuple = ()
    speed_range: tuple = ()
    compare: str = ""
    paper_value: float = None
    unit: str = ""
    direction: str = "unstated"
    tolerance: float = None
    tolerance_reason: str = ""
    check: str = ""
    methods: tuple = ()
    expected_verdict: str = ""
    explanation: str = ""

    @property
    def setting_names(self):
        """The settings the claim is about (one for most claims)."""
        return tuple(self.settings) if self.settings else (self.setting,)

    @property
    def value_unit(self):
        """Unit of our perturbation and exact values: rad, Hz, V/V0, or '' (qualitative)."""
        return {"amplitude": "rad", "frequency": "Hz", "turning_point": "V/V0"}.get(self.quantity, "")


@dataclass(frozen=True)
class Claims:
    """The validated content of the claims file."""

    settings: dict
    claims: tuple

    def __iter__(self):
        return iter(self.claims)

    def __len__(self):
        return len(self.claims)

    def by_id(self, claim_id):
        """The claim with id ``claim_id`` (KeyError if none)."""
        for c in self.claims:
            if c.id == claim_id:
                return c
        raise KeyError(claim_id)

    def for_figure(self, *figures):
        """The claims of the given figures (``"Fig. 1"``, ...), in file order."""
        return tuple(c for c in self.claims if c.figure in figures)

    def settings_of(self, claims):
        """The :class:`Setting` objects used by ``claims``, by name."""
        names = []
        for c in claims:
            for n in c.setting_names:
                if n not in names:
                    names.append(n)
        return {n: self.settings[n] for n in names}


_CLAIM_FIELDS = {f for f in Claim.__dataclass_fields__}
_REQUIRED = ("id", "figure", "section", "quantity", "kind", "quote")
_REQUIRED_BY_KIND = {
    "difference": ("paper_value", "unit", "direction", "tolerance", "tolerance_reason"),
    "bound": ("paper_value", "unit", "direction", "tolerance", "tolerance_reason"),
    "value": ("paper_value", "unit", "compare", "tolerance", "tolerance_reason"),
    "qualitative": ("check", "methods"),
}


def load_claims(path=CLAIMS_FILE):
    """Load and validate the claims file.

    Parameters
    ----------
    path : str or pathlib.Path
        Default: ``data/claims.toml``.

    Returns
    -------
    Claims

    Raises
    ------
    ClaimsFileError
        On any departure from the schema (a missing or unknown field, an unknown kind,
        setting, check or verdict, a duplicate id, a negative tolerance, ...).
    """
    path = Path(path)
    with path.open("rb") as fh:
        doc = tomllib.load(fh)
    if doc.get("schema_version") != 1:
        raise ClaimsFileError(f"{path.name}: schema_version must be 1")
    settings = {}
    for name, table in doc.get("settings", {}).items():
        missing = [k for k in ("figure", "gear", "coulomb_friction", "freeplay") if k not in table]
        if missing:
            raise ClaimsFileError(f"settings.{name}: missing field '{missing[0]}'")
        try:
            nonlinearities_from(table["coulomb_friction"], table["freeplay"])
        except ShimmyInputError as exc:
            raise ClaimsFileError(f"settings.{name}: {exc}") from None
        settings[name] = Setting(name, table["figure"], table["gear"], table["coulomb_friction"], table["freeplay"])
    claims, seen = [], set()
    for i, entry in enumerate(doc.get("claim", [])):
        cid = entry.get("id", f"#{i}")
        unknown = sorted(set(entry) - _CLAIM_FIELDS)
        if unknown:
            raise ClaimsFileError(f"claim {cid}: unknown field '{unknown[0]}'")
        for key in _REQUIRED:
            if key not in entry:
                raise ClaimsFileError(f"claim {cid}: missing field '{key}'")
        if cid in seen:
            raise ClaimsFileError(f"claim {cid}: duplicate id")
        seen.add(cid)
        kind = entry["kind"]
        if kind not in KINDS:
            raise ClaimsFileError(f"claim {cid}: kind '{kind}' is not one of {', '.join(KINDS)}")
        for key in _REQUIRED_BY_KIND[kind]:
            if key not in entry:
                raise ClaimsFileError(f"claim {cid}: a '{kind}' claim needs field '{key}'")
        if entry["quantity"] not in QUANTITIES:
            raise ClaimsFileError(f"claim {cid}: quantity '{entry['quantity']}' is not one of {', '.join(QUANTITIES)}")
        if "setting" not in entry and "settings" not in entry:
            raise ClaimsFileError(f"claim {cid}: needs 'setting' or 'settings'")
        names = entry.get("settings") or [entry.get("setting")]
        for n in names:
            if n not in settings:
                raise ClaimsFileError(f"claim {cid}: unknown setting '{n}'")
        if kind != "qualitative":
            if not isinstance(entry["paper_value"], (int, float)):
                raise ClaimsFileError(f"claim {cid}: paper_value must be a number")
            if not entry["tolerance"] >= 0:
                raise ClaimsFileError(f"claim {cid}: tolerance must be at least 0")
            if entry["quantity"] == "turning_point":
                if len(entry.get("speed_range", ())) != 2:
                    raise ClaimsFileError(f"claim {cid}: a turning-point claim needs speed_range = [from, to]")
            elif "speed_ratio" not in entry:
                raise ClaimsFileError(f"claim {cid}: needs speed_ratio")
            if entry["quantity"] in ("amplitude", "frequency") and entry.get("cycle") not in ("stable", "unstable"):
                raise ClaimsFileError(f"claim {cid}: needs cycle = 'stable' or 'unstable'")
        if kind in ("difference", "bound") and entry["direction"] not in DIRECTIONS:
            raise ClaimsFileError(f"claim {cid}: direction must be one of {', '.join(DIRECTIONS)}")
        if kind in ("difference", "bound") and entry["unit"] != "%":
            raise ClaimsFileError(f"claim {cid}: a {kind} claim is in per cent (unit = '%')")
        if kind == "value" and entry["compare"] not in METHODS:
            raise ClaimsFileError(f"claim {cid}: compare must be one of {', '.join(METHODS)}")
        if kind == "qualitative":
            if entry["check"] not in CHECKS:
                raise ClaimsFileError(f"claim {cid}: unknown check '{entry['check']}'")
            if not entry["methods"] or any(m not in METHODS for m in entry["methods"]):
                raise ClaimsFileError(f"claim {cid}: methods must be a non-empty list of {', '.join(METHODS)}")
        ev = entry.get("expected_verdict", "")
        if ev and ev not in VERDICTS:
            raise ClaimsFileError(f"claim {cid}: expected_verdict '{ev}' is not one of {', '.join(VERDICTS)}")
        if ev == "not_reproduced" and not entry.get("explanation"):
            raise ClaimsFileError(f"claim {cid}: a claim not reproduced needs an explanation")
        values = dict(entry)
        for key in ("settings", "speed_ratios", "speed_range", "methods"):
            if key in values:
                values[key] = tuple(values[key])
        claims.append(Claim(**values))
    if not claims:
        raise ClaimsFileError(f"{path.name}: no [[claim]] entries")
    return Claims(settings, tuple(claims))


# ------------------------------------------------------------------------------------------
# The verdict rules
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Verdict:
    """The outcome of a claim.

    Attributes
    ----------
    verdict : str
        One of :data:`VERDICTS`.
    our_value : float or str
        What was compared with the paper's value: our relative difference in per cent
        (difference, bound), the compared absolute value (value), or ``"holds"`` /
        ``"fails"`` (qualitative).
    reason : str
        Why this verdict, in words, with the numbers.
    """

    verdict: str
    our_value: object
    reason: str


def relative_difference(perturbation, exact):
    """``100 (P - E) / E``: the perturbation solution's difference from the exact one, per cent."""
    return 100.0 * (perturbation - exact) / exact


def _sign_ok(direction, d):
    if direction == "lower":
        return d < 0
    if direction == "higher":
        return d > 0
    return True


def verdict(claim, perturbation_value, exact_value):
    """The verdict of ``claim`` given our perturbation and exact values (module docstring rules).

    Parameters
    ----------
    claim : Claim
    perturbation_value, exact_value : float, bool or None
        Numbers in :attr:`Claim.value_unit` for quantitative claims; for a qualitative
        claim, whether its check holds for that method (``None`` if not required).
        ``None`` for a required number means it could not be computed.

    Returns
    -------
    Verdict
    """
    kind, x, tol = claim.kind, claim.paper_value, claim.tolerance
    if kind == "qualitative":
        failing = [
            m
            for m, v in (("perturbation", perturbation_value), ("exact", exact_value))
            if m in claim.methods and v is not True
        ]
        if failing:
            return Verdict("not_reproduced", "fails", f"does not hold for the {' and '.join(failing)} solution")
        return Verdict("reproduced", "holds", f"holds for the {' and '.join(claim.methods)} solution")

    if kind == "value":
        ours = perturbation_value if claim.compare == "perturbation" else exact_value
        if ours is None or not math.isfinite(ours):
            return Verdict("not_reproduced", None, f"no {claim.compare} value could be computed")
        delta = ours - x
        if abs(delta) <= tol + _EPS:
            return Verdict("reproduced", ours, f"{ours:.4g} {claim.unit} vs the paper's {x:g} (within {tol:g})")
        return Verdict(
            "not_reproduced", ours, f"{ours:.4g} {claim.unit} vs the paper's {x:g}: off by {delta:+.3g}, beyond {tol:g}"
        )

    missing = [m for m, v in (("perturbation", perturbation_value), ("exact", exact_value)) if v is None]
    if missing:
        return Verdict("not_reproduced", None, f"no {' or '.join(missing)} value could be computed")
    d = relative_difference(perturbation_value, exact_value)
    word = "lower" if d < 0 else "higher"
    said = f"perturbation {abs(d):.3g} % {word} than exact; the paper says "
    said += ("about " if kind == "difference" else "less than ") + f"{x:g} %"
    said += f" {claim.direction}" if claim.direction != "unstated" else ""
    sign_ok = _sign_ok(claim.direction, d)
    if kind == "difference":
        if sign_ok and abs(abs(d) - x) <= tol + _EPS:
            return Verdict("reproduced", d, f"{said} (within {tol:g} pp)")
        if abs(d) <= x + _EPS:
            why = "the other sign" if not sign_ok else f"not within {tol:g} pp of it"
            return Verdict("within_bound", d, f"{said}: within the stated error, but {why}")
        why = "" if sign_ok else ", and of the other sign"
        return Verdict("not_reproduced", d, f"{said}: larger than the stated error{why}")
    # bound
    if abs(d) < x + tol + _EPS:
        if sign_ok:
            return Verdict("reproduced", d, f"{said}: within the bound")
        return Verdict("within_bound", d, f"{said}: within the bound, but of the other sign")
    return Verdict("not_reproduced", d, f"{said}: outside the bound")


# ------------------------------------------------------------------------------------------
# Our numbers: a study of one setting
# ------------------------------------------------------------------------------------------
def _default_cycles(method):
    """f(model, speed): multiple_scales.limit_cycles or orbits.limit_cycles, through :mod:`shimmylib.cache`."""
    from functools import partial

    from . import cache

    return partial(cache.limit_cycles, method=method)


def _default_branch(method):
    """f(model, v1, v2): perturbation_branch or orbits.continue_branch, through :mod:`shimmylib.cache`."""
    from functools import partial

    from . import cache

    return partial(cache.branch, method=method)


@dataclass
class Study:
    """Our limit cycles of one gear and nonlinearity, by both methods, cached by speed ratio.

    Parameters
    ----------
    model : ShimmyModel
    critical : CriticalSpeed, optional
        V0 and omega0 (default: :func:`shimmylib.linear.linear_shimmy_speed`).
    solvers : dict, optional
        ``{"perturbation": f, "exact": g}`` with ``f(model, speed) -> list[LimitCycle]``.
        Default: :func:`shimmylib.multiple_scales.limit_cycles` and
        :func:`shimmylib.orbits.limit_cycles` (shooting: stable and unstable cycles).
    branchers : dict, optional
        ``{"perturbation": f, "exact": g}`` with ``f(model, speed_from, speed_to) -> Branch``.
        Default: :func:`shimmylib.multiple_scales.perturbation_branch` and
        :func:`shimmylib.orbits.continue_branch`.
    """

    model: object
    critical: object = None
    solvers: dict = field(default_factory=dict)
    branchers: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.critical is None:
            from .cache import critical  # linear_shimmy_speed, computed once per gear

            self.critical = critical(self.model)
        self._cycles = {}
        self._branches = {}

    @classmethod
    def from_parameters(cls, gear_file="", coulomb_friction="0 lbf*in", freeplay="0 rad", **kwargs):
        """A study from notebook parameters (pint strings; ``gear_file`` empty: Appendix B)."""
        from .model import ShimmyModel

        gear = load_gear(gear_file) if gear_file else appendix_b()
        return cls(ShimmyModel(gear, nonlinearities_from(coulomb_friction, freeplay)), **kwargs)

    @classmethod
    def from_setting(cls, setting, **kwargs):
        """A study of a :class:`Setting` of the claims file."""
        return cls(setting.model(), **kwargs)

    @property
    def v0(self):
        """The linear shimmy speed V0, m/s."""
        return self.critical.speed

    @property
    def f0(self):
        """The linear shimmy frequency omega0 / 2 pi, Hz."""
        return self.critical.frequency_hz

    def speed(self, speed_ratio):
        """V (m/s) of a speed ratio V/V0."""
        return float(speed_ratio) * self.v0

    def cycles(self, speed_ratio, method):
        """All limit cycles at ``speed_ratio`` by ``method`` ("perturbation" or "exact")."""
        key = (round(float(speed_ratio), 12), method)
        if key not in self._cycles:
            solver = self.solvers.get(method) or _default_cycles(method)
            self._cycles[key] = distinct_cycles(solver(self.model, self.speed(speed_ratio)))
        return self._cycles[key]

    def cycle(self, speed_ratio, method, stability):
        """The cycle of the stated stability at ``speed_ratio`` (see :func:`select_cycle`)."""
        partner = None
        if method == "exact":
            partner = select_cycle(self.cycles(speed_ratio, "perturbation"), stability)
        return select_cycle(self.cycles(speed_ratio, method), stability, partner)

    def branch(self, method, ratio_from, ratio_to):
        """The branch of limit cycles between two speed ratios by ``method`` (cached)."""
        key = (round(float(ratio_from), 12), round(float(ratio_to), 12), method)
        if key not in self._branches:
            brancher = self.branchers.get(method) or _default_branch(method)
            self._branches[key] = brancher(self.model, self.speed(ratio_from), self.speed(ratio_to))
        return self._branches[key]

    def cycles_on_grid(self, method, ratio_from, ratio_to, points=8):
        """Every cycle at ``points`` speed ratios evenly spaced over [from, to] (a list, for a figure)."""
        import numpy as np

        return [c for r in np.linspace(ratio_from, ratio_to, points) for c in self.cycles(float(r), method)]

    def turning_point(self, method, ratio_from, ratio_to):
        """V/V0 of the turning point of the branch continued from ``ratio_from`` (or None).

        If the branch folds more than once, the fold at the highest speed ratio (the one
        that ends the stable branch) is returned.
        """
        tps = self.branch(method, ratio_from, ratio_to).turning_points
        if not tps:
            return None
        return max(t.speed for t in tps) / self.v0


def _prefetch_cycles(task):
    model, speed, method = task
    return _default_cycles(method)(model, speed)


def _prefetch_branch(task):
    model, speed_from, speed_to, method = task
    return _default_branch(method)(model, speed_from, speed_to)


def prefetch(claims, studies, processes=None):
    """Compute, in parallel processes, every limit cycle and branch ``claims`` will ask for.

    The results fill the caches of ``studies`` (a dict of :class:`Study` by setting name),
    so that :func:`scorecard` then runs from the cache. Studies with stand-in solvers, or
    settings not in ``studies``, are left to be computed serially on demand.

    Parameters
    ----------
    claims : sequence of Claim
    studies : dict
    processes : int, optional
        Worker processes (default: the number of CPUs, at most 4). 1: no pool.

    Returns
    -------
    int
        The number of computations done.
    """
    import os
    from concurrent.futures import ProcessPoolExecutor

    cyc, br = [], []
    for c in claims:
        for name in c.setting_names:
            st = studies.get(name)
            if st is None or st.solvers or st.branchers:
                continue
            if c.quantity == "turning_point":
                lo, hi = c.speed_range
                for m in METHODS:
                    key = (round(float(lo), 12), round(float(hi), 12), m)
                    if key not in st._branches and (st, key) not in br:
                        br.append((st, key))
                continue
            ratios = list(c.speed_ratios) + ([c.speed_ratio] if c.speed_ratio is not None else [])
            for r in ratios:
                for m in METHODS:
                    key = (round(float(r), 12), m)
                    if key not in st._cycles and (st, key) not in cyc:
                        cyc.append((st, key))
    if not cyc and not br:
        return 0
    processes = processes or min(os.cpu_count() or 1, 4)
    cyc_tasks = [(st.model, st.speed(k[0]), k[1]) for st, k in cyc]
    br_tasks = [(st.model, st.speed(k[0]), st.speed(k[1]), k[2]) for st, k in br]
    if processes == 1:
        cyc_res = [_prefetch_cycles(t) for t in cyc_tasks]
        br_res = [_prefetch_branch(t) for t in br_tasks]
    else:
        with ProcessPoolExecutor(max_workers=processes) as pool:
            br_fut = [pool.submit(_prefetch_branch, t) for t in br_tasks]  # the longest first
            cyc_res = list(pool.map(_prefetch_cycles, cyc_tasks))
            br_res = [f.result() for f in br_fut]
    for (st, key), res in zip(cyc, cyc_res):
        st._cycles[key] = distinct_cycles(res)
    for (st, key), res in zip(br, br_res):
        st._branches[key] = res
    return len(cyc) + len(br)


def paper_procedure_frequency(model, speed, state, duration=2.0, dt=None):
    """Frequency (Hz) of the motion from ``state`` under the paper's integration procedure.

    Sec. V: "numerical integration using a ... Runge-Kutta algorithm and a time step
    1.0e-5 s". The state is integrated by :func:`shimmylib.integration.simulate` with
    ``method="paper"`` (fixed-step RK4, the nonsmooth terms evaluated at every stage) for
    ``duration`` seconds, and the frequency is the mean over the last half of the periods
    between upward zero crossings of theta (interpolated linearly between steps).
    """
    import numpy as np

    from .integration import PAPER_TIME_STEP, simulate

    dt = PAPER_TIME_STEP if dt is None else dt
    tr = simulate(model, speed, np.asarray(state, dtype=float), float(duration), method="paper", dt=dt)
    t, th = np.asarray(tr.times), np.asarray(tr.states)[:, 1]
    i = np.where((th[:-1] < 0) & (th[1:] >= 0))[0]
    if len(i) < 3:
        return float("nan")
    tc = t[i] - th[i] * (t[i + 1] - t[i]) / (th[i + 1] - th[i])
    periods_found = np.diff(tc)[len(tc) // 2 - 1 :]
    return float(1.0 / periods_found.mean())


def distinct_cycles(cycles, rtol=1e-6):
    """The cycles sorted by amplitude, each orbit once, at its fundamental period.

    A periodic orbit of period T is also periodic with period 2T, 3T, ...; a full-period
    shooting may return the same orbit traversed n times. Two cycles of equal stability
    whose amplitudes agree to ``rtol`` and whose periods are in an integer ratio (to
    ``rtol``) are one orbit; the one with the shortest period (highest frequency) is kept.
    """
    kept = []
    for c in sorted(cycles, key=lambda c: -c.omega):
        same = False
        for k in kept:
            if bool(k.stable) == bool(c.stable) and abs(k.amplitude - c.amplitude) <= rtol * max(k.amplitude, c.amplitude):
                n = k.omega / c.omega
                if abs(n - round(n)) <= rtol * n and round(n) >= 1:
                    same = True
                    break
        if not same:
            kept.append(c)
    return sorted(kept, key=lambda c: c.amplitude)


def select_cycle(cycles, stability, partner=None):
    """The cycle of the stated stability among ``cycles``.

    Parameters
    ----------
    cycles : list of LimitCycle
    stability : {"stable", "unstable"}
    partner : LimitCycle, optional
        If several cycles have that stability, the one nearest ``partner`` in log amplitude
        (the same branch, by continuity); without a partner, the largest.

    Returns
    -------
    LimitCycle or None
    """
    want = stability == "stable"
    matching = [c for c in cycles if bool(c.stable) == want]
    if not matching:
        return None
    if len(matching) == 1:
        return matching[0]
    if partner is not None:
        return min(matching, key=lambda c: abs(math.log(c.amplitude / partner.amplitude)))
    return max(matching, key=lambda c: c.amplitude)


# ------------------------------------------------------------------------------------------
# Qualitative checks: f(claim, studies, method) -> (holds, detail)
# ------------------------------------------------------------------------------------------
def _fmt_cycles(cycles):
    if not cycles:
        return "none"
    return ", ".join(f"{'S' if c.stable else 'U'} {c.amplitude:.3g} rad" for c in cycles)


def _check_no_limit_cycle(claim, studies, method):
    study = studies[claim.setting]
    found = {r: study.cycles(r, method) for r in claim.speed_ratios}
    bad = {r: cs for r, cs in found.items() if cs}
    detail = "; ".join(f"{r:g}: {_fmt_cycles(cs)}" for r, cs in found.items())
    return (not bad), detail


def _check_one_limit_cycle(claim, studies, method):
    study = studies[claim.setting]
    want = claim.cycle == "stable"
    found = {r: study.cycles(r, method) for r in claim.speed_ratios}
    ok = all(len(cs) == 1 and bool(cs[0].stable) == want for cs in found.values())
    return ok, "; ".join(f"{r:g}: {_fmt_cycles(cs)}" for r, cs in found.items())


def _check_stable_and_unstable(claim, studies, method):
    study = studies[claim.setting]
    found = {r: study.cycles(r, method) for r in claim.speed_ratios}
    ok = all(any(c.stable for c in cs) and any(not c.stable for c in cs) for cs in found.values())
    return ok, "; ".join(f"{r:g}: {_fmt_cycles(cs)}" for r, cs in found.items())


def _selected(claim, study, method, ratios=None):
    ratios = claim.speed_ratios if ratios is None else ratios
    return [(r, study.cycle(r, method, claim.cycle)) for r in ratios]


def _monotone(values, increasing):
    pairs = list(zip(values[:-1], values[1:]))
    return all((b > a) if increasing else (b < a) for a, b in pairs)


def _amplitude_trend(claim, studies, method, increasing):
    sel = _selected(claim, studies[claim.setting], method)
    detail = "; ".join(f"{r:g}: {c.amplitude:.4g} rad" if c else f"{r:g}: no {claim.cycle} cycle" for r, c in sel)
    if any(c is None for _, c in sel):
        return False, detail
    return _monotone([c.amplitude for _, c in sel], increasing), detail


def _check_amplitude_grows_toward_v0(claim, studies, method):
    return _amplitude_trend(claim, studies, method, increasing=True)


def _check_amplitude_increases_with_speed(claim, studies, method):
    return _amplitude_trend(claim, studies, method, increasing=True)


def _check_amplitude_decreases_with_speed(claim, studies, method):
    return _amplitude_trend(claim, studies, method, increasing=False)


def _check_frequency_approaches_omega0(claim, studies, method):
    study = studies[claim.setting]
    sel = _selected(claim, study, method)
    detail = f"f0 = {study.f0:.4g} Hz; " + "; ".join(
        f"{r:g}: {c.frequency_hz:.4g} Hz" if c else f"{r:g}: no {claim.cycle} cycle" for r, c in sel
    )
    if any(c is None for _, c in sel):
        return False, detail
    return _monotone([abs(c.frequency_hz - study.f0) for _, c in sel], increasing=False), detail


def _check_amplitude_inverse_in_epsilon(claim, studies, method):
    """A |V/V0 - 1| and (omega - omega0)/|V/V0 - 1| constant to 1e-6 relative (Eqs. 46-47)."""
    study = studies[claim.setting]
    sel = _selected(claim, study, method)
    if any(c is None for _, c in sel):
        return False, "; ".join(f"{r:g}: no {claim.cycle} cycle" for r, c in sel if c is None)
    a_eps = [c.amplitude * abs(r - 1.0) for r, c in sel]
    w_eps = [(c.omega - study.critical.omega) / abs(r - 1.0) for r, c in sel]

    def spread(xs):
        return (max(xs) - min(xs)) / max(abs(x) for x in xs)

    ok = spread(a_eps) <= 1e-6 and spread(w_eps) <= 1e-6
    return ok, f"spread of A|eps|: {spread(a_eps):.2g}; of (omega-omega0)/|eps|: {spread(w_eps):.2g}"


def _check_finite_cycle_at_v0(claim, studies, method):
    study = studies[claim.setting]
    found = {r: study.cycles(r, method) for r in claim.speed_ratios}
    want = claim.cycle == "stable"
    ok = all(
        any(bool(c.stable) == want and math.isfinite(c.amplitude) and 0 < c.amplitude < 1.0 for c in cs)
        for cs in found.values()
    )
    return ok, "; ".join(f"{r:g}: {_fmt_cycles(cs)}" for r, cs in found.items())


def _check_stability_agrees(claim, studies, method):
    """Joint: at each speed ratio both methods find the same cycles, ordered by amplitude, of the same stability."""
    study = studies[claim.setting]
    parts, ok = [], True
    for r in claim.speed_ratios:
        p = [c.stable for c in study.cycles(r, "perturbation")]
        e = [c.stable for c in study.cycles(r, "exact")]
        ok &= p == e
        parts.append(f"{r:g}: P {_fmt_cycles(study.cycles(r, 'perturbation'))} / E {_fmt_cycles(study.cycles(r, 'exact'))}")
    return ok, "; ".join(parts)


def _check_frequency_disagreement_grows(claim, studies, method):
    """Joint: |f_P - f_E| / f_E grows strictly along the claim's speed ratios (speed falling)."""
    study = studies[claim.setting]
    diffs, parts = [], []
    for r in claim.speed_ratios:
        p, e = study.cycle(r, "perturbation", claim.cycle), study.cycle(r, "exact", claim.cycle)
        if p is None or e is None:
            return False, f"{r:g}: no {claim.cycle} cycle by {'perturbation' if p is None else 'exact numerics'}"
        d = abs(relative_difference(p.frequency_hz, e.frequency_hz))
        diffs.append(d)
        parts.append(f"{r:g}: {p.frequency_hz:.4g} vs {e.frequency_hz:.4g} Hz ({d:.3g} %)")
    return _monotone(diffs, increasing=True), "; ".join(parts)


def _check_stable_amplitude_decreases_across_settings(claim, studies, method):
    parts, ok = [], True
    for r in claim.speed_ratios:
        amps = []
        for name in claim.settings:
            c = studies[name].cycle(r, method, "stable")
            amps.append(c.amplitude if c else None)
        parts.append(f"{r:g}: " + ", ".join(f"{n} {a:.4g}" if a else f"{n} none" for n, a in zip(claim.settings, amps)))
        ok &= None not in amps and _monotone(amps, increasing=False)
    return ok, "; ".join(parts)


def _check_turning_point_rises_across_settings(claim, studies, method):
    lo, hi = claim.speed_range
    tps = [studies[name].turning_point(method, lo, hi) for name in claim.settings]
    detail = ", ".join(f"{n} {t:.4g}" if t else f"{n} none" for n, t in zip(claim.settings, tps))
    return (None not in tps and _monotone(tps, increasing=True)), detail


#: The qualitative checks a claim may name (``check = "..."``), each f(claim, studies, method).
CHECKS = {
    "no_limit_cycle": _check_no_limit_cycle,
    "one_limit_cycle": _check_one_limit_cycle,
    "stable_and_unstable": _check_stable_and_unstable,
    "amplitude_grows_toward_v0": _check_amplitude_grows_toward_v0,
    "amplitude_increases_with_speed": _check_amplitude_increases_with_speed,
    "amplitude_decreases_with_speed": _check_amplitude_decreases_with_speed,
    "frequency_approaches_omega0": _check_frequency_approaches_omega0,
    "amplitude_inverse_in_epsilon": _check_amplitude_inverse_in_epsilon,
    "finite_cycle_at_v0": _check_finite_cycle_at_v0,
    "stability_agrees": _check_stability_agrees,
    "frequency_disagreement_grows_as_speed_falls": _check_frequency_disagreement_grows,
    "stable_amplitude_decreases_across_settings": _check_stable_amplitude_decreases_across_settings,
    "turning_point_rises_across_settings": _check_turning_point_rises_across_settings,
}
#: Checks that compare the two methods with each other (evaluated once, for both).
_JOINT_CHECKS = {"stability_agrees", "frequency_disagreement_grows_as_speed_falls"}


# ------------------------------------------------------------------------------------------
# Evaluation and the scorecard
# ------------------------------------------------------------------------------------------
def _quantity(cycle, quantity):
    if cycle is None:
        return None
    return cycle.amplitude if quantity == "amplitude" else cycle.frequency_hz


def _our_values(claim, studies):
    """(perturbation value, exact value, detail) of a quantitative claim."""
    study = studies[claim.setting]
    if claim.quantity == "turning_point":
        lo, hi = claim.speed_range
        p = study.turning_point("perturbation", lo, hi)
        e = study.turning_point("exact", lo, hi)
        return p, e, ""
    p = study.cycle(claim.speed_ratio, "perturbation", claim.cycle)
    e = study.cycle(claim.speed_ratio, "exact", claim.cycle)
    detail = []
    if p is None:
        detail.append(f"no {claim.cycle} cycle by perturbation")
    if e is None:
        detail.append(f"no {claim.cycle} cycle by exact numerics")
    return _quantity(p, claim.quantity), _quantity(e, claim.quantity), "; ".join(detail)


def evaluate(claim, studies, compare=True):
    """One scorecard row for ``claim``.

    Parameters
    ----------
    claim : Claim
    studies : dict
        :class:`Study` by setting name (every setting the claim names).
    compare : bool
        False when the studies were not run with the paper's parameters: our values are
        computed, the comparison with the paper is skipped (verdict ``"not_compared"``).

    Returns
    -------
    dict
        Keys :data:`SCORECARD_COLUMNS`.
    """
    row = {k: "" for k in SCORECARD_COLUMNS}
    row.update(
        claim_id=claim.id,
        figure=claim.figure,
        quantity=claim.quantity,
        speed_ratio=claim.speed_ratio if claim.speed_ratio is not None else "",
        paper_value=claim.paper_value if claim.paper_value is not None else claim.quote,
        unit=claim.unit,
        value_unit=claim.value_unit,
        kind=claim.kind,
        direction=claim.direction if claim.kind in ("difference", "bound") else "",
        tolerance=claim.tolerance if claim.tolerance is not None else "",
        expected_verdict=claim.expected_verdict,
        explanation=claim.explanation,
    )
    try:
        if claim.kind == "qualitative":
            fn = CHECKS[claim.check]
            results = {}
            if claim.check in _JOINT_CHECKS:
                holds, detail = fn(claim, studies, None)
                results = {m: (holds, detail) for m in claim.methods}
            else:
                results = {m: fn(claim, studies, m) for m in claim.methods}
            p = results.get("perturbation", (None, ""))
            e = results.get("exact", (None, ""))
            v = verdict(claim, p[0], e[0])
            row.update(
                perturbation_value="" if p[0] is None else ("holds" if p[0] else "fails"),
                exact_value="" if e[0] is None else ("holds" if e[0] else "fails"),
            )
            details = [f"{m}: {d}" for m, (_, d) in results.items() if d]
            if claim.check in _JOINT_CHECKS:
                details = details[:1]
            reason = v.reason + (" [" + " | ".join(details) + "]" if details else "")
        else:
            p, e, detail = _our_values(claim, studies)
            v = verdict(claim, p, e)
            row.update(perturbation_value="" if p is None else p, exact_value="" if e is None else e)
            reason = v.reason + (f" ({detail})" if detail else "")
    except Exception as exc:  # a solver failure is a result, recorded with its message
        v = Verdict("not_reproduced", None, "")
        reason = f"could not be evaluated: {type(exc).__name__}: {exc}"
    row.update(verdict=v.verdict if compare else NOT_COMPARED, our_value="" if v.our_value is None else v.our_value)
    row["reason"] = reason if compare else "computed with parameters other than the paper's"
    return row


def scorecard(claims, studies, compare=True):
    """Scorecard rows (dicts with :data:`SCORECARD_COLUMNS`) for ``claims``, in order."""
    return [evaluate(c, studies, compare=compare) for c in claims]


def paper_setting(gear_file="", coulomb_friction="0 lbf*in", freeplay="0 rad", claims=None, figure=None):
    """The name of the claims file's setting these parameters are, or None.

    With ``figure`` (``"Fig. 4"``), only that figure's settings are considered.

    The comparison is of SI values (to 1e-9 relative), so ``"11.298 N*m"`` is not
    ``"100 lbf*in"`` (11.2985 N*m) but ``"100.0 lbf*in"`` is.
    """
    claims = claims or load_claims()
    gear = load_gear(gear_file) if gear_file else appendix_b()
    nl = nonlinearities_from(coulomb_friction, freeplay)

    def close(a, b):
        return abs(a - b) <= 1e-9 * max(abs(a), abs(b), 1e-300)

    for name, s in claims.settings.items():
        if figure is not None and s.figure != figure:
            continue
        sg, snl = s.gear_parameters(), s.nonlinearities()
        if all(close(getattr(gear, f), getattr(sg, f)) for f in gear.__dataclass_fields__) and (
            close(nl.coulomb_friction, snl.coulomb_friction) and close(nl.freeplay, snl.freeplay)
        ):
            return name
    return None


def studies_for_figure(figure, gear_file, nonlinear_terms, claims=None):
    """Studies of several friction/freeplay levels of one figure (Figs. 4, 5), named as the claims file does.

    Parameters
    ----------
    figure : str
        ``"Fig. 4"`` or ``"Fig. 5"``.
    gear_file : str
        A gear TOML file, "" for Appendix B.
    nonlinear_terms : sequence of (coulomb_friction, freeplay)
        Pint strings, one pair per level.

    Returns
    -------
    studies : dict
        :class:`Study` by setting name (the claims file's name where the level is the
        paper's, else ``"Ccf = .., theta_fp = .."``), in the order given.
    labels : dict
        A label for the figure legend, by the same names.
    paper_parameters : bool
        True if the levels are exactly the paper's levels of ``figure``.
    """
    claims = claims or load_claims()
    studies, labels = {}, {}
    for cf, fp in nonlinear_terms:
        name = paper_setting(gear_file, cf, fp, claims=claims, figure=figure) or f"Ccf = {cf}, theta_fp = {fp}"
        studies[name] = Study.from_parameters(gear_file, cf, fp)
        labels[name] = f"Ccf = {cf}, theta_fp = {fp}"
    wanted = {n for n, s in claims.settings.items() if s.figure == figure}
    return studies, labels, set(studies) == wanted


def write_scorecard(rows, path):
    """Write scorecard rows as CSV with :data:`SCORECARD_COLUMNS` (the header first)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=SCORECARD_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _csv_value(r.get(k, "")) for k in SCORECARD_COLUMNS})
    return path


def _csv_value(x):
    if isinstance(x, float):
        return repr(x)
    return x


def read_scorecard(path):
    """The rows of a scorecard CSV (values as strings)."""
    with Path(path).open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def summary(rows):
    """Counts of each verdict among ``rows`` (every one of :data:`VERDICTS`, and others seen)."""
    counts = {v: 0 for v in VERDICTS}
    for r in rows:
        counts[r["verdict"]] = counts.get(r["verdict"], 0) + 1
    return counts


def expected_verdict_mismatches(rows):
    """Rows whose computed verdict differs from the claim's recorded ``expected_verdict``.

    A claim without a recorded verdict is expected not to be ``not_reproduced`` (a claim
    only becomes ``not_reproduced`` with an explanation in the data file). Rows not
    compared with the paper are skipped.
    """
    bad = []
    for r in rows:
        if r["verdict"] == NOT_COMPARED:
            continue
        expected = r.get("expected_verdict") or ""
        if expected and r["verdict"] != expected:
            bad.append(r)
        elif not expected and r["verdict"] == "not_reproduced":
            bad.append(r)
    return bad


def assert_expected_verdicts(rows):
    """Raise AssertionError listing every row whose verdict is not the recorded one.

    This is how the notebooks assert the claims: a reproduced claim must stay reproduced,
    and a claim recorded ``not_reproduced`` must stay exactly that (the disagreement is
    asserted), so any change to a verdict is seen.
    """
    bad = expected_verdict_mismatches(rows)
    if bad:
        lines = [
            f"{r['claim_id']}: verdict {r['verdict']}, expected {r.get('expected_verdict') or 'not not_reproduced'} ({r['reason']})"
            for r in bad
        ]
        raise AssertionError(f"{len(bad)} claim(s) changed verdict:\n" + "\n".join(lines))


def _fmt(x):
    if isinstance(x, float):
        return f"{x:.5g}"
    if isinstance(x, str):
        try:
            return f"{float(x):.5g}" if x.strip() and x.strip()[0] in "+-.0123456789" else x
        except ValueError:
            return x
    return str(x)


def table_html(rows, columns=SCORECARD_COLUMNS[:8] + ("reason",)):
    """An HTML table of scorecard rows (numbers to 5 significant digits), verdicts coloured."""
    colours = {"reproduced": "#d4f4d4", "within_bound": "#fff2c2", "not_reproduced": "#f8d0d0"}
    out = ['<table class="scorecard">', "<tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in columns) + "</tr>"]
    for r in rows:
        style = colours.get(r.get("verdict"), "")
        cells = []
        for c in columns:
            v = html.escape(_fmt(r.get(c, "")))
            cells.append(f'<td style="background:{style}">{v}</td>' if c == "verdict" and style else f"<td>{v}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)
