"""Which CAN bus a tool opens: a SocketCAN interface by name, or another python-can interface.

    vcan0                            SocketCAN (the robot PC, the native and the guest rig)
    slcan:socket://127.0.0.1:7010    python-can's slcan interface on a TCP stream (the split rig:
                                     vcan0 of the guest carried to the host, rig/split.py)

A spec is the python-can interface name and channel joined by a colon; a plain name is a SocketCAN
interface. Only the interfaces the project has a use for are accepted, so a typo is named at once.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass

import can

# Every tool that opens a bus also accepts what the split rig hands out (ALLEGRO_RIG_CAN_HOST/_MONITOR).
INTERFACES = ("socketcan", "slcan")


@dataclass(frozen=True)
class BusSpec:
    interface: str   # python-can interface
    channel: str

    @property
    def is_socketcan(self) -> bool:
        return self.interface == "socketcan"

    def __str__(self) -> str:
        return self.channel if self.is_socketcan else f"{self.interface}:{self.channel}"


def parse(spec: str) -> BusSpec:
    """BusSpec of a spec string (see the module docstring); ValueError naming what is wrong."""
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError("empty CAN bus: give a SocketCAN interface (vcan0) or slcan:<url>")
    head, sep, rest = spec.partition(":")
    if not sep:
        return BusSpec("socketcan", spec)
    if head not in INTERFACES:
        raise ValueError(f"unknown CAN interface {head!r} in {spec!r} (known: {', '.join(INTERFACES)}; "
                         "a plain name is a SocketCAN interface)")
    if not rest:
        raise ValueError(f"{spec!r}: no channel after {head}:")
    return BusSpec(head, rest)


def open_bus(spec: str | BusSpec, **socketcan_options) -> can.BusABC:
    """The python-can bus of `spec`. `socketcan_options` go to a SocketCAN bus only (an slcan line
    has no error frames, loopback or socket buffer to configure)."""
    s = parse(spec) if isinstance(spec, str) else spec
    if s.is_socketcan:
        return can.Bus(interface="socketcan", channel=s.channel, **socketcan_options)
    # no 2 s pause after opening: that is for USB adapters that reset on open
    bus = can.Bus(interface="slcan", channel=s.channel, sleep_after_open=0)
    _no_delay(bus)
    return bus


def _no_delay(bus) -> None:
    """TCP_NODELAY on an slcan line over socket://: each frame is one short write, which Nagle's
    algorithm would hold back until the peer's (delayed) ACK - tens of ms per control cycle.
    pyserial's socket:// port keeps its socket in `_socket` and has no option for this."""
    sock = getattr(getattr(bus, "serialPortOrig", None), "_socket", None)
    if isinstance(sock, socket.socket) and sock.family in (socket.AF_INET, socket.AF_INET6):
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
