import json
import re

import numpy as np
import pytest
from cdscms import transforms as tf
from cdscms._validate import GraspInputError
from cdscms.cli import main
from cdscms.experiment import builtin_experiments, load_experiment

NAMES = ["apple1", "apple2", "apple3", "cube", "crackers", "orange"]


def test_six_experiments_load_and_hold():
    assert sorted(p.stem for p in builtin_experiments()) == sorted(NAMES)
    for n in NAMES:
        e = load_experiment(n)
        assert set(e.paper) == {"theta1", "theta2", "beta", "alpha", "pcr"}
        opt = e.optimiser()
        s = opt.initial(e.q0)
        assert s.in_contact.all() and s.stable.all()
        # the paper's problems: every initial axis error within 5 deg of its Table I / II value
        assert abs(s.theta1_deg - e.paper["theta1"][0]) <= 5.0, (n, s.theta1_deg)
        assert abs(s.theta2_deg - e.paper["theta2"][0]) <= 5.0, (n, s.theta2_deg)
        # the paper's vertical mount: fingers up, gravity along -z of the palm
        np.testing.assert_allclose(e.gravity_palm, [0.0, 0.0, -9.81])
    # apple1 and apple2 start from the same grasp, apple3 from another
    a1, a2, a3 = (load_experiment(n) for n in ("apple1", "apple2", "apple3"))
    np.testing.assert_array_equal(a1.q0, a2.q0)
    assert not np.allclose(a1.q0, a3.q0)


@pytest.mark.parametrize("edit, msg", [
    (lambda s: s.replace('shape = "sphere"', 'shape = "cone"'), "object.shape"),
    (lambda s: s.replace("[target]", "[targets]"), "top level: unknown keys ['targets']"),
    (lambda s: re.sub(r'\[target\][^\n]*\nframe = "paper"\nrotate = \{ axis = "Y", angle_deg = 45.0 \}\n', "", s),
     "[target]: required table missing"),
    (lambda s: s.replace('frame = "paper"', 'frame = "world"'), "target.frame: expected one of"),
    (lambda s: s.replace('frame = "paper"', 'frame = "paper"\npaper_hand = "both"'), "target.paper_hand"),
    (lambda s: s.replace("seed = 0", "seeds = 0"), "[optimisation]: unknown keys ['seeds']"),
    (lambda s: s.replace("iterations = 25", "iterations = 2.5"), "optimisation.iterations: expected int, got 2.5"),
    (lambda s: s.replace("iterations = 25", "iterations = 25\nclearance = 1"),
     "optimisation.clearance: expected bool, got 1"),
    (lambda s: s.replace('name = "apple1"', "name = 3"), "name: expected a string, got 3"),
    (lambda s: s.replace('posture = "extended"', "posture = 1"), "initial.posture: expected a string, got 1"),
    (lambda s: s.replace('contacts = ["thumb", "index", "middle"]', 'contacts = "thumb"'),
     "hand.contacts: expected a list of finger names"),
    (lambda s: s.replace('posture = "extended"', 'posture = "extended"\nfaces = ["+x", "+q", "-x"]'),
     "initial.faces: expected 3 of"),
    (lambda s: s.replace('axis = "Y"', 'axis = "W"'), "target.rotate.axis"),
    (lambda s: s.replace("radius_m = 0.039", "radius_m = -1"), "object.radius_m: must be > 0"),
    (lambda s: re.sub(r"^q_rad = \[[-\d.]+", "q_rad = [3.2", s, count=1, flags=re.M), "outside the joint limits"),
    (lambda s: s + "\n[[broken", "not valid TOML"),
    # unknown keys in every table are refused, a missing key is reported as missing
    (lambda s: s.replace("mass_kg = 0.15", "mass = 0.18"), "[object (sphere)]: unknown keys ['mass']"),
    (lambda s: s.replace('model = "allegro_v4_right"', 'model = "allegro_v4_right"\nfingers = 3'), "[hand]: unknown keys ['fingers']"),
    (lambda s: s.replace('posture = "extended"', 'postur = "extended"'), "[initial]: unknown keys ['postur']"),
    (lambda s: s.replace("theta1 = [44.81", "theta_1 = [44.81"), "[paper]: unknown keys ['theta_1']"),
    (lambda s: s.replace("table = \"I\"", "tabel = \"I\""), "top level: unknown keys ['tabel']"),
    (lambda s: s.replace('rotate = { axis = "Y", angle_deg = 45.0 }', 'rotate = { axis = "Y", angle = 45.0 }'),
     "[target.rotate]: unknown keys ['angle']"),
    (lambda s: s.replace("radius_m = 0.039\n", ""), "object.radius_m: required key missing"),
    (lambda s: re.sub(r"center_m = \[[^\]]*\]\n", "", s), "object.center_m: required key missing"),
    (lambda s: s.replace('shape = "sphere"\n', ""), "object.shape: required key missing"),
    (lambda s: s.replace('rotate = { axis = "Y", angle_deg = 45.0 }', 'rotate = { axis = "Y" }'),
     "target.rotate.angle_deg: required key missing"),
    (lambda s: s.replace("radius_m = 0.039", "half_extents_m = [0.03, 0.03, 0.03]"),
     "[object (sphere)]: unknown keys ['half_extents_m']"),
])
def test_bad_files(tmp_path, edit, msg):
    """Each mistake is refused with a message naming the file and the key (or value)."""
    src = load_experiment("apple1").path.read_text()
    p = tmp_path / "x.toml"
    p.write_text(edit(src))
    with pytest.raises(GraspInputError, match=re.escape(msg)) as exc:
        load_experiment(p)
    assert "x.toml" in str(exc.value)


