"""Settle detection of `cdscms execute` (planner/cdscms/settle.py), on first-order step responses
and on the cases that must not count as settled."""
import numpy as np
import pytest

from cdscms._validate import GraspInputError
from cdscms.settle import Settle, SettleConfig, SettleDetector

N = 16
PERIOD = 0.003


def first_order(q0, q1, tau_s, cycles):
    """Samples (q, qdot) of q(t) = q1 + (q0 - q1) exp(-t / tau), one per control cycle."""
    t = np.arange(cycles)[:, None] * PERIOD
    q = q1 + (q0 - q1) * np.exp(-t / tau_s)
    qdot = -(q0 - q1) / tau_s * np.exp(-t / tau_s)
    return q, qdot


def feed(det, q, qdot, q_ref, start_seq=100):
    for k in range(q.shape[0]):
        st = det.update(start_seq + k, q[k], qdot[k], q_ref)
        if st is not Settle.WAITING:
            return st, k
    return Settle.WAITING, q.shape[0]


def test_settles_after_a_step_response_and_not_before():
    q0, q1 = np.zeros(N), np.full(N, 0.2)
    q, qdot = first_order(q0, q1, 0.03, 400)
    det = SettleDetector(q1)
    st, k = feed(det, q, qdot, q1)
    assert st is Settle.SETTLED
    # by the time it says settled, the joints are slow and close to their final value
    assert np.max(np.abs(qdot[k])) <= det.config.qdot_tol_rad_per_s
    assert k >= det.config.window_cycles
    np.testing.assert_allclose(det.q_settled_rad, q[k - det.config.window_cycles + 1:k + 1].mean(axis=0))


def test_a_steady_error_against_the_object_still_settles():
    # a fingertip stopped by the object: q never reaches the target reference
    q1 = np.full(N, 0.2)
    q, qdot = first_order(np.zeros(N), np.full(N, 0.15), 0.02, 300)
    assert feed(SettleDetector(q1), q, qdot, q1)[0] is Settle.SETTLED


def test_not_settled_while_the_firmware_ramp_is_still_running():
    q1 = np.full(N, 0.2)
    q = np.full((400, N), 0.2)
    det = SettleDetector(q1, SettleConfig(timeout_cycles=350))
    st, _ = feed(det, q, np.zeros_like(q), q1 - 0.01)   # reference not yet at the target
    assert st is Settle.TIMEOUT


def test_slow_drift_is_not_settled():
    # every sample is below the speed tolerance, but the angle keeps creeping (object slipping)
    cfg = SettleConfig(timeout_cycles=300)
    drift = 0.04  # rad/s, below qdot_tol; 2.4 mrad over a 20-cycle window
    q = np.arange(400)[:, None] * PERIOD * drift * np.ones(N)
    qdot = np.full_like(q, drift)
    assert feed(SettleDetector(np.zeros(N), cfg), q, qdot, np.zeros(N))[0] is Settle.TIMEOUT


def test_oscillation_is_not_settled():
    t = np.arange(400)[:, None] * PERIOD
    q = 0.01 * np.sin(2 * np.pi * 5 * t) * np.ones(N)
    qdot = 0.01 * 2 * np.pi * 5 * np.cos(2 * np.pi * 5 * t) * np.ones(N)
    assert feed(SettleDetector(np.zeros(N)), q, qdot, np.zeros(N))[0] is Settle.TIMEOUT


def test_timeout_counts_cycles_from_sequence_numbers_including_gaps():
    det = SettleDetector(np.zeros(N), SettleConfig(window_cycles=5, timeout_cycles=50, min_cycles=5))
    moving = np.ones(N)
    assert det.update(10, np.zeros(N), moving, np.zeros(N)) is Settle.WAITING
    # a gap of lost state messages still counts as elapsed hand time
    assert det.update(60, np.zeros(N), moving, np.zeros(N)) is Settle.TIMEOUT
    assert det.cycles == 50


def test_repeated_and_old_samples_are_ignored():
    cfg = SettleConfig(window_cycles=3, timeout_cycles=10, min_cycles=1)
    det = SettleDetector(np.zeros(N), cfg)
    z = np.zeros(N)
    for seq in (5, 5, 5, 4, 3):
        assert det.update(seq, z, z, z) is Settle.WAITING
    det.update(6, z, z, z)
    assert det.update(7, z, z, z) is Settle.SETTLED


def test_nan_sample_resets_the_still_window():
    cfg = SettleConfig(window_cycles=3, timeout_cycles=100, min_cycles=1)
    det = SettleDetector(np.zeros(N), cfg)
    z = np.zeros(N)
    det.update(1, z, z, z)
    det.update(2, z, z, z)
    det.update(3, np.full(N, np.nan), z, z)
    det.update(4, z, z, z)
    det.update(5, z, z, z)
    assert det.status is Settle.WAITING
    assert det.update(6, z, z, z) is Settle.SETTLED


def test_a_hand_that_has_not_started_to_move_is_not_settled():
    # torques arrive late (bus / lockstep queue): for a while the hand is still at the old pose
    cfg = SettleConfig(window_cycles=5, timeout_cycles=200, min_cycles=40)
    det = SettleDetector(np.zeros(N), cfg)
    z = np.zeros(N)
    for seq in range(39):
        assert det.update(seq, z, z, z) is Settle.WAITING
    assert det.update(40, z, z, z) is Settle.SETTLED


def test_wrong_joint_count_is_an_error():
    det = SettleDetector(np.zeros(N))
    with pytest.raises(GraspInputError, match="16 joints"):
        det.update(1, np.zeros(4), np.zeros(4), np.zeros(4))


@pytest.mark.parametrize("kwargs", [dict(window_cycles=0), dict(timeout_cycles=5, window_cycles=10),
                                    dict(qdot_tol_rad_per_s=float("nan")), dict(q_band_rad=-1.0),
                                    dict(window_cycles=2.0), dict(min_cycles=400), dict(min_cycles=-1)])
def test_bad_config_is_rejected(kwargs):
    with pytest.raises(GraspInputError, match="settle"):
        SettleConfig(**kwargs)
