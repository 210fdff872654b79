"""The simulated hand and allegro-fw's own control core in one process, behind HandLink's methods,
for repeated closed-loop runs outside the rig (the ablation statistics).

The hand is allegro-sim's SimHand itself (device state machine, MuJoCo physics, the catalogue
object or an experiment file's in its solved grasp, encoder quantisation and noise, the drop test), and the controller is
the firmware's control cycle itself (firmware/src/core/controller.h Step through the allegro_core_py
bindings: state machine, setpoint validation and ramp, impedance law, gravity, torque limits,
PWM). The two speak the V4's CAN frames through the protocol's codec, as allegro-fw and the hand
do on the bus: the start-up requests, the periodic position reports, servo on/off and the four
torque frames of every cycle. What the rig adds on top - SocketCAN, LCM, two processes - is
transport, not control. One `poll` = one 3 ms position cycle of hand time; the hand's clock runs
only in `poll`, so a run is deterministic for its seed."""
from __future__ import annotations

from dataclasses import dataclass, field

import allegro_core_py
import numpy as np
from allegro_protocol import codec
from allegro_protocol.scaling import RAD_PER_COUNT
from cdscms.hand_link import FwStatus, HandState

from .experiment_scene import StatedPose
from .perturbation import Perturbation
from .physics import NUM_JOINTS, PhysicsConfig
from .scene import ObjectSpec, object_from_args
from .simulator import OBJECT_RELEASE, Control, SimConfig, SimHand

NS_PER_MS = 1_000_000


@dataclass(frozen=True)
class NativeHandConfig:
    object: str | ObjectSpec               # a catalogue object's name (apple, cube, orange, crackers) or any
                                           # object (an experiment file's: experiment_scene.py)
    gravity_palm_m_per_s2: tuple           # the experiment's gravity in the palm frame
    seed: int = 0                          # encoder noise and placement jitter
    encoder_noise_counts: float = 1.0      # standard deviation [counts] (1 count = 8.9e-5 rad)
    placement_jitter_m: float = 3e-4       # object position perturbation at start (uniform per axis)
    steps_per_ms: int = 1                  # physics steps per ms (allegro-sim's default)
    grasp_posture_rad: tuple | None = None # the grasp is solved near this posture (allegro-sim --grasp-posture-rad)
    grasp_object_pose: StatedPose | None = None  # a box: the experiment file's pose, kept by the grasp
    perturbation: Perturbation = field(default_factory=Perturbation)  # this run's object and encoders (seeded)
    noslip_iterations: int = 0             # MuJoCo's noslip post-processor (PhysicsConfig.noslip_iterations)


