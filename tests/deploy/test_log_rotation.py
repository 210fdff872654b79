"""tools/allegro_tools/deploy/log_rotation.py: the pure plan and the file-system shell."""

import json
import os
from pathlib import Path

import pytest

from allegro_tools.deploy import log_rotation as lr

GIB = lr.GIB
NOW = 1_765_000_000.0


def rec(name: str, size: int, age_s: float) -> lr.Recording:
    return lr.Recording(name, size, NOW - age_s)


def names(plan: lr.RotationPlan) -> list[str]:
    return [r.name for r in plan.delete]


def test_within_limits_deletes_nothing():
    recs = [rec("a.mcap", GIB, 300), rec("b.mcap", GIB, 200)]
    plan = lr.plan_rotation(recs, free_bytes=100 * GIB, now_s=NOW, policy=lr.RotationPolicy(max_total_bytes=3 * GIB))
    assert names(plan) == [] and plan.unmet == () and plan.total_bytes_after == 2 * GIB


def test_total_limit_deletes_oldest_first_until_it_holds():
    recs = [rec("c.mcap", GIB, 100), rec("a.mcap", GIB, 300), rec("d.mcap", GIB, 50), rec("b.mcap", GIB, 200)]
    plan = lr.plan_rotation(recs, 100 * GIB, NOW, lr.RotationPolicy(max_total_bytes=2 * GIB, min_free_bytes=0))
    assert names(plan) == ["a.mcap", "b.mcap"]
    assert plan.total_bytes_after == 2 * GIB and plan.unmet == ()


def test_free_space_limit_counts_freed_bytes():
    recs = [rec(f"{i}.mcap", GIB, 1000 - i) for i in range(5)]
    plan = lr.plan_rotation(recs, free_bytes=GIB // 2, now_s=NOW, policy=lr.RotationPolicy(max_total_bytes=0, min_free_bytes=2 * GIB))
    assert names(plan) == ["0.mcap", "1.mcap"]
    assert plan.free_bytes_after == GIB // 2 + 2 * GIB


def test_newest_are_never_deleted_and_unmet_is_reported():
    recs = [rec("old.mcap", 5 * GIB, 100), rec("prev.mcap", 5 * GIB, 50), rec("current.mcap", 5 * GIB, 0)]
    plan = lr.plan_rotation(recs, 100 * GIB, NOW, lr.RotationPolicy(max_total_bytes=GIB, keep_newest=2))
    assert names(plan) == ["old.mcap"]
    assert len(plan.unmet) == 1 and "max_total_bytes" in plan.unmet[0]
    plan = lr.plan_rotation(recs, 0, NOW, lr.RotationPolicy(max_total_bytes=0, min_free_bytes=GIB, keep_newest=3))
    assert names(plan) == [] and "min_free_bytes" in plan.unmet[0]


def test_age_limit_deletes_only_old_ones():
    day = 86400
    recs = [rec("a.mcap", 1, 10 * day), rec("b.mcap", 1, 8 * day), rec("c.mcap", 1, 2 * day), rec("d.mcap", 1, 9 * day)]
    plan = lr.plan_rotation(recs, 100 * GIB, NOW, lr.RotationPolicy(max_age_s=7 * day, keep_newest=1))
    assert names(plan) == ["a.mcap", "d.mcap", "b.mcap"]


def test_equal_mtimes_order_by_name():
    recs = [rec("b.mcap", GIB, 10), rec("a.mcap", GIB, 10), rec("z.mcap", GIB, 0)]
    plan = lr.plan_rotation(recs, 100 * GIB, NOW, lr.RotationPolicy(max_total_bytes=GIB + 1, keep_newest=1))
    assert names(plan) == ["a.mcap", "b.mcap"]


def test_policy_validation_and_toml():
    with pytest.raises(ValueError, match="keep_newest"):
        lr.RotationPolicy(keep_newest=0)
    with pytest.raises(ValueError, match="max_total_bytes"):
        lr.RotationPolicy(max_total_bytes=-1)
    p = lr.policy_from_toml({"max_total_gb": 1.5, "min_free_gb": 0, "max_age_days": 2, "keep_newest": 3})
    assert p == lr.RotationPolicy(int(1.5 * GIB), 0, 2 * 86400.0, 3)
    assert lr.policy_from_toml({}) == lr.RotationPolicy()
    with pytest.raises(ValueError, match="unknown key"):
        lr.policy_from_toml({"max_total": 1})


def make_recording(d: Path, stem: str, size: int, mtime: float, sidecars: bool = False) -> None:
    (d / f"{stem}.mcap").write_bytes(b"\0" * size)
    if sidecars:
        (d / f"{stem}.recovered.mcap").write_bytes(b"\0" * size)
        (d / f"{stem}_report").mkdir()
        (d / f"{stem}_report" / "summary.json").write_bytes(b"\0" * size)
    for p in d.glob(f"{stem}*"):
        os.utime(p, (mtime, mtime))


def test_scan_groups_sidecars_and_ignores_other_files(tmp_path):
    make_recording(tmp_path, "20261213T010000Z_a", 100, NOW - 300, sidecars=True)
    make_recording(tmp_path, "20261213T020000Z_b", 50, NOW - 100)
    (tmp_path / "notes.txt").write_text("keep me")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "x.mcap").write_bytes(b"1")
    recs = {r.name: r for r in lr.scan_recordings(tmp_path)}
    assert set(recs) == {"20261213T010000Z_a.mcap", "20261213T020000Z_b.mcap"}
    assert recs["20261213T010000Z_a.mcap"].size_bytes == 300 and len(recs["20261213T010000Z_a.mcap"].paths) == 3


