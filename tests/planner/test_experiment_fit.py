"""experiment_fit.py: the posture of a built-in experiment refitted has the paper's initial errors."""
import ast
import re

import numpy as np
import pytest

from cdscms.experiment import load_experiment
from cdscms.experiment_fit import fit_experiments, main
from cdscms.initial import initial_errors


def test_a_refit_posture_has_the_papers_initial_errors(capsys):
    """The printed posture has the paper's initial errors, and the fit says which it reached."""
    exp = load_experiment("apple3")
    assert main(["apple3"]) == 0
    out = capsys.readouterr().out
    values = {k.strip(): v for k, v in (ln.split("=", 1) for ln in out.splitlines() if "=" in ln and ln[0] != "#")}
    q = np.array(ast.literal_eval(values["q_rad"]))
    centre = np.array(ast.literal_eval(values["center_m"]))
    assert q.shape == (16,) and np.all(np.isfinite(centre))
    th1, th2 = initial_errors(exp.hand, exp.contacts, q, exp.target)[:2]
    assert abs(th1 - exp.paper["theta1"][0]) < 0.5 and abs(th2 - exp.paper["theta2"][0]) < 0.5
    said = re.search(r"^# apple3: initial theta1 / theta2 ([\d.]+) / ([\d.]+) deg \(paper 45 / 44.89\)$", out, re.M)
    assert said and abs(float(said[1]) - th1) < 0.01 and abs(float(said[2]) - th2) < 0.01, out


@pytest.mark.parametrize("argv, msg", [([], "the following arguments are required"),
                                       (["crackers", "--stop-margin-rad", "-0.1"], "--stop-margin-rad: must be"),
                                       (["crackers", "--tip-depth-m", "0.01"], "--tip-depth-m: must be in"),
                                       (["crackers", "--face-margin-m", "-1"], "--face-margin-m: must be"),
                                       (["apple1", "--error-weight", "nan"], "--error-weight: must be finite and >= 0")])
def test_usage(capsys, argv, msg):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2 and msg in capsys.readouterr().err


def test_a_stop_margin_keeps_the_joints_inside_their_range():
    """The crackers pack's fit with a margin: every contacting finger's joint that far from its
    stops (the stabilisation's squeeze must not be clamped), the errors still the paper's."""
    exp = load_experiment("crackers")
    q, _ = fit_experiments(["crackers"], stop_margin_rad=0.08)
    idx = np.concatenate([np.arange(exp.hand.q_offsets[f], exp.hand.q_offsets[f + 1]) for f in exp.contacts.finger])
    room = np.minimum(q - exp.hand.lower_rad, exp.hand.upper_rad - q)[idx]
    assert room.min() > 0.08 - 1e-4
    th1, th2 = initial_errors(exp.hand, exp.contacts, q, exp.target)[:2]
    assert abs(th1 - exp.paper["theta1"][0]) < 0.5 and abs(th2 - exp.paper["theta2"][0]) < 0.5


def test_apple1_and_apple2_are_the_nearest_posture_the_links_allow():
    """apple1/apple2's posture is fitted with --error-weight 0 (the posture nearest the earlier
    one whose links are clear): from the file itself that fit stays where it is (the file is
    what its stated command gives), and its initial errors are within 2.5 deg of the paper's."""
    q, _ = fit_experiments(["apple1", "apple2"], error_weight=0.0)
    e = load_experiment("apple1")
    assert np.abs(q - e.q0).max() < 1e-3
    for name in ("apple1", "apple2"):
        x = load_experiment(name)
        th1, th2, _ = initial_errors(x.hand, x.contacts, x.q0, x.target)
        assert abs(th1 - x.paper["theta1"][0]) < 2.5 and abs(th2 - x.paper["theta2"][0]) < 2.5, (name, th1, th2)
