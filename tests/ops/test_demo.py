"""The pure parts of `make demo` (tools/allegro_tools/ops/demo.py): the table row from step reports,
the held/dropped verdict from ground truth, the component command lines."""
import argparse
import tomllib
from pathlib import Path

import pytest
from allegro_lcm.lcmt_cdscms_step_report import lcmt_cdscms_step_report
from allegro_lcm.lcmt_sim_ground_truth import lcmt_sim_ground_truth
from allegro_protocol import auth
from allegro_tools.log import bench
from allegro_tools.ops import demo
from allegro_tools.sim import cli as sim_cli
from allegro_tools.sim.scene import CATALOGUE
from cdscms.experiment_file import experiment_setup


def report(i, theta1, accepted=True, stop=""):
    r = lcmt_cdscms_step_report()
    r.experiment, r.iteration, r.accepted, r.stop_reason = "apple1", i, accepted, stop
    r.theta1_deg, r.theta2_deg, r.beta = theta1, theta1 / 2, 0.1 * i
    r.alpha_nm_per_rad, r.alpha_commanded_nm_per_rad, r.pcr = 4.0 - 0.1 * i, 4.0, 0.3 + 0.01 * i
    # through the wire format, as the demo receives it
    return lcmt_cdscms_step_report.decode(r.encode())


def test_table_row_initial_is_iteration_0_final_is_the_last_accepted():
    reps = [report(0, 44.8), report(1, 30.0), report(2, 12.5), report(2, 12.5, stop="check failed: contact")]
    row = demo.table_row(reps)
    assert row["theta1_deg"] == {"initial": 44.8, "final": 12.5}
    assert row["alpha_nm_per_rad"]["final"] == pytest.approx(3.8)
    assert row["pcr"]["initial"] == pytest.approx(0.3)
    assert row["iterations"] == 2 and row["stop_reason"] == "check failed: contact"
    text = demo.format_row(row)
    assert "44.800" in text and "12.500" in text and "check failed: contact" in text
    assert text.splitlines()[2].startswith("initial") and text.splitlines()[3].startswith("final")


def test_table_row_needs_reports():
    with pytest.raises(ValueError, match="no step report"):
        demo.table_row([])


def obs(dropped, at_end=None, seen=10, slip=0.002):
    o = demo.Observation(truth_seen=seen, dropped=dropped, dropped_at_end=at_end)
    o.max_object_slip_m = slip
    o.max_object_distance_m = 0.07
    return o


def test_verdict():
    assert demo.verdict(0, obs(False, False))[0] is True
    ok, text = demo.verdict(0, obs(True, True, slip=0.05))
    assert not ok and "DROPPED" in text and "50.0 mm" in text
    ok, text = demo.verdict(0, obs(False, False))
    assert ok and "2.0 mm relative to the fingertips" in text and "carried 70.0 mm" in text
    # what counts is the flag when the experiment ended, not after the planner let go
    assert demo.verdict(0, obs(True, False))[0] is True
    assert "failed (exit status 1)" in demo.verdict(1, obs(False, False))[1]
    assert "no ground truth" in demo.verdict(0, obs(None, seen=0))[1]


def test_the_summary_says_which_links_touched_the_object():
    assert demo.contacts_text(demo.Observation(truth_seen=10)) == "only the fingertips touched the object"
    o = demo.Observation(truth_seen=10, other_link_contacts={"thumb distal": 3, "palm": 1})
    assert demo.contacts_text(o) == ("links other than the fingertips touched the object: "
                                     "palm (1 of 10 samples), thumb distal (3 of 10 samples)")


