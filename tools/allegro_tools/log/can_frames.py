"""Raw CAN frames as recorded: python-can Message <-> lcmt_can_frame (protocol/lcm/lcmt_can_frame.lcm).

The recorder stores each frame of the interface as one lcmt_can_frame message on MCAP topic
"can/<interface>", so CAN frames use the same documented, self-describing LCM schema as
everything else in the file and `cat`/`load` decode them with the same code.
"""
from __future__ import annotations

import socket
from pathlib import Path

import can

from .. import can_bus

CanError = can.CanError

CAN_EFF_MASK = 0x1FFFFFFF
TOPIC_PREFIX = "can/"
# The kernel drops frames when a socket's receive queue is full; a larger buffer rides out the
# moments the recorder is busy flushing (8 frames / 3 ms is ~170 kB/s of can_frame structs).
CAN_RCVBUF_BYTES = 4 << 20


def to_lcm(msg, lcmt_can_frame, rx_dropped: int = -1):
    """A python-can Message as an lcmt_can_frame (timestamp_ns from msg.timestamp [s])."""
    f = lcmt_can_frame()
    f.timestamp_ns = int(round(msg.timestamp * 1e9))
    f.can_id = int(msg.arbitration_id) & CAN_EFF_MASK
    f.is_extended = bool(msg.is_extended_id)
    f.is_remote = bool(msg.is_remote_frame)
    f.is_error = bool(msg.is_error_frame)
    f.is_fd = bool(msg.is_fd)
    f.flags = (1 if msg.bitrate_switch else 0) | (2 if msg.error_state_indicator else 0)
    # a remote frame carries no data but a DLC: kept as `length` zero bytes
    data = bytes(msg.dlc) if msg.is_remote_frame else bytes(msg.data or b"")
    f.length = len(data)
    f.data = data
    f.rx_dropped = int(rx_dropped)
    return f


def to_python_can(frame):
    """An lcmt_can_frame back to a python-can Message (for replay onto an interface)."""
    return can.Message(timestamp=frame.timestamp_ns / 1e9, arbitration_id=frame.can_id,
                       is_extended_id=frame.is_extended, is_remote_frame=frame.is_remote,
                       is_error_frame=frame.is_error, is_fd=frame.is_fd,
                       bitrate_switch=bool(frame.flags & 1), error_state_indicator=bool(frame.flags & 2),
                       dlc=frame.length, data=None if frame.is_remote else bytes(frame.data))


def interface_rx_dropped(interface: str) -> int:
    """The interface's rx_dropped counter (sysfs), -1 if unknown.

    python-can gives no access to the socket's own drop count (SO_RXQ_OVFL needs a second control
    message its recvmsg does not expect), so the recorder reports the interface counter instead.
    """
    try:
        return int(Path(f"/sys/class/net/{interface}/statistics/rx_dropped").read_text())
    except (OSError, ValueError):
        return -1


def bus_name(spec: str) -> str:
    """The name frames of bus `spec` are recorded under: a SocketCAN interface's own name, else
    the python-can interface ("slcan"); give the recorder --can-name for the bus it carries."""
    s = can_bus.parse(spec)
    return s.channel if s.is_socketcan else s.interface


def open_recording_bus(spec: str):
    """A python-can bus that receives every frame of `spec` (allegro_tools.can_bus), error frames
    included. ValueError for a bad spec, OSError/CanError when it cannot be opened.

    SocketCAN: kernel receive timestamps (SO_TIMESTAMPNS) are what python-can puts in
    Message.timestamp; ignore_rx_error_frames=False makes python-can set the error mask to receive
    all error classes. Other interfaces (the split rig's slcan line) time-stamp on arrival.
    """
    s = can_bus.parse(spec)
    if not s.is_socketcan:
        return can_bus.open_bus(s)
    bus = can_bus.open_bus(s, receive_own_messages=False, local_loopback=True, fd=True,
                           ignore_rx_error_frames=False)
    try:
        bus.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, CAN_RCVBUF_BYTES)
    except OSError:
        pass  # the kernel clamps to rmem_max anyway; recording still works
    return bus
