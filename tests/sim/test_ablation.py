"""allegro-ablation end to end, reduced (one case, one repetition per method, two iterations):
the native hand (allegro-sim physics + allegro-fw's core) runs the execute loop, and the physics
decides held or dropped. The full statistics are measured by hand (planner/README.md)."""
from __future__ import annotations

import json

import numpy as np
import pytest
from allegro_lcm import lcmt_allegro_status

pytest.importorskip("allegro_core_py", reason="allegro_core_py not built (make build with pybind11-dev)")

from allegro_tools.sim.ablation import main, run_once, summary  # noqa: E402
from allegro_tools.sim.firmware_config import FW_MODEL, firmware_config_text  # noqa: E402
from allegro_tools.sim.native_hand import NativeHand, NativeHandConfig  # noqa: E402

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


def test_reduced_ablation_end_to_end(capsys):
    rc = main(["--cases", "apple1", "--repetitions", "1", "--iterations", "2", "--json", "--no-progress"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    runs = out["runs"]
    assert [(r["case"], r["method"], r["seed"]) for r in runs] == [("apple1", "full", 0), ("apple1", "ablation", 0)]
    for r in runs:
        assert r["error"] == "" and r["accepted_steps"] <= 2 and r["stop_reason"]
        assert r["held"] == (not r["dropped"])
        assert 0.0 <= r["max_object_slip_mm"] <= r["max_object_travel_mm"] + 200
    assert [(s["method"], s["runs"], s["paper_success"]) for s in out["summary"]] == [
        ("full", 1, "100 %"), ("ablation", 1, "0-20 %")]


def test_run_once_is_reproducible():
    a = run_once("apple1", "ablation", 3, iterations=1, final_hold_cycles=30)
    b = run_once("apple1", "ablation", 3, iterations=1, final_hold_cycles=30)
    assert a == b
    assert summary([a])[0]["held"] == int(a.held)


def test_bad_options_exit_2(capsys):
    assert main(["--repetitions", "0"]) == 2
    assert "--repetitions" in capsys.readouterr().err
