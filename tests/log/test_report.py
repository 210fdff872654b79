"""The report on a recorded run: every table and plot from the data that is there."""
from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from allegro_lcm import lcmt_allegro_status as S
from allegro_protocol import channels
from allegro_tools.log import report
from allegro_tools.log.load import ChannelData
from allegro_tools.log.sample_messages import make_state, make_status, make_step, make_truth


@pytest.fixture
def run_file(recorder_factory):
    r = recorder_factory(experiment="apple1")
    n = 0
    for i in range(900):
        r.lc.publish(channels.STATE, make_state(i).encode())
        r.lc.publish(channels.SIM_TRUTH, make_truth(i, n_contacts=4 if i < 600 else 3).encode())
        n += 2
        if i % 30 == 0:
            r.lc.publish(channels.STATUS, make_status(i // 30, fault_flags=S.FAULT_ENCODER_TIMEOUT if i > 800 else 0,
                                                      state=S.STATE_FAULT if i > 800 else S.STATE_TRACKING).encode())
            n += 1
        if i % 100 == 0:
            r.lc.publish(channels.STEP, make_step(i // 100).encode())
            n += 1
    r.wait_written(n)
    r.stop()
    return r.rec.path


def test_report_folder(run_file, tmp_path):
    out = tmp_path / "rep"
    s = report.write_report(run_file, out)
    assert (out / "index.html").exists() and json.loads((out / "summary.json").read_text())["experiment"] == "apple1"
    assert set(s["plots"]) == {"ellipsoids.png", "paper_figure.png", "iterations.png", "joints.png", "torques.png",
                               "timing.png", "faults.png", "ground_truth.png"}
    for p in s["plots"]:
        assert (out / p).stat().st_size > 1000
    (row,) = s["paper_table"]
    assert row["experiment"] == "apple1" and row["iterations"] == 8
    assert row["theta1_deg_initial"] == pytest.approx(40.0) and row["theta1_deg_final"] == pytest.approx(40.0 / 9)
    assert row["pcr_final"] == pytest.approx(10.0)
    assert s["timing"]["period_mean_us"] == pytest.approx(3000.0)
    assert s["faults"]["fault_events"][0]["fault_flags"] == 1
    assert s["ground_truth"]["object_drift_max_m"] == pytest.approx(899e-5)
    assert s["ground_truth"]["other_links_touched"] == "none: only the fingertips"
    assert s["tracking"]["rms_error_rad"] > 0
    html = (out / "index.html").read_text()
    assert "theta1" in html and "ellipsoids.png" in html


def test_paper_run_is_the_accepted_steps_from_iteration_0():
    msgs = [make_step(i) for i in range(4)]
    msgs[2].accepted = False
    msgs[3].stop_reason = "iteration limit (3)"
    names = ["iteration", "accepted", "stop_reason", "theta1_deg", "theta2_deg", "beta", "alpha_nm_per_rad",
             "alpha_commanded_nm_per_rad", "q_r_rad", "object_position_m", "object_quat_wxyz", "kt_n_per_m"]
    fields = {n: np.array([getattr(m, n) for m in msgs]) for n in names}
    ch = ChannelData("S", "x.lcmt_cdscms_step_report", "lcm", np.zeros(4, np.int64), np.zeros(4, np.int64), fields)
    run = report.paper_run(ch)
    assert [st.iteration for st in run.steps] == [0, 1, 3] and run.final.iteration == 3
    assert run.stop_reason == "iteration limit (3)"
    np.testing.assert_allclose(run.final.object_pose[:3, 3], [0.0, 0.03, 0.1])
    np.testing.assert_allclose(run.initial.Kt, np.diag([2000.0, 300.0, 100.0]))
    fields["accepted"][0] = False                            # no accepted initial step: no figure
    assert report.paper_run(ch) is None


def test_a_channel_whose_type_changed_since_the_recording_is_named_not_analysed():
    raw = ChannelData(channels.SIM_TRUTH, "allegro_lcm.lcmt_sim_ground_truth", "lcm", np.zeros(2, np.int64),
                      np.zeros(2, np.int64), {"raw": np.array([b"x", b"y"], dtype=object)})
    run = SimpleNamespace(channels={channels.SIM_TRUTH: raw}, problems=[])
    assert report.by_type(run, "lcmt_sim_ground_truth") is None
    assert len(run.problems) == 1 and "has changed since the recording" in run.problems[0]
    report.by_type(run, "lcmt_sim_ground_truth")
    assert len(run.problems) == 1                          # said once


def test_contact_forces_per_finger():
    t = make_truth(0, n_contacts=5)
    ch = ChannelData("T", "x.lcmt_sim_ground_truth", "lcm", np.zeros(1, np.int64), np.zeros(1, np.int64),
                     {"contact_finger": np.array([t.contact_finger]), "contact_force_n": np.array([t.contact_force_n])})
    np.testing.assert_allclose(report.contact_force_per_finger(ch)[0], [1 + 5, 2, 3, 4])


def test_other_links_touched_counts_samples_per_link_after_the_pin():
    samples = [make_truth(i, n_contacts=3) for i in range(4)]
    samples[0].object_held = True                               # the start-up pin: not the grasp
    samples[0].contact_link = [samples[0].LINK_MEDIAL] * 3
    samples[2].contact_link = [samples[2].LINK_TIP, samples[2].LINK_MEDIAL, samples[2].LINK_PALM]
    samples[3].contact_link = [samples[3].LINK_TIP, samples[3].LINK_MEDIAL, samples[3].LINK_TIP]
    fields = {"contact_finger": np.array([t.contact_finger for t in samples]),
              "contact_link": np.array([t.contact_link for t in samples]),
              "object_held": np.array([t.object_held for t in samples])}
    ch = ChannelData("T", "x.lcmt_sim_ground_truth", "lcm", np.zeros(4, np.int64), np.zeros(4, np.int64), fields)
    # contact k is on finger k % 4: the medial contact of samples 2 and 3 is the middle finger's
    assert report.other_links_touched(ch) == {"middle medial": 2, "palm": 1}


def test_ellipsoid_points_lie_on_the_ellipsoid():
    k = np.diag([3.0, 2.0, 1.0])
    x, y, z = report.ellipsoid_points(k)
    np.testing.assert_allclose((x / 3) ** 2 + (y / 2) ** 2 + z ** 2, 1.0, atol=1e-9)


def test_report_of_a_run_without_planner_data(recorder_factory, tmp_path):
    r = recorder_factory(experiment="idle")
    r.lc.publish(channels.STATE, make_state(0).encode())
    r.wait_written(1)
    r.stop()
    s = report.write_report(r.rec.path, tmp_path / "rep")
    assert s["paper_table"] == [] and "joints.png" in s["plots"]


def _channel(type_name, **fields):
    n = len(next(iter(fields.values())))
    return ChannelData("T", type_name, "lcm", np.arange(n, dtype=np.int64), np.arange(n, dtype=np.int64),
                       {k: np.asarray(v) for k, v in fields.items()})


def test_state_loss_tells_firmware_skips_from_losses_after_it():
    state = _channel("x.lcmt_allegro_state", sequence=[10, 11, 14, 15, 20])      # 2 + 4 missing
    status = _channel("x.lcmt_allegro_status", state_publishes_skipped=[100, 101, 104])
    assert report.state_loss(state, status) == {"state_sequence_gaps": 2, "state_sequence_missing": 6,
                                                "skipped_by_firmware": 4, "lost_after_firmware": 2}
    assert report.state_loss(state, None) == {"state_sequence_gaps": 2, "state_sequence_missing": 6}
    assert report.state_loss(None, status) == {}
