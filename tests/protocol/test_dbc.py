"""protocol/allegro_v4.dbc read by cantools decodes every vector of protocol/vectors as the
project's codec does, encodes the same bytes, and is what protocol/tools/make_dbc.py writes."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import pytest
from allegro_protocol import codec

from .vectors import INVALID, MESSAGES, ROOT, frame_of, ids

cantools = pytest.importorskip("cantools", reason="cantools is in the test extra: make setup")

DBC = None


def db():
    global DBC
    if DBC is None:
        DBC = cantools.database.load_file(str(ROOT / "protocol" / "allegro_v4.dbc"))
    return DBC


def expected_signals(m) -> dict:
    """The codec's decoded message as DBC signals: a field per signal, a tuple or string field
    one signal per entry or byte (`pwm_0`..), booleans as 0/1; device and finger are in the ID."""
    out = {}
    for name, value in ((f.name, getattr(m, f.name)) for f in dataclasses.fields(m)):
        if name in ("device_id", "finger") or value is None:
            continue
        if isinstance(value, str):
            value = tuple(value.encode("ascii").ljust(8, b"\x00"))
        if isinstance(value, tuple):
            out.update({f"{name}_{i}": int(x) for i, x in enumerate(value)})
        else:
            out[name] = int(value)
    return out


DATA = [v for v in MESSAGES if not v["frame"]["rtr"]]


@pytest.mark.parametrize("v", DATA, ids=ids(DATA))
def test_cantools_decodes_each_vector_as_the_codec(v):
    f = frame_of(v["frame"])
    m = codec.decode(f)
    dbc_msg = db().get_message_by_frame_id(f.can_id)
    finger = getattr(m, "finger", None)
    assert dbc_msg.name.startswith(m.name.upper())
    assert dbc_msg.name.endswith(f"_D{m.device_id}")
    if finger is not None:
        assert ("INDEX", "MIDDLE", "RING", "THUMB")[finger] in dbc_msg.name
    raw = dbc_msg.decode(f.data, scaling=False, decode_choices=False, allow_truncated=True)
    assert raw == expected_signals(m)
    if m.name == "position":
        phys = dbc_msg.decode(f.data)
        assert [phys[f"counts_{j}"] for j in range(4)] == pytest.approx(list(m.q_rad()), rel=1e-12, abs=0)
    if f.dlc == dbc_msg.length:  # the drivers' 6-byte Set Periodic Read is a truncated 8-byte one
        assert dbc_msg.encode(raw, scaling=False) == f.data


def test_requests_target_messages_of_the_dbc():
    for v in MESSAGES:
        if v["frame"]["rtr"]:
            assert db().get_message_by_frame_id(int(v["frame"]["id"], 16)).name.startswith(v["fields"]["target"].upper())


def test_unknown_and_extended_ids_are_not_in_the_dbc():
    for v in INVALID["frames"]:
        if v["error"] in ("unknown_id", "unsupported_msg", "extended_id"):
            fid = int(v["frame"]["id"], 16)
            with pytest.raises(KeyError):
                (db().get_message_by_frame_id(fid) if not v["frame"]["extended"]
                 else db().get_message_by_frame_id(fid | 0x80000000))


def test_every_message_and_device_is_there():
    assert len(db().messages) == 4 * (8 + 3 * 4)   # 8 messages + 3 per-finger ones x 4 fingers, 4 devices


def test_dbc_is_current():
    script = ROOT / "protocol" / "tools" / "make_dbc.py"
    r = subprocess.run([sys.executable, str(script), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
