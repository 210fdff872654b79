"""The CDS/CMS optimisation on the virtual hand (method.md section 6)."""
import dataclasses

import numpy as np
import osqp
import pytest
import scipy.sparse as sp
from cdscms import optimise
from cdscms._validate import GraspInputError
from cdscms.cli import main
from cdscms.execute_source import measured_object_pose
from cdscms.experiment import load_experiment
from cdscms.kinematics import contact_points, forward_kinematics
from cdscms.objects import Cuboid, penetration_depth
from cdscms.optimise import CdsCmsOptimiser, OptimiseConfig, _AnalyticObjective
from cdscms.transforms import make_transform


@pytest.fixture(scope="module")
def apple1():
    return load_experiment("apple1")


def _fd_check(opt, q0, seed):
    opt.initial(q0)
    rng = np.random.default_rng(seed)
    q = q0.copy()
    q[opt.joint_idx] += rng.uniform(-0.03, 0.03, len(opt.joint_idx))
    phi = opt._vo.phi0 + rng.uniform(-0.05, 0.05, opt._vo.phi0.shape)
    alpha = float(rng.uniform(2.5, 5.5))
    val, g = _AnalyticObjective(opt).value_grad(q, phi, alpha)
    assert val == pytest.approx(opt._fast_value(q, phi, alpha), rel=1e-12)
    h = 1e-7
    nj = len(opt.joint_idx)
    fd = np.empty(opt.nx)
    for n in range(opt.nx):
        def f(sgn):
            dx = np.zeros(opt.nx)
            dx[n] = sgn * h
            qq = q.copy()
            qq[opt.joint_idx] += dx[:nj]
            return opt._fast_value(qq, phi + dx[nj:-1].reshape(phi.shape), alpha + dx[-1])
        fd[n] = (f(1) - f(-1)) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-5 * np.abs(fd).max())


@pytest.mark.parametrize("name, seed", [("apple1", 0), ("apple3", 1), ("cube", 2), ("crackers", 3)])
def test_analytic_gradient_matches_finite_differences(name, seed):
    e = load_experiment(name)
    _fd_check(e.optimiser(), e.q0, seed)


def test_short_run_obeys_every_check(apple1):
    cfg = dataclasses.replace(apple1.config, iterations=3)
    run = apple1.run(cfg)
    assert len(run.steps) == 4 and run.stop_reason == "iteration limit (3)"
    th = [s.theta1_deg for s in run.steps]
    assert all(b < a for a, b in zip(th, th[1:]))
    h = apple1.hand
    for prev, s in zip(run.steps, run.steps[1:]):
        assert h.within_limits(s.q).all() and h.within_limits(s.q_r).all()
        assert np.degrees(np.abs(s.q - prev.q).max()) > 0.01
        assert np.linalg.norm(s.tips_in_object_m - prev.tips_in_object_m, axis=1).max() <= 0.003
        assert s.drift_m.max() <= 0.005
        assert s.in_contact.all() and s.stable.all()
        assert 2.0 <= s.alpha <= 6.0 and s.alpha_cmd == max(s.alpha, 4.0)
        # only the contacting fingers move (the ring finger is not in the grasp)
        np.testing.assert_array_equal(s.q[8:12], run.initial.q[8:12])
        # velocity bound: |dq| <= 0.52 rad/s * 0.1 s
        assert np.abs(s.q - prev.q).max() <= 0.052 + 1e-12


def test_reproducible(apple1):
    cfg = dataclasses.replace(apple1.config, iterations=2)
    a, b = apple1.run(cfg), apple1.run(cfg)
    for sa, sb in zip(a.steps, b.steps):
        np.testing.assert_array_equal(sa.q, sb.q)
        assert sa.alpha == sb.alpha


def test_failed_check_stops_and_keeps_last(apple1):
    cfg = dataclasses.replace(apple1.config, iterations=5, max_step_drift_m=1e-12)
    run = apple1.run(cfg)
    assert len(run.steps) == 1 and "fingertip drift" in run.stop_reason
    assert run.rejected["iteration"] == 1 and run.final is run.initial


