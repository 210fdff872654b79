"""The recorder as a process: SIGTERM finishes the file, SIGKILL leaves a salvageable one, a full
disk gives a clear error and keeps what was flushed. LCM input comes from an lcm log file through
LCM's file:// provider, so these need no network."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import lcm
import numpy as np
import pytest
from mcap.reader import make_reader

from allegro_tools.log import info, load, mcap_scan, recover
from allegro_tools.log.sample_messages import make_state
from allegro_protocol import channels

CLI = [sys.executable, "-m", "allegro_tools.log.cli"]


def write_lcmlog(path: Path, n: int, period_us: int = 3000):
    log = lcm.EventLog(str(path), "w", overwrite=True)
    t0 = int(time.time() * 1e6)
    for i in range(n):
        log.write_event(t0 + i * period_us, channels.STATE, make_state(i, utime=t0 + i * period_us).encode())
    log.close()


def readable_messages(path: Path) -> int:
    if not path.exists():
        return 0
    scan = mcap_scan.Scan(path=path, size=0)
    return sum(len(b.log_time_ns) for _cid, b in mcap_scan.iter_blocks(path, [channels.STATE], scan))


def start_recorder(tmp_path: Path, n_events: int, *extra):
    src = tmp_path / "src.lcmlog"
    write_lcmlog(src, n_events)
    out = tmp_path / "run.mcap"
    p = subprocess.Popen(CLI + ["record", "-q", "--lcm-url", f"file://{src}?speed=1", "-o", str(out),
                                "--flush-interval", "0.2", "--no-mirrors", *extra],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    return p, out


def wait_readable(p, out: Path, n: int, timeout_s: float = 120):
    """Progress wait until n messages are on disk (not a timing assertion)."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end and p.poll() is None:
        if readable_messages(out) >= n:
            return
        time.sleep(0.1)
    pytest.fail(f"recorder did not write {n} messages (rc={p.poll()})")


def sequences(path: Path) -> np.ndarray:
    return load.load_run(path, topics=[channels.STATE], fields=["sequence"])[channels.STATE]["sequence"]


def test_sigterm_finishes_the_file(tmp_path):
    p, out = start_recorder(tmp_path, 20_000)
    wait_readable(p, out, 300)
    p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 0, stderr.decode()
    assert stdout.decode().strip() == str(out)
    with open(out, "rb") as f:   # finished and indexed: the library's seeking reader works
        r = make_reader(f)
        n = r.get_summary().statistics.channel_message_counts
        assert sum(n.values()) >= 300
        assert "recording_summary" in [m.name for m in r.iter_metadata()]
    s = sequences(out)
    np.testing.assert_array_equal(s, np.arange(len(s)))


def test_sigkill_leaves_a_salvageable_file(tmp_path):
    p, out = start_recorder(tmp_path, 20_000)
    wait_readable(p, out, 300)
    p.kill()
    p.communicate(timeout=60)
    before = readable_messages(out)
    d = info.info(out)
    assert not d["complete"] and any("not finished" in x for x in d["problems"])
    res = recover.recover(out)
    rec = Path(res["output"])
    assert res["messages"] >= before >= 300
    with open(rec, "rb") as f:
        r = make_reader(f)
        counts = r.get_summary().statistics.channel_message_counts
        assert sum(counts.values()) == res["messages"]
        names = [m.name for m in r.iter_metadata()]
    assert "run" in names and "recovery" in names
    s = sequences(rec)   # a contiguous prefix: nothing flushed was lost or reordered
    np.testing.assert_array_equal(s, np.arange(len(s)))


def test_end_of_lcm_log_source_finishes(tmp_path):
    src = tmp_path / "src.lcmlog"
    write_lcmlog(src, 500)
    out = tmp_path / "conv.mcap"
    r = subprocess.run(CLI + ["record", "-q", "--lcm-url", f"file://{src}?speed=0", "-o", str(out)],
                       capture_output=True, timeout=120)
    assert r.returncode == 0, r.stderr.decode()
    np.testing.assert_array_equal(sequences(out), np.arange(500))


def test_full_disk_is_a_clear_error_and_keeps_flushed_data(tmp_path):
    if shutil.which("unshare") is None or os.geteuid() != 0:
        pytest.skip("needs root and unshare -m for a private small tmpfs")
    small = tmp_path / "small"
    small.mkdir()
    src = tmp_path / "src.lcmlog"
    log = lcm.EventLog(str(src), "w", overwrite=True)
    rng = np.random.default_rng(0)
    t0 = int(time.time() * 1e6)
    for i in range(4000):  # 4 MB of incompressible messages for a 1 MiB file system
        log.write_event(t0 + i * 500, "NOISE", rng.bytes(1000))
    log.close()
    rec_out = tmp_path / "rec.mcap"
    script = (f"mount -t tmpfs -o size=1m tmpfs {small} || exit 77; "
              f"{sys.executable} -m allegro_tools.log.cli record -q --min-free-mb 0 --no-mirrors "
              f"--flush-interval 0.05 --lcm-url 'file://{src}?speed=1' -o {small}/run.mcap; echo rc=$?; "
              f"{sys.executable} -m allegro_tools.log.cli recover {small}/run.mcap -o {rec_out} --json")
    r = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, timeout=300, text=True)
    if r.returncode == 77 or "rc=" not in r.stdout:
        pytest.skip(f"cannot mount a private tmpfs here: {r.stderr[-300:]}")
    assert "rc=1" in r.stdout, r.stdout + r.stderr
    assert "No space left on device" in r.stderr and "recover" in r.stderr
    res = json.loads(r.stdout[r.stdout.index("{"):])
    assert res["messages"] > 0
    with open(rec_out, "rb") as f:
        msgs = [m.data for _s, _c, m in make_reader(f).iter_messages(topics=["NOISE"], log_time_order=False)]
    rng = np.random.default_rng(0)   # what was kept is exactly the first messages, intact
    assert msgs == [rng.bytes(1000) for _ in range(len(msgs))]
