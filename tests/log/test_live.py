"""`allegro-log record --live`: a WebSocket client speaking Foxglove's protocol sees the mirror
channels advertised with their schemas and receives the same messages the file gets."""
from __future__ import annotations

import json
import struct
import time

import pytest
from allegro_protocol import channels
from allegro_tools.log import cat
from allegro_tools.log.recorder import Recorder, RecorderConfig, RecorderError
from allegro_tools.log.sample_messages import make_state, make_step

websockets_client = pytest.importorskip("websockets.sync.client", reason="websockets is in the test extra")


def _recv_json(ws, op, timeout_s=30):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        m = ws.recv(timeout=timeout_s)
        if isinstance(m, str) and json.loads(m)["op"] == op:
            return json.loads(m)
    pytest.fail(f"no {op} from the live view")


def test_live_view_serves_the_mirrors(recorder_factory):
    r = recorder_factory(experiment="live", live=True, live_port=0)
    port = r.rec.live_port
    assert port and port > 0
    with websockets_client.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
        assert _recv_json(ws, "serverInfo")["name"] == "allegro-log record"
        r.lc.publish(channels.STATE, make_state(0).encode())
        r.lc.publish(channels.STEP, make_step(0).encode())
        advertised = {}
        while not {"/viz/ALLEGRO_STATE/joint_states", "/viz/CDSCMS_STEP/stiffness_ellipsoids"} <= set(advertised):
            advertised.update({c["topic"]: c for c in _recv_json(ws, "advertise")["channels"]})
        js = advertised["/viz/ALLEGRO_STATE/joint_states"]
        assert (js["encoding"], js["schemaName"], js["schemaEncoding"]) == ("json", "allegro.JointStates", "jsonschema")
        el = advertised["/viz/CDSCMS_STEP/stiffness_ellipsoids"]
        assert (el["encoding"], el["schemaName"]) == ("protobuf", "foxglove.SceneUpdate")
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": js["id"]}]}))
        got = []
        seq = 1
        t_end = time.monotonic() + 60
        while len(got) < 3 and time.monotonic() < t_end:   # publish until the subscription is live
            r.lc.publish(channels.STATE, make_state(seq).encode())
            seq += 1
            try:
                m = ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            if isinstance(m, bytes) and m[0] == 0x01:         # message data: op, subscription id, time, payload
                sub_id, t_ns = struct.unpack_from("<IQ", m, 1)
                assert sub_id == 7
                got.append((t_ns, json.loads(m[13:])))
    r.wait_written(seq + 1)
    r.stop()
    assert len(got) == 3
    in_file = {rec["data"]["sequence"]: rec for rec in cat.iter_records(r.rec.path, ["/viz/ALLEGRO_STATE/joint_states"])}
    for t_ns, msg in got:   # the same message, with the same log time, as the file's mirror
        assert in_file[msg["sequence"]]["data"] == msg and in_file[msg["sequence"]]["log_time_ns"] == t_ns


def test_a_late_subscriber_gets_the_hand_meshes(recorder_factory):
    """The meshes go out once per hand; a client subscribing afterwards is sent them again."""
    r = recorder_factory(experiment="live", live=True, live_port=0)
    r.lc.publish(channels.STATE, make_state(0).encode())
    r.wait_written(1)
    with websockets_client.connect(f"ws://127.0.0.1:{r.rec.live_port}", subprotocols=["foxglove.sdk.v1"]) as ws:
        advertised = {}
        while "/viz/ALLEGRO_STATE/hand" not in advertised:
            advertised.update({c["topic"]: c for c in _recv_json(ws, "advertise")["channels"]})
        hand = advertised["/viz/ALLEGRO_STATE/hand"]
        assert hand["schemaName"] == "foxglove.SceneUpdate"
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 3, "channelId": hand["id"]}]}))
        payload = None
        t_end = time.monotonic() + 60
        while payload is None and time.monotonic() < t_end:
            try:
                m = ws.recv(timeout=1)
            except TimeoutError:
                continue
            if isinstance(m, bytes) and m[0] == 0x01 and struct.unpack_from("<I", m, 1)[0] == 3:
                payload = m[13:]
    r.stop()
    assert payload is not None, "no hand meshes for the late subscriber"
    [in_file] = [rec for rec in cat.iter_records(r.rec.path, ["/viz/ALLEGRO_STATE/hand"])]
    assert len(in_file["data"]["entities"]) == 21 and len(payload) > 300_000


def test_live_needs_the_mirrors(tmp_path):
    with pytest.raises(RecorderError, match="--no-mirrors"):
        Recorder(RecorderConfig(out_dir=tmp_path, lcm_url="memq://", live=True, live_port=0, mirrors=False))
    assert list(tmp_path.iterdir()) == []      # nothing left behind


def test_a_taken_port_is_a_clear_error(recorder_factory, tmp_path):
    r = recorder_factory(live=True, live_port=0)
    with pytest.raises(RecorderError, match=f"cannot serve the live view on 127.0.0.1:{r.rec.live_port}"):
        Recorder(RecorderConfig(out_dir=tmp_path / "second", lcm_url="memq://", live=True, live_port=r.rec.live_port))
    assert not (tmp_path / "second").exists() or list((tmp_path / "second").iterdir()) == []
    r.stop()
