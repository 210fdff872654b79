"""The simulated hand: device state machine + physics + encoders + fault injection, without I/O.

`SimHand` owns the hand's clock (`time_ns`, advanced only by `advance_to`, in whole physics steps),
so the same inputs at the same simulated times give the same outputs bit for bit (seeded noise and
fault decisions included) - whichever timing mode the shell (runner.py) drives it with.

Per physics step: the device's applied duty (servo state, torque timeout) / pwm_per_nm is the motor
torque, held over the step; at every whole millisecond the device's periodic reports due then are
produced from the encoder counts of that instant. Frames received at time t are processed at t and
apply from the next step. Outgoing frames pass the fault injector and wait in an outbox until
their release time (`take_outgoing`).

Determinism: encoder noise and fault decisions come from two generators seeded with `seed`; the
noise stream starts at the first Servo ON. Everything after the first Servo ON depends only on the
frames and their times relative to it.

Start-up: the hand is placed in its initial pose (the grasp of the object, or the vendor's home
posture) with its joints pinned until the first Servo ON - as if a person held it until the motors
engage. The object is pinned in the grasp until `object_hold_ms` after that first Servo ON (or
until a control message releases it), so the host has time to close the grasp.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np
from allegro_protocol.frame import Frame

from .device import NS_PER_MS, DeviceConfig, HandDevice
from .drop import DropMonitor, grasp_points_m
from .encoder import check_noise_counts, quantise
from .faults import FaultInjector, FaultState
from .experiment_scene import StatedPose
from .grasp import Q_NOMINAL, GraspPlacement, check_posture, placement
from .perturbation import Perturbation, encoder_offsets_rad, perturbed_object, perturbed_posture_rad
from .physics import JOINT_NAMES, NUM_JOINTS, Contact, HandPhysics, PhysicsConfig
from .scene import ObjectSpec

# Vendor home posture (the V4 ROS driver's initial_position.yaml) [deg], bus order.
HOME_DEG = (0, -10, 45, 45, 0, -10, 45, 45, 5, -5, 50, 45, 60, 25, 15, 45)
HOME_RAD = tuple(math.radians(d) for d in HOME_DEG)

OBJECT_NONE, OBJECT_RELEASE, OBJECT_HOLD = 0, 1, 2


@dataclass(frozen=True)
class SimConfig:
    device: DeviceConfig = field(default_factory=DeviceConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    object: ObjectSpec | None = None
    encoder_noise_counts: float = 0.0   # standard deviation [counts]; 0 = quantisation only
    seed: int = 0
    object_hold_ms: int = 500           # object pinned until this long after the first Servo ON; -1: until released
    drop_threshold_m: float = 0.03      # "dropped" once the object moved this far relative to the grasping fingertips (drop.py)
    q_initial_rad: tuple[float, ...] | None = None  # start posture without an object (default HOME_RAD)
    grasp_posture_rad: tuple[float, ...] | None = None  # with an object: solve the grasp near this posture (grasp.py)
    grasp_object_pose: StatedPose | None = None  # a box: the pose (orientation, faces) its grasp keeps (grasp.py)
    placement_jitter_m: float = 0.0     # the object's start position perturbed by up to this per axis (seeded)
    perturbation: Perturbation = field(default_factory=Perturbation)  # object, encoders, posture of this run (seeded)
    perturbation_seed: int | None = None  # the perturbation's draws from this seed (default: seed)

    def __post_init__(self) -> None:
        check_noise_counts(self.encoder_noise_counts)
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        if self.perturbation_seed is not None and not (isinstance(self.perturbation_seed, int) and self.perturbation_seed >= 0):
            raise ValueError(f"perturbation_seed must be an integer >= 0, got {self.perturbation_seed!r}")
        if not (isinstance(self.object_hold_ms, int) and self.object_hold_ms >= -1):
            raise ValueError(f"object_hold_ms must be an integer >= 0, or -1 (until released), got {self.object_hold_ms!r}")
        if not (math.isfinite(self.drop_threshold_m) and self.drop_threshold_m > 0):
            raise ValueError(f"drop_threshold_m must be finite and > 0, got {self.drop_threshold_m!r}")
        if self.grasp_posture_rad is not None:
            check_posture(self.grasp_posture_rad)
        if self.q_initial_rad is not None and len(self.q_initial_rad) != NUM_JOINTS:
            raise ValueError(f"q_initial_rad must have {NUM_JOINTS} values (bus order)")
        if self.physics.steps_per_ms < 1:
            raise ValueError("physics.steps_per_ms must be >= 1")
        if not (math.isfinite(self.placement_jitter_m) and 0.0 <= self.placement_jitter_m <= 0.005):
            raise ValueError(f"placement_jitter_m must be within [0, 0.005] m, got {self.placement_jitter_m!r}")


@dataclass(frozen=True)
class Control:
    """A validated control request (lcmt_sim_control): the complete fault state and test actions."""

    faults: FaultState = field(default_factory=FaultState)
    object_command: int = OBJECT_NONE
    tau_external_nm: tuple[float, ...] = (0.0,) * NUM_JOINTS

    def __post_init__(self) -> None:
        if self.object_command not in (OBJECT_NONE, OBJECT_RELEASE, OBJECT_HOLD):
            raise ValueError(f"object_command must be 0 (none), 1 (release) or 2 (hold), got {self.object_command!r}")
        t = self.tau_external_nm
        if len(t) != NUM_JOINTS or not all(math.isfinite(x) and abs(x) <= 1.0 for x in t):
            raise ValueError(f"tau_external_nm must be {NUM_JOINTS} finite torques within +-1 Nm")


@dataclass(frozen=True)
class GroundTruth:
    sim_time_ns: int
    servo_on: bool
    status_bits: int
    q_rad: np.ndarray
    qdot_rad_per_s: np.ndarray
    pwm_applied: list[int]
    tau_applied_nm: np.ndarray
    tau_external_nm: np.ndarray
    tau_gravity_nm: np.ndarray
    has_object: bool
    object_name: str
    object_held: bool
    dropped: bool                      # latched: slipped out of the grasp by > drop threshold (drop.py)
    object_distance_m: float           # from the initial grasp position, palm frame [m]
    object_slip_m: float               # relative to the grasping fingertips [m] (drop.py)
    object_position_m: np.ndarray
    object_quat_wxyz: np.ndarray
    object_velocity_m_per_s: np.ndarray
    object_angular_velocity_rad_per_s: np.ndarray
    contacts: list[Contact]


class SimHand:
    """See the module docstring. Not thread-safe: one shell drives it."""

    def __init__(self, cfg: SimConfig = SimConfig()) -> None:
        self.cfg = cfg
        # Separate streams, so that fault decisions never shift the encoder noise. The noise stream
        # starts at the first Servo ON: before it the hand is pinned and reports its exact pose, so
        # a run does not depend on how many cycles the host's start-up took.
        self._noise_rng: np.random.Generator | None = None
        # the run's own object and encoder offsets, from a stream of their own
        vary = np.random.default_rng([cfg.seed if cfg.perturbation_seed is None else cfg.perturbation_seed, 3])
        self.object = (perturbed_object(cfg.object, cfg.perturbation, vary)
                       if cfg.object is not None and cfg.perturbation.any else cfg.object)
        self.encoder_offset_rad = encoder_offsets_rad(cfg.perturbation, vary)
        self.physics = HandPhysics(cfg.physics, self.object)
        # the posture the hand starts from (with an object: the one its grasp is solved near)
        posture = cfg.grasp_posture_rad if cfg.object is not None else (cfg.q_initial_rad or HOME_RAD)
        self.posture_shift_rad = np.zeros(NUM_JOINTS)      # the perturbation's change of it
        if cfg.perturbation.initial_posture_rad > 0:
            m = self.physics.model
            lo, hi = m.jnt_range[[m.joint(n).id for n in JOINT_NAMES]].T
            base = np.asarray(Q_NOMINAL if posture is None else posture, float)
            posture = tuple(perturbed_posture_rad(base, cfg.perturbation, vary, lo, hi))
            self.posture_shift_rad = np.asarray(posture) - base
        self.device = HandDevice(cfg.device)
        self.faults = FaultInjector(np.random.default_rng([cfg.seed, 1]))
        self.placement: GraspPlacement | None = None
        if cfg.object is not None:
            self.placement = placement(self.physics, posture_rad=posture, stated_pose=cfg.grasp_object_pose)
            # its own stream: the jitter never shifts the encoder noise or the fault decisions
            jitter = np.random.default_rng([cfg.seed, 2]).uniform(-1, 1, 3) * cfg.placement_jitter_m
            self._object_home = self.placement.object_pos_m + jitter
            self.physics.reset(self.placement.q_rad, self._object_home, self.placement.object_quat_wxyz)
            self.physics.hold_object(True)
        else:
            self.physics.reset(np.array(posture))
            self._object_home = np.zeros(3)
        self.physics.hold_joints(True)
        self.tau_external_nm = np.zeros(NUM_JOINTS)
        self.drop = DropMonitor(cfg.drop_threshold_m)
        if self.physics.has_object:
            self.drop.reset(*grasp_points_m(self.physics))
        self._first_servo_on_ns: int | None = None
        self._object_release_ns: int | None = None
        self._outbox: list[tuple[int, int, Frame]] = []
        self._outbox_seq = 0
        self.position_cycles = 0

    @property
    def dropped(self) -> bool:
        """Latched: the released object slipped out of the grasp (drop.py)."""
        return self.drop.dropped

    @property
    def object_home_m(self) -> np.ndarray:
        """Where the object started (palm frame) [m]; ground truth's object_distance_m is from here."""
        return self._object_home.copy()

    def object_distance_m(self) -> float:
        """How far the object is from object_home_m (palm frame) [m]; 0 without an object."""
        if not self.physics.has_object:
            return 0.0
        pos, _ = self.physics.object_pose()
        return float(np.linalg.norm(pos - self._object_home))

    # --- clock ---------------------------------------------------------------------------------
    @property
    def time_ns(self) -> int:
        return self.physics.time_ns

    @property
    def step_ns(self) -> int:
        return self.cfg.physics.timestep_ns

    def _counts(self) -> list[int]:
        q = self.physics.q_rad() + self.encoder_offset_rad     # what the encoders read: calibration offset too
        if self._noise_rng is None:
            return quantise(q)
        return quantise(q, self.cfg.encoder_noise_counts, self._noise_rng)

    # --- input ---------------------------------------------------------------------------------
    def handle_frame(self, frame: Frame) -> None:
        """A frame from the bus, at the current time; replies go to the outbox."""
        now = self.time_ns
        replies = self.device.receive(frame, now, self._counts)
        if self.device.servo_on and self._first_servo_on_ns is None:
            self._first_servo_on_ns = now
            self._noise_rng = np.random.default_rng([self.cfg.seed, 0])
            self.physics.hold_joints(False)
            if self.physics.object_held and self.cfg.object_hold_ms >= 0:
                self._object_release_ns = now + self.cfg.object_hold_ms * NS_PER_MS
        self._queue(replies, now, position_report=False)

    def apply_control(self, control: Control) -> None:
        self.faults.state = control.faults
        self.device.stop_streaming = control.faults.stop_streaming
        self.device.fault_status_bits = control.faults.status_bits
        self.tau_external_nm = np.array(control.tau_external_nm, dtype=float)
        if control.object_command == OBJECT_RELEASE:
            self.physics.hold_object(False)
            self._object_release_ns = None
        elif control.object_command == OBJECT_HOLD:
            self.physics.hold_object(True)
            self._object_release_ns = None

    # --- time ----------------------------------------------------------------------------------
    def advance_to(self, t_ns: int) -> None:
        """Step the physics until the clock reaches `t_ns` (whole steps; never backwards)."""
        while self.time_ns < t_ns:
            self._step()

    def _step(self) -> None:
        tau = np.asarray(self.device.applied_tau_nm(self.time_ns))
        self.physics.step(tau, self.tau_external_nm)
        now = self.time_ns
        if self._object_release_ns is not None and now >= self._object_release_ns:
            self.physics.hold_object(False)
            self._object_release_ns = None
        if self.physics.has_object and not self.physics.object_held:
            self.drop.update(*grasp_points_m(self.physics))
        if now % NS_PER_MS == 0:
            frames = self.device.poll(now, self._counts)
            if frames:
                position = any(f.can_id >> 2 in range(0x20, 0x24) for f in frames)
                self.position_cycles += position
                self._queue(frames, now, position_report=position)
            if self.faults.state.flood_frames_per_ms:
                for release, f in self.faults.flood(now, 1):
                    self._push(release, f)

    def next_report_ns(self) -> int | None:
        return self.device.next_due_ns()

    # --- output --------------------------------------------------------------------------------
    def _push(self, release_ns: int, frame: Frame) -> None:
        heapq.heappush(self._outbox, (release_ns, self._outbox_seq, frame))
        self._outbox_seq += 1

    def _queue(self, frames: list[Frame], now: int, position_report: bool) -> None:
        for release, f in self.faults.filter(frames, now, position_report):
            self._push(release, f)

    def take_outgoing(self) -> list[Frame]:
        """Frames whose release time has come (in order), removed from the outbox."""
        out = []
        while self._outbox and self._outbox[0][0] <= self.time_ns:
            out.append(heapq.heappop(self._outbox)[2])
        return out

    def ground_truth(self) -> GroundTruth:
        p = self.physics
        has = p.has_object
        pos, quat = p.object_pose() if has else (np.zeros(3), np.array([1.0, 0, 0, 0]))
        lin, ang = p.object_velocity() if has else (np.zeros(3), np.zeros(3))
        return GroundTruth(
            sim_time_ns=self.time_ns, servo_on=self.device.servo_on, status_bits=self.device.status_bits,
            q_rad=p.q_rad(), qdot_rad_per_s=p.qdot_rad_per_s(),
            pwm_applied=self.device.applied_pwm(self.time_ns), tau_applied_nm=p.tau_actuator_nm(),
            tau_external_nm=self.tau_external_nm.copy(), tau_gravity_nm=p.tau_gravity_nm(),
            has_object=has, object_name=self.cfg.object.name if has else "",
            object_held=p.object_held, dropped=self.dropped,
            object_distance_m=self.object_distance_m(),
            object_slip_m=self.drop.slip_m if has else 0.0,
            object_position_m=pos, object_quat_wxyz=quat, object_velocity_m_per_s=lin,
            object_angular_velocity_rad_per_s=ang, contacts=p.object_contacts())