class NativeHand:
    """HandLink's interface (poll, status, send_setpoint, send_command, release_sim_object,
    publish_report, close) over an in-process SimHand driven by the firmware core over CAN frames."""

    def __init__(self, config: NativeHandConfig, fw_config_text: str, fw_base_dir: str):
        self.cfg = config
        pcfg = PhysicsConfig(steps_per_ms=config.steps_per_ms,
                             gravity_palm_m_per_s2=tuple(float(x) for x in config.gravity_palm_m_per_s2),
                             noslip_iterations=config.noslip_iterations)
        # the object stays pinned until release_sim_object (object_hold_ms -1), as the demo's
        # start-up releases it only once the grasp is squeezed
        obj = object_from_args(config.object) if isinstance(config.object, str) else config.object
        sim = SimHand(SimConfig(physics=pcfg, object=obj,
                                encoder_noise_counts=config.encoder_noise_counts, seed=config.seed,
                                object_hold_ms=-1, grasp_posture_rad=config.grasp_posture_rad,
                                grasp_object_pose=config.grasp_object_pose,
                                placement_jitter_m=config.placement_jitter_m,
                                perturbation=config.perturbation))
        self._attach(sim, fw_config_text, fw_base_dir)

    @classmethod
    def over(cls, sim: SimHand, fw_config_text: str, fw_base_dir: str) -> NativeHand:
        """The firmware core driving a SimHand the caller configured (the simulator's own tests and
        benchmark: sim/reference_host.py)."""
        hand = cls.__new__(cls)
        hand.cfg = None
        hand._attach(sim, fw_config_text, fw_base_dir)
        return hand

    def _attach(self, sim: SimHand, fw_config_text: str, fw_base_dir: str) -> None:
        self.sim = sim
        self.fw = allegro_core_py.Controller.from_text(fw_config_text, fw_base_dir)
        period_ms = round(self.fw.period_s * 1000)
        # allegro-fw's start-up on the bus (hand_session.cc): servo off, identify, position period
        for frame in (codec.encode_servo_off(), codec.encode_request_information(), codec.encode_request_serial(),
                      codec.encode_set_period(period_ms)):
            self.sim.handle_frame(frame)
        self.sim.take_outgoing()
        self.physics = self.sim.physics
        self.object_home_m = self.sim.object_home_m
        self._command = 0
        self._seq = 0
        self.cycle = 0
        self.max_object_distance_m = 0.0     # palm frame, from the grasp position
        # the object's slip vector relative to the grasping fingertips (drop.py's slip_vector_m,
        # palm frame) at the end of every poll since the release [m]: how it moved over a stretch
        # of the run, e.g. the final hold
        self.slip_vector_history_m: list[np.ndarray] = []
        self.status: FwStatus | None = None

    @property
    def time_s(self) -> float:
        return self.sim.time_ns * 1e-9

    def object_distance_m(self) -> float:
        return self.sim.object_distance_m()

    @property
    def dropped(self) -> bool:
        return self.sim.dropped

    @property
    def max_object_slip_m(self) -> float:
        """Largest object motion relative to the grasping fingertips since the release [m]."""
        return self.sim.drop.max_slip_m

    @property
    def drop_threshold_m(self) -> float:
        return self.sim.drop.threshold_m

    def _measure(self) -> np.ndarray:
        """The joint angles of the position frames the hand sent this cycle [rad]."""
        q = np.full(NUM_JOINTS, np.nan)
        for frame in self.sim.take_outgoing():
            m = codec.decode(frame)
            if m.name == "position":
                q[4 * m.finger:4 * m.finger + 4] = np.asarray(m.counts, float) * RAD_PER_COUNT
        if np.any(np.isnan(q)):
            raise RuntimeError("the simulated hand missed a position report")
        return q

    def poll(self, timeout_s: float = 0.0) -> list[HandState]:
        """One position cycle of hand time (timeout_s is wall time for the LCM link: unused)."""
        sim = self.sim
        sim.advance_to(sim.next_report_ns())
        q = self._measure()
        out = self.fw.step(q, sim.time_ns, self._command)
        self._command = 0
        if out["servo_off"]:
            sim.handle_frame(codec.encode_servo_off())
        if out["servo_on"]:
            sim.handle_frame(codec.encode_servo_on())
        if out["send_torque"]:
            pwm = np.asarray(out["pwm"], int)
            for f in range(4):
                sim.handle_frame(codec.encode_torque(f, pwm[4 * f:4 * f + 4]))
        sim.take_outgoing()                  # no replies expected; torque frames are not answered
        if self.physics.has_object and not self.physics.object_held:
            self.max_object_distance_m = max(self.max_object_distance_m, self.object_distance_m())
            self.slip_vector_history_m.append(self.sim.drop.slip_vector_m)
        self.status = FwStatus(state=self.fw.state, session=self.fw.session, fault_flags=self.fw.fault_flags,
                               fault_reason="",
                               setpoints_rejected=self.fw.setpoints_rejected,
                               last_reject_reason=self.fw.last_reject_reason,
                               setpoint_timeouts=self.fw.setpoint_timeouts,
                               last_reject_code=self.fw.last_reject_code)
        st = HandState(sequence=self.cycle, fw_state=self.fw.state, q_rad=q,
                       qdot_rad_per_s=np.asarray(self.fw.qdot_rad_per_s), q_ref_rad=np.asarray(self.fw.q_ref_rad),
                       setpoint_sequence=self._seq)
        self.cycle += 1
        return [st]

    def send_setpoint(self, session: int, q_rad, alpha_nm_per_rad: float, gamma, interpolation_cycles: int) -> int:
        self._seq += 1
        self.fw.submit_setpoint(session, self._seq, [float(x) for x in q_rad], float(alpha_nm_per_rad),
                                [float(x) for x in gamma], int(interpolation_cycles), self.sim.time_ns)
        return self._seq

    def send_command(self, command: int) -> None:
        self._command = int(command)

    def release_sim_object(self) -> None:
        self.sim.apply_control(Control(object_command=OBJECT_RELEASE))

    def publish_report(self, encoded: bytes) -> None:
        pass                                   # no LCM here: the caller keeps the PlanSteps

    def close(self) -> None:
        pass