def test_cli_deletes_oldest_with_sidecars(tmp_path, capsys):
    for i in range(4):
        make_recording(tmp_path, f"rec{i}", 1000, NOW - 1000 + i, sidecars=(i == 0))
    (tmp_path / "notes.txt").write_text("keep me")
    # 0.000004 GiB ~ 4295 bytes of 6000: deleting rec0 (3000 bytes with its sidecars) is enough
    args = ["--logs-dir", str(tmp_path), "--max-total-gb", "0.000004", "--min-free-gb", "0", "--json"]
    assert lr.main(args + ["--dry-run"]) == 0
    assert json.loads(capsys.readouterr().out)["deleted"] == ["rec0.mcap"]
    assert (tmp_path / "rec0.mcap").exists()
    assert lr.main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["deleted"] == ["rec0.mcap"] and out["freed_bytes"] == 3000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "rec1.mcap", "rec2.mcap", "rec3.mcap"]


def test_cli_unmet_limit_exits_1_and_keeps_protected(tmp_path, capsys):
    make_recording(tmp_path, "only", 5000, NOW)
    assert lr.main(["--logs-dir", str(tmp_path), "--max-total-gb", "0.000001", "--min-free-gb", "0"]) == 1
    assert "max_total_bytes" in capsys.readouterr().err
    assert (tmp_path / "only.mcap").exists()


def test_cli_config_file_and_errors(tmp_path, capsys):
    cfg = tmp_path / "recorder.toml"
    cfg.write_text("[rotation]\nmax_total_gb = 0\nmin_free_gb = 0\nkeep_newest = 1\nmax_age_days = 1\n")
    logs = tmp_path / "logs"
    logs.mkdir()
    make_recording(logs, "old", 10, NOW - 3 * 86400)
    os.utime(logs / "old.mcap", (1.0, 1.0))
    make_recording(logs, "new", 10, 2.0)
    os.utime(logs / "new.mcap")  # now
    assert lr.main(["--logs-dir", str(logs), "--config", str(cfg)]) == 0
    assert [p.name for p in logs.iterdir()] == ["new.mcap"]
    cfg.write_text("[rotation]\nmax_total = 1\n")
    assert lr.main(["--logs-dir", str(logs), "--config", str(cfg)]) == 2
    assert "unknown key" in capsys.readouterr().err
    assert lr.main(["--logs-dir", str(tmp_path / "missing")]) == 2
