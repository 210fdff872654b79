"""The I/O shell (runner.py) natively: python-can's in-process virtual bus and LCM memq://, a host
thread speaking CAN frames through python-can like the firmware does."""

from __future__ import annotations

import socket
import threading
import uuid

import can
import lcm
import numpy as np
import pytest
from allegro_lcm.lcmt_sim_control import lcmt_sim_control
from allegro_lcm.lcmt_sim_ground_truth import lcmt_sim_ground_truth
from allegro_lcm.lcmt_sim_status import lcmt_sim_status
from allegro_protocol import codec
from allegro_protocol.errors import DecodeError
from allegro_protocol.pycan import from_can_message, to_can_message
from allegro_protocol.scaling import RAD_PER_COUNT
from allegro_tools.sim import lcm_messages as lm
from allegro_tools.sim.faults import FaultState
from allegro_tools.sim.physics import GRAVITY_PRESETS, PhysicsConfig
from allegro_tools.sim.runner import RunnerConfig, SimRunner
from allegro_tools.sim.scene import CATALOGUE
from allegro_tools.sim.simulator import Control, SimConfig, SimHand
from hypothesis import given, settings


class Host(threading.Thread):
    """R1's start-up, then per complete set of 4 position frames one set of 4 torque frames (PD,
    squeezing the grasp); stops the runner after `cycles` cycles."""

    def __init__(self, bus, runner, cycles, squeeze=0.15):
        super().__init__(daemon=True)
        self.bus, self.runner, self.cycles, self.squeeze = bus, runner, cycles, squeeze
        self.replies, self.q_log, self.error, self.undecodable = [], [], None, 0

    def send(self, frame):
        self.bus.send(to_can_message(frame))

    def recv_frame(self):
        msg = self.bus.recv(timeout=5.0)
        if msg is None:
            raise TimeoutError("no frame from the simulated hand within 5 s")
        try:
            return codec.decode(from_can_message(msg))
        except DecodeError:
            self.undecodable += 1
            return None

    def run(self):
        try:
            self.send(codec.encode_servo_off())
            self.send(codec.encode_request_information())
            self.replies.append(self.recv_frame())
            self.send(codec.encode_request_serial())
            self.replies.append(self.recv_frame())
            self.send(codec.encode_set_period(3))
            self.send(codec.encode_servo_on())
            q_d, q_prev, seen, q = None, None, set(), np.zeros(16)
            while len(self.q_log) < self.cycles:
                m = self.recv_frame()
                if m is None or m.name != "position":
                    continue
                q[4 * m.finger:4 * m.finger + 4] = np.array(m.counts) * RAD_PER_COUNT
                seen.add(m.finger)
                if len(seen) < 4:
                    continue
                seen.clear()
                if q_d is None:
                    q_d = q.copy()
                    q_d[[1, 2, 3, 5, 6, 7, 13, 14, 15]] += self.squeeze
                qdot = np.zeros(16) if q_prev is None else (q - q_prev) / 0.003
                q_prev = q.copy()
                self.q_log.append(q.copy())
                tau = 1.0 * (q_d - q) - 0.03 * qdot
                for f in range(4):
                    self.send(codec.encode_torque_nm(f, tau[4 * f:4 * f + 4]))
        except Exception as exc:  # reported by the test
            self.error = exc
        finally:
            self.runner.stop()


