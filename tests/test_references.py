"""No dangling references: every path into the tree that a source file, comment or document names
(firmware/..., planner/..., protocol/..., tools/..., tests/...) exists, and nothing points into the
developers' own machine (/work/...). Paths a text names as patterns (`NAME.toml`, `<stamp>`, `*`) or
as a stem (`setpoint_auth` for .h/.cc) count when something in the tree matches them."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REF = re.compile(r"(?<![\w./-])((?:firmware|planner|protocol|tools|tests|\.ci)/[\w./-]*\w)")
SKIP_SUFFIXES = {".json", ".lock", ".stl", ".gz", ".dbc", ".mcap", ".png"}


def all_files() -> list[str]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return [f for f in out.split("\n") if f]


SELF = str(Path(__file__).resolve().relative_to(ROOT))   # its examples of bad references are data


def tracked_files() -> list[str]:
    """The text files to read."""
    return [f for f in all_files()
            if Path(f).suffix not in SKIP_SUFFIXES and "node_modules" not in f and f != SELF]


def resolves(ref: str, where: Path, tracked: list[str]) -> bool:
    if any(c in ref for c in "*<>{}") or re.search(r"\b[A-Z]{2,}\b", ref):
        return True                              # a pattern, not a path
    ref = re.sub(r"(\.\w+)/\.\w+$", r"\1", ref)  # "can_codec.h/.cc"
    for base in (ROOT, where.parent):
        if (base / ref).exists():
            return True
    return any(f.startswith(ref) for f in tracked)   # a stem: "firmware/src/auth/setpoint_auth"


def test_every_path_named_in_the_tree_exists():
    tracked = all_files()
    dangling = []
    for f in tracked_files():
        try:
            text = (ROOT / f).read_text()
        except (UnicodeDecodeError, FileNotFoundError):
            continue
        for n, line in enumerate(text.splitlines(), 1):
            for m in REF.finditer(line):
                if not resolves(m.group(1).rstrip("."), ROOT / f, tracked):
                    dangling.append(f"{f}:{n}: {m.group(1)}")
    assert not dangling, "paths that do not exist:\n" + "\n".join(dangling)


def test_nothing_points_into_a_developer_machine():
    hits = []
    for f in tracked_files():
        if f.startswith("tests/tools/rig/"):
            continue                               # guest paths as test data ("/work/my dir")
        try:
            text = (ROOT / f).read_text()
        except (UnicodeDecodeError, FileNotFoundError):
            continue
        hits += [f"{f}:{n}" for n, line in enumerate(text.splitlines(), 1) if "/work/" in line]
    assert not hits, "references to /work/: " + ", ".join(hits)


def test_the_check_finds_a_dangling_path():
    # the rule itself: a missing file is found, an existing one, a pattern and a stem are not
    tracked = all_files()
    assert not resolves("firmware/src/no_such_file.cc", ROOT / "README.md", tracked)
    assert resolves("firmware/src/core/controller.h", ROOT / "README.md", tracked)
    assert resolves("planner/experiments/NAME.toml", ROOT / "README.md", tracked)
    assert resolves("firmware/src/auth/setpoint_auth", ROOT / "README.md", tracked)
