"""Foxglove-decodable mirrors of the project's LCM messages: pure functions, decoded message -> JSON.

Foxglove (and `mcap cat --json`, PlotJuggler, ...) cannot decode `message_encoding = "lcm"`
(lcm-mcap.md 3), so the recorder writes, next to each raw LCM channel, a JSON channel with a JSON
Schema (`message_encoding = "json"`, schema encoding `jsonschema`). The raw LCM channel stays the
ground truth; a mirror can always be regenerated from it. The stiffness ellipsoids and the object
pose use Foxglove's well-known schema names (`foxglove.SceneUpdate`, `foxglove.PoseInFrame`), which
is what makes the 3D panel draw them; their JSON layout follows the Foxglove schema definitions.
"""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

FINGERS = ("index", "middle", "ring", "thumb")
JOINT_NAMES = tuple(f"{f}_{j}" for f in FINGERS for j in range(4))  # bus order, 4 * finger + joint
PALM_FRAME = "palm"
# Ellipsoid drawing scale: a stiffness eigenvalue of 1000 N/m is drawn as a 2 cm semi-axis.
DEFAULT_ELLIPSOID_M_PER_N_PER_M = 2e-5
ELLIPSOID_COLORS = {"initial": (0.6, 0.6, 0.6, 0.35), "target": (0.1, 0.7, 0.2, 0.35),
                    "current": (0.9, 0.3, 0.1, 0.5)}


@dataclasses.dataclass(frozen=True)
class Mirror:
    topic: str
    schema_name: str
    schema: dict        # JSON Schema
    message: dict       # JSON-ready message


# -- JSON Schemas ------------------------------------------------------------------------------

def _num_array(desc=""):
    return {"type": "array", "items": {"type": ["number", "null"]}, "description": desc}


_TIME = {"type": "object", "title": "time", "properties": {"sec": {"type": "integer", "minimum": 0},
                                                           "nsec": {"type": "integer", "minimum": 0}}}
_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}
_COLOR = {"type": "object", "properties": {k: {"type": "number"} for k in "rgba"}}

JOINT_STATE_SCHEMA = {
    "title": "allegro.JointStates", "type": "object",
    "description": "Allegro hand state (from lcmt_allegro_state); arrays in bus joint order",
    "properties": {
        "timestamp": _TIME, "sequence": {"type": "integer"}, "fw_state": {"type": "integer"},
        "name": {"type": "array", "items": {"type": "string"}},
        "q_rad": _num_array("measured joint angle [rad]"),
        "qdot_rad_per_s": _num_array("filtered joint velocity [rad/s]"),
        "q_ref_rad": _num_array("active reference [rad]"),
        "q_error_rad": _num_array("q_ref - q [rad]"),
        "k_q_nm_per_rad": _num_array("active stiffness [Nm/rad]"),
        "tau_cmd_nm": _num_array("commanded torque [Nm]"),
        "tau_g_nm": _num_array("gravity compensation [Nm]"),
    }}

SETPOINT_SCHEMA = {
    "title": "allegro.Setpoint", "type": "object",
    "description": "Joint-impedance setpoint (from lcmt_allegro_setpoint); k_q resolved per joint",
    "properties": {
        "timestamp": _TIME, "sequence": {"type": "integer"}, "sender": {"type": "string"},
        "name": {"type": "array", "items": {"type": "string"}},
        "q_d_rad": _num_array("desired joint angle [rad]"),
        "k_q_nm_per_rad": _num_array("effective stiffness [Nm/rad] (alpha * gamma in alpha-gamma mode)"),
        "stiffness_mode": {"type": "integer"}, "alpha_nm_per_rad": {"type": ["number", "null"]},
        "interpolation_cycles": {"type": "integer"},
    }}

STEP_REPORT_SCHEMA = {
    "title": "cdscms.StepReport", "type": "object",
    "description": "One CDS/CMS iteration (from lcmt_cdscms_step_report)",
    "properties": {
        "timestamp": _TIME, "experiment": {"type": "string"}, "iteration": {"type": "integer"},
        "accepted": {"type": "boolean"}, "stop_reason": {"type": "string"},
        **{k: {"type": ["number", "null"]} for k in (
            "theta1_deg", "theta2_deg", "beta", "ke", "alpha_nm_per_rad",
            "alpha_commanded_nm_per_rad", "pcr", "cost")},
        "kt_eigenvalues_n_per_m": _num_array("current Kt eigenvalues, descending [N/m]"),
    }}

