"""tools/allegro_tools/deploy/allegro-can-setup and allegro-hand-safe-stop (tools/allegro_tools/deploy/safe_stop.py).

Natively (no CAN in this kernel): usage errors, the missing-adapter message, a non-CAN interface.
Marker split (the kernel's half in the split rig's guest, or natively where the kernel has CAN): a
vcan interface brought up and checked, and the exact frames of the safe stop, decoded with the
protocol codec.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from allegro_protocol import codec
from allegro_protocol.messages import ServoOff, Torque
from allegro_protocol.pycan import from_can_message
from allegro_tools.deploy import safe_stop
from allegro_tools.rig import initramfs, native

REPO = Path(__file__).resolve().parents[2]
SETUP = REPO / "tools" / "allegro_tools" / "deploy" / "allegro-can-setup"
WAIT_S = 240.0  # bound on waits in the rig's emulated guest (Python start-up there), not a speed check


def run(*argv: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([*map(str, argv)], capture_output=True, text=True, timeout=WAIT_S, env=os.environ | (env or {}))


def test_one_txqueuelen_everywhere():
    """can.env's CAN_TXQUEUELEN is the one value: the set-up script's own default, the docs and the
    rig's vcan say the same."""

    env = dict(line.split("=", 1) for line in (REPO / "tools/allegro_tools/deploy/config/can.env").read_text().splitlines()
               if line and not line.startswith("#"))
    n = int(env["CAN_TXQUEUELEN"])
    assert f"TXQUEUELEN=${{CAN_TXQUEUELEN:-{n}}}" in SETUP.read_text()
    for doc in ("firmware/README.md", "tools/allegro_tools/deploy/README.md"):
        said = [int(x) for x in re.findall(r"txqueuelen[` ]+(\d+)|CAN_TXQUEUELEN` \| `(\d+)", (REPO / doc).read_text())
                for x in x if x]
        assert said and set(said) == {n}, (doc, said)
    assert native.VCAN_TXQUEUELEN == initramfs.GuestNet().txqueuelen == n


def test_unit_interface_and_can_env_must_agree():
    r = run(SETUP, "--interface", "can1", "--check", env={"CAN_UNIT_INTERFACE": "can0"})
    assert r.returncode == 2 and "make install CAN_INTERFACE=can1" in r.stderr


def test_usage_errors_exit_2():
    for args in (["--bitrate", "fast"], ["--interface", "bad name!"], ["--lcm-route", "maybe"], ["--nope"]):
        r = run(SETUP, *args)
        assert r.returncode == 2, args
        assert r.stderr.startswith("allegro-can-setup: "), args
    with pytest.raises(SystemExit) as exc:
        safe_stop.main(["--device", "7"])
    assert exc.value.code == 2


def test_help_explains_the_defaults():
    r = run(SETUP, "--help")
    assert r.returncode == 0
    for word in ("1000000", "restart-ms", "txqueuelen", "PCAN-USB", "can.env"):
        assert word in r.stdout


def test_missing_adapter_says_what_to_do():
    r = run(SETUP, "--interface", "nosuchcan0", "--wait-s", "0")
    assert r.returncode == 1
    assert "no CAN interface nosuchcan0" in r.stderr
    assert "lsusb" in r.stderr and "peak_usb" in r.stderr and "CAN_INTERFACE" in r.stderr


def test_environment_file_variables_are_the_defaults():
    r = run(SETUP, "--wait-s", "0", env={"CAN_INTERFACE": "fromenv0"})
    assert r.returncode == 1 and "no CAN interface fromenv0" in r.stderr


def test_non_can_interface_is_refused():
    r = run(SETUP, "--interface", "lo", "--check", "--wait-s", "0")
    assert r.returncode == 1
    assert "lo is not a CAN interface (ARPHRD type 772" in r.stderr


