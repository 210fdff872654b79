"""SignedPublisher: protected channels go out signed on their signed channel, the rest plain."""
from __future__ import annotations

import argparse
import os

import lcm
import pytest

from allegro_lcm import lcmt_signed_setpoint
from allegro_protocol import auth
from allegro_protocol import channels
from allegro_protocol.signed_publish import (
    SIGNED_CHANNELS,
    SignedPublisher,
    add_command_key_argument,
    add_key_arguments,
    command_signer_from_args,
    signer_from_args,
    signer_from_key_file,
)

SECRET = bytes(range(32))
HAND = "right-0001"
SETPOINT = bytes.fromhex("1111111111111111") + b"setpoint-bytes"   # an 8-byte fingerprint, then the fields
CONTROL = bytes.fromhex("2222222222222222") + b"control-bytes"


def _capture(lc, names):
    got = []
    for ch in names:
        lc.subscribe(ch, lambda c, d: got.append((c, d)))
    return got


def test_protected_channels_are_signed_and_verify():
    lc = lcm.LCM("memq://")
    got = _capture(lc, [channels.SETPOINT, channels.SETPOINT_SIGNED, channels.CONTROL_SIGNED, "ALLEGRO_STEP"])
    pub = SignedPublisher(lc, auth.Signer(3, SECRET, HAND))
    pub.publish(channels.SETPOINT, SETPOINT)
    pub.publish(channels.CONTROL, CONTROL)
    pub.publish("ALLEGRO_STEP", b"report")          # not protected: unchanged
    while lc.handle_timeout(10):
        pass
    assert [c for c, _ in got] == [channels.SETPOINT_SIGNED, channels.CONTROL_SIGNED, "ALLEGRO_STEP"]
    # each signed for its own channel's purpose, channel, payload type and the signer's hand
    bindings = (auth.Binding(auth.Purpose.SETPOINT, channels.SETPOINT_SIGNED, HAND, 0x1111111111111111),
                auth.Binding(auth.Purpose.COMMAND, channels.CONTROL_SIGNED, HAND, 0x2222222222222222))
    for (_, data), payload, own, other in zip(got[:2], (SETPOINT, CONTROL), bindings, bindings[::-1]):
        msg = auth.SignedMessage.from_lcm(lcmt_signed_setpoint.decode(data))
        assert msg.payload == payload
        assert auth.Verifier({3: SECRET}, other).verify(msg, msg.utime_us) is auth.Verdict.BAD_MAC
        assert auth.Verifier({3: SECRET}, own).verify(msg, msg.utime_us) is auth.Verdict.ACCEPTED
    assert got[2][1] == b"report"


def test_without_a_signer_everything_is_plain():
    lc = lcm.LCM("memq://")
    got = _capture(lc, list(SIGNED_CHANNELS) + [signed for signed, _ in SIGNED_CHANNELS.values()])
    pub = SignedPublisher(lc, None)
    pub.publish(channels.SETPOINT, b"x")
    while lc.handle_timeout(10):
        pass
    assert got == [(channels.SETPOINT, b"x")] and not pub.signing


def test_signer_from_key_file(tmp_path):
    f = tmp_path / "keys"
    f.write_text(f"{auth.format_key_line(9, SECRET)}\n{auth.format_key_line(4, SECRET[::-1])}\n")
    os.chmod(f, 0o600)
    # one key per sender: a file with every sender's keys (the firmware's) is not a signer's
    with pytest.raises(auth.KeyFileError, match="holds 2 keys"):
        signer_from_key_file(f, HAND)
    f.write_text(f"{auth.format_key_line(9, SECRET)}\n")
    assert signer_from_key_file(f, HAND).key_id == 9
    assert signer_from_key_file(f, HAND, 9).hand_id == HAND
    with pytest.raises(auth.KeyFileError, match="no key with id 5"):
        signer_from_key_file(f, HAND, 5)
    with pytest.raises(ValueError, match="hand id"):
        signer_from_key_file(f, "two words")
    os.chmod(f, 0o644)
    with pytest.raises(auth.KeyFileError, match="readable or writable by others"):
        signer_from_key_file(f, HAND)


def test_signer_from_args_needs_a_hand_id(tmp_path):
    f = tmp_path / "keys"
    f.write_text(f"{auth.format_key_line(9, SECRET)}\n")
    os.chmod(f, 0o600)
    parser = argparse.ArgumentParser()
    add_key_arguments(parser, "tests")
    assert signer_from_args(parser.parse_args([])) is None
    with pytest.raises(ValueError, match="--hand-id"):
        signer_from_args(parser.parse_args(["--key-file", str(f)]))
    assert signer_from_args(parser.parse_args(["--key-file", str(f), "--hand-id", HAND])).hand_id == HAND


def test_a_command_signer_signs_the_commands_and_the_setpoint_signer_the_setpoints(tmp_path):
    """Network mode: the firmware takes commands only from operators' keys (auth.command_key_ids),
    so a planner that also arms the hand signs each kind with its own key."""
    lc = lcm.LCM("memq://")
    got = _capture(lc, [channels.SETPOINT_SIGNED, channels.CONTROL_SIGNED])
    operator = SECRET[::-1]
    pub = SignedPublisher(lc, auth.Signer(1, SECRET, HAND), command_signer=auth.Signer(2, operator, HAND))
    pub.publish(channels.SETPOINT, SETPOINT)
    pub.publish(channels.CONTROL, CONTROL)
    while lc.handle_timeout(10):
        pass
    setpoint, command = (auth.SignedMessage.from_lcm(lcmt_signed_setpoint.decode(d)) for _, d in got)
    assert (setpoint.key_id, command.key_id) == (1, 2)
    cmd_binding = auth.Binding(auth.Purpose.COMMAND, channels.CONTROL_SIGNED, HAND, 0x2222222222222222)
    assert auth.Verifier({2: operator}, cmd_binding).verify(command, command.utime_us) is auth.Verdict.ACCEPTED
    assert auth.Verifier({1: SECRET}, cmd_binding).verify(command, command.utime_us) is not auth.Verdict.ACCEPTED
    with pytest.raises(ValueError, match="needs a setpoint signer"):
        SignedPublisher(lc, None, command_signer=auth.Signer(2, operator, HAND))


def test_command_key_file_argument(tmp_path):
    f = tmp_path / "operator.key"
    f.write_text(auth.format_key_line(2, SECRET) + "\n")
    f.chmod(0o600)
    parser = argparse.ArgumentParser()
    add_key_arguments(parser, "tests")
    add_command_key_argument(parser)
    assert command_signer_from_args(parser.parse_args([])) is None
    with pytest.raises(ValueError, match="needs --hand-id"):
        command_signer_from_args(parser.parse_args(["--command-key-file", str(f)]))
    s = command_signer_from_args(parser.parse_args(["--command-key-file", str(f), "--hand-id", HAND]))
    assert (s.key_id, s.hand_id) == (2, HAND)
