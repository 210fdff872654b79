"""allegro-ablation end to end, reduced (one case, one or two repetitions per method, one or two
iterations): the native hand (allegro-sim physics + allegro-fw's core) runs the execute loop, and
the physics decides held or dropped; the sweep on a 2-worker Dask LocalCluster gives the serial
run's outcomes. The full statistics are measured by hand (planner/README.md)."""
from __future__ import annotations

import json

import numpy as np
import pytest
from allegro_lcm import lcmt_allegro_status

pytest.importorskip("allegro_core_py", reason="allegro_core_py not built (make build with pybind11-dev)")

from allegro_tools.sim.ablation import (RunOutcome, main, read_csv, run_ablation, run_once, summary,  # noqa: E402
                                        wilson_interval_pct, write_csv)
from allegro_tools.sim.firmware_config import FW_MODEL, firmware_config_text  # noqa: E402
from allegro_tools.sim.native_hand import NativeHand, NativeHandConfig  # noqa: E402
from cdscms.experiment import EXPERIMENTS_DIR  # noqa: E402

G = (-9.81, 0.0, 0.0)


def hand(seed=0) -> NativeHand:
    return NativeHand(NativeHandConfig("apple", G, seed=seed), firmware_config_text(FW_MODEL, G), str(FW_MODEL.parent))


def test_a_limp_hand_drops_the_object():
    h = hand()
    h.poll()                     # never armed: the firmware sends zero torque
    h.release_sim_object()
    for _ in range(333):
        h.poll()
    assert h.dropped and h.max_object_slip_m > h.drop_threshold_m


def test_the_firmware_core_drives_the_physics():
    h = hand()
    h.send_command(1)            # COMMAND_ARM
    st = h.poll()[0]
    assert st.fw_state == lcmt_allegro_status.STATE_ARMED and not h.physics.joints_held
    q = st.q_rad + np.where(np.arange(16) == 1, 0.05, 0.0)
    assert h.status.session != 0
    h.send_setpoint(h.status.session, q, 4.0, np.ones(16), 1)
    for _ in range(100):
        st = h.poll()[0]
    assert st.fw_state == lcmt_allegro_status.STATE_TRACKING and h.status.setpoints_rejected == 0
    np.testing.assert_allclose(st.q_ref_rad, q)
    # the physics received the firmware's PWM as torque: the joint moved towards its reference
    assert st.q_rad[1] - q[1] + 0.05 > 0.02


def test_seeds_differ_and_repeat():
    a, b, c = hand(0), hand(0), hand(1)
    np.testing.assert_array_equal(a.object_home_m, b.object_home_m)
    assert not np.array_equal(a.object_home_m, c.object_home_m)


