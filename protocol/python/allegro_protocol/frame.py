"""The classic CAN frame value type and its can-utils text notation.

``Frame(can_id, dlc, data, is_remote, is_extended)`` is immutable and always a valid classic CAN
frame (DLC 0..8, data length == DLC for data frames, no data for remote frames); constructing an
invalid one raises DecodeError(code="malformed_frame"), a ValueError.

Text notation (cansend / candump): ``084#0010FF7F00800000``, ``204#R`` (remote, DLC 0),
``204#R7`` (remote, DLC 7), ``00000084#...`` (8 hex digits = extended ID); bytes may be separated
by ``.``. ``candump -L`` lines are ``(1700000000.123456) vcan0 084#0010FF7F00800000``; candump's
screen format ``vcan0  084   [8]  00 10 FF 7F 00 80 00 00`` is read too.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from . import errors
from .errors import DecodeError
from .ids import MAX_EXTENDED_ID, MAX_STANDARD_ID, _is_int


@dataclass(frozen=True, slots=True)
class Frame:
    """One classic CAN frame. ``data`` is ``bytes`` (empty for remote frames)."""

    can_id: int
    dlc: int
    data: bytes = b""
    is_remote: bool = False
    is_extended: bool = False

    def __post_init__(self) -> None:
        data = self.data
        if isinstance(data, (bytearray, memoryview, list, tuple)):
            try:
                data = bytes(data)
            except (TypeError, ValueError) as exc:
                raise DecodeError(errors.MALFORMED_FRAME, f"data is not a byte sequence: {exc}") from None
            object.__setattr__(self, "data", data)
        if not isinstance(data, bytes):
            raise DecodeError(errors.MALFORMED_FRAME, f"data must be bytes, got {type(data).__name__}")
        max_id = MAX_EXTENDED_ID if self.is_extended else MAX_STANDARD_ID
        if not _is_int(self.can_id) or not 0 <= self.can_id <= max_id:
            kind = "extended" if self.is_extended else "standard"
            raise DecodeError(errors.MALFORMED_FRAME, f"can_id {self.can_id!r} out of range for a {kind} frame (0..0x{max_id:X})")
        if not _is_int(self.dlc) or not 0 <= self.dlc <= 8:
            raise DecodeError(errors.MALFORMED_FRAME, f"dlc must be 0..8 (classic CAN), got {self.dlc!r}")
        if self.is_remote and data:
            raise DecodeError(errors.MALFORMED_FRAME, "a remote frame carries no data")
        if not self.is_remote and len(data) != self.dlc:
            raise DecodeError(errors.MALFORMED_FRAME, f"dlc {self.dlc} but {len(data)} data bytes")
        object.__setattr__(self, "can_id", int(self.can_id))
        object.__setattr__(self, "dlc", int(self.dlc))
        object.__setattr__(self, "is_remote", bool(self.is_remote))
        object.__setattr__(self, "is_extended", bool(self.is_extended))

    @classmethod
    def data_frame(cls, can_id: int, data: bytes = b"") -> "Frame":
        return cls(can_id, len(data), bytes(data))

    @classmethod
    def remote_frame(cls, can_id: int, dlc: int = 0) -> "Frame":
        return cls(can_id, dlc, b"", is_remote=True)

    def __str__(self) -> str:
        return format_cansend(self)


def format_cansend(frame: Frame) -> str:
    """cansend notation of ``frame``: ``084#0010FF7F00800000``, ``204#R``, ``204#R7``."""
    ident = f"{frame.can_id:08X}" if frame.is_extended else f"{frame.can_id:03X}"
    if frame.is_remote:
        return f"{ident}#R" + (str(frame.dlc) if frame.dlc else "")
    return f"{ident}#{frame.data.hex().upper()}"


