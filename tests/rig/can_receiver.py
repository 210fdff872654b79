"""Python half of test_vcan_codecs: receive COUNT frames on a bus and print each, decoded by
allegro_protocol, as one JSON line in the schema of firmware/test/rig/can_probe.cc (fields named
as in protocol/vectors, derived q_rad / tau_nm for positions and torques).

    python can_receiver.py BUS COUNT [TIMEOUT_S]

BUS is a SocketCAN interface (vcan0) or another bus spec of allegro_tools.can_bus (the split
rig's monitor line).
"""

from __future__ import annotations

import dataclasses
import json
import socket
import sys

import can

from allegro_protocol import codec, pycan
from allegro_tools import can_bus
from allegro_protocol.errors import DecodeError
from allegro_protocol.frame import format_cansend


def frame_json(msg: can.Message) -> dict:
    data = b"" if msg.is_remote_frame else bytes(msg.data)
    f = {"id": f"0x{msg.arbitration_id:03X}", "extended": msg.is_extended_id,
         "rtr": msg.is_remote_frame, "dlc": msg.dlc, "data": data.hex().upper()}
    try:
        f["cansend"] = format_cansend(pycan.from_can_message(msg))
    except DecodeError:
        f["cansend"] = None
    return f


def describe(msg: can.Message) -> dict:
    out: dict = {"frame": frame_json(msg)}
    try:
        m = codec.decode(msg)
    except DecodeError as exc:
        out["error"] = exc.code
    else:
        fields = {f.name: getattr(m, f.name) for f in dataclasses.fields(m) if f.name != "device_id"}
        out.update(device_id=m.device_id, message=m.name, fields=fields)
        if m.name == "position":
            out["derived"] = {"q_rad": list(m.q_rad())}
        elif m.name == "torque":
            out["derived"] = {"tau_nm": list(m.tau_nm())}
    return out


def main(argv: list[str]) -> int:
    spec, count = can_bus.parse(argv[0]), int(argv[1])
    timeout_s = float(argv[2]) if len(argv) > 2 else 120.0
    with can_bus.open_bus(spec) as bus:
        if spec.is_socketcan:
            bus.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        print(json.dumps({"ready": True}), flush=True)
        for n in range(count):
            msg = bus.recv(timeout_s)
            if msg is None:
                print(f"can_receiver: no frame for {timeout_s} s after {n} of {count}", file=sys.stderr)
                return 1
            print(json.dumps(describe(msg)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
