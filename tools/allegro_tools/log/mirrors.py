"""Foxglove-decodable mirrors of the project's LCM messages: pure functions, decoded message -> mirror.

Foxglove (and `mcap cat --json`, PlotJuggler, ...) cannot decode `message_encoding = "lcm"`, so
the recorder writes, next to each raw LCM channel, mirror channels it can. The raw LCM channel
stays the ground truth; a mirror can always be regenerated from it. One source channel gives its
own mirror topics, `/viz/<LCM channel>/<kind>`, so two hands on two channels never interleave.

- What Foxglove draws (stiffness ellipsoids, object poses) is built from foxglove-sdk's message
  types (`foxglove.messages`) and written as the SDK writes them: protobuf with the SDK's own
  schema (`foxglove.SceneUpdate`, `foxglove.PoseInFrame`), so no schema is re-typed here.
- The project's own data (hand state, setpoints, step reports, firmware status and faults, the
  simulator's ground truth, ...) is JSON with a JSON Schema that requires every field; for a
  type without a dedicated view the schema is generated from its lcm-gen class.
"""
from __future__ import annotations

import dataclasses
import functools
import json
import math

import foxglove.messages as fm
import numpy as np
from allegro_lcm import lcmt_allegro_setpoint
from allegro_protocol import channels
from allegro_protocol.lcm_constants import constants
from scipy.spatial.transform import Rotation

from . import hand_scene
from .lcm_types import json_schema as lcm_json_schema
from .lcm_types import registry, to_jsonable

FINGERS = ("index", "middle", "ring", "thumb")
JOINT_NAMES = tuple(f"{f}_{j}" for f in FINGERS for j in range(4))  # bus order, 4 * finger + joint
PALM_FRAME = hand_scene.ROOT_BODY   # the palm body of the MuJoCo model: the frame everything is drawn in
# Ellipsoid drawing scale: a stiffness eigenvalue of 1000 N/m is drawn as a 2 cm semi-axis.
DEFAULT_ELLIPSOID_M_PER_N_PER_M = 2e-5
ELLIPSOID_COLORS = {"initial": (0.6, 0.6, 0.6, 0.35), "target": (0.1, 0.7, 0.2, 0.35),
                    "current": (0.9, 0.3, 0.1, 0.5)}
TOPIC_PREFIX = "/viz/"
# Types not mirrored: CAN frames (raw bus traffic, thousands per second; `export --candump`
# gives them to the CAN tools) and the signed envelope (its setpoint payload is mirrored).
NOT_MIRRORED = frozenset({"lcmt_can_frame"})


def topic(channel: str, kind: str) -> str:
    return f"{TOPIC_PREFIX}{channel}/{kind}"


@dataclasses.dataclass(frozen=True)
class Mirror:
    topic: str
    schema_name: str
    schema_encoding: str    # "jsonschema" (project types) or "protobuf" (foxglove-sdk types)
    schema_data: bytes
    message: object         # JSON-ready dict, or a foxglove-sdk message
    latched: bool = False   # valid until replaced (the hand's meshes): the live view resends it to new subscribers

    @property
    def message_encoding(self) -> str:
        return "json" if self.schema_encoding == "jsonschema" else "protobuf"

    def encode(self) -> bytes:
        return encode(self.message) if self.schema_encoding == "jsonschema" else self.message.encode()


def _json_mirror(topic_name: str, schema: dict, message: dict) -> Mirror:
    return Mirror(topic_name, schema["title"], "jsonschema", _schema_bytes(schema["title"], schema), message)


_SCHEMA_BYTES: dict[str, bytes] = {}


def _schema_bytes(name: str, schema: dict) -> bytes:
    b = _SCHEMA_BYTES.get(name)
    if b is None:
        b = _SCHEMA_BYTES[name] = json.dumps(schema).encode()
    return b


@functools.lru_cache(maxsize=None)
def _sdk_schema(cls) -> tuple[str, str, bytes]:
    s = cls.get_schema()
    return s.name, s.encoding, bytes(s.data)


def _sdk_mirror(topic_name: str, message, latched: bool = False) -> Mirror:
    name, encoding, data = _sdk_schema(type(message))
    return Mirror(topic_name, name, encoding, data, message, latched)


# -- JSON Schemas of the project's views (every field required, nothing else allowed) ----------

def _num_array(desc=""):
    return {"type": "array", "items": {"type": ["number", "null"]}, "description": desc}


def _strict(title: str, description: str, properties: dict) -> dict:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
            "description": description, "type": "object", "properties": properties,
            "required": list(properties), "additionalProperties": False}


