#!/usr/bin/env python3
"""Write protocol/allegro_v4.dbc, the V4 protocol as a DBC for cantools, SavvyCAN, PlotJuggler, ...

Built from the Python codec (allegro_protocol): message IDs from `ids`, payload layouts from the
codec's own struct formats, signal names from the fields of the typed messages (a tuple field
gives one signal per entry, `pwm_0`..`pwm_3`), scale of positions from `scaling`. Every device ID
(0..3) gets its messages (`TORQUE_INDEX_D0`, ...). A DBC has no remote frames and one length per
ID: requests are not in it, and Set Periodic Read is the 8-byte layout (the drivers' 6-byte
frame decodes with cantools' allow_truncated). tests/protocol/test_dbc.py decodes every vector
of protocol/vectors with cantools as the codec does, and checks that the file is current.

    .venv/bin/python protocol/tools/make_dbc.py          # rewrite the file
    .venv/bin/python protocol/tools/make_dbc.py --check  # exit 1 if it is stale
"""

from __future__ import annotations

import argparse
import dataclasses
import struct
from pathlib import Path

import cantools
from cantools.database.can import Database, Message, Node, Signal
from cantools.database.conversion import BaseConversion

from allegro_protocol import codec, ids, messages, scaling
from allegro_protocol.generated_file import write_or_check

DBC_PATH = Path(__file__).resolve().parents[1] / "allegro_v4.dbc"
HOST, HAND = "host", "hand"

# message name -> (message class, codec layout, sender, units per field)
LAYOUTS = {
    "servo_on": (messages.ServoOn, struct.Struct("<"), HOST, {}),
    "servo_off": (messages.ServoOff, struct.Struct("<"), HOST, {}),
    "torque": (messages.Torque, codec._Q4, HOST, {"pwm": "PWM counts"}),
    "set_period": (messages.SetPeriod, codec._P4, HOST, {k: "ms" for k in ("position_ms", "imu_ms", "temperature_ms", "status_ms")}),
    "config": (messages.Config, codec._CFG, HOST, {"rs485_baud": "bit/s"}),
    "status": (messages.Status, struct.Struct("<B"), HAND, {}),
    "position": (messages.Position, codec._Q4, HAND, {"counts": "rad"}),
    "imu": (messages.Imu, codec._Q4, HAND, {}),
    "temperature": (messages.Temperature, codec._T4, HAND, {"temperature_c": "degC"}),
    "information": (messages.Information, codec._INFO, HAND, {"palm_temperature_c": "degC"}),
    "serial": (messages.Serial, struct.Struct("<8B"), HAND, {}),
}
# the config flags byte: one bit per flag (codec.CONFIG_STORE_*)
CONFIG_FLAG_BITS = {"store_device_id": codec.CONFIG_STORE_DEVICE_ID, "store_baud": codec.CONFIG_STORE_BAUD}
MSG_IDS = {"servo_on": ids.MSG_SERVO_ON, "servo_off": ids.MSG_SERVO_OFF, "torque": ids.MSG_TORQUE,
           "set_period": ids.MSG_SET_PERIOD, "config": ids.MSG_CONFIG, "status": ids.MSG_STATUS,
           "position": ids.MSG_POSITION, "imu": ids.MSG_IMU, "temperature": ids.MSG_TEMPERATURE,
           "information": ids.MSG_INFORMATION, "serial": ids.MSG_SERIAL}
PER_FINGER = {"torque", "position", "temperature"}
_BITS = {"b": (8, True), "B": (8, False), "h": (16, True), "H": (16, False), "i": (32, True), "I": (32, False)}


def payload_fields(cls) -> list[str]:
    """The fields a frame's payload carries: the message's fields less those in the identifier."""
    return [f.name for f in dataclasses.fields(cls) if f.name not in ("device_id", "finger")]


def signal_names(name: str) -> list[str]:
    """One name per struct item of the layout, in payload order (what the DBC and tests share)."""
    cls, layout, _sender, _units = LAYOUTS[name]
    out = []
    n_items = sum(int(c[:-1] or 1) for c in _tokens(layout.format))
    for field in payload_fields(cls):
        default = getattr(cls(), field) if field != "serial" else "x" * 8
        if name == "config" and field in CONFIG_FLAG_BITS:
            continue
        if isinstance(default, (tuple, str)):
            out += [f"{field}_{i}" for i in range(len(default))]
        else:
            out.append(field)
    if name == "config":
        out.insert(0, "flags")
    assert len(out) == n_items, (name, out, layout.format)  # the message's fields fill its layout
    return out


def _tokens(fmt: str) -> list[str]:
    toks, num = [], ""
    for c in fmt.lstrip("<"):
        if c.isdigit():
            num += c
        else:
            toks.append(num + c)
            num = ""
    return toks


def signals(name: str) -> list[Signal]:
    cls, layout, sender, units = LAYOUTS[name]
    receiver = HAND if sender == HOST else HOST
    names = iter(signal_names(name))
    out, bit = [], 0
    for tok in _tokens(layout.format):
        n = int(tok[:-1] or 1)
        length, signed = _BITS[tok[-1]]
        for _ in range(n):
            sname = next(names)
            base = sname.rsplit("_", 1)[0] if sname not in payload_fields(cls) else sname
            if sname == "flags":
                for flag, mask in CONFIG_FLAG_BITS.items():
                    out.append(Signal(flag, bit + mask.bit_length() - 1, 1, receivers=[receiver]))
            else:
                scale = scaling.RAD_PER_COUNT if name == "position" else 1
                out.append(Signal(sname, bit, length, "little_endian", signed,
                                  conversion=BaseConversion.factory(scale=scale, offset=0),
                                  unit=units.get(base), receivers=[receiver]))
            bit += length
    return out


def database() -> Database:
    msgs = []
    for name, (cls, layout, sender, _units) in LAYOUTS.items():
        fingers = range(ids.NUM_FINGERS) if name in PER_FINGER else [None]
        for device_id in range(ids.NUM_DEVICE_IDS):
            for f in fingers:
                label = name.upper() + ("" if f is None else "_" + ids.FINGER_NAMES[f].upper()) + f"_D{device_id}"
                msg_id = MSG_IDS[name] + (f or 0)
                msgs.append(Message(ids.make_can_id(msg_id, device_id), label, layout.size, signals(name),
                                    senders=[sender],
                                    comment=f"Allegro Hand V4 {name} (msg 0x{msg_id:03X}), device {device_id}; "
                                            "protocol/allegro_v4_can.md section 5"))
    return Database(messages=msgs, nodes=[Node(HOST), Node(HAND)], version="allegro-v4")


def text() -> str:
    return database().as_dbc_string().replace("\r\n", "\n")  # LF like every file of the tree


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the committed file differs")
    a = ap.parse_args(argv)
    rc = write_or_check(DBC_PATH, text(), a.check, f"python {Path(__file__).name}")
    if rc == 0 and not a.check:
        cantools.database.load_file(str(DBC_PATH))  # it reads back
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
