"""`cdscms experiment new`: a complete experiment file from a few choices, with a synthesised
initial grasp that touches the object and holds it; what it writes loads, runs, and refuses the
same mistakes as the built-in files."""
import json
import re

import numpy as np
import pytest

from cdscms._validate import GraspInputError
from cdscms.cli import main
from cdscms.experiment import load_experiment
from cdscms.experiment_new import BOX_RPY_RAD, NewExperiment, SynthesisError, named_postures, new_experiment
from cdscms.kinematics import contact_points, forward_kinematics
from cdscms.testing import posture_clearances
from cdscms.transforms import rpy_to_matrix

SPHERE = ["--shape", "sphere", "--radius-m", "0.03", "--mass-kg", "0.1", "--posture", "folded", "--rotate", "Y:-30"]
CUBOID = ["--shape", "cuboid", "--half-extents-m", "0.02,0.035,0.025", "--mass-kg", "0.12", "--posture", "middle",
          "--kt-diag-n-per-m", "2000,200,100"]


def _touching(exp):
    """Fingertip sphere surface to object surface (m) per contact at the file's q_rad."""
    c = contact_points(forward_kinematics(exp.hand, exp.q0), exp.contacts)
    radii = np.array([exp.hand.fingers[f].tip_radius_m for f in exp.contacts.finger])
    return exp.obj.signed_distance(c) - radii