_TIME = {"type": "object", "title": "time", "properties": {"sec": {"type": "integer", "minimum": 0},
                                                           "nsec": {"type": "integer", "minimum": 0,
                                                                    "maximum": 999_999_999}},
         "required": ["sec", "nsec"], "additionalProperties": False}
_STRINGS = {"type": "array", "items": {"type": "string"}}

JOINT_STATE_SCHEMA = _strict(
    "allegro.JointStates", "Allegro hand state (from lcmt_allegro_state); arrays in bus joint order", {
        "timestamp": _TIME, "sequence": {"type": "integer"}, "fw_state": {"type": "integer"},
        "name": _STRINGS,
        "q_rad": _num_array("measured joint angle [rad]"),
        "qdot_rad_per_s": _num_array("filtered joint velocity [rad/s]"),
        "q_ref_rad": _num_array("active reference [rad]"),
        "q_error_rad": _num_array("q_ref - q [rad]"),
        "k_q_nm_per_rad": _num_array("active stiffness [Nm/rad]"),
        "tau_cmd_nm": _num_array("commanded torque [Nm]"),
        "tau_g_nm": _num_array("gravity compensation [Nm]"),
    })

SETPOINT_SCHEMA = _strict(
    "allegro.Setpoint", "Joint-impedance setpoint (from lcmt_allegro_setpoint); k_q resolved per joint", {
        "timestamp": _TIME, "sequence": {"type": "integer"}, "sender": {"type": "string"},
        "name": _STRINGS,
        "q_d_rad": _num_array("desired joint angle [rad]"),
        "k_q_nm_per_rad": _num_array("effective stiffness [Nm/rad] (alpha * gamma in alpha-gamma mode)"),
        "stiffness_mode": {"type": "integer"}, "alpha_nm_per_rad": {"type": ["number", "null"]},
        "interpolation_cycles": {"type": "integer"},
    })

STEP_REPORT_SCHEMA = _strict(
    "cdscms.StepReport", "One CDS/CMS iteration (from lcmt_cdscms_step_report)", {
        "timestamp": _TIME, "experiment": {"type": "string"}, "iteration": {"type": "integer"},
        "accepted": {"type": "boolean"}, "stop_reason": {"type": "string"},
        **{k: {"type": ["number", "null"]} for k in (
            "theta1_deg", "theta2_deg", "beta", "ke", "alpha_nm_per_rad",
            "alpha_commanded_nm_per_rad", "pcr", "cost")},
        "kt_eigenvalues_n_per_m": _num_array("current Kt eigenvalues, descending [N/m]"),
    })


@functools.lru_cache(maxsize=None)
def message_schema(type_short_name: str) -> dict:
    """The JSON Schema of the generic mirror of a project LCM type: its lcm-gen fields (strict),
    a Foxglove `timestamp`, and for a type with STATE_* / FAULT_* constants their names."""
    t = next(x for x in registry().by_fingerprint.values() if x.short_name == type_short_name)
    s = lcm_json_schema(t)
    props = {"timestamp": _TIME, **s["properties"]}
    if constants(t.cls, "STATE_"):
        props["state_name"] = {"type": "string", "description": "name of `state` (STATE_* of the .lcm)"}
    if constants(t.cls, "FAULT_"):
        props["faults"] = {**_STRINGS, "description": "names of the set fault_flags bits (FAULT_* of the .lcm)"}
    return _strict(f"allegro_lcm.{type_short_name}.json", f"{t.name} as JSON (every field of the LCM type)", props)


# -- pure conversions --------------------------------------------------------------------------