def run_session(cycles, lockstep=True, control=None, seed=0):
    channel = f"sim-{uuid.uuid4().hex}"
    sim_bus = can.Bus(interface="virtual", channel=channel)
    host_bus = can.Bus(interface="virtual", channel=channel)
    lc = lcm.LCM("memq://")
    truth, status = [], []
    lc.subscribe(lm.CHANNEL_TRUTH, lambda _c, d: truth.append(lcmt_sim_ground_truth.decode(d)))
    lc.subscribe(lm.CHANNEL_STATUS, lambda _c, d: status.append(lcmt_sim_status.decode(d)))
    sim = SimHand(SimConfig(object=CATALOGUE["apple"], seed=seed, encoder_noise_counts=1.0,
                            physics=PhysicsConfig(gravity_palm_m_per_s2=GRAVITY_PRESETS["palm-down"])))
    runner = SimRunner(sim, sim_bus, lc, RunnerConfig(lockstep=lockstep, lockstep_wait_s=2.0, duration_s=30.0))
    if control is not None:
        lc.publish(lm.CHANNEL_CONTROL, lm.control_message(control, sequence=1, sender="test").encode())
    host = Host(host_bus, runner, cycles)
    host.start()
    runner.run()
    host.join(10)
    sim_bus.shutdown()
    host_bus.shutdown()
    if host.error:
        raise host.error
    return sim, runner, host, truth, status


def test_lockstep_session_answers_streams_applies_and_publishes():
    sim, runner, host, truth, status = run_session(250)
    info, serial = host.replies
    assert info.name == "information" and info.hardware_version >> 8 == 4
    assert serial.name == "serial" and serial.serial == "SIM4R001"
    c = sim.device.counters
    assert c.torque_frames >= 4 * 249 and c.ignored_total == 0
    assert runner.stats["lockstep_waits_expired"] == 0
    assert len(truth) >= 240 and [m.sequence for m in truth] == list(range(len(truth)))
    last = truth[-1]
    assert last.has_object and last.object_name == "apple" and last.object_held is not None
    assert last.num_contacts == len(last.contact_force_n) and last.num_joints == 16
    assert status and status[-1].timing_mode == lcmt_sim_status.TIMING_LOCKSTEP
    assert status[-1].servo_on and status[-1].period_position_ms == 3


def test_lockstep_sessions_repeat_exactly():
    a = run_session(200, seed=5)
    b = run_session(200, seed=5)
    np.testing.assert_array_equal(np.array(a[2].q_log), np.array(b[2].q_log))
    np.testing.assert_array_equal(a[0].physics.data.qpos, b[0].physics.data.qpos)


def test_control_channel_switches_faults_on():
    sim, runner, host, truth, status = run_session(120, control=Control(faults=FaultState(malformed_per_cycle=1, status_bits=0x02)))
    assert runner.stats["control_accepted"] == 1
    assert sim.faults.counters.malformed_sent >= 100 and host.undecodable >= sim.faults.counters.malformed_sent - 1  # the last cycle's may be unread
    assert truth[-1].status_bits & 0x02


def test_invalid_control_message_is_rejected_whole():
    sim_bus = can.Bus(interface="virtual", channel=f"sim-{uuid.uuid4().hex}")
    lc = lcm.LCM("memq://")
    runner = SimRunner(SimHand(SimConfig()), sim_bus, lc, RunnerConfig(lockstep=True, duration_s=0.03))
    good = lm.control_message(Control(faults=FaultState(delay_ms=5)), sequence=1, sender="t")
    bad = lm.control_message(Control(), sequence=2, sender="t")
    bad.drop_fraction = 1.5
    stale = lm.control_message(Control(), sequence=1, sender="t")
    for m in (good, bad, stale):
        lc.publish(lm.CHANNEL_CONTROL, m.encode())
    lc.publish(lm.CHANNEL_CONTROL, b"not an lcm message")
    runner.run()
    sim_bus.shutdown()
    assert runner.stats["control_accepted"] == 1 and runner.stats["control_rejected"] == 3
    assert runner.sim.faults.state == FaultState(delay_ms=5)


def test_realtime_session_runs_against_the_wall_clock():
    sim, runner, host, truth, status = run_session(100, lockstep=False)
    assert sim.device.counters.torque_frames >= 4 * 90
    assert sim.time_ns >= 300 * 1_000_000 * 0.9
    assert status[-1].timing_mode == lcmt_sim_status.TIMING_REALTIME


