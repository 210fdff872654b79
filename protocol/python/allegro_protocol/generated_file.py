"""Committed files that a script generates (the DBC, the Foxglove layout): write, or check current."""
from __future__ import annotations

import sys
from pathlib import Path


def write_or_check(path: Path, text: str, check: bool, how_to_regenerate: str) -> int:
    """check: 0 if `path` holds exactly `text`, else 1 with a message naming `how_to_regenerate`.
    Otherwise write `text` to `path` (creating its folder), print the path, return 0."""
    path = Path(path)
    if check:
        if not path.exists() or path.read_text() != text:
            print(f"{path} is stale: run {how_to_regenerate}", file=sys.stderr)
            return 1
        return 0
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    print(path)
    return 0
