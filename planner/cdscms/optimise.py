"""The CDS/CMS optimisation (method.md section 6, paper III-B, eq. 2).

Per iteration, with x = [qdot of the contacting fingers' joints, spherical-joint rates (3 per
contact), alpha]:

    minimise  f(x) = h1 Ke + h2 sum_i |oP_ft,i - oP_ft,0| + 1/PCR     over the box bounds
    q' = q + qdot dt, phi' = phi + phidot dt, object = mean of the virtual chains (section 5.5)

then the chosen step is stabilised with the commanded alpha (never below the initial one unless
asked), its reference q_r clamped to the joint range, and the step accepted only if all six
checks pass (joint limits of q, moved, fingertip drift, contact and stability at the clamped q_r
that is sent, link clearance at q); otherwise the run stops and keeps the last accepted
configuration.

Ablation mode (the paper's comparison, section V): no PCR term and no stabilisation after the
initial one. What the hand is then commanded is `ablation_reference`:
  "optimised"       (default) the paper's words - "we remove the stabilization process in the
                    subsequent optimized hand poses": the optimised pose q itself, so the squeeze
                    of the initial stabilisation is given up from the first step on;
  "initial-offset"  a milder reading: q + (q_r0 - q0), the initial squeeze offset carried along.
Without a stabilised virtual hand, the contact check asks whether each fingertip sphere of the
commanded hand still reaches the estimated object within `ablation_contact_gap_m`; the stability
check is not made (there are no stabilisation forces to check).

Each step is a sequential QP whose subproblems osqp solves (solver "sqp", _solve_step_sqp: the
velocity box, alpha's range, joint limits and linearised link clearance as constraints), or
L-BFGS-B in the velocity box alone (solver "lbfgsb", _solve_step); both use the gradient of
h1 Ke + h2 drift in closed form (_AnalyticObjective)."""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.optimize import minimize

from ._validate import GraspInputError, array, scalar
from .clearance import LinkClearance
from .contacts import ContactSet
from .forces import (AUTHORS_PCR, PAPER_PCR, STABILISATION_PARAMS, ForceParams, PcrIndex, internal_force_basis,
                     optimise_forces, particular_forces)
from .grasp import StiffnessTarget, rotated_target
from .hand import Hand
from .kinematics import _cross, contact_points, forward_kinematics
from .link_geometry import builtin_link_geometry
from .objects import Cuboid, Sphere, penetration_depth
from .stabilise import Stabilisation, VirtualObject, _rpy_batch, commanded_reference, stabilise
from .state import GraspModel, GraspState

ABLATION_REFERENCES = ("optimised", "initial-offset")
SOLVERS = ("sqp", "lbfgsb")