def test_commands_wire_the_components_together(tmp_path):
    args = argparse.Namespace(record_can=False, truth_period_ms=30, seed=0, max_iterations=3, final_hold_cycles=50,
                              method="ablation")
    fw = Path("/x/allegro-fw")
    exp = experiment_setup("apple1")
    cmds = demo.commands(tmp_path, tmp_path / "a.mcap", exp, demo.Rig("vcan0", "vcan0", "vcan0"), fw,
                         tmp_path / "fw.toml", args)
    assert list(cmds) == ["recorder", "sim", "firmware", "execute"]
    rec = cmds["recorder"]
    assert rec[rec.index("record") + 1:rec.index("record") + 3] == ["-o", str(tmp_path / "a.mcap")]
    assert "--can" not in cmds["recorder"]
    sim = cmds["sim"]
    assert sim[sim.index("--channel") + 1] == "vcan0" and "--lockstep" in sim
    assert 500 <= int(sim[sim.index("--lockstep-wait-ms") + 1]) < 1000   # < the firmware deadline
    assert sim[sim.index("--object-hold-ms") + 1] == "-1"     # released by the planner, after its grasp
    # the simulated hand builds the scene of the file the planner executes
    assert sim[sim.index("--experiment") + 1] == str(exp.path)
    sim_cfg = sim_cli._configs(sim_cli._parser().parse_args(sim[sim.index("--channel"):]))
    assert sim_cfg.object == CATALOGUE["apple"]
    assert sim_cfg.physics.gravity_palm_m_per_s2 == (0.0, 0.0, -9.81)   # the experiment's, as the firmware's
    assert sim_cfg.grasp_posture_rad == exp.grasp_posture_rad           # the experiment's initial posture
    assert cmds["firmware"] == [str(fw), "--can", "vcan0", "--config", str(tmp_path / "fw.toml")]
    ex = cmds["execute"]
    assert ex[ex.index("execute") + 1] == str(exp.path) and "--release-object" in ex
    assert ex[ex.index("--max-iterations") + 1] == "3"
    assert ex[ex.index("--final-hold-cycles") + 1] == "50"
    assert ex[ex.index("--method") + 1] == "ablation"


def test_in_the_split_rig_the_hand_and_recorder_use_the_host_lines_and_the_planner_signs(tmp_path):
    """allegro-rig --split: the firmware keeps vcan0 (in the guest), the simulated hand and the recorder
    take the slcan lines, every frame is recorded as vcan0, and the planner signs (network mode)."""
    env = {"ALLEGRO_RIG_CAN": "vcan0", "ALLEGRO_RIG_CAN_HOST": "slcan:socket://127.0.0.1:7010",
           "ALLEGRO_RIG_CAN_MONITOR": "slcan:socket://127.0.0.1:7011", "ALLEGRO_RIG_GUEST_AGENT": str(tmp_path / "a.sock")}
    rig = demo.Rig.from_environment(env)
    assert rig.split and demo.Rig.from_environment({"ALLEGRO_RIG_CAN": "vcan0"}) == demo.Rig("vcan0", "vcan0", "vcan0")
    assert demo.Rig.from_environment({}) is None
    args = argparse.Namespace(record_can=True, truth_period_ms=30, seed=0, max_iterations=None, final_hold_cycles=50,
                              method="full")
    net = demo.NetworkAuth.create(tmp_path)
    cmds = demo.commands(tmp_path, tmp_path / "a.mcap", experiment_setup("apple1"), rig, Path("/x/allegro-fw"),
                         tmp_path / "fw.toml", args, net)
    rec, sim, ex = cmds["recorder"], cmds["sim"], cmds["execute"]
    assert rec[rec.index("--can") + 1] == "slcan:socket://127.0.0.1:7011" and rec[rec.index("--can-name") + 1] == "vcan0"
    assert sim[sim.index("--channel") + 1] == "slcan:socket://127.0.0.1:7010"
    assert cmds["firmware"][cmds["firmware"].index("--can") + 1] == "vcan0"
    assert ex[ex.index("--key-file") + 1] == str(net.planner_key)
    assert ex[ex.index("--command-key-file") + 1] == str(net.operator_key)
    assert ex[ex.index("--hand-id") + 1] == demo.HAND_ID
    # the keys: the firmware's file holds both, each sender only its own; none readable by others
    fw_keys = auth.load_key_file(net.firmware_keys)
    assert sorted(fw_keys) == [demo.PLANNER_KEY_ID, demo.OPERATOR_KEY_ID]
    assert auth.load_key_file(net.planner_key) == {demo.PLANNER_KEY_ID: fw_keys[demo.PLANNER_KEY_ID]}
    assert auth.load_key_file(net.operator_key) == {demo.OPERATOR_KEY_ID: fw_keys[demo.OPERATOR_KEY_ID]}
    assert all(p.stat().st_mode & 0o007 == 0 for p in (net.firmware_keys, net.planner_key, net.operator_key))
    toml = tomllib.loads(net.firmware_toml())
    assert toml["auth"] == {"required": True, "key_file": str(net.firmware_keys),
                            "command_key_ids": [demo.OPERATOR_KEY_ID], "hand_id": demo.HAND_ID,
                            "window_ms": 10000}
    assert toml["lcm"]["url"].endswith("ttl=1")


