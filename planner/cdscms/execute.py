"""`cdscms execute`: the CDS/CMS optimisation closed loop with the hand (issue 6, paper IV-B).

    wait for allegro-fw's state -> arm -> read the encoders -> stabilised initial grasp (iteration
    0) -> for each accepted step: 5-waypoint linear trajectory of (q_r, alpha) -> wait until the
    hand has settled -> step report -> ... -> hold the final grasp -> HOLD.

Timing is counted in control cycles of the firmware's state stream (one lcmt_allegro_state per
cycle), so the same run works in real time on the robot PC and in lockstep with the simulated
hand in the slow emulated rig. The one wall-clock rule is the firmware's setpoint watchdog (50 ms
by default): while tracking, the active waypoint is re-sent every `resend_period_s`, also while
the optimiser computes the next step (it runs in a worker thread for that reason).

The executor never lets go by itself: on Ctrl-C, on an error and at the end it sends
COMMAND_HOLD, so the firmware holds the measured position with its safe stiffness; it never
disarms (a limp hand drops the object).

Its setpoints carry the firmware's arm session, read once after arming
(lcmt_allegro_status.session). An operator's hold or a re-arm starts a new session: the
firmware refuses this run's stream from then on, and the run ends with an error rather than
adopting the new session (only a new run may resume)."""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np
from allegro_lcm.lcmt_allegro_control import lcmt_allegro_control
from allegro_lcm.lcmt_allegro_status import lcmt_allegro_status
from allegro_lcm.lcmt_cdscms_step_report import lcmt_cdscms_step_report
from allegro_protocol.lcm_constants import names
from scipy.spatial.transform import Rotation

from .hand_link import FwStatus, HandState
from .settle import Settle, SettleConfig, SettleDetector
from .step_source import PlanStep, StepSource, Targets
from .trajectory import PAPER_STEPS, Waypoint, linear_trajectory, waypoint_cycles

# lcmt_allegro_status.STATE_* / lcmt_allegro_control.COMMAND_* (protocol/lcm)
STATE_INIT, STATE_IDLE, STATE_ARMED, STATE_TRACKING, STATE_HOLD, STATE_FAULT, STATE_SHUTDOWN = (
    lcmt_allegro_status.STATE_INIT, lcmt_allegro_status.STATE_IDLE, lcmt_allegro_status.STATE_ARMED,
    lcmt_allegro_status.STATE_TRACKING, lcmt_allegro_status.STATE_HOLD, lcmt_allegro_status.STATE_FAULT,
    lcmt_allegro_status.STATE_SHUTDOWN)
COMMAND_ARM, COMMAND_HOLD = lcmt_allegro_control.COMMAND_ARM, lcmt_allegro_control.COMMAND_HOLD
SESSION_NONE = lcmt_allegro_status.SESSION_NONE
STATE_NAMES = names(lcmt_allegro_status, "STATE_")


class ExecutionError(RuntimeError):
    """The run cannot go on (firmware fault, no firmware, setpoint rejected, no initial grasp)."""


@dataclass(frozen=True)
class ExecuteConfig:
    steps: int = PAPER_STEPS             # waypoints per accepted configuration
    step_dt_s: float = 0.1               # optimisation step dt: the trajectory spans it
    cycle_period_s: float = 0.003        # firmware control period (333 Hz)
    resend_period_s: float = 0.02        # wall time between re-sends (< the 50 ms watchdog)
    settle: SettleConfig = field(default_factory=SettleConfig)
    measure_cycles: int = 10             # encoder samples averaged for the initial grasp
    connect_timeout_s: float = 10.0      # wall time to wait for allegro-fw's first state
    arm_timeout_cycles: int = 333        # control cycles to wait for armed after COMMAND_ARM
    release_object: bool = False         # simulated hand: release the start-up hold after iteration 0
    release_after_cycles: int = 150      # ... this long after the initial grasp settled (the squeeze builds up)
    final_hold_cycles: int = 333         # keep the final grasp this long before the final report
    max_iterations: int | None = None    # stop after this many accepted steps (reduced runs)

    @property
    def waypoint_cycles(self) -> int:
        return waypoint_cycles(self.step_dt_s, self.steps, self.cycle_period_s)


