"""Decoding LCM messages that arrive from the network: any sender can put any bytes on a channel.

lcm-gen's Python decoders raise ``ValueError`` on a foreign fingerprint but ``struct.error`` on a
packet too short for its length fields; an exception in an LCM handler leaves ``handle()`` and
ends the receiving program. ``decode_untrusted`` bounds the size, checks the fingerprint and
turns every decoding failure into ``None``, so that each receiver counts the packet and goes on.
"""
from __future__ import annotations

import struct

# The largest LCM message a receiver of this project decodes [bytes]; the biggest type
# (lcmt_cdscms_step_report) encodes to a few kB.
MAX_MESSAGE_BYTES = 1 << 20

# what lcm-gen'd decode() raises on a bad packet
DECODE_ERRORS = (ValueError, struct.error, IndexError, OverflowError, MemoryError)


def decode_untrusted(cls, data, max_bytes: int = MAX_MESSAGE_BYTES):
    """The message of lcm-gen'd type ``cls`` in ``data``, or None when ``data`` is not one."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        return None
    data = bytes(data)
    if len(data) < 8 or len(data) > max_bytes or data[:8] != cls._get_packed_fingerprint():
        return None
    try:
        return cls.decode(data)
    except DECODE_ERRORS:
        return None
