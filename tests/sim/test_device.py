"""The simulated hand's CAN state machine (allegro_tools.sim.device), exhaustively."""

from __future__ import annotations

import copy

import pytest
from allegro_protocol import codec
from allegro_protocol.frame import Frame
from allegro_protocol.messages import STATUS_COMM_TIMEOUT, STATUS_SERVO_ON, STATUS_TEMPERATURE_FAULT

from allegro_tools.sim.device import DeviceConfig, HandDevice

MS = 1_000_000
COUNTS = list(range(-8, 8))


def counts():
    return COUNTS


def rx(dev, frame, t=0):
    return dev.receive(frame, t, counts)


def decoded(frames):
    return [codec.decode(f) for f in frames]


def state(dev):
    """Everything but the counters."""
    return (dev.device_id, dev.servo_on, dict(dev.periods_ms), dict(dev._due_ns), list(dev._pwm),
            list(dev._last_torque_ns), dev.fault_status_bits, dev.stop_streaming)


def test_information_reply_says_v4_right_hand_and_servo_state():
    dev = HandDevice()
    (info,) = decoded(rx(dev, codec.encode_request_information()))
    assert info.name == "information"
    assert info.hardware_version >> 8 == 4   # R1 picks the V4 constants from this byte
    assert info.hand_lr == 0 and info.status_bits == 0
    rx(dev, codec.encode_servo_on())
    (info,) = decoded(rx(dev, codec.encode_request_information()))
    assert info.status_bits == STATUS_SERVO_ON


def test_serial_status_imu_temperature_and_position_requests():
    dev = HandDevice(DeviceConfig(serial="ABCD1234", joint_temperature_c=41))
    assert decoded(rx(dev, codec.encode_request_serial()))[0].serial == "ABCD1234"
    assert decoded(rx(dev, codec.encode_request_status()))[0].status_bits == 0
    assert decoded(rx(dev, codec.encode_request_imu()))[0].quat_raw == (16384, 0, 0, 0)
    for f in range(4):
        (t,) = decoded(rx(dev, codec.encode_request_temperature(f)))
        assert t.finger == f and t.temperature_c == (41,) * 4
        (p,) = decoded(rx(dev, codec.encode_request_position(f)))
        assert p.finger == f and list(p.counts) == COUNTS[4 * f:4 * f + 4]
    assert dev.counters.requests == 11 and dev.counters.frames_tx == 11


def test_periodic_position_reports_four_frames_per_period():
    dev = HandDevice()
    rx(dev, codec.encode_set_period(3), t=0)
    assert dev.poll(2 * MS, counts) == []
    frames = decoded(dev.poll(3 * MS, counts))
    assert [m.finger for m in frames] == [0, 1, 2, 3] and all(m.name == "position" for m in frames)
    assert [c for m in frames for c in m.counts] == COUNTS
    assert dev.poll(5 * MS, counts) == []
    assert len(dev.poll(6 * MS, counts)) == 4
    assert dev.next_due_ns() == 9 * MS


def test_a_late_poll_gives_one_report_not_a_burst():
    dev = HandDevice()
    rx(dev, codec.encode_set_period(3))
    assert len(dev.poll(30 * MS, counts)) == 4
    assert dev.next_due_ns() == 33 * MS


def test_all_report_streams_and_stopping_them():
    dev = HandDevice()
    rx(dev, codec.encode_set_period(3, imu_ms=10, temperature_ms=20, status_ms=50))
    names = []
    for t in range(0, 101):
        names += [m.name for m in decoded(dev.poll(t * MS, counts))]
    assert names.count("position") == 33 * 4
    assert names.count("imu") == 10 and names.count("temperature") == 5 * 4 and names.count("status") == 2
    rx(dev, codec.encode_set_period(0), t=101 * MS)   # DLC 6: the status period stays
    assert dev.periods_ms == {"position": 0, "imu": 0, "temperature": 0, "status": 50}
    names = [m.name for t in range(102, 300) for m in decoded(dev.poll(t * MS, counts))]
    assert set(names) == {"status"}
    assert not dev.streaming