def state_problem(state: HandState, status: FwStatus | None, tracking: bool) -> str | None:
    """Why the hand state ends the run, or None. `tracking`: we have sent setpoints."""
    s = state.fw_state
    if s == STATE_FAULT:
        reason = status.fault_reason if status is not None and status.fault_reason else "see allegro-fw status"
        return f"allegro-fw is in fault ({reason}); clear it with the operator tool after checking the hand"
    if s == STATE_SHUTDOWN:
        return "allegro-fw is shutting down"
    if tracking and s in (STATE_IDLE, STATE_INIT):
        return f"allegro-fw went {STATE_NAMES[s]} while the planner was commanding it (disarmed by someone else?)"
    if not (np.all(np.isfinite(state.q_rad)) and np.all(np.isfinite(state.qdot_rad_per_s))):
        return "allegro-fw reports non-finite joint angles or velocities"
    return None


def rejection_is_benign(code: int) -> bool:
    """A re-send overtaken by a newer setpoint (UDP multicast may reorder datagrams sent from
    different CPUs) is dropped by the firmware as stale (lcmt_allegro_status.REJECT_STALE_SEQUENCE);
    the newer one is in force, so this is not an error. Any other rejection means a setpoint the
    firmware refused to follow. Decided on the status' code, never on its text."""
    return code == lcmt_allegro_status.REJECT_STALE_SEQUENCE


def step_report_message(experiment: str, step: PlanStep, targets: Targets, accepted: bool,
                        stop_reason: str, utime: int):
    """lcmt_cdscms_step_report of one iteration."""

    m = lcmt_cdscms_step_report()
    m.utime, m.experiment, m.iteration = utime, experiment, int(step.iteration)
    m.accepted, m.stop_reason = bool(accepted), stop_reason
    m.theta1_deg, m.theta2_deg, m.beta, m.ke = (float(step.theta1_deg), float(step.theta2_deg),
                                                float(step.beta), float(step.ke))
    m.alpha_nm_per_rad = float(step.alpha_nm_per_rad)
    m.alpha_commanded_nm_per_rad = float(step.alpha_commanded_nm_per_rad)
    m.pcr, m.cost = float(step.pcr), float(step.cost)
    m.kt_n_per_m = np.asarray(step.kt_n_per_m, float).tolist()
    m.kt_d_n_per_m = np.asarray(targets.kt_d_n_per_m, float).tolist()
    m.kt_0_n_per_m = np.asarray(targets.kt_0_n_per_m, float).tolist()
    pose = np.asarray(step.object_pose, float)
    m.object_position_m = pose[:3, 3].tolist()
    x, y, z, w = Rotation.from_matrix(pose[:3, :3]).as_quat()
    m.object_quat_wxyz = [float(w), float(x), float(y), float(z)]
    m.num_joints = len(step.q_r_rad)
    m.q_r_rad = [float(x) for x in step.q_r_rad]
    return m


@dataclass
class RunResult:
    steps: list = field(default_factory=list)      # PlanStep per commanded iteration (0 = initial)
    stop_reason: str = ""
    settle_timeouts: int = 0
    watchdog_holds: int = 0                        # times the firmware fell back to hold
    stale_rejects: int = 0                         # re-sends the firmware dropped as overtaken
    compute_s: float = 0.0                         # wall time spent planning (steps, stabilisation)
    q_measured_initial: np.ndarray | None = None


