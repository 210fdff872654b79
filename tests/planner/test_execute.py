"""`cdscms execute`'s sequencing (planner/cdscms/execute.py) against an in-process stand-in for
allegro-fw's LCM interface: a joint-space first-order hand that follows the firmware's ramp
semantics (interpolation_cycles from the current reference) and its state machine. The real
firmware, CAN and simulated hand are exercised by tests/integration/test_closed_loop.py."""
import numpy as np
import pytest
from allegro_lcm.lcmt_allegro_status import lcmt_allegro_status as S
from allegro_lcm.lcmt_cdscms_step_report import lcmt_cdscms_step_report
from cdscms.execute import (COMMAND_ARM, COMMAND_HOLD, STATE_ARMED, STATE_FAULT, STATE_HOLD, STATE_IDLE, STATE_TRACKING,
                            ExecuteConfig, ExecutionError, Executor, state_problem)
from cdscms.hand_link import FwStatus, HandState
from cdscms.settle import SettleConfig
from cdscms.step_source import PlanStep, Targets

N = 16


class FakeFirmware:
    """Cycles advance by `cycles_per_poll` per poll; q follows the reference with time constant tau."""

    def __init__(self, q0, cycles_per_poll=4, tau_cycles=5.0, watchdog_cycles=None):
        self.q = np.array(q0, float)
        self.q_ref = self.q.copy()
        self.state = STATE_IDLE
        self.seq = 1000
        self.cycles_per_poll = cycles_per_poll
        self.tau = tau_cycles
        self.ramp = None            # (start, target, cycles, done)
        self.setpoints = []         # (q_d, alpha, cycles, seq at receipt)
        self.commands = []
        self.reports = []
        self.released_at = None
        self.rejected = 0
        self.reject_next = False
        self.reject_reason = "q_d out of range"
        self.reject_code = S.REJECT_OUTSIDE_JOINT_LIMITS
        self.fault_at = None
        self.watchdog = watchdog_cycles
        self.last_setpoint_cycle = None
        self.session = 0            # the firmware's arm session: new on every arm and hold
        self.hold_at = None         # cycle at which an operator holds (allegro-ctl hold)
        self.status = FwStatus(STATE_IDLE, 0, 0, "", 0, "", 0)

    # HandLink interface
    def poll(self, timeout_s):
        out = []
        for _ in range(self.cycles_per_poll):
            self.seq += 1
            if self.fault_at is not None and self.seq >= self.fault_at:
                self.state = STATE_FAULT
            if self.hold_at is not None and self.seq == self.hold_at:
                self.send_command(COMMAND_HOLD)
            if self.ramp is not None:
                start, target, n, k = self.ramp
                k += 1
                self.q_ref = target.copy() if k >= n else start + (target - start) * k / n
                self.ramp = None if k >= n else (start, target, n, k)
            if (self.watchdog and self.state == STATE_TRACKING
                    and self.seq - self.last_setpoint_cycle > self.watchdog):
                self.state = STATE_HOLD
                self.q_ref = self.q.copy()
                self.ramp = None
            qdot = (self.q_ref - self.q) / (self.tau * 0.003)
            self.q = self.q + (self.q_ref - self.q) / self.tau
            out.append(HandState(self.seq, self.state, self.q.copy(), qdot, self.q_ref.copy(), -1))
        self.status = FwStatus(self.state, self.session, 4 if self.state == STATE_FAULT else 0,
                               "encoder timeout" if self.state == STATE_FAULT else "", self.rejected,
                               self.reject_reason if self.rejected else "", 0,
                               self.reject_code if self.rejected else S.REJECT_NONE)
        return out

    def send_setpoint(self, session, q, alpha, gamma, cycles):
        if self.reject_next:
            self.rejected += 1
            return 0
        if session != self.session:
            self.rejected += 1
            self.reject_reason = "not from the current arm session (restart the stream after arm or hold)"
            self.reject_code = S.REJECT_WRONG_SESSION
            return 0
        assert len(gamma) == N and cycles >= 1
        self.setpoints.append((np.array(q), alpha, cycles, self.seq))
        self.last_setpoint_cycle = self.seq
        if self.state in (STATE_ARMED, STATE_TRACKING, STATE_HOLD):
            self.state = STATE_TRACKING
            self.ramp = (self.q_ref.copy(), np.array(q, float), cycles, 0)
        return len(self.setpoints)

    def send_command(self, command):
        self.commands.append(command)
        if command == COMMAND_ARM and self.state == STATE_IDLE:
            self.state = STATE_ARMED
            self.session += 1
        if command == COMMAND_HOLD and self.state in (STATE_TRACKING, STATE_HOLD, STATE_ARMED):
            self.state = STATE_ARMED
            self.session += 1
            self.q_ref = self.q.copy()
            self.ramp = None

    def release_sim_object(self):
        self.released_at = len(self.reports)

    def publish_report(self, data):
        self.reports.append(lcmt_cdscms_step_report.decode(data))


