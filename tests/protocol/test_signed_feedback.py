"""FeedbackVerifier: allegro-fw's signed state and status are taken only when they verify for
their channel, purpose, type and hand (the firmware's side: firmware/src/auth/setpoint_auth.h Signer,
tests/deploy/test_fw_deploy.py in the rig)."""
from __future__ import annotations

import argparse
import os

import pytest

from allegro_lcm import lcmt_allegro_state, lcmt_allegro_status
from allegro_protocol import auth
from allegro_protocol.signed_feedback import SIGNED_FEEDBACK, FeedbackVerifier, add_feedback_arguments, feedback_from_args
from allegro_protocol.signed_publish import add_key_arguments
from allegro_protocol import channels
from allegro_tools.log.sample_messages import make_state, make_status

KEY = bytes(range(64, 96))
HAND = "right-0001"


def signed(signer: auth.Signer, plain: str, payload: bytes, purpose: auth.Purpose | None = None,
           channel: str | None = None) -> bytes:
    signed_channel, own_purpose = SIGNED_FEEDBACK[plain]
    return signer.sign(payload, purpose or own_purpose, channel or signed_channel).to_lcm().encode()


def test_genuine_feedback_opens_and_everything_else_is_counted():
    fv = FeedbackVerifier({3: KEY}, HAND)
    fw = auth.Signer(3, KEY, HAND)
    state, status = make_state(1).encode(), make_status(1).encode()
    assert fv.open(channels.STATE, signed(fw, channels.STATE, state)) == state
    genuine_status = signed(fw, channels.STATUS, status)
    assert fv.open(channels.STATUS, genuine_status) == status
    assert lcmt_allegro_status.decode(status).sequence == 1
    refused = [
        status,                                                                   # plain, spoofed: no envelope
        genuine_status,                                                           # replayed
        signed(auth.Signer(3, KEY, "left-0002"), channels.STATUS, status),       # for another hand
        signed(fw, channels.STATUS, status, purpose=auth.Purpose.STATE),         # as a state
        signed(fw, channels.STATUS, status, channel=channels.STATE_SIGNED),     # for the state channel
        signed(auth.Signer(3, bytes(32), HAND), channels.STATUS, status),        # another key
        signed(fw, channels.STATUS, state),                                      # a state on the status channel
    ]
    assert all(fv.open(channels.STATUS, data) is None for data in refused)
    assert fv.rejected == {"malformed": 1, "replayed": 1, "bad_mac": 5}
    assert fv.open(channels.STATUS, signed(fw, channels.STATUS, status)) == status   # the next genuine one
    assert lcmt_allegro_state.decode(state).num_joints == 16


def test_feedback_from_args(tmp_path):
    parser = argparse.ArgumentParser()
    add_key_arguments(parser, "tests")
    add_feedback_arguments(parser)
    f = tmp_path / "fw.key"
    f.write_text(auth.format_key_line(3, KEY) + "\n")
    os.chmod(f, 0o600)
    assert feedback_from_args(parser.parse_args([])) is None
    with pytest.raises(ValueError, match="--hand-id"):
        feedback_from_args(parser.parse_args(["--feedback-key-file", str(f)]))
    assert isinstance(feedback_from_args(parser.parse_args(["--feedback-key-file", str(f), "--hand-id", HAND])),
                      FeedbackVerifier)
    f.write_text(auth.format_key_line(3, KEY) + "\n" + auth.format_key_line(4, KEY[::-1]) + "\n")
    with pytest.raises(auth.KeyFileError, match="holds 2 keys"):
        feedback_from_args(parser.parse_args(["--feedback-key-file", str(f), "--hand-id", HAND]))
    os.chmod(f, 0o644)
    with pytest.raises(auth.KeyFileError, match="readable or writable by others"):
        feedback_from_args(parser.parse_args(["--feedback-key-file", str(f), "--hand-id", HAND]))
