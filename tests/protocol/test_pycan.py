"""python-can boundary: error and FD frames are not V4 messages."""

from __future__ import annotations

import can
import pytest

from allegro_protocol import codec, errors, pycan
from allegro_protocol.errors import DecodeError


def test_error_frame_is_malformed():
    msg = can.Message(arbitration_id=0x004, is_error_frame=True, dlc=8, data=bytes(8), is_extended_id=False)
    with pytest.raises(DecodeError) as info:
        codec.decode(msg)
    assert info.value.code == errors.MALFORMED_FRAME


def test_fd_frame_is_malformed():
    msg = can.Message(arbitration_id=0x084, is_fd=True, data=bytes(12), is_extended_id=False)
    with pytest.raises(DecodeError) as info:
        pycan.from_can_message(msg)
    assert info.value.code == errors.MALFORMED_FRAME


def test_extended_message_keeps_its_flag():
    msg = can.Message(arbitration_id=0x084, is_extended_id=True, data=bytes.fromhex("0010FF7F00800000"))
    with pytest.raises(DecodeError) as info:
        codec.decode(msg)
    assert info.value.code == errors.EXTENDED_ID


def test_remote_frame_round_trip():
    f = codec.encode_request("position", 2, device_id=1)
    msg = pycan.to_can_message(f)
    assert msg.is_remote_frame and msg.dlc == 0 and msg.arbitration_id == (0x022 << 2) | 1
    assert pycan.from_can_message(msg) == f


def test_not_a_message():
    with pytest.raises(DecodeError) as info:
        codec.decode("084#00")  # text must go through parse_cansend
    assert info.value.code == errors.MALFORMED_FRAME