def plan_step(i, q, alpha=4.0):
    return PlanStep(iteration=i, q_r_rad=np.asarray(q, float), alpha_nm_per_rad=alpha - 0.5,
                    alpha_commanded_nm_per_rad=alpha, theta1_deg=40.0 - 5 * i, theta2_deg=30.0 - 2 * i,
                    beta=0.1, ke=0.0, pcr=0.5, cost=1.0, kt_n_per_m=np.diag([300.0, 200.0, 100.0]),
                    object_pose=np.eye(4))


class ScriptedSource:
    """The optimisation's interface with a fixed sequence of accepted steps."""

    def __init__(self, steps):
        self.steps = list(steps)
        self.targets = Targets(np.eye(3), 2 * np.eye(3), np.ones(N))
        self.initial_q = None
        self.next_q = []
        self.stop_reason = ""

    def initial(self, q):
        self.initial_q = np.array(q)
        return self.steps.pop(0)

    def next(self, q):
        self.next_q.append(np.array(q))
        if not self.steps:
            self.stop_reason = "fingertip moved more than 3 mm"
            return None
        return self.steps.pop(0)


FAST = ExecuteConfig(settle=SettleConfig(window_cycles=10, timeout_cycles=400, min_cycles=10), final_hold_cycles=20,
                     resend_period_s=0.0)


def q_path(n):
    return [np.full(N, 0.1 + 0.02 * i) for i in range(n)]


def run(fw, src, cfg=FAST):
    ex = Executor(fw, src, "apple1", cfg)
    return ex, ex.run()


def test_a_measured_angle_beyond_a_joint_limit_is_never_commanded():
    # a joint at its mechanical stop reads 2 mrad past the limit (an encoder offset): the move to
    # the stabilised grasp starts inside the range, so the firmware never sees a q_d outside it
    upper = np.full(N, 0.5)
    q_meas = np.zeros(N)
    q_meas[3] = 0.502
    fw = FakeFirmware(q_meas)
    path = q_path(2)
    for q in path:
        q[3] = 0.499                  # the grasp keeps that joint near its stop
    src = ScriptedSource(plan_step(i, q) for i, q in enumerate(path))
    src.targets = Targets(np.eye(3), 2 * np.eye(3), np.ones(N), q_lower_rad=-upper, q_upper_rad=upper)
    _, res = run(fw, src)
    assert len(res.steps) == 2
    q_d = np.array([q for q, *_ in fw.setpoints])
    assert np.all(q_d <= upper + 1e-15) and np.all(q_d >= -upper - 1e-15)


