"""`make demo`: the project's main job on its default set-up, in the vcan rig.

    python -m allegro_tools.ops.demo [EXPERIMENT ...|all]   (inside allegro-rig; `make demo` does that)

Starts the recorder (one MCAP under logs/, every CAN frame of the bus included), the simulated hand
holding the apple (allegro-sim, lockstep), the firmware (allegro-fw on vcan0, its default
configuration turned to the experiment's hand orientation, so that sim, firmware and planner share
one gravity vector, with wall-clock bounds for a hand slower than real time) and runs the first
apple experiment closed loop (`cdscms execute`). In the split rig (`allegro-rig --split`, what
`make demo` uses where the kernel has no CAN) the firmware runs in the rig's guest and everything
else natively; LCM then crosses a network link, so the firmware runs in network mode with keys
made for the run (the planner signs its setpoints, an operator's key its commands). Then it prints
the paper's table row as measured on the simulated hand (theta1, theta2, beta, alpha, PCR, initial
and final, from the planner's step reports on CDSCMS_STEP), whether the object was dropped (the
simulator's ground truth on ALLEGRO_SIM_TRUTH, which the planner never sees), where the simulated
hand's wall time went, and where the recording is; then it stops everything and writes the run's
report beside the recording (`allegro-log report`: <experiment>_report/index.html), printing its
path and how to open the recording in Foxglove. Exit status: 0 the run finished and the object was
held, 1 it was dropped or a component failed (the last lines of its log are shown), 2 usage (e.g.
not inside the rig), 130 interrupted (the hand is left holding). Several experiments (or `all`)
run one after the other, each with fresh components and its own folder and recording, then a
summary table (`make rig-experiments`); the exit status is 0 only if every one held its object.

Inside the all-guest rig (`allegro-rig` without --split) the report's figures take minutes to
draw: pass --no-report there and write the reports natively afterwards with `allegro-demo --reports
RUN_DIR`, which writes the report of every recording in RUN_DIR and prints where they are."""
from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import secrets
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import lcm
from allegro_lcm.lcmt_cdscms_step_report import lcmt_cdscms_step_report
from allegro_lcm.lcmt_sim_ground_truth import lcmt_sim_ground_truth
from allegro_protocol import auth, channels
from allegro_protocol.lcm_route import require_local
from allegro_protocol.lcm_untrusted import decode_untrusted
from allegro_protocol.lcm_url import effective_url
from allegro_protocol.runnable import command
from cdscms import tables
from cdscms.experiment_file import ALL_EXPERIMENTS, ExperimentSetup, experiment_setup
from cdscms.methods import METHODS

from allegro_tools.log import report
from allegro_tools.log.foxglove_layout import LAYOUT_PATH

from ..rig import guest_agent
from ..rig.split import LCM_URL as SPLIT_LCM_URL
from ..sim.contact_links import other_link_contacts
from ..sim.firmware_config import FW_MODEL, firmware_config_text

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
REPO = Path(__file__).resolve().parents[3]
DEFAULT_EXPERIMENT = "apple1"
FINAL_REPORT_WAIT_S = 10.0   # after cdscms execute ended, for its last step report to arrive
# the marker lines between which --markdown writes the rig's table (planner/README.md)
RIG_TABLE_BEGIN = "<!-- allegro-demo --markdown: begin (generated; do not edit by hand) -->"
RIG_TABLE_END = "<!-- allegro-demo --markdown: end -->"
CHANNEL_STEP = channels.STEP
CHANNEL_TRUTH = channels.SIM_TRUTH


@dataclass
class Observation:
    """What the demo saw on LCM during the run."""
    reports: list = field(default_factory=list)     # decoded lcmt_cdscms_step_report, in order
    truth_seen: int = 0
    dropped: bool | None = None                     # latest ground-truth flag (latched in the sim)
    dropped_at_end: bool | None = None              # the flag when the final report arrived
    object_distance_m: float = math.nan
    max_object_distance_m: float = 0.0              # palm frame: the steps carry the object
    max_object_slip_m: float = 0.0                  # relative to the grasping fingertips (the drop test)
    decode_errors: int = 0                          # packets that were not a whole message of the channel's type
    # ground-truth samples in which a hand link other than a fingertip touched the object, per
    # link ("index medial"): the planner's grasp touches with the fingertip spheres only
    other_link_contacts: dict = field(default_factory=dict)


