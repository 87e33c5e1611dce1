"""The claims data file (``data/claims.toml``): its schema, loader and validation.

Split out of :mod:`shimmylib.claims` (which re-exports everything): the settings, claims,
sentences that are not claims, the rules table and their validation.
"""

import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..errors import ShimmyInputError
from ..parameters import DATA_DIR, load_gear, nonlinearities_from
from . import rules as _rules
from .procedures import PROCEDURES
from .rules import VERDICTS
from .table_b2 import table_b2_gear

__all__ = ["CLAIMS_FILE", "VERDICTS", "NOT_COMPARED", "KINDS", "QUANTITIES", "DIRECTIONS", "METHODS",
           "SCORECARD_COLUMNS", "ClaimsFileError", "Setting", "Claim", "NotAClaim", "Claims", "load_claims"]

CLAIMS_FILE = DATA_DIR / "claims.toml"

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
    "allowed",
    "unit",
    "value_unit",
    "kind",
    "direction",
    "procedure",
    "procedure_value",
    "expected_verdict",
    "reason",
    "explanation",
)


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
        ``"table_b2"`` (the paper's Table B2, ``[table_b2]`` of the claims file) or a path to
        a gear TOML file.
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
        return table_b2_gear() if self.gear == "table_b2" else load_gear(self.gear)

    def nonlinearities(self):
        """The :class:`~shimmylib.parameters.Nonlinearities` of the setting."""
        return nonlinearities_from(self.coulomb_friction, self.freeplay)

    def model(self):
        """The :class:`~shimmylib.model.ShimmyModel` of the setting."""
        from ..model import ShimmyModel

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
    paper_range: tuple = ()
    unit: str = ""
    direction: str = "unstated"
    check: str = ""
    methods: tuple = ()
    procedure: str = ""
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
class NotAClaim:
    """A sentence of Secs. IV-V that is not a claim (a ``[[not_a_claim]]`` entry), and why."""

    starts: str
    reason: str


@dataclass(frozen=True)
class Claims:
    """The validated content of the claims file."""

    settings: dict
    claims: tuple
    rules: object = None
    not_claims: tuple = ()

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
    "difference": ("paper_value", "unit", "direction"),
    "bound": ("paper_value", "unit", "direction"),
    "value": ("paper_value", "unit", "compare"),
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
        setting, check, procedure or verdict, a duplicate id, ...).
    """
    from .checks import CHECKS

    path = Path(path)
    with path.open("rb") as fh:
        doc = tomllib.load(fh)
    if doc.get("schema_version") != 2:
        raise ClaimsFileError(f"{path.name}: schema_version must be 2")
    try:
        rules = _rules.rules_from_table(doc["rules"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ClaimsFileError(f"{path.name}: [rules]: {exc}") from None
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
        if "paper_value" in entry and not isinstance(entry["paper_value"], (int, float)):
            raise ClaimsFileError(f"claim {cid}: paper_value must be a number (as printed)")
        if kind != "qualitative":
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
        proc = entry.get("procedure", "")
        if proc and proc not in PROCEDURES:
            raise ClaimsFileError(f"claim {cid}: unknown procedure '{proc}'")
        if proc and kind not in ("difference", "value"):
            raise ClaimsFileError(f"claim {cid}: a procedure applies to 'difference' and 'value' claims only")
        ev = entry.get("expected_verdict", "")
        if ev not in VERDICTS:
            raise ClaimsFileError(f"claim {cid}: expected_verdict '{ev}' is not one of {', '.join(VERDICTS)}")
        if ev == "within_bound" and kind != "bound":
            raise ClaimsFileError(f"claim {cid}: within_bound is only for 'less than X %' (bound) claims")
        if ev == "explained" and not proc:
            raise ClaimsFileError(f"claim {cid}: an explained claim names its procedure")
        if ev in ("not_reproduced", "explained") and not entry.get("explanation"):
            raise ClaimsFileError(f"claim {cid}: a claim {ev} needs an explanation")
        values = dict(entry)
        for key in ("settings", "speed_ratios", "speed_range", "methods", "paper_range"):
            if key in values:
                values[key] = tuple(values[key])
        claims.append(Claim(**values))
    if not claims:
        raise ClaimsFileError(f"{path.name}: no [[claim]] entries")
    not_claims = []
    for entry in doc.get("not_a_claim", []):
        if set(entry) != {"starts", "reason"}:
            raise ClaimsFileError(f"not_a_claim {entry.get('starts', '?')!r}: needs exactly 'starts' and 'reason'")
        not_claims.append(NotAClaim(entry["starts"], entry["reason"]))
    return Claims(settings, tuple(claims), rules, tuple(not_claims))


def _default_rules():
    """The rules of ``data/claims.toml`` (read once per change of the file)."""
    stamp = CLAIMS_FILE.stat().st_mtime_ns
    if _RULES_CACHE.get("stamp") != stamp:
        _RULES_CACHE.update(stamp=stamp, rules=load_claims().rules)
    return _RULES_CACHE["rules"]


_RULES_CACHE = {}