def test_full_run_arms_commands_every_step_and_reports():
    fw = FakeFirmware(np.zeros(N))
    qs = q_path(4)
    src = ScriptedSource(plan_step(i, q, 4.0 + 0.1 * i) for i, q in enumerate(qs))
    ex, res = run(fw, src)
    assert fw.commands[0] == COMMAND_ARM
    np.testing.assert_allclose(src.initial_q, 0.0, atol=1e-12)   # the encoders, not a plan
    assert [s.iteration for s in res.steps] == [0, 1, 2, 3]
    assert res.stop_reason == "fingertip moved more than 3 mm"
    # every step ends on its q_r with its commanded alpha; first setpoints start at the measured q
    finals = [sp for sp in fw.setpoints]
    for q in qs:
        assert any(np.array_equal(sp[0], q) for sp in finals)
    # 5 distinct waypoints per step, linear, reaching the target
    distinct = []
    for sp in fw.setpoints:
        if not distinct or not np.array_equal(distinct[-1][0], sp[0]):
            distinct.append(sp)
    assert len(distinct) == 5 * 4
    np.testing.assert_allclose(distinct[4][0], qs[0])
    np.testing.assert_allclose(distinct[5][0], qs[0] + (qs[1] - qs[0]) / 5)
    assert distinct[9][1] == pytest.approx(4.1)
    # the hand settled on each step before the next was asked for
    for q_seen, q_cmd in zip(src.next_q, qs):
        np.testing.assert_allclose(q_seen, q_cmd, atol=5e-3)
    # one report per iteration plus the final one carrying the stop reason
    assert [r.iteration for r in fw.reports] == [0, 1, 2, 3, 3]
    assert all(r.stop_reason == "" for r in fw.reports[:-1])
    assert fw.reports[-1].stop_reason == res.stop_reason
    assert fw.reports[1].theta1_deg == 35.0 and fw.reports[0].experiment == "apple1"
    np.testing.assert_allclose(fw.reports[2].q_r_rad, qs[2])
    assert list(fw.reports[0].object_quat_wxyz) == [1.0, 0.0, 0.0, 0.0]
    ex.hold()
    assert fw.commands[-1] == COMMAND_HOLD and fw.state == STATE_ARMED


def test_resends_finish_the_ramp_on_time_instead_of_restarting_it():
    fw = FakeFirmware(np.zeros(N), cycles_per_poll=1)
    run(fw, ScriptedSource([plan_step(0, np.full(N, 0.5))]))
    cycles = [sp[2] for sp in fw.setpoints if sp[0][0] == pytest.approx(0.1)]
    assert cycles[0] == FAST.waypoint_cycles == 7
    assert cycles == sorted(cycles, reverse=True) and cycles[-1] == 1


def test_release_after_the_initial_grasp_has_settled():
    fw = FakeFirmware(np.zeros(N))
    cfg = ExecuteConfig(settle=FAST.settle, final_hold_cycles=5, resend_period_s=0.0, release_object=True,
                        release_after_cycles=60)
    fw.release_seq = None
    orig = fw.release_sim_object

    def release():
        fw.release_seq = fw.seq
        orig()
    fw.release_sim_object = release
    run(fw, ScriptedSource(plan_step(i, q) for i, q in enumerate(q_path(2))), cfg)
    assert fw.released_at == 0       # before the iteration-0 report
    # not before the settle wait plus release_after_cycles past the initial grasp's last waypoint
    reached = min(sp[3] for sp in fw.setpoints if np.array_equal(sp[0], q_path(2)[0]))
    assert fw.release_seq - reached >= cfg.settle.min_cycles + cfg.release_after_cycles


def test_max_iterations_reduces_the_run():
    fw = FakeFirmware(np.zeros(N))
    cfg = ExecuteConfig(settle=FAST.settle, final_hold_cycles=5, resend_period_s=0.0, max_iterations=2)
    _, res = run(fw, ScriptedSource(plan_step(i, q) for i, q in enumerate(q_path(6))), cfg)
    assert len(res.steps) == 3 and res.stop_reason == "reduced run: 2 iterations"


def test_a_lost_arm_command_is_sent_again():
    class Deaf(FakeFirmware):
        def send_command(self, command):
            self.commands.append(command)
            if command == COMMAND_ARM and self.commands.count(COMMAND_ARM) >= 2 and self.state == STATE_IDLE:
                self.state = STATE_ARMED
                self.session += 1
    fw = Deaf(np.zeros(N))
    run(fw, ScriptedSource([plan_step(0, q_path(1)[0])]))
    assert fw.commands.count(COMMAND_ARM) == 2


def test_a_hand_that_never_arms_is_an_error():
    class Never(FakeFirmware):
        def send_command(self, command):
            self.commands.append(command)
    with pytest.raises(ExecutionError, match="did not arm within 333 cycles"):
        run(Never(np.zeros(N)), ScriptedSource([plan_step(0, q_path(1)[0])]))


