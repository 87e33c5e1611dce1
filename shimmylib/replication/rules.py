"""The verdict rules, tied to what the paper prints.

The rules and their reasons are stated once, in the ``[rules]`` table of
``data/claims.toml``; :func:`load_rules` reads them and the functions here apply them.
Let ``P`` be our perturbation value and ``E`` our exact value, and
``d = 100 (P - E) / E`` (per cent) the quantity the paper's percentages state.

``difference`` ("about X % lower/higher")
    ``reproduced`` iff ``d`` has the stated sign (when the sentence states one) and
    ``| |d| - X | <= b X`` with ``b`` = ``rules.about.band`` (relative, no absolute floor).
``bound`` ("less than X %")
    ``within_bound`` iff ``|d| < X`` and ``d`` has the stated sign (when stated); this is
    the only rule that gives ``within_bound``.
``value`` (a point value: Hz, V/V0)
    ``reproduced`` iff ``|ours - X| <= T`` with ``T`` the sum of (i) half a unit of the
    last digit the paper prints of ``X``, (ii) for a value at a printed speed ratio, the
    change of our value over that ratio's rounding interval (+-half a unit of its second
    decimal), (iii) the change of our value when each Table B2 parameter moves by half a
    unit of its last printed digit (summed over the parameters).
``qualitative``
    ``reproduced`` iff the claim's named check holds for every method it lists.

Any claim whose rule fails is ``explained`` if the same rule holds when our value is
replaced by a documented reconstruction of the paper's own procedure
(:mod:`shimmylib.replication.procedures`), else ``not_reproduced``. An exception while
evaluating a claim is never a verdict: it propagates.
"""

import math
from dataclasses import dataclass

__all__ = [
    "VERDICTS",
    "Rules",
    "Verdict",
    "rules_from_table",
    "relative_difference",
    "half_unit",
    "sign_ok",
    "difference_verdict",
    "bound_verdict",
    "value_verdict",
]

#: Every verdict, best first.
VERDICTS = ("reproduced", "explained", "within_bound", "not_reproduced")

#: Slack for the floating-point representation of decimal numbers.
_EPS = 1e-9


@dataclass(frozen=True)
class Rules:
    """The ``[rules]`` table of the claims file.

    Attributes
    ----------
    about_band : float
        ``b``: an "about X %" is reproduced within ``b X`` (relative to X).
    about_reason, bound_reason, value_reason, explained_reason : str
        Why (quoted into the scorecard).
    ratio_half_unit : float
        Half a unit of the last printed digit of the paper's speed ratios (0.005).
    """

    about_band: float
    about_reason: str
    bound_reason: str
    value_reason: str
    explained_reason: str
    ratio_half_unit: float


def rules_from_table(table):
    """:class:`Rules` from the ``[rules]`` TOML table (KeyError/ValueError name the field)."""
    about, bound, value, explained = (table[k] for k in ("about", "bound", "value", "explained"))
    band = float(about["band"])
    if not 0 < band < 1:
        raise ValueError(f"rules.about.band: got {band!r}; expected a fraction between 0 and 1")
    h = float(value["ratio_half_unit"])
    if not 0 < h < 0.1:
        raise ValueError(f"rules.value.ratio_half_unit: got {h!r}; expected a small positive number")
    return Rules(band, about["reason"], bound["reason"], value["reason"], explained["reason"], h)


@dataclass(frozen=True)
class Verdict:
    """The outcome of one rule.

    Attributes
    ----------
    verdict : str
        One of :data:`VERDICTS`.
    our_value : float or str
        What was compared: our ``d`` (per cent), our absolute value, or "holds"/"fails".
    allowed : str
        The allowed error, in words with its number (the notebooks print it).
    reason : str
        Why this verdict, with the numbers.
    """

    verdict: str
    our_value: object
    allowed: str
    reason: str

    @property
    def holds(self):
        """True if the rule is satisfied (reproduced, explained or within_bound)."""
        return self.verdict != "not_reproduced"


def relative_difference(perturbation, exact):
    """``100 (P - E) / E``: the perturbation solution's difference from the exact one, per cent."""
    return 100.0 * (perturbation - exact) / exact


def half_unit(x):
    """Half a unit of the last digit of ``x`` as printed (its shortest repr): 12.5 -> 0.05, 13.91 -> 0.005."""
    text = repr(float(x))
    if "e" in text or "E" in text:
        mant, exp = text.lower().split("e")
        decimals = len(mant.split(".")[1].rstrip("0")) if "." in mant else 0
        return 0.5 * 10.0 ** (int(exp) - decimals)
    frac = text.split(".")[1] if "." in text else ""
    frac = frac.rstrip("0")
    return 0.5 * 10.0 ** (-len(frac))


def sign_ok(direction, d):
    """Does ``d`` have the sign the paper states ("lower": negative, "higher": positive)?"""
    if direction == "lower":
        return d < 0
    if direction == "higher":
        return d > 0
    return True


def _said(kind, x, direction, d):
    word = "lower" if d < 0 else "higher"
    said = f"perturbation {abs(d):.3g} % {word} than exact; the paper says "
    said += ("about " if kind == "difference" else "less than ") + f"{x:g} %"
    return said + (f" {direction}" if direction != "unstated" else "")


def difference_verdict(rules, x, direction, d, against="exact"):
    """The "about X %" rule: stated sign and ``| |d| - X | <= band X``."""
    band = rules.about_band * x
    allowed = f"|d| within {band:.3g} pp of {x:g} % ({rules.about_band:g} X){'' if direction == 'unstated' else ', ' + direction}"
    said = _said("difference", x, direction, d) + (f" (against {against})" if against != "exact" else "")
    if not sign_ok(direction, d):
        return Verdict("not_reproduced", d, allowed, f"{said}: the other sign")
    off = abs(abs(d) - x)
    if off <= band + _EPS:
        return Verdict("reproduced", d, allowed, f"{said}: within {band:.3g} pp")
    return Verdict("not_reproduced", d, allowed, f"{said}: {off:.3g} pp off, beyond {band:.3g} pp")


def bound_verdict(rules, x, direction, d):
    """The "less than X %" rule: ``|d| < X`` with the stated sign gives ``within_bound``."""
    allowed = f"|d| < {x:g} %{'' if direction == 'unstated' else ', ' + direction}"
    said = _said("bound", x, direction, d)
    if not sign_ok(direction, d):
        return Verdict("not_reproduced", d, allowed, f"{said}: the other sign")
    if abs(d) < x + _EPS:
        return Verdict("within_bound", d, allowed, f"{said}: within the bound")
    return Verdict("not_reproduced", d, allowed, f"{said}: outside the bound")


def value_verdict(x, ours, unit, tolerance, parts=""):
    """The point-value rule: ``|ours - X| <= tolerance`` (tolerance from :func:`half_unit` and spreads)."""
    allowed = f"+-{tolerance:.3g} {unit}" + (f" ({parts})" if parts else "")
    if ours is None or not math.isfinite(ours):
        return Verdict("not_reproduced", ours, allowed, "no value could be computed")
    delta = ours - x
    if abs(delta) <= tolerance + _EPS:
        return Verdict("reproduced", ours, allowed, f"{ours:.5g} {unit} vs the paper's {x:g}: within {tolerance:.3g}")
    return Verdict("not_reproduced", ours, allowed,
                   f"{ours:.5g} {unit} vs the paper's {x:g}: off by {delta:+.3g}, beyond {tolerance:.3g}")
