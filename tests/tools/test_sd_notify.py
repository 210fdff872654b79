"""sd_notify: the datagrams a Type=notify unit's supervisor reads, and allegro-log record as such a service."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from allegro_tools import sd_notify


@pytest.fixture
def notify_socket(tmp_path):
    path = tmp_path / "notify.sock"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(str(path))
    s.settimeout(0.5)
    yield path, s
    s.close()


def test_notify_sends_one_datagram(notify_socket):
    path, s = notify_socket
    assert sd_notify.notify("READY=1\nSTATUS=x", {"NOTIFY_SOCKET": str(path)})
    assert s.recv(4096) == b"READY=1\nSTATUS=x"


def test_abstract_socket_name():
    name = f"allegro-test-{os.getpid()}"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind("\0" + name)
    s.settimeout(0.5)
    try:
        assert sd_notify.notify("WATCHDOG=1", {"NOTIFY_SOCKET": "@" + name})
        assert s.recv(64) == b"WATCHDOG=1"
    finally:
        s.close()


@pytest.mark.parametrize("env", [{}, {"NOTIFY_SOCKET": ""}, {"NOTIFY_SOCKET": "vsock:2:1234"},
                                 {"NOTIFY_SOCKET": "/nonexistent/notify.sock"}])
def test_no_supervisor_is_no_error(env):
    assert sd_notify.notify("READY=1", env) is False


def test_watchdog_period():
    assert sd_notify.watchdog_period_s({"WATCHDOG_USEC": "30000000"}) == 30.0
    assert sd_notify.watchdog_period_s({"WATCHDOG_USEC": "30000000", "WATCHDOG_PID": str(os.getpid())}) == 30.0
    assert sd_notify.watchdog_period_s({"WATCHDOG_USEC": "30000000", "WATCHDOG_PID": str(os.getpid() + 1)}) is None
    for env in ({}, {"WATCHDOG_USEC": "0"}, {"WATCHDOG_USEC": "x"}):
        assert sd_notify.watchdog_period_s(env) is None


def test_recorder_is_ready_pings_the_watchdog_and_says_it_stops(notify_socket, tmp_path):
    """allegro-log record as allegro-recorder.service runs it (Type=notify, WatchdogSec): READY=1
    once recording, WATCHDOG=1 again and again while it runs, STOPPING=1 on SIGTERM."""
    path, s = notify_socket
    env = {**os.environ, "NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "400000"}   # pings every 0.1 s
    p = subprocess.Popen([sys.executable, "-m", "allegro_tools.log.cli", "record", "--lcm-url", "memq://",
                          "--out-dir", str(tmp_path), "--experiment", "notify", "--quiet", "--no-fsync"],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    got: list[bytes] = []
    try:
        deadline = time.monotonic() + 120      # bounds a hang only (a loaded machine is slow to import)
        while time.monotonic() < deadline and got.count(b"WATCHDOG=1") < 3 and p.poll() is None:
            try:
                got.append(s.recv(4096))
            except TimeoutError:
                pass
        assert got and got[0].startswith(b"READY=1\nSTATUS=recording to "), got
        assert got.count(b"WATCHDOG=1") >= 3, (got, p.poll())
    finally:
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    rest = []
    while True:
        try:
            rest.append(s.recv(4096))
        except TimeoutError:
            break
    assert rest[-1] == b"STOPPING=1", rest
    assert out.strip().endswith(".mcap")
