"""The README's offline table: rendered, spliced between its markers, parsed back; and the
committed table equal to a fresh `cdscms table` run (slow)."""
from pathlib import Path

import pytest
from cdscms import tables
from cdscms.cli import main

README = Path(__file__).resolve().parents[2] / "planner" / "README.md"


def _row(name, base):
    return {"experiment": name, "target": "t", "iterations": 25,
            **{k: (base + i, base / 3 + i) for i, k in enumerate(tables.KEYS)},
            "paper": {"theta1": (44.81, 9.676), "pcr": (0.1288, 0.1397)}}


def test_render_parse_splice_round_trip():
    rows = [_row("apple1", 44.0), _row("cube", 55.123456)]
    md = tables.render(rows, "paper (2-5 N)", "authors")
    text = f"intro\n{tables.BEGIN}\nold table\n{tables.END}\noutro\n"
    new = tables.splice(text, md)
    assert new.startswith("intro\n") and new.endswith(f"{tables.END}\noutro\n") and "old table" not in new
    got = tables.parse(new)
    assert set(got) == {"apple1", "cube"}
    for r in rows:
        for i, when in ((0, "init"), (1, "final")):
            for k in tables.KEYS:
                assert got[r["experiment"]][when][k] == pytest.approx(r[k][i], rel=1e-3)   # 4 digits
    assert tables.splice(new, md) == new                                                    # idempotent


def test_splice_refuses_missing_markers():
    with pytest.raises(ValueError, match="markers"):
        tables.splice("no markers here\n", "x")
    with pytest.raises(ValueError, match="markers"):
        tables.splice(f"{tables.END}\n{tables.BEGIN}\n", "x")


def test_readme_has_the_generated_table():
    got = tables.parse(README.read_text())
    assert set(got) == {"apple1", "apple2", "apple3", "cube", "orange", "crackers"}


def _close(a, b, key):
    if a is None or b is None:
        return a is None and b is None
    # the rendering keeps 4 significant digits; the optimisation's floating point differs a little
    # between machines (BLAS kernels): axis errors within 0.05 deg, the rest within 1 %
    # (beta of a rotation target starts at ~1e-13: rounding noise, an absolute floor)
    floor = 0.05 if key.startswith("theta") else 1e-6
    return abs(a - b) <= max(floor, 1e-2 * max(abs(a), abs(b)))


@pytest.mark.slow
def test_readme_table_equals_a_fresh_run(tmp_path):
    """`cdscms table --markdown planner/README.md` wrote the committed table; rerun it."""
    copy = tmp_path / "README.md"
    copy.write_text(README.read_text())
    assert main(["table", "--no-progress", "--markdown", str(copy)]) == 0
    fresh, committed = tables.parse(copy.read_text()), tables.parse(README.read_text())
    assert set(fresh) == set(committed)
    bad = [(n, w, k, committed[n][w][k], fresh[n][w][k]) for n in fresh for w in ("init", "final")
           for k in tables.KEYS if not _close(committed[n][w][k], fresh[n][w][k], k)]
    assert not bad, f"planner/README.md's table is stale (case, row, key, committed, fresh): {bad}"


def test_markdown_file_without_markers_is_refused_before_any_run(tmp_path, capsys):
    bad = tmp_path / "notes.md"
    bad.write_text("no table markers here\n")
    assert main(["table", "--no-progress", "--markdown", str(bad)]) == 2
    assert "markers" in capsys.readouterr().err
    assert bad.read_text() == "no table markers here\n"          # nothing changed
    assert main(["table", "--no-progress", "--markdown", str(tmp_path / "missing.md")]) == 2
