"""The 5-step command trajectory of `cdscms execute` (planner/cdscms/trajectory.py)."""
import numpy as np
import pytest

from cdscms._validate import GraspInputError
from cdscms.trajectory import PAPER_STEPS, linear_trajectory, waypoint_cycles


def test_five_waypoints_end_exactly_at_the_target():
    q0, q1 = np.zeros(16), np.linspace(-0.3, 0.9, 16)
    wps = linear_trajectory(q0, 4.0, q1, 5.0)
    assert len(wps) == PAPER_STEPS == 5
    np.testing.assert_array_equal(wps[-1].q_rad, q1)
    assert wps[-1].alpha_nm_per_rad == 5.0
    # evenly spaced, start not repeated
    for k, wp in enumerate(wps, start=1):
        np.testing.assert_allclose(wp.q_rad, q0 + k / 5 * (q1 - q0), atol=1e-15)
        assert wp.alpha_nm_per_rad == pytest.approx(4.0 + k / 5)


def test_trajectory_is_monotone_per_joint():
    rng = np.random.default_rng(3)
    q0, q1 = rng.uniform(-1, 1, 16), rng.uniform(-1, 1, 16)
    q = np.array([q0] + [w.q_rad for w in linear_trajectory(q0, 2.0, q1, 6.0, steps=7)])
    d = np.diff(q, axis=0) * np.sign(q1 - q0)
    assert np.all(d >= -1e-15)


def test_one_step_is_the_target_itself():
    (wp,) = linear_trajectory([0.0, 1.0], 3.0, [0.5, 0.5], 3.0, steps=1)
    np.testing.assert_array_equal(wp.q_rad, [0.5, 0.5])


def test_waypoints_do_not_alias_the_inputs():
    q1 = np.ones(3)
    wps = linear_trajectory(np.zeros(3), 4.0, q1, 4.0)
    q1[:] = 7.0
    np.testing.assert_array_equal(wps[-1].q_rad, np.ones(3))


@pytest.mark.parametrize("kwargs, field", [
    (dict(q_to_rad=np.zeros(15)), "q_to_rad"),
    (dict(q_to_rad=np.full(16, np.nan)), "q_to_rad"),
    (dict(alpha_to=0.0), "alpha_to"),
    (dict(alpha_from=-1.0), "alpha_from"),
    (dict(steps=0), "steps"),
    (dict(steps=2.5), "steps"),
    (dict(steps=True), "steps"),
])
def test_bad_input_names_the_field(kwargs, field):
    args = dict(q_from_rad=np.zeros(16), alpha_from=4.0, q_to_rad=np.ones(16), alpha_to=4.0)
    args.update(kwargs)
    with pytest.raises(GraspInputError, match=field):
        linear_trajectory(**args)


def test_waypoint_cycles_spread_the_step_over_dt():
    # dt 0.1 s in 5 waypoints at 3 ms per cycle: 20 ms per waypoint = 7 cycles
    assert waypoint_cycles(0.1, 5, 0.003) == 7
    assert waypoint_cycles(0.001, 5, 0.003) == 1
    with pytest.raises(GraspInputError, match="cycle_period_s"):
        waypoint_cycles(0.1, 5, 0.0)