def test_ablation_commands_the_optimised_pose(apple1):
    """The paper's ablation: after the initial stabilisation the optimised poses go out as they
    are - the squeeze is given up - and the optimisation itself is the same as with the offset."""
    run = apple1.run(OptimiseConfig.ablation(iterations=2, seed=0))
    assert np.any(run.initial.q_r != run.initial.q)          # the initial grasp is stabilised
    for s in run.steps[1:]:
        np.testing.assert_array_equal(s.q_r, np.clip(s.q, apple1.hand.lower_rad, apple1.hand.upper_rad))
    assert run.final.theta1_deg < run.initial.theta1_deg
    offset = apple1.run(OptimiseConfig.ablation(iterations=2, seed=0, ablation_reference="initial-offset"))
    dq0 = offset.initial.q_r - offset.initial.q
    for s, o in zip(run.steps[1:], offset.steps[1:]):
        np.testing.assert_array_equal(s.q, o.q)
        np.testing.assert_allclose(o.q_r, np.clip(o.q + dq0, apple1.hand.lower_rad, apple1.hand.upper_rad))


def test_ablation_tips_sit_on_the_estimated_surface(apple1):
    """Without stabilisation the commanded fingertips touch the estimated object (no squeeze):
    the contact check passes within ablation_contact_gap_m, and far from the 12 mm of the
    stabilised initial grasp."""

    run = apple1.run(OptimiseConfig.ablation(iterations=2, seed=0))
    radii = np.array([apple1.hand.fingers[i].tip_radius_m for i in apple1.contacts.finger])
    pen = [penetration_depth(apple1.obj.moved(s.object_pose),
                             contact_points(forward_kinematics(apple1.hand, s.q_r), apple1.contacts), radii)
           for s in run.steps]
    assert pen[0].max() > 3e-3                                   # stabilised: squeezes
    for p, s in zip(pen[1:], run.steps[1:]):
        assert np.abs(p).max() < 1e-4 and s.in_contact.all()
    with pytest.raises(GraspInputError, match="ablation_reference"):
        OptimiseConfig.ablation(ablation_reference="stale")
    with pytest.raises(GraspInputError, match="ablation_contact_gap_m"):
        OptimiseConfig.ablation(ablation_contact_gap_m=-1e-3)


def test_initial_grasp_must_hold(apple1):
    small = apple1.obj.__class__(apple1.obj.center, 0.02, 0.1)
    opt = CdsCmsOptimiser(apple1.hand, apple1.contacts, small, apple1.target, apple1.config, w=apple1.w)
    with pytest.raises(GraspInputError, match="initial grasp"):
        opt.initial(apple1.q0)


def test_the_initial_reference_stays_in_the_joint_range():
    """A thumb measured 1.1 mrad below its stop (a perturbed simulated hand's grasp of the cube,
    axis-aligned as the cube file had it before it stated its pose): the stabilisation's squeeze
    would need a reference beyond the stop, which allegro-fw refuses; the reference sent is clamped
    to it, and the grasp is checked (and holds) there."""

    exp = load_experiment("cube")
    cube = Cuboid(make_transform(np.eye(3), [0.073159, 0.024867, 0.051690]), exp.obj.half_extents_m, exp.obj.mass_kg)
    opt = dataclasses.replace(exp, obj=cube, faces=None).optimiser(exp.config)
    q = np.array([0.1725, 0.2979, 0.67, 0.7817, -0.1156, 0.264, 0.5912, 0.725, 0.0277, 0.0098, -0.0141, 0.0119,
                  1.3959, 0.2604, 0.855, 0.7736])
    s = opt.initial(q, measured_object_pose(opt, q)[0])
    assert s.q_r[12] == opt.hand.upper_rad[12] > q[12]                 # at the stop, not past it
    assert opt.hand.within_limits(s.q_r).all() and s.in_contact.all() and s.stable.all()


@pytest.mark.parametrize("kw, msg", [
    ({"alpha0": 7.0}, "alpha0"), ({"dt_s": 0.0}, "dt_s"), ({"iterations": -1}, "iterations"),
])
def test_bad_config(kw, msg):
    with pytest.raises(GraspInputError, match=msg):
        OptimiseConfig(**kw)


@pytest.mark.slow
def test_full_apple1_halves_theta1(apple1):
    run = apple1.run()
    assert run.final.theta1_deg <= 0.5 * run.initial.theta1_deg
    assert all(s.stable.all() and s.in_contact.all() for s in run.steps)


