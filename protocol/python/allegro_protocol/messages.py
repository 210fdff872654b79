"""Typed messages of the Allegro V4 CAN protocol (protocol/allegro_v4_can.md section 5).

Each message is an immutable dataclass with ``device_id`` (0..3), a class-level ``name`` (stable
string) and a ``msg`` property (9-bit message ID). Fields are validated on construction
(ValueError naming the field). ``to_dict()`` gives the JSON form used by ``allegro-can decode``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

from . import ids
from .ids import _is_int, check_device_id, check_finger
from .scaling import DEFAULT_PWM_PER_NM, counts_to_rad, pwm_limit, pwm_to_tau

# Status byte (Information byte 6, Status message byte 0), bit meanings as in the V4 manual p.15.
STATUS_SERVO_ON = 0x01             # S: motor drivers engaged
STATUS_TEMPERATURE_FAULT = 0x02    # F1: a joint in high-temperature fault
STATUS_TEMPERATURE_THROTTLE = 0x04  # F2: a joint throttled for high temperature (R1/R2: "internal comm fault")
STATUS_COMM_TIMEOUT = 0x08         # F3: a joint in communication-timeout state
STATUS_PALM_TEMPERATURE_FAULT = 0x10  # F4: palm high-temperature fault
STATUS_FLAG_NAMES = {
    STATUS_SERVO_ON: "servo_on",
    STATUS_TEMPERATURE_FAULT: "temperature_fault",
    STATUS_TEMPERATURE_THROTTLE: "temperature_throttle",
    STATUS_COMM_TIMEOUT: "comm_timeout",
    STATUS_PALM_TEMPERATURE_FAULT: "palm_temperature_fault",
}

REQUESTABLE = ("status", "position", "imu", "temperature", "information", "serial")
_PER_FINGER = ("position", "temperature")
_REQUEST_BASE = {
    "status": ids.MSG_STATUS,
    "position": ids.MSG_POSITION,
    "imu": ids.MSG_IMU,
    "temperature": ids.MSG_TEMPERATURE,
    "information": ids.MSG_INFORMATION,
    "serial": ids.MSG_SERIAL,
}


def _check_uint(value: object, bits: int, name: str) -> int:
    if not _is_int(value) or not 0 <= value < (1 << bits):  # type: ignore[operator]
        raise ValueError(f"{name} must be a uint{bits} (0..{(1 << bits) - 1}), got {value!r}")
    return int(value)  # type: ignore[call-overload]


def _check_int(value: object, bits: int, name: str) -> int:
    lo, hi = -(1 << (bits - 1)), (1 << (bits - 1)) - 1
    if not _is_int(value) or not lo <= value <= hi:  # type: ignore[operator]
        raise ValueError(f"{name} must be an int{bits} ({lo}..{hi}), got {value!r}")
    return int(value)  # type: ignore[call-overload]


def _check_quad(values: object, bits: int, name: str) -> tuple[int, int, int, int]:
    try:
        items = tuple(values)  # type: ignore[arg-type]
    except TypeError:
        raise ValueError(f"{name} must be a sequence of 4 integers, got {values!r}") from None
    if len(items) != 4:
        raise ValueError(f"{name} must have 4 entries (joint 0..3), got {len(items)}")
    return tuple(_check_int(v, bits, f"{name}[{i}]") for i, v in enumerate(items))  # type: ignore[return-value]


def _status_flags(bits: int) -> dict[str, bool]:
    return {flag_name: bool(bits & bit) for bit, flag_name in STATUS_FLAG_NAMES.items()}


@dataclass(frozen=True, slots=True)
class Message:
    """Base: the addressed/sending hand's device ID (0..3)."""

    name: ClassVar[str] = ""
    device_id: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "device_id", check_device_id(self.device_id))

    @property
    def msg(self) -> int:  # overridden
        raise NotImplementedError

    @property
    def can_id(self) -> int:
        return ids.make_can_id(self.msg, self.device_id)

    def fields(self) -> dict[str, object]:
        """The message's own fields (JSON-ready), without id/name."""
        return {}

    def to_dict(self, pwm_per_nm: float = DEFAULT_PWM_PER_NM) -> dict[str, object]:  # noqa: ARG002
        """JSON form: id, device_id, msg (hex strings for IDs), name, then the fields."""
        return {"id": f"0x{self.can_id:03X}", "device_id": self.device_id, "msg": f"0x{self.msg:03X}", "name": self.name, **self.fields()}


@dataclass(frozen=True, slots=True)
class ServoOn(Message):
    """Host -> hand, DLC 0: engage the motor drivers."""

    name: ClassVar[str] = "servo_on"

    @property
    def msg(self) -> int:
        return ids.MSG_SERVO_ON


@dataclass(frozen=True, slots=True)
class ServoOff(Message):
    """Host -> hand, DLC 0: disengage the motor drivers."""

    name: ClassVar[str] = "servo_off"

    @property
    def msg(self) -> int:
        return ids.MSG_SERVO_OFF