SCENE_UPDATE_SCHEMA = {
    "title": "foxglove.SceneUpdate", "type": "object",
    "properties": {
        "deletions": {"type": "array", "items": {"type": "object"}},
        "entities": {"type": "array", "items": {"type": "object", "properties": {
            "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"},
            "lifetime": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
            "frame_locked": {"type": "boolean"},
            "metadata": {"type": "array", "items": {"type": "object", "properties": {
                "key": {"type": "string"}, "value": {"type": "string"}}}},
            "spheres": {"type": "array", "items": {"type": "object", "properties": {
                "pose": _POSE, "size": _VEC3, "color": _COLOR}}},
        }}},
    }}

POSE_IN_FRAME_SCHEMA = {
    "title": "foxglove.PoseInFrame", "type": "object",
    "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE}}


# -- pure conversions --------------------------------------------------------------------------

def stamp(t_ns: int) -> dict:
    return {"sec": int(t_ns) // 1_000_000_000, "nsec": int(t_ns) % 1_000_000_000}


def finite_list(v) -> list:
    """Floats as JSON numbers; NaN and inf become null (JSON has no NaN)."""
    return [float(x) if math.isfinite(x) else None for x in v]


def _finite(x):
    return float(x) if math.isfinite(x) else None


def joint_state(msg, t_ns: int) -> Mirror:
    n = msg.num_joints
    q, q_ref = np.asarray(msg.q_rad, float), np.asarray(msg.q_ref_rad, float)
    m = {"timestamp": stamp(t_ns), "sequence": msg.sequence, "fw_state": msg.fw_state,
         "name": list(JOINT_NAMES[:n]) if n <= len(JOINT_NAMES) else [f"joint_{i}" for i in range(n)],
         "q_rad": finite_list(q), "qdot_rad_per_s": finite_list(msg.qdot_rad_per_s),
         "q_ref_rad": finite_list(q_ref), "q_error_rad": finite_list(q_ref - q),
         "k_q_nm_per_rad": finite_list(msg.k_q_nm_per_rad), "tau_cmd_nm": finite_list(msg.tau_cmd_nm),
         "tau_g_nm": finite_list(msg.tau_g_nm)}
    return Mirror("/viz/joint_states", "allegro.JointStates", JOINT_STATE_SCHEMA, m)


def effective_stiffness(msg) -> np.ndarray:
    """k_q [Nm/rad] a setpoint asks for, whichever stiffness mode it uses."""
    if msg.stiffness_mode == 1:  # STIFFNESS_ALPHA_GAMMA
        return msg.alpha_nm_per_rad * np.asarray(msg.gamma, float)
    return np.asarray(msg.k_q_nm_per_rad, float)


def setpoint(msg, t_ns: int) -> Mirror:
    n = msg.num_joints
    m = {"timestamp": stamp(t_ns), "sequence": msg.sequence, "sender": msg.sender,
         "name": list(JOINT_NAMES[:n]), "q_d_rad": finite_list(msg.q_d_rad),
         "k_q_nm_per_rad": finite_list(effective_stiffness(msg)), "stiffness_mode": msg.stiffness_mode,
         "alpha_nm_per_rad": _finite(msg.alpha_nm_per_rad),
         "interpolation_cycles": msg.interpolation_cycles}
    return Mirror("/viz/setpoint", "allegro.Setpoint", SETPOINT_SCHEMA, m)


def ellipsoid(k_n_per_m, m_per_n_per_m: float = DEFAULT_ELLIPSOID_M_PER_N_PER_M):
    """Pose orientation (x, y, z, w) and full axis lengths [m] drawing a 3x3 stiffness matrix.

    The ellipsoid's axes are the eigenvectors of K; each semi-axis is its eigenvalue times the
    drawing scale (SpherePrimitive.size is the diameter). A non-finite K gives None; negative
    eigenvalues (not positive definite) are drawn flat.
    """
    from scipy.spatial.transform import Rotation
    k = np.asarray(k_n_per_m, float).reshape(3, 3)
    if not np.all(np.isfinite(k)):
        return None
    w, v = np.linalg.eigh(0.5 * (k + k.T))
    w, v = w[::-1], v[:, ::-1]           # main axis first
    if np.linalg.det(v) < 0:
        v[:, 2] = -v[:, 2]                # a rotation, not a reflection
    quat = Rotation.from_matrix(v).as_quat()  # x, y, z, w
    size = 2.0 * np.clip(w, 0.0, None) * m_per_n_per_m
    return quat, size, w


def _pose(p, q_xyzw) -> dict:
    return {"position": dict(zip("xyz", map(float, p))), "orientation": dict(zip("xyzw", map(float, q_xyzw)))}


def step_report(msg, t_ns: int, m_per_n_per_m: float = DEFAULT_ELLIPSOID_M_PER_N_PER_M) -> list[Mirror]:
    """The report's scalars, the three stiffness ellipsoids and the object pose."""
    p = np.asarray(msg.object_position_m, float)
    wxyz = np.asarray(msg.object_quat_wxyz, float)
    obj_q = (wxyz[1], wxyz[2], wxyz[3], wxyz[0]) if np.all(np.isfinite(wxyz)) and np.linalg.norm(wxyz) > 0 \
        else (0.0, 0.0, 0.0, 1.0)
    if not np.all(np.isfinite(p)):
        p = np.zeros(3)
    entities, eig_current = [], []
    for name, k in (("initial", msg.kt_0_n_per_m), ("target", msg.kt_d_n_per_m), ("current", msg.kt_n_per_m)):
        e = ellipsoid(k, m_per_n_per_m)
        if e is None:
            continue
        quat, size, w = e
        if name == "current":
            eig_current = finite_list(w)
        entities.append({
            "timestamp": stamp(t_ns), "frame_id": PALM_FRAME, "id": f"kt_{name}",
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
            "metadata": [{"key": "eigenvalues_n_per_m", "value": json.dumps(finite_list(w))},
                         {"key": "m_per_n_per_m", "value": repr(m_per_n_per_m)}],
            "spheres": [{"pose": _pose(p, quat), "size": dict(zip("xyz", map(float, size))),
                         "color": dict(zip("rgba", ELLIPSOID_COLORS[name]))}]})
    scalars = {"timestamp": stamp(t_ns), "experiment": msg.experiment, "iteration": msg.iteration,
               "accepted": bool(msg.accepted), "stop_reason": msg.stop_reason,
               **{k: _finite(getattr(msg, k)) for k in (
                   "theta1_deg", "theta2_deg", "beta", "ke", "alpha_nm_per_rad",
                   "alpha_commanded_nm_per_rad", "pcr", "cost")},
               "kt_eigenvalues_n_per_m": eig_current}
    return [Mirror("/viz/step_report", "cdscms.StepReport", STEP_REPORT_SCHEMA, scalars),
            Mirror("/viz/stiffness_ellipsoids", "foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA,
                   {"deletions": [], "entities": entities}),
            Mirror("/viz/object_pose", "foxglove.PoseInFrame", POSE_IN_FRAME_SCHEMA,
                   {"timestamp": stamp(t_ns), "frame_id": PALM_FRAME, "pose": _pose(p, obj_q)})]


def signed_setpoint(msg, t_ns: int) -> list[Mirror]:
    """The setpoint inside an authenticated envelope (the MAC is the firmware's business)."""
    from allegro_lcm import lcmt_allegro_setpoint
    return [setpoint(lcmt_allegro_setpoint.decode(bytes(msg.payload)), t_ns)]


# type short name -> converter(decoded, t_ns) -> list[Mirror]
CONVERTERS = {
    "lcmt_allegro_state": lambda m, t: [joint_state(m, t)],
    "lcmt_allegro_setpoint": lambda m, t: [setpoint(m, t)],
    "lcmt_signed_setpoint": signed_setpoint,
    "lcmt_cdscms_step_report": step_report,
}


def mirrors_for(type_short_name: str, decoded, t_ns: int) -> list[Mirror]:
    f = CONVERTERS.get(type_short_name)
    return f(decoded, t_ns) if f else []


def encode(message: dict) -> bytes:
    return json.dumps(message, separators=(",", ":"), allow_nan=False).encode()
