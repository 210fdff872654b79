#!/usr/bin/env python3
"""Write protocol/python/allegro_lcm: lcm-gen's Python classes of protocol/lcm/*.lcm, and a copy of
those .lcm sources beside them (the recorder writes them into every MCAP file as the schemas).

They are committed so that `pip install .` gives the package without a build step; this script is
the only writer, and tests/protocol/test_lcm_python.py fails when they are not what lcm-gen (the
version of the lock) makes of the .lcm files today. `make build` runs it.

    .venv/bin/python protocol/tools/make_lcm_python.py          # rewrite what changed
    .venv/bin/python protocol/tools/make_lcm_python.py --check  # exit 1 if anything is stale
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from allegro_protocol.generated_file import write_or_check

ROOT = Path(__file__).resolve().parents[2]
LCM_DIR = ROOT / "protocol" / "lcm"
PACKAGE = ROOT / "protocol" / "python" / "allegro_lcm"
SOURCES = "lcm"   # allegro_lcm/lcm/*.lcm: the copies of the sources
HOW = "protocol/tools/make_lcm_python.py"


def lcm_gen() -> str:
    """The lcm-gen of this environment's lcm wheel (beside the interpreter), else the one on PATH."""
    beside = Path(sys.executable).with_name("lcm-gen")
    found = str(beside) if beside.exists() else shutil.which("lcm-gen")
    if not found:
        raise SystemExit("make_lcm_python: no lcm-gen (the lcm wheel's, `make setup`) beside "
                         f"{sys.executable} nor on PATH")
    return found


def render() -> dict[str, str]:
    """{path relative to the package: text} of everything the package should hold."""
    sources = sorted(LCM_DIR.glob("*.lcm"))
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([lcm_gen(), "--python", "--ppath", tmp, *map(str, sources)], check=True)
        out = {p.name: p.read_text() for p in sorted((Path(tmp) / "allegro_lcm").glob("*.py"))}
    out.update({f"{SOURCES}/{p.name}": p.read_text() for p in sources})
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--check", action="store_true", help="exit 1 if the package is not what this writes")
    args = p.parse_args(argv)
    files = render()
    rc = 0
    for rel, text in files.items():
        path = PACKAGE / rel
        if args.check or not path.exists() or path.read_text() != text:
            rc |= write_or_check(path, text, args.check, HOW)
    stale = sorted(str(q.relative_to(PACKAGE)) for q in PACKAGE.rglob("*")
                   if q.is_file() and "__pycache__" not in q.parts and str(q.relative_to(PACKAGE)) not in files)
    for rel in stale:   # a type removed from protocol/lcm
        if args.check:
            print(f"{PACKAGE / rel} is not made from protocol/lcm any more: run {HOW}", file=sys.stderr)
            rc = 1
        else:
            (PACKAGE / rel).unlink()
            print(f"removed {PACKAGE / rel}")
    return rc


if __name__ == "__main__":
    sys.exit(main())
