"""allegro-sim's command line: help, option validation and exit codes, palm orientation."""

from __future__ import annotations

import numpy as np
import pytest

from allegro_tools.sim import cli
from allegro_tools.sim.physics import GRAVITY_PRESETS
from allegro_protocol import channels


def test_help_documents_every_option(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    for action in cli._parser()._actions:
        for opt in action.option_strings:
            assert opt in text
        if action.option_strings and action.dest != "help":
            assert action.help and len(action.help) > 15, action.dest
    for word in (channels.SIM_TRUTH, channels.SIM_CONTROL, "Exit status", "apple", "crackers"):
        assert word in text


@pytest.mark.parametrize("argv, message", [
    (["--torque-timeout-ms", "0"], "torque_timeout_ms"),
    (["--palm", "palm-up", "--gravity-palm", "0", "0", "-9.81"], "palm orientation once"),
    (["--object", "custom", "--object-shape", "sphere"], "custom object needs"),
    (["--object", "apple", "--object-size", "0.5"], "no initial grasp|touches"),
    (["--seed", "-1"], "seed"),
    (["--encoder-noise-counts", "nan"], "noise"),
    (["--pwm-per-nm", "0"], "pwm_per_nm"),
    (["--lockstep-wait-ms", "0"], "lockstep_wait_s"),
    (["--device-id", "7"], "device_id"),
    (["--experiment", "apple1", "--object", "apple"], "not with --object"),
    (["--experiment", "apple1", "--palm", "palm-up"], "not with --palm"),
    (["--experiment", "nonexistent-experiment9"], "nonexistent-experiment9"),
    (["--perturb-seed", "-1"], "perturbation_seed"),
])
def test_bad_options_exit_2_with_a_clear_message(argv, message, capsys):
    assert cli.main(argv + ["--no-lcm", "--channel", "nonexistent-can9"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("allegro-sim: ")
    assert any(m in err for m in message.split("|")), err


def test_unopenable_bus_exits_1(capsys):
    assert cli.main(["--no-lcm", "--channel", "nonexistent-can9"]) == 1
    assert "cannot open CAN bus nonexistent-can9" in capsys.readouterr().err


def test_a_bad_bus_spec_is_named(capsys):
    assert cli.main(["--no-lcm", "--channel", "pcan:USB1"]) == 1
    assert "unknown CAN interface 'pcan'" in capsys.readouterr().err


def test_a_perturbed_hand_says_what_it_drew(capsys):
    """--perturb-seed: the hand varies (perturbation.REALISTIC) and says how before it opens the bus."""
    assert cli.main(["--object", "cube", "--perturb-seed", "4", "--no-lcm", "--channel", "nonexistent-can9"]) == 1
    err = capsys.readouterr().err
    assert "perturbed hand (seed 4): object size x" in err and "initial posture moved up to" in err
    cfg = cli._configs(cli._parser().parse_args(["--object", "cube", "--perturb-seed", "4"]))
    assert cfg.perturbation.initial_posture_rad > 0 and cfg.perturbation_seed == 4
    assert not cli._configs(cli._parser().parse_args([])).perturbation.any


def test_unknown_option_is_a_usage_error():
    with pytest.raises(SystemExit) as e:
        cli.main(["--no-such-option"])
    assert e.value.code == 2


def test_palm_orientation_ways_agree():
    assert cli.gravity_palm(None, None, None) == GRAVITY_PRESETS["palm-up"]
    np.testing.assert_allclose(cli.gravity_palm(None, [0.0, -90.0, 0.0], None), GRAVITY_PRESETS["palm-up"], atol=1e-12)
    np.testing.assert_allclose(cli.gravity_palm(None, [0.0, 90.0, 0.0], None), GRAVITY_PRESETS["palm-down"], atol=1e-12)
    np.testing.assert_allclose(cli.gravity_palm(None, [180.0, 0.0, 0.0], None), GRAVITY_PRESETS["fingers-down"], atol=1e-12)
    np.testing.assert_allclose(cli.gravity_palm(None, [0.0, 0.0, 37.0], None), GRAVITY_PRESETS["fingers-up"], atol=1e-12)
    assert cli.gravity_palm(None, None, [1.0, 2.0, 3.0]) == (1.0, 2.0, 3.0)


@pytest.mark.parametrize("rpy", [[0.0, -90.0, 0.0], [0.0, 90.0, 0.0], [180.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
def test_imu_quaternion_matches_gravity(rpy):
    g = cli.gravity_palm(None, rpy, None)
    q = np.array(cli.imu_quat_raw(rpy, g)) / cli.IMU_UNIT
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-4)
    # the quaternion rotates palm -> world: palm-frame gravity becomes world -z
    w, v = q[0], q[1:]
    rotated = g + 2 * w * np.cross(v, g) + 2 * np.cross(v, np.cross(v, g))
    np.testing.assert_allclose(rotated, [0, 0, -9.81], atol=2e-3)
    q_preset = np.array(cli.imu_quat_raw(None, g)) / cli.IMU_UNIT   # from gravity alone: same tilt
    rotated = g + 2 * q_preset[0] * np.cross(q_preset[1:], g) + 2 * np.cross(q_preset[1:], np.cross(q_preset[1:], g))
    np.testing.assert_allclose(rotated, [0, 0, -9.81], atol=2e-3)


def test_export_to_stdout(capsys):
    assert cli.main(["--export-model", "-"]) == 0
    assert 'format = "allegro-hand-model/1"' in capsys.readouterr().out
