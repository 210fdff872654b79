"""Rotation of the recorder's MCAP files: disk-space limits for the logs directory.

``allegro-log-rotate`` runs before every recorder session (ExecStartPre of
allegro-recorder.service) and hourly (allegro-log-rotate.timer). It deletes whole recordings,
oldest first, until the logs directory is within its size limit, the file system has the free
space asked for, and nothing is older than the age limit - but it never deletes the newest
``keep_newest`` recordings (the session being recorded and the one before it).

A recording is ``<name>.mcap`` together with what the analysis tools put beside it
(``<name>.recovered.mcap``, ``<name>_report/``); they are counted and deleted together. Nothing
else in the directory is touched. The plan is a pure function (:func:`plan_rotation`); the shell
around it only lists, measures and unlinks.

Exit codes: 0 the limits hold (after deleting), 1 they cannot be met without deleting a
protected recording (nothing protected is deleted), 2 usage or configuration error.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import sys
import time
import tomllib
from collections.abc import Sequence
from pathlib import Path

GIB = 1024**3


@dataclasses.dataclass(frozen=True)
class RotationPolicy:
    """Limits for the logs directory. 0 turns a limit off."""

    max_total_bytes: int = 50 * GIB  # all recordings together
    min_free_bytes: int = 5 * GIB  # free space to leave on the file system
    max_age_s: float = 0.0  # delete recordings older than this (0 = keep while space allows)
    keep_newest: int = 2  # never delete the newest recordings (>= 1: the running session)

    def __post_init__(self) -> None:
        for name in ("max_total_bytes", "min_free_bytes", "max_age_s"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.keep_newest < 1:
            raise ValueError(f"keep_newest must be >= 1 (the running session), got {self.keep_newest}")


@dataclasses.dataclass(frozen=True)
class Recording:
    """One recording: its main file and the sidecars deleted with it."""

    name: str  # file name of the main .mcap
    size_bytes: int  # main file plus sidecars
    mtime_s: float  # of the main file [s since epoch]
    paths: tuple[Path, ...] = ()


@dataclasses.dataclass(frozen=True)
class RotationPlan:
    delete: tuple[Recording, ...]
    total_bytes_after: int
    free_bytes_after: int
    unmet: tuple[str, ...]  # limits that still do not hold after the plan; () = all hold


def plan_rotation(recordings: Sequence[Recording], free_bytes: int, now_s: float, policy: RotationPolicy) -> RotationPlan:
    """Which recordings to delete, oldest first (pure).

    Parameters
    ----------
    recordings : the recordings in the directory, any order
    free_bytes : free space on the file system now [bytes]
    now_s : current time [s since epoch]
    policy : the limits

    Returns
    -------
    RotationPlan : the recordings to delete (oldest first), the totals after deleting them, and
        the limits that cannot be met without touching the ``keep_newest`` protected recordings.
    """
    by_age = sorted(recordings, key=lambda r: (r.mtime_s, r.name))
    protected = set(id(r) for r in by_age[-policy.keep_newest :])
    total = sum(r.size_bytes for r in by_age)
    free = free_bytes
    delete: list[Recording] = []

    def over_limits(r: Recording) -> bool:
        too_big = policy.max_total_bytes > 0 and total > policy.max_total_bytes
        too_full = policy.min_free_bytes > 0 and free < policy.min_free_bytes
        too_old = policy.max_age_s > 0 and now_s - r.mtime_s > policy.max_age_s
        return too_big or too_full or too_old

    for r in by_age:
        if id(r) in protected or not over_limits(r):
            continue
        delete.append(r)
        total -= r.size_bytes
        free += r.size_bytes

    unmet = []
    if policy.max_total_bytes > 0 and total > policy.max_total_bytes:
        unmet.append(f"recordings take {total} bytes > max_total_bytes {policy.max_total_bytes}")
    if policy.min_free_bytes > 0 and free < policy.min_free_bytes:
        unmet.append(f"free space {free} bytes < min_free_bytes {policy.min_free_bytes}")
    return RotationPlan(tuple(delete), total, free, tuple(unmet))


def _tree_size(path: Path) -> int:
    if path.is_dir() and not path.is_symlink():
        return sum(p.lstat().st_size for p in path.rglob("*") if p.is_file() or p.is_symlink())
    return path.lstat().st_size


def scan_recordings(logs_dir: Path) -> list[Recording]:
    """The recordings in ``logs_dir`` (top level only), with their sidecars."""
    recordings = []
    for main in sorted(logs_dir.glob("*.mcap")):
        if main.name.endswith(".recovered.mcap") or not main.is_file() or main.is_symlink():
            continue
        stem = main.name[: -len(".mcap")]
        paths = [main] + [p for p in (logs_dir / f"{stem}.recovered.mcap", logs_dir / f"{stem}_report") if p.exists()]
        recordings.append(Recording(main.name, sum(_tree_size(p) for p in paths), main.stat().st_mtime, tuple(paths)))
    return recordings


def apply_plan(plan: RotationPlan) -> list[str]:
    """Delete the planned recordings; returns error messages for what could not be deleted."""
    errors = []
    for r in plan.delete:
        for path in r.paths:
            try:
                if path.is_dir() and not path.is_symlink():
                    shutil.rmtree(path)
                else:
                    path.unlink(missing_ok=True)
            except OSError as exc:
                errors.append(f"{path}: {exc.strerror}")
    return errors


def policy_from_toml(data: dict) -> RotationPolicy:
    """RotationPolicy from the [rotation] table of recorder.toml (units in the key names)."""
    known = {"max_total_gb", "min_free_gb", "max_age_days", "keep_newest"}
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"unknown key(s) in [rotation]: {', '.join(sorted(unknown))} (known: {', '.join(sorted(known))})")
    d = RotationPolicy()
    return RotationPolicy(
        max_total_bytes=int(float(data.get("max_total_gb", d.max_total_bytes / GIB)) * GIB),
        min_free_bytes=int(float(data.get("min_free_gb", d.min_free_bytes / GIB)) * GIB),
        max_age_s=float(data.get("max_age_days", d.max_age_s / 86400)) * 86400,
        keep_newest=int(data.get("keep_newest", d.keep_newest)),
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="allegro-log-rotate",
        description="Delete the oldest MCAP recordings until the logs directory is within its limits. "
        "Never deletes the newest --keep-newest recordings, so a running session is safe.",
        epilog="Exit codes: 0 limits hold, 1 limits cannot be met without deleting protected recordings, 2 usage/config error.",
    )
    parser.add_argument("--logs-dir", type=Path, required=True, help="directory the recorder writes to")
    parser.add_argument("--config", type=Path, default=None,
                        help="recorder.toml whose [rotation] table sets the limits (flags below override it)")
    parser.add_argument("--max-total-gb", type=float, default=None, help="limit for all recordings together (0 = off; default 50)")
    parser.add_argument("--min-free-gb", type=float, default=None, help="free space to leave on the file system (0 = off; default 5)")
    parser.add_argument("--max-age-days", type=float, default=None, help="delete older recordings (0 = off; default 0)")
    parser.add_argument("--keep-newest", type=int, default=None, help="recordings never deleted (>= 1; default 2)")
    parser.add_argument("--dry-run", action="store_true", help="print the plan, delete nothing")
    parser.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    args = parser.parse_args(argv)

    try:
        table = {}
        if args.config is not None:
            table = dict(tomllib.loads(args.config.read_text()).get("rotation", {}))
        for key in ("max_total_gb", "min_free_gb", "max_age_days", "keep_newest"):
            if getattr(args, key) is not None:
                table[key] = getattr(args, key)
        policy = policy_from_toml(table)
        if not args.logs_dir.is_dir():
            raise ValueError(f"{args.logs_dir} is not a directory")
    except (OSError, ValueError, tomllib.TOMLDecodeError) as exc:
        print(f"allegro-log-rotate: {exc}", file=sys.stderr)
        return 2

    recordings = scan_recordings(args.logs_dir)
    plan = plan_rotation(recordings, shutil.disk_usage(args.logs_dir).free, time.time(), policy)
    errors = [] if args.dry_run else apply_plan(plan)
    result = {
        "logs_dir": str(args.logs_dir),
        "dry_run": args.dry_run,
        "recordings": len(recordings),
        "deleted": [r.name for r in plan.delete],
        "freed_bytes": sum(r.size_bytes for r in plan.delete),
        "total_bytes_after": plan.total_bytes_after,
        "free_bytes_after": plan.free_bytes_after,
        "unmet": list(plan.unmet),
        "errors": errors,
    }
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        verb = "would delete" if args.dry_run else "deleted"
        for r in plan.delete:
            print(f"{verb} {r.name} ({r.size_bytes / 1e6:.1f} MB)")
        print(f"{args.logs_dir}: {len(recordings) - len(plan.delete)} recording(s), "
              f"{plan.total_bytes_after / GIB:.2f} GiB, {plan.free_bytes_after / GIB:.2f} GiB free")
    for message in list(plan.unmet) + errors:
        print(f"allegro-log-rotate: {message}", file=sys.stderr)
    return 1 if plan.unmet or errors else 0


if __name__ == "__main__":
    sys.exit(main())
