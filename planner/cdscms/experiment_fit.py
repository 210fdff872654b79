"""How the built-in experiment files' initial postures were written: the posture (and object
centre) near an experiment's pre-shape whose initial axis errors are the paper's Table I/II values
(initial.synthesise_grasp with errors=), with well-defined axes, and one the hand's links can take
(its collision geometry, the simulated hand's MJCF: no link but the contacting fingertips in the
object, the fingertips touching where the model's tip spheres do), so that the simulated hand
holds the file's posture. `python -m cdscms.experiment_fit cube` prints them."""
from __future__ import annotations

import argparse
import sys

import numpy as np

from ._validate import GraspInputError
from .experiment import EXPERIMENTS_DIR, load_experiment
from .experiment_file import read_experiment_file
from .initial import BALANCE_WEIGHT, TIP_OVERLAP_M, initial_errors, synthesise_grasp
from .link_geometry import builtin_link_geometry
from .objects import Cuboid


def fit_experiments(names, q_start=None, stop_margin_rad: float = 0.0,
                    tip_depth_m: float | None = None, face_margin_m: float = 0.005,
                    error_weight: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The posture (and object centre) near `q_start` (default: the first named built-in
    experiment's initial one) whose initial axis errors are the paper's for every named
    experiment (they share the grasp); how the experiment files' q_rad were written. A cuboid
    file's `[initial] faces` names the face each contact touches and its `[object] rpy_rad` the
    box's orientation, which the fit keeps (see synthesise_grasp); `stop_margin_rad`: the joints
    that far inside their range; `tip_depth_m`: the tips' collision geoms that far inside the object;
    `face_margin_m`: a cuboid's contacts that far inside their faces' edges; `error_weight`: the
    weight of a degree of error (default 0.05, a cuboid's 0.005; 0: the errors are not matched, the
    posture is the nearest to `q_start` that meets the other constraints)."""
    exps = [load_experiment(EXPERIMENTS_DIR / f"{n}.toml") for n in names]
    e = exps[0]
    errors = [(x.target, x.paper["theta1"][0], x.paper["theta2"][0]) for x in exps]
    # cuboids: the face residuals and the centring compete with the angles; weigh them less
    cuboid = isinstance(e.obj, Cuboid)
    if error_weight is None:
        error_weight = 0.005 if cuboid else 0.05
    faces = read_experiment_file(e.path)[1]["initial"].get("faces")
    return synthesise_grasp(e.hand, e.contacts, e.obj, e.q0 if q_start is None else q_start,
                            errors=errors if error_weight > 0 else (), error_weight=error_weight, faces=faces,
                            link_geometry=builtin_link_geometry(e.hand),
                            balance_weight=BALANCE_WEIGHT, stop_margin_rad=stop_margin_rad, tip_depth_m=tip_depth_m,
                            face_margin_m=face_margin_m)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m cdscms.experiment_fit",
                                description="The posture of the named built-in experiments (sharing one grasp) "
                                            "whose initial axis errors are the paper's.")
    p.add_argument("experiments", help="EXPERIMENT[,EXPERIMENT...]: built-in names sharing one grasp")
    p.add_argument("--stop-margin-rad", type=float, default=0.0,
                   help="keep the contacting fingers' joints this far inside their range (default 0)")
    p.add_argument("--tip-depth-m", type=float, default=None,
                   help="each contacting tip's collision geom exactly this far inside the object "
                        f"(allegro-sim's grasp presses its tips 0.001 m in); default: at most {TIP_OVERLAP_M} m")
    p.add_argument("--error-weight", type=float, default=None, metavar="W",
                   help="weight of a degree of initial error against the rest (default 0.05, a cuboid's 0.005); 0: "
                        "match no errors - the posture nearest the file's that the hand's links can take")
    p.add_argument("--face-margin-m", type=float, default=0.005,
                   help="a cuboid's contacts this far inside their faces' edges (default 0.005 m)")
    a = p.parse_args(sys.argv[1:] if argv is None else argv)
    if not (np.isfinite(a.face_margin_m) and a.face_margin_m >= 0):
        p.error(f"--face-margin-m: must be finite and >= 0, got {a.face_margin_m}")
    if not (np.isfinite(a.stop_margin_rad) and a.stop_margin_rad >= 0):
        p.error(f"--stop-margin-rad: must be finite and >= 0, got {a.stop_margin_rad}")
    if a.error_weight is not None and not (np.isfinite(a.error_weight) and a.error_weight >= 0):
        p.error(f"--error-weight: must be finite and >= 0, got {a.error_weight}")
    if a.tip_depth_m is not None and not (np.isfinite(a.tip_depth_m) and 0 <= a.tip_depth_m <= TIP_OVERLAP_M):
        p.error(f"--tip-depth-m: must be in [0, {TIP_OVERLAP_M}] m (a tip's own geom is at most that far in), "
                f"got {a.tip_depth_m}")
    try:
        q, centre = fit_experiments(a.experiments.split(","), stop_margin_rad=a.stop_margin_rad,
                                    tip_depth_m=a.tip_depth_m, face_margin_m=a.face_margin_m,
                                    error_weight=a.error_weight)
    except GraspInputError as exc:
        print(f"experiment_fit: no posture for {a.experiments}: {exc}", file=sys.stderr)
        return 1
    print("q_rad = [" + ", ".join(f"{v:.6f}" for v in q) + "]")
    print("center_m = [" + ", ".join(f"{v:.6f}" for v in centre) + "]")
    for name in a.experiments.split(","):
        e = load_experiment(EXPERIMENTS_DIR / f"{name}.toml")
        th1, th2, _ = initial_errors(e.hand, e.contacts, q, e.target)
        print(f"# {name}: initial theta1 / theta2 {th1:.2f} / {th2:.2f} deg "
              f"(paper {e.paper['theta1'][0]:g} / {e.paper['theta2'][0]:g})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