def test_already_armed_hand_is_not_armed_again():
    fw = FakeFirmware(np.zeros(N))
    fw.state, fw.session = STATE_ARMED, 7   # armed by the operator: the run streams in that session
    run(fw, ScriptedSource([plan_step(0, q_path(1)[0])]))
    assert COMMAND_ARM not in fw.commands


def test_fault_during_the_run_stops_it_with_the_reason():
    fw = FakeFirmware(np.zeros(N))
    fw.fault_at = 1100
    with pytest.raises(ExecutionError, match="fault.*encoder timeout"):
        run(fw, ScriptedSource(plan_step(i, q) for i, q in enumerate(q_path(10))))


def test_rejected_setpoint_stops_the_run():
    fw = FakeFirmware(np.zeros(N))
    fw.reject_next = True
    with pytest.raises(ExecutionError, match="rejected a setpoint: q_d out of range"):
        run(fw, ScriptedSource([plan_step(0, q_path(1)[0])]))


def test_stale_rejections_of_overtaken_resends_are_counted_not_fatal():
    class Reordering(FakeFirmware):
        # every 10th setpoint arrives after a newer one and is dropped as stale
        def send_setpoint(self, session, q, alpha, gamma, cycles):
            self.n = getattr(self, "n", 0) + 1
            if self.n % 10 == 0:
                self.rejected += 1
                return 0
            return super().send_setpoint(session, q, alpha, gamma, cycles)
    fw = Reordering(np.zeros(N), cycles_per_poll=1)
    fw.reject_reason = "a text the planner must not read"   # the decision is on the code
    fw.reject_code = S.REJECT_STALE_SEQUENCE
    _, res = run(fw, ScriptedSource(plan_step(i, q) for i, q in enumerate(q_path(3))))
    assert len(res.steps) == 3 and res.stale_rejects == fw.rejected > 0


def test_streams_in_the_session_it_armed_and_an_operator_hold_ends_the_run():
    fw = FakeFirmware(np.zeros(N), cycles_per_poll=1)
    fw.hold_at = 1200            # during the second step
    with pytest.raises(ExecutionError, match="arm session changed"):
        run(fw, ScriptedSource(plan_step(i, q) for i, q in enumerate(q_path(4))))
    assert fw.setpoints, "the run streamed in its session before the hold"
    assert fw.state == STATE_ARMED and fw.session == 2


def test_no_firmware_times_out_with_a_hint():
    class Silent:
        status = None

        def poll(self, timeout_s):
            return []
    t = iter(np.arange(0, 100, 0.5))
    ex = Executor(Silent(), ScriptedSource([]), "x", ExecuteConfig(connect_timeout_s=3), clock=lambda: next(t))
    with pytest.raises(ExecutionError, match="no hand state from allegro-fw within 3 s"):
        ex.run()


def test_watchdog_hold_is_counted_and_tracking_resumes():
    # a slow optimiser without re-sends: the firmware falls back to hold, the next setpoint resumes
    fw = FakeFirmware(np.zeros(N), watchdog_cycles=15)
    cfg = ExecuteConfig(settle=FAST.settle, final_hold_cycles=5, resend_period_s=1e9)
    _, res = run(fw, ScriptedSource(plan_step(i, q) for i, q in enumerate(q_path(2))), cfg)
    assert res.watchdog_holds >= 1 and len(res.steps) == 2


def test_optimiser_error_propagates_from_the_worker():
    class Broken(ScriptedSource):
        def next(self, q):
            raise ValueError("no stable grasp")
    fw = FakeFirmware(np.zeros(N))
    with pytest.raises(ValueError, match="no stable grasp"):
        run(fw, Broken([plan_step(0, q_path(1)[0])]))


def st(fw_state, q=np.zeros(N)):
    return HandState(1, fw_state, q, np.zeros(N), np.zeros(N), -1)


def test_state_problem():
    status = FwStatus(STATE_FAULT, 0, 1, "encoder timeout", 0, "", 0)
    assert "encoder timeout" in state_problem(st(STATE_FAULT), status, False)
    assert state_problem(st(STATE_IDLE), None, False) is None
    assert "disarmed" in state_problem(st(STATE_IDLE), None, True)
    assert state_problem(st(STATE_HOLD), None, True) is None
    assert "non-finite" in state_problem(st(STATE_TRACKING, np.full(N, np.nan)), None, True)
