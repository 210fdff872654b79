"""Mirror conversions: the JSON Foxglove reads, and the ellipsoid geometry."""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from allegro_tools.log import mirrors
from allegro_tools.log.sample_messages import make_setpoint, make_state, make_step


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
    mm = mirrors.joint_state(m, 1_500_000_000_123_456_789)
    d = json.loads(mirrors.encode(mm.message))
    assert d["timestamp"] == {"sec": 1_500_000_000, "nsec": 123_456_789}
    assert d["q_rad"][3] is None and len(d["name"]) == 16 and d["name"][12] == "thumb_0"
    assert d["q_error_rad"][0] == pytest.approx(m.q_ref_rad[0] - m.q_rad[0])


def test_setpoint_mirror_resolves_alpha_gamma():
    d = mirrors.setpoint(make_setpoint(1, mode=1), 0).message
    assert d["k_q_nm_per_rad"] == [1.0] * 16          # alpha 2.0 * gamma 0.5
    assert mirrors.setpoint(make_setpoint(1, mode=0), 0).message["k_q_nm_per_rad"] == [1.0] * 16


def test_step_report_mirrors():
    out = mirrors.step_report(make_step(2), 5)
    topics = [m.topic for m in out]
    assert topics == ["/viz/step_report", "/viz/stiffness_ellipsoids", "/viz/object_pose"]
    scene = out[1].message
    assert [e["id"] for e in scene["entities"]] == ["kt_initial", "kt_target", "kt_current"]
    assert all(e["frame_id"] == "palm" for e in scene["entities"])
    assert out[2].message["pose"]["position"]["y"] == pytest.approx(0.02)
    assert out[0].message["theta1_deg"] == pytest.approx(40.0 / 3)
    for m in out:
        json.loads(mirrors.encode(m.message))
        assert m.schema["title"] == m.schema_name


def test_signed_setpoint_mirrors_its_payload():
    import allegro_lcm
    from allegro_tools.log.sample_messages import make_setpoint
    inner = make_setpoint(4, sender="signed")
    env = allegro_lcm.lcmt_signed_setpoint()
    env.payload = inner.encode()
    env.payload_size = len(env.payload)
    env.hmac = bytes(32)
    (m,) = mirrors.mirrors_for("lcmt_signed_setpoint", allegro_lcm.lcmt_signed_setpoint.decode(env.encode()), 0)
    assert m.topic == "/viz/setpoint" and m.message["sender"] == "signed" and m.message["sequence"] == 4
