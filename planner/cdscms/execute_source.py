"""The CDS/CMS optimiser (optimise.CdsCmsOptimiser) as the step source of `cdscms execute`.

The closed loop's one difference from an offline run is the initial grasp: its joint angles are
the encoders', and the object is where those fingertips say it is (measured_grasp.py; a sphere's
centre is fitted to the fingertip spheres, a cuboid is moved to the pose nearest its nominal one at
which every fingertip sphere touches it: three tip points alone cannot fix a box's pose). From there the optimisation runs on its virtual
hand exactly as offline; the executor only waits for the real hand to follow each step."""
from __future__ import annotations

import numpy as np

from . import transforms as tf
from .measured_grasp import cuboid_pose_from_tips, sphere_center_from_tips, sphere_fit_residual_m
from .objects import Cuboid, Sphere
from .optimise import CdsCmsOptimiser, Step
from .step_source import PlanStep, Targets


def plan_step(s: Step) -> PlanStep:
    return PlanStep(iteration=s.iteration, q_r_rad=np.asarray(s.q_r, float), alpha_nm_per_rad=float(s.alpha),
                    alpha_commanded_nm_per_rad=float(s.alpha_cmd), theta1_deg=float(s.theta1_deg),
                    theta2_deg=float(s.theta2_deg), beta=float(s.beta), ke=float(s.Ke), pcr=float(s.pcr),
                    cost=float(s.cost), kt_n_per_m=np.asarray(s.Kt, float), object_pose=np.asarray(s.object_pose, float),
                    extra={"drift_m": np.asarray(s.drift_m).tolist()})


def measured_object_pose(optimiser: CdsCmsOptimiser, q_measured_rad, faces=None) -> tuple[np.ndarray, float]:
    """Object pose (4x4) for the grasp at the measured angles, and the worst fit residual [m];
    `faces`: a cuboid's faces the contacts press (the experiment's `[initial] faces`)."""
    obj = optimiser.obj0
    if not isinstance(obj, (Sphere, Cuboid)):
        return obj.pose, 0.0
    hand, contacts = optimiser.hand, optimiser.contacts
    tips, _ = optimiser.model.contact_frames(q_measured_rad)
    r_s = np.array([hand.fingers[f].tip_radius_m for f in contacts.finger])
    if isinstance(obj, Cuboid):
        return cuboid_pose_from_tips(tips, r_s, obj, faces=faces)
    dist = obj.radius_m + float(r_s.mean())
    c = sphere_center_from_tips(tips, dist, obj.center)
    return tf.make_transform(np.eye(3), c), float(np.abs(sphere_fit_residual_m(tips, dist, c)).max())


class OptimiserSource:
    """StepSource over a configured CdsCmsOptimiser (experiment already loaded)."""

    def __init__(self, optimiser: CdsCmsOptimiser, faces=None):
        """faces: a cuboid's faces the contacts press (Experiment.faces), for the measured pose."""
        self.opt = optimiser
        self.faces = faces
        self.targets: Targets | None = None
        self.fit_residual_m = float("nan")

    def initial(self, q_measured_rad) -> PlanStep:
        pose, self.fit_residual_m = measured_object_pose(self.opt, q_measured_rad, self.faces)
        s = self.opt.initial(np.asarray(q_measured_rad, float), pose)
        self.targets = Targets(kt_d_n_per_m=np.asarray(self.opt.target.Kt_d, float),
                               kt_0_n_per_m=np.asarray(self.opt.Kt0, float),
                               gamma=np.asarray(self.opt.hand.gamma, float),
                               q_lower_rad=np.asarray(self.opt.hand.lower_rad, float),
                               q_upper_rad=np.asarray(self.opt.hand.upper_rad, float))
        return plan_step(s)

    def next(self, q_measured_rad) -> PlanStep | None:
        # The optimisation continues on its virtual hand (paper III-B); the measured angles differ
        # from it by the squeeze into the object, by design.
        s = self.opt.next()
        return None if s is None else plan_step(s)

    @property
    def stop_reason(self) -> str:
        return self.opt.run_state.stop_reason
