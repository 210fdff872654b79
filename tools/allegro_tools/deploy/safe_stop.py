"""``allegro-hand-safe-stop``: zero torque on every finger, then servo off (protocol section 6.3).

ExecStopPost of allegro-fw.service: runs after the firmware exits for any reason - a clean stop
(then it repeats what the firmware already did), a crash, or a kill by the systemd watchdog - so
the hand never keeps a last torque with nobody closing the loop. The frames come from the
protocol codec; one process sends all five through a raw SocketCAN socket (stdlib only: it has to
be quick on a loaded machine, python-can takes a second to import).

Exit codes: 0 frames sent, 1 could not send (interface missing or down, bus refuses), 2 usage.
"""

from __future__ import annotations

import argparse
import errno
import socket
import struct
import sys
import time
from pathlib import Path

from allegro_protocol import codec
from allegro_protocol.frame import Frame

SEND_ATTEMPTS = 20  # per frame; a full tx queue (ENOBUFS) drains within milliseconds
RETRY_S = 0.005
_CAN_FRAME = struct.Struct("=IB3x8s")  # struct can_frame of <linux/can.h>: can_id, len, pad, data


def safe_stop_frames(device_id: int) -> list[Frame]:
    """Zero duty for fingers 0..3, then servo off, in the order they must go out (pure)."""
    return [codec.encode_torque(finger, (0, 0, 0, 0), device_id=device_id) for finger in range(4)] + [
        codec.encode_servo_off(device_id=device_id)
    ]


def can_frame_bytes(frame: Frame) -> bytes:
    """``struct can_frame`` of a classic data frame (pure)."""
    return _CAN_FRAME.pack(frame.can_id, frame.dlc, bytes(frame.data).ljust(8, b"\0"))


def interface_up(interface: str, sys_net: Path = Path("/sys/class/net")) -> bool:
    """Whether ``interface`` exists and is administratively up (IFF_UP)."""
    try:
        return bool(int((sys_net / interface / "flags").read_text(), 16) & 1)
    except (OSError, ValueError):
        return False


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="allegro-hand-safe-stop", description=__doc__.split("\n")[0],
                                     epilog="Exit codes: 0 sent, 1 could not send, 2 usage.")
    parser.add_argument("--interface", default="can0", help="SocketCAN interface of the hand (default can0)")
    parser.add_argument("--device", type=int, default=0, choices=range(4), metavar="0..3",
                        help="hand device ID, as hand.device_id of the firmware config (default 0)")
    args = parser.parse_args(argv)

    if not interface_up(args.interface):
        print(f"allegro-hand-safe-stop: {args.interface} missing or down: cannot send servo off "
              "(the hand keeps its last state)", file=sys.stderr)
        return 1
    try:
        sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
        sock.bind((args.interface,))
    except OSError as exc:
        print(f"allegro-hand-safe-stop: cannot open {args.interface}: {exc.strerror}", file=sys.stderr)
        return 1
    with sock:
        for frame in safe_stop_frames(args.device):
            for attempt in range(SEND_ATTEMPTS):
                try:
                    sock.send(can_frame_bytes(frame))
                    break
                except OSError as exc:
                    if exc.errno not in (errno.ENOBUFS, errno.EAGAIN) or attempt == SEND_ATTEMPTS - 1:
                        print(f"allegro-hand-safe-stop: cannot send {frame.can_id:03X} on {args.interface}: "
                              f"{exc.strerror}", file=sys.stderr)
                        return 1
                    time.sleep(RETRY_S)
    print(f"allegro-hand-safe-stop: zero torque and servo off sent on {args.interface} (device {args.device})",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