def contacts_text(obs: Observation) -> str:
    """What the closed-loop summary says about the links that touched the object."""
    if not obs.other_link_contacts:
        return "only the fingertips touched the object"
    links = ", ".join(f"{k} ({n} of {obs.truth_seen} samples)" for k, n in sorted(obs.other_link_contacts.items()))
    return f"links other than the fingertips touched the object: {links}"


def table_row(reports) -> dict:
    """The paper's table row (Tables I/II) from the step reports: initial = iteration 0, final =
    the last accepted step. Raises ValueError without reports."""
    if not reports:
        raise ValueError("no step report received from cdscms execute")
    first = next((r for r in reports if r.iteration == 0), reports[0])
    last = [r for r in reports if r.accepted][-1] if any(r.accepted for r in reports) else reports[-1]
    row = {"experiment": first.experiment, "iterations": int(last.iteration)}
    for key, attr in (("theta1_deg", "theta1_deg"), ("theta2_deg", "theta2_deg"), ("beta", "beta"),
                      ("alpha_nm_per_rad", "alpha_nm_per_rad"), ("pcr", "pcr")):
        row[key] = {"initial": float(getattr(first, attr)), "final": float(getattr(last, attr))}
    row["alpha_commanded_nm_per_rad"] = float(last.alpha_commanded_nm_per_rad)
    row["stop_reason"] = next((r.stop_reason for r in reversed(reports) if r.stop_reason), "")
    return row


def format_row(row: dict) -> str:
    cols = [("theta1 [deg]", "theta1_deg", "{:.3f}"), ("theta2 [deg]", "theta2_deg", "{:.3f}"),
            ("beta", "beta", "{:.3f}"), ("alpha [Nm/rad]", "alpha_nm_per_rad", "{:.3f}"),
            ("PCR", "pcr", "{:.4g}")]
    head = f"{'':10s}" + "".join(f"{c[0]:>16s}" for c in cols)
    lines = [f"{row['experiment']} on the simulated hand, {row['iterations']} accepted iterations "
             f"(stopped: {row['stop_reason'] or 'n/a'})", head]
    for which in ("initial", "final"):
        lines.append(f"{which:10s}" + "".join(f"{c[2].format(row[c[1]][which]):>16s}" for c in cols))
    return "\n".join(lines)


def verdict(execute_rc: int | None, obs: Observation) -> tuple[bool, str]:
    """Success = the planner finished its run and the object was never dropped."""
    dropped = obs.dropped_at_end if obs.dropped_at_end is not None else obs.dropped
    if obs.truth_seen == 0 or dropped is None:
        return False, "no ground truth from allegro-sim: cannot tell whether the object was held"
    if dropped:
        return False, (f"DROPPED: the object left the grasp (ground truth: slipped "
                       f"{obs.max_object_slip_m * 1000:.1f} mm relative to the fingertips)")
    if execute_rc != 0:
        return False, f"held, but cdscms execute failed (exit status {execute_rc})"
    return True, (f"held: the object never left the grasp (ground truth: slipped at most "
                  f"{obs.max_object_slip_m * 1000:.1f} mm relative to the fingertips, carried "
                  f"{obs.max_object_distance_m * 1000:.1f} mm by the hand)")


@dataclass(frozen=True)
class Rig:
    """Where the components run and how they reach the bus (allegro-rig's environment).

    Native and all-guest rigs: everything on one kernel, on `can`. The split rig (allegro-rig
    --split): the firmware in the guest on `can` (started through the guest agent), the simulated
    hand on the host on `hand_bus`, the recorder on `monitor_bus` (every frame of `can`), and LCM
    across the tap link in network mode - so the firmware takes signed setpoints and commands only."""
    can: str
    hand_bus: str
    monitor_bus: str
    split: bool = False

    @classmethod
    def from_environment(cls, environ=os.environ) -> Rig | None:
        can = environ.get("ALLEGRO_RIG_CAN")
        if not can:
            return None
        if guest_agent.socket_path(environ) is None:
            return cls(can, can, can)
        return cls(can, environ["ALLEGRO_RIG_CAN_HOST"], environ["ALLEGRO_RIG_CAN_MONITOR"], split=True)


