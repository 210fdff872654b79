"""The recorder as its own process on udpm multicast: nominal hand load recorded with zero loss.

Needs a private network namespace (udpm never runs in the host's): `make test-unit` runs the
non-rig tests under `allegro-rig --netns`, which sets ALLEGRO_RIG; elsewhere this is skipped.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from allegro_tools.log import info, load, report
from allegro_tools.log.sample_messages import make_state, make_status, make_step
from allegro_protocol import channels

URL = "udpm://239.255.76.67:7667?ttl=0"
pytestmark = pytest.mark.skipif(not os.environ.get("ALLEGRO_RIG"),
                                reason="udpm only inside a private network namespace (allegro-rig --netns)")


def stop(p):
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err.decode()


def test_nominal_load_zero_loss(tmp_path, recorder_process):
    out = tmp_path / "nominal.mcap"
    p, lc = recorder_process(out, "-e", "nominal")
    n = 1000  # 3 s of 333 Hz state, status at 10 Hz, step reports at 1 Hz
    for i in range(n):
        lc.publish(channels.STATE, make_state(i).encode())
        if i % 33 == 0:
            lc.publish(channels.STATUS, make_status(i // 33).encode())
        if i % 333 == 0:
            lc.publish(channels.STEP, make_step(i // 333).encode())
        time.sleep(0.003)
    time.sleep(0.5)
    stop(p)
    d = info.info(out)
    ch = {c["topic"]: c for c in d["channels"]}
    assert ch[channels.STATE]["messages"] == n and ch[channels.STATE]["sequence_lost"] == 0
    assert ch[channels.STATUS]["messages"] == len(range(0, n, 33))
    assert ch[channels.STEP]["messages"] == len(range(0, n, 333))
    assert ch["/viz/ALLEGRO_STATE/joint_states"]["messages"] == n
    seq = load.load_run(out, topics=[channels.STATE], fields=["sequence"])[channels.STATE]["sequence"]
    np.testing.assert_array_equal(seq, np.arange(n))
    # and the report on that cross-process recording
    s = report.write_report(out, tmp_path / "report")
    assert s["problems"] == [] and s["paper_table"][0]["iterations"] == len(range(0, n, 333)) - 1
    assert {"joints.png", "timing.png", "ellipsoids.png", "iterations.png"} <= set(s["plots"])
    assert s["timing"]["cycles"] == n


def test_gap_in_the_sender_sequence_is_reported(tmp_path, recorder_process):
    out = tmp_path / "gap.mcap"
    p, lc = recorder_process(out)
    for i in list(range(10)) + list(range(15, 20)):
        lc.publish(channels.STATE, make_state(i).encode())
        time.sleep(0.003)
    time.sleep(0.5)
    p.send_signal(signal.SIGTERM)
    _out, err = p.communicate(timeout=120)
    assert p.returncode == 0
    ch = {c["topic"]: c for c in info.info(out)["channels"]}
    assert ch[channels.STATE]["sequence_lost"] == 5


def test_replay_drives_a_live_subscriber_from_another_process(tmp_path, recorder_process):
    src = tmp_path / "src.mcap"
    p, lc = recorder_process(src)
    sent = [make_state(i).encode() for i in range(200)]
    for d in sent:
        lc.publish(channels.STATE, d)
        time.sleep(0.001)
    time.sleep(0.5)
    stop(p)
    got = []
    lc.subscribe(channels.STATE, lambda ch, d: got.append(d)).set_queue_capacity(10000)
    r = subprocess.Popen([sys.executable, "-m", "allegro_tools.log.cli", "replay", str(src), "--speed", "2",
                          "--lcm-url", URL], stderr=subprocess.PIPE)
    t_end = time.monotonic() + 120
    while r.poll() is None and time.monotonic() < t_end:
        lc.handle_timeout(50)
    while lc.handle_timeout(200) > 0:
        pass
    assert r.returncode == 0, r.stderr.read().decode()
    assert got == sent
