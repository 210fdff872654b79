"""How the built-in experiment files' initial postures were written: the posture (and object
centre) near an experiment's pre-shape whose initial axis errors are the paper's Table I/II values
(initial.synthesise_grasp with errors=), with well-defined axes, and one the hand's links can take
(its collision geometry, the simulated hand's MJCF: no link but the contacting fingertips in the
object, the fingertips touching where the model's tip spheres do), so that the simulated hand
holds the file's posture. `python -m cdscms.experiment_fit cube` prints them."""
from __future__ import annotations

import sys

import numpy as np

from .experiment import EXPERIMENTS_DIR, load_experiment
from .experiment_file import read_experiment_file
from .initial import synthesise_grasp
from .link_geometry import allegro_link_geometry
from .objects import Cuboid


def fit_experiments(names, q_start=None) -> tuple[np.ndarray, np.ndarray]:
    """The posture (and object centre) near `q_start` (default: the first named built-in
    experiment's initial one) whose initial axis errors are the paper's for every named
    experiment (they share the grasp); how the experiment files' q_rad were written. A cuboid
    file's `[initial] faces` names the face each contact touches (see synthesise_grasp)."""
    exps = [load_experiment(EXPERIMENTS_DIR / f"{n}.toml") for n in names]
    e = exps[0]
    errors = [(x.target, x.paper["theta1"][0], x.paper["theta2"][0]) for x in exps]
    # cuboids: the face residuals and the centring compete with the angles; weigh them less
    cuboid = isinstance(e.obj, Cuboid)
    faces = read_experiment_file(e.path)[1]["initial"].get("faces")
    links = allegro_link_geometry() if e.hand.name == "allegro_v4_right" else None
    return synthesise_grasp(e.hand, e.contacts, e.obj, e.q0 if q_start is None else q_start, errors=errors,
                            error_weight=0.005 if cuboid else 0.05, faces=faces, link_geometry=links,
                            balance_weight=10.0)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m cdscms.experiment_fit EXPERIMENT[,EXPERIMENT...]  (built-in names sharing one grasp)",
              file=sys.stderr)
        return 2
    q, centre = fit_experiments(argv[0].split(","))
    print("q_rad = [" + ", ".join(f"{v:.6f}" for v in q) + "]")
    print("center_m = [" + ", ".join(f"{v:.6f}" for v in centre) + "]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