def test_torque_frames_are_ignored_while_servo_is_off():
    dev = HandDevice()
    rx(dev, codec.encode_torque(0, [100, 200, 300, 200]))
    assert dev.applied_pwm(0) == [0] * 16
    assert dev.counters.ignored == {"torque_servo_off": 1}


def test_torque_frames_apply_per_finger_and_servo_off_clears_them():
    dev = HandDevice()
    rx(dev, codec.encode_servo_on())
    for f in range(4):
        rx(dev, codec.encode_torque(f, [10 * f + 1, 10 * f + 2, -(10 * f + 3), 10 * f + 4]))
    assert dev.applied_pwm(0) == [p for f in range(4) for p in (10 * f + 1, 10 * f + 2, -(10 * f + 3), 10 * f + 4)]
    assert dev.applied_tau_nm(0)[0] == pytest.approx(1 / 1200)
    rx(dev, codec.encode_servo_off())
    assert dev.applied_pwm(0) == [0] * 16
    rx(dev, codec.encode_servo_on())
    assert dev.applied_pwm(0) == [0] * 16   # no stale command after Servo ON


def test_keep_last_torque_is_the_default():
    dev = HandDevice()
    rx(dev, codec.encode_servo_on())
    rx(dev, codec.encode_torque(1, [50, 50, 50, 50]), t=0)
    assert dev.applied_pwm(3600 * 1000 * MS)[4:8] == [50] * 4
    assert dev.counters.torque_timeouts == 0


def test_zero_after_timeout_per_finger():
    dev = HandDevice(DeviceConfig(torque_timeout_ms=20))
    rx(dev, codec.encode_servo_on())
    rx(dev, codec.encode_torque(0, [50] * 4), t=0)
    rx(dev, codec.encode_torque(1, [60] * 4), t=15 * MS)
    assert dev.applied_pwm(19 * MS)[:8] == [50] * 4 + [60] * 4
    assert dev.applied_pwm(20 * MS)[:8] == [0] * 4 + [60] * 4
    assert dev.applied_pwm(35 * MS)[:8] == [0] * 8
    assert dev.applied_pwm(99 * MS)[:8] == [0] * 8
    assert dev.counters.torque_timeouts == 2
    rx(dev, codec.encode_torque(0, [70] * 4), t=100 * MS)
    assert dev.applied_pwm(101 * MS)[:4] == [70] * 4


@pytest.mark.parametrize("bad", [0, -5, 1.5])
def test_timeout_config_validated(bad):
    with pytest.raises(ValueError, match="torque_timeout_ms"):
        DeviceConfig(torque_timeout_ms=bad)


MALFORMED = {
    "wrong_dlc": Frame(0x180, 7, bytes(7)),                          # torque, DLC 7
    "extended_id": Frame(0x180, 8, bytes(8), is_extended=True),
    "unknown_id": Frame(0x7FC, 8, bytes(8)),
    "unsupported_msg": Frame(0x380, 8, bytes(8)),                    # Set Position
    "unexpected_rtr": Frame(0x180, 0, b"", is_remote=True),          # torque cannot be requested
    "invalid_field": Frame(0x1A0, 6, bytes([0x80, 0, 0, 0, 0, 0])),  # config flags (R1 layout)
}


@pytest.mark.parametrize("code", sorted(MALFORMED))
def test_malformed_frames_are_counted_and_change_nothing(code):
    dev = HandDevice()
    rx(dev, codec.encode_servo_on())
    rx(dev, codec.encode_set_period(3))
    rx(dev, codec.encode_torque(2, [5, 6, 7, 8]))
    before = state(dev)
    assert rx(dev, MALFORMED[code]) == []
    assert state(dev) == before
    assert dev.counters.ignored == {code: 1}


