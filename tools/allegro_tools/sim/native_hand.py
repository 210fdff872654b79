"""The simulated hand and allegro-fw's own control core in one process, behind HandLink's methods,
for repeated closed-loop runs outside the rig (the ablation statistics, issue 6).

Same physics as allegro-sim (HandPhysics, the catalogue object, the solved
fingertip grasp, the encoder quantisation, the drop threshold) and the firmware's control cycle
itself (firmware/src/controller.h Step through the allegro_core_py bindings: state machine,
setpoint validation and ramp, impedance law, gravity, torque limits, PWM). What the rig adds on
top - CAN frames, LCM, two processes - is transport, not control. One `poll` = one 3 ms control
cycle of hand time: encoders -> firmware cycle -> PWM / pwm_per_nm held over the period's physics
steps. The hand's clock runs only in `poll`, so a run is deterministic for its seed.

Dropped: once released, the object has moved more than allegro-sim's drop threshold (30 mm)
relative to the grasping fingertips - allegro-sim's own DropMonitor (drop.py),
so the native runs and the rig judge a run the same way."""
from __future__ import annotations

from dataclasses import dataclass

import allegro_core_py
import numpy as np
from allegro_protocol.scaling import RAD_PER_COUNT
from cdscms.hand_link import FwStatus, HandState

from .drop import DropMonitor, grasp_points_m
from .encoder import quantise
from .grasp import placement
from .physics import HandPhysics, PhysicsConfig
from .scene import object_from_args
from .simulator import SimConfig

NS_PER_MS = 1_000_000


@dataclass(frozen=True)
class NativeHandConfig:
    object_name: str                       # allegro-sim catalogue object (apple, cube, orange, crackers)
    gravity_palm_m_per_s2: tuple           # the experiment's gravity in the palm frame
    seed: int = 0                          # encoder noise and placement jitter
    encoder_noise_counts: float = 1.0      # standard deviation [counts] (1 count = 8.9e-5 rad)
    placement_jitter_m: float = 3e-4       # object position perturbation at start (uniform per axis)
    steps_per_ms: int = 1                  # physics steps per ms (allegro-sim's default)
    grasp_posture_rad: tuple | None = None # the grasp is solved near this posture (allegro-sim --grasp-posture-rad)


class NativeHand:
    """HandLink's interface (poll, status, send_setpoint, send_command, release_sim_object,
    publish_report, close) over the in-process simulated hand and firmware core."""

    def __init__(self, config: NativeHandConfig, fw_config_text: str, fw_base_dir: str):
        self.cfg = config
        self._core = allegro_core_py
        self.fw = allegro_core_py.Controller.from_text(fw_config_text, fw_base_dir)
        pcfg = PhysicsConfig(steps_per_ms=config.steps_per_ms,
                             gravity_palm_m_per_s2=tuple(float(x) for x in config.gravity_palm_m_per_s2))
        self.physics = HandPhysics(pcfg, object_from_args(config.object_name))
        g = placement(self.physics, posture_rad=config.grasp_posture_rad)
        rng = np.random.default_rng([config.seed, 2])
        self._noise_rng = np.random.default_rng([config.seed, 0])
        self.object_home_m = g.object_pos_m + rng.uniform(-1, 1, 3) * config.placement_jitter_m
        self.physics.reset(g.q_rad, self.object_home_m, g.object_quat_wxyz)
        self.physics.hold_object(True)       # pinned until released, as allegro-sim's start-up
        self.physics.hold_joints(True)       # ... and the fingers until the first Servo ON
        self._grasp_points = grasp_points_m
        self.drop = DropMonitor(SimConfig().drop_threshold_m)
        self.drop.reset(*grasp_points_m(self.physics))
        self._steps_per_cycle = round(self.fw.period_s * 1000) * config.steps_per_ms
        self._pwm = np.zeros(16)
        self._command = 0
        self._seq = 0
        self.cycle = 0
        self.max_object_distance_m = 0.0     # palm frame, from the grasp position
        self.status: FwStatus | None = None

    @property
    def time_s(self) -> float:
        return self.physics.time_ns * 1e-9

    def _encoders_rad(self) -> np.ndarray:
        noise = self.cfg.encoder_noise_counts if not self.physics.joints_held else 0.0
        return np.asarray(quantise(self.physics.q_rad(), noise, self._noise_rng), float) * RAD_PER_COUNT

    def object_distance_m(self) -> float:
        pos, _ = self.physics.object_pose()
        return float(np.linalg.norm(pos - self.object_home_m))

    @property
    def dropped(self) -> bool:
        return self.drop.dropped

    @property
    def max_object_slip_m(self) -> float:
        """Largest object motion relative to the grasping fingertips since the release [m]."""
        return self.drop.max_slip_m

    @property
    def drop_threshold_m(self) -> float:
        return self.drop.threshold_m

    def poll(self, timeout_s: float = 0.0) -> list[HandState]:
        """One control cycle of hand time (timeout_s is wall time for the LCM link: unused)."""
        q = self._encoders_rad()
        out = self.fw.step(q, self.physics.time_ns, self._command)
        self._command = 0
        if out["servo_on"]:
            self.physics.hold_joints(False)
        self._pwm = np.asarray(out["pwm"], float) if out["send_torque"] else np.zeros(16)
        tau = self._pwm / self.fw.pwm_per_nm
        for _ in range(self._steps_per_cycle):
            self.physics.step(tau)
        if not self.physics.object_held:
            self.max_object_distance_m = max(self.max_object_distance_m, self.object_distance_m())
            self.drop.update(*self._grasp_points(self.physics))
        self.status = FwStatus(state=self.fw.state, session=self.fw.session, fault_flags=self.fw.fault_flags,
                               fault_reason="",
                               setpoints_rejected=self.fw.setpoints_rejected,
                               last_reject_reason=self.fw.last_reject_reason,
                               setpoint_timeouts=self.fw.setpoint_timeouts)
        st = HandState(sequence=self.cycle, fw_state=self.fw.state, q_rad=q,
                       qdot_rad_per_s=np.asarray(self.fw.qdot_rad_per_s), q_ref_rad=np.asarray(self.fw.q_ref_rad),
                       setpoint_sequence=self._seq)
        self.cycle += 1
        return [st]

    def send_setpoint(self, session: int, q_rad, alpha_nm_per_rad: float, gamma, interpolation_cycles: int) -> int:
        self._seq += 1
        self.fw.submit_setpoint(session, self._seq, [float(x) for x in q_rad], float(alpha_nm_per_rad),
                                [float(x) for x in gamma], int(interpolation_cycles), self.physics.time_ns)
        return self._seq

    def send_command(self, command: int) -> None:
        self._command = int(command)

    def release_sim_object(self) -> None:
        self.physics.hold_object(False)

    def publish_report(self, encoded: bytes) -> None:
        pass                                   # no LCM here: the caller keeps the PlanSteps

    def close(self) -> None:
        pass
