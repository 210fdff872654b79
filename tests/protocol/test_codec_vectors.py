"""Every vector of protocol/vectors/can_*.json through the Python codec, both directions."""

from __future__ import annotations

import math

import pytest
from allegro_protocol import codec, errors, pycan, scaling
from allegro_protocol.errors import DecodeError
from allegro_protocol.frame import Frame, format_cansend, parse_cansend
from allegro_protocol.messages import ALL_MESSAGES

from .vectors import HELPERS, INVALID, MESSAGES, frame_of, ids, load, message_of, num


@pytest.mark.parametrize("v", MESSAGES, ids=ids(MESSAGES))
def test_encode_byte_for_byte(v):
    assert codec.encode(message_of(v)) == frame_of(v["frame"])


@pytest.mark.parametrize("v", MESSAGES, ids=ids(MESSAGES))
def test_decode_field_for_field(v):
    m = codec.decode(frame_of(v["frame"]))
    assert m == message_of(v)
    assert m.name == v["message"]
    derived = v.get("derived", {})
    if "q_rad" in derived:
        assert list(m.q_rad()) == derived["q_rad"]  # bitwise: same IEEE expression as the C++ codec
    if "tau_nm" in derived:
        assert list(m.tau_nm()) == derived["tau_nm"]
        assert m.within_limits() == derived["within_limits"]


@pytest.mark.parametrize("v", MESSAGES, ids=ids(MESSAGES))
def test_cansend_text_round_trip(v):
    f = frame_of(v["frame"])
    assert format_cansend(f) == v["frame"]["cansend"]
    assert parse_cansend(v["frame"]["cansend"]) == f


@pytest.mark.parametrize("v", MESSAGES, ids=ids(MESSAGES))
def test_python_can_round_trip(v):
    f = frame_of(v["frame"])
    msg = pycan.to_can_message(f)
    assert msg.arbitration_id == f.can_id and msg.is_remote_frame == f.is_remote and not msg.is_extended_id
    assert pycan.from_can_message(msg) == f
    assert codec.decode(msg) == message_of(v)


def _invalid_frame(j):
    """The invalid frame, or the DecodeError constructing it raises (malformed frames)."""
    try:
        return frame_of(j)
    except DecodeError as exc:
        return exc


@pytest.mark.parametrize("v", INVALID["frames"], ids=ids(INVALID["frames"]))
def test_invalid_frames_give_their_code(v):
    assert v["error"] in errors.CODES
    f = _invalid_frame(v["frame"])
    if isinstance(f, DecodeError):
        assert f.code == v["error"]
        return
    with pytest.raises(DecodeError) as info:
        codec.decode(f)
    assert info.value.code == v["error"]
    assert v["frame"]["cansend"] in str(info.value)  # the message names the frame


@pytest.mark.parametrize("v", INVALID["frames"], ids=ids(INVALID["frames"]))
def test_invalid_frames_from_text(v):
    with pytest.raises(DecodeError) as info:
        codec.decode(parse_cansend(v["frame"]["cansend"]))
    assert info.value.code == v["error"]


@pytest.mark.parametrize("v", INVALID["text"], ids=[repr(v["text"]) for v in INVALID["text"]])
def test_invalid_text(v):
    with pytest.raises(DecodeError) as info:
        parse_cansend(v["text"])
    assert info.value.code == v["error"]


def test_constants_match_vectors():
    assert [list(r) for r in scaling.PWM_LIMITS] == HELPERS["pwm_limits"]
    assert scaling.RAD_PER_COUNT == HELPERS["rad_per_count"]


@pytest.mark.parametrize("v", HELPERS["torque_pwm"], ids=ids(HELPERS["torque_pwm"]))
def test_torque_pwm_clamps(v):
    f = codec.encode_torque(v["finger"], v["pwm_request"], device_id=v["device_id"])
    assert f == frame_of(v["frame"])
    assert list(codec.clamp_torque_pwm(v["finger"], v["pwm_request"])) == v["pwm"]


@pytest.mark.parametrize("v", HELPERS["torque_nm"], ids=ids(HELPERS["torque_nm"]))
def test_torque_nm(v):
    tau = [num(t) for t in v["tau_nm"]]
    f = codec.encode_torque_nm(v["finger"], tau, v["pwm_per_nm"], device_id=v["device_id"])
    assert f == frame_of(v["frame"])
    assert list(codec.torque_nm_to_pwm(v["finger"], tau, v["pwm_per_nm"])) == v["pwm"]


@pytest.mark.parametrize("v", HELPERS["torque_nm_invalid"], ids=ids(HELPERS["torque_nm_invalid"]))
def test_torque_nm_invalid(v):
    assert v["error"] == "invalid_argument"  # Python: ValueError
    with pytest.raises(ValueError):
        codec.encode_torque_nm(v["finger"], [num(t) for t in v["tau_nm"]], v["pwm_per_nm"])


def test_position_scaling():
    for v in HELPERS["counts_to_rad"]:
        assert scaling.counts_to_rad(v["count"]) == v["q_rad"]
    for v in HELPERS["rad_to_counts"]:
        assert scaling.rad_to_counts(v["q_rad"]) == v["count"]
    for v in HELPERS["rad_to_counts_invalid"]:
        with pytest.raises(ValueError):
            scaling.rad_to_counts(num(v["q_rad"]))


def test_every_message_type_and_device_is_covered():
    assert {v["message"] for v in MESSAGES} == {cls.name for cls in ALL_MESSAGES}
    for name in {v["message"] for v in MESSAGES}:
        assert {v["device_id"] for v in MESSAGES if v["message"] == name} == {0, 1, 2, 3}, name
    assert {v["error"] for v in INVALID["frames"]} == set(errors.CODES) - {errors.SYNTAX}
    assert not math.isnan(HELPERS["rad_per_count"])


def test_decode_sweep_every_message_id():
    """Every 9-bit message ID x data DLC 0..8 (3 payload patterns) x remote DLC 0..8 gives the
    outcome the spec's rules give (can_decode_sweep.json), and decoded frames re-encode exactly."""

    doc = load("can_decode_sweep.json")
    patterns = {k: bytes.fromhex(v) for k, v in doc["patterns"].items()}
    checked = 0
    for msg in range(0x200):
        row = doc["outcomes"].get(f"0x{msg:03X}", " ".join(["unknown_id"] * len(doc["cases"]))).split()
        assert len(row) == len(doc["cases"])
        can_id = (msg << 2) | (msg & 3)
        for case, want in zip(doc["cases"], row):
            if case["rtr"]:
                f = Frame(can_id, case["dlc"], b"", is_remote=True)
            else:
                f = Frame(can_id, case["dlc"], patterns[case["pattern"]][: case["dlc"]])
            try:
                got = codec.decode(f)
            except DecodeError as exc:
                assert exc.code == want, (format_cansend(f), want)
            else:
                assert got.name == want, (format_cansend(f), want)
                assert got.device_id == msg & 3
                assert codec.encode(got) == f
            checked += 1
    assert checked == 0x200 * len(doc["cases"])