def test_outside_the_rig_it_says_how_to_run(monkeypatch, capsys):
    monkeypatch.delenv("ALLEGRO_RIG_CAN", raising=False)
    assert demo.main([]) == demo.EXIT_USAGE
    assert "make demo" in capsys.readouterr().err


def test_summary_is_one_line_per_experiment():
    row = demo.table_row([report(0, 44.8), report(25, 5.0)])
    ok = {"experiment": "apple1", "ok": True, "row": row, "verdict": "held", "max_object_slip_mm": 4.2,
          "max_object_travel_mm": 70.5}
    bad = {"experiment": "cube", "ok": False, "row": None, "verdict": "no ground truth from allegro-sim",
           "max_object_slip_mm": 0.0, "max_object_travel_mm": 0.0}
    lines = demo.format_summary([ok, bad]).splitlines()
    assert len(lines) == 3 and lines[0].startswith("case")
    assert lines[1].split()[:3] == ["apple1", "yes", "25"] and "44.80 ->   5.00" in lines[1]
    assert lines[1].rstrip().endswith("4.2 /  70.5")
    assert lines[2].split()[:2] == ["cube", "FAIL"] and "no ground truth" in lines[2]
    paper = experiment_setup("apple1").paper
    assert paper["theta1"] == [44.81, 9.676]
    lines = demo.format_summary([ok], {"apple1": paper}).splitlines()
    assert len(lines) == 3 and lines[2].split()[0] == "paper" and "44.81 ->   9.68" in lines[2]
    # the columns line up with the measured line above
    assert lines[2].index("44.81") == lines[1].index("44.80")


def test_unknown_experiment_is_a_usage_error(monkeypatch, capsys):
    monkeypatch.setenv("ALLEGRO_RIG_CAN", "vcan0")
    monkeypatch.setattr(demo, "find_firmware", lambda: Path("/x/allegro-fw"))
    assert demo.main(["apple1", "no_such_case"]) == demo.EXIT_USAGE
    assert "no_such_case" in capsys.readouterr().err


def test_observation_ends_with_the_final_report():
    """What happens after the planner's final report (the rig being torn down, the hand let go)
    is not part of the run: neither the verdict nor the largest slip see it."""

    lc, obs = demo.listen("memq://")

    def truth(slip, dropped=False):
        m = lcmt_sim_ground_truth()
        m.has_object, m.object_held, m.dropped, m.object_slip_m, m.object_distance_m = True, False, dropped, slip, 0.05
        m.num_joints = 16
        for f in ("q_rad", "qdot_rad_per_s", "tau_applied_nm", "tau_external_nm", "tau_gravity_nm"):
            setattr(m, f, [0.0] * 16)
        m.pwm_applied = [0] * 16
        lc.publish(demo.CHANNEL_TRUTH, m.encode())
        lc.handle_timeout(100)

    truth(0.004)
    lc.publish(demo.CHANNEL_STEP, report(25, 5.0, stop="iteration limit (25)").encode())
    lc.handle_timeout(100)
    truth(0.9, dropped=True)
    assert obs.max_object_slip_m == pytest.approx(0.004) and obs.dropped_at_end is False
    assert demo.verdict(0, obs)[0] is True


