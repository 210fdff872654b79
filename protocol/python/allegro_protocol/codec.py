"""Encode typed messages to frames and decode frames to typed messages (pure functions).

``encode(message)`` packs exactly the given fields. The host-side helpers ``encode_torque`` and
``encode_torque_nm`` clamp to the per-joint PWM limits; every other ``encode_*`` builds the
message (ValueError naming a bad argument) and packs it. ``decode(frame)`` checks, in this order:
extended ID, message ID, remote flag, DLC, field values, and raises DecodeError with a stable code.
Layouts: protocol/allegro_v4_can.md section 5 (all multi-byte fields little-endian).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

from . import errors, ids
from .errors import DecodeError
from .frame import Frame, format_cansend
from .ids import check_finger
from .messages import (REQUESTABLE, Config, Imu, Information, Message, Position, Request, Serial, ServoOff, ServoOn,
                       SetPeriod, Status, Temperature, Torque)
from .scaling import DEFAULT_PWM_PER_NM, clamp_pwm, rad_to_counts, tau_to_pwm

_Q4 = struct.Struct("<4h")   # 4 x int16 LE (torque, position, IMU)
_T4 = struct.Struct("<4b")   # 4 x int8 (temperature)
_P3 = struct.Struct("<3H")   # periods, drivers' DLC 6
_P4 = struct.Struct("<4H")   # periods, manual's DLC 8
_CFG = struct.Struct("<BBI")  # config: flags, device id, RS-485 baud
_INFO = struct.Struct("<HHBbB")  # information: hw, fw, L/R, palm temp, status

CONFIG_STORE_DEVICE_ID = 0x01
CONFIG_STORE_BAUD = 0x02


# ------------------------------------------------------------------------------------- encode
def encode(message: Message) -> Frame:
    """The frame of ``message``, byte for byte as specified (no clamping)."""
    can_id = message.can_id
    if isinstance(message, Request):
        return Frame(can_id, 0, b"", is_remote=True)
    if isinstance(message, (ServoOn, ServoOff)):
        data = b""
    elif isinstance(message, Torque):
        data = _Q4.pack(*message.pwm)
    elif isinstance(message, SetPeriod):
        if message.status_ms is None:
            data = _P3.pack(message.position_ms, message.imu_ms, message.temperature_ms)
        else:
            data = _P4.pack(message.position_ms, message.imu_ms, message.temperature_ms, message.status_ms)
    elif isinstance(message, Config):
        flags = (CONFIG_STORE_DEVICE_ID if message.store_device_id else 0) | (CONFIG_STORE_BAUD if message.store_baud else 0)
        data = _CFG.pack(flags, message.new_device_id, message.rs485_baud)
    elif isinstance(message, Information):
        data = _INFO.pack(message.hardware_version, message.firmware_version, message.hand_lr, message.palm_temperature_c, message.status_bits)
    elif isinstance(message, Serial):
        data = message.serial.encode("ascii").ljust(8, b"\x00")
    elif isinstance(message, Position):
        data = _Q4.pack(*message.counts)
    elif isinstance(message, Imu):
        data = _Q4.pack(*message.quat_raw)
    elif isinstance(message, Temperature):
        data = _T4.pack(*message.temperature_c)
    elif isinstance(message, Status):
        data = bytes((message.status_bits,))
    else:
        raise ValueError(f"message must be an allegro_protocol message, got {type(message).__name__}")
    return Frame(can_id, len(data), data)


def encode_servo_on(device_id: int = 0) -> Frame:
    return encode(ServoOn(device_id=device_id))


def encode_servo_off(device_id: int = 0) -> Frame:
    return encode(ServoOff(device_id=device_id))


def _four(values: Sequence[object], name: str) -> list[object]:
    try:
        items = list(values)
    except TypeError:
        raise ValueError(f"{name} must be a sequence of 4 values (joint 0..3), got {values!r}") from None
    if len(items) != 4:
        raise ValueError(f"{name} must have 4 entries (joint 0..3), got {len(items)}")
    return items


def clamp_torque_pwm(finger: int, pwm: Sequence[int]) -> tuple[int, int, int, int]:
    """``pwm`` [counts] of joints 0..3 of ``finger`` clamped to the per-joint limits."""
    f = check_finger(finger)
    items = _four(pwm, "pwm")
    out = []
    for j, p in enumerate(items):
        try:
            out.append(clamp_pwm(p, f, j))  # type: ignore[arg-type]
        except ValueError:
            raise ValueError(f"pwm[{j}] must be an integer, got {p!r}") from None
    return tuple(out)  # type: ignore[return-value]


def encode_torque(finger: int, pwm: Sequence[int], device_id: int = 0) -> Frame:
    """Set Torque of ``finger``: PWM duties [counts] clamped to +-PWM_LIMITS[finger][joint]."""
    return encode(Torque(device_id=device_id, finger=finger, pwm=clamp_torque_pwm(finger, pwm)))


def torque_nm_to_pwm(finger: int, tau_nm: Sequence[float], pwm_per_nm: float = DEFAULT_PWM_PER_NM) -> tuple[int, int, int, int]:
    """PWM duties of joints 0..3 of ``finger`` for torques ``tau_nm`` (see scaling.tau_to_pwm)."""
    f = check_finger(finger)
    items = _four(tau_nm, "tau_nm")
    out = []
    for j, t in enumerate(items):
        try:
            out.append(tau_to_pwm(t, f, j, pwm_per_nm))  # type: ignore[arg-type]
        except ValueError as exc:
            raise ValueError(str(exc).replace("tau_nm ", f"tau_nm[{j}] ", 1)) from None
    return tuple(out)  # type: ignore[return-value]


def encode_torque_nm(finger: int, tau_nm: Sequence[float], pwm_per_nm: float = DEFAULT_PWM_PER_NM, device_id: int = 0) -> Frame:
    """Set Torque of ``finger`` from torques [Nm-equivalent]: round(clamp(tau * pwm_per_nm)), ties away from zero."""
    return encode(Torque(device_id=device_id, finger=finger, pwm=torque_nm_to_pwm(finger, tau_nm, pwm_per_nm)))


def encode_set_period(position_ms: int, imu_ms: int = 0, temperature_ms: int = 0, status_ms: int | None = None, device_id: int = 0) -> Frame:
    """Set Periodic Read [ms, 0 = off]. status_ms None -> DLC 6 (drivers), int -> DLC 8 (manual)."""
    return encode(SetPeriod(device_id=device_id, position_ms=position_ms, imu_ms=imu_ms, temperature_ms=temperature_ms, status_ms=status_ms))


def encode_config(new_device_id: int, rs485_baud: int, store_device_id: bool, store_baud: bool, device_id: int = 0) -> Frame:
    """Config frame (manual layout). DANGER: the hand stores this in non-volatile memory; this
    project never sends it routinely (the firmware's accepted layout is not verified)."""
    return encode(Config(device_id=device_id, store_device_id=store_device_id, store_baud=store_baud, new_device_id=new_device_id, rs485_baud=rs485_baud))


def encode_request(target: str, finger: int | None = None, device_id: int = 0) -> Frame:
    """Remote frame (DLC 0) asking the hand for ``target`` in REQUESTABLE (finger for
    position/temperature)."""
    return encode(Request(device_id=device_id, target=target, finger=finger))


def encode_request_information(device_id: int = 0) -> Frame:
    return encode_request("information", device_id=device_id)


def encode_request_serial(device_id: int = 0) -> Frame:
    return encode_request("serial", device_id=device_id)


def encode_request_position(finger: int, device_id: int = 0) -> Frame:
    return encode_request("position", finger, device_id=device_id)


def encode_request_imu(device_id: int = 0) -> Frame:
    return encode_request("imu", device_id=device_id)


def encode_request_temperature(finger: int, device_id: int = 0) -> Frame:
    return encode_request("temperature", finger, device_id=device_id)


def encode_request_status(device_id: int = 0) -> Frame:
    return encode_request("status", device_id=device_id)


# hand -> host (used by the simulated hand)
def encode_information(hardware_version: int, firmware_version: int, hand_lr: int = 0, palm_temperature_c: int = 0, status_bits: int = 0, device_id: int = 0) -> Frame:
    return encode(Information(device_id=device_id, hardware_version=hardware_version, firmware_version=firmware_version, hand_lr=hand_lr, palm_temperature_c=palm_temperature_c, status_bits=status_bits))


def encode_serial(serial: str, device_id: int = 0) -> Frame:
    return encode(Serial(device_id=device_id, serial=serial))


def encode_position(finger: int, counts: Sequence[int], device_id: int = 0) -> Frame:
    """Position of ``finger`` from int16 counts."""
    return encode(Position(device_id=device_id, finger=finger, counts=tuple(counts)))


def encode_position_rad(finger: int, q_rad: Sequence[float], device_id: int = 0) -> Frame:
    """Position of ``finger`` from angles [rad] (nearest count, ties away from zero)."""
    items = _four(q_rad, "q_rad")
    counts = []
    for j, q in enumerate(items):
        try:
            counts.append(rad_to_counts(q))  # type: ignore[arg-type]
        except ValueError as exc:
            raise ValueError(str(exc).replace("q_rad", f"q_rad[{j}]", 1)) from None
    return encode(Position(device_id=device_id, finger=finger, counts=tuple(counts)))


def encode_imu(quat_raw: Sequence[int], device_id: int = 0) -> Frame:
    return encode(Imu(device_id=device_id, quat_raw=tuple(quat_raw)))


def encode_temperature(finger: int, temperature_c: Sequence[int], device_id: int = 0) -> Frame:
    return encode(Temperature(device_id=device_id, finger=finger, temperature_c=tuple(temperature_c)))


def encode_status(status_bits: int, device_id: int = 0) -> Frame:
    return encode(Status(device_id=device_id, status_bits=status_bits))


# ------------------------------------------------------------------------------------- decode
# msg id -> (name, finger or None, allowed DLCs of the data frame, requestable)
_TABLE: dict[int, tuple[str, int | None, tuple[int, ...], bool]] = {
    ids.MSG_SERVO_ON: ("servo_on", None, (0,), False),
    ids.MSG_SERVO_OFF: ("servo_off", None, (0,), False),
    ids.MSG_SET_PERIOD: ("set_period", None, (6, 8), False),
    ids.MSG_CONFIG: ("config", None, (6,), False),
    ids.MSG_INFORMATION: ("information", None, (7,), True),
    ids.MSG_SERIAL: ("serial", None, (8,), True),
    ids.MSG_IMU: ("imu", None, (8,), True),
    ids.MSG_STATUS: ("status", None, (1,), True),
}
for _f in range(ids.NUM_FINGERS):
    _TABLE[ids.MSG_TORQUE + _f] = ("torque", _f, (8,), False)
    _TABLE[ids.MSG_POSITION + _f] = ("position", _f, (8,), True)
    _TABLE[ids.MSG_TEMPERATURE + _f] = ("temperature", _f, (4,), True)
_SET_POSITION = range(ids.MSG_SET_POSITION, ids.MSG_SET_POSITION + ids.NUM_FINGERS)
assert all(name in REQUESTABLE for name, _, _, req in _TABLE.values() if req)


def message_name(msg: int) -> str | None:
    """Name of message ID ``msg`` (9 bit) in the V4 table, None if unknown."""
    entry = _TABLE.get(msg)
    return entry[0] if entry else None


def decode(frame: Frame) -> Message:
    """The typed message carried by ``frame``; DecodeError (``.code`` in errors.CODES) if the
    frame is not a valid V4 message. Accepts a Frame or a python-can ``can.Message``."""
    if not isinstance(frame, Frame):
        from .pycan import from_can_message  # noqa: PLC0415 - python-can is an extra (sim, log, rig), not the protocol's

        frame = from_can_message(frame)
    text = format_cansend(frame)

    def fail(code: str, reason: str) -> DecodeError:
        return DecodeError(code, reason, frame=text)

    if frame.is_extended:
        raise fail(errors.EXTENDED_ID, "the Allegro V4 uses standard 11-bit IDs only")
    msg, device_id = ids.split_can_id(frame.can_id)
    if msg in _SET_POSITION:
        raise fail(errors.UNSUPPORTED_MSG, f"msg 0x{msg:03X} is Set Position, 'not implemented yet' in the V4 firmware")
    entry = _TABLE.get(msg)
    if entry is None:
        raise fail(errors.UNKNOWN_ID, f"msg 0x{msg:03X} (device {device_id}) is not in the Allegro V4 message table")
    name, finger, dlcs, requestable = entry
    if frame.is_remote:
        if not requestable:
            raise fail(errors.UNEXPECTED_RTR, f"{name} (msg 0x{msg:03X}) is a command and cannot be requested by a remote frame")
        if frame.dlc != 0:
            raise fail(errors.WRONG_DLC, f"a {name} request is a remote frame with DLC 0, got DLC {frame.dlc}")
        return Request(device_id=device_id, target=name, finger=finger)
    if frame.dlc not in dlcs:
        allowed = " or ".join(str(d) for d in dlcs)
        raise fail(errors.WRONG_DLC, f"{name} (msg 0x{msg:03X}) needs DLC {allowed}, got {frame.dlc}")
    data = frame.data
    if name == "servo_on":
        return ServoOn(device_id=device_id)
    if name == "servo_off":
        return ServoOff(device_id=device_id)
    if name == "torque":
        return Torque(device_id=device_id, finger=finger, pwm=_Q4.unpack(data))  # type: ignore[arg-type]
    if name == "position":
        return Position(device_id=device_id, finger=finger, counts=_Q4.unpack(data))  # type: ignore[arg-type]
    if name == "temperature":
        return Temperature(device_id=device_id, finger=finger, temperature_c=_T4.unpack(data))  # type: ignore[arg-type]
    if name == "imu":
        return Imu(device_id=device_id, quat_raw=_Q4.unpack(data))
    if name == "status":
        return Status(device_id=device_id, status_bits=data[0])
    if name == "set_period":
        if len(data) == 6:
            p, i, t = _P3.unpack(data)
            return SetPeriod(device_id=device_id, position_ms=p, imu_ms=i, temperature_ms=t, status_ms=None)
        p, i, t, s = _P4.unpack(data)
        return SetPeriod(device_id=device_id, position_ms=p, imu_ms=i, temperature_ms=t, status_ms=s)
    if name == "config":
        flags, new_id, baud = _CFG.unpack(data)
        if flags & ~(CONFIG_STORE_DEVICE_ID | CONFIG_STORE_BAUD):
            raise fail(errors.INVALID_FIELD, f"config flags 0x{flags:02X} set bits other than 0 (store device ID) and 1 (store baud) - not the manual's layout")
        if new_id > 3:
            raise fail(errors.INVALID_FIELD, f"config device ID {new_id} is not in 0..3")
        return Config(device_id=device_id, store_device_id=bool(flags & 1), store_baud=bool(flags & 2), new_device_id=new_id, rs485_baud=baud)
    if name == "information":
        hw, fw, lr, palm, status = _INFO.unpack(data)
        return Information(device_id=device_id, hardware_version=hw, firmware_version=fw, hand_lr=lr, palm_temperature_c=palm, status_bits=status)
    if name == "serial":
        body = data.rstrip(b"\x00")
        if not all(0x20 <= b <= 0x7E for b in body):
            raise fail(errors.INVALID_FIELD, f"serial bytes {data.hex().upper()} are not printable ASCII (NUL padding only at the end)")
        return Serial(device_id=device_id, serial=body.decode("ascii"))
    raise AssertionError(f"unhandled message {name}")  # pragma: no cover - table and branches agree