def test_runner_config_validated():
    with pytest.raises(ValueError, match="lockstep_wait_s"):
        RunnerConfig(lockstep_wait_s=0.0)
    with pytest.raises(ValueError, match="truth_period_ms"):
        RunnerConfig(truth_period_ms=-1)


def test_frames_queued_behind_a_complete_set_are_applied_newest_last():
    # A host that closed cycles by its own deadline leaves surplus torque sets queued; lockstep must
    # apply the newest at once instead of running a cycle late from then on.
    channel = f"sim-{uuid.uuid4().hex}"
    sim_bus = can.Bus(interface="virtual", channel=channel)
    host_bus = can.Bus(interface="virtual", channel=channel)
    try:
        sim = SimHand(SimConfig())
        runner = SimRunner(sim, sim_bus, None, RunnerConfig(lockstep=True))
        host_bus.send(to_can_message(codec.encode_servo_on()))
        runner._drain_queued()
        for pwm in (100, -250):                      # an old set, then the newest
            for f in range(4):
                host_bus.send(to_can_message(codec.encode_torque(f, [pwm, pwm + 1, pwm + 2, pwm + 3])))
        runner._drain_queued()
        assert sim.device.applied_pwm(sim.time_ns) == [-250, -249, -248, -247] * 4
        assert runner.stats["lockstep_drained"] == 1 + 8
    finally:
        sim_bus.shutdown()
        host_bus.shutdown()


def test_hostile_control_packets_are_counted_and_change_nothing(lcm_packets):
    """The simulator's control channel takes any bytes: not a whole lcmt_sim_control -> counted in
    control_rejected with the reason, the simulation unchanged."""

    channel = f"sim-{uuid.uuid4().hex}"
    bus = can.Bus(interface="virtual", channel=channel)
    sim = SimHand(SimConfig(object=CATALOGUE["apple"], seed=0))
    runner = SimRunner(sim, bus, None, RunnerConfig(lockstep=False, duration_s=1.0))
    valid = lm.control_message(Control(), sequence=1, sender="test").encode()
    seen = {"n": 0}

    @settings(max_examples=300)
    @given(data=lcm_packets(lcmt_sim_control, valid))
    def feed(data):
        runner._on_control(lm.CHANNEL_CONTROL, data)
        seen["n"] += 1

    feed()
    bus.shutdown()
    assert runner.stats["control_rejected"] > seen["n"] // 4
    assert runner.stats["control_rejected"] + runner.stats["control_accepted"] == seen["n"]


class _DescriptorBus(can.BusABC):
    """A bus with a real descriptor (a socket pair) that counts how often it is asked."""

    def __init__(self):
        self._a, self._b = socket.socketpair()
        self.recv_calls = 0
        super().__init__(channel="pair")

    def fileno(self):
        return self._a.fileno()

    def _recv_internal(self, timeout):
        self.recv_calls += 1
        if self._a.recv(1, socket.MSG_DONTWAIT if timeout == 0 else 0):
            return can.Message(arbitration_id=0x7FF, is_extended_id=False), False
        return None, False

    def send(self, msg, timeout=None):
        pass

    def shutdown(self):
        self._a.close()
        self._b.close()
        super().shutdown()


def test_draining_asks_the_bus_only_when_its_descriptor_is_readable():
    """An slcan line's recv(timeout=0) waits its serial timeout even when nothing is there: the
    drain after each complete set looks at the descriptor first."""
    bus = _DescriptorBus()
    try:
        runner = SimRunner(SimHand(SimConfig()), bus, None, RunnerConfig(lockstep=True))
        runner._drain_queued()
        assert bus.recv_calls == 0
        bus._b.send(b"xx")
        runner._drain_queued()
        assert bus.recv_calls == 2 and runner.stats["lockstep_drained"] == 2
    finally:
        bus.shutdown()
