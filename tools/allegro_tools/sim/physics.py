"""MuJoCo physics of the simulated Allegro Hand V4 (right hand), driven by joint torques.

The model is the menagerie `wonik_allegro/right_hand.xml` (copy in `models/`, BSD-2), edited in
memory with MjSpec:

* The palm is the world frame (palm body at the origin, identity orientation); "gravity for a
  configurable palm orientation" is therefore just the gravity vector expressed in the palm frame,
  `gravity_palm_m_per_s2` - the same quantity the firmware's gravity compensation is configured with.
* The 16 position actuators are replaced by motor (torque) actuators, ctrl = joint torque [Nm],
  limited to +-`max_torque_nm` (force range).
* Joint damping, Coulomb friction (frictionloss) and armature replace the menagerie's damping 0.1,
  see `JointDynamics` for the values and why.
* Fingertip sites at the tip-sphere centres (26.7 mm past j3, 42.3 mm for the thumb, from the V4
  URDF's chain), an optional free object, and a floor plane across the gravity direction so that a
  dropped object comes to rest instead of falling forever.

Time: the device's clock ticks in whole milliseconds (report periods are ms); one millisecond is
`steps_per_ms` MuJoCo steps (default 1: 1 ms, stable with the implicit damping and the armature).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from .scene import ObjectSpec

NUM_JOINTS = 16
JOINT_NAMES = tuple(f"{f}j{j}" for f in ("ff", "mf", "rf", "th") for j in range(4))  # bus order
FINGER_PREFIXES = ("ff", "mf", "rf", "th")  # bus order: index, middle, ring, thumb
TIP_OFFSET_M = {"ff": 0.0267, "mf": 0.0267, "rf": 0.0267, "th": 0.0423}
FINGERTIP_RADIUS_M = 0.012
OBJECT_BODY = "object"
FLOOR_GEOM = "floor"

# Named palm orientations -> gravity in the palm frame [m/s^2]. Palm frame (the V4 URDF's):
# +x palmar (the side the fingers flex to), +y towards the index, +z along the extended fingers.
GRAVITY_PRESETS: dict[str, tuple[float, float, float]] = {
    "palm-up": (-9.81, 0.0, 0.0),       # palm faces the sky (the menagerie scene's pose)
    "palm-down": (9.81, 0.0, 0.0),      # palm faces the floor: a released object falls away
    "fingers-up": (0.0, 0.0, -9.81),    # hand upright, fingers pointing to the sky
    "fingers-down": (0.0, 0.0, 9.81),
    "zero": (0.0, 0.0, 0.0),            # no gravity (isolates the controller from the model)
}


def default_model_path() -> Path:
    return Path(str(resources.files("allegro_tools.sim") / "models" / "wonik_allegro" / "right_hand.xml"))


@dataclass(frozen=True)
class JointDynamics:
    """Per-joint drive-train dynamics, the same for all 16 joints (the motors and gears are alike).

    The V4 has geared DC motors (1:369, 0.7 Nm max, MAN p.3) and no published dynamics; these are
    estimates from that drive train, documented so they can be argued with:

    * `armature_kg_m2` = 6e-4: reflected rotor inertia N^2 * J_rotor with N = 369 and
      J_rotor ~ 4.4e-9 kg m^2 (a 10 mm coreless DC motor). It dominates the link inertia
      (1e-6..1e-5 kg m^2) - which is why the real hand is stable under 333 Hz PD with the vendor's
      gains (up to 4000 PWM/rad = 3.3 Nm-eq/rad): without it a joint would be a ~90 Hz oscillator.
    * `damping_nm_s_per_rad` = 0.05: back-EMF braking of a voltage (PWM) driven motor plus gear
      viscous loss, chosen so that the per-joint PWM limits (0.24..0.56 Nm-eq) give no-load speeds
      of 5..11 rad/s, matching the ~10 rad/s the vendor's velocity-saturation controller assumes.
    * `frictionloss_nm` = 0.01: gearbox Coulomb friction, ~1.5 % of the 0.7 Nm motor maximum
      (a multi-stage high-ratio gear with low back-drivability); it gives a small, honest
      steady-state error under low stiffness instead of a frictionless ideal.
    """

    armature_kg_m2: float = 6e-4
    damping_nm_s_per_rad: float = 0.05
    frictionloss_nm: float = 0.01

    def __post_init__(self) -> None:
        for name in ("armature_kg_m2", "damping_nm_s_per_rad", "frictionloss_nm"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"JointDynamics.{name} must be finite and >= 0, got {v}")


@dataclass(frozen=True)
class PhysicsConfig:
    """Everything the physics needs; validated on construction."""

    steps_per_ms: int = 1
    gravity_palm_m_per_s2: tuple[float, float, float] = GRAVITY_PRESETS["palm-up"]
    joint: JointDynamics = field(default_factory=JointDynamics)
    max_torque_nm: float = 1.0          # full PWM duty (1200 counts at 1200 PWM/Nm): the drive's limit
    floor_distance_m: float = 0.25      # floor plane this far from the palm origin along gravity
    model_path: Path | None = None      # None: the packaged copy
    # MuJoCo's noslip post-processor (opt.noslip_iterations): its soft friction holds a tangential
    # load only while the contact slides, so a grasp held still creeps (planner/README.md, the
    # crackers ablation); N > 0 iterations remove that creep. 0: MuJoCo's default, as the tables ran
    noslip_iterations: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.steps_per_ms, int) and 1 <= self.steps_per_ms <= 20):
            raise ValueError(f"steps_per_ms must be an integer in 1..20, got {self.steps_per_ms}")
        g = self.gravity_palm_m_per_s2
        if len(g) != 3 or not all(math.isfinite(x) for x in g):
            raise ValueError(f"gravity_palm_m_per_s2 must be 3 finite numbers, got {g}")
        if not (math.isfinite(self.max_torque_nm) and self.max_torque_nm > 0):
            raise ValueError(f"max_torque_nm must be finite and > 0, got {self.max_torque_nm}")
        if not (isinstance(self.noslip_iterations, int) and 0 <= self.noslip_iterations <= 1000):
            raise ValueError(f"noslip_iterations must be an integer in 0..1000, got {self.noslip_iterations!r}")

    @property
    def timestep_ns(self) -> int:
        return 1_000_000 // self.steps_per_ms

    @property
    def timestep_s(self) -> float:
        return self.timestep_ns * 1e-9


def build_model(cfg: PhysicsConfig, obj: ObjectSpec | None = None) -> mujoco.MjModel:
    """Compile the edited hand model (see the module docstring) with an optional free object."""
    spec = mujoco.MjSpec.from_file(str(cfg.model_path or default_model_path()))
    spec.option.timestep = cfg.timestep_s
    spec.option.gravity = list(cfg.gravity_palm_m_per_s2)
    spec.option.noslip_iterations = cfg.noslip_iterations
    # implicitfast integrates the joint damping implicitly: stable at 1.5 ms with stiff PD gains.
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    palm = spec.body("palm")
    palm.pos = [0.0, 0.0, 0.0]
    palm.quat = [1.0, 0.0, 0.0, 0.0]
    for name in JOINT_NAMES:
        j = spec.joint(name)
        j.damping = [cfg.joint.damping_nm_s_per_rad, 0.0, 0.0]  # MuJoCo 4: linear term first
        j.frictionloss = cfg.joint.frictionloss_nm
        j.armature = cfg.joint.armature_kg_m2
    for act in list(spec.actuators):
        joint = act.target
        spec.delete(act)
        a = spec.add_actuator()
        a.name = f"motor_{joint}"
        a.target = joint
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.set_to_motor()
        a.ctrllimited = True
        a.ctrlrange = [-cfg.max_torque_nm, cfg.max_torque_nm]
        a.forcelimited = True
        a.forcerange = [-cfg.max_torque_nm, cfg.max_torque_nm]
    for f in FINGER_PREFIXES:
        s = spec.body(f"{f}_tip").add_site()
        s.name = f"{f}_tip"
        s.pos = [0.0, 0.0, TIP_OFFSET_M[f]]
        s.size = [FINGERTIP_RADIUS_M, 0, 0]
    g = np.asarray(cfg.gravity_palm_m_per_s2, dtype=float)
    gn = float(np.linalg.norm(g))
    if gn > 0 and cfg.floor_distance_m > 0:
        down = g / gn
        floor = spec.worldbody.add_geom()
        floor.name = FLOOR_GEOM
        floor.type = mujoco.mjtGeom.mjGEOM_PLANE
        floor.size = [0.5, 0.5, 0.01]
        floor.pos = list(cfg.floor_distance_m * down)
        floor.quat = list(_quat_z_to(-down))
    if obj is not None:
        body = spec.worldbody.add_body()
        body.name = OBJECT_BODY
        body.pos = [0.2, 0.0, 0.0]  # parked; place_object / reset puts it in the hand
        body.add_freejoint().name = "object_free"
        geom = body.add_geom()
        geom.name = "object_geom"
        if obj.shape == "sphere":
            geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
            geom.size = [obj.size_m[0], 0, 0]
        else:
            geom.type = mujoco.mjtGeom.mjGEOM_BOX
            geom.size = list(obj.size_m)
        geom.mass = obj.mass_kg
        geom.friction = [obj.friction, obj.torsional_friction_m, 0.0001]
        geom.condim = 4          # sliding + torsional friction
        geom.priority = 1        # the object's friction decides every contact it takes part in
        geom.rgba = [0.8, 0.3, 0.2, 1.0]
    return spec.compile()


def _quat_z_to(n: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) rotating +z onto the unit vector n."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, n))
    if c < -1 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    axis = np.cross(z, n)
    q = np.array([1.0 + c, *axis])
    return q / np.linalg.norm(q)


@dataclass(frozen=True)
class Contact:
    """One contact of the object, palm frame. `force_n` is the force the other body exerts on the
    object [N] (normal + friction); `finger` is 0..3 (bus order) for a hand link, -1 for the palm,
    -2 for the floor; `link` names the body: one of LINKS."""

    finger: int
    body: str
    pos_m: np.ndarray
    normal: np.ndarray     # unit, pointing from the other body into the object
    force_n: np.ndarray
    link: str = ""


# what can touch the object: a finger's links (the model's bodies ff_base .. ff_tip), the palm, the
# floor. The planner's grasp touches with the fingertip spheres ("tip") only.
LINKS = ("base", "proximal", "medial", "distal", "tip", "palm", "floor")


def link_of_body(body: str) -> str:
    """The LINKS name of a model body ("ff_medial" -> "medial", "palm", "floor"); ValueError if none."""
    if body in ("palm", FLOOR_GEOM):
        return body
    prefix, _, link = body.partition("_")
    if prefix in FINGER_PREFIXES and link in LINKS[:5]:
        return link
    raise ValueError(f"body {body!r} is not a hand link, the palm or the floor")


class HandPhysics:
    """The simulated hand's physical state: a compiled model + its data, stepped one MuJoCo step at a
    time with the joint torques held constant (zero-order hold, as the motor drivers do between
    torque frames). Joint arrays are in bus order (index, middle, ring, thumb; j0..j3)."""

    def __init__(self, cfg: PhysicsConfig, obj: ObjectSpec | None = None) -> None:
        self.cfg = cfg
        self.obj = obj
        self.model = build_model(cfg, obj)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.qpos_adr = np.array([m.jnt_qposadr[m.joint(n).id] for n in JOINT_NAMES])
        self.dof_adr = np.array([m.jnt_dofadr[m.joint(n).id] for n in JOINT_NAMES])
        self.actuator_ids = np.array([m.actuator(f"motor_{n}").id for n in JOINT_NAMES])
        self.has_object = obj is not None
        self.object_qpos_adr = self.object_dof_adr = self.object_body_id = self.object_geom_id = -1
        if self.has_object:
            jid = m.joint("object_free").id
            self.object_qpos_adr = int(m.jnt_qposadr[jid])
            self.object_dof_adr = int(m.jnt_dofadr[jid])
            self.object_body_id = m.body(OBJECT_BODY).id
            self.object_geom_id = m.geom("object_geom").id
        self.tip_site_ids = np.array([m.site(f"{f}_tip").id for f in FINGER_PREFIXES])
        self.tip_geom_ids = np.array([_collision_geom(m, f"{f}_tip") for f in FINGER_PREFIXES])
        self.floor_geom_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
        self._body_finger = np.full(m.nbody, -1, dtype=int)
        for b in range(m.nbody):
            name = m.body(b).name
            if name[:2] in FINGER_PREFIXES and name[2:3] == "_":
                self._body_finger[b] = FINGER_PREFIXES.index(name[:2])
        self._held_q: np.ndarray | None = None
        self._held_object: np.ndarray | None = None
        self._scratch = mujoco.MjData(m)
        self._force6 = np.zeros(6)
        self.steps = 0
        mujoco.mj_forward(m, self.data)

    # --- state ---------------------------------------------------------------------------------
    @property
    def time_ns(self) -> int:
        return self.steps * self.cfg.timestep_ns

    def reset(self, q_rad: np.ndarray, object_pos_m=None, object_quat_wxyz=None) -> None:
        """Joints at `q_rad` at rest, the object (if any) at the given pose at rest; time to 0."""
        q = _joint_vector(q_rad, "q_rad")
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.qpos_adr] = q
        if self.has_object:
            pos = np.zeros(3) + (object_pos_m if object_pos_m is not None else (0.2, 0.0, 0.0))
            quat = np.asarray(object_quat_wxyz if object_quat_wxyz is not None else (1.0, 0, 0, 0), float)
            a = self.object_qpos_adr
            self.data.qpos[a:a + 3] = pos
            self.data.qpos[a + 3:a + 7] = quat / np.linalg.norm(quat)
        self.steps = 0
        self._held_q = self._held_object = None
        mujoco.mj_forward(self.model, self.data)

    def hold_joints(self, hold: bool) -> None:
        """Pin the joints at their current angles (start-up: the hand is placed in its initial pose
        and kept there until the host engages the motors) or let them move."""
        self._held_q = self.data.qpos[self.qpos_adr].copy() if hold else None

    def hold_object(self, hold: bool) -> None:
        """Pin the object at its current pose (a person holding it in the grasp) or release it."""
        if not self.has_object:
            return
        a = self.object_qpos_adr
        self._held_object = self.data.qpos[a:a + 7].copy() if hold else None

    @property
    def joints_held(self) -> bool:
        return self._held_q is not None

    @property
    def object_held(self) -> bool:
        return self._held_object is not None

    def q_rad(self) -> np.ndarray:
        return self.data.qpos[self.qpos_adr].copy()

    def qdot_rad_per_s(self) -> np.ndarray:
        return self.data.qvel[self.dof_adr].copy()

    def tau_actuator_nm(self) -> np.ndarray:
        """Torque the motors actually applied in the last step (after the force range) [Nm]."""
        return self.data.qfrc_actuator[self.dof_adr].copy()

    def tau_gravity_nm(self, q_rad: np.ndarray | None = None) -> np.ndarray:
        """Joint torques that cancel gravity on the hand's own links at `q_rad` (default: the
        current angles) [Nm]: MuJoCo's bias force at zero velocity."""
        d = self._scratch
        d.qpos[:] = self.data.qpos
        if q_rad is not None:
            d.qpos[self.qpos_adr] = _joint_vector(q_rad, "q_rad")
        d.qvel[:] = 0.0
        mujoco.mj_forward(self.model, d)
        return d.qfrc_bias[self.dof_adr].copy()

    def tip_positions_m(self) -> np.ndarray:
        """Fingertip-sphere centres in the palm frame, rows in bus finger order [m]."""
        return self.data.site_xpos[self.tip_site_ids].copy()

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        a = self.object_qpos_adr
        return self.data.qpos[a:a + 3].copy(), self.data.qpos[a + 3:a + 7].copy()

    def object_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """Linear velocity [m/s] and angular velocity [rad/s] of the object, palm frame (MuJoCo's
        free-joint qvel: linear in the world frame, angular in the body frame, rotated here)."""
        a = self.object_dof_adr
        lin = self.data.qvel[a:a + 3].copy()
        rot = self.data.xmat[self.object_body_id].reshape(3, 3)
        return lin, rot @ self.data.qvel[a + 3:a + 6]

    def object_contacts(self) -> list[Contact]:
        """Every active contact of the object, with the force on the object (palm frame)."""
        out: list[Contact] = []
        if not self.has_object:
            return out
        m, d, og = self.model, self.data, self.object_geom_id
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            if og not in (g1, g2) or c.efc_address < 0:
                continue
            mujoco.mj_contactForce(m, d, i, self._force6)
            frame = c.frame.reshape(3, 3)           # rows: normal (from geom1 to geom2), tangents
            f_on_geom2 = frame.T @ self._force6[:3]  # force geom1 exerts on geom2, palm frame
            other = g1 if g2 == og else g2
            sign = 1.0 if g2 == og else -1.0
            body = int(m.geom_bodyid[other])
            finger = -2 if other == self.floor_geom_id else int(self._body_finger[body])
            name = m.body(body).name if other != self.floor_geom_id else FLOOR_GEOM
            out.append(Contact(finger, name, c.pos.copy(), sign * frame[0].copy(), sign * f_on_geom2,
                               link_of_body(name)))
        return out

    # --- stepping ------------------------------------------------------------------------------
    def step(self, tau_nm: np.ndarray, tau_external_nm: np.ndarray | None = None) -> None:
        """Advance one MuJoCo step with the motor torques `tau_nm` (clipped to the motor limit) and
        an optional external joint torque (a disturbance, as a hand pushing a finger) [Nm]."""
        self.data.ctrl[self.actuator_ids] = np.clip(tau_nm, -self.cfg.max_torque_nm, self.cfg.max_torque_nm)
        self.data.qfrc_applied[self.dof_adr] = 0.0 if tau_external_nm is None else tau_external_nm
        mujoco.mj_step(self.model, self.data)
        if self._held_q is not None:
            self.data.qpos[self.qpos_adr] = self._held_q
            self.data.qvel[self.dof_adr] = 0.0
        if self._held_object is not None:
            a, v = self.object_qpos_adr, self.object_dof_adr
            self.data.qpos[a:a + 7] = self._held_object
            self.data.qvel[v:v + 6] = 0.0
        if self._held_q is not None or self._held_object is not None:
            mujoco.mj_forward(self.model, self.data)  # keep derived quantities consistent with the pin
        self.steps += 1


def _collision_geom(m: mujoco.MjModel, body: str) -> int:
    bid = m.body(body).id
    for g in range(m.ngeom):
        if m.geom_bodyid[g] == bid and m.geom_contype[g]:
            return g
    raise ValueError(f"model has no collision geom in body {body!r}")


def _joint_vector(x, what: str) -> np.ndarray:
    v = np.asarray(x, dtype=float).reshape(-1)
    if v.shape != (NUM_JOINTS,):
        raise ValueError(f"{what} must have {NUM_JOINTS} values (bus order), got {v.shape[0]}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{what} must be finite, got {v}")
    return v