@dataclass(frozen=True, slots=True)
class Torque(Message):
    """Host -> hand, DLC 8: PWM duty [counts, int16] for joints 0..3 of ``finger``, exactly as on
    the wire (the clamping to PWM_LIMITS happens in encode_torque / encode_torque_nm)."""

    name: ClassVar[str] = "torque"
    finger: int = 0
    pwm: tuple[int, int, int, int] = (0, 0, 0, 0)

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        object.__setattr__(self, "finger", check_finger(self.finger))
        object.__setattr__(self, "pwm", _check_quad(self.pwm, 16, "pwm"))

    @property
    def msg(self) -> int:
        return ids.MSG_TORQUE + self.finger

    def tau_nm(self, pwm_per_nm: float = DEFAULT_PWM_PER_NM) -> tuple[float, float, float, float]:
        """Torques [Nm-equivalent] = pwm / pwm_per_nm."""
        return tuple(pwm_to_tau(p, pwm_per_nm) for p in self.pwm)  # type: ignore[return-value]

    def within_limits(self) -> bool:
        """True if every |pwm| <= pwm_limit(finger, joint)."""
        return all(abs(p) <= pwm_limit(self.finger, j) for j, p in enumerate(self.pwm))

    def fields(self) -> dict[str, object]:
        return {"finger": self.finger, "pwm": list(self.pwm)}

    def to_dict(self, pwm_per_nm: float = DEFAULT_PWM_PER_NM) -> dict[str, object]:
        d = Message.to_dict(self)
        d["tau"] = list(self.tau_nm(pwm_per_nm))
        d["pwm_per_nm"] = float(pwm_per_nm)
        d["within_limits"] = self.within_limits()
        return d


@dataclass(frozen=True, slots=True)
class SetPeriod(Message):
    """Host -> hand: report periods [ms, uint16], 0 = do not report. ``status_ms=None`` encodes
    the drivers' DLC-6 frame (no status period); an int encodes the manual's DLC-8 frame."""

    name: ClassVar[str] = "set_period"
    position_ms: int = 0
    imu_ms: int = 0
    temperature_ms: int = 0
    status_ms: int | None = None

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        for attr in ("position_ms", "imu_ms", "temperature_ms"):
            object.__setattr__(self, attr, _check_uint(getattr(self, attr), 16, attr))
        if self.status_ms is not None:
            object.__setattr__(self, "status_ms", _check_uint(self.status_ms, 16, "status_ms"))

    @property
    def msg(self) -> int:
        return ids.MSG_SET_PERIOD

    def fields(self) -> dict[str, object]:
        return {"position_ms": self.position_ms, "imu_ms": self.imu_ms, "temperature_ms": self.temperature_ms, "status_ms": self.status_ms}


@dataclass(frozen=True, slots=True)
class Config(Message):
    """Host -> hand, DLC 6 (manual layout): WRITES NON-VOLATILE MEMORY of hand ``device_id``.
    ``store_device_id``/``store_baud`` select what is stored; ``new_device_id`` 0..3;
    ``rs485_baud`` [bit/s, uint32]."""

    name: ClassVar[str] = "config"
    store_device_id: bool = False
    store_baud: bool = False
    new_device_id: int = 0
    rs485_baud: int = 0

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        for attr in ("store_device_id", "store_baud"):
            if not isinstance(getattr(self, attr), bool):
                raise ValueError(f"{attr} must be a bool, got {getattr(self, attr)!r}")
        object.__setattr__(self, "new_device_id", check_device_id(self.new_device_id, "new_device_id"))
        object.__setattr__(self, "rs485_baud", _check_uint(self.rs485_baud, 32, "rs485_baud"))

    @property
    def msg(self) -> int:
        return ids.MSG_CONFIG

    def fields(self) -> dict[str, object]:
        return {"store_device_id": self.store_device_id, "store_baud": self.store_baud, "new_device_id": self.new_device_id, "rs485_baud": self.rs485_baud}


@dataclass(frozen=True, slots=True)
class Request(Message):
    """Host -> hand remote frame (RTR, DLC 0) asking for ``target`` (one of REQUESTABLE);
    ``finger`` for "position"/"temperature", else None. The hand answers with that message."""

    name: ClassVar[str] = "request"
    target: str = "information"
    finger: int | None = None

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        if self.target not in REQUESTABLE:
            raise ValueError(f"target must be one of {', '.join(REQUESTABLE)}, got {self.target!r}")
        if self.target in _PER_FINGER:
            object.__setattr__(self, "finger", check_finger(self.finger))
        elif self.finger is not None:
            raise ValueError(f"finger applies to position and temperature requests only, got finger={self.finger!r} for {self.target}")

    @property
    def msg(self) -> int:
        return _REQUEST_BASE[self.target] + (self.finger or 0)

    def fields(self) -> dict[str, object]:
        return {"target": self.target, "finger": self.finger}


