"""Mirror conversions: the JSON and foxglove-sdk messages Foxglove reads, and the ellipsoid geometry."""
from __future__ import annotations

import json

import allegro_lcm
import numpy as np
import pytest
from allegro_lcm import lcmt_allegro_status as S
from allegro_protocol import channels
from allegro_tools.log import foxglove_json, mirrors
from allegro_tools.log.sample_messages import make_setpoint, make_state, make_status, make_step, make_truth
from mcap.records import Schema
from scipy.spatial.transform import Rotation


def test_ellipsoid_axes_are_the_eigenvectors_scaled():
    r = Rotation.from_euler("xyz", [0.3, -0.5, 1.1])
    k = r.as_matrix() @ np.diag([2000.0, 300.0, 100.0]) @ r.as_matrix().T
    quat, size, w = mirrors.ellipsoid(k, 1e-4)
    np.testing.assert_allclose(w, [2000, 300, 100])
    np.testing.assert_allclose(size, [0.4, 0.06, 0.02])
    axes = Rotation.from_quat(quat).as_matrix()
    for i in range(3):   # each local axis of the drawn ellipsoid is an eigenvector of K
        np.testing.assert_allclose(k @ axes[:, i], w[i] * axes[:, i], atol=1e-9)


def test_ellipsoid_of_bad_matrices():
    assert mirrors.ellipsoid(np.full((3, 3), np.nan)) is None
    _q, size, _w = mirrors.ellipsoid(np.diag([-5.0, 1.0, 2.0]), 1.0)
    assert size.min() == 0.0


def test_joint_state_mirror_is_strict_json_even_with_nan():
    m = make_state(7)
    q = list(m.q_rad)
    q[3] = float("nan")
    m.q_rad = q
    mm = mirrors.joint_state(m, 1_500_000_000_123_456_789, channels.STATE)
    assert mm.topic == "/viz/ALLEGRO_STATE/joint_states"
    d = json.loads(mm.encode())
    assert d["timestamp"] == {"sec": 1_500_000_000, "nsec": 123_456_789}
    assert d["q_rad"][3] is None and len(d["name"]) == 16 and d["name"][12] == "thumb_0"
    assert d["q_error_rad"][0] == pytest.approx(m.q_ref_rad[0] - m.q_rad[0])


def test_setpoint_mirror_resolves_alpha_gamma():
    d = mirrors.setpoint(make_setpoint(1, mode=1), 0).message
    assert d["k_q_nm_per_rad"] == [1.0] * 16          # alpha 2.0 * gamma 0.5
    assert mirrors.setpoint(make_setpoint(1, mode=0), 0).message["k_q_nm_per_rad"] == [1.0] * 16


def _decoded(m):
    dec = foxglove_json.decoder(Schema(id=1, name=m.schema_name, encoding=m.schema_encoding, data=m.schema_data))
    return foxglove_json.to_foxglove_json(dec(m.encode()))


def test_step_report_mirrors():
    out = mirrors.step_report(make_step(2), 5, channels.STEP)
    topics = [m.topic for m in out]
    assert topics == ["/viz/CDSCMS_STEP/step_report", "/viz/CDSCMS_STEP/stiffness_ellipsoids",
                      "/viz/CDSCMS_STEP/object_pose"]
    assert [m.schema_name for m in out] == ["cdscms.StepReport", "foxglove.SceneUpdate", "foxglove.PoseInFrame"]
    assert out[1].schema_encoding == out[2].schema_encoding == "protobuf"   # foxglove-sdk's own schemas
    scene = _decoded(out[1])
    assert [e["id"] for e in scene["entities"]] == ["kt_initial", "kt_target", "kt_current"]
    assert all(e["frame_id"] == "palm" for e in scene["entities"])
    current = scene["entities"][2]["spheres"][0]
    assert current["size"]["x"] == pytest.approx(2 * 1800.0 * mirrors.DEFAULT_ELLIPSOID_M_PER_N_PER_M)
    assert _decoded(out[2])["pose"]["position"]["y"] == pytest.approx(0.02)
    assert out[0].message["theta1_deg"] == pytest.approx(40.0 / 3)
    json.loads(out[0].encode())
    assert json.loads(out[0].schema_data)["title"] == out[0].schema_name


def test_generic_mirror_of_status_names_state_and_faults():
    (m,) = mirrors.mirrors_for("lcmt_allegro_status", make_status(4, state=S.STATE_FAULT, fault_flags=S.FAULT_ENCODER_TIMEOUT | S.FAULT_JOINT_LIMIT), 9, channels.STATUS)
    assert m.topic == "/viz/ALLEGRO_STATUS/message" and m.schema_encoding == "jsonschema"
    assert m.message["state_name"] == "FAULT" and m.message["faults"] == ["ENCODER_TIMEOUT", "JOINT_LIMIT"]
    assert m.message["cycles"] == 4 * 33 and m.message["timestamp"] == {"sec": 0, "nsec": 9}
    schema = json.loads(m.schema_data)
    assert set(schema["required"]) == set(m.message) and schema["additionalProperties"] is False


def test_ground_truth_gives_the_true_object_pose():
    truth, pose = mirrors.mirrors_for("lcmt_sim_ground_truth", make_truth(2), 0, channels.SIM_TRUTH)
    assert truth.message["object_name"] == "apple" and len(truth.message["contact_force_n"]) == 4
    d = _decoded(pose)
    assert pose.topic == "/viz/ALLEGRO_SIM_TRUTH/object_pose" and d["frame_id"] == "palm"
    assert d["pose"]["position"]["z"] == pytest.approx(0.1)


def test_hand_view_follows_the_measured_angles():
    m = make_state(5)
    m.q_rad = [0.3] * 16
    (frames_m,) = mirrors.hand_view(m, 7, channels.STATE)
    assert frames_m.schema_name == "foxglove.FrameTransforms" and frames_m.topic == "/viz/ALLEGRO_STATE/hand_frames"
    tfs = {t["child_frame_id"]: t for t in _decoded(frames_m)["transforms"]}
    assert len(tfs) == 4 * 5 and tfs["th_base"]["parent_frame_id"] == mirrors.PALM_FRAME == "palm"
    assert tfs["ff_tip"]["parent_frame_id"] == "ff_distal"
    hand_m = mirrors.hand_model(7, "ALLEGRO_STATE_RIGHT")
    assert hand_m.schema_name == "foxglove.SceneUpdate" and hand_m.topic == "/viz/ALLEGRO_STATE_RIGHT/hand"
    assert hand_m.latched and not frames_m.latched
    m.q_rad = [float("nan")] * 16
    assert mirrors.hand_view(m, 7) == []


def test_can_frames_are_not_mirrored():
    assert mirrors.mirrors_for("lcmt_can_frame", object(), 0, "can/can0") == []


def test_signed_setpoint_mirrors_its_payload():
    inner = make_setpoint(4, sender="signed")
    env = allegro_lcm.lcmt_signed_setpoint()
    env.payload = inner.encode()
    env.payload_size = len(env.payload)
    env.hmac = bytes(32)
    (m,) = mirrors.mirrors_for("lcmt_signed_setpoint", allegro_lcm.lcmt_signed_setpoint.decode(env.encode()), 0,
                               channels.SETPOINT_SIGNED)
    assert m.topic == "/viz/ALLEGRO_SETPOINT_SIGNED/setpoint"
    assert m.message["sender"] == "signed" and m.message["sequence"] == 4
