"""What a recording says about its run: file name, and the metadata written at its start."""
from __future__ import annotations

import datetime as dt
import importlib.metadata
import os
import platform
import re
import shlex
import socket
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[3]
# In a checkout, recordings go to its logs/; an installed copy writes to ./logs (the deployment
# units pass --out-dir).
DEFAULT_LOG_DIR = REPO_ROOT / "logs" if (REPO_ROOT / "protocol" / "lcm").is_dir() else Path("logs")
_SAFE = re.compile(r"[^A-Za-z0-9_.-]+")


def safe_name(experiment: str) -> str:
    """An experiment name usable in a file name ('apple 1/b' -> 'apple-1-b')."""
    s = _SAFE.sub("-", experiment.strip()).strip("-.")
    return s[:80] or "run"


def run_file_name(experiment: str, now: dt.datetime) -> str:
    """<UTC time>_<experiment>.mcap: sorts by time, says what it is, unique per second."""
    return f"{now.astimezone(dt.timezone.utc):%Y%m%dT%H%M%SZ}_{safe_name(experiment)}.mcap"


def unique_path(directory: Path, name: str) -> Path:
    """directory/name, or name with -2, -3, ... if it exists (two runs started in one second)."""
    p = directory / name
    stem, n = p.stem, 2
    while p.exists():
        p = directory / f"{stem}-{n}.mcap"
        n += 1
    return p


def git_revision(root: Path = REPO_ROOT) -> dict[str, str]:
    """Commit and whether the tree had local changes; empty values when not in a checkout."""
    def git(*args):
        try:
            r = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            return ""
        return r.stdout.strip() if r.returncode == 0 else ""
    rev = git("rev-parse", "HEAD")
    dirty = git("status", "--porcelain", "--untracked-files=no") if rev else ""
    return {"git_revision": rev, "git_dirty": "true" if dirty else ("false" if rev else "")}


def versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for dist in ("allegro-cdscms", "lcm", "mcap", "python-can", "numpy", "zstandard"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = ""
    return out


def run_metadata(experiment: str, argv: list[str], started: dt.datetime) -> dict[str, str]:
    return {"experiment": experiment, "command_line": shlex.join(argv),
            "started_utc": started.astimezone(dt.timezone.utc).isoformat(),
            "hostname": socket.gethostname(), "user": os.environ.get("USER", ""),
            "cwd": os.getcwd(), "python_executable": sys.executable, **git_revision()}