def test_safe_stop_without_interface_fails_loudly(capsys):
    assert safe_stop.main(["--interface", "nosuchcan0"]) == 1
    assert "cannot send servo off" in capsys.readouterr().err


def test_safe_stop_frames_are_zero_torque_then_servo_off():
    frames = safe_stop.safe_stop_frames(device_id=1)
    decoded = [codec.decode(f) for f in frames]
    assert [type(m) for m in decoded] == [Torque] * 4 + [ServoOff]
    assert [m.finger for m in decoded[:4]] == [0, 1, 2, 3]
    assert all(tuple(m.pwm) == (0, 0, 0, 0) for m in decoded[:4])
    assert all(m.device_id == 1 for m in decoded)
    # the CAN IDs of protocol/allegro_v4_can.md section 3, device 1
    assert [f.can_id for f in frames] == [0x181, 0x185, 0x189, 0x18D, 0x105]


def test_can_frame_bytes_are_struct_can_frame():
    torque, servo_off = safe_stop.safe_stop_frames(device_id=0)[0], safe_stop.safe_stop_frames(device_id=0)[4]
    assert safe_stop.can_frame_bytes(servo_off) == bytes.fromhex("04010000" "00" "000000" "0000000000000000")
    assert safe_stop.can_frame_bytes(torque) == bytes.fromhex("80010000" "08" "000000" "0000000000000000")


def test_interface_up_reads_iff_up(tmp_path):
    (tmp_path / "can9").mkdir()
    (tmp_path / "can9" / "flags").write_text("0x40c1\n")
    assert safe_stop.interface_up("can9", tmp_path)
    (tmp_path / "can9" / "flags").write_text("0x40c0\n")
    assert not safe_stop.interface_up("can9", tmp_path)
    assert not safe_stop.interface_up("nope", tmp_path)


def _kernel_run(kernel_process, *argv: str) -> tuple[int, str]:
    """Run a program on the kernel's side of the rig (the guest in the split rig): exit status, output."""
    p = kernel_process([*map(str, argv)])
    return p.wait(WAIT_S), p.output()


@pytest.mark.split
def test_rig_vcan_setup_and_check(kernel_process):
    name = "vcan7"
    sys_net = Path("/sys/class/net") / name
    try:
        rc, out = _kernel_run(kernel_process, SETUP, "--vcan", "--interface", name, "--txqueuelen", "500",
                              "--wait-s", "1", "--lcm-route", "no")
        assert rc == 0, out
        assert f"{name} up: virtual (vcan), txqueuelen 500" in out
        rc, out = _kernel_run(kernel_process, "cat", sys_net / "flags", sys_net / "tx_queue_len")
        flags, txqueuelen = out.split()
        assert rc == 0 and int(flags, 16) & 1 and txqueuelen == "500", out
        assert _kernel_run(kernel_process, SETUP, "--interface", name, "--check", "--wait-s", "0")[0] == 0
        assert _kernel_run(kernel_process, "ip", "link", "set", "dev", name, "down")[0] == 0
        rc, out = _kernel_run(kernel_process, SETUP, "--interface", name, "--check", "--wait-s", "0")
        assert rc == 1 and f"{name} is down" in out
    finally:
        _kernel_run(kernel_process, "ip", "link", "del", "dev", name)


@pytest.mark.split
def test_rig_safe_stop_sends_zero_torque_then_servo_off(can_lines, peer_bus, kernel_process):
    bus = peer_bus(receive_own_messages=False)
    rc, out = _kernel_run(kernel_process, sys.executable, "-m", "allegro_tools.deploy.safe_stop",
                          "--interface", can_lines.kernel, "--device", "2")
    assert rc == 0, out
    frames = []
    deadline = time.monotonic() + WAIT_S
    while len(frames) < 5 and time.monotonic() < deadline:
        msg = bus.recv(timeout=1.0)
        if msg is not None:
            frames.append(from_can_message(msg))
    assert frames == safe_stop.safe_stop_frames(device_id=2)
