"""experiment_fit.py: the posture of a built-in experiment refitted has the paper's initial errors."""
import numpy as np

from cdscms.experiment import load_experiment
from cdscms.experiment_fit import fit_experiments, main
from cdscms.initial import initial_errors


def test_a_refit_posture_has_the_papers_initial_errors():
    exp = load_experiment("apple3")
    q, centre = fit_experiments(["apple3"])
    assert q.shape == (16,) and np.all(np.isfinite(centre))
    th1, th2 = initial_errors(exp.hand, exp.contacts, q, exp.target)[:2]
    assert abs(th1 - exp.paper["theta1"][0]) < 0.5 and abs(th2 - exp.paper["theta2"][0]) < 0.5


def test_usage(capsys):
    assert main([]) == 2 and "usage" in capsys.readouterr().err