HAND_ID = "sim-rig"                      # auth.hand_id of the simulated hand's firmware (split rig)
PLANNER_KEY_ID, OPERATOR_KEY_ID = 1, 2   # the planner signs setpoints, the operator's key the commands
AUTH_WINDOW_MS = auth.MAX_WINDOW_US // 1000


@dataclass(frozen=True)
class NetworkAuth:
    """The split rig's keys: the firmware's key file (both), the planner's and the operator's own."""
    firmware_keys: Path
    planner_key: Path
    operator_key: Path

    @classmethod
    def create(cls, run_dir: Path) -> NetworkAuth:
        keys = {PLANNER_KEY_ID: secrets.token_bytes(32), OPERATOR_KEY_ID: secrets.token_bytes(32)}
        out = cls(run_dir / "allegro-fw.keys", run_dir / "planner.key", run_dir / "operator.key")
        for path, ids, mode in ((out.firmware_keys, sorted(keys), 0o640), (out.planner_key, [PLANNER_KEY_ID], 0o600),
                                (out.operator_key, [OPERATOR_KEY_ID], 0o600)):
            path.write_text("".join(auth.format_key_line(i, keys[i]) + "\n" for i in ids))
            path.chmod(mode)
        return out

    def firmware_toml(self) -> str:
        return (f'[lcm]\nurl = "{SPLIT_LCM_URL}"   # across the rig\'s tap link: network mode\n'
                f'[auth]\nrequired = true\nkey_file = "{self.firmware_keys}"\n'
                f'command_key_ids = [{OPERATOR_KEY_ID}]\nhand_id = "{HAND_ID}"\n'
                # the widest window: the emulated guest's LCM thread can fall far behind on a loaded
                # machine, and a setpoint refused as stale ends the run (the clocks agree to ms)
                f'window_ms = {AUTH_WINDOW_MS}\n')

    def execute_args(self) -> list[str]:
        return ["--key-file", str(self.planner_key), "--command-key-file", str(self.operator_key), "--hand-id", HAND_ID]


def find_tool(name: str, module: str) -> list[str]:
    """The venv's console script beside this interpreter, else `python -m module`."""
    exe = Path(sys.executable).parent / name
    return [str(exe)] if exe.exists() else [sys.executable, "-m", module]


def find_firmware() -> Path | None:
    p = REPO / "build" / "firmware" / "allegro-fw"
    return p if p.exists() and os.access(p, os.X_OK) else None

def commands(run_dir: Path, recording: Path, exp: ExperimentSetup, rig: Rig, fw: Path, fw_config: Path,
             args, net: NetworkAuth | None = None) -> dict:
    """argv of every component, in start order."""
    experiment = exp.name
    rec = find_tool("allegro-log", "allegro_tools.log.cli") + [
        "record", "-o", str(recording), "-e", experiment, "-q",
        "--meta", f"demo=make demo {experiment}", "--meta", "hand=allegro-sim (MuJoCo, lockstep)"]
    if args.record_can:
        rec += ["--can", rig.monitor_bus] + (["--can-name", rig.can] if rig.monitor_bus != rig.can else [])
    can = rig.hand_bus
    sim = find_tool("allegro-sim", "allegro_tools.sim.cli") + [
        # lockstep waits for the firmware's torques even when the loaded guest starves it: every
        # expired wait would leave the hand one cycle behind its commands for the rest of the run
        "--channel", can, "--lockstep", "--lockstep-wait-ms", "700",
        # the experiment file's scene: its object, initial posture and gravity (experiment_scene.py)
        "--experiment", str(exp.path), "--object-hold-ms", "-1",
        "--truth-period-ms", str(args.truth_period_ms), "--seed", str(args.seed)]
    firmware = [str(fw), "--can", rig.can, "--config", str(fw_config)]
    execute = find_tool("cdscms", "cdscms.cli") + [
        "execute", str(exp.path), "--method", args.method, "--release-object", "--connect-timeout-s", "600",
        # counted in hand cycles; in the emulated guest a cycle takes ~0.1-0.3 s of wall time
        # torque frames can queue in the lockstep pipeline: tens of cycles between command and motion
        "--settle-timeout-cycles", "300", "--settle-min-cycles", "80",
        "--final-hold-cycles", str(args.final_hold_cycles)]
    if args.max_iterations is not None:
        execute += ["--max-iterations", str(args.max_iterations)]
    if net is not None:
        execute += net.execute_args()
    return {"recorder": rec, "sim": sim, "firmware": firmware, "execute": execute}