def stamp(t_ns: int) -> dict:
    return {"sec": int(t_ns) // 1_000_000_000, "nsec": int(t_ns) % 1_000_000_000}


def _sdk_time(t_ns: int):
    return fm.Timestamp(sec=int(t_ns) // 1_000_000_000, nsec=int(t_ns) % 1_000_000_000)


def finite_list(v) -> list:
    """Floats as JSON numbers; NaN and inf become null (JSON has no NaN)."""
    return [float(x) if math.isfinite(x) else None for x in v]


def _finite(x):
    return float(x) if math.isfinite(x) else None


def joint_state(msg, t_ns: int, channel: str = channels.STATE) -> Mirror:
    n = msg.num_joints
    q, q_ref = np.asarray(msg.q_rad, float), np.asarray(msg.q_ref_rad, float)
    m = {"timestamp": stamp(t_ns), "sequence": msg.sequence, "fw_state": msg.fw_state,
         "name": list(JOINT_NAMES[:n]) if n <= len(JOINT_NAMES) else [f"joint_{i}" for i in range(n)],
         "q_rad": finite_list(q), "qdot_rad_per_s": finite_list(msg.qdot_rad_per_s),
         "q_ref_rad": finite_list(q_ref), "q_error_rad": finite_list(q_ref - q),
         "k_q_nm_per_rad": finite_list(msg.k_q_nm_per_rad), "tau_cmd_nm": finite_list(msg.tau_cmd_nm),
         "tau_g_nm": finite_list(msg.tau_g_nm)}
    return _json_mirror(topic(channel, "joint_states"), JOINT_STATE_SCHEMA, m)


def effective_stiffness(msg) -> np.ndarray:
    """k_q [Nm/rad] a setpoint asks for, whichever stiffness mode it uses."""
    if msg.stiffness_mode == type(msg).STIFFNESS_ALPHA_GAMMA:
        return msg.alpha_nm_per_rad * np.asarray(msg.gamma, float)
    return np.asarray(msg.k_q_nm_per_rad, float)


def setpoint(msg, t_ns: int, channel: str = channels.SETPOINT) -> Mirror:
    n = msg.num_joints
    m = {"timestamp": stamp(t_ns), "sequence": msg.sequence, "sender": msg.sender,
         "name": list(JOINT_NAMES[:n]), "q_d_rad": finite_list(msg.q_d_rad),
         "k_q_nm_per_rad": finite_list(effective_stiffness(msg)), "stiffness_mode": msg.stiffness_mode,
         "alpha_nm_per_rad": _finite(msg.alpha_nm_per_rad),
         "interpolation_cycles": msg.interpolation_cycles}
    return _json_mirror(topic(channel, "setpoint"), SETPOINT_SCHEMA, m)


def ellipsoid(k_n_per_m, m_per_n_per_m: float = DEFAULT_ELLIPSOID_M_PER_N_PER_M):
    """Pose orientation (x, y, z, w) and full axis lengths [m] drawing a 3x3 stiffness matrix.

    The ellipsoid's axes are the eigenvectors of K; each semi-axis is its eigenvalue times the
    drawing scale (SpherePrimitive.size is the diameter). A non-finite K gives None; negative
    eigenvalues (not positive definite) are drawn flat.
    """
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


def sdk_pose(p, q_xyzw):
    return fm.Pose(position=fm.Vector3(**dict(zip("xyz", map(float, p)))),
                   orientation=fm.Quaternion(**dict(zip("xyzw", map(float, q_xyzw)))))


def _object_pose(position_m, quat_wxyz):
    """(position, quaternion x y z w) of an object pose; non-finite parts become the identity."""
    p = np.asarray(position_m, float)
    wxyz = np.asarray(quat_wxyz, float)
    q = (wxyz[1], wxyz[2], wxyz[3], wxyz[0]) if np.all(np.isfinite(wxyz)) and np.linalg.norm(wxyz) > 0 \
        else (0.0, 0.0, 0.0, 1.0)
    return (p if np.all(np.isfinite(p)) else np.zeros(3)), q


def step_report(msg, t_ns: int, channel: str = channels.STEP,
                m_per_n_per_m: float = DEFAULT_ELLIPSOID_M_PER_N_PER_M) -> list[Mirror]:
    """The report's scalars, the three stiffness ellipsoids and the object pose estimate."""
    p, obj_q = _object_pose(msg.object_position_m, msg.object_quat_wxyz)
    entities, eig_current = [], []
    for name, k in (("initial", msg.kt_0_n_per_m), ("target", msg.kt_d_n_per_m), ("current", msg.kt_n_per_m)):
        e = ellipsoid(k, m_per_n_per_m)
        if e is None:
            continue
        quat, size, w = e
        if name == "current":
            eig_current = finite_list(w)
        entities.append(fm.SceneEntity(
            timestamp=_sdk_time(t_ns), frame_id=PALM_FRAME, id=f"kt_{name}",
            lifetime=fm.Duration(sec=0, nsec=0), frame_locked=False,
            metadata=[fm.KeyValuePair(key="eigenvalues_n_per_m", value=json.dumps(finite_list(w))),
                      fm.KeyValuePair(key="m_per_n_per_m", value=repr(m_per_n_per_m))],
            spheres=[fm.SpherePrimitive(pose=sdk_pose(p, quat), size=fm.Vector3(**dict(zip("xyz", map(float, size)))),
                                        color=fm.Color(**dict(zip("rgba", ELLIPSOID_COLORS[name]))))]))
    scalars = {"timestamp": stamp(t_ns), "experiment": msg.experiment, "iteration": msg.iteration,
               "accepted": bool(msg.accepted), "stop_reason": msg.stop_reason,
               **{k: _finite(getattr(msg, k)) for k in (
                   "theta1_deg", "theta2_deg", "beta", "ke", "alpha_nm_per_rad",
                   "alpha_commanded_nm_per_rad", "pcr", "cost")},
               "kt_eigenvalues_n_per_m": eig_current}
    return [_json_mirror(topic(channel, "step_report"), STEP_REPORT_SCHEMA, scalars),
            _sdk_mirror(topic(channel, "stiffness_ellipsoids"), fm.SceneUpdate(entities=entities)),
            _sdk_mirror(topic(channel, "object_pose"),
                        fm.PoseInFrame(timestamp=_sdk_time(t_ns), frame_id=PALM_FRAME, pose=sdk_pose(p, obj_q)))]


def message(type_short_name: str, msg, t_ns: int, channel: str) -> Mirror:
    """Every field of a project LCM message as JSON; STATE_* and FAULT_* values also by name."""
    cls = type(msg)
    m = {"timestamp": stamp(t_ns), **to_jsonable(msg)}
    states = constants(cls, "STATE_")
    if states:
        m["state_name"] = next((n for n, v in states if v == msg.state), f"unknown ({msg.state})")
    faults = constants(cls, "FAULT_")
    if faults:
        m["faults"] = [n for n, bit in faults if msg.fault_flags & bit]
    return _json_mirror(topic(channel, "message"), message_schema(type_short_name), m)


def sim_ground_truth(msg, t_ns: int, channel: str = channels.SIM_TRUTH) -> list[Mirror]:
    """The simulator's truth as JSON and its true object pose in the palm frame (beside the estimate)."""
    out = [message("lcmt_sim_ground_truth", msg, t_ns, channel)]
    if msg.has_object:
        p, q = _object_pose(msg.object_position_m, msg.object_quat_wxyz)
        out.append(_sdk_mirror(topic(channel, "object_pose"),
                               fm.PoseInFrame(timestamp=_sdk_time(t_ns), frame_id=PALM_FRAME, pose=sdk_pose(p, q))))
    return out


def hand_view(msg, t_ns: int, channel: str = channels.STATE) -> list[Mirror]:
    """The hand from its measured joint angles by the simulator's MuJoCo model (hand_scene): the
    foxglove.FrameTransforms of every body from its parent, rooted at frame palm. Nothing for
    non-finite angles."""
    tfs = hand_scene.frame_transforms(msg.q_rad, t_ns)
    return [] if tfs is None else [_sdk_mirror(topic(channel, "hand_frames"), tfs)]


def hand_model(t_ns: int, channel: str = channels.STATE) -> Mirror:
    """The foxglove.SceneUpdate of the hand's meshes (embedded glTF), locked to hand_view's frames;
    latched: it lasts until replaced."""
    return _sdk_mirror(topic(channel, "hand"), hand_scene.hand_model(t_ns), latched=True)


def signed_setpoint(msg, t_ns: int, channel: str) -> list[Mirror]:
    """The setpoint inside an authenticated envelope (the MAC is the firmware's business)."""
    return [setpoint(lcmt_allegro_setpoint.decode(bytes(msg.payload)), t_ns, channel)]


# type short name -> converter(decoded, t_ns, channel) -> list[Mirror]; other project types get `message`
CONVERTERS = {
    "lcmt_allegro_state": lambda m, t, c: [joint_state(m, t, c)],
    "lcmt_allegro_setpoint": lambda m, t, c: [setpoint(m, t, c)],
    "lcmt_signed_setpoint": signed_setpoint,
    "lcmt_cdscms_step_report": step_report,
    "lcmt_sim_ground_truth": sim_ground_truth,
}


def is_mirrored(type_short_name: str) -> bool:
    return type_short_name not in NOT_MIRRORED


def mirrors_for(type_short_name: str, decoded, t_ns: int, channel: str,
                m_per_n_per_m: float = DEFAULT_ELLIPSOID_M_PER_N_PER_M) -> list[Mirror]:
    if type_short_name in NOT_MIRRORED:
        return []
    if type_short_name == "lcmt_cdscms_step_report":
        return step_report(decoded, t_ns, channel, m_per_n_per_m)
    f = CONVERTERS.get(type_short_name)
    return f(decoded, t_ns, channel) if f else [message(type_short_name, decoded, t_ns, channel)]


def encode(message: dict) -> bytes:
    return json.dumps(message, separators=(",", ":"), allow_nan=False).encode()
