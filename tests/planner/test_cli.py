"""`cdscms analyze`: the JSON contract, consistency of the result, and bad-input handling."""
import json
import subprocess
import sys

import numpy as np
import pytest

from cdscms.cli import main
from cdscms.examples import apple_grasp_json


def _run(capsys, doc, tmp_path, *extra):
    p = tmp_path / "grasp.json"
    p.write_text(json.dumps(doc) if not isinstance(doc, str) else doc)
    rc = main(["analyze", str(p), *extra])
    out = capsys.readouterr()
    return rc, out.out, out.err


REQUIRED = ["contact_points", "normals", "G", "J", "Kc", "K", "Kt", "Kt_singular_values", "Kt_axes",
            "E_projector", "dim_E", "lambda", "cost", "pcr", "sigma", "stable"]


def test_apple_result(capsys, tmp_path):
    doc = apple_grasp_json()
    doc["Kt_d"] = {"axis": [0, 1, 0], "angle_deg": 45}
    doc["stabilise"] = True
    rc, out, err = _run(capsys, doc, tmp_path)
    assert rc == 0 and err == ""
    r = json.loads(out)
    for k in REQUIRED + ["theta1_deg", "theta2_deg", "beta", "Ke", "stabilisation"]:
        assert k in r, k
    assert r["pcr"] == pytest.approx(r["nc"] / r["cost"])
    G, lam, w = np.array(r["G"]), np.array(r["lambda"]), np.array(doc["w"])
    np.testing.assert_allclose(G @ lam + w, 0, atol=1e-9)
    sv = np.array(r["Kt_singular_values"])
    assert np.all(np.diff(sv) < 0)
    U, Kt = np.array(r["Kt_axes"]), np.array(r["Kt"])
    np.testing.assert_allclose(Kt @ U, U * sv, rtol=1e-9, atol=1e-6)
    assert len(r["sigma"]) == 3 and len(r["sigma"][0]) == 3 and r["dim_E"] == 3
    assert r["beta"] == pytest.approx(0, abs=1e-9) and r["theta1_deg"] > 30
    assert r["stabilisation"]["ok"] is True


def test_custom_dh_hand(capsys, tmp_path):
    fingers = []
    for i, ang in enumerate(np.radians([0, 120, 240])):
        c, s = np.cos(ang), np.sin(ang)
        base = [[c, -s, 0, 0.04 * c], [s, c, 0, 0.04 * s], [0, 0, 1, 0], [0, 0, 0, 1]]
        fingers.append({"name": f"f{i}", "base": base,
                        "dh": [[np.pi / 2, 0.0, 0.0, 0.0], [0.0, 0.05, 1.2, 0.0], [0.0, 0.04, 0.8, 0.0]]})
    doc = {"hand": {"fingers": fingers}, "q": [0.0] * 9, "contacts": [{"finger": i} for i in range(3)],
           "object": {"center": [0, 0, 0.05]}, "kq": [2.0] * 9, "Cs": 1e-4}
    rc, out, err = _run(capsys, doc, tmp_path)
    assert rc == 0, err
    r = json.loads(out)
    assert np.array(r["J"]).shape == (9, 9) and r["dim_E"] == 3


