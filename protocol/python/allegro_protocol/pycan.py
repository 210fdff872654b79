"""Conversion between Frame and python-can's ``can.Message`` (the thin I/O boundary)."""

from __future__ import annotations

import can

from . import errors
from .errors import DecodeError
from .frame import Frame


def to_can_message(frame: Frame) -> can.Message:
    """python-can message of ``frame`` (classic CAN; timestamp 0)."""
    return can.Message(
        arbitration_id=frame.can_id,
        is_extended_id=frame.is_extended,
        is_remote_frame=frame.is_remote,
        dlc=frame.dlc,
        data=frame.data,
        is_fd=False,
    )


def from_can_message(message: can.Message) -> Frame:
    """Frame of a python-can message; DecodeError(malformed_frame) for error/FD frames or
    inconsistent DLC/data."""
    if not isinstance(message, can.Message):
        raise DecodeError(errors.MALFORMED_FRAME, f"expected a Frame or can.Message, got {type(message).__name__}")
    where = f"{message.arbitration_id:03X}"
    if message.is_error_frame:
        raise DecodeError(errors.MALFORMED_FRAME, "CAN error frame", frame=where)
    if message.is_fd:
        raise DecodeError(errors.MALFORMED_FRAME, "CAN FD frame (the hand uses classic CAN)", frame=where)
    data = b"" if message.is_remote_frame else bytes(message.data or b"")
    try:
        return Frame(message.arbitration_id, message.dlc, data, is_remote=message.is_remote_frame, is_extended=message.is_extended_id)
    except DecodeError as exc:
        raise DecodeError(exc.code, exc.reason, frame=where) from None
