"""`make bench` part of the rig: where a closed-loop demo's wall time goes (numbers, not pass/fail).

    allegro-rig --split -- python -m allegro_tools.rig.bench [--iterations N]

Runs the demo's apple1 closed loop (allegro-demo, reduced to N optimisation steps, every CAN frame
recorded) in the rig it is started in and prints: the run's wall time, the hand cycles it took
(the firmware's), the wall time per cycle and how the simulated hand spent it (stepping the physics,
waiting for the host's torque set = the bus round trip and the firmware's cycle, the rest: LCM and
frame handling), and the planner's own computing time. Targets (issue 16): the whole 25-iteration
demo within 90 s on a quiet 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m allegro_tools.rig.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--iterations", type=int, default=3, help="optimisation steps of the run (default 3)")
    p.add_argument("--keep", action="store_true", help="keep the run folder under logs/")
    a = p.parse_args(argv)
    run_dir = REPO / "logs" / f"bench-rig-{time.strftime('%Y%m%dT%H%M%S')}"
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "allegro_tools.ops.demo", "apple1", "--json", "--no-report",
                           "--max-iterations", str(a.iterations), "--run-dir", str(run_dir)],
                          cwd=REPO, capture_output=True, text=True)
    wall = time.monotonic() - t0
    try:
        res = json.loads(proc.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        print(f"rig bench: the demo gave no result (exit {proc.returncode}):\n{proc.stderr[-3000:]}", file=sys.stderr)
        return 1
    fw_log = (run_dir / "firmware.log").read_text(errors="replace") if (run_dir / "firmware.log").exists() else ""
    m = re.search(r"stopped after (\d+) cycles", fw_log)
    cycles = int(m.group(1)) if m else 0
    planning = re.search(r"([\d.]+) s of it planning", proc.stderr)
    print(f"rig closed loop (apple1, {a.iterations} iterations, every CAN frame recorded): {'held' if res['ok'] else 'NOT held'}")
    print(f"  wall: {wall:.1f} s for the demo process, {res['elapsed_s']:.1f} s of run (recorder, hand, firmware, planner)")
    if cycles:
        print(f"  hand cycles (firmware): {cycles}, {1000 * res['elapsed_s'] / cycles:.1f} ms of wall per 3 ms cycle")
    print(f"  simulated hand: {res.get('hand_timing') or 'no timing line'}")
    print(f"  planner computing: {planning.group(1) + ' s' if planning else 'not reported'}")
    done = [ln for ln in proc.stderr.splitlines() if "cdscms execute: done:" in ln]
    if done:
        print(f"  {done[-1].strip()}")
    if not a.keep:
        shutil.rmtree(run_dir, ignore_errors=True)
    return 0 if res["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
