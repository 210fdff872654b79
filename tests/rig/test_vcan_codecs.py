"""Frames sent on vcan0 by one process are received by two others - the Python codec
(allegro_protocol) and the C++ codec (allegro_codec, through can_probe) - and both decode every
vector of protocol/vectors/ exactly as the vectors say, including the invalid frames that
SocketCAN can carry, each with its error code."""

from __future__ import annotations

import json

import can
import pytest

from .conftest import REPO, python_helper

pytestmark = pytest.mark.rig

VECTORS = REPO / "protocol" / "vectors"


def _load(name: str) -> dict:
    return json.loads((VECTORS / name).read_text())


def sendable(frame: dict) -> bool:
    """Frames a classic CAN bus can carry: DLC <= 8, data length = DLC, an 11-bit (or 29-bit)
    ID. Wider IDs cannot exist on a bus (SocketCAN would read the extra bits as its flags)."""
    data = bytes.fromhex(frame["data"])
    max_id = 0x1FFFFFFF if frame["extended"] else 0x7FF
    return (frame["dlc"] <= 8 and (frame["rtr"] or len(data) == frame["dlc"])
            and int(frame["id"], 16) <= max_id)


def cases() -> list[dict]:
    valid = []
    for v in _load("can_messages.json")["vectors"]:
        expect = {"message": v["message"], "device_id": v["device_id"], "fields": v["fields"]}
        derived = {k: x for k, x in v.get("derived", {}).items() if k in ("q_rad", "tau_nm")}
        if derived:
            expect["derived"] = derived  # compared exactly: both codecs must agree bitwise
        valid.append({"name": v["name"], "frame": v["frame"], "expect": expect})
    invalid = [{"name": v["name"], "frame": v["frame"], "expect": {"error": v["error"]}}
               for v in _load("can_invalid.json")["frames"] if sendable(v["frame"])]
    return valid + invalid


def to_message(frame: dict) -> can.Message:
    data = bytes.fromhex(frame["data"])
    return can.Message(arbitration_id=int(frame["id"], 16), is_extended_id=frame["extended"],
                       is_remote_frame=frame["rtr"], dlc=frame["dlc"],
                       data=None if frame["rtr"] else data)


def same_frame(got: dict, sent: dict) -> bool:
    keys = ("extended", "rtr", "dlc", "data")
    return int(got["id"], 16) == int(sent["id"], 16) and all(got[k] == sent[k] for k in keys)


def test_vectors_cover_every_kind_of_frame():
    names = {c["expect"].get("message") or c["expect"]["error"] for c in cases()}
    assert {"torque", "position", "request", "serial", "extended_id", "wrong_dlc", "unknown_id"} <= names
    assert len(cases()) > 200


def test_every_vector_crosses_vcan_and_both_codecs_decode_it(socketcan_bus, can_interface,
                                                               json_process, can_probe):
    todo = cases()
    n = str(len(todo))
    receivers = [json_process(python_helper("can_receiver.py", can_interface, n), "can_receiver.py"),
                 json_process([str(can_probe), can_interface, n], "can_probe")]
    for r in receivers:
        r.wait_ready()
    tx = socketcan_bus()
    for case in todo:
        tx.send(to_message(case["frame"]))
    got = {r.name: r.read_many(len(todo)) for r in receivers}
    problems = []
    for name, lines in got.items():
        for case, line in zip(todo, lines):
            frame = line.pop("frame")
            if not same_frame(frame, case["frame"]):
                problems.append(f"{name}: {case['name']}: received frame {frame} != sent {case['frame']}")
            elif line != case["expect"]:
                problems.append(f"{name}: {case['name']} ({case['frame']['cansend']}): decoded {line}, "
                                f"vector says {case['expect']}")
    assert not problems, f"{len(problems)} mismatches:\n" + "\n".join(problems[:30])
    assert [r.finish() for r in receivers] == [0, 0]


def test_a_process_sees_only_the_frames_others_send(socketcan_bus, can_interface, json_process):
    """SocketCAN loopback semantics the firmware relies on: a sender's own socket does not
    receive its frames (receive_own_messages=False), every other socket does, in order."""
    rx = json_process(python_helper("can_receiver.py", can_interface, "3"), "can_receiver.py")
    rx.wait_ready()
    tx = socketcan_bus(receive_own_messages=False)
    for i in range(3):
        tx.send(can.Message(arbitration_id=0x084, is_extended_id=False, data=bytes([i] * 8)))
    assert [line["frame"]["data"] for line in rx.read_many(3)] == [f"{i:02X}" * 8 for i in range(3)]
    assert tx.recv(0.5) is None
    assert rx.finish() == 0
