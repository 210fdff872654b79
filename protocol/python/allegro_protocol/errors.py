"""DecodeError and its stable codes (protocol/allegro_v4_can.md section 7)."""

from __future__ import annotations

# Stable codes, shared with the C++ codec's allegro::can::status_name(); never rename.
EXTENDED_ID = "extended_id"          # 29-bit frame: the V4 hand uses standard 11-bit IDs only
UNKNOWN_ID = "unknown_id"            # message ID not in the V4 table
UNSUPPORTED_MSG = "unsupported_msg"  # in the manual but not implemented by V4 (Set Position)
WRONG_DLC = "wrong_dlc"              # DLC not allowed for this message (incl. data on DLC-0 commands)
UNEXPECTED_RTR = "unexpected_rtr"    # remote frame for a message that cannot be requested
INVALID_FIELD = "invalid_field"      # a payload field outside its defined values
MALFORMED_FRAME = "malformed_frame"  # not a valid classic CAN frame (DLC > 8, data != DLC, FD, error frame)
SYNTAX = "syntax"                    # text notation (cansend / candump -L) not understood

CODES = (EXTENDED_ID, UNKNOWN_ID, UNSUPPORTED_MSG, WRONG_DLC, UNEXPECTED_RTR, INVALID_FIELD, MALFORMED_FRAME, SYNTAX)


class DecodeError(ValueError):
    """A frame (or its text) that is not a valid V4 message. ``code`` is one of CODES (stable,
    machine-readable); ``str(err)`` names the frame and the reason."""

    def __init__(self, code: str, reason: str, frame: str | None = None) -> None:
        if code not in CODES:
            raise ValueError(f"unknown DecodeError code {code!r}")
        self.code = code
        self.reason = reason
        self.frame = frame
        where = f"frame {frame}: " if frame is not None else ""
        super().__init__(f"{where}{code}: {reason}")
