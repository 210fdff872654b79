"""Recorder round trip in one process (memq://): record -> info / cat / load -> the same messages."""
from __future__ import annotations

import json
import os
import struct

import allegro_lcm
import jsonschema
import lcm
import numpy as np
import pytest
from allegro_lcm import lcmt_allegro_state, lcmt_allegro_status
from allegro_lcm import lcmt_allegro_status as S
from allegro_protocol import channels
from allegro_tools.log import cat, info, load
from allegro_tools.log.recorder import Recorder, RecorderConfig, RecorderError, _due, effective_lcm_url, publish_time_ns
from allegro_tools.log.sample_messages import make_setpoint, make_state, make_status, make_step, make_truth
from hypothesis import given, settings
from mcap.reader import make_reader


def _record_sample(recorder_factory, **cfg):
    r = recorder_factory(experiment="apple 1/b", **cfg)
    sent = []
    for i in range(600):
        seq = i if i < 300 else i + 5           # one gap of 5 messages
        data = make_state(seq).encode()
        r.lc.publish(channels.STATE, data)
        sent.append((channels.STATE, data))
        if i % 50 == 0:
            d = make_setpoint(i, mode=i // 50 % 2).encode()
            r.lc.publish(channels.SETPOINT, d)
            sent.append((channels.SETPOINT, d))
    for k in range(3):
        d = make_step(k).encode()
        r.lc.publish(channels.STEP, d)
        sent.append((channels.STEP, d))
    r.lc.publish("SOMEONE_ELSES", b"\x01\x02\x03\x04\x05\x06\x07\x08payload")
    sent.append(("SOMEONE_ELSES", b"\x01\x02\x03\x04\x05\x06\x07\x08payload"))
    r.wait_written(len(sent))
    summary = r.stop()
    return r.rec.path, sent, summary


def test_round_trip_identical_messages(recorder_factory):
    path, sent, summary = _record_sample(recorder_factory)
    assert path.name.endswith("_apple-1-b.mcap")
    assert summary["error"] == "" and summary["dropped_by_recorder"] == 0
    # the mcap library itself reads the file (finished, indexed) and sees every message in order
    with open(path, "rb") as f:
        r = make_reader(f)
        got = [(ch.topic, m.data) for _s, ch, m in r.iter_messages(log_time_order=False)
               if ch.message_encoding == "lcm" and ch.topic != channels.RECORDER_STATUS]
        summ = r.get_summary()
        schemas = {s.name: s for s in summ.schemas.values()}
    assert got == sent
    st = schemas["allegro_lcm.lcmt_allegro_state"]
    assert st.encoding == "lcm" and b"struct lcmt_allegro_state" in st.data
    # the project's own cat decodes the same messages
    recs = [x for x in cat.iter_records(path, [channels.STATE])]
    assert len(recs) == 600
    first = make_state(0)
    assert recs[0]["data"]["q_rad"] == list(first.q_rad)
    raw = list(cat.iter_records(path, ["SOMEONE_ELSES"]))
    assert raw[0]["data"]["lcm_fingerprint"] == "0102030405060708"


def test_info_reports_counts_gaps_and_metadata(recorder_factory):
    path, _sent, summary = _record_sample(recorder_factory, metadata=(("object", "apple"),))
    assert summary["sequence_gaps"] == 1 and summary["sequence_lost"] == 5
    d = info.info(path)
    assert d["complete"] and d["problems"] == []
    ch = {c["topic"]: c for c in d["channels"]}
    assert ch[channels.STATE]["messages"] == 600
    assert ch[channels.STATE]["sequence_lost"] == 5 and ch[channels.STATE]["sequence_gaps"] == 1
    assert "sequence_lost" not in ch[channels.SETPOINT]   # setpoint sequences need not be contiguous
    run = d["metadata"]["run"]
    assert run["experiment"] == "apple 1/b" and run["object"] == "apple"
    assert "command_line" in run and "git_revision" in run
    assert "mcap" in d["metadata"]["versions"]
    assert json.loads(d["metadata"]["recording_summary"]["sequence_lost"]) == 5
    assert channels.STATE in info.format_text(d)


def test_mirror_channels_one_per_source_channel(recorder_factory):
    path, _sent, _ = _record_sample(recorder_factory)
    with open(path, "rb") as f:
        r = make_reader(f)
        summ = r.get_summary()
        topics = {c.topic: (c, summ.schemas.get(c.schema_id)) for c in summ.channels.values()}
        for topic, enc, name in (
                ("/viz/ALLEGRO_STATE/joint_states", "json", "allegro.JointStates"),
                ("/viz/ALLEGRO_SETPOINT/setpoint", "json", "allegro.Setpoint"),
                ("/viz/CDSCMS_STEP/step_report", "json", "cdscms.StepReport"),
                ("/viz/CDSCMS_STEP/stiffness_ellipsoids", "protobuf", "foxglove.SceneUpdate"),
                ("/viz/CDSCMS_STEP/object_pose", "protobuf", "foxglove.PoseInFrame"),
                ("/viz/ALLEGRO_RECORDER_STATUS/message", "json", "allegro_lcm.lcmt_recorder_status.json")):
            ch, schema = topics[topic]
            assert (ch.message_encoding, schema.name) == (enc, name)
            assert schema.encoding == {"json": "jsonschema", "protobuf": "protobuf"}[enc]
            assert ch.metadata["mirror_of"] == topic.split("/")[2]
    recs = list(cat.iter_records(path, ["/viz/CDSCMS_STEP/stiffness_ellipsoids"]))
    assert len(recs) == 3 and recs[0]["type"] == "foxglove.SceneUpdate"
    assert [e["id"] for e in recs[0]["data"]["entities"]] == ["kt_initial", "kt_target", "kt_current"]


def test_every_mirror_passes_the_official_schemas(recorder_factory, check_mirrors):
    """Every project type on its channel, the hand state on two channels (two hands): each mirror
    message validates against the official Foxglove JSON Schemas / its own strict schema."""

    r = recorder_factory(experiment="mirrors", hand_view_period_s=1e-9)   # a hand view for every state
    env = allegro_lcm.lcmt_signed_setpoint()
    env.payload = make_setpoint(9, sender="signed").encode()
    env.payload_size, env.hmac = len(env.payload), bytes(32)
    nan_state = make_state(0)
    nan_state.q_rad = [float("nan")] * 16           # no frames, and so no meshes yet: they come with the next
    msgs = [(channels.STATE, nan_state)] + [(channels.STATE, make_state(i)) for i in range(1, 21)] + \
           [("ALLEGRO_STATE_RIGHT", make_state(i)) for i in range(7)] + \
           [(channels.SETPOINT, make_setpoint(i, mode=i % 2)) for i in range(4)] + \
           [(channels.STEP, make_step(k)) for k in range(3)] + \
           [(channels.STATUS, make_status(k, state=S.STATE_FAULT, fault_flags=S.FAULT_ENCODER_TIMEOUT | S.FAULT_BUS_OFF)) for k in range(3)] + \
           [(channels.SIM_TRUTH, make_truth(k)) for k in range(5)] + [(channels.SETPOINT_SIGNED, env)]
    for ch, m in msgs:
        r.lc.publish(ch, m.encode())
    r.wait_written(len(msgs))
    r.stop()
    checked, problems = check_mirrors(r.rec.path)
    assert problems == []
    assert checked["/viz/ALLEGRO_STATE/joint_states"] == 21 and checked["/viz/ALLEGRO_STATE_RIGHT/joint_states"] == 7
    assert checked["/viz/CDSCMS_STEP/stiffness_ellipsoids"] == 3 and checked["/viz/CDSCMS_STEP/object_pose"] == 3
    assert checked["/viz/ALLEGRO_SIM_TRUTH/object_pose"] == 5 and checked["/viz/ALLEGRO_SIM_TRUTH/message"] == 5
    assert checked["/viz/ALLEGRO_STATUS/message"] == 3 and checked["/viz/ALLEGRO_SETPOINT_SIGNED/setpoint"] == 1
    assert checked["/viz/ALLEGRO_STATE/hand_frames"] == 20 and checked["/viz/ALLEGRO_STATE_RIGHT/hand_frames"] == 7
    # the meshes once, with each hand's first view
    assert checked["/viz/ALLEGRO_STATE/hand"] == checked["/viz/ALLEGRO_STATE_RIGHT/hand"] == 1
    status = next(x for x in cat.iter_records(r.rec.path, ["/viz/ALLEGRO_STATUS/message"]))["data"]
    assert status["state_name"] == "FAULT" and status["faults"] == ["ENCODER_TIMEOUT", "BUS_OFF"]


def test_hand_view_is_paced_per_channel(recorder_factory):
    r = recorder_factory(hand_view_period_s=0.1)
    due = r.rec._hand_view_due
    assert due(channels.STATE, 1_000_000_000) and not due(channels.STATE, 1_050_000_000)
    assert due("ALLEGRO_STATE_RIGHT", 1_050_000_000)          # another hand has its own pace
    assert due(channels.STATE, 1_100_000_000) and not due(channels.STATE, 1_199_999_999)
    r.stop()
    off = recorder_factory(hand_view_period_s=0.0)
    assert not off.rec._hand_view_due(channels.STATE, 0)
    off.stop()


def test_hand_meshes_come_first_then_paced():
    last = {}
    assert _due(last, "A", 5, 10.0, first=True) and not _due(last, "A", 9_000_000_000, 10.0, first=True)
    assert _due(last, "A", 10_000_000_005, 10.0, first=True) and _due(last, "B", 6, 10.0, first=True)
    once = {}
    assert _due(once, "A", 0, 0.0, first=True) and not _due(once, "A", 100_000_000_000, 0.0, first=True)


def test_the_mirror_check_catches_what_the_issue_found(official_foxglove_schemas):
    """A SceneEntity without the primitive arrays (what the recorder wrote before) fails the
    official schema: the check above can fail."""
    entity = {"timestamp": {"sec": 0, "nsec": 0}, "frame_id": "palm", "id": "kt", "lifetime": {"sec": 0, "nsec": 0},
              "frame_locked": False, "metadata": [], "spheres": []}
    v = jsonschema.Draft202012Validator(official_foxglove_schemas["foxglove.SceneUpdate"])
    missing = {e.message for e in v.iter_errors({"deletions": [], "entities": [entity]})}
    assert any("'arrows' is a required property" in m for m in missing)


def test_load_run_gives_numpy_columns(recorder_factory):
    path, _sent, _ = _record_sample(recorder_factory)
    run = load.load_run(path)
    st = run[channels.STATE]
    assert st["q_rad"].shape == (600, 16) and st["q_rad"].dtype == np.float64
    np.testing.assert_array_equal(st["q_rad"][0], make_state(0).q_rad)
    assert list(st["sequence"][299:301]) == [299, 305]
    assert np.all(np.diff(st.log_time_ns) >= 0)
    assert list(run[channels.STEP]["iteration"]) == [0, 1, 2]
    assert run["SOMEONE_ELSES"]["raw"][0].endswith(b"payload")
    assert not any(k.startswith("/viz/") for k in run.channels)


def test_without_mirrors(recorder_factory):
    path, _sent, _ = _record_sample(recorder_factory, mirrors=False)
    assert not any(c["topic"].startswith("/viz/") for c in info.info(path)["channels"])


def test_status_published_and_recorded(recorder_factory):
    r = recorder_factory(experiment="status")
    r.lc.publish(channels.STATE, make_state(0).encode())
    r.wait_written(2)  # the state and the first status message
    r.stop()
    run = load.load_run(r.rec.path, topics=[channels.RECORDER_STATUS])
    st = run[channels.RECORDER_STATUS]
    assert len(st) >= 1 and st["experiment"][0] == "status"
    assert st["path"][0] == str(r.rec.path)


def test_unwritable_directory_is_a_clear_error(tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    os.chmod(d, 0o500)
    if os.access(d, os.W_OK):  # root ignores permissions: use a path under a regular file instead
        d = tmp_path / "file"
        d.write_text("x")
    with pytest.raises(RecorderError, match="cannot (create|open)"):
        Recorder(RecorderConfig(out_dir=d / "sub", lcm_url="memq://"), lc=object())


def test_refuses_to_start_without_free_space(tmp_path):
    with pytest.raises(RecorderError, match="free"):
        Recorder(RecorderConfig(out_dir=tmp_path, min_free_bytes=1 << 62, lcm_url="memq://"), lc=object())
    assert list(tmp_path.iterdir()) == []


def test_refuses_to_overwrite(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"keep")
    with pytest.raises(RecorderError, match="exists"):
        Recorder(RecorderConfig(out_path=p, lcm_url="memq://"), lc=object())
    assert p.read_bytes() == b"keep"


def test_effective_lcm_url_adds_receive_buffer():
    assert effective_lcm_url("udpm://239.255.76.67:7667?ttl=0", 1024) == \
        "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=1024"
    assert effective_lcm_url("udpm://239.255.76.67:7667", 1024).endswith("?recv_buf_size=1024")
    assert effective_lcm_url("udpm://x:1?recv_buf_size=5", 1024) == "udpm://x:1?recv_buf_size=5"
    assert effective_lcm_url("memq://", 1024) == "memq://"


def test_malformed_messages_are_kept_raw_and_do_not_stop_recording(recorder_factory):
    r = recorder_factory(experiment="bad")
    good = make_state(1).encode()
    r.lc.publish(channels.STATE, good[:20])          # right fingerprint, truncated
    r.lc.publish(channels.STATE, good[:-7])          # truncated later: decode fails for the mirror
    r.lc.publish(channels.STATE, good)
    r.wait_written(3)
    s = r.stop()
    assert s["error"] == "" and s["lcm_messages"] >= 3 and s["decode_errors"] == 2
    recs = list(cat.iter_records(r.rec.path, [channels.STATE]))
    assert [len(x["data"]) > 2 for x in recs] == [False, False, True]   # the bad two as raw base64
    assert recs[2]["data"]["sequence"] == 1


def test_unreadable_attachment_leaves_no_file(tmp_path):
    with pytest.raises(RecorderError, match="--attach"):
        Recorder(RecorderConfig(out_dir=tmp_path, lcm_url="memq://", attachments=(tmp_path / "nope.toml",)),
                 lc=lcm.LCM("memq://"))
    assert list(tmp_path.glob("*.mcap")) == []


def test_attachments_are_stored_verbatim(recorder_factory, tmp_path):
    cfg = tmp_path / "fw.toml"
    cfg.write_text("[control]\nrate_hz = 333\n")
    r = recorder_factory(attachments=(cfg,))
    r.stop()
    d = info.info(r.rec.path)
    assert d["attachments"] == [{"name": "config/fw.toml", "media_type": "text/plain", "bytes": cfg.stat().st_size}]


def test_hostile_packets_are_recorded_raw_and_the_recording_goes_on(recorder_factory, lcm_packets):
    """One ALLEGRO_STATE of the right fingerprint and 40 random bytes used to end the recording
    (a negative utime as the MCAP publish time: struct.error). Every hostile packet is kept as it
    came, with a publish time MCAP can hold, and the recorder goes on."""

    r = recorder_factory()
    fp = lcmt_allegro_state._get_packed_fingerprint()
    # the review's packet: fingerprint, then utime = -1 and random bytes
    sent = [(channels.STATE, fp + struct.pack(">q", -1) + bytes(range(32)))]
    sent.append((channels.STATE, fp + struct.pack(">q", 2**62) + bytes(32)))   # utime * 1000 > 2^64
    for ch, d in sent:
        r.lc.publish(ch, d)

    @settings(max_examples=200)
    @given(state=lcm_packets(lcmt_allegro_state, make_state(1).encode()), status=lcm_packets(lcmt_allegro_status))
    def feed(state, status):
        for ch, d in ((channels.STATE, state), (channels.STATUS, status)):
            r.lc.publish(ch, d)
            sent.append((ch, d))

    feed()
    r.wait_written(len(sent))
    summary = r.stop()
    assert summary["error"] == ""
    with open(r.rec.path, "rb") as f:
        got = [(ch.topic, m.data, m.publish_time) for _s, ch, m in make_reader(f).iter_messages(log_time_order=False)
               if ch.topic in (channels.STATE, channels.STATUS)]
    assert [(t, d) for t, d, _p in got] == sent
    assert got[0][2] > 0 and got[1][2] < 2**64


def test_publish_time_is_the_senders_only_when_mcap_can_hold_it():
    assert publish_time_ns(1_700_000_000_000_000, 5) == 1_700_000_000_000_000_000
    for bad in (None, 0, -1, -2**63, 2**62, 2**63 - 1):
        assert publish_time_ns(bad, 5) == 5