@pytest.mark.parametrize("name", ["apple1", "apple2", "apple3", "cube", "orange", "crackers"])
def test_every_experiment_improves_within_the_checks(name):
    # reduced (3 of 25 iterations) so that make test stays short; the full runs are `cdscms table`
    e = load_experiment(name)
    run = e.run(dataclasses.replace(e.config, iterations=3))
    assert run.stop_reason == "iteration limit (3)", run.stop_reason
    assert run.final.Ke < run.initial.Ke and run.final.theta1_deg < run.initial.theta1_deg
    assert all(s.stable.all() and s.in_contact.all() for s in run.steps)
    assert max(float(s.drift_m.max()) for s in run.steps) <= 0.005


def test_numerical_failure_stops_cleanly(apple1, monkeypatch):
    opt = apple1.optimiser(dataclasses.replace(apple1.config, iterations=3))
    opt.initial(apple1.q0)

    def boom(*a, **k):
        raise np.linalg.LinAlgError("singular matrix")
    monkeypatch.setattr(opt, "_solve_step", boom)
    monkeypatch.setattr(opt, "_solve_step_sqp", boom)
    assert opt.next() is None
    assert "numerical failure at iteration 1" in opt.run_state.stop_reason
    assert len(opt.run_state.steps) == 1 and opt.next() is None


def test_joint_limit_check_stops_a_run(capsys):
    """The velocity box is the paper's plain one, so a step can carry q past a joint stop; the
    joint-limit check then stops the run (apple3 with L-BFGS-B, at iteration 8) and cdscms prints
    the reason as it prints the paper's other stops."""
    e = load_experiment("apple3")
    cfg = dataclasses.replace(e.config, iterations=10, solver="lbfgsb")
    run = e.run(cfg)
    assert run.rejected is not None and "joint limits" in run.rejected["failed"]
    assert run.stop_reason == f"check failed at iteration {run.rejected['iteration']}: joint limits"
    beyond = run.rejected["beyond_limits"]
    assert beyond and all(not e.hand.within_limits(np.where(
        np.array(e.hand.joint_names) == n, v, run.final.q)).all() for n, v in beyond.items())
    # every accepted step before it stayed in range, the commanded reference too
    assert all(e.hand.within_limits(s.q).all() and e.hand.within_limits(s.q_r).all() for s in run.steps)
    assert main(["run", "apple3", "--iterations", "10", "--solver", "lbfgsb"]) == 0
    assert f"stop: check failed at iteration {run.rejected['iteration']}: joint limits" in capsys.readouterr().out


def _solve_through_osqps_interface(P, q, A, l, u):
    """The subproblem solve as osqp.OSQP's documented interface does it (the reference)."""
    s = osqp.OSQP()
    s.setup(sp.csc_matrix(np.triu(P)), q, sp.csc_matrix(A), l, u, verbose=False, eps_abs=1e-2, eps_rel=1e-2,
            polishing=True, max_iter=4000)
    r = s.solve(raise_error=False)
    if r.info.status_polish != 1:
        s.update_settings(eps_abs=1e-5, eps_rel=1e-5, max_iter=20000)
        r = s.solve(raise_error=False)
    return r.x, r.info


def test_subproblems_solved_directly_are_osqps_own_solutions(monkeypatch):
    """optimise._solve_qp sets osqp up through its extension module: on the subproblems of a run
    (the orange: some fail to polish and are solved again - the crackers pack's did, before its
    pose fix) the solution and status are exactly the interface's."""
    seen = []
    real = optimise._solve_qp

    def record(*qp):
        seen.append([np.array(a, copy=True) for a in qp])
        return real(*qp)
    monkeypatch.setattr(optimise, "_solve_qp", record)
    exp = load_experiment("orange")
    exp.optimiser(dataclasses.replace(exp.config, iterations=3)).run(exp.q0)
    assert len(seen) > 40
    polish_failed = 0
    for qp in seen:
        x, info = real(*qp)
        x_ref, info_ref = _solve_through_osqps_interface(*qp)
        assert (info.status_val, info.status_polish, info.iter) == (info_ref.status_val, info_ref.status_polish,
                                                                     info_ref.iter)
        np.testing.assert_array_equal(x, x_ref)
        polish_failed += info.status_polish != 1
    assert polish_failed >= 1                 # the second, tighter solve was compared too
    assert np.isinf(seen[0][4]).any()        # the clearance rows' open upper bounds (clipped to OSQP_INFTY)