class Executor:
    """Drives one experiment on the hand through `link` (a HandLink or anything with its methods)."""

    def __init__(self, link, source: StepSource, experiment: str, config: ExecuteConfig = ExecuteConfig(),
                 log=lambda msg: None, clock=time.monotonic):
        self.link, self.source, self.experiment, self.cfg = link, source, experiment, config
        self.log, self.clock = log, clock
        self.result = RunResult()
        self._tracking = False
        self._wp: Waypoint | None = None      # the waypoint being commanded
        self._wp_cycles = 1                   # its ramp length
        self._wp_first_cycle: int | None = None
        self._last_send = -1e9
        self._cycle = None                    # latest state sequence
        self._last_state: HandState | None = None
        self._rejects_before: int | None = None   # firmware's reject counter when we started
        self._session = SESSION_NONE          # the arm session this run streams in

    # ---- the shell's one loop: handle states, keep the setpoint fresh --------------------------
    def _pump(self, timeout_s: float) -> list[HandState]:
        states = self.link.poll(timeout_s)
        for st in states:
            problem = state_problem(st, self.link.status, self._tracking)
            if problem:
                raise ExecutionError(problem)
            if self._tracking and st.fw_state == STATE_HOLD and (
                    self._last_state is None or self._last_state.fw_state != STATE_HOLD):
                self.result.watchdog_holds += 1
                self.log("warning: allegro-fw's setpoint watchdog engaged hold; re-sending the setpoint")
            self._last_state, self._cycle = st, st.sequence
        st = self.link.status
        if st is not None and self._tracking and st.session != self._session:
            raise ExecutionError(f"allegro-fw's arm session changed ({self._session:#x} -> {st.session:#x}): the "
                                 "operator held or re-armed the hand, so this run's setpoints are refused; start a "
                                 "new run to continue")
        if st is not None and self._rejects_before is not None and st.setpoints_rejected > self._rejects_before:
            if not rejection_is_benign(st.last_reject_code):
                raise ExecutionError(f"allegro-fw rejected a setpoint: {st.last_reject_reason}")
            self.result.stale_rejects += st.setpoints_rejected - self._rejects_before
            self._rejects_before = st.setpoints_rejected
        if self._wp is not None and self.clock() - self._last_send >= self.cfg.resend_period_s:
            self._send()
        return states

    def _send(self) -> None:
        # A re-send must not restart the ramp: ask only for the cycles that remain of it.
        remaining = self._wp_cycles
        if self._wp_first_cycle is not None and self._cycle is not None:
            remaining = max(1, self._wp_cycles - (self._cycle - self._wp_first_cycle))
        elif self._cycle is not None:
            self._wp_first_cycle = self._cycle
        self.link.send_setpoint(self._session, self._wp.q_rad, self._wp.alpha_nm_per_rad, self.source.targets.gamma,
                                remaining)
        self._last_send = self.clock()
        self._tracking = True

    def _command(self, wp: Waypoint, cycles: int) -> None:
        self._wp, self._wp_cycles, self._wp_first_cycle = wp, cycles, None
        self._send()

    def _wait_cycles(self, n: int) -> None:
        start = self._cycle
        while start is None or self._cycle - start < n:
            self._pump(self.cfg.resend_period_s / 2)
            if start is None:
                start = self._cycle

    def _settle(self, q_target) -> Settle:
        det = SettleDetector(q_target, self.cfg.settle)
        while True:
            for st in self._pump(self.cfg.resend_period_s / 2):
                if det.update(st.sequence, st.q_rad, st.qdot_rad_per_s, st.q_ref_rad) is not Settle.WAITING:
                    if det.status is Settle.TIMEOUT:
                        self.result.settle_timeouts += 1
                        self.log(f"warning: the hand did not settle within {self.cfg.settle.timeout_cycles} cycles")
                    return det.status

    def _move(self, q_from, a_from, step: PlanStep) -> None:
        # The first move starts at the measured angles, and a joint held against its mechanical
        # stop can read a little beyond its limit (an encoder offset): the trajectory starts from
        # the nearest angle in the range, so no waypoint leaves it (the targets are within it).
        t = self.source.targets
        if t is not None and t.q_lower_rad is not None:
            q_from = np.clip(q_from, t.q_lower_rad, t.q_upper_rad)
        for wp in linear_trajectory(q_from, a_from, step.q_r_rad, step.alpha_commanded_nm_per_rad, self.cfg.steps):
            self._command(wp, self.cfg.waypoint_cycles)
            self._wait_cycles(self.cfg.waypoint_cycles)
        self._settle(step.q_r_rad)

    def _measured_q(self) -> np.ndarray:
        qs = []
        while len(qs) < self.cfg.measure_cycles:
            qs.extend(s.q_rad for s in self._pump(self.cfg.resend_period_s))
        return np.mean(qs[:self.cfg.measure_cycles], axis=0)

    def _compute(self, fn, *args):
        """Run fn in a worker thread while the loop keeps the hand's setpoint fresh."""
        box: dict = {}

        def work():
            try:
                box["value"] = fn(*args)
            except BaseException as exc:  # re-raised in the loop's thread
                box["error"] = exc
        t = threading.Thread(target=work, name="cdscms-optimiser", daemon=True)
        t0 = self.clock()
        t.start()
        while t.is_alive():
            self._pump(self.cfg.resend_period_s / 2)
            t.join(0)
        self.result.compute_s += self.clock() - t0
        if "error" in box:
            raise box["error"]
        return box["value"]

    def _report(self, step: PlanStep, stop_reason: str = "") -> None:
        msg = step_report_message(self.experiment, step, self.source.targets, True, stop_reason,
                                  int(time.time() * 1e6))
        self.link.publish_report(msg.encode())

    # ---- the run -------------------------------------------------------------------------------
    def connect_and_arm(self) -> None:
        t0 = self.clock()
        while self._last_state is None or self.link.status is None:
            if self.clock() - t0 > self.cfg.connect_timeout_s:
                what = "state" if self._last_state is None else "status"
                raise ExecutionError(f"no hand {what} from allegro-fw within {self.cfg.connect_timeout_s:g} s "
                                     "(is allegro-fw running, on the same LCM URL?)")
            self._pump(0.1)
        self._rejects_before = self.link.status.setpoints_rejected
        s = self._last_state.fw_state
        if s in (STATE_IDLE, STATE_INIT):
            self.log("arming the hand")
            self.link.send_command(COMMAND_ARM)
            start = last_arm = self._cycle
            while self._last_state.fw_state not in (STATE_ARMED, STATE_TRACKING, STATE_HOLD):
                if self._cycle - start > self.cfg.arm_timeout_cycles:
                    raise ExecutionError(f"allegro-fw did not arm within {self.cfg.arm_timeout_cycles} cycles "
                                         f"(state {STATE_NAMES[self._last_state.fw_state]})")
                if self._cycle - last_arm >= 100:      # commands travel over UDP: ask again
                    self.link.send_command(COMMAND_ARM)
                    last_arm = self._cycle
                self._pump(0.05)
        # the session this run streams in: the firmware publishes its status at once on arming
        start = self._cycle
        while (self.link.status is None or self.link.status.session == SESSION_NONE
               or self.link.status.state not in (STATE_ARMED, STATE_TRACKING, STATE_HOLD)):
            if self._cycle - start > self.cfg.arm_timeout_cycles:
                raise ExecutionError(f"no allegro-fw status with an arm session within {self.cfg.arm_timeout_cycles} "
                                     "cycles after arming")
            self._pump(0.05)
        self._session = self.link.status.session

    def run(self) -> RunResult:
        cfg, res = self.cfg, self.result
        self.connect_and_arm()
        q_meas = self._measured_q()
        res.q_measured_initial = q_meas
        self.log("stabilising the measured grasp")
        step = self._compute(self.source.initial, q_meas)
        self._move(q_meas, step.alpha_commanded_nm_per_rad, step)
        if cfg.release_object:
            self._wait_cycles(cfg.release_after_cycles)
            self.link.release_sim_object()
            self.log("simulated object released")
            self._settle(step.q_r_rad)
        res.steps.append(step)
        self._report(step)
        self.log(_progress(step))
        while cfg.max_iterations is None or len(res.steps) - 1 < cfg.max_iterations:
            nxt = self._compute(self.source.next, self._last_state.q_rad)
            if nxt is None:
                break
            self._move(step.q_r_rad, step.alpha_commanded_nm_per_rad, nxt)
            step = nxt
            res.steps.append(step)
            self._report(step)
            self.log(_progress(step))
        res.stop_reason = self.source.stop_reason or (
            f"reduced run: {cfg.max_iterations} iterations" if cfg.max_iterations is not None else "done")
        self._wait_cycles(cfg.final_hold_cycles)
        self._report(step, res.stop_reason)
        return res

    def hold(self) -> None:
        """Leave the hand holding (firmware COMMAND_HOLD: a new session) and stop re-sending."""
        self._wp = None
        self._tracking = False
        self.link.send_command(COMMAND_HOLD)


def _progress(step: PlanStep) -> str:
    return (f"iteration {step.iteration:2d}: theta1 {step.theta1_deg:7.3f} deg  theta2 {step.theta2_deg:7.3f} deg"
            f"  beta {step.beta:8.3f}  alpha {step.alpha_nm_per_rad:5.3f} (commanded "
            f"{step.alpha_commanded_nm_per_rad:5.3f}) Nm/rad  PCR {step.pcr:.4g}")