class Components:
    """The child processes, their logs in the run folder, and an orderly stop."""

    def __init__(self, run_dir: Path):
        self.run_dir = run_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}

    def start(self, name: str, argv: list[str], inherit_stderr: bool = False, in_guest: bool = False):
        """A subprocess.Popen, or with `in_guest` a guest_agent.GuestProcess (the split rig's guest)."""
        log = self.run_dir / f"{name}.log"
        self.logs[name] = log
        if in_guest:
            p = guest_agent.GuestProcess(argv, log, cwd=REPO)
            self.procs[name] = p
            return p
        fh = open(log, "wb")
        p = subprocess.Popen(argv, stdout=fh, stderr=None if inherit_stderr else subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, start_new_session=True)
        fh.close()
        self.procs[name] = p
        return p

    def wait_for_line(self, name: str, text: str, timeout_s: float) -> bool:
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            if text in self.logs[name].read_text(errors="replace"):
                return True
            if self.procs[name].poll() is not None:
                return False
            time.sleep(0.2)
        return False

    def tail(self, name: str, lines: int = 15) -> str:
        try:
            return "\n".join(f"  | {l}" for l in self.logs[name].read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def stop(self, name: str, sig=signal.SIGTERM, timeout_s: float = 30.0) -> int | None:
        p = self.procs.get(name)
        if p is None:
            return None
        if p.poll() is None:
            p.send_signal(sig)
            try:
                p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        return p.returncode


def listen(url: str | None):
    """LCM listener for step reports and ground truth; returns (lcm, Observation)."""

    url = effective_url(url)
    require_local(url, "allegro-demo")
    lc = lcm.LCM(url)
    obs = Observation()

    def on_step(_ch, data):
        r = decode_untrusted(lcmt_cdscms_step_report, data)
        if r is None:
            obs.decode_errors += 1
            return
        obs.reports.append(r)
        if r.stop_reason and obs.dropped_at_end is None:
            obs.dropped_at_end = obs.dropped

    def on_truth(_ch, data):
        m = decode_untrusted(lcmt_sim_ground_truth, data)
        if m is None:
            obs.decode_errors += 1
            return
        if not m.has_object:
            return
        obs.truth_seen += 1
        obs.dropped = bool(m.dropped)
        obs.object_distance_m = float(m.object_distance_m)
        # the start-up pin is not the grasp, and after the final report the rig is torn down
        if not m.object_held and obs.dropped_at_end is None:
            obs.max_object_distance_m = max(obs.max_object_distance_m, obs.object_distance_m)
            obs.max_object_slip_m = max(obs.max_object_slip_m, float(m.object_slip_m))
            for name in set(other_link_contacts(m.contact_finger, m.contact_link)):
                obs.other_link_contacts[name] = obs.other_link_contacts.get(name, 0) + 1

    lc.subscribe(CHANNEL_STEP, on_step)
    lc.subscribe(CHANNEL_TRUTH, on_truth)
    return lc, obs


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m allegro_tools.ops.demo", description=__doc__.split("\n\n")[1],
                                epilog=__doc__.split("\n\n")[2], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("experiment", nargs="*", default=None,
                   help="experiment names or files (planner/experiments/; default apple1, the paper's first apple "
                        "case), run one after the other in the same rig; `all` = the paper's six cases, followed by "
                        "Tables I/II as measured on the simulated hand")
    p.add_argument("--method", choices=METHODS, default="full",
                   help="cdscms execute --method: full (default), or the paper's ablation (no stabilisation "
                        "after the initial one, no PCR term)")
    p.add_argument("--max-iterations", type=int, default=None,
                   help="stop the optimisation after N accepted steps (default: the method's own stop, at most 25)")
    p.add_argument("--record-can", action=argparse.BooleanOptionalAction, default=True,
                   help="record every CAN frame of the bus, as the robot PC does (default; about 2700 frames/s "
                        "of hand time); --no-record-can leaves them out")
    p.add_argument("--truth-period-ms", type=int, default=30,
                   help="ground-truth period of the simulated hand [ms of hand time] (default 30: the dropped "
                        "flag is latched, so nothing is missed, and the slow guest decodes 10x fewer messages)")
    p.add_argument("--seed", type=int, default=0, help="simulator seed (default 0)")
    p.add_argument("--final-hold-cycles", type=int, default=100,
                   help="control cycles the final grasp is held before the verdict (default 100: 0.3 s of hand time)")
    p.add_argument("--run-dir", type=Path, default=None, help="folder for the recording and the component logs "
                                                               "(default logs/demo-<UTC time>/)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object on stdout")
    p.add_argument("--markdown", type=Path, metavar="FILE", default=None,
                   help="also write the summary table (Tables I/II measured on the simulated hand, beside the "
                        "paper's), dated and with the command, into FILE between its two marker lines "
                        f"({RIG_TABLE_BEGIN} ... {RIG_TABLE_END}; planner/README.md has them); a FILE without them is "
                        "refused before anything runs")
    p.add_argument("--no-report", action="store_true",
                   help="do not write the run's report (make demo writes it natively after the rig run: "
                        "drawing the figures takes minutes in the emulated guest)")
    p.add_argument("--reports", type=Path, metavar="RUN_DIR", default=None,
                   help="run nothing: write the report of every recording in RUN_DIR (a demo's run folder) "
                        "and print where they are; needs no rig")
    return p


def run_experiment(exp: ExperimentSetup, args, run_dir: Path, rig: Rig, fw: Path, say) -> dict:
    """One experiment closed loop in the rig: start the components, run `cdscms execute`, stop
    everything. The result: ok, verdict, row (table_row), recording, run_dir, elapsed_s,
    execute_rc, interrupted, failed (the component that failed, if any)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    fw_config = run_dir / "allegro-fw.toml"
    net = NetworkAuth.create(run_dir) if rig.split else None
    fw_config.write_text(firmware_config_text(FW_MODEL, exp.gravity_palm_m_per_s2)
                         + (net.firmware_toml() if net else ""))
    recording = run_dir / f"{exp.name}.mcap"
    argv_of = commands(run_dir, recording, exp, rig, fw, fw_config, args, net)
    (run_dir / "commands.json").write_text(json.dumps(argv_of, indent=1))
    comps = Components(run_dir)
    lc, obs = listen(None)
    rc_exec: int | None = None
    interrupted = False
    failed: str | None = None
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    t0 = time.monotonic()
    try:
        say(f"recording to {recording}")
        comps.start("recorder", argv_of["recorder"])
        say(f"starting the simulated hand ({exp.name}'s scene, lockstep, gravity {exp.gravity_palm_m_per_s2} m/s^2 "
            f"in the palm frame) on {rig.hand_bus}")
        comps.start("sim", argv_of["sim"])
        if not comps.wait_for_line("sim", "ready", 900):
            failed = "sim"
            raise RuntimeError("allegro-sim did not start")
        say(f"starting allegro-fw on {rig.can}" + (" in the rig's guest (network mode, signed setpoints)"
                                                   if rig.split else ""))
        comps.start("firmware", argv_of["firmware"], in_guest=rig.split)
        say(f"running `cdscms execute {exp.name}{'' if args.method == 'full' else ' --method ' + args.method}` "
            "closed loop")
        ex = comps.start("execute", argv_of["execute"], inherit_stderr=True)
        checked = 0.0
        while ex.poll() is None:
            lc.handle_timeout(100)
            if time.monotonic() - checked < 1.0:   # a guest process's poll is a guest-agent call
                continue
            checked = time.monotonic()
            for name in ("sim", "firmware", "recorder"):
                if comps.procs[name].poll() is not None:
                    failed = name
                    raise RuntimeError(f"{name} exited early (status {comps.procs[name].returncode})")
        rc_exec = ex.returncode
        # the final report may still be in flight; the hand's ground truth keeps arriving, so
        # "until nothing comes" would never end while the simulator runs
        end = time.monotonic() + FINAL_REPORT_WAIT_S
        while not any(r.stop_reason for r in obs.reports) and time.monotonic() < end:
            lc.handle_timeout(100)
    except KeyboardInterrupt:
        interrupted = True
        say("interrupted: stopping the planner (the hand is left holding)")
    except RuntimeError as exc:
        say(str(exc))
    finally:
        # the recording ends with the experiment: the firmware's shut-down (servo off) lets the
        # object fall, which is the rig's teardown, not part of the run
        comps.stop("execute", signal.SIGINT)
        comps.stop("recorder", signal.SIGINT, timeout_s=60)
        comps.stop("firmware")
        comps.stop("sim")
        signal.signal(signal.SIGINT, old_int)
    elapsed = time.monotonic() - t0
    hand_timing = next((ln.removeprefix("allegro-sim: ") for ln in reversed(_lines(comps.logs.get("sim")))
                        if ln.startswith("allegro-sim: wall time")), "")
    if failed:
        print(f"allegro-demo: last lines of {comps.logs[failed]}:\n{comps.tail(failed)}", file=sys.stderr)
    ok, text = verdict(rc_exec, obs)
    try:
        row = table_row(obs.reports)
    except ValueError as exc:
        row = None
        text += f"; {exc}"
        ok = False
    if rc_exec not in (None, 0) and not failed:
        print(f"allegro-demo: cdscms execute exited with status {rc_exec}; its output is above", file=sys.stderr)
    if args.no_report:
        reported = {"report": None, "report_error": f"not written here (--no-report): "
                                                    f"{command('allegro-demo', '--reports', _rel(run_dir))} writes it"}
    else:
        say(f"writing the report of {recording.name}")
        reported = write_run_report(recording)
    return {"experiment": exp.name, "method": args.method, "ok": ok, "verdict": text, "row": row, "paper": exp.paper,
            "recording": str(recording), **reported, "run_dir": str(run_dir), "elapsed_s": round(elapsed, 1),
            "execute_rc": rc_exec, "interrupted": interrupted, "failed": failed,
            "max_object_slip_mm": round(obs.max_object_slip_m * 1000, 2),
            "max_object_travel_mm": round(obs.max_object_distance_m * 1000, 2),
            "other_link_contacts": dict(obs.other_link_contacts), "contacts": contacts_text(obs),
            "hand_timing": hand_timing}


def _lines(path: Path | None) -> list[str]:
    try:
        return path.read_text(errors="replace").splitlines() if path else []
    except OSError:
        return []


def write_run_report(recording: Path) -> dict:
    """`allegro-log report` of a run's recording, into <recording without .mcap>_report/ beside it:
    the paper-style table, theta1/theta2/beta/alpha/PCR per iteration, joint tracking, the
    stiffness ellipsoids. Returns report (index.html), plots and problems, or report None and why."""
    recording = Path(recording)
    if not recording.exists():
        return {"report": None, "report_error": f"no recording {recording}"}
    out = recording.with_name(recording.stem + "_report")
    s = report.write_report(recording, out)
    return {"report": str(out / "index.html"), "report_plots": s["plots"], "report_problems": s["problems"]}


def result_lines(res: dict) -> list[str]:
    """Where a run's results are and how to look at them."""
    rec = Path(res["recording"])
    lines = [f"recording: {rec}  ({command('allegro-log', 'info', _rel(rec))})"]
    if res.get("report"):
        lines.append(f"report: {res['report']}  (theta1/theta2/alpha per iteration, joint tracking, "
                     f"stiffness ellipsoids: {', '.join(res['report_plots'])})")
    else:
        lines.append(f"report: not written ({res.get('report_error', 'no report')})")
    lines.append(f"Foxglove: open {rec.name} (Open local file, or drag it in) and import the layout "
                 f"{_rel(LAYOUT_PATH)}: 3D view of the ellipsoids and object poses in frame palm, joint "
                 f"tracking, theta1/theta2/alpha per iteration, firmware status")
    return lines


def _rel(path: Path) -> Path:
    return path.relative_to(REPO) if path.is_relative_to(REPO) else path


PAPER_KEYS = {"theta1_deg": "theta1", "theta2_deg": "theta2", "beta": "beta", "alpha_nm_per_rad": "alpha",
              "pcr": "pcr"}


def format_summary(results: list[dict], papers: dict | None = None) -> str:
    """Tables I/II as measured on the simulated hand: one line per experiment, initial -> final,
    with the paper's line below it where `papers` ({experiment: ExperimentSetup.paper}) has it."""
    lines = [f"{'case':10s} {'held':5s} {'it':>3s} {'theta1 [deg]':>17s} {'theta2 [deg]':>17s} {'beta':>13s} "
             f"{'alpha [Nm/rad]':>15s} {'PCR':>15s}  slip / carried [mm]"]
    fmt = {"theta1_deg": "{:6.2f}", "theta2_deg": "{:6.2f}", "beta": "{:4.2f}", "alpha_nm_per_rad": "{:4.2f}",
           "pcr": "{:5.2f}"}
    width = {"theta1_deg": 17, "theta2_deg": 17, "beta": 13, "alpha_nm_per_rad": 15, "pcr": 15}

    def cells(get):
        return " ".join(f"{fmt[k].format(get(k)[0])} -> {fmt[k].format(get(k)[1])}".rjust(width[k]) for k in fmt)

    for r in results:
        row = r["row"]
        if row is None:
            lines.append(f"{r['experiment']:10s} {'FAIL':5s} {'-':>3s}  {r['verdict']}")
            continue
        lines.append(f"{r['experiment']:10s} {'yes' if r['ok'] else 'NO':5s} {row['iterations']:3d} "
                     + cells(lambda k: (row[k]["initial"], row[k]["final"]))
                     + f"  {r['max_object_slip_mm']:5.1f} / {r['max_object_travel_mm']:5.1f}"
                     + ("" if not r.get("other_link_contacts") else
                        "  other links touched: " + ", ".join(sorted(r["other_link_contacts"]))))
        paper = (papers or {}).get(r["experiment"], {})
        if all(v in paper for v in PAPER_KEYS.values()):
            lines.append(f"{'  paper':10s} {'':5s} {'':3s} " + cells(lambda k: paper[PAPER_KEYS[k]]))
    return "\n".join(lines)


def markdown_block(summary_text: str, when: dt.datetime, command_line: str, split: bool) -> str:
    """The rig's table as --markdown writes it: dated, with the command that produced it."""
    where = "allegro-rig --split" if split else "allegro-rig"
    return (f"Measured {when.strftime('%Y-%m-%d %H:%M')} UTC by `{command_line}` (inside `{where}`; "
            "`make rig-experiments MARKDOWN=planner/README.md` runs it):\n\n```\n" + summary_text + "\n```\n")


def write_reports(run_dir: Path) -> int:
    """--reports: the report of every recording in a demo's run folder, natively."""
    recordings = sorted(run_dir.rglob("*.mcap"))
    if not recordings:
        print(f"allegro-demo: no recording (*.mcap) in {run_dir}", file=sys.stderr)
        return EXIT_USAGE
    rc = EXIT_OK
    for rec in recordings:
        res = {"recording": str(rec), **write_run_report(rec)}
        if res["report"] is None:
            rc = EXIT_FAILED
        for line in result_lines(res):
            print(line)
    return rc


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    if args.reports is not None:
        return write_reports(args.reports)
    if args.markdown is not None:              # a bad FILE is refused before minutes of runs
        try:
            tables.splice(args.markdown.read_text(), "", RIG_TABLE_BEGIN, RIG_TABLE_END)
        except (OSError, ValueError) as exc:
            print(f"allegro-demo: --markdown {args.markdown}: {exc}", file=sys.stderr)
            return EXIT_USAGE
    rig = Rig.from_environment()
    if rig is None:
        print("allegro-demo: run inside the vcan rig: `make demo`, or "
              "`.venv/bin/allegro-rig --split -- .venv/bin/python -m allegro_tools.ops.demo`", file=sys.stderr)
        return EXIT_USAGE
    fw = find_firmware()
    if fw is None:
        print(f"allegro-demo: {REPO / 'build/firmware/allegro-fw'} not found: run `make build`", file=sys.stderr)
        return EXIT_USAGE
    names = args.experiment or [DEFAULT_EXPERIMENT]
    if names == ["all"]:
        names = list(ALL_EXPERIMENTS)
    try:
        setups = [experiment_setup(n) for n in names]
    except (ValueError, OSError) as exc:
        print(f"allegro-demo: {exc}", file=sys.stderr)
        return EXIT_USAGE
    stamp = dt.datetime.now(dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    base = args.run_dir or REPO / "logs" / f"demo-{stamp}"
    say = lambda msg: print(f"allegro-demo: {msg}", file=sys.stderr, flush=True)  # noqa: E731
    results = []
    for i, exp in enumerate(setups):
        if len(setups) > 1:
            say(f"experiment {i + 1}/{len(setups)}: {exp.name}")
        try:
            res = run_experiment(exp, args, base if len(setups) == 1 else base / exp.name, rig, fw, say)
        except KeyboardInterrupt:          # between two runs: nothing is running
            return EXIT_INTERRUPTED
        results.append(res)
        if not args.json:
            if res["row"] is not None:
                print(format_row(res["row"]))
            print(("OK    " if res["ok"] else "FAIL  ") + res["verdict"])
            print(f"      contacts: {res['contacts']}")
            if res["hand_timing"]:
                print(f"      simulated hand: {res['hand_timing']}")
            for line in result_lines(res):
                print(line)
            print(f"logs: {res['run_dir']}  ({res['elapsed_s']:.0f} s)", flush=True)
        if res["interrupted"]:
            break
    ok = all(r["ok"] for r in results) and len(results) == len(setups)
    if len(setups) > 1 or args.markdown is not None:
        summary_text = format_summary(results, {e.name: e.paper for e in setups})
        (base / "summary.json").write_text(json.dumps({"ok": ok, "runs": results}, indent=1))
        (base / "summary.txt").write_text(summary_text + "\n")
        if not args.json:
            print(f"\n{len(results)} experiments on the simulated hand through the rig "
                  f"(method {args.method}; summary in {_rel(base)}/summary.txt):")
            print(summary_text)
        if args.markdown is not None:
            argv_shown = list(sys.argv[1:] if argv is None else argv)
            if "--run-dir" in argv_shown:          # the folder differs per run: not part of the command
                i = argv_shown.index("--run-dir")
                del argv_shown[i:i + 2]
            block = markdown_block(summary_text, dt.datetime.now(dt.timezone.utc),
                                   " ".join(["allegro-demo", *argv_shown]), rig.split)
            try:
                args.markdown.write_text(tables.splice(args.markdown.read_text(), block,
                                                       RIG_TABLE_BEGIN, RIG_TABLE_END))
                say(f"the table in {args.markdown} rewritten")
            except (OSError, ValueError) as exc:
                print(f"allegro-demo: --markdown {args.markdown}: {exc}", file=sys.stderr)
                ok = False
    if args.json:
        print(json.dumps(results[0] if len(setups) == 1 else {"ok": ok, "runs": results}))
    if any(r["interrupted"] for r in results):
        return EXIT_INTERRUPTED
    return EXIT_OK if ok else EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
