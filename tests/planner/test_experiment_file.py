"""experiment_file.py: the rig's view of a planner experiment file, and its errors."""
import pytest

from cdscms.experiment import load_experiment
from cdscms.experiment_file import ALL_EXPERIMENTS, EXPERIMENTS_DIR, experiment_setup


def test_experiment_setup_of_the_builtin_apple():
    exp = experiment_setup("apple1")
    assert exp.path == EXPERIMENTS_DIR / "apple1.toml" and exp.name == "apple1"
    assert exp.object_name == "apple"
    assert exp.gravity_palm_m_per_s2 == (0.0, 0.0, -9.81)          # the paper's vertical mount
    assert exp.grasp_posture_rad == tuple(load_experiment("apple1").q0)        # the file's [initial] q_rad


def test_experiment_setup_errors(tmp_path):
    with pytest.raises(ValueError, match="not found.*apple1"):
        experiment_setup("no_such_case")
    bad = tmp_path / "x.toml"
    bad.write_text('name = "x"\ngravity_palm_m_s2 = [0, "a", 1]\n')
    with pytest.raises(ValueError, match="gravity_palm_m_s2"):
        experiment_setup(str(bad))
    bad.write_text('name = "x"\n[initial]\nq_rad = [0.1, 0.2]\n')
    with pytest.raises(ValueError, match="q_rad must be 16 numbers"):
        experiment_setup(str(bad))
    bad.write_text("name = \n")
    with pytest.raises(ValueError, match="not valid TOML"):
        experiment_setup(str(bad))


def test_every_builtin_experiment_has_what_the_rig_needs():
    assert sorted(ALL_EXPERIMENTS) == sorted(p.stem for p in EXPERIMENTS_DIR.glob("*.toml"))
    for name in ALL_EXPERIMENTS:
        exp = experiment_setup(name)
        assert exp.object_name in ("apple", "orange", "cube", "crackers")
        assert len(exp.grasp_posture_rad) == 16
        assert set(exp.paper) == {"theta1", "theta2", "beta", "alpha", "pcr"}