@dataclass(frozen=True, slots=True)
class Information(Message):
    """Hand -> host, DLC 7: versions (uint16), hand_lr (0 right, otherwise left), palm
    temperature [deg C, int8], status bits (STATUS_*)."""

    name: ClassVar[str] = "information"
    hardware_version: int = 0
    firmware_version: int = 0
    hand_lr: int = 0
    palm_temperature_c: int = 0
    status_bits: int = 0

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        object.__setattr__(self, "hardware_version", _check_uint(self.hardware_version, 16, "hardware_version"))
        object.__setattr__(self, "firmware_version", _check_uint(self.firmware_version, 16, "firmware_version"))
        object.__setattr__(self, "hand_lr", _check_uint(self.hand_lr, 8, "hand_lr"))
        object.__setattr__(self, "palm_temperature_c", _check_int(self.palm_temperature_c, 8, "palm_temperature_c"))
        object.__setattr__(self, "status_bits", _check_uint(self.status_bits, 8, "status_bits"))

    @property
    def msg(self) -> int:
        return ids.MSG_INFORMATION

    @property
    def hand(self) -> str:
        return "right" if self.hand_lr == 0 else "left"

    @property
    def hardware_major(self) -> int:
        """High byte of the hardware version (4 for a V4 hand; R1 selects 1200 PWM/Nm on it)."""
        return self.hardware_version >> 8

    def fields(self) -> dict[str, object]:
        return {
            "hardware_version": self.hardware_version,
            "hardware_major": self.hardware_major,
            "firmware_version": self.firmware_version,
            "hand_lr": self.hand_lr,
            "hand": self.hand,
            "palm_temperature_c": self.palm_temperature_c,
            "status_bits": self.status_bits,
            "status": _status_flags(self.status_bits),
        }


@dataclass(frozen=True, slots=True)
class Serial(Message):
    """Hand -> host, DLC 8: serial number, up to 8 printable ASCII chars (NUL-padded on the wire)."""

    name: ClassVar[str] = "serial"
    serial: str = ""

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        s = self.serial
        if not isinstance(s, str) or len(s) > 8 or not all(0x20 <= ord(c) <= 0x7E for c in s):
            raise ValueError(f"serial must be up to 8 printable ASCII characters, got {s!r}")

    @property
    def msg(self) -> int:
        return ids.MSG_SERIAL

    def fields(self) -> dict[str, object]:
        return {"serial": self.serial}


@dataclass(frozen=True, slots=True)
class Position(Message):
    """Hand -> host, DLC 8: joint angles of ``finger`` [counts, int16]; ``q_rad()`` converts."""

    name: ClassVar[str] = "position"
    finger: int = 0
    counts: tuple[int, int, int, int] = (0, 0, 0, 0)

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        object.__setattr__(self, "finger", check_finger(self.finger))
        object.__setattr__(self, "counts", _check_quad(self.counts, 16, "counts"))

    @property
    def msg(self) -> int:
        return ids.MSG_POSITION + self.finger

    def q_rad(self) -> tuple[float, float, float, float]:
        return tuple(counts_to_rad(c) for c in self.counts)  # type: ignore[return-value]

    def fields(self) -> dict[str, object]:
        return {"finger": self.finger, "counts": list(self.counts), "q_rad": list(self.q_rad()), "q_deg": [math.degrees(q) for q in self.q_rad()]}


@dataclass(frozen=True, slots=True)
class Imu(Message):
    """Hand -> host, DLC 8: raw quaternion W, X, Y, Z [int16; scale unknown, not converted]."""

    name: ClassVar[str] = "imu"
    quat_raw: tuple[int, int, int, int] = (0, 0, 0, 0)

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        object.__setattr__(self, "quat_raw", _check_quad(self.quat_raw, 16, "quat_raw"))

    @property
    def msg(self) -> int:
        return ids.MSG_IMU

    def fields(self) -> dict[str, object]:
        return {"quat_raw": list(self.quat_raw)}  # order w, x, y, z


@dataclass(frozen=True, slots=True)
class Temperature(Message):
    """Hand -> host, DLC 4: joint temperatures of ``finger`` [deg C, int8]."""

    name: ClassVar[str] = "temperature"
    finger: int = 0
    temperature_c: tuple[int, int, int, int] = field(default=(0, 0, 0, 0))

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        object.__setattr__(self, "finger", check_finger(self.finger))
        object.__setattr__(self, "temperature_c", _check_quad(self.temperature_c, 8, "temperature_c"))

    @property
    def msg(self) -> int:
        return ids.MSG_TEMPERATURE + self.finger

    def fields(self) -> dict[str, object]:
        return {"finger": self.finger, "temperature_c": list(self.temperature_c)}


@dataclass(frozen=True, slots=True)
class Status(Message):
    """Hand -> host, DLC 1: status bits (same as Information byte 6, STATUS_*)."""

    name: ClassVar[str] = "status"
    status_bits: int = 0

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        object.__setattr__(self, "status_bits", _check_uint(self.status_bits, 8, "status_bits"))

    @property
    def msg(self) -> int:
        return ids.MSG_STATUS

    def fields(self) -> dict[str, object]:
        return {"status_bits": self.status_bits, "status": _status_flags(self.status_bits)}


ALL_MESSAGES = (ServoOn, ServoOff, Torque, SetPeriod, Config, Request, Information, Serial, Position, Imu, Temperature, Status)