def test_unknown_name():
    with pytest.raises(GraspInputError, match="not found"):
        load_experiment("banana")


def test_cli_run_json(capsys):
    assert main(["run", "apple2", "--iterations", "1", "--json", "--no-progress"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["experiment"] == "apple2" and r["iterations"] == 1 and len(r["steps"]) == 2
    assert r["steps"][1]["Ke"] < r["steps"][0]["Ke"] and r["stable_throughout"]    # eq. (3) falls
    assert r["paper"]["theta1"] == [38.25, 18.5]


def test_cli_run_table_row(capsys):
    assert main(["run", "crackers", "--iterations", "1", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "init (paper)" in out and "final (measured, it 1)" in out and "theta1" in out
    assert main(["run", "nope", "--no-progress"]) == 2


def test_cli_run_plot(capsys, tmp_path):
    out = tmp_path / "run.png"
    assert main(["run", "orange", "--iterations", "1", "--plot", str(out), "--no-progress"]) == 0
    assert out.stat().st_size > 10_000 and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_automated_initial_grasp(tmp_path):
    e = load_experiment("apple1")
    flex = [1, 2, 3, 5, 6, 7, 13, 14, 15]
    pre, closed = e.q0.copy(), e.q0.copy()
    pre[flex] -= 0.2
    closed[flex] += 0.2
    src = e.path.read_text()
    start = src.index("q_rad = [")
    end = src.index("]", start) + 1
    fmt = lambda v: "[" + ", ".join(repr(float(x)) for x in v) + "]"
    p = tmp_path / "auto.toml"
    p.write_text(src[:start] + f"pregrasp_rad = {fmt(pre)}\nclosed_rad = {fmt(closed)}" + src[end:])
    a = load_experiment(p)
    np.testing.assert_allclose(a.q0, e.q0, atol=2e-3)      # closing stops where the tips touch
    s = a.optimiser().initial(a.q0)
    assert s.in_contact.all() and s.stable.all()
    p.write_text(src[:start] + f"pregrasp_rad = {fmt(pre)}" + src[end:])
    with pytest.raises(GraspInputError, match="pregrasp_rad and closed_rad"):
        load_experiment(p)



def test_a_path_without_toml_suffix_is_a_path(tmp_path):
    p = tmp_path / "my_apple"
    p.write_text(load_experiment("apple1").path.read_text().replace('name = "apple1"', 'name = "my_apple"'))
    e = load_experiment(str(p))
    assert e.name == "my_apple" and e.path == p
    with pytest.raises(GraspInputError, match="not found"):
        load_experiment(str(tmp_path / "no_such_file"))


def _with_target(tmp_path, name, lines):
    src = load_experiment(name).path.read_text()
    p = tmp_path / f"{name}_t.toml"
    p.write_text(re.sub(r'frame = "paper"\n', lines, src))
    return load_experiment(p)


def test_target_frames(tmp_path):
    """The paper's frame is the palm's axes; the SynGrasp example's world frame turns X and Y
    by 90 deg about the fingers; a left-hand target is mirrored across the sagittal plane."""
    cube = load_experiment("cube")
    np.testing.assert_allclose(cube.target, np.diag([2000.0, 100.0, 200.0]))
    sg = _with_target(tmp_path, "cube", 'frame = "syngrasp-example"\n')
    np.testing.assert_allclose(sg.target, np.diag([100.0, 2000.0, 200.0]), atol=1e-9)
    assert "syngrasp-example frame" in sg.target_label
    # Rot(Z) of a left hand is Rot(Z, -angle) of this right hand; Rot(Y) is its own mirror image
    a2 = load_experiment("apple2")
    left = _with_target(tmp_path, "apple2", 'frame = "paper"\npaper_hand = "left"\n')
    np.testing.assert_allclose(a2.target[1], tf.rot_z(np.radians(45.0)), atol=1e-12)
    np.testing.assert_allclose(left.target[1], tf.rot_z(np.radians(-45.0)), atol=1e-12)
    assert "left hand, mirrored" in left.target_label
    a1l = _with_target(tmp_path, "apple1", 'frame = "paper"\npaper_hand = "left"\n')
    np.testing.assert_allclose(a1l.target[1], load_experiment("apple1").target[1], atol=1e-12)
    # the initial errors do not see the mirror (|angle| between an axis and its image)
    e0, e1 = a2.optimiser().initial(a2.q0), left.optimiser().initial(left.q0)
    assert abs(e0.theta1_deg - e1.theta1_deg) < 1e-9 and abs(e0.theta2_deg - e1.theta2_deg) < 1e-9


@pytest.mark.parametrize("value, msg", [("[0.0, 1.0]", "object.rpy_rad: expected shape 3"),
                                        ('"x"', "object.rpy_rad: not a numeric array"),
                                        ("[0.0, nan, 0.0]", "object.rpy_rad: contains NaN")])
def test_a_cuboids_orientation_is_checked(tmp_path, value, msg):
    """A cuboid's `rpy_rad` (palm <- box axes, R = Rz Ry Rx) is read into its pose; a bad one is
    named, and a file without it is the identity (older files load as before)."""
    exp = load_experiment("crackers")
    roll, pitch, yaw = tf.matrix_to_rpy(exp.obj.pose[:3, :3])
    assert (roll, yaw) == pytest.approx((0.0, 0.0)) and pitch == pytest.approx(-np.pi / 4, abs=1e-6)
    src = exp.path.read_text()
    p = tmp_path / "x.toml"
    p.write_text(re.sub(r"^rpy_rad = .*$", "", src, flags=re.M))
    np.testing.assert_array_equal(load_experiment(p).obj.pose[:3, :3], np.eye(3))
    p.write_text(re.sub(r"^rpy_rad = .*$", f"rpy_rad = {value}", src, flags=re.M))
    with pytest.raises(GraspInputError, match=re.escape(msg)):
        load_experiment(p)
