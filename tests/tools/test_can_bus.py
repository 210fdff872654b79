"""Bus specs: SocketCAN by name, python-can's slcan by `slcan:<url>`; bad specs named."""

from __future__ import annotations

import socket
import threading

import can
import pytest

from allegro_tools import can_bus


def test_plain_names_are_socketcan_and_slcan_specs_keep_their_url():
    assert can_bus.parse("vcan0") == can_bus.BusSpec("socketcan", "vcan0")
    s = can_bus.parse("slcan:socket://127.0.0.1:7010")
    assert (s.interface, s.channel, str(s)) == ("slcan", "socket://127.0.0.1:7010", "slcan:socket://127.0.0.1:7010")
    assert str(can_bus.parse("can0")) == "can0" and can_bus.parse("can0").is_socketcan


@pytest.mark.parametrize("bad, text", [("", "empty"), ("   ", "empty"), ("slcan:", "no channel"),
                                       ("pcan:PCAN_USBBUS1", "unknown CAN interface 'pcan'")])
def test_bad_specs_are_named(bad, text):
    with pytest.raises(ValueError, match=text):
        can_bus.parse(bad)


def test_an_slcan_spec_opens_python_cans_slcan_and_speaks_slcan_text():
    """The split rig's line: frames go out as slcan text and slcan text comes back as frames."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]
    got: list[bytes] = []

    def peer():
        conn, _ = server.accept()
        conn.settimeout(10)
        buf = b""
        while b"t1238DEADBEEF01020304\r" not in buf:
            buf += conn.recv(1024)
        got.append(buf)
        conn.sendall(b"t4562ABCD\r")
        conn.recv(1024)
        conn.close()
    t = threading.Thread(target=peer, daemon=True)
    t.start()
    bus = can_bus.open_bus(f"slcan:socket://127.0.0.1:{port}")
    try:
        bus.send(can.Message(arbitration_id=0x123, data=bytes.fromhex("DEADBEEF01020304"), is_extended_id=False))
        msg = bus.recv(10)
    finally:
        bus.shutdown()
        t.join(10)
        server.close()
    assert got and b"t1238DEADBEEF01020304\r" in got[0]
    assert (msg.arbitration_id, bytes(msg.data), msg.is_extended_id) == (0x456, b"\xab\xcd", False)
