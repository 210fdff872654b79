"""Message IDs of the Allegro Hand V4 CAN protocol and the 11-bit identifier composition.

On the wire: ``can_id = (msg << 2) | device_id`` (standard 11-bit ID; 9-bit message ID, 2-bit
device ID). See protocol/allegro_v4_can.md section 2.
"""

from __future__ import annotations

import numbers

BITRATE_BPS = 1_000_000
NUM_DEVICE_IDS = 4
NUM_FINGERS = 4
JOINTS_PER_FINGER = 4
NUM_JOINTS = NUM_FINGERS * JOINTS_PER_FINGER
FINGER_NAMES = ("index", "middle", "ring", "thumb")
MAX_STANDARD_ID = 0x7FF
MAX_EXTENDED_ID = 0x1FFFFFFF
MAX_MSG_ID = 0x1FF

# host -> hand
MSG_SERVO_ON = 0x040
MSG_SERVO_OFF = 0x041
MSG_TORQUE = 0x060  # + finger (0x060..0x063)
MSG_CONFIG = 0x068
MSG_SET_PERIOD = 0x081
MSG_SET_POSITION = 0x0E0  # + finger; "not implemented yet" in the V4 firmware: never sent, rejected
# hand -> host (and requestable with a remote frame of the same ID)
MSG_STATUS = 0x010
MSG_POSITION = 0x020  # + finger (0x020..0x023)
MSG_IMU = 0x030
MSG_TEMPERATURE = 0x038  # + finger (0x038..0x03B)
MSG_INFORMATION = 0x080
MSG_SERIAL = 0x088


def _is_int(x: object) -> bool:
    # numbers.Integral admits numpy integers; bool is an int subclass but never a valid field.
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def check_device_id(device_id: object, name: str = "device_id") -> int:
    """Return ``device_id`` if it is an int in 0..3, else raise ValueError naming ``name``."""
    if not _is_int(device_id) or not 0 <= device_id < NUM_DEVICE_IDS:
        raise ValueError(f"{name} must be an integer in 0..3, got {device_id!r}")
    return int(device_id)  # type: ignore[arg-type]


def check_finger(finger: object, name: str = "finger") -> int:
    """Return ``finger`` if it is an int in 0..3 (index, middle, ring, thumb), else ValueError."""
    if not _is_int(finger) or not 0 <= finger < NUM_FINGERS:
        raise ValueError(f"{name} must be an integer in 0..3 (0 index, 1 middle, 2 ring, 3 thumb), got {finger!r}")
    return int(finger)


def make_can_id(msg: int, device_id: int = 0) -> int:
    """11-bit CAN ID of message ``msg`` (0..0x1FF) for hand ``device_id`` (0..3)."""
    if not _is_int(msg) or not 0 <= msg <= MAX_MSG_ID:
        raise ValueError(f"msg must be an integer in 0..0x1FF, got {msg!r}")
    return (msg << 2) | check_device_id(device_id)


def split_can_id(can_id: int) -> tuple[int, int]:
    """(msg, device_id) of an 11-bit CAN ID."""
    if not _is_int(can_id) or not 0 <= can_id <= MAX_STANDARD_ID:
        raise ValueError(f"can_id must be an integer in 0..0x7FF, got {can_id!r}")
    return can_id >> 2, can_id & 0x3
