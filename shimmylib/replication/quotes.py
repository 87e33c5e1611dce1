"""Verbatim checks of the text this project attributes to the paper.

A quote is verbatim when, after normalising whitespace and markdown/LaTeX markup only
(:func:`normalise`: ``$``, braces, ``_``, ``^``, ``\\rm``-style commands dropped, Greek
letters written as their names, case folded), it is a substring of the normalised paper.
An ellipsis ("..." or "\u2026") joins fragments that must appear in that order.
"""

import re
from pathlib import Path

__all__ = ["PAPER", "normalise", "paper_text", "is_verbatim", "curly_quotes", "sentences"]

PAPER = (Path(__file__).resolve().parents[3] / "shared" / "paper"
         / "gordon-perturbation-analysis-of-nonlinear-wheel-shimmy.md")

_NAMES = {
    "θ": "theta", "ω": "omega", "ε": "epsilon", "ϵ": "epsilon", "Δ": "delta", "δ": "delta", "λ": "lambda",
    "ψ": "psi", "γ": "gamma", "β": "beta", "α": "alpha", "π": "pi", "×": "times", "·": "cdot", "≤": "le",
    "≥": "ge", "−": "-", "–": "-", "—": "-", "\u201c": '"', "\u201d": '"', "\u2019": "'", "\u2018": "'",
}
_DROP = {"mathrm", "rm", "mathbf", "boldsymbol", "pmb", "hat", "operatorname", "text", "mathcal", "left", "right",
         "quad", "tag", "mathit", "displaystyle"}


def normalise(text):
    """Whitespace, markdown and LaTeX markup removed, Greek letters as names, lower case."""
    t = re.sub(r"</?(?:sup|sub|br|b|i|em|strong|span|div)\b[^<>]*>", "", text)
    for k, v in _NAMES.items():
        t = t.replace(k, v)
    t = re.sub(r"\\[,;:! ]", "", t)  # LaTeX spacing
    t = re.sub(r"\\([A-Za-z]+)", lambda m: "" if m.group(1) in _DROP else m.group(1).lower(), t)
    t = re.sub(r"[\s$_{}^*~\\#`]", "", t)
    return t.lower()


def paper_text(path=PAPER):
    """The paper's markdown."""
    return Path(path).read_text(encoding="utf-8")


def is_verbatim(quote, normalised_paper):
    """Is ``quote`` (fragments joined by an ellipsis) in the normalised paper, in order?"""
    pos = 0
    for frag in re.split(r"\.\.\.|\u2026", quote):
        f = normalise(frag)
        if not f:
            continue
        i = normalised_paper.find(f, pos)
        if i < 0:
            return False
        pos = i + len(f)
    return True


def curly_quotes(text):
    """Every span in curly double quotes (the project's mark for a quote from the paper)."""
    return re.findall(r"\u201c([^\u201d]+)\u201d", text)


_ABBREV = r"(?:Eqs?|Figs?|Ref|Refs|in|vs|i\.e|e\.g|No)"


def sentences(markdown, start, end):
    """The prose sentences of the paper between two headings (display equations dropped)."""
    text = markdown[markdown.index(start): markdown.index(end)]
    text = re.sub(r"\$\$.*?\$\$", " ", text, flags=re.S)
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith(("#", "Fig.", "(", "$", "sgn"))
             and not re.match(r"^\s*[-+]?\$?\\?[A-Za-z_{}\\]*\$?\s*[,=<>]", ln) and "\\tag" not in ln]
    prose = " ".join(lines)
    prose = re.sub(rf"\b({_ABBREV})\.\s", r"\1<DOT> ", prose)
    parts = re.split(r"(?<=[.?!])\s+(?=[A-Z(])", prose)
    return [p.replace("<DOT>", ".").strip() for p in parts if len(p.strip()) > 3]
