"""Shared helpers for the allegro-log tests: message factories and a recorder running in a thread."""
from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import lcm
import pytest
from allegro_protocol import channels
from allegro_tools.log.recorder import Recorder, RecorderConfig
from allegro_tools.log.sample_messages import make_setpoint, make_state, make_step  # noqa: F401

REPO = Path(__file__).resolve().parents[2]
ALLEGRO_LOG = [sys.executable, "-m", "allegro_tools.log.cli"]


class ThreadedRecorder:
    """A Recorder on memq:// running in a thread; publish through .lc, then .stop()."""

    def __init__(self, tmp_path: Path, **cfg):
        self.lc = lcm.LCM("memq://")
        can_bus = cfg.pop("can_bus", None)
        cfg.setdefault("out_dir", tmp_path)
        cfg.setdefault("fsync", False)
        cfg.setdefault("lcm_url", "memq://")
        self.rec = Recorder(RecorderConfig(**cfg), lc=self.lc, can_bus=can_bus,
                            log=lambda s: None)
        self.stop_event = threading.Event()
        self.summary = None
        self.thread = threading.Thread(target=self._run)
        self.thread.start()

    def _run(self):
        self.summary = self.rec.run(self.stop_event)

    def wait_written(self, n: int, timeout_s: float = 60):
        """Until the recorder wrote n LCM messages (a progress wait, not a timing assertion)."""
        t_end = time.monotonic() + timeout_s
        while self.rec.counters.lcm_messages < n and time.monotonic() < t_end:
            time.sleep(0.01)

    def stop(self):
        self.stop_event.set()
        self.thread.join(60)
        assert not self.thread.is_alive()
        return self.summary


@pytest.fixture
def recorder_factory(tmp_path):
    made = []

    def make(**cfg):
        r = ThreadedRecorder(tmp_path, **cfg)
        made.append(r)
        return r
    yield make
    for r in made:
        if r.thread.is_alive():
            r.stop()


def start_recorder_process(out, url, *extra, timeout_s: float = 180.0):
    """`allegro-log record` on the udpm `url` as its own process; returns (process, LCM) once its
    first status message arrived, i.e. once it is subscribed. Only inside a private network
    namespace (the rig's `lcm_url`)."""

    lc = lcm.LCM(url)
    seen = []
    sub = lc.subscribe(channels.RECORDER_STATUS, lambda ch, d: seen.append(d))
    p = subprocess.Popen(ALLEGRO_LOG + ["record", "-q", "--lcm-url", url, "-o", str(out), *extra],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    t_end = time.monotonic() + timeout_s
    while not seen and time.monotonic() < t_end and p.poll() is None:
        lc.handle_timeout(100)
    lc.unsubscribe(sub)
    if not seen:
        p.kill()
        _o, err = p.communicate()
        pytest.fail(f"recorder did not come up (rc {p.returncode}): {err.decode()[-2000:]}")
    return p, lc


@pytest.fixture
def recorder_process(lcm_url):
    procs = []

    def start(out, *extra, timeout_s: float = 180.0):
        p, lc = start_recorder_process(out, lcm_url, *extra, timeout_s=timeout_s)
        procs.append(p)
        return p, lc
    yield start
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.communicate()