def test_other_device_and_device_to_host_frames_are_ignored():
    dev = HandDevice(DeviceConfig(device_id=1))
    before = state(dev)
    assert rx(dev, codec.encode_servo_on(device_id=0)) == []
    assert rx(dev, codec.encode_request_information(device_id=2)) == []
    assert rx(dev, codec.encode_position(0, [1, 2, 3, 4], device_id=1)) == []  # another hand's report
    assert state(dev) == before
    assert dev.counters.ignored == {"other_device": 2, "device_to_host": 1}
    assert len(rx(dev, codec.encode_request_information(device_id=1))) == 1


def test_config_changes_the_device_id():
    dev = HandDevice()
    rx(dev, codec.encode_config(new_device_id=2, rs485_baud=115200, store_device_id=True, store_baud=False))
    assert dev.device_id == 2
    (info,) = rx(dev, codec.encode_request_information(device_id=2))
    assert info.can_id & 3 == 2
    rx(dev, codec.encode_config(new_device_id=3, rs485_baud=115200, store_device_id=False, store_baud=True, device_id=2))
    assert dev.device_id == 2 and dev.counters.config_writes == 2


def test_every_standard_id_and_dlc_never_raises():
    """All 2048 IDs x DLC 0..8 (data, zero bytes and 0xFF bytes) and remote frames: the device
    answers, applies or ignores - it never raises, and every frame is accounted for."""
    dev = HandDevice()
    rx(dev, codec.encode_servo_on())
    n = 0
    for can_id in range(0x800):
        for dlc in range(9):
            for frame in (Frame(can_id, dlc, bytes(dlc)), Frame(can_id, dlc, b"\xff" * dlc),
                          Frame(can_id, dlc, b"", is_remote=True)):
                probe = copy.deepcopy(dev)
                probe.receive(frame, 0, counts)
                n += 1
                c = probe.counters
                handled = (c.torque_frames + c.requests + c.set_period + c.servo_on + c.servo_off
                           + c.config_writes + c.ignored_total)
                assert handled == dev.counters.servo_on + 1, frame
    assert n == 0x800 * 9 * 3


def test_fault_bits_and_stop_streaming():
    dev = HandDevice()
    rx(dev, codec.encode_set_period(3))
    dev.fault_status_bits = STATUS_TEMPERATURE_FAULT | STATUS_COMM_TIMEOUT
    assert decoded(rx(dev, codec.encode_request_status()))[0].status_bits == 0x0A
    dev.fault_status_bits = 0xFF    # only the fault bits F1..F4 can be injected
    assert dev.status_bits == 0x1E
    dev.stop_streaming = True
    assert dev.poll(3 * MS, counts) == [] and not dev.streaming
    assert len(rx(dev, codec.encode_request_position(0))) == 1   # requests still answered
    dev.stop_streaming = False
    assert len(dev.poll(6 * MS, counts)) == 4


def test_torque_set_complete_gates_the_lockstep_cycle():
    dev = HandDevice()
    rx(dev, codec.encode_servo_on())
    rx(dev, codec.encode_set_period(3))
    dev.poll(3 * MS, counts)
    for f in (0, 1, 2):
        rx(dev, codec.encode_torque(f, [0] * 4))
        assert not dev.torque_set_complete()
    rx(dev, codec.encode_torque(1, [0] * 4))
    assert not dev.torque_set_complete()
    rx(dev, codec.encode_torque(3, [0] * 4))
    assert dev.torque_set_complete()
    dev.poll(6 * MS, counts)
    assert not dev.torque_set_complete()
    rx(dev, codec.encode_servo_off())        # zero-torque frames of an idle host answer the cycle too
    for f in range(4):
        rx(dev, codec.encode_torque(f, [0] * 4))
    assert dev.torque_set_complete()


@pytest.mark.parametrize("kwargs, match", [({"device_id": 4}, "device_id"), ({"serial": "123456789"}, "serial"),
                                           ({"pwm_per_nm": 0.0}, "pwm_per_nm"), ({"palm_temperature_c": 300}, "palm")])
def test_device_config_validated(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DeviceConfig(**kwargs)
