"""SignedPublisher: protected channels go out signed on their signed channel, the rest plain."""
from __future__ import annotations

import os

import lcm
import pytest

from allegro_lcm import lcmt_signed_setpoint
from allegro_tools.deploy import auth
from allegro_tools.deploy.signed_publish import SIGNED_CHANNELS, SignedPublisher, signer_from_key_file

SECRET = bytes(range(32))


def _capture(lc, channels):
    got = []
    for ch in channels:
        lc.subscribe(ch, lambda c, d: got.append((c, d)))
    return got


def test_protected_channels_are_signed_and_verify():
    lc = lcm.LCM("memq://")
    got = _capture(lc, ["ALLEGRO_SETPOINT", "ALLEGRO_SETPOINT_SIGNED", "ALLEGRO_CONTROL_SIGNED", "ALLEGRO_STEP"])
    pub = SignedPublisher(lc, auth.Signer(3, SECRET))
    pub.publish("ALLEGRO_SETPOINT", b"setpoint-bytes")
    pub.publish("ALLEGRO_CONTROL", b"control-bytes")
    pub.publish("ALLEGRO_STEP", b"report")          # not protected: unchanged
    while lc.handle_timeout(10):
        pass
    assert [c for c, _ in got] == ["ALLEGRO_SETPOINT_SIGNED", "ALLEGRO_CONTROL_SIGNED", "ALLEGRO_STEP"]
    verifier = auth.Verifier({3: SECRET})
    for (_, data), payload in zip(got[:2], (b"setpoint-bytes", b"control-bytes")):
        msg = auth.SignedMessage.from_lcm(lcmt_signed_setpoint.decode(data))
        assert msg.payload == payload
        assert verifier.verify(msg, msg.utime_us) is auth.Verdict.ACCEPTED
    assert got[2][1] == b"report"


def test_without_a_signer_everything_is_plain():
    lc = lcm.LCM("memq://")
    got = _capture(lc, list(SIGNED_CHANNELS) + list(SIGNED_CHANNELS.values()))
    pub = SignedPublisher(lc, None)
    pub.publish("ALLEGRO_SETPOINT", b"x")
    while lc.handle_timeout(10):
        pass
    assert got == [("ALLEGRO_SETPOINT", b"x")] and not pub.signing


def test_signer_from_key_file(tmp_path):
    f = tmp_path / "keys"
    f.write_text(f"{auth.format_key_line(9, SECRET)}\n{auth.format_key_line(4, SECRET[::-1])}\n")
    os.chmod(f, 0o600)
    # one key per sender: a file with every sender's keys (the firmware's) is not a signer's
    with pytest.raises(auth.KeyFileError, match="holds 2 keys"):
        signer_from_key_file(f)
    f.write_text(f"{auth.format_key_line(9, SECRET)}\n")
    assert signer_from_key_file(f).key_id == 9
    assert signer_from_key_file(f, 9).key_id == 9
    with pytest.raises(auth.KeyFileError, match="no key with id 5"):
        signer_from_key_file(f, 5)
    os.chmod(f, 0o644)
    with pytest.raises(auth.KeyFileError, match="readable or writable by others"):
        signer_from_key_file(f)
