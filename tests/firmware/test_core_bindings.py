"""allegro_core_py (firmware/python): the firmware's own cycle from Python, checked against torques
computed by hand from the law tau = k_q (q_d - q) - k_d qdot + tau_g and the PWM rule."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from allegro_lcm import lcmt_allegro_control, lcmt_allegro_status
from allegro_lcm.lcmt_allegro_status import lcmt_allegro_status as S
from cdscms.execute import rejection_is_benign

core = pytest.importorskip("allegro_core_py", reason="allegro_core_py not built (make build with pybind11-dev)")

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "firmware" / "config" / "allegro_v4_right.toml"
MS = 1_000_000


def config_text(rate_limit: float = 0.0, gravity: bool = False) -> str:
    """The shipped configuration with the rate limit and gravity compensation set for the case."""
    text = CONFIG.read_text()
    text = text.replace("rate_limit_nm_per_s = 100.0", f"rate_limit_nm_per_s = {rate_limit}")
    return text.replace("gravity_compensation = true", f"gravity_compensation = {'true' if gravity else 'false'}")


def armed(q, **kw):
    ctl = core.Controller.from_text(config_text(**kw), str(CONFIG.parent))
    out = ctl.step(q, 0, lcmt_allegro_control.COMMAND_ARM)
    assert out["servo_on"] and ctl.state == lcmt_allegro_status.STATE_ARMED
    return ctl


def test_tracking_torque_is_the_impedance_law():
    q = np.full(16, 0.3)
    ctl = armed(q)
    q_d = q.copy()
    q_d[1] += 0.1        # ff j1: 0.1 rad
    q_d[13] -= 0.05      # th j1: -0.05 rad
    k_q = np.full(16, 2.0)
    assert ctl.submit_setpoint(ctl.session, 1, q_d.tolist(), None, k_q.tolist(), 1, 1 * MS) == 0
    out = ctl.step(q, 3 * MS)                   # q unchanged: the filtered velocity is 0
    assert out["setpoint_accepted"] and ctl.state == lcmt_allegro_status.STATE_TRACKING
    expected = np.zeros(16)
    expected[1], expected[13] = 2.0 * 0.1, 2.0 * -0.05
    np.testing.assert_allclose(out["tau_nm"], expected, atol=1e-12)
    np.testing.assert_array_equal(out["pwm"][[1, 13]], [240, -120])   # round(tau * 1200)
    np.testing.assert_array_equal(np.delete(out["pwm"], [1, 13]), 0)


def test_alpha_gamma_setpoint_ramps_over_its_cycles():
    q = np.full(16, 0.3)
    ctl = armed(q)
    q_d = q + np.where(np.arange(16) == 5, 0.2, 0.0)
    gamma = np.full(16, 0.5)
    assert ctl.submit_setpoint(ctl.session, 7, q_d.tolist(), 4.0, gamma.tolist(), 4, 1 * MS) == 0
    out = ctl.step(q, 3 * MS)
    # after 1 of 4 ramp steps from the hold target (q, 0.5 Nm/rad): q_ref = q + 0.05, k_q = 0.5 + (2-0.5)/4
    k = 0.5 + (4.0 * 0.5 - 0.5) / 4
    assert out["tau_nm"][5] == pytest.approx(k * 0.05, abs=1e-12)
    np.testing.assert_allclose(ctl.q_ref_rad, q + (q_d - q) / 4, atol=1e-12)


def test_rejected_setpoint_changes_nothing():
    q = np.full(16, 0.3)
    ctl = armed(q)
    bad = np.full(16, 0.3)
    bad[0] = np.nan
    assert core.reject_reason_name(ctl.submit_setpoint(ctl.session, 1, bad.tolist(), 3.0, [1.0] * 16, 5, MS)) != ""
    out = ctl.step(q, 3 * MS)
    assert not out["setpoint_accepted"] and ctl.state == lcmt_allegro_status.STATE_ARMED
    np.testing.assert_allclose(out["tau_nm"], 0.0, atol=1e-12)
    assert ctl.setpoints_rejected == 1
    with pytest.raises(ValueError):
        ctl.step([0.0] * 3, 6 * MS)


def test_a_setpoint_of_another_session_is_refused_and_hold_starts_a_new_session():
    q = np.full(16, 0.3)
    ctl = armed(q)
    first = ctl.session
    assert first != 0
    assert ctl.submit_setpoint(first, 1, q.tolist(), None, [2.0] * 16, 1, MS) == 0
    ctl.step(q, 3 * MS)
    ctl.step(q, 6 * MS, lcmt_allegro_control.COMMAND_HOLD)
    assert ctl.state == lcmt_allegro_status.STATE_ARMED and ctl.session not in (0, first)
    reason = ctl.submit_setpoint(first, 2, q.tolist(), None, [2.0] * 16, 1, 7 * MS)
    assert "arm session" in core.reject_reason_name(reason)
    assert ctl.submit_setpoint(ctl.session, 1, q.tolist(), None, [2.0] * 16, 1, 8 * MS) == 0


def test_gravity_and_rate_limit_come_from_the_configuration():
    q = np.full(16, 0.3)
    ctl = armed(q, rate_limit=100.0, gravity=True)
    tau_g = np.array(ctl.tau_g_nm)
    assert np.any(np.abs(tau_g) > 1e-4)
    # the first armed cycle ramps in from zero: |tau| <= 100 Nm/s * 3 ms
    out = ctl.step(q, 3 * MS)
    assert np.all(np.abs(out["tau_nm"]) <= 0.3 * 2 + 1e-12)


def test_the_planner_recognises_the_firmware_stale_sequence_code():
    """cdscms execute tells an overtaken re-send (benign) from a real rejection by the code
    allegro-fw puts in its status (lcmt_allegro_status.REJECT_*); the core reports the same code."""

    assert rejection_is_benign(S.REJECT_STALE_SEQUENCE)
    codes = [getattr(S, c) for c in dir(S) if c.startswith("REJECT_")]
    assert not any(rejection_is_benign(c) for c in codes if c != S.REJECT_STALE_SEQUENCE)
    # every code the core can give has a name there, and the core's names stay its own (text for people)
    assert all(core.reject_reason_name(c) for c in codes if 0 < c < 100)