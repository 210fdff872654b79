"""Closed loop on vcan0: the firmware (allegro-fw) against the simulated hand (allegro-sim, lockstep),
setpoints and observations over cross-process LCM. Marker split: in the split rig (`allegro-rig
--split`) the firmware runs in the guest on vcan0 and the simulated hand natively on the hand's
slcan line; LCM then crosses the rig's network link, so the firmware runs in network mode and the
test signs its setpoints. Where the kernel has CAN everything runs natively.

Measured numbers (tracking errors, identified stiffness, run time) are printed (pytest -s shows
them) and asserted against the stated bounds below.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import lcm
import numpy as np
import pytest
from allegro_lcm import lcmt_sim_control
from allegro_lcm.lcmt_allegro_setpoint import lcmt_allegro_setpoint
from allegro_lcm.lcmt_allegro_state import lcmt_allegro_state
from allegro_lcm.lcmt_allegro_status import lcmt_allegro_status
from allegro_lcm.lcmt_sim_ground_truth import lcmt_sim_ground_truth
from allegro_lcm.lcmt_sim_status import lcmt_sim_status
from allegro_protocol import auth, channels
from allegro_protocol.signed_publish import SignedPublisher
from allegro_tools.rig.guest_agent import GuestProcess
from allegro_tools.sim import lcm_messages as lm
from allegro_tools.sim.faults import FaultState
from allegro_tools.sim.model_export import model_toml
from allegro_tools.sim.physics import GRAVITY_PRESETS, HandPhysics, PhysicsConfig
from allegro_tools.sim.simulator import HOME_RAD, Control

pytestmark = pytest.mark.split

ROOT = Path(__file__).resolve().parents[2]
FW = Path(os.environ.get("ALLEGRO_FW_BIN", ROOT / "build" / "firmware" / "allegro-fw"))
SPLIT = os.environ.get("ALLEGRO_RIG") == "split"
# the rig's (the split rig: ttl=1 across its tap link); the rig's conftest refuses udpm elsewhere
LCM_URL = os.environ.get("LCM_DEFAULT_URL", "udpm://239.255.76.67:7667?ttl=0") if SPLIT else "udpm://239.255.76.67:7667?ttl=0"
CAN = os.environ.get("ALLEGRO_RIG_CAN", "vcan0")                          # the firmware's
SIM_CAN = os.environ.get("ALLEGRO_RIG_CAN_HOST", CAN) if SPLIT else CAN    # the simulated hand's
HAND_ID = "sim-test"
PLANNER_KEY, OPERATOR_KEY = secrets.token_bytes(32), secrets.token_bytes(32)
STATE_ARMED, STATE_TRACKING, STATE_HOLD, STATE_FAULT = 2, 3, 4, 5
FAULT_ENCODER_TIMEOUT, FAULT_HAND_TEMPERATURE = 1, 8
HOLD_TOL_RAD = 0.02            # every joint within this of the setpoint with gravity compensation
STEP_OVERSHOOT = 0.05          # at most 5 % of the step
GRASP_JOINTS = [1, 2, 3, 5, 6, 7, 13, 14, 15]
TAU_DISTURBANCE_NM = 0.2       # applied to one joint to identify its stiffness
STIFFNESS_REL_TOL = 0.2        # identified joint stiffness within 20 % of the commanded k_q


class Observer:
    """Collects the firmware's state/status and the simulator's ground truth; publishes setpoints
    and simulator control messages."""

    def __init__(self):
        self.lc = lcm.LCM(LCM_URL)
        # network mode (the split rig): setpoints signed with the planner's key
        self.publisher = SignedPublisher(self.lc, auth.Signer(1, PLANNER_KEY, HAND_ID) if SPLIT else None)
        self.lock = threading.Lock()
        self.truth, self.status, self.state, self.sim_status = [], [], [], []
        for ch, t, sink in ((channels.SIM_TRUTH, lcmt_sim_ground_truth, self.truth),
                            (channels.SIM_STATUS, lcmt_sim_status, self.sim_status),
                            (channels.STATUS, lcmt_allegro_status, self.status),
                            (channels.STATE, lcmt_allegro_state, self.state)):
            self.lc.subscribe(ch, lambda c, d, t=t, sink=sink: self._add(sink, t.decode(d)))
        self._stop = False
        self._seq = int(time.time() * 1000)
        self._control_seq = 0
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _add(self, sink, msg):
        with self.lock:
            sink.append(msg)
            del sink[:-5000]

    def _run(self):
        while not self._stop:
            self.lc.handle_timeout(50)

    def close(self):
        self._stop = True
        self.thread.join(2)

    def forget_firmware(self):
        with self.lock:
            self.status.clear()
            self.state.clear()

    def last(self, sink):
        with self.lock:
            return sink[-1] if sink else None

    def wait(self, what, cond, timeout_s=300.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = self.last(getattr(self, what))
            if m is not None and cond(m):
                return m
            time.sleep(0.05)
        raise AssertionError(f"timed out waiting for {what}: last {self.last(getattr(self, what))}")

    def sim_time_ns(self):
        m = self.last(self.truth)
        return m.sim_time_ns if m else 0

    def wait_sim(self, seconds):
        """Wait until the simulated hand's clock advanced by `seconds`."""
        t0 = self.wait("truth", lambda m: True).sim_time_ns
        return self.wait("truth", lambda m: m.sim_time_ns >= t0 + seconds * 1e9)

    def truth_since(self, t_ns):
        with self.lock:
            return [m for m in self.truth if m.sim_time_ns >= t_ns]

    def setpoint(self, q_d, k_q, interpolation_cycles=1):
        m = lcmt_allegro_setpoint()
        self._seq += 1
        m.utime, m.sequence, m.sender = int(time.time() * 1e6), self._seq, "closed-loop test"
        m.session = self.last(self.status).session  # a stream started after the arm
        m.num_joints = 16
        m.q_d_rad = [float(x) for x in q_d]
        m.stiffness_mode = lcmt_allegro_setpoint.STIFFNESS_PER_JOINT
        m.k_q_nm_per_rad = [float(x) for x in np.broadcast_to(k_q, 16)]
        m.alpha_nm_per_rad = 0.0
        m.gamma = [0.0] * 16
        m.has_k_d = False
        m.k_d_nm_s_per_rad = [0.0] * 16
        m.interpolation_cycles = interpolation_cycles
        self.publisher.publish(channels.SETPOINT, m.encode())

    def control(self, **fields):
        obj = fields.pop("object_command", 0)
        tau = tuple(fields.pop("tau_external_nm", (0.0,) * 16))
        self._control_seq += 1
        msg = lm.control_message(Control(FaultState(**fields), obj, tau), self._control_seq, sender="closed-loop")
        self.lc.publish(lm.CHANNEL_CONTROL, msg.encode())