def test_the_run_report_is_written_beside_the_recording(tmp_path):
    """What `make demo` leaves after a run, on a recording as the recorder writes it (the
    benchmark's synthetic hand data: state, status, step reports, CAN)."""
    rec = tmp_path / "apple1.mcap"
    bench.write_long_run(rec, minutes=0.05)
    res = demo.write_run_report(rec)
    index = tmp_path / "apple1_report" / "index.html"
    assert res["report"] == str(index) and index.exists() and res["report_problems"] == []
    assert {"iterations.png", "joints.png", "ellipsoids.png"} <= set(res["report_plots"])
    assert all((index.parent / p).stat().st_size > 1000 for p in res["report_plots"])
    html = index.read_text()
    assert "theta1" in html and "iterations.png" in html
    lines = demo.result_lines({"recording": str(rec), **res})
    assert any(line.startswith("report: " + str(index)) for line in lines)
    fox = next(line for line in lines if line.startswith("Foxglove:"))
    assert "apple1.mcap" in fox and "tools/foxglove/allegro-cdscms.json" in fox


def test_no_recording_no_report(tmp_path):
    res = demo.write_run_report(tmp_path / "missing.mcap")
    assert res["report"] is None and "no recording" in res["report_error"]
    assert "report: not written (no recording" in demo.result_lines({"recording": str(tmp_path / "missing.mcap"), **res})[1]


def test_reports_of_a_run_folder_are_written_natively(tmp_path, capsys):
    """make demo: the experiments run in the rig with --no-report, then `allegro-demo --reports
    RUN_DIR` writes every recording's report natively (one per experiment folder)."""
    for name in ("apple1", "cube"):
        (tmp_path / name).mkdir()
        bench.write_long_run(tmp_path / name / f"{name}.mcap", minutes=0.02)
    assert demo.main(["--reports", str(tmp_path)]) == demo.EXIT_OK
    out = capsys.readouterr().out
    for name in ("apple1", "cube"):
        index = tmp_path / name / f"{name}_report" / "index.html"
        assert index.exists() and f"report: {index}" in out
    assert demo.main(["--reports", str(tmp_path / "apple1" / "apple1_report")]) == demo.EXIT_USAGE
    assert "no recording" in capsys.readouterr().err


def test_listen_counts_hostile_packets(lcm_packets, publish_hostile):
    lc, obs = demo.listen("memq://")
    sent = publish_hostile(lc, {demo.CHANNEL_STEP: lcm_packets(lcmt_cdscms_step_report),
                                demo.CHANNEL_TRUTH: lcm_packets(lcmt_sim_ground_truth)}, 200)
    assert obs.decode_errors > sent // 4


def test_markdown_writes_the_rig_table_between_its_markers_dated_with_the_command(tmp_path):
    when = demo.dt.datetime(2026, 12, 18, 6, 30, tzinfo=demo.dt.timezone.utc)
    block = demo.markdown_block("case  held\napple1 yes", when, "allegro-demo --markdown README.md all", True)
    assert block.startswith("Measured 2026-12-18 06:30 UTC by `allegro-demo --markdown README.md all` "
                            "(inside `allegro-rig --split`")
    assert "```\ncase  held\napple1 yes\n```" in block
    text = f"intro\n{demo.RIG_TABLE_BEGIN}\nold table\n{demo.RIG_TABLE_END}\nafter\n"
    out = demo.tables.splice(text, block, demo.RIG_TABLE_BEGIN, demo.RIG_TABLE_END)
    assert "old table" not in out and block in out and out.startswith("intro\n") and out.endswith("after\n")
    # the offline table's markers are not the rig's: the offline table is left alone
    assert demo.tables.BEGIN not in out


def test_markdown_file_without_markers_is_refused_before_anything_runs(tmp_path, capsys, monkeypatch):
    f = tmp_path / "notes.md"
    f.write_text("no markers here\n")
    monkeypatch.setattr(demo.Rig, "from_environment", classmethod(lambda cls, environ=None: pytest.fail("ran")))
    assert demo.main(["--markdown", str(f), "all"]) == demo.EXIT_USAGE
    assert f"--markdown {f}: markers not found" in capsys.readouterr().err
    assert f.read_text() == "no markers here\n"