@dataclass(frozen=True)
class OptimiseConfig:
    """Parameters of method.md section 6 (paper IV-A values as defaults)."""
    h1: float = 1e6
    h2: float = 1e10
    dt_s: float = 0.1
    iterations: int = 25
    qdot_max_rad_s: float = 0.52              # 30 deg/s, also for the spherical joints
    alpha_min: float = 2.0
    alpha_max: float = 6.0
    alpha0: float = 4.0
    max_step_drift_m: float = 0.003           # fingertip motion in the object frame, per step
    max_total_drift_m: float = 0.005          # ... since the initial grasp
    min_joint_move_deg: float = 0.01
    stabilise_each_step: bool = True          # False + pcr_term False = the paper's ablation
    pcr_term: bool = True
    ablation_reference: str = "optimised"     # without stabilisation: "optimised" q or "initial-offset" q + dq0
    ablation_contact_gap_m: float = 1e-3      # without stabilisation: tip sphere within this of the object
    allow_lower_alpha: bool = False           # command the optimiser's alpha even below alpha0
    pcr: PcrIndex = PAPER_PCR                 # the objective's 1/PCR term and the tables' PCR
    pcr_report: PcrIndex = AUTHORS_PCR        # reported beside it (Step.pcr_report)
    stab_params: ForceParams = STABILISATION_PARAMS
    stability_margin: float = -0.01
    seed: int = 0
    solver: str = "sqp"                       # "sqp" (osqp subproblems, constrained) or "lbfgsb" (box only)
    lbfgs_maxiter: int = 40
    sqp_maxiter: int = 12
    sqp_first_maxiter: int = 40               # the first step starts from random velocities: further to go
    sqp_hessian: str = "gauss-newton"         # or "bfgs" (damped, carried from step to step)
    sqp_step_tol: float = 1e-4                # stop when the QP step is below this (rad/s, Nm/rad)
    clearance: bool = True                    # link clearance: the sixth check, and constraints in the SQP
    clearance_margin_m: float = 1e-3          # check: no link deeper than at the initial grasp + this
    clearance_qp_margin_m: float = 0.5e-3     # what the SQP's linearised constraints aim at
    clearance_active_m: float = 0.01          # pairs closer than their bound + this enter the QP
    clearance_penalty: float = 1e6            # merit / slack weight per metre of violation (f / h1 units)
    fd_step: float = 1e-5                     # central-difference step in x (rad/s, Nm/rad)
    drift_smoothing_m: float = 2e-5           # the drift norm is smoothed below ~20 um (optimiser only)

    def __post_init__(self):
        for name in ("h1", "h2", "dt_s", "qdot_max_rad_s", "alpha_min", "alpha_max", "alpha0", "fd_step"):
            scalar(name, getattr(self, name), positive=True)
        if not self.alpha_min <= self.alpha0 <= self.alpha_max:
            raise GraspInputError(f"alpha0: must lie in [alpha_min, alpha_max] = [{self.alpha_min}, {self.alpha_max}]")
        if not (isinstance(self.iterations, int) and self.iterations >= 0):
            raise GraspInputError("iterations: expected an integer >= 0")
        if self.ablation_reference not in ABLATION_REFERENCES:
            raise GraspInputError(f"ablation_reference: expected one of {ABLATION_REFERENCES}, "
                                  f"got {self.ablation_reference!r}")
        scalar("ablation_contact_gap_m", self.ablation_contact_gap_m, nonnegative=True)
        if self.solver not in SOLVERS:
            raise GraspInputError(f"solver: expected one of {SOLVERS}, got {self.solver!r}")
        for name in ("clearance_margin_m", "clearance_qp_margin_m", "clearance_active_m"):
            scalar(name, getattr(self, name), nonnegative=True)
        if self.clearance_qp_margin_m > self.clearance_margin_m:
            raise GraspInputError("clearance_qp_margin_m: must not exceed clearance_margin_m (the check's)")
        if self.sqp_hessian not in ("gauss-newton", "bfgs"):
            raise GraspInputError(f"sqp_hessian: expected 'gauss-newton' or 'bfgs', got {self.sqp_hessian!r}")
        for name in ("sqp_maxiter", "sqp_first_maxiter"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise GraspInputError(f"{name}: expected an integer >= 1")

    @classmethod
    def ablation(cls, **kw) -> "OptimiseConfig":
        return cls(stabilise_each_step=False, pcr_term=False, **kw)


@dataclass(frozen=True, eq=False)
class Step:
    """One accepted configuration (iteration 0 = the stabilised initial grasp)."""
    iteration: int
    q: np.ndarray                 # virtual hand (contact configuration)
    q_r: np.ndarray               # stabilised reference, the commanded joint positions
    phi: np.ndarray               # nc x 3 spherical-joint angles
    alpha: float                  # optimiser's alpha (reported)
    alpha_cmd: float              # commanded alpha
    object_pose: np.ndarray       # 4x4
    Kt: np.ndarray
    theta1_deg: float
    theta2_deg: float
    beta: float
    Ke: float
    pcr: float
    cost: float                   # f(x) of eq. 2 at this configuration
    drift_m: np.ndarray           # nc fingertip offsets from the initial grasp, object frame
    stable: np.ndarray            # nc
    in_contact: np.ndarray        # nc
    lam: np.ndarray               # 3nc stabilisation forces
    tips_in_object_m: np.ndarray  # nc x 3 fingertip positions in the object frame
    link_depth_m: float = 0.0     # deepest watched link inside the object beyond its initial depth (m)
    link_overlap_m: float = 0.0   # deepest overlap of two fingers (or finger and palm) beyond the initial
    pcr_report: float = float("nan")  # PCR of OptimiseConfig.pcr_report (the PCR authors' set), beside pcr


@dataclass(eq=False)
class Run:
    steps: list = field(default_factory=list)
    stop_reason: str = ""
    rejected: dict | None = None  # the first failed check's details

    @property
    def initial(self) -> Step:
        return self.steps[0]

    @property
    def final(self) -> Step:
        return self.steps[-1]


class CdsCmsOptimiser:
    """The optimisation for one grasp: hand, contacts, object shape (moved with the estimate),
    target Kt_d (explicit 3x3 or ('rotate', R) of the initial Kt), external wrench."""

    def __init__(self, hand: Hand, contacts: ContactSet, obj, target, config: OptimiseConfig = OptimiseConfig(),
                 Cs=1e-4, w=None, link_geometry=None):
        """link_geometry: the hand's collision geoms (link_geometry.LinkGeometry) for the link
        clearance; default: the in-tree MJCF's for the Allegro hand, none for other hands (then
        there is no clearance check or constraint)."""
        if hand.gamma is None:
            raise GraspInputError("hand: the CDS/CMS optimisation needs a stiffness synergy (gamma)")
        if not contacts.one_per_finger:
            raise GraspInputError("contacts: the virtual-object model needs one contact per finger")
        self.hand, self.contacts, self.obj0, self.cfg = hand, contacts, obj, config
        self.model = GraspModel(hand, contacts, Cs)
        self.w = np.zeros(6) if w is None else array("w", w, (6,))
        self._target_spec = target
        # variables: the joints of the contacting fingers, then 3 per contact, then alpha
        self.joint_idx = np.concatenate([np.arange(hand.q_offsets[f], hand.q_offsets[f + 1])
                                         for f in contacts.finger])
        self.nx = len(self.joint_idx) + 3 * contacts.nc + 1
        self.rng = np.random.default_rng(config.seed)
        self._gamma = hand.gamma
        self.run_state = Run()
        self._vo: VirtualObject | None = None
        self._y_warm = None
        self._analytic = None
        self._Ks = None
        if link_geometry is None and config.clearance:
            link_geometry = builtin_link_geometry(hand)
        self.link_geometry = link_geometry
        self._clear: LinkClearance | None = None
        self._B = None                     # the SQP's quasi-Newton Hessian, carried from step to step
        self.last_solver = {}

    # --- the pipeline of one candidate step -------------------------------------------------------
    def _unpack(self, x, q, phi):
        nj, nc = len(self.joint_idx), self.contacts.nc
        dt = self.cfg.dt_s
        q_new = q.copy()
        q_new[self.joint_idx] += x[:nj] * dt
        phi_new = phi + x[nj:nj + 3 * nc].reshape(nc, 3) * dt
        return q_new, phi_new, float(x[-1])

    def _object_pose(self, tip_T, phi):
        return self._vo.object_pose(tip_T, phi)

    def _grasp(self, q, phi, alpha):
        kq = self.hand.kq(alpha)
        c, R = self.model.contact_frames(q)
        tip_T = np.tile(np.eye(4), (self.contacts.nc, 1, 1))
        tip_T[:, :3, :3], tip_T[:, :3, 3] = R, c
        To = self._object_pose(tip_T, phi)
        obj = self.obj0.moved(To)
        st = self.model.evaluate(q, kq, obj)
        oP = (c - To[:3, 3]) @ To[:3, :3]               # fingertips in the object frame
        return st, obj, To, oP

    def _pcr(self, st: GraspState, warm: bool = True, index: PcrIndex | None = None) -> float:
        """PCR of `index` (default the objective's) at st; the objective's warm-starts its Newton
        solve from the previous optimum."""
        index = self.cfg.pcr if index is None else index
        if self._Ks is None:
            self._Ks = np.linalg.inv(self.model.Cs)
        E = internal_force_basis(st.G, st.J, st.kq, self.model.Cs, Ks=self._Ks)
        lam_p = particular_forces(st.G, self.w)
        warm = warm and index is self.cfg.pcr
        y0 = self._y_warm if (warm and self._y_warm is not None and self._y_warm.shape == (E.shape[1],)) else None
        try:
            sol = optimise_forces(E, lam_p, st.normals, index.params, y0=y0)
        except RuntimeError:
            sol = optimise_forces(E, lam_p, st.normals, index.params)
        if warm:
            self._y_warm = sol.y          # neighbouring evaluations start from this optimum
        return index.value(sol.cost, self.contacts.nc)

    def _fast_value(self, q, phi, alpha) -> float:
        """h1 Ke + h2 sum |drift| (the terms whose gradient matters; scaled by 1/h1 outside)."""
        Kt, c, R = self.model.kt_and_contacts(q, alpha * self._gamma)
        To = self._vo.object_pose_fast(R, c, phi)
        oP = (c - To[:3, 3]) @ To[:3, :3]
        d = oP - self.oP0
        # |d| smoothed at the origin (sqrt(|d|^2 + e^2) - e, e = drift_smoothing_m): the sum of
        # norms has a kink at zero drift, where a quasi-Newton method stalls
        e = self.cfg.drift_smoothing_m
        drift = float((np.sqrt((d * d).sum(axis=1) + e * e) - e).sum())
        return self.cfg.h1 * self.target.error(Kt).Ke + self.cfg.h2 * drift

    def _objective_parts(self, q, phi, alpha):
        st, obj, To, oP = self._grasp(q, phi, alpha)
        err = self.target.error(st.K[:3, :3])
        drift = np.linalg.norm(oP - self.oP0, axis=1)
        pcr = self._pcr(st) if self.cfg.pcr_term else np.inf
        f = self.cfg.h1 * err.Ke + self.cfg.h2 * float(drift.sum()) + (1.0 / pcr if self.cfg.pcr_term else 0.0)
        return f, err, drift, pcr, st, obj, To, oP

    def objective(self, x, q, phi) -> float:
        """f(x) of eq. (2) for a step x from (q, phi)."""
        q_new, phi_new, alpha = self._unpack(x, q, phi)
        return self._objective_parts(q_new, phi_new, alpha)[0]

    # --- the run ---------------------------------------------------------------------------------
    def initial(self, q0, object_pose=None) -> Step:
        """Stabilised initial grasp at q0 (measured or from the automated closing)."""
        cfg = self.cfg
        q0 = self.hand.check_q(q0, "q0")
        To = self.obj0.pose if object_pose is None else array("object_pose", object_pose, (4, 4))
        obj = self.obj0.moved(To)
        kq = self.hand.kq(cfg.alpha0)
        st = self.model.evaluate(q0, kq, obj)
        s = stabilise(self.model, q0, kq, obj, self.w, cfg.stab_params, state=st, margin=cfg.stability_margin)
        # as for every later step: a joint near its stop (a thumb placed against it) can need a
        # reference beyond it, which the hand cannot be sent; contact and stability are checked
        # on the reference clamped to the range, the one that is sent
        cmd = commanded_reference(self.model, s, obj, cfg.stab_params.mu, cfg.stability_margin)
        if not (cmd.in_contact.all() and cmd.stable.all()):
            raise GraspInputError(
                "initial grasp: the stabilised hand does not hold the object "
                f"(in contact {cmd.in_contact.tolist()}, stable {cmd.stable.tolist()}"
                + (f", clamped at a joint stop {np.nonzero(cmd.clamped)[0].tolist()}" if cmd.clamped.any() else "")
                + "); check q0 and the object pose")
        tip_T = st.contact_transforms()
        self._vo = VirtualObject.from_grasp(tip_T, To)
        self.oP0 = (st.points - To[:3, 3]) @ To[:3, :3]
        spec = self._target_spec
        Kt_d = tf_rotate(st.Kt, spec[1]) if isinstance(spec, tuple) else array("Kt_d", spec, (3, 3))
        self.target = StiffnessTarget(Kt_d)
        self.Kt0 = st.K[:3, :3].copy()
        self._dq0 = s.dq
        err = self.target.error(st.K[:3, :3])
        self._y_warm = None
        pcr = self._pcr(st)
        f = cfg.h1 * err.Ke + (1.0 / pcr if cfg.pcr_term else 0.0)
        step = Step(0, q0, cmd.q_r, self._vo.phi0.copy(), cfg.alpha0, cfg.alpha0, To, self.Kt0, err.theta1_deg,
                    err.theta2_deg, err.beta, err.Ke, pcr, f, np.zeros(self.contacts.nc), cmd.stable,
                    cmd.in_contact, cmd.lam, self.oP0.copy(),
                    pcr_report=self._pcr(st, warm=False, index=cfg.pcr_report))
        self.run_state = Run(steps=[step])
        self._x_prev = None
        self._B = None
        self._setup_clearance(q0, obj)
        return step

    # --- link clearance ---------------------------------------------------------------------------
    def _setup_clearance(self, q0, obj):
        """The pairs watched and their floors: no link deeper in the object, and no two fingers
        further into each other, than at the initial grasp (an initial gap counts as 0)."""
        self._clear = None
        if not (self.cfg.clearance and self.link_geometry is not None and isinstance(obj, (Sphere, Cuboid))):
            return
        g = self.link_geometry
        fingers = [int(f) for f in self.contacts.finger]
        tips = [i for i in range(g.n) if g.leaf[i] and g.finger[i] in fingers]
        # exact distances where they can matter: a pair enters the QP when d - floor < active
        # (floor <= 0), and the check fails only at d < floor - margin < 0
        self._clear = LinkClearance(g, self.hand, fingers, exempt_geoms=tips,
                                    near_m=max(self.cfg.clearance_active_m, self.cfg.clearance_margin_m))
        self._floor = np.minimum(self._clear.distances(forward_kinematics(self.hand, q0), obj).d, 0.0)

    def link_excess(self, q, obj):
        """(deepest link inside obj beyond its initial depth, deepest finger overlap beyond the
        initial), in m (<= 0: none), and the names of the worst pairs."""
        if self._clear is None:
            return 0.0, 0.0, "", ""
        cl = self._clear
        e = self._floor - cl.distances(forward_kinematics(self.hand, q), obj).d
        eo, el = e[:len(cl.object_geoms)], e[len(cl.object_geoms):]
        io = int(eo.argmax())
        il = int(el.argmax()) if len(el) else 0
        return (float(eo[io]), float(el[il]) if len(el) else 0.0, self._clear.object_names()[io],
                self._clear.pair_names()[il] if len(el) else "")

    def _clearance_values(self, q_new, obj):
        """The clearance margins c = d - floor + qp margin of every watched pair at q_new (their
        derivatives deferred: Distances.complete) and the total violation sum max(0, -c)."""
        dist = self._clear.distances(forward_kinematics(self.hand, q_new), obj, derivatives=False)
        c = dist.d - self._floor + self.cfg.clearance_qp_margin_m
        return dist, c, float(np.maximum(-c, 0.0).sum())

    def _clearance_rows(self, dist, c, dt):
        """Linearised clearance constraints c + C dx >= 0 (x = the optimiser's variables) for the
        pairs within clearance_active_m of their floor (the object estimate's motion from the
        analytic objective's last gradient, at the same point)."""
        cfg = self.cfg
        act = c < cfg.clearance_active_m + cfg.clearance_qp_margin_m
        nj = len(self.joint_idx)
        dpo_x, wo_x = self._analytic.last_object_motion
        dist.complete()
        gq, lin, ang = dist.grad_q[act], dist.obj_lin[act], dist.obj_ang[act]
        C = np.zeros((int(act.sum()), self.nx))
        C[:, :nj] = gq[:, self.joint_idx]
        C[:, :-1] += lin @ dpo_x.T + ang @ wo_x.T
        C[:, :-1] *= dt                         # d(q, phi)/dx = dt
        return c[act], C

    def _bounds(self):
        c = self.cfg
        nv = self.nx - 1
        return [(-c.qdot_max_rad_s, c.qdot_max_rad_s)] * nv + [(c.alpha_min, c.alpha_max)]

    def _start(self):
        c = self.cfg
        if self._x_prev is None:
            # paper IV-A: velocities start random in [0, 0.52] rad/s (seeded), alpha at alpha0
            x0 = np.concatenate([self.rng.uniform(0.0, c.qdot_max_rad_s, self.nx - 1), [c.alpha0]])
        else:
            x0 = self._x_prev.copy()
        return x0

    def _solve_step(self, q, phi):
        """L-BFGS-B on f / h1 within the paper's plain velocity box (the joint limits are the
        step's check, not a bound). Gradient of h1 Ke + h2 drift in closed form (_AnalyticObjective); the 1/PCR
        term enters the values only (its gradient is ~1e-9 of the total)."""
        cfg = self.cfg
        x0 = self._start()
        lo = np.array([b[0] for b in self._bounds()])
        hi = np.array([b[1] for b in self._bounds()])
        nj = len(self.joint_idx)
        scale = cfg.h1

        if self._analytic is None:
            self._analytic = _AnalyticObjective(self)
        an = self._analytic
        nv = nj + 3 * self.contacts.nc
        dt = cfg.dt_s

        def fun_grad(x):
            qn, pn, a = self._unpack(x, q, phi)
            val, g = an.value_grad(qn, pn, a)
            if cfg.pcr_term:
                st = self.model.evaluate(qn, a * self._gamma, self.obj0.moved(an.last_pose))
                val += 1.0 / self._pcr(st)
            gx = g.copy()
            gx[:nv] *= dt                      # d(q + qdot dt)/d qdot = dt
            return val / scale, gx / scale

        def fun(x):
            return fun_grad(x)[0]

        x0 = np.clip(x0, lo, hi)
        res = minimize(fun_grad, x0, jac=True, method="L-BFGS-B", bounds=list(zip(lo, hi)),
                       options={"maxiter": cfg.lbfgs_maxiter, "ftol": 1e-10, "gtol": 1e-9})
        self.last_solver = {"nit": int(res.nit), "nfev": int(res.nfev), "message": str(res.message)}
        return res.x if res.fun <= fun(x0) else x0

    def _solve_step_sqp(self, q, phi):
        """Sequential QP on f / h1 (eq. 2), each subproblem solved by osqp:
        minimise g.p + p.B.p / 2 over the step p in x, with the paper's plain velocity box and
        alpha in [alpha_min, alpha_max], the joint limits of q + (x + p) dt as hard rows, and the
        linearised link clearance c + C p + s >= 0 with one elastic slack s >= 0 (weight
        clearance_penalty; it keeps the subproblem feasible from an infeasible start). B is a
        Gauss-Newton model Hessian (_AnalyticObjective.gauss_newton) with Levenberg-Marquardt
        damping, or a damped-BFGS one (Powell) carried from step to step. A step p is taken with
        backtracking on the merit f + penalty * sum(max(0, -c)). The 1/PCR term (~3e-8 of f / h1
        with the paper's weights, below every tolerance here) is left out of the iterations; the
        accepted step's cost includes it."""
        cfg = self.cfg
        if self._analytic is None:
            self._analytic = _AnalyticObjective(self)
        an = self._analytic
        nj, nc, nx = len(self.joint_idx), self.contacts.nc, self.nx
        nv = nj + 3 * nc
        dt, scale = cfg.dt_s, cfg.h1
        lo = np.array([b[0] for b in self._bounds()])
        hi = np.array([b[1] for b in self._bounds()])
        qj = q[self.joint_idx]
        # joint limits as rows on x (an inward 1e-9 rad keeps q + x dt inside after rounding)
        jl_lo = (self.hand.lower_rad[self.joint_idx] + 1e-9 - qj) / dt
        jl_hi = (self.hand.upper_rad[self.joint_idx] - 1e-9 - qj) / dt
        mu = cfg.clearance_penalty

        def evaluate(x):
            """f / h1 at x, and `clearance` for the clearance violation there and `finish`, the
            gradient and the linearised clearance rows: a line search's rejected points need no
            gradient, and one whose f alone fails the test no clearance. Both are valid until
            the next evaluate (the analytic objective keeps one point)."""
            qn, pn, a = self._unpack(x, q, phi)
            val = an.value(qn, pn, a)
            pose = an.last_pose

            def clearance():
                if self._clear is not None:
                    dist, c_all, viol = self._clearance_values(qn, self.obj0.moved_fast(pose))
                else:
                    viol = 0.0

                def finish():
                    gx = an.grad() / scale
                    gx[:nv] *= dt
                    if self._clear is not None:
                        return (gx, *self._clearance_rows(dist, c_all, dt))
                    return gx, np.zeros(0), np.zeros((0, nx))
                return viol, finish
            return val / scale, clearance

        x0 = np.clip(self._start(), lo, hi)
        x0[:nj] = np.clip(x0[:nj], jl_lo, jl_hi)
        x = x0.copy()
        f, clearance = evaluate(x)
        viol, finish = clearance()
        g, c, C = finish()
        merit0 = merit = f + mu * viol
        gn = cfg.sqp_hessian == "gauss-newton"
        H = an.gauss_newton(dt) if gn else None
        lam = 1e-6                                   # Levenberg-Marquardt damping (x max diag H)
        B = self._B
        if B is None:
            B = np.eye(nx) * max(np.abs(g).max(), 1.0) / (0.5 * cfg.qdot_max_rad_s)
        nfev, nit, message = 1, 0, "iteration limit"
        maxiter = cfg.sqp_first_maxiter if self._x_prev is None else cfg.sqp_maxiter
        pending = None                               # the accepted point's finish, if not yet called
        for nit in range(1, maxiter + 1):
            if pending is not None:
                g, c, C = pending()
                H = an.gauss_newton(dt)                    # at the accepted point
                pending = None
            if gn:
                B = H + np.eye(nx) * (lam * float(np.diag(H).max()) + 1e-9)
            m = len(c)
            # variables [p (nx), s (1)]; rows: box+alpha, joint limits, clearance, s >= 0
            P = np.zeros((nx + 1, nx + 1))
            P[:nx, :nx] = B
            P[nx, nx] = 1e-6
            qv = np.concatenate([g, [mu * 1e-3]])          # slack in mm: well scaled for osqp
            A = np.zeros((nx + nj + m + 1, nx + 1))
            A[:nx, :nx] = np.eye(nx)
            A[nx:nx + nj, :nj] = np.eye(nj)
            A[nx + nj:nx + nj + m, :nx] = 1e3 * C          # clearance rows in mm (osqp's scaling)
            A[nx + nj:nx + nj + m, nx] = 1.0
            A[-1, nx] = 1.0
            l = np.concatenate([lo - x, jl_lo - x[:nj], -1e3 * c, [0.0]])
            u = np.concatenate([hi - x, jl_hi - x[:nj], np.full(m, np.inf), [np.inf]])
            x_qp, info = _solve_qp(P, qv, A, l, u)
            if info.status_val not in (1, 2):                # solved, solved inaccurate
                message = f"osqp: {info.status}"
                break
            p = x_qp[:nx]
            if np.abs(p).max() < cfg.sqp_step_tol:
                message = "step below tolerance"
                break
            pred = float(g @ p + 0.5 * p @ B @ p)
            t, accepted = 1.0, False
            for _ in range(3):
                xn = np.clip(x + t * p, lo, hi)
                xn[:nj] = np.clip(xn[:nj], jl_lo, jl_hi)
                fn, clearance = evaluate(xn)
                nfev += 1
                bound = merit + 1e-4 * t * min(pred, 0.0)
                # the merit fn + mu viol is >= fn (viol >= 0): where fn alone exceeds the bound the
                # point fails whatever its clearance, which is then not computed
                if fn <= bound:
                    violn, finish = clearance()
                    meritn = fn + mu * violn
                    if meritn <= bound:
                        accepted = True
                        break
                t *= 0.5
            if not accepted:
                if gn and lam < 1e2:
                    lam *= 30.0                            # a shorter, steeper step next
                    continue
                message = "no descent along the QP step"
                break
            if gn:
                # its gradient, rows and model Hessian when the next iteration needs them (not
                # after the last one)
                pending = finish
                lam = max(lam / 10.0, 1e-6) if t == 1.0 else lam
            else:
                # damped BFGS (Powell) on the objective gradient
                gn_, c, C = finish()
                sv, yv = xn - x, gn_ - g
                Bs = B @ sv
                sBs, sy = float(sv @ Bs), float(sv @ yv)
                if sBs > 1e-16:
                    theta = 1.0 if sy >= 0.2 * sBs else 0.8 * sBs / (sBs - sy)
                    r = theta * yv + (1 - theta) * Bs
                    B = B - np.outer(Bs, Bs) / sBs + np.outer(r, r) / float(sv @ r)
                g = gn_
            x, f, viol, merit = xn, fn, violn, meritn
        if not gn:
            self._B = B
        self.last_solver = {"nit": nit, "nfev": nfev, "message": message}
        return x if merit <= merit0 else x0

    def next(self) -> Step | None:
        """Optimise, stabilise and check one step; None when the run stops (see stop_reason).
        A numerical failure inside a step (a singular grasp, a solver that does not converge)
        stops the run like a failed check: the last accepted configuration stays."""
        try:
            return self._next()
        except (GraspInputError, np.linalg.LinAlgError, RuntimeError) as exc:
            run = self.run_state
            if not run.steps:
                raise
            run.stop_reason = f"numerical failure at iteration {run.steps[-1].iteration + 1}: {exc}"
            run.rejected = {"iteration": run.steps[-1].iteration + 1, "failed": ["numerical"], "error": str(exc)}
            return None

    def _next(self) -> Step | None:
        run = self.run_state
        if not run.steps:
            raise GraspInputError("next: call initial() first")
        if run.stop_reason:
            return None
        cfg = self.cfg
        prev: Step = run.steps[-1]
        if prev.iteration >= cfg.iterations:
            run.stop_reason = f"iteration limit ({cfg.iterations})"
            return None
        x = self._solve_step_sqp(prev.q, prev.phi) if cfg.solver == "sqp" else self._solve_step(prev.q, prev.phi)
        q, phi, alpha = self._unpack(x, prev.q, prev.phi)
        f, err, drift, pcr, st, obj, To, oP = self._objective_parts(q, phi, alpha)
        alpha_cmd = alpha if cfg.allow_lower_alpha else max(alpha, cfg.alpha0)
        if cfg.stabilise_each_step:
            kq_cmd = self.hand.kq(alpha_cmd)
            st_cmd = st if alpha_cmd == alpha else self.model.evaluate(q, kq_cmd, obj)
            s: Stabilisation = stabilise(self.model, q, kq_cmd, obj, self.w, cfg.stab_params, state=st_cmd,
                                         margin=cfg.stability_margin)
            # the reference sent is clamped to the joint range (the hand's stops) first; contact
            # and stability are checked on that reference, not on the unclamped one
            cmd = commanded_reference(self.model, s, obj, cfg.stab_params.mu, cfg.stability_margin)
            q_r, in_contact, stable, lam = cmd.q_r, cmd.in_contact, cmd.stable, cmd.lam
        else:
            # ablation: no new stabilisation (module docstring); the commanded pose, clamped to
            # the joint range, must still reach the estimated object
            q_r = q if cfg.ablation_reference == "optimised" else q + self._dq0
            q_r = np.clip(q_r, self.hand.lower_rad, self.hand.upper_rad)
            c_r = contact_points(forward_kinematics(self.hand, q_r), self.contacts)
            radii = np.array([self.hand.fingers[i].tip_radius_m for i in self.contacts.finger])
            in_contact = penetration_depth(obj, c_r, radii) > -cfg.ablation_contact_gap_m
            stable = np.ones(self.contacts.nc, dtype=bool)     # not re-checked without stabilisation
            lam = prev.lam
        step_drift = np.linalg.norm(oP - prev.tips_in_object_m, axis=1)
        checks = {
            "joint limits": bool(self.hand.within_limits(q).all()),      # the planned pose itself
            "moved": bool(np.degrees(np.abs(q - prev.q).max()) > cfg.min_joint_move_deg),
            "fingertip drift": bool(step_drift.max() <= cfg.max_step_drift_m and drift.max() <= cfg.max_total_drift_m),
            "contact": bool(np.all(in_contact)),
            "stability": bool(np.all(stable)),
        }
        depth, overlap, worst_link, worst_pair = self.link_excess(q, obj)
        if self._clear is not None:
            checks["link clearance"] = bool(depth <= cfg.clearance_margin_m and overlap <= cfg.clearance_margin_m)
        failed = [k for k, v in checks.items() if not v]
        if failed:
            run.stop_reason = f"check failed at iteration {prev.iteration + 1}: {', '.join(failed)}"
            beyond = np.nonzero(~self.hand.within_limits(q))[0]
            run.rejected = {"iteration": prev.iteration + 1, "failed": failed,
                            "step_drift_mm": (step_drift * 1e3).tolist(), "total_drift_mm": (drift * 1e3).tolist(),
                            "theta1_deg": err.theta1_deg,
                            "beyond_limits": {self.hand.joint_names[j]: float(q[j]) for j in beyond},
                            "link_depth_mm": depth * 1e3, "deepest_link": worst_link,
                            "finger_overlap_mm": overlap * 1e3, "overlapping": worst_pair}
            return None
        self._x_prev = x
        step = Step(prev.iteration + 1, q, q_r, phi, alpha, alpha_cmd, To, st.K[:3, :3].copy(), err.theta1_deg,
                    err.theta2_deg, err.beta, err.Ke, pcr if cfg.pcr_term else self._pcr(st), f, drift,
                    stable, in_contact, lam, oP, max(depth, 0.0), max(overlap, 0.0),
                    pcr_report=self._pcr(st, warm=False, index=cfg.pcr_report))
        run.steps.append(step)
        return step

    def run(self, q0, object_pose=None, progress=None) -> Run:
        """Initial grasp, then steps until a check fails or the iteration limit."""
        self.initial(q0, object_pose)
        while True:
            s = self.next()
            if progress is not None:
                progress(self.run_state, s)
            if s is None:
                break
        return self.run_state


@lru_cache(maxsize=1)
def _osqp_algebra() -> str:
    """osqp's default linear-algebra backend, looked up once: OSQP() without `algebra` tries to
    import the optional backends (cuda, mkl) on every construction, ~0.5 ms each time."""
    return osqp.default_algebra()


@lru_cache(maxsize=1)
def _osqp_ext():
    """The extension module of osqp's default algebra (what osqp.OSQP drives), looked up once."""
    return osqp.OSQP(algebra=_osqp_algebra()).ext


def _solve_qp(P, q, A, l, u):
    """osqp on a small dense QP: a coarse ADMM solve whose active set the polishing step then
    solves exactly (the QP is ill-conditioned for ADMM alone: thousands of iterations to 1e-6);
    if polishing fails, the same solver continues warm-started to 1e-5 (a step direction needs
    no more: the step is clipped into the box and the joint range afterwards).

    The solver is set up through osqp's extension module directly, with what osqp.OSQP.setup
    would pass it (P's upper triangle and A in CSC form, the bounds clipped to OSQP_INFTY, the
    default settings with these changed): its Python checks and conversions of the matrices
    cost as much as solving these 23-variable problems. Returns (x, info)."""
    ext = _osqp_ext()
    inf = ext.OSQP_INFTY
    settings = ext.OSQPSettings()
    ext.osqp_set_default_settings(settings)
    settings.verbose, settings.polishing = False, True
    settings.eps_abs, settings.eps_rel, settings.max_iter = 1e-2, 1e-2, 4000
    try:
        solver = ext.OSQPSolver(ext.CSC(sp.csc_matrix(np.triu(P))), q, ext.CSC(sp.csc_matrix(A)),
                                np.maximum(l, -inf), np.minimum(u, inf), A.shape[0], A.shape[1], settings)
    except ValueError as exc:                    # osqp's set-up error code
        raise RuntimeError(f"osqp: the subproblem's set-up failed (error {exc})") from None
    solver.solve()
    if solver.info.status_polish != 1:
        settings.eps_abs, settings.eps_rel, settings.max_iter = 1e-5, 1e-5, 20000
        solver.update_settings(settings)
        solver.solve()
    return solver.solution.x, solver.info


def tf_rotate(Kt0, R):
    return rotated_target(Kt0, R)


def _skew_vee(A):
    return np.array([A[2, 1], A[0, 2], A[1, 0]])


class _AnalyticObjective:
    """h1 Ke + h2 sum_i s(d_i) and its gradient with respect to (q of the contacting fingers,
    spherical-joint angles phi, alpha), in closed form:

    - Kt = T Kc T^T, dKt/dq_s = -(Y_s + Y_s^T), Y_s = T Kc dJ_s Kq^-1 J^T Kc T^T, with dJ/dq from
      the revolute-chain formulas; dKt/dalpha = T Kc J Kq^-1 J^T Kc T^T / alpha;
    - eigen-perturbation of the two main axes and values -> theta1, theta2, beta;
    - each variable turns finger chain i with an angular velocity w_i (a joint axis, or an rpy
      axis of the spherical joint) and moves its tip with v_i (a Jacobian column, or 0); the
      object estimate follows through the mean centre and the derivative of the polar factor of
      sum R_i, and d_i = Ro^T (c_i - po) - oP0_i with it."""

    def __init__(self, opt: "CdsCmsOptimiser"):
        self.opt = opt
        m = opt.model
        self.model = m
        nc, L = m.q_index.shape
        self.nc, self.L = nc, L
        # chain level (i, s) -> position in the optimiser's joint variables (or -1)
        pos = {int(j): n for n, j in enumerate(opt.joint_idx)}
        self.var = np.array([[pos.get(int(m.q_index[i, s]), -1) if m._live[i, s] else -1 for s in range(L)]
                             for i in range(nc)])
        self.nj = len(opt.joint_idx)
        self.s_lt_r = (np.arange(L)[:, None] < np.arange(L)[None, :])[None, :, :, None]

    def value_grad(self, q, phi, alpha):
        val = self.value(q, phi, alpha)
        return val, self.grad()

    def value(self, q, phi, alpha) -> float:
        """h1 Ke + h2 sum_i s(d_i) alone, and the object estimate's pose (last_pose); `grad` then
        gives the gradient at this point from what it keeps (a line search's rejected points
        need no gradient)."""
        opt, cfg = self.opt, self.opt.cfg
        kq = alpha * opt._gamma
        Kt, Kc, J, z, o, c, Rc = self.model.kt_pieces(q, kq)
        lam, U = np.linalg.eigh(Kt)
        lam, U = lam[::-1], U[:, ::-1]
        tgt = opt.target
        ud = np.array([tgt.u1, tgt.u2])                       # 2 x 3
        cdot = np.einsum("ka,ak->k", ud, U[:, :2])              # signed cosines
        ratio = lam[0] / lam[1]
        th1 = np.degrees(np.arccos(min(abs(cdot[0]), 1.0)))
        th2 = np.degrees(np.arccos(min(abs(cdot[1]), 1.0)))
        Ke = th1 + 0.5 * th2 + 0.01 * abs(tgt.ratio - ratio)
        vo = opt._vo
        Rphi = _rpy_mats(phi)
        Ri = Rc @ Rphi                                          # nc x 3 x 3
        a_i = (Ri @ vo.links[:, :, None])[:, :, 0]              # R_i l_i
        ctr = c + a_i
        po = ctr.mean(axis=0)
        Msum = Ri.sum(axis=0)
        Uo, S, Vt = np.linalg.svd(Msum)
        Dfix = np.diag([1.0, 1.0, np.sign(np.linalg.det(Uo @ Vt))])
        Ro = Uo @ Dfix @ Vt
        e = cfg.drift_smoothing_m
        loc = (c - po) @ Ro                                     # Ro^T (c_i - po)
        d = loc - opt.oP0
        nd = np.sqrt((d * d).sum(axis=1) + e * e)
        drift = float((nd - e).sum())
        To = np.eye(4)
        To[:3, :3], To[:3, 3] = Ro, po
        self.last_pose = To
        self._at = (phi, alpha, kq, Kc, J, z, o, c, Rc, lam, U, tgt, ud, cdot, ratio, th1, th2,
                    Ri, a_i, S, Vt, Dfix, Ro, po, loc, d, nd)
        return cfg.h1 * Ke + cfg.h2 * drift

    def grad(self) -> np.ndarray:
        """The gradient at the last `value` point (sets last_object_motion and the Gauss-Newton
        pieces there)."""
        cfg = self.opt.cfg
        nc, L, nj = self.nc, self.L, self.nj
        (phi, alpha, kq, Kc, J, z, o, c, Rc, lam, U, tgt, ud, cdot, ratio, th1, th2,
         Ri, a_i, S, Vt, Dfix, Ro, po, loc, d, nd) = self._at
        # --- stiffness part ---
        B = Kc.reshape(nc, 3, nc, 3).sum(axis=0).reshape(3, 3 * nc)   # T Kc
        Cq = (J / kq).T @ B.T                                  # nq x 3
        Cext = np.vstack([Cq, np.zeros((1, 3))])
        Cg = Cext[self.model.q_index]                          # nc x L x 3
        rho = c[:, None, :] - o                                # nc x L x 3
        zs, zr = z[:, :, None, :], z[:, None, :, :]
        A = _cross(_cross(zs, zr), rho[:, None, :, :]) + _cross(zr, _cross(zs, rho[:, None, :, :]))
        Bm = _cross(zr, _cross(zs, rho[:, :, None, :]))
        D = np.where(self.s_lt_r, A, Bm)                       # d col_r / d q_s, nc x L(s) x L(r) x 3
        Bb = B.reshape(3, nc, 3).transpose(1, 0, 2)            # nc x 3 x 3: T Kc columns of contact i
        Y = np.einsum("iab,isrb,irc->isac", Bb, D, Cg)
        dKt_q = -(Y + Y.transpose(0, 1, 3, 2))                 # nc x L x 3 x 3
        dKt_a = (B @ J) @ Cq / alpha                            # B J Kq^-1 J^T B^T / alpha
        dK = np.concatenate([dKt_q.reshape(-1, 3, 3), dKt_a[None]], axis=0)
        P = np.einsum("ak,mab,bl->mkl", U, dK, U)               # in the eigenbasis
        gap = lam[:, None] - lam[None, :]
        np.fill_diagonal(gap, np.inf)
        dtheta = []
        for k in (0, 1):
            # u_dk . du_k = sum_{j != k} P_jk (u_dk . u_j) / (lam_k - lam_j)
            ujd = ud[k] @ U                                     # 3
            dc = (P[:, :, k] * (ujd / gap[k])[None, :]).sum(axis=1)
            s_ = np.sqrt(max(1.0 - cdot[k] ** 2, 0.0))
            dtheta.append(np.degrees(-np.sign(cdot[k]) * dc / s_) if s_ > 1e-9 else np.zeros(len(P)))
        dratio = (P[:, 0, 0] * lam[1] - lam[0] * P[:, 1, 1]) / lam[1] ** 2
        bsign = np.sign(tgt.ratio - ratio)
        dbeta = -bsign * dratio
        dKe = dtheta[0] + 0.5 * dtheta[1] + 0.01 * dbeta        # (nc*L + 1)
        gq = np.zeros(nj)
        flat_var = self.var.ravel()
        ok = flat_var >= 0
        np.add.at(gq, flat_var[ok], dKe[:-1][ok])
        g_alpha = dKe[-1]
        # --- drift part ---
        Pm = Vt.T @ Dfix @ np.diag(S) @ Vt                      # Msum = Ro Pm
        Hinv = np.linalg.inv(np.trace(Pm) * np.eye(3) - Pm)
        # variables: joint levels (i, s) and spherical angles (i, j)
        # angular velocity of chain i and tip velocity per variable
        nvar = nc * L + 3 * nc
        W = np.zeros((nvar, nc, 3))
        V = np.zeros((nvar, nc, 3))
        ii = np.repeat(np.arange(nc), L)
        W[np.arange(nc * L), ii] = z.reshape(-1, 3)
        V[np.arange(nc * L), ii] = _cross(z, rho).reshape(-1, 3)
        # rpy: R = Rz(y) Ry(p) Rx(r): world axes Rc Rz Ry e_x (roll), Rc Rz e_y (pitch), Rc e_z (yaw)
        cy, sy = np.cos(phi[:, 2]), np.sin(phi[:, 2])
        cp, sp = np.cos(phi[:, 1]), np.sin(phi[:, 1])
        ax_roll = np.stack([cy * cp, sy * cp, -sp], axis=1)
        ax_pitch = np.stack([-sy, cy, np.zeros(nc)], axis=1)
        ax_yaw = np.tile([0.0, 0.0, 1.0], (nc, 1))
        for j, ax in enumerate((ax_roll, ax_pitch, ax_yaw)):
            W[nc * L + 3 * np.arange(nc) + j, np.arange(nc)] = (Rc @ ax[:, :, None])[:, :, 0]
        dctr = V + _cross(W, a_i[None])                          # nvar x nc x 3
        dpo = dctr.mean(axis=1)                                  # nvar x 3
        dM = np.einsum("vnab,nbc->vac", _skew_batch(W), Ri)      # sum_i S(w_i) R_i
        RtdM = np.einsum("ba,vbc->vac", Ro, dM)
        Askew = RtdM - RtdM.transpose(0, 2, 1)
        w_o = np.stack([Askew[:, 2, 1], Askew[:, 0, 2], Askew[:, 1, 0]], axis=1) @ Hinv.T   # nvar x 3
        dloc = (V - dpo[:, None, :]) @ Ro - _cross(w_o[:, None, :], loc[None])
        ddrift = ((d[None] * dloc).sum(axis=2) / nd[None]).sum(axis=1)       # nvar
        gq_d = np.zeros(nj)
        np.add.at(gq_d, flat_var[ok], ddrift[:nc * L][ok])
        g_phi = ddrift[nc * L:]
        grad = np.concatenate([cfg.h1 * gq + cfg.h2 * gq_d, cfg.h2 * g_phi, [cfg.h1 * g_alpha]])
        # the object estimate's motion per optimiser variable (joints of the contacting fingers,
        # then phi): centre velocity and angular velocity, both in the palm frame (w_o above is
        # in the object frame)
        dpo_x = np.zeros((nj + 3 * nc, 3))
        wo_x = np.zeros((nj + 3 * nc, 3))
        w_world = w_o @ Ro.T
        np.add.at(dpo_x, flat_var[ok], dpo[:nc * L][ok])
        np.add.at(wo_x, flat_var[ok], w_world[:nc * L][ok])
        dpo_x[nj:], wo_x[nj:] = dpo[nc * L:], w_world[nc * L:]
        self.last_object_motion = (dpo_x, wo_x)
        # Gauss-Newton pieces (for the SQP): the gradients of theta1, theta2, beta and the
        # Jacobians of the drift vectors d_i, in the layout of grad (q and phi values, alpha)
        nvx = nj + 3 * nc + 1
        gk = np.zeros((3, nvx))
        for k, dv in enumerate((dtheta[0], dtheta[1], dbeta)):
            np.add.at(gk[k], flat_var[ok], dv[:-1][ok])
            gk[k, -1] = dv[-1]
        Jd = np.zeros((nvx, nc, 3))
        np.add.at(Jd, flat_var[ok], dloc[:nc * L][ok])
        Jd[nj:nj + 3 * nc] = dloc[nc * L:]
        self.last_gn = (np.array([th1, th2, abs(tgt.ratio - ratio)]), gk, d, nd, Jd.transpose(1, 2, 0))
        return grad

    def gauss_newton(self, dt: float, theta_floor: float = 1e-3) -> np.ndarray:
        """A positive semi-definite model Hessian of (h1 Ke + h2 drift) / h1 in the optimiser's
        variables x (q and phi move by x dt), at the last value_grad point:
        - each error term t >= 0 of Ke (theta1, theta2, beta, weights 1, 0.5, 0.01) as the square
          of sqrt(t): w grad t grad t^T / (2 t) (t floored at theta_floor);
        - each drift term s(d_i) = sqrt(|d_i|^2 + e^2) - e through the linearised d_i:
          J_i^T (I - d_i d_i^T / r_i^2) / r_i J_i, r_i = sqrt(|d_i|^2 + e^2)."""
        cfg = self.opt.cfg
        t, gk, d, nd, Jd = self.last_gn
        w = np.array([1.0, 0.5, 0.01])
        H = (gk.T * (w / (2.0 * np.maximum(t, theta_floor)))) @ gk
        Hs = (np.eye(3)[None] - d[:, :, None] * d[:, None, :] / (nd ** 2)[:, None, None]) / nd[:, None, None]
        H += (cfg.h2 / cfg.h1) * np.einsum("iax,iab,iby->xy", Jd, Hs, Jd)
        sc = np.ones(len(H))
        sc[:-1] = dt
        return H * np.outer(sc, sc)


def _rpy_mats(phi):
    return _rpy_batch(phi)


def _skew_batch(w):
    S = np.zeros(w.shape + (3,))
    S[..., 0, 1], S[..., 0, 2] = -w[..., 2], w[..., 1]
    S[..., 1, 0], S[..., 1, 2] = w[..., 2], -w[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -w[..., 1], w[..., 0]
    return S
