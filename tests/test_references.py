"""No dangling references: every path into the tree that a source file, comment or document names
(firmware/..., planner/..., protocol/..., tools/..., tests/...) exists, every document or firmware
source cited by its bare name (`method.md`, `hand_session.cc`) is one of the tree's, and nothing
points into the developers' own machine (/work/...). Paths a text names as patterns (`NAME.toml`, `<stamp>`, `*`) or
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


# a document or a firmware source named on its own; .h and .py are left out (system headers,
# vendors' headers and the tests' throw-away modules are named that way)
BARE = re.compile(r"(?<![\w./-])([\w-]+\.(?:md|cc))(?![\w])")


def cited_but_missing(text: str, names: set[str]) -> list[str]:
    return [m.group(1) for m in BARE.finditer(text) if m.group(1) not in names]


def test_every_document_and_source_cited_by_name_exists():
    """`see fw_loop.cc`, `(notes.md 2.5)`: a citation by bare name must name a file of the tree
    (the tests' own data files - a missing.md they write - are theirs to name)."""
    names = {Path(f).name for f in all_files()}
    dangling = []
    for f in tracked_files():
        if f.startswith("tests/"):
            continue
        try:
            text = (ROOT / f).read_text()
        except (UnicodeDecodeError, FileNotFoundError):
            continue
        for n, line in enumerate(text.splitlines(), 1):
            dangling += [f"{f}:{n}: {ref}" for ref in cited_but_missing(line, names)]
    assert not dangling, "cited by name, not in the tree:\n" + "\n".join(dangling)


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
    names = {Path(f).name for f in tracked}
    assert cited_but_missing("see fw_loop.cc and (notes.md 2.5)", names) == ["fw_loop.cc", "notes.md"]
    assert cited_but_missing("hand_session.cc, method.md and firmware/README.md", names) == []