_FRAME_RE = re.compile(r"^(?P<id>[0-9A-Fa-f]+)#(?P<rest>.*)$")
_CANDUMP_RE = re.compile(r"^\((?P<ts>[0-9.]+)\)\s+(?P<iface>\S+)\s+(?P<frame>\S+)(?:\s+(?P<flag>[RT]))?\s*$")
# candump's default screen format, optionally with a timestamp (-t a/d/z):
#   (1700000000.123456)  can0  084   [8]  00 10 FF 7F 00 80 00 00
#   can0  204   [0]  remote request
_CANDUMP_SCREEN_RE = re.compile(
    r"^(?:\((?P<ts>[0-9.]+)\)\s+)?(?P<iface>\S+)\s+(?P<id>[0-9A-Fa-f]{3}|[0-9A-Fa-f]{8})\s+\[(?P<dlc>\d)\]"
    r"\s*(?P<rest>(?:[0-9A-Fa-f]{2}\s*)*|remote request)\s*$")


def parse_cansend(text: str) -> Frame:
    """Frame from cansend notation; DecodeError(code="syntax"/"malformed_frame") if not understood."""
    s = text.strip()
    m = _FRAME_RE.match(s)
    if m is None:
        raise DecodeError(errors.SYNTAX, "expected <id>#<hex data> or <id>#R[<dlc>]", frame=repr(text))
    ident, rest = m.group("id"), m.group("rest")
    if len(ident) == 3:
        extended = False
    elif len(ident) == 8:
        extended = True
    else:
        raise DecodeError(errors.SYNTAX, "the ID must have 3 hex digits (standard) or 8 (extended)", frame=s)
    can_id = int(ident, 16)
    if rest.startswith("#"):
        raise DecodeError(errors.MALFORMED_FRAME, "CAN FD frames (##) are not classic CAN", frame=s)
    try:
        if rest[:1] in ("R", "r"):
            tail = rest[1:]
            if tail and not (len(tail) == 1 and tail.isdigit()):
                raise DecodeError(errors.SYNTAX, "a remote frame is <id>#R or <id>#R<dlc 0..8>", frame=s)
            return Frame(can_id, int(tail) if tail else 0, b"", is_remote=True, is_extended=extended)
        hexdata = rest.replace(".", "")
        if len(hexdata) % 2 or not re.fullmatch(r"[0-9A-Fa-f]*", hexdata):
            raise DecodeError(errors.SYNTAX, "data must be pairs of hex digits", frame=s)
        data = bytes.fromhex(hexdata)
        return Frame(can_id, len(data), data, is_remote=False, is_extended=extended)
    except DecodeError as exc:
        if exc.frame is None:
            raise DecodeError(exc.code, exc.reason, frame=s) from None
        raise


def parse_candump_line(line: str) -> tuple[float | None, str, Frame]:
    """(timestamp_s, interface, Frame) of one candump line: the ``candump -L`` log format
    ``(<time>) <iface> <id>#<data>``, or candump's screen format ``[(<time>)] <iface> <id> [<dlc>]
    <bytes> | remote request`` (timestamp None without -t)."""
    text = line.strip()
    m = _CANDUMP_RE.match(text)
    if m is not None:
        return float(m.group("ts")), m.group("iface"), parse_cansend(m.group("frame"))
    m = _CANDUMP_SCREEN_RE.match(text)
    if m is None:
        raise DecodeError(errors.SYNTAX, "expected a candump line: '(<time>) <iface> <id>#<data>' (candump -L) or "
                          "'<iface> <id> [<dlc>] <bytes>'", frame=repr(line.rstrip("\n")))
    ts = float(m.group("ts")) if m.group("ts") else None
    ident, dlc, rest = m.group("id"), int(m.group("dlc")), m.group("rest").strip()
    if rest == "remote request":
        cansend = f"{ident}#R" + (str(dlc) if dlc else "")
    else:
        data = rest.replace(" ", "")
        if len(data) != 2 * dlc:
            raise DecodeError(errors.MALFORMED_FRAME, f"[{dlc}] but {len(data) // 2} data bytes", frame=text)
        cansend = f"{ident}#{data}"
    return ts, m.group("iface"), parse_cansend(cansend)