@pytest.mark.parametrize("args, shape", [(SPHERE, "sphere"), (CUBOID, "cuboid")])
def test_written_file_loads_touches_holds_and_runs(tmp_path, capsys, args, shape):
    """The grasp it writes is one the hand can take: tips on the surface, every other link at
    least the fit's 3 mm from the object, no two fingers overlapping, a squeeze of normal forces
    that balances without friction; a box's orientation and faces are stated."""
    out = tmp_path / "mine.toml"
    assert main(["experiment", "new", str(out), *args]) == 0
    assert out.is_file()
    e = load_experiment(out)
    assert e.name == "mine" and type(e.obj).__name__.lower() == shape
    assert np.abs(_touching(e)).max() < 1e-4                 # every fingertip on the surface
    assert e.hand.within_limits(e.q0).all()
    clear, tip_depth, overlap, left = posture_clearances(e.hand, e.contacts, e.obj, e.q0)
    assert clear > 0.003 - 1e-4 and tip_depth < 0.0025 + 1e-4 and overlap < 1e-4 and left < 1e-3, (clear, tip_depth,
                                                                                                   overlap, left)
    if shape == "cuboid":
        np.testing.assert_allclose(e.obj.pose[:3, :3], rpy_to_matrix(BOX_RPY_RAD), atol=1e-12)
        assert tuple(e.faces) == ("-x", "+x", "+x")
        # the default orientation is the built-in crackers pack's
        np.testing.assert_allclose(load_experiment("crackers").obj.pose[:3, :3], rpy_to_matrix(BOX_RPY_RAD), atol=1e-6)
    s = e.optimiser().initial(e.q0)
    assert s.in_contact.all() and s.stable.all()
    capsys.readouterr()
    assert main(["run", str(out), "--iterations", "3", "--json", "--no-progress"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["experiment"] == "mine" and row["iterations"] >= 1
    assert row["theta1"][1] < row["theta1"][0] or row["theta2"][1] < row["theta2"][0]


def test_the_choices_are_in_the_file(tmp_path):
    # (with the ring, a 35 mm apple finds no grip that keeps the links clear and balances; a 40 mm one does)
    text = new_experiment(NewExperiment("ring4", "sphere", (0.04,), 0.2, posture="folded",
                                        fingers=("thumb", "index", "middle", "ring"), rotate=("Z", 45.0),
                                        gravity_palm_m_s2=(-9.81, 0.0, 0.0), seed=3, iterations=7))
    p = tmp_path / "ring4.toml"
    p.write_text(text)
    e = load_experiment(p)
    assert [e.hand.fingers[f].name for f in e.contacts.finger] == ["thumb", "index", "middle", "ring"]
    assert e.obj.radius_m == 0.04 and e.obj.mass_kg == 0.2 and e.posture == "folded"
    np.testing.assert_array_equal(e.gravity_palm, [-9.81, 0.0, 0.0])
    assert e.config.seed == 3 and e.config.iterations == 7
    assert e.target_label.startswith("Rot(Z, 45 deg)")


def test_given_joint_angles_start_the_grasp(tmp_path):
    q = named_postures()["folded"][1]
    text = new_experiment(NewExperiment("q", "sphere", (0.032,), 0.1, q_rad=tuple(q), kt_diag_n_per_m=(100, 2000, 200)))
    p = tmp_path / "q.toml"
    p.write_text(text)
    e = load_experiment(p)
    assert np.abs(_touching(e)).max() < 1e-4
    assert np.abs(e.q0 - q).max() < 0.5                       # near where it started


def test_a_typo_in_the_written_file_is_refused_by_name(tmp_path):
    out = tmp_path / "typo.toml"
    assert main(["experiment", "new", str(out), *SPHERE]) == 0
    out.write_text(out.read_text().replace("mass_kg = ", "mass = "))
    with pytest.raises(GraspInputError, match=re.escape("typo.toml: [object (sphere)]: unknown keys ['mass']")):
        load_experiment(out)
    assert main(["run", str(out), "--iterations", "1", "--no-progress"]) == 2


@pytest.mark.parametrize("change, msg", [
    (["--radius-m", "-0.03"], "radius_m: must be > 0"),
    (["--rotate", "Q:30"], "rotate: expected (axis X, Y or Z"),
    (["--rotate", "Y30"], "--rotate: expected AXIS:DEG"),
    (["--posture", "curled"], "posture: expected one of ['extended', 'folded', 'middle']"),
    (["--fingers", "thumb,pinky"], "unknown name 'pinky'"),
    (["--fingers", "thumb,thumb"], "fingers: each finger once"),
    (["--mass-kg", "-1"], "mass_kg: must be >= 0"),
    (["--frame", "world"], "frame: expected one of"),
    (["--center-m", "0.1,0.0"], "center_m: expected shape 3"),
    (["--faces=+x,-x,+x"], "faces: only for a cuboid"),
    (["--rpy-rad", "0,0.1,0"], "rpy_rad: only for a cuboid"),
])
def test_bad_choices_are_named_and_nothing_is_written(tmp_path, capsys, change, msg):
    args = list(SPHERE)
    for i in range(0, len(change), 2):
        key = change[i].split("=")[0]
        if key in args and "=" not in change[i]:
            args[args.index(key) + 1] = change[i + 1]
        else:
            args += change[i:i + 2]
    out = tmp_path / "bad.toml"
    assert main(["experiment", "new", str(out), *args]) == 2
    assert msg in capsys.readouterr().err
    assert not out.exists()


def test_usage_errors_exit_2(tmp_path, capsys):
    out = tmp_path / "u.toml"
    for args in (["--shape", "sphere", "--mass-kg", "0.1", "--posture", "folded"],           # no target
                 ["--shape", "cone", "--radius-m", "0.03", "--mass-kg", "0.1", "--posture", "folded",
                  "--rotate", "Y:30"],
                 ["--shape", "cuboid", "--radius-m", "0.03", "--mass-kg", "0.1", "--posture", "folded",
                  "--rotate", "Y:30"]):
        assert _exit_code(["experiment", "new", str(out), *args]) == 2
    assert _exit_code(["experiment"]) == 2
    assert not out.exists()


def _exit_code(argv):
    """main's return value, or argparse's exit code."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def test_an_existing_file_needs_force(tmp_path, capsys):
    out = tmp_path / "e.toml"
    out.write_text("keep")
    assert main(["experiment", "new", str(out), *SPHERE]) == 2
    assert "exists" in capsys.readouterr().err and out.read_text() == "keep"
    assert main(["experiment", "new", str(out), *SPHERE, "--force"]) == 0
    assert load_experiment(out).name == "e"


def test_no_touching_posture_is_a_failure_exit_1(tmp_path, capsys):
    """An object far too large for the posture: no grasp is synthesised, nothing written."""
    out = tmp_path / "big.toml"
    args = list(SPHERE)
    args[args.index("--radius-m") + 1] = "0.4"
    assert main(["experiment", "new", str(out), *args]) == 1
    assert "no initial grasp" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(SynthesisError):
        new_experiment(NewExperiment("big", "sphere", (0.4,), 0.1, posture="folded", rotate=("Y", 30.0)))


def test_a_box_no_grip_reaches_names_what_to_change(tmp_path, capsys):
    """The box with its axes the palm's (rpy 0): thumb on -x, index and middle on +x would need the
    fingers to reach around it through it - no touching posture keeps the links out, and the
    message says what else may grip it; nothing is written."""
    out = tmp_path / "square.toml"
    assert main(["experiment", "new", str(out), *CUBOID, "--rpy-rad", "0,0,0"]) == 1
    err = capsys.readouterr().err
    assert "no initial grasp" in err and "another orientation rpy_rad, other faces or another posture" in err
    assert not out.exists()


def test_help_explains(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["experiment", "new", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for word in ("--posture", "--rotate AXIS:DEG", "--kt-diag-n-per-m", "synthesised", "Exit codes", "extended"):
        assert word in text
