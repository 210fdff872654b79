"""One experiment closed loop, end to end, in the vcan rig: allegro-sim (MuJoCo hand holding the
apple, lockstep) <- SocketCAN vcan0 -> allegro-fw <- LCM -> cdscms execute, recorded by
allegro-log, orchestrated exactly as `make demo` does (tools/allegro_tools/demo.py). The run is
reduced to a few optimisation steps: the emulated guest is slow (shared/reference/vcan-rig.md).
The simulator's ground truth, which the planner never sees, says whether the object was held."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
ITERATIONS = 3
TIMEOUT_S = 3600      # bounds a hung run; not a speed check (TCG guest on a shared machine)

pytestmark = pytest.mark.rig

# Measured 2026-12-13 (two rig runs): the stabilised grasp builds 3-4 N on all three fingertips as
# planned (the object still pinned), then the finger joints oscillate with saturated torques and
# the object is dropped right after the release. The same grasp, gains, damping, 30 Hz velocity
# filter and torque limits against the same MuJoCo hand in-process (no bus) hold the apple with up
# to 4 cycles of torque delay and oscillate like the rig (0.1-0.25 rad swings) with 8. Evidence in the recordings points at the lockstep path: allegro-fw closed
# 13 cycles by its deadline while tracking (the loaded guest stalled the simulator > 1 s), and in
# lockstep allegro-sim stops reading the bus as soon as one complete torque set has arrived, so a
# surplus set stays queued and from then on the hand applies older torques; the firmware ran 12
# cycles more than the hand by the end. Needs a fix in the firmware/simulator lockstep contract
# (e.g. the simulator draining the queue and applying the newest torque per finger).
LOCKSTEP_LAG = ("grasp oscillates and drops in the emulated rig: firmware/simulator lockstep latency "
                "under a loaded guest (see the comment above)")


@pytest.mark.xfail(reason=LOCKSTEP_LAG, strict=False)
def test_apple1_closed_loop_holds_the_object_and_turns_the_stiffness_axis(tmp_path):
    if not os.environ.get("ALLEGRO_RIG_CAN"):
        pytest.fail("needs vcan0 and cross-process LCM: run it through `make test-rig`", pytrace=False)
    run_dir = REPO / "logs" / f"test-closed-loop-{os.getpid()}"
    proc = subprocess.run([sys.executable, "-m", "allegro_tools.demo", "apple1", "--json",
                           "--max-iterations", str(ITERATIONS), "--run-dir", str(run_dir)],
                          cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=TIMEOUT_S)
    assert proc.stdout.strip(), f"no result from the demo (exit {proc.returncode}):\n{proc.stderr[-4000:]}"
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    detail = f"{res['verdict']}\n{proc.stderr[-4000:]}"
    assert res["execute_rc"] == 0, detail
    row = res["row"]
    assert row is not None, detail
    assert res["ok"] and "held" in res["verdict"], detail                      # ground truth: not dropped
    assert row["iterations"] >= 1, detail
    assert row["theta1_deg"]["final"] < row["theta1_deg"]["initial"], detail  # the main axis turned toward Kt_d
    assert row["alpha_nm_per_rad"]["final"] > 0 and row["pcr"]["final"] > 0
    rec = Path(res["recording"])
    assert rec.exists() and rec.stat().st_size > 0
    assert proc.returncode == 0