def write_config(tmp_path: Path, gravity, compensation=True, setpoint_timeout_ms=60000, name="fw.toml"):
    model = tmp_path / "sim.model.toml"
    if not model.exists():
        model.write_text(model_toml(HandPhysics(PhysicsConfig())))
    cfg = tmp_path / name
    g = ", ".join(f"{x:.6g}" for x in gravity)
    cfg.write_text(f"""format = "allegro-fw-config/1"
[hand]
model_file = "{model}"
palm_rpy_rad = [0.0, 0.0, 0.0]
gravity_world_m_per_s2 = [{g}]   # palm frame = world frame in the simulator
gravity_compensation = {"true" if compensation else "false"}
[bus]
cycle_deadline_us = 1000000      # lockstep in the emulated guest: cycles take tens of ms of wall time
startup_reply_timeout_ms = 5000
[watchdog]
setpoint_timeout_ms = {setpoint_timeout_ms}
encoder_timeout_cycles = 3
[lcm]
url = "{LCM_URL}"
""" + (_network_mode(tmp_path) if SPLIT else ""))
    return cfg


def _network_mode(folder: Path) -> str:
    """[auth] of a firmware reached across the split rig's network link: signed setpoints only."""
    keys = folder / "fw.keys"
    keys.write_text(f"{auth.format_key_line(1, PLANNER_KEY)}\n{auth.format_key_line(2, OPERATOR_KEY)}\n")
    keys.chmod(0o600)
    return (f'[auth]\nrequired = true\nkey_file = "{keys}"\ncommand_key_ids = [2]\nhand_id = "{HAND_ID}"\n'
            f"window_ms = {auth.MAX_WINDOW_US // 1000}\n")   # the emulated guest can fall behind


