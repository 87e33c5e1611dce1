"""Tables for notebooks and reports: rows of dicts shown as Markdown and written as CSV."""

import csv
from pathlib import Path

__all__ = ["markdown_table", "write_table", "format_value"]


def format_value(x, digits=6):
    """A cell as text: floats to ``digits`` significant figures, others as str."""
    if isinstance(x, bool) or x is None:
        return "" if x is None else str(x)
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


def markdown_table(rows, columns=None, digits=6):
    """Rows (dicts) as a Markdown table, columns in order (default: the first row's keys)."""
    rows = list(rows)
    if not rows:
        return "(no rows)"
    columns = list(columns or rows[0])
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(format_value(r.get(c, ""), digits).replace("|", "\\|") for c in columns) + " |")
    return "\n".join(lines)


def write_table(rows, path, columns=None):
    """Write rows (dicts) as CSV at ``path`` (floats in full precision); returns the path."""
    rows = list(rows)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = list(columns or (rows[0] if rows else []))
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({c: repr(v) if isinstance(v, float) else v for c, v in r.items() if c in columns})
    return path
