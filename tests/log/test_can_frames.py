"""CAN frame <-> lcmt_can_frame conversion (the recording's CAN schema)."""
from __future__ import annotations

import time

import allegro_lcm
import can
import pytest
from allegro_tools.log import can_frames
from allegro_tools.log.load import load_run


@pytest.mark.parametrize("msg", [
    can.Message(timestamp=1700000000.123456, arbitration_id=0x104, is_extended_id=False, data=b"\x01\x02\x03\x04\x05\x06\x07\x08"),
    can.Message(timestamp=1.5, arbitration_id=0x1ABCDE0F, is_extended_id=True, data=b""),
    can.Message(timestamp=2.0, arbitration_id=0x20000004, is_error_frame=True, is_extended_id=False, data=bytes(8)),
    can.Message(timestamp=3.0, arbitration_id=0x123, is_extended_id=False, is_remote_frame=True, dlc=4),
    can.Message(timestamp=4.0, arbitration_id=0x321, is_extended_id=False, is_fd=True, bitrate_switch=True,
                data=bytes(range(64))),
])
def test_round_trip(msg):
    f = can_frames.to_lcm(msg, allegro_lcm.lcmt_can_frame, rx_dropped=3)
    f2 = allegro_lcm.lcmt_can_frame.decode(f.encode())
    assert f2.timestamp_ns == round(msg.timestamp * 1e9) and f2.rx_dropped == 3
    back = can_frames.to_python_can(f2)
    assert back.arbitration_id == (msg.arbitration_id & can_frames.CAN_EFF_MASK)
    assert back.is_extended_id == msg.is_extended_id and back.is_error_frame == msg.is_error_frame
    assert back.is_remote_frame == msg.is_remote_frame and back.is_fd == msg.is_fd
    assert back.bitrate_switch == msg.bitrate_switch and back.dlc == msg.dlc
    if not msg.is_remote_frame:
        assert bytes(back.data) == bytes(msg.data)


def test_recorder_writes_frames_from_a_bus(recorder_factory):
    bus_rx = can.Bus(interface="virtual", channel="rec-test", receive_own_messages=False)
    bus_tx = can.Bus(interface="virtual", channel="rec-test")
    r = recorder_factory(can_bus=bus_rx, can_interface="vtest")
    for i in range(100):
        bus_tx.send(can.Message(arbitration_id=0x100 + i % 8, is_extended_id=False, data=bytes([i]) * 8))
    bus_tx.send(can.Message(arbitration_id=0x20000004, is_error_frame=True, is_extended_id=False, data=bytes(8)))
    t_end = time.monotonic() + 60
    while r.rec.counters.can_frames < 101 and time.monotonic() < t_end:
        time.sleep(0.01)
    s = r.stop()
    bus_tx.shutdown()
    bus_rx.shutdown()
    assert s["can_frames"] == 101 and s["can_error_frames"] == 1
    fr = load_run(r.rec.path)["can/vtest"]
    assert list(fr["can_id"][:8]) == list(range(0x100, 0x108))
    assert fr["is_error"].sum() == 1
    assert bytes(fr["data"][5]) == bytes([5]) * 8
