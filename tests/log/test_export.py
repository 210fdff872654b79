"""`allegro-log export`: candump -L text that can-utils reads back frame for frame, and an LCM log
that lcm's own EventLog reads back event for event."""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import can
import lcm
import pytest

from allegro_tools.log import export
from allegro_tools.log.load import load_run
from allegro_tools.log.sample_messages import make_state
from allegro_protocol import channels

CLI = [sys.executable, "-m", "allegro_tools.log.cli"]


@pytest.fixture
def can_recording(recorder_factory):
    bus_rx = can.Bus(interface="virtual", channel="export-test", receive_own_messages=False)
    bus_tx = can.Bus(interface="virtual", channel="export-test")
    r = recorder_factory(can_bus=bus_rx, can_interface="can0")
    sent = [can.Message(arbitration_id=0x080 + k % 4, is_extended_id=False, data=bytes([k % 256, 1, 2, 3, 4, 5, 6, 7]))
            for k in range(60)]
    sent.append(can.Message(arbitration_id=0x040, is_extended_id=False, is_remote_frame=True, dlc=0))  # a request
    sent.append(can.Message(arbitration_id=0x12345678, is_extended_id=True, data=b"\x01\x02"))
    for m in sent:
        bus_tx.send(m)
    bus_tx.send(can.Message(arbitration_id=0x20000004, is_error_frame=True, is_extended_id=False, data=bytes(8)))
    for i in range(30):
        r.lc.publish(channels.STATE, make_state(i).encode())
    t_end = time.monotonic() + 60
    while (r.rec.counters.can_frames < len(sent) + 1 or r.rec.counters.lcm_messages < 30) and time.monotonic() < t_end:
        time.sleep(0.01)
    r.stop()
    bus_tx.shutdown()
    bus_rx.shutdown()
    return r.rec.path, sent


def test_candump_is_read_back_by_python_can_and_can_utils(can_recording, tmp_path):
    path, sent = can_recording
    out = tmp_path / "run.log"
    res = export.export_candump(path, out)
    assert res["frames"] == len(sent) and res["error_frames_left_out"] == 1 and res["problems"] == []
    back = list(can.CanutilsLogReader(out))
    assert [(m.arbitration_id, m.is_extended_id, m.is_remote_frame, bytes(m.data)) for m in back] == \
        [(m.arbitration_id, m.is_extended_id, m.is_remote_frame, bytes(m.data)) for m in sent]
    assert {m.channel for m in back} == {"can0"}
    rec = load_run(path, topics=["can/can0"])["can/can0"]
    kernel_t = [t / 1e9 for t, e in zip(rec["timestamp_ns"], rec["is_error"]) if not e]
    assert [m.timestamp for m in back] == pytest.approx(kernel_t, abs=2e-6)   # %f: microseconds
    # can-utils' own parser (the one canplayer uses) reads every line
    long = subprocess.run(["log2long"], stdin=open(out), capture_output=True, text=True, check=True).stdout
    assert len(long.splitlines()) == len(sent)
    assert "12345678" in long and "080" in long


def test_candump_interface_renamed_and_cli(can_recording, tmp_path):
    path, sent = can_recording
    r = subprocess.run(CLI + ["export", str(path), "--candump", "--interface", "vcan0", "--error-frames"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = export.default_output(path, "candump")
    assert str(out) in r.stdout
    lines = out.read_text().splitlines()
    assert len(lines) == len(sent) + 1 and all(" vcan0 " in x for x in lines)
    r2 = subprocess.run(CLI + ["export", str(path), "--candump"], capture_output=True, text=True)
    assert r2.returncode == 2 and "exists" in r2.stderr            # never overwrites


def test_lcmlog_read_back_by_lcm_eventlog(can_recording, tmp_path):
    path, sent = can_recording
    out = tmp_path / "run.lcmlog"
    res = export.export_lcmlog(path, out)
    assert res["per_channel"][channels.STATE] == 30 and res["per_channel"]["can/can0"] == len(sent) + 1
    events = list(lcm.EventLog(str(out), "r"))
    assert len(events) == res["events"]
    states = [e for e in events if e.channel == channels.STATE]
    assert [e.data for e in states] == [make_state(i).encode() for i in range(30)]
    rec = load_run(path, topics=[channels.STATE])[channels.STATE]
    assert [e.timestamp for e in states] == [int(t) // 1000 for t in rec.log_time_ns]
    assert all(not e.channel.startswith("/viz/") for e in events)
    # lcm-logplayer (from the lcm wheel) plays every event (onto memq://: nothing leaves the process)
    player = Path(sys.executable).parent / "lcm-logplayer"
    played = subprocess.run([str(player), "-v", "-s", "0", "-l", "memq://", str(out)], capture_output=True,
                            text=True, check=True, timeout=120).stdout
    assert sum(" Channel " in line for line in played.splitlines()) == res["events"]
    only = export.export_lcmlog(path, tmp_path / "state.lcmlog", channels=channels.STATE)
    assert only["per_channel"] == {channels.STATE: 30}


def test_bad_channel_regex_is_a_usage_error(can_recording):
    path, _ = can_recording
    r = subprocess.run(CLI + ["export", str(path), "--lcmlog", "--channels", "("], capture_output=True, text=True)
    assert r.returncode == 2 and "not a regex" in r.stderr
