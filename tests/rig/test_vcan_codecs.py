"""Frames sent on vcan0 by one process are received by two others - the Python codec
(allegro_protocol) and the C++ codec (allegro_codec, through can_probe) - and both decode every
vector of protocol/vectors/ exactly as the vectors say, including the invalid frames that
SocketCAN can carry, each with its error code.

Marker split for the vectors: can_probe opens vcan0 through SocketCAN (in the split rig's guest),
the sender and the Python receiver are on the host's peer and monitor lines (all on vcan0
natively). Marker rig for SocketCAN's own loopback semantics, which need SocketCAN in both."""

from __future__ import annotations

import json

import can
import pytest

from .conftest import RECEIVE_TIMEOUT_S, REPO, STARTUP_TIMEOUT_S, python_helper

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


@pytest.mark.split
def test_every_vector_crosses_vcan_and_both_codecs_decode_it(can_lines, peer_bus, json_process, kernel_process,
                                                               can_probe):
    todo = cases()
    n = str(len(todo))
    py_rx = json_process(python_helper("can_receiver.py", can_lines.monitor, n), "can_receiver.py")
    cxx = kernel_process([str(can_probe), can_lines.kernel, n], "can_probe")
    cxx_rx = cxx.lines()
    py_rx.wait_ready()
    assert cxx_rx.next_json(STARTUP_TIMEOUT_S) == {"ready": True}
    tx = peer_bus()
    for case in todo:
        tx.send(to_message(case["frame"]))
    got = {"can_receiver.py": py_rx.read_many(len(todo)),
           "can_probe": [cxx_rx.next_json() for _ in todo]}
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
    assert py_rx.finish() == 0 and cxx.wait(RECEIVE_TIMEOUT_S) == 0, cxx.output()


@pytest.mark.rig
def test_a_process_sees_only_the_frames_others_send(socketcan_bus, can_interface, json_process, can_probe):
    """SocketCAN loopback semantics the firmware relies on: a sender's own socket does not
    receive its frames (receive_own_messages=False), every other socket does, in order. (The
    other socket is can_probe's: a C program starts in the emulated guest in milliseconds.)"""
    rx = json_process([str(can_probe), can_interface, "3"], "can_probe")
    rx.wait_ready()
    tx = socketcan_bus(receive_own_messages=False)
    for i in range(3):
        tx.send(can.Message(arbitration_id=0x084, is_extended_id=False, data=bytes([i] * 8)))
    assert [line["frame"]["data"] for line in rx.read_many(3)] == [f"{i:02X}" * 8 for i in range(3)]
    assert tx.recv(0.5) is None
    assert rx.finish() == 0
