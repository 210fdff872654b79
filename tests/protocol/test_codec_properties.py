"""Property tests of the Python codec (hypothesis): round trips and invariants beyond the vectors."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from allegro_protocol import codec, errors, ids, messages, scaling
from allegro_protocol.errors import DecodeError
from allegro_protocol.frame import Frame, format_cansend, parse_cansend

i16 = st.integers(-32768, 32767)
i8 = st.integers(-128, 127)
u8 = st.integers(0, 255)
u16 = st.integers(0, 65535)
dev = st.integers(0, 3)
finger = st.integers(0, 3)
quad16 = st.tuples(i16, i16, i16, i16)
printable = st.text(st.characters(min_codepoint=0x20, max_codepoint=0x7E), max_size=8)

any_message = st.one_of(
    st.builds(messages.ServoOn, device_id=dev),
    st.builds(messages.ServoOff, device_id=dev),
    st.builds(messages.Torque, device_id=dev, finger=finger, pwm=quad16),
    st.builds(messages.SetPeriod, device_id=dev, position_ms=u16, imu_ms=u16, temperature_ms=u16,
              status_ms=st.none() | u16),
    st.builds(messages.Config, device_id=dev, store_device_id=st.booleans(), store_baud=st.booleans(),
              new_device_id=dev, rs485_baud=st.integers(0, 2**32 - 1)),
    st.builds(messages.Request, device_id=dev, target=st.sampled_from(["status", "imu", "information", "serial"])),
    st.builds(messages.Request, device_id=dev, target=st.sampled_from(["position", "temperature"]), finger=finger),
    st.builds(messages.Information, device_id=dev, hardware_version=u16, firmware_version=u16, hand_lr=u8,
              palm_temperature_c=i8, status_bits=u8),
    st.builds(messages.Serial, device_id=dev, serial=printable),
    st.builds(messages.Position, device_id=dev, finger=finger, counts=quad16),
    st.builds(messages.Imu, device_id=dev, quat_raw=quad16),
    st.builds(messages.Temperature, device_id=dev, finger=finger, temperature_c=st.tuples(i8, i8, i8, i8)),
    st.builds(messages.Status, device_id=dev, status_bits=u8),
)


@given(any_message)
def test_encode_decode_round_trip(message):
    frame = codec.encode(message)
    assert codec.decode(frame) == message
    assert not frame.is_extended and frame.can_id <= 0x7FF
    assert ids.split_can_id(frame.can_id) == (message.msg, message.device_id)
    assert parse_cansend(format_cansend(frame)) == frame


@st.composite
def any_frame(draw):
    remote = draw(st.booleans())
    dlc = draw(st.integers(0, 8))
    extended = draw(st.booleans())
    can_id = draw(st.integers(0, 0x1FFFFFFF if extended else 0x7FF))
    data = b"" if remote else draw(st.binary(min_size=dlc, max_size=dlc))
    return Frame(can_id, dlc, data, is_remote=remote, is_extended=extended)


@settings(max_examples=500)
@given(any_frame())
def test_decode_any_frame_is_total(frame):
    """Every frame either decodes to a message that re-encodes to the same frame, or gives a
    DecodeError with a stable code that names the frame."""
    try:
        message = codec.decode(frame)
    except DecodeError as exc:
        assert exc.code in errors.CODES and exc.code != errors.SYNTAX
        assert format_cansend(frame) in str(exc)
        return
    assert codec.encode(message) == frame


@given(finger, st.tuples(*[st.floats(allow_nan=False, allow_infinity=False, width=64)] * 4),
       st.floats(1.0, 5000.0))
def test_tau_to_pwm_is_nearest_within_limit(f, tau, k):
    pwm = codec.torque_nm_to_pwm(f, tau, k)
    for j, (p, t) in enumerate(zip(pwm, tau)):
        assert abs(p) <= scaling.pwm_limit(f, j)
        limit = scaling.pwm_limit(f, j)
        assert abs(p - max(-limit, min(limit, t * k))) <= 0.5  # nearest count of the clamped value
        assert p == 0 or math.copysign(1, p) == math.copysign(1, t)


@given(finger, st.tuples(*[st.integers(-(2**40), 2**40)] * 4))
def test_torque_pwm_clamp(f, pwm):
    sent = codec.decode(codec.encode_torque(f, pwm)).pwm
    for j, (p, s) in enumerate(zip(pwm, sent)):
        limit = scaling.pwm_limit(f, j)
        assert s == max(-limit, min(limit, p))


@given(i16)
def test_counts_rad_round_trip(count):
    q = scaling.counts_to_rad(count)
    assert scaling.rad_to_counts(q) == count
    assert (q < 0) == (count < 0)


@given(st.floats(-32767 * scaling.RAD_PER_COUNT, 32767 * scaling.RAD_PER_COUNT))
def test_rad_to_counts_is_nearest(q):
    c = scaling.rad_to_counts(q)
    assert abs(scaling.counts_to_rad(c) - q) <= 0.5 * scaling.RAD_PER_COUNT * (1 + 1e-9)


@given(st.integers(0, 0x1FF), dev)
def test_can_id_composition(msg, d):
    assert ids.split_can_id(ids.make_can_id(msg, d)) == (msg, d)
    assert ids.make_can_id(msg, d) == (msg << 2) | d
