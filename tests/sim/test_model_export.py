"""`allegro-sim --export-model`: the hand model file describes the simulated bodies exactly - the
gravity torque computed from the file by the format's formula equals MuJoCo's."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from allegro_tools.sim.cli import main
from allegro_tools.sim.model_export import model_toml
from allegro_tools.sim.physics import GRAVITY_PRESETS, HandPhysics, PhysicsConfig


def _rot_quat(w, x, y, z):
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _rot_axis(axis, angle):
    k = np.asarray(axis, float)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def gravity_torque_from_file(model: dict, q: np.ndarray, g_palm: np.ndarray) -> np.ndarray:
    """firmware/README.md, "Hand model file": tau_g_j = -sum_{b distal of j} (z_j x (c_b - o_j)) . (m_b g)."""
    tau = np.zeros(16)
    for fi, finger in enumerate(model["fingers"]):
        rot, pos = np.eye(3), np.zeros(3)
        frames = []
        for ji, j in enumerate(finger["joints"]):
            pos = pos + rot @ np.array(j["xyz_m"])
            rot = rot @ _rot_quat(*j["quat_wxyz"])
            z = rot @ np.array(j["axis"])
            rot = rot @ _rot_axis(j["axis"], q[4 * fi + ji])
            coms = [(b["mass_kg"], pos + rot @ np.array(b["com_m"])) for b in j["bodies"]]
            frames.append((pos.copy(), z, coms))
        for ji, (o, z, _) in enumerate(frames):
            for _, _, coms in frames[ji:]:
                for m, c in coms:
                    tau[4 * fi + ji] -= np.dot(np.cross(z, c - o), m * g_palm)
    return tau


@pytest.fixture(scope="module")
def model_file():
    return tomllib.loads(model_toml(HandPhysics(PhysicsConfig())))


def test_file_structure(model_file):
    assert model_file["format"] == "allegro-hand-model/1"
    assert [f["name"] for f in model_file["fingers"]] == ["index", "middle", "ring", "thumb"]
    for f in model_file["fingers"]:
        assert len(f["joints"]) == 4
        for j in f["joints"]:
            assert np.linalg.norm(j["quat_wxyz"]) == pytest.approx(1.0, abs=1e-8)
            assert np.linalg.norm(j["axis"]) == pytest.approx(1.0)
            assert j["lower_rad"] < j["upper_rad"] and 1 <= len(j["bodies"]) <= 4
    assert model_file["fingers"][3]["joints"][0]["lower_rad"] == 0.263


@pytest.mark.parametrize("gravity", [*GRAVITY_PRESETS.values(), (3.0, -5.0, 7.5)])
def test_gravity_torque_from_the_file_matches_the_simulation(model_file, gravity):
    p = HandPhysics(PhysicsConfig(gravity_palm_m_per_s2=gravity))
    rng = np.random.default_rng(7)
    lo, hi = p.model.jnt_range[:16, 0], p.model.jnt_range[:16, 1]
    for _ in range(20):
        q = rng.uniform(lo, hi)   # hand joints are the first 16, already in bus order
        expected = p.tau_gravity_nm(q)
        np.testing.assert_allclose(gravity_torque_from_file(model_file, q, np.array(gravity)), expected, atol=2e-8)
    if any(gravity):
        assert np.abs(expected).max() > 5e-3   # the comparison is not between zeros


def test_export_model_option_writes_the_file(tmp_path, capsys):
    out = tmp_path / "hand.model.toml"
    assert main(["--export-model", str(out)]) == 0
    assert out.read_text() == model_toml(HandPhysics(PhysicsConfig()))
    assert main(["--export-model", str(tmp_path / "missing" / "x.toml")]) == 1
    assert "cannot write" in capsys.readouterr().err