def test_reduced_ablation_end_to_end(capsys, tmp_path):
    runs_csv = tmp_path / "runs.csv"
    rc = main(["--cases", "apple1", "--repetitions", "1", "--iterations", "2", "--json", "--no-progress",
               "--workers", "2", "--csv", str(runs_csv)])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    runs = out["runs"]
    assert [(r["case"], r["method"], r["seed"]) for r in runs] == [("apple1", "full", 0), ("apple1", "ablation", 0)]
    for r in runs:
        assert r["error"] == "" and r["accepted_steps"] <= 2 and r["stop_reason"]
        assert r["held"] == (not r["dropped"])
        assert 0.0 <= r["max_object_slip_mm"] <= r["max_object_travel_mm"] + 200
        assert (r["object_size_factor"], r["max_encoder_offset_mrad"], r["max_posture_shift_deg"]) == (1.0, 0.0, 0.0)
    assert [(s["method"], s["runs"], s["paper_success"]) for s in out["summary"]] == [
        ("full", 1, "100 %"), ("ablation", 1, "10 %")]
    # the CSV holds the same runs, and the table can be made again from it
    assert read_csv(str(runs_csv)) == [RunOutcome(**r) for r in runs]
    assert main(["--from-csv", str(runs_csv), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == out


def test_a_dask_sweep_gives_the_serial_runs():
    """Same seeds, same outcomes: on a 2-worker LocalCluster (processes) and one after the other here;
    the perturbed hand, so that the seeds really differ."""
    kw = dict(cases=["apple1"], repetitions=2, methods=("full", "ablation"), iterations=1, final_hold_cycles=30,
              progress=False, perturb=True, first_seed=5)
    serial = run_ablation(serial=True, **kw)
    on_dask = run_ablation(workers=2, **kw)
    assert [(o.case, o.method, o.seed) for o in on_dask] == [
        ("apple1", "full", 5), ("apple1", "full", 6), ("apple1", "ablation", 5), ("apple1", "ablation", 6)]
    for a, b in zip(serial, on_dask):
        assert (a.case, a.method, a.seed, a.held, a.dropped, a.accepted_steps, a.stop_reason, a.error) == \
               (b.case, b.method, b.seed, b.held, b.dropped, b.accepted_steps, b.stop_reason, b.error)
        for f in ("max_object_slip_mm", "max_object_travel_mm"):   # BLAS threads may differ between processes
            assert getattr(a, f) == pytest.approx(getattr(b, f), rel=1e-3, abs=0.05), f
        for f in ("object_size_factor", "object_mass_factor", "friction_factor", "max_encoder_offset_mrad",
                  "max_posture_shift_deg"):
            assert getattr(a, f) == getattr(b, f), f
    assert serial[0].object_size_factor != serial[1].object_size_factor         # each seed its own hand
    assert serial[0].object_size_factor == serial[2].object_size_factor         # the same hand for both methods
    assert 0 < serial[0].max_posture_shift_deg < 20


def test_tables_quote_the_paper_and_its_doubt(tmp_path, capsys):
    """The table and the Markdown table of recorded runs: the paper's figure per case and method,
    the cube's ambiguous sentence stated wherever its figure appears."""
    runs = [RunOutcome("cube", m, s, held=s < 1, dropped=s >= 1, max_object_slip_mm=1.0 + s, max_object_travel_mm=9.0,
                       accepted_steps=3, stop_reason="iteration limit (3)") for m in ("full", "ablation") for s in range(3)]
    path = tmp_path / "runs.csv"
    write_csv(runs, str(path))
    assert main(["--from-csv", str(path), "--markdown"]) == 0
    md = capsys.readouterr().out
    assert "| cube | full | 1/3 | 33 % | 6-79 % | 100 % | 2 | 0 | 0 | 2.0 | 3.0 |" in md
    assert "| cube | ablation | 1/3 | 33 % | 6-79 % | 20 % (?) |" in md and "literally 80 % success" in md
    assert main(["--from-csv", str(path)]) == 0
    assert "literally 80 % success" in capsys.readouterr().out


def test_wilson_interval():
    assert wilson_interval_pct(20, 20) == pytest.approx((83.9, 100.0), abs=0.1)
    assert wilson_interval_pct(0, 20) == pytest.approx((0.0, 16.1), abs=0.1)
    lo, hi = wilson_interval_pct(4, 20)
    assert lo < 20 < hi and hi - lo > 25


def test_run_once_is_reproducible():
    a = run_once("apple1", "ablation", 3, iterations=1, final_hold_cycles=30)
    b = run_once("apple1", "ablation", 3, iterations=1, final_hold_cycles=30)
    assert a == b
    assert summary([a])[0]["held"] == int(a.held)
    assert a.final_hold_motion_mm >= abs(a.final_hold_slip_mm) - 1e-9   # |change of a vector| >= change of its norm


@pytest.mark.parametrize("argv, message", [
    (["--repetitions", "0"], "argument --repetitions/-n: must be >= 1, got 0"),
    (["--repetitions", "two"], "argument --repetitions/-n: expected an integer, got 'two'"),
    (["--iterations", "-1"], "argument --iterations: must be >= 0, got -1"),
    (["--final-hold-cycles", "-5"], "argument --final-hold-cycles: must be >= 0, got -5"),
    (["--noslip-iterations", "1001"], "argument --noslip-iterations: must be in 0..1000, got 1001"),
    (["--workers", "0"], "argument --workers: must be >= 1, got 0"),
    (["--first-seed", "-1"], "argument --first-seed: must be >= 0, got -1"),
    (["--workers", "2", "--serial"], "--workers is for the LocalCluster"),
    (["--scheduler", "tcp://127.0.0.1:1", "--serial"], "exclude each other"),
    (["--from-csv", "/nonexistent/runs.csv"], "not a run file"),
])
def test_bad_options_exit_2_naming_the_option(argv, message, capsys):
    """Each bad option is named with its value (argparse's usage error, exit 2), one at a time."""
    try:
        rc = main(argv)
    except SystemExit as exc:       # argparse's own error: usage and message on stderr
        rc = exc.code
    assert rc == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize("kw, message", [
    ({"noslip_iterations": -1}, "noslip_iterations must be an integer in 0..1000, got -1"),
    ({"final_hold_cycles": -1}, "final_hold_cycles must be an integer >= 0, got -1"),
    ({"seed": -1}, "seed must be an integer >= 0, got -1"),
])
def test_run_once_refuses_a_bad_option_instead_of_recording_a_run_that_could_not_start(kw, message):
    with pytest.raises(ValueError, match=message):
        run_once("apple1", "full", **{"seed": 0, **kw}, iterations=1)


def _apple_file(tmp_path, old: str, new: str):
    path = tmp_path / "apple1_changed.toml"
    text = (EXPERIMENTS_DIR / "apple1.toml").read_text()
    assert old in text
    path.write_text(text.replace(old, new))
    return str(path)


def test_a_run_whose_initial_grasp_the_planner_refuses_is_reported_as_not_started(tmp_path):
    """A real case that cannot start: the apple 20 times heavier (3 kg). The simulated hand places it
    in the file's grasp, but the stabilisation's 2-5 N squeeze cannot hold 29 N: the planner
    refuses the measured grasp, the hand never moves, and the run says so (not held, not dropped)."""
    r = run_once(_apple_file(tmp_path, "mass_kg = 0.15", "mass_kg = 3.0"), "full", 0, iterations=1,
                 final_hold_cycles=30)
    assert not r.started and not r.held and not r.dropped and r.accepted_steps == 0
    assert r.error.startswith("could not start: the planner refused the initial grasp") and "does not hold" in r.error
    assert np.isnan(r.initial_theta1_deg)
    row = summary([r])[0]
    assert (row["held"], row["not_started"], row["errors"]) == (0, 1, 1)


def test_a_run_the_simulated_hand_cannot_place_is_reported_as_not_started(tmp_path):
    """A real case that cannot start: an apple of 12 cm radius in the extended grasp - no placement
    touches it with the three fingertips alone."""
    r = run_once(_apple_file(tmp_path, "radius_m = 0.039", "radius_m = 0.12"), "full", 0, iterations=1)
    assert not r.started and not r.held and r.accepted_steps == 0
    assert r.error.startswith("could not start: no initial grasp in the simulated hand")


def test_a_run_whose_first_step_the_planner_refuses_is_not_held():
    """A real case: apple1's ablation on the perturbed hand of seed 12 (its object 4 % larger, its
    encoders up to 17 mrad off, its posture moved by 2.5 deg). The first step fails the planner's
    contact check, so the hand never leaves its stabilised initial grasp: the object stays, but that
    says nothing of the method - the run did not start, it is not counted as held."""
    r = run_once("apple1", "ablation", 12, iterations=1, perturb=True, final_hold_cycles=30)
    assert r.accepted_steps == 0 and r.stop_reason == "check failed at iteration 1: contact"
    assert not r.dropped and not r.started and not r.held and r.error == ""
    assert abs(r.initial_theta1_deg - 44.81) < 5.0       # the initial grasp itself was measured
    assert summary([r])[0]["not_started"] == 1


@pytest.mark.parametrize("seed", [11, 15])
def test_the_perturbed_crackers_grasp_is_squeezed_along_its_real_grip_axis(seed):
    """On the hand that varies. Seed 11: three measured tips admitted a box estimate turned 58 deg
    from the pack allegro-sim held; the stabilisation squeezed along the wrong axis (finger normal
    forces 0.2 N instead of ~2 N) and the pack slid out (283 mm) - with the file's faces the
    estimate presses the faces the fingers are on. Seed 15: with the pack at its stated pose the
    tips sat 5 mm inside the edge the pack's weight makes it creep towards, and it was lost after
    12-15 steps (258 mm) - the file's posture now keeps them 15 mm inside."""
    r = run_once("crackers", "full", seed, perturb=True, final_hold_cycles=30)
    # past the steps where the pack was lost before (seed 15 stops at iteration 21 on stability)
    assert r.started and r.error == "" and r.accepted_steps > 15
    assert r.held and r.max_object_slip_mm < 15.0


def test_the_crackers_pack_held_without_the_squeeze_slides_in_the_steps_and_creeps_only_in_mujocos_soft_friction():
    """planner/README.md, the ablation's "Read beside the paper": without the stabilisation the pack
    rests on the thumb with the index and middle tips on their friction cones and slides along its
    faces while the fingers move; where the slide ends with the tips still on the faces, the residual
    press of the commanded poses holds it. Seed 0: held after the table's 1 s hold, ~20 mm out and
    still moving in that second; held 10 s, MuJoCo's soft friction lets it creep on until it falls
    (the method's squeeze keeps it through the same 10 s); with the noslip post-processor it rests
    through the 10 s."""
    table = run_once("crackers", "ablation", 0, perturb=True)          # the table's final hold, 333 cycles
    assert table.held and 10.0 < table.max_object_slip_mm < 30.0
    assert table.final_hold_slip_mm > 0.1                              # still sliding when it is read
    assert table.final_hold_motion_mm >= table.final_hold_slip_mm - 1e-9  # how far it moved: at least that
    longer = run_once("crackers", "ablation", 0, perturb=True, final_hold_cycles=3333)
    assert longer.dropped and not longer.held and longer.accepted_steps == table.accepted_steps
    method = run_once("crackers", "full", 0, perturb=True, final_hold_cycles=3333)
    assert method.held and method.max_object_slip_mm < 15.0 and abs(method.final_hold_slip_mm) < 5.0
    no_creep = run_once("crackers", "ablation", 0, perturb=True, final_hold_cycles=3333, noslip_iterations=10)
    assert no_creep.held and 5.0 < no_creep.max_object_slip_mm < 30.0 and abs(no_creep.final_hold_slip_mm) < 0.5
    assert no_creep.final_hold_motion_mm < 0.5                         # it rests: neither out nor along