def test_a_dh_hand_with_mirrored_finger_bases_is_analysed(capsys, tmp_path):
    """SynGrasp's paradigmatic three-fingered hand mirrors finger bases (det -1). Accepted; the
    output names the mirrored fingers and says which sign SynGrasp's J would have; J is dFK/dq."""
    fingers = []
    for i, ang in enumerate(np.radians([0, 120, 240])):
        c, s = np.cos(ang), np.sin(ang)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ np.diag([1.0, -1.0 if i == 1 else 1.0, 1.0])
        base = np.eye(4)
        base[:3, :3], base[:3, 3] = R, [0.04 * c, 0.04 * s, 0.0]
        fingers.append({"name": f"f{i}", "base": base.tolist(),
                        "dh": [[np.pi / 2, 0.0, 0.0, 0.0], [0.0, 0.05, 1.2, 0.0], [0.0, 0.04, 0.8, 0.0]]})
    q = [0.1, 0.3, 0.2] * 3
    doc = {"hand": {"fingers": fingers}, "q": q, "contacts": [{"finger": i} for i in range(3)],
           "object": {"center": [0, 0, 0.05]}, "kq": [2.0] * 9, "Cs": 1e-4}
    rc, out, err = _run(capsys, doc, tmp_path)
    assert rc == 0, err
    r = json.loads(out)
    assert r["reflected_fingers"] == ["f1"] and "-dFK/dq" in r["jacobian_convention"]
    # J against finite differences of the contact points the program itself reports
    J = np.array(r["J"])
    for s in range(9):
        pts = []
        for h in (1e-6, -1e-6):
            d = dict(doc, q=[x + (h if k == s else 0.0) for k, x in enumerate(q)])
            _, o, _ = _run(capsys, d, tmp_path)
            pts.append(np.array(json.loads(o)["contact_points"]).ravel())
        np.testing.assert_allclose(J[:, s], (pts[0] - pts[1]) / 2e-6, atol=1e-7)


@pytest.mark.parametrize("mutate, msg", [
    (lambda d: d.pop("q"), "q: required field missing"),
    (lambda d: d.update(q=[0] * 15), "q: expected shape 16, got (15,)"),
    (lambda d: d.update(q=[0] * 15 + ["x"]), "q: not a numeric array"),
    (lambda d: d.update(hand={"model": "nope"}), "hand.model: unknown model 'nope'"),
    (lambda d: d.update(hand={"mjcf": "missing.xml"}), "hand.mjcf: file not found"),
    (lambda d: d.update(contacts=[{"finger": "pinky"}]), "contacts[0].finger: unknown name 'pinky'"),
    (lambda d: d.update(object={"sphere": {"center": [0, 0, 0]}}), "object.sphere.radius: required field missing"),
    (lambda d: d.update(object={"cube": {}}), "object: give exactly one of"),
    (lambda d: d.update(kq={"beta": 1}), "kq: expected a list"),
    (lambda d: d.update(kq=[1.0] * 16 + [2.0]), "kq: expected shape 16"),
    (lambda d: d.update(Cs=-1), "Cs: must be > 0"),
    (lambda d: d.update(w=[0, 0, 1]), "w: expected shape 6"),
    (lambda d: d.update(f_min=40), "need f_min < f_max"),
    (lambda d: d.update(Kt_d=[[1, 0], [0, 1]]), "Kt_d: expected shape 3x3"),
    (lambda d: d.update(normals=[[0, 0, 1]] * 2), "normals: expected shape 3x3"),
    (lambda d: d.update(extra=1), "grasp: unknown keys ['extra']"),
])
def test_bad_input_files(capsys, tmp_path, mutate, msg):
    doc = apple_grasp_json()
    mutate(doc)
    rc, out, err = _run(capsys, doc, tmp_path)
    assert rc == 2 and out == "" and msg in err


def test_not_json(capsys, tmp_path):
    rc, out, err = _run(capsys, "{nope", tmp_path)
    assert rc == 2 and "not valid JSON (line 1" in err


def test_missing_file(capsys, tmp_path):
    assert main(["analyze", str(tmp_path / "none.json")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_help_and_example(capsys):
    with pytest.raises(SystemExit) as e:
        main(["analyze", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "Input keys" in out and "allegro_v4_right" in out
    assert main(["analyze", "--example"]) == 0
    assert json.loads(capsys.readouterr().out)["hand"] == {"model": "allegro_v4_right"}


def test_module_entry_point(tmp_path):
    p = tmp_path / "g.json"
    p.write_text(json.dumps(apple_grasp_json()))
    r = subprocess.run([sys.executable, "-m", "cdscms.cli", "analyze", "--compact", str(p)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and json.loads(r.stdout)["nc"] == 3