class Procs:
    """The test's processes: the simulated hand natively, the firmware in the split rig's guest
    (through its guest agent, output in a log on the shared folder) or natively."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.procs: list = []

    def start(self, cmd, **kw):
        p = subprocess.Popen([str(c) for c in cmd], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)
        self.procs.append(p)
        return p

    def start_firmware(self, cmd):
        if not SPLIT:
            return self.start(cmd)
        log = self.folder / f"fw-{len(self.procs)}.log"
        p = GuestProcess([str(c) for c in cmd], log, cwd=ROOT)
        p.log = log
        self.procs.append(p)
        return p

    def stop(self, p, timeout=60):
        p.send_signal(signal.SIGTERM)
        if isinstance(p, GuestProcess):
            p.wait(timeout)
            return p.returncode, p.log.read_text(errors="replace")
        out, _ = p.communicate(timeout=timeout)
        return p.returncode, out

    def close(self):
        for p in self.procs:
            if p.poll() is None:
                p.kill()
                p.wait(60)


@pytest.fixture
def rig(can_interface, lcm_url, request):
    if not FW.exists():
        pytest.fail(f"{FW} is missing: run `make build` first")
    # the firmware's configuration and log: in the work folder, which the split rig's guest shares
    folder = ROOT / "build" / "split-tests" / f"{request.node.name}-{os.getpid()}-{time.time_ns()}"
    folder.mkdir(parents=True)
    obs, procs = Observer(), Procs(folder)
    t0 = time.monotonic()
    yield obs, procs, folder
    st = obs.last(obs.sim_status)
    if st is not None:   # how the lockstep went: cycles that advanced without the firmware's torques
        print(f"\nsim: {st.cycles} cycles, {st.lockstep_waits_expired} lockstep waits expired, "
              f"{st.torque_frames} torque frames, {st.ignored} ignored; wall {time.monotonic() - t0:.0f} s")
    procs.close()
    obs.close()
    shutil.rmtree(folder, ignore_errors=True)


def start_sim(procs, obs, *args):
    p = procs.start([sys.executable, "-m", "allegro_tools.sim.cli", "--channel", SIM_CAN, "--lcm-url", LCM_URL,
                     "--lockstep", "--lockstep-wait-ms", "2000", "--truth-period-ms", "9", *args])
    obs.wait("truth", lambda m: True, timeout_s=240)
    return p


def start_fw(procs, obs, cfg):
    obs.forget_firmware()   # a previous firmware's last status must not count as this one's
    p = procs.start_firmware([FW, "--can", CAN, "--config", cfg, "--arm"])
    obs.wait("status", lambda m: m.state in (STATE_ARMED, STATE_TRACKING), timeout_s=120)
    return p


def joint_errors(obs, q_d, window_s=0.3):
    t_end = obs.sim_time_ns()
    recent = obs.truth_since(t_end - window_s * 1e9)
    q = np.array([m.q_rad for m in recent])
    return np.abs(q - np.asarray(q_d)).max(axis=0)


def test_hold_with_and_without_gravity_compensation(rig):
    obs, procs, tmp = rig
    t_wall = time.monotonic()
    gravity = GRAVITY_PRESETS["palm-up"]
    start_sim(procs, obs, "--palm", "palm-up")
    q_d = np.array(HOME_RAD)
    errors = {}
    for comp in (False, True):   # without first: the compensated run then starts from the sagged pose
        fw = start_fw(procs, obs, write_config(tmp, gravity, compensation=comp, name=f"fw-{comp}.toml"))
        obs.setpoint(q_d, 1.0, interpolation_cycles=50)
        obs.wait("status", lambda m: m.state == STATE_TRACKING)
        obs.wait_sim(0.8)
        errors[comp] = joint_errors(obs, q_d, window_s=0.2)
        rc, out = procs.stop(fw)
        assert rc == 0, out
        # safe state after SIGTERM, seen from the hand: servo off, zero duty
        end = obs.wait("truth", lambda m: not m.servo_on)
        assert list(end.pwm_applied) == [0] * 16
    print(f"\nhold, k_q 1 Nm/rad: max |q - q_d| with tau_g {errors[True].max():.4f} rad, "
          f"without {errors[False].max():.4f} rad; wall {time.monotonic() - t_wall:.0f} s")
    assert errors[True].max() < HOLD_TOL_RAD
    assert errors[False].max() > 2 * errors[True].max()


def test_step_response_and_identified_stiffness(rig):
    obs, procs, tmp = rig
    start_sim(procs, obs, "--palm", "zero")
    fw = start_fw(procs, obs, write_config(tmp, (0.0, 0.0, 0.0)))
    j = 2        # index medial joint
    q_d = np.array(HOME_RAD)
    results = {}
    for k_q in (1.0, 3.0):
        obs.setpoint(q_d, k_q, interpolation_cycles=20)
        obs.wait("status", lambda m: m.state == STATE_TRACKING)
        obs.wait_sim(0.3)
        step = 0.2
        q_step = q_d.copy()
        q_step[j] += step
        t0 = obs.sim_time_ns()
        obs.setpoint(q_step, k_q, interpolation_cycles=1)
        obs.wait_sim(0.4)
        q = np.array([m.q_rad[j] for m in obs.truth_since(t0)])
        overshoot = (q.max() - q_step[j]) / step
        final_err = abs(q[-10:].mean() - q_step[j])
        # stiffness: +-disturbance, difference of the two displacements (cancels friction's offset;
        # its hysteresis makes k_id ~ k_q * tau / (tau - 0.01 Nm), 5 % high at 0.2 Nm)
        disp = {}
        for sign in (1, -1):
            tau = [0.0] * 16
            tau[j] = sign * TAU_DISTURBANCE_NM
            obs.control(tau_external_nm=tau)
            obs.wait_sim(0.5)    # > 5 time constants (k_d + damping) / k_q of the slowest case
            disp[sign] = np.mean([m.q_rad[j] for m in obs.truth_since(obs.sim_time_ns() - 0.1e9)])
        obs.control()
        k_id = 2 * TAU_DISTURBANCE_NM / (disp[1] - disp[-1])
        results[k_q] = (overshoot, final_err, k_id)
        print(f"\nstep 0.2 rad, k_q {k_q}: overshoot {overshoot * 100:.1f} %, final error {final_err:.4f} rad, "
              f"identified stiffness {k_id:.2f} Nm/rad")
        assert overshoot < STEP_OVERSHOOT
        assert k_id == pytest.approx(k_q, rel=STIFFNESS_REL_TOL)
    assert results[3.0][2] > 2 * results[1.0][2]
    rc, out = procs.stop(fw)
    assert rc == 0, out


def test_grasp_holds_a_squeezed_sphere_and_drops_it_when_opened(rig):
    obs, procs, tmp = rig
    gravity = GRAVITY_PRESETS["palm-down"]
    start_sim(procs, obs, "--palm", "palm-down", "--object", "apple", "--object-hold-ms", "-1")
    fw = start_fw(procs, obs, write_config(tmp, gravity))
    q0 = np.array(obs.wait("state", lambda m: True).q_rad)
    q_in = q0.copy()
    q_in[GRASP_JOINTS] += 0.15            # reference inside the object
    obs.setpoint(q_in, 2.0, interpolation_cycles=50)
    obs.wait_sim(0.3)
    obs.control(object_command=lcmt_sim_control.OBJECT_RELEASE)         # release the start-up hold
    obs.wait_sim(1.0)
    held = obs.last(obs.truth)
    print(f"\ngrasp: after 1 s the apple is {held.object_distance_m * 1000:.1f} mm from its grasp position")
    assert not held.dropped and not held.object_held
    assert {0, 1, 3} <= set(held.contact_finger)
    q_open = q0.copy()
    q_open[GRASP_JOINTS] -= 0.3
    obs.setpoint(q_open, 2.0, interpolation_cycles=50)
    dropped = obs.wait("truth", lambda m: m.dropped, timeout_s=300)
    assert dropped.object_distance_m > 0.03
    rc, out = procs.stop(fw)
    assert rc == 0, out


def test_faults_end_in_the_safe_state(rig):
    obs, procs, tmp = rig
    start_sim(procs, obs, "--palm", "palm-up")
    cfg = write_config(tmp, GRAVITY_PRESETS["palm-up"], setpoint_timeout_ms=1500)
    fw = start_fw(procs, obs, cfg)
    q_d = np.array(HOME_RAD)
    # a planner streaming setpoints, then stopping: the firmware holds
    stop_planner = threading.Event()

    def planner():
        while not stop_planner.is_set():
            obs.setpoint(q_d, 1.0, interpolation_cycles=0)
            time.sleep(0.1)

    t = threading.Thread(target=planner, daemon=True)
    t.start()
    obs.wait("status", lambda m: m.state == STATE_TRACKING)
    stop_planner.set()
    t.join()
    obs.wait("status", lambda m: m.state == STATE_HOLD, timeout_s=60)
    # malformed and flooded traffic: counted, no fault
    before = obs.last(obs.status).frames_malformed
    obs.control(malformed_per_cycle=2, flood_frames_per_ms=1)
    obs.wait_sim(0.3)
    obs.control()
    st = obs.wait("status", lambda m: m.frames_malformed > before)
    assert st.state == STATE_HOLD and st.fault_flags == 0
    # the hand stops streaming: encoder timeout fault, the hand receives zero torque
    obs.control(stop_streaming=True)
    st = obs.wait("status", lambda m: m.state == STATE_FAULT, timeout_s=120)
    assert st.fault_flags & FAULT_ENCODER_TIMEOUT
    obs.control()
    obs.wait("truth", lambda m: list(m.pwm_applied) == [0] * 16, timeout_s=60)
    rc, out = procs.stop(fw)
    assert rc == 0, out
    # a temperature fault bit from the hand: fault, zero torque
    fw = start_fw(procs, obs, cfg)
    obs.control(status_bits=0x02)
    st = obs.wait("status", lambda m: m.state == STATE_FAULT, timeout_s=120)
    assert st.fault_flags & FAULT_HAND_TEMPERATURE
    obs.wait("truth", lambda m: list(m.pwm_applied) == [0] * 16, timeout_s=60)
    obs.control()
    # SIGTERM: zero torque, stream stopped, servo off
    rc, out = procs.stop(fw)
    assert rc == 0, out
    end = obs.wait("truth", lambda m: not m.servo_on, timeout_s=60)
    assert list(end.pwm_applied) == [0] * 16
