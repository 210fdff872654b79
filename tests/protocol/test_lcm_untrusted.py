"""decode_untrusted: any bytes on any channel give a message or None, never an exception
(hypothesis over every lcm-gen'd type of protocol/lcm)."""
from __future__ import annotations

import importlib
import pkgutil
import struct

import pytest
from hypothesis import given, settings, strategies as st

allegro_lcm = pytest.importorskip("allegro_lcm", reason="LCM types not generated; run `make build`")

from allegro_protocol.lcm_untrusted import decode_untrusted  # noqa: E402

TYPES = [getattr(importlib.import_module(f"allegro_lcm.{m.name}"), m.name)
         for m in pkgutil.iter_modules(allegro_lcm.__path__) if m.name.startswith("lcmt_")]


def test_every_type_is_covered():
    assert len(TYPES) >= 11


@pytest.mark.parametrize("cls", TYPES, ids=lambda c: c.__name__)
def test_a_valid_message_decodes(cls):
    data = cls().encode()
    assert decode_untrusted(cls, data) is not None
    assert decode_untrusted(cls, data, max_bytes=len(data) - 1) is None


@pytest.mark.parametrize("cls", TYPES, ids=lambda c: c.__name__)
@settings(max_examples=150, deadline=None)
@given(tail=st.binary(max_size=400), cut=st.integers(0, 400), value=st.sampled_from(
    [-1, 0, 1, 2**31 - 1, -2**31, 0x7fff, 0xffff]), at=st.integers(0, 400))
def test_mutated_messages_never_raise(cls, tail, cut, value, at):
    good = cls().encode()
    fp = cls._get_packed_fingerprint()
    for data in (fp + tail, good[:cut], good + tail):
        decode_untrusted(cls, data)
    # an interesting int32 over any length field of the valid message
    b = bytearray(good + tail)
    if at + 4 <= len(b):
        b[at:at + 4] = struct.pack(">i", value)
        decode_untrusted(cls, bytes(b))


def test_foreign_fingerprint_and_non_bytes_are_none():
    cls = TYPES[0]
    other = next(c for c in TYPES if c._get_packed_fingerprint() != cls._get_packed_fingerprint())
    assert decode_untrusted(cls, other().encode()) is None
    assert decode_untrusted(cls, "not bytes") is None
    assert decode_untrusted(cls, b"") is None
