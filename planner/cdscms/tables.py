"""The README's offline Tables I and II as text that cannot go stale: rendered from `cdscms table`
rows at a fixed rounding, spliced between two marker lines, and parsed back into numbers (the test
compares the committed numbers with a fresh run, tolerances for floating point)."""
from __future__ import annotations

import math
import re

BEGIN = "<!-- cdscms table --markdown: begin (generated; do not edit by hand) -->"
END = "<!-- cdscms table --markdown: end -->"
KEYS = ("theta1", "theta2", "beta", "alpha", "pcr", "pcr_report")
HEADER = ("| case | row | theta1 (deg) | theta2 (deg) | beta | alpha (Nm/rad) | PCR {pcr} | {report} "
          "| iterations |")


def _num(v) -> str:
    return "" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.4g}"


def render(rows, pcr_name: str, report_name: str) -> str:
    """rows: dicts with 'experiment', 'target', the KEYS as (initial, final), 'iterations', 'paper'
    (key -> (initial, final)). One markdown table, measured rows beside the paper's."""
    out = [HEADER.format(pcr=pcr_name, report=report_name),
           "|" + "---|" * 9]
    for r in rows:
        paper = r.get("paper", {})
        for i, label in ((0, "init"), (1, "final")):
            vals = [r[k][i] for k in KEYS]
            it = str(r["iterations"]) if i else ""
            out.append(f"| {r['experiment']} | {label} measured | " + " | ".join(_num(v) for v in vals) + f" | {it} |")
            pv = [paper[k][i] if k in paper else None for k in KEYS[:5]] + [None]
            out.append(f"| | {label} paper | " + " | ".join(_num(v) for v in pv) + " | |")
    return "\n".join(out) + "\n"


def splice(text: str, table: str, begin: str = BEGIN, end: str = END) -> str:
    """text with everything between the `begin` and `end` lines (default this table's markers;
    the rig's table has its own) replaced by table; ValueError if the markers are missing or out
    of order (nothing changed)."""
    b, e = text.find(begin), text.find(end)
    if b < 0 or e < 0 or e < b:
        raise ValueError(f"markers not found in order: {begin!r} ... {end!r}")
    return text[:b + len(begin)] + "\n" + table + text[e:]


_ROW = re.compile(r"^\| (\w*) \| (init|final) (measured|paper) \|(.*)\|\s*$")


def parse(text: str) -> dict:
    """{experiment: {'init'|'final': {key: value or None}}} of the measured rows between the
    markers (the paper's rows are not the run's)."""
    b, e = text.find(BEGIN), text.find(END)
    if b < 0 or e < 0 or e < b:
        raise ValueError("markers not found")
    out, name = {}, None
    for line in text[b:e].splitlines():
        m = _ROW.match(line)
        if not m:
            continue
        name = m.group(1) or name
        if m.group(3) != "measured":
            continue
        cells = [c.strip() for c in m.group(4).split("|")]
        out.setdefault(name, {})[m.group(2)] = {k: (float(c) if c else None) for k, c in zip(KEYS, cells)}
    return out
