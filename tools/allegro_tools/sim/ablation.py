"""allegro-ablation: the paper's ablation statistics (issue 6; paper section V: 20 repetitions per
case and method, 100 % success with the stabilisation after every step, 0-20 % without).

Each run is the closed loop of `cdscms execute` (execute.Executor: measured initial grasp,
stabilised, then every accepted step as the 5-waypoint trajectory of (q_r, alpha) over dt, settle)
on the native hand (native_hand.py: allegro-sim's MuJoCo physics + allegro-fw's own control core,
333 Hz). It lives beside the simulator because it drives it; the planner knows nothing of it. Methods: "full" (CDS/CMS with stabilisation after every step and the 1/PCR term) and
"ablation" (no stabilisation after the initial one, no PCR term: OptimiseConfig.ablation). The
repetition's seed sets the optimiser's random start, the encoder noise and a sub-millimetre jitter
of the object's placement. A run fails when the physics says the object left the hand (moved more
than allegro-sim's drop threshold relative to the grasping fingertips) or the firmware faulted.

The runs are independent, so the sweep (cases x methods x seeds, perturbed or not) runs on Dask
(sweep.py): a LocalCluster of one worker process per core by default, or an existing cluster;
each run depends only on its arguments, so the outcomes are those of a serial run."""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import statistics
import sys
import textwrap
from dataclasses import dataclass

import numpy as np
from cdscms._validate import GraspInputError
from cdscms.execute import ExecuteConfig, ExecutionError, Executor
from cdscms.execute_source import OptimiserSource
from cdscms.experiment import load_experiment
from cdscms.experiment_file import ALL_EXPERIMENTS
from cdscms.methods import DEFAULT_METHODS, METHOD_CONFIG, METHODS
from tqdm import tqdm

from .experiment_scene import experiment_scene
from .firmware_config import FW_MODEL, firmware_config_text
from .native_hand import NativeHand, NativeHandConfig
from .perturbation import REALISTIC, Perturbation
from .physics import PhysicsConfig
from .sweep import SweepError, dask_client, run_sweep

# paper section V: success over 20 repetitions per case. With the stabilisation and the PCR term
# the object never fell; without them 10 % (apple1), 0 % (apple2, orange), 5 % (apple3, crackers).
# For the cube the paper writes that the hand "lost the object 20 % of the times": literally 80 %
# success, though beside the other cases more likely meant as 20 % success - the figure quoted
# here, marked "(?)" so that no table shows it without the doubt.
PAPER_SUCCESS = {"full": "100 %", "ablation": "0-20 %", "ablation-offset": "0-20 %"}
PAPER_ABLATION_SUCCESS = {"apple1": "10 %", "apple2": "0 %", "apple3": "5 %", "cube": "20 % (?)", "orange": "0 %",
                          "crackers": "5 %"}
PAPER_CUBE_NOTE = ('(?) the paper: the hand "lost the object 20 % of the times" in the cube case - literally 80 % '
                   'success; beside its other cases (10 %, 5 %, 0 %) more likely meant as 20 % success, the figure quoted')


def paper_success(case: str, method: str) -> str:
    """The paper's success rate for a case and method (the method's range for cases of one's own)."""
    if method != "full" and case in PAPER_ABLATION_SUCCESS:
        return PAPER_ABLATION_SUCCESS[case]
    return PAPER_SUCCESS[method]


@dataclass(frozen=True)
class RunOutcome:
    case: str
    method: str
    seed: int
    held: bool                     # started, finished, object never dropped, no firmware fault
    dropped: bool
    max_object_slip_mm: float      # relative to the grasping fingertips, after the release
    max_object_travel_mm: float    # palm frame, from the grasp position (moved by the steps too)
    accepted_steps: int
    stop_reason: str
    error: str = ""                # firmware fault / executor error, "" if none
    # this run's hand against the nominal one (perturbation.py; 1, 1, 1, 0, 0 without --perturb)
    object_size_factor: float = 1.0
    object_mass_factor: float = 1.0
    friction_factor: float = 1.0
    max_encoder_offset_mrad: float = 0.0
    max_posture_shift_deg: float = 0.0
    # False: the run never started - the simulated hand found no initial grasp, the planner refused
    # the measured one, or it refused the first step (the hand never left the initial grasp, so
    # holding the object says nothing of the method); never counted as held
    started: bool = True
    # the initial stiffness axis errors at the measured, stabilised grasp (iteration 0) [deg]
    initial_theta1_deg: float = math.nan
    initial_theta2_deg: float = math.nan
    # the change of the slip (the object's distance from where it was gripped, relative to the
    # grasping fingertips: drop.py) over the final hold (the last step's pose held for
    # final_hold_cycles) [mm]: > 0 it moved further out, < 0 back. A held object still sliding out
    # when the run is read shows here; nan if the run ended before the hold (a fault, a refused grasp)
    final_hold_slip_mm: float = math.nan
    # how far the object moved relative to the grasping fingertips over the same hold [mm] (the
    # slip vector's change, >= |final_hold_slip_mm|: a motion at a constant distance counts too)
    final_hold_motion_mm: float = math.nan


def native_executor(*args, **kw):
    """execute.Executor with the optimiser run in the loop's thread: the native hand's clock only
    moves in poll, so it waits for the optimiser as the lockstep rig's hand does (and the run does
    not depend on the machine's speed)."""

    class NativeExecutor(Executor):
        def _compute(self, fn, *args):
            return fn(*args)
    return NativeExecutor(*args, **kw)


def run_once(case: str, method: str, seed: int, iterations: int | None = None,
             final_hold_cycles: int = 333, perturb: bool = False, noslip_iterations: int = 0) -> RunOutcome:
    """One closed-loop run of experiment `case` (name or file) with `method` and `seed`; `perturb`:
    the object's size, mass, friction and the encoder offsets drawn from the seed
    (perturbation.REALISTIC); `noslip_iterations`: MuJoCo's noslip post-processor (physics.py)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    # a bad option is the caller's error, raised here - not a run "that could not start" below
    PhysicsConfig(noslip_iterations=noslip_iterations)
    if not (isinstance(final_hold_cycles, int) and final_hold_cycles >= 0):
        raise ValueError(f"final_hold_cycles must be an integer >= 0, got {final_hold_cycles!r}")
    if not (isinstance(seed, int) and seed >= 0):
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    exp = load_experiment(case)
    scene = experiment_scene(exp.path)
    opt_cfg = dataclasses.replace(exp.config, seed=seed, **METHOD_CONFIG[method])
    if iterations is not None:
        opt_cfg = dataclasses.replace(opt_cfg, iterations=iterations)
    try:
        hand = NativeHand(NativeHandConfig(scene.object, scene.gravity_palm_m_per_s2, seed=seed,
                                           grasp_posture_rad=scene.posture_rad, grasp_object_pose=scene.object_pose,
                                           perturbation=REALISTIC if perturb else Perturbation(),
                                           noslip_iterations=noslip_iterations),
                          firmware_config_text(FW_MODEL, scene.gravity_palm_m_per_s2), str(FW_MODEL.parent))
    except ValueError as exc:
        # the simulator finds no initial grasp of this run's object from this run's posture: a run
        # that could not start, recorded as such (one seed must not end a sweep of hundreds)
        return RunOutcome(case=exp.name, method=method, seed=seed, held=False, dropped=False, max_object_slip_mm=0.0,
                          max_object_travel_mm=0.0, accepted_steps=0, stop_reason="",
                          error=f"could not start: no initial grasp in the simulated hand: {exc}", started=False)
    ex = native_executor(hand, OptimiserSource(exp.optimiser(opt_cfg), exp.faces), exp.name,
                        ExecuteConfig(release_object=True, final_hold_cycles=final_hold_cycles),
                        clock=lambda: hand.time_s)
    error = ""
    try:
        ex.run()
    except (ExecutionError, GraspInputError) as exc:   # a firmware fault; a grasp the planner refuses
        error = f"{type(exc).__name__}: {exc}"
    finally:
        ex.hold()
    res = ex.result
    accepted = max(0, len(res.steps) - 1)
    slips = hand.slip_vector_history_m   # one per poll; the run's last final_hold_cycles polls are the hold
    final_hold_slip_mm = final_hold_motion_mm = math.nan
    if not error and res.steps and len(slips) > final_hold_cycles:
        start_m, end_m = slips[-1 - final_hold_cycles], slips[-1]
        final_hold_slip_mm = float(np.linalg.norm(end_m) - np.linalg.norm(start_m)) * 1000
        final_hold_motion_mm = float(np.linalg.norm(end_m - start_m)) * 1000
    if not res.steps:                      # iteration 0, the stabilised measured grasp, was refused
        started, error = False, f"could not start: the planner refused the initial grasp: {error}"
    else:                                  # no step accepted although some were asked for
        started = bool(error) or accepted > 0 or opt_cfg.iterations == 0
    nominal, obj = scene.object, hand.sim.object
    return RunOutcome(case=exp.name, method=method, seed=seed, held=started and not hand.dropped and not error,
                      dropped=hand.dropped, max_object_slip_mm=hand.max_object_slip_m * 1000,
                      max_object_travel_mm=hand.max_object_distance_m * 1000,
                      accepted_steps=accepted, stop_reason=res.stop_reason, error=error, started=started,
                      initial_theta1_deg=res.steps[0].theta1_deg if res.steps else math.nan,
                      initial_theta2_deg=res.steps[0].theta2_deg if res.steps else math.nan,
                      final_hold_slip_mm=final_hold_slip_mm, final_hold_motion_mm=final_hold_motion_mm,
                      object_size_factor=obj.size_m[0] / nominal.size_m[0], object_mass_factor=obj.mass_kg / nominal.mass_kg,
                      friction_factor=obj.friction / nominal.friction,
                      max_encoder_offset_mrad=float(np.max(np.abs(hand.sim.encoder_offset_rad))) * 1000,
                      max_posture_shift_deg=math.degrees(float(np.max(np.abs(hand.sim.posture_shift_rad)))))


def run_ablation(cases, repetitions: int, methods=DEFAULT_METHODS, iterations: int | None = None,
                 first_seed: int = 0, progress: bool = True, perturb: bool = False, final_hold_cycles: int = 333,
                 serial: bool = False, scheduler: str | None = None, workers: int | None = None,
                 noslip_iterations: int = 0) -> list[RunOutcome]:
    """Every case x method x repetition (seeds first_seed, first_seed + 1, ...), in that order: on
    Dask (sweep.py: a LocalCluster of `workers` processes, default one per core, or the cluster of
    `scheduler`), or one after the other in this process (`serial`). Each run depends only on its
    arguments, so both give the same outcomes."""

    jobs = [(c, m, first_seed + r, iterations, final_hold_cycles, perturb, noslip_iterations)
            for c in cases for m in methods for r in range(repetitions)]
    label = lambda job: f"{job[0]} {job[1]} seed {job[2]}"
    if not serial:
        with dask_client(scheduler, workers) as client:
            return run_sweep(run_once, jobs, client, progress=progress, desc="ablation", label=label)
    out = []
    with tqdm(jobs, desc="ablation", unit="run", disable=not progress, file=sys.stderr) as bar:
        for job in bar:
            bar.set_postfix_str(label(job))
            out.append(run_once(*job))
    return out


def wilson_interval_pct(successes: int, runs: int, z: float = 1.96) -> tuple[float, float]:
    """95 % (z 1.96) Wilson score interval of a success rate [%]: the spread of a rate measured
    over few runs (20 runs at 100 % -> 84-100 %), defined at 0 % and 100 % too."""
    p = successes / runs
    centre = (p + z * z / (2 * runs)) / (1 + z * z / runs)
    half = z / (1 + z * z / runs) * math.sqrt(p * (1 - p) / runs + z * z / (4 * runs * runs))
    return 100.0 * max(0.0, centre - half), 100.0 * min(1.0, centre + half)


def summary(outcomes: list[RunOutcome]) -> list[dict]:
    """Success rate per case and method, beside the paper's."""
    rows = []
    for case in dict.fromkeys(o.case for o in outcomes):
        for method in METHODS:
            runs = [o for o in outcomes if o.case == case and o.method == method]
            if runs:
                held = sum(o.held for o in runs)
                lo, hi = wilson_interval_pct(held, len(runs))
                rows.append({"case": case, "method": method, "runs": len(runs), "held": held,
                             "dropped": sum(o.dropped for o in runs), "errors": sum(bool(o.error) for o in runs),
                             "not_started": sum(not o.started for o in runs),
                             "success_pct": 100.0 * held / len(runs),
                             "success_ci95_pct": (round(lo, 1), round(hi, 1)), "paper_success": paper_success(case, method),
                             "median_object_slip_mm": statistics.median(o.max_object_slip_mm for o in runs),
                             "max_object_slip_mm": max(o.max_object_slip_mm for o in runs)})
    return rows


def format_table(rows: list[dict]) -> str:
    lines = [f"{'case':10s} {'method':9s} {'held/runs':>9s} {'dropped':>7s} {'errors':>6s} {'not started':>11s} "
             f"{'success':>8s} {'95 % interval':>13s} {'paper':>8s} {'median slip':>11s} {'max slip':>10s}"]
    for r in rows:
        lo, hi = r["success_ci95_pct"]
        lines.append(f"{r['case']:10s} {r['method']:9s} {r['held']:>4d}/{r['runs']:<4d} {r['dropped']:7d} {r['errors']:6d} "
                     f"{r['not_started']:11d} "
                     f"{r['success_pct']:7.0f}% {f'{lo:.0f}-{hi:.0f} %':>13s} "
                     f"{r['paper_success']:>8s} {r['median_object_slip_mm']:8.1f} mm {r['max_object_slip_mm']:7.1f} mm")
    return "\n".join(lines)


def format_markdown(rows: list[dict]) -> str:
    """The summary as a Markdown table (planner/README.md's), the paper's figure beside each rate."""
    lines = ["| case | method | held / runs | success | 95 % interval | paper | dropped | refused or faulted "
             "| not started | median slip [mm] | max slip [mm] |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lo, hi = r["success_ci95_pct"]
        lines.append(f"| {r['case']} | {r['method']} | {r['held']}/{r['runs']} | {r['success_pct']:.0f} % | "
                     f"{lo:.0f}-{hi:.0f} % | {r['paper_success']} | {r['dropped']} | {r['errors']} | {r['not_started']} | "
                     f"{r['median_object_slip_mm']:.1f} | {r['max_object_slip_mm']:.1f} |")
    if any("(?)" in r["paper_success"] for r in rows):
        lines += ["", PAPER_CUBE_NOTE + "."]
    return "\n".join(lines)


def write_csv(outcomes: list[RunOutcome], path: str) -> None:
    """One row per run, the columns RunOutcome's fields (stdlib csv; opens in any spreadsheet or pandas)."""
    names = [f.name for f in dataclasses.fields(RunOutcome)]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=names)
        w.writeheader()
        for o in outcomes:
            w.writerow(dataclasses.asdict(o))


def read_csv(path: str) -> list[RunOutcome]:
    """The runs of a file write_csv wrote (the summary and table can be made again from it)."""
    types = {f.name: f.type for f in dataclasses.fields(RunOutcome)}
    conv = {"bool": lambda v: v == "True", "int": int, "float": float, "str": str}
    with open(path, newline="") as fh:
        return [RunOutcome(**{k: conv[types[k]](v) for k, v in row.items()}) for row in csv.DictReader(fh)]


ABLATION_HELP = textwrap.dedent("""\
    The paper's ablation statistics, natively: for every case and method, N closed-loop runs with
    different seeds, each driving the simulated hand (allegro-sim's MuJoCo physics, the catalogue
    object in allegro-sim's grasp near the experiment's initial posture, as allegro-demo starts the
    rig) through allegro-fw's own control core (allegro_core_py, 333 Hz)
    exactly as `cdscms execute` drives the rig: measured initial grasp, stabilised; the start-up
    pin of the object released; every accepted step as a 5-waypoint trajectory, settle; final hold.
    A run succeeds when the object never left the hand (moved by more than the simulator's drop
    threshold, 30 mm, relative to the grasping fingertips) and the firmware never faulted; a run
    that could not start (no initial grasp in the simulated hand, the measured grasp or the first
    step refused by the planner: the hand never left its initial grasp) is reported as not
    started, never as held. Methods:
      full             stabilisation after every step, 1/PCR term (the method);
      ablation         the paper's ablation: no stabilisation after the initial one, no PCR term;
                       the optimised poses are commanded as they are (the initial squeeze is
                       given up with the first step);
      ablation-offset  as ablation, but the initial squeeze offset q_r0 - q0 is carried along
                       (a milder reading of the paper's sentence; not run unless asked).
    The seed sets the optimiser's
    random start, the encoder noise (1 count) and a 0.3 mm jitter of the object placement.
    The runs go to dask.distributed: a LocalCluster of one single-threaded worker process per
    core (--workers N), or an existing cluster (--scheduler ADDRESS); the table is the same as
    a serial run's (--serial), in the order case, method, seed.
    Needs the bindings: make build (pybind11-dev).""")


def _int_in(lo: int, hi: int | None = None):
    """An argparse type: an integer in lo..hi (hi None: no upper bound), else the option's error."""
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if n < lo or (hi is not None and n > hi):
            raise argparse.ArgumentTypeError(f"must be {f'in {lo}..{hi}' if hi is not None else f'>= {lo}'}, got {n}")
        return n
    return parse


def build_parser() -> argparse.ArgumentParser:
    a = argparse.ArgumentParser(prog="allegro-ablation", description=ABLATION_HELP,
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="Exit codes: 0 done (whatever the rates), 1 a run could not be executed, 2 bad options.")
    a.add_argument("--repetitions", "-n", type=_int_in(1), default=20, metavar="N",
                   help="runs per case and method (default 20, the paper's; each takes tens of seconds)")
    a.add_argument("--cases", nargs="+", default=list(ALL_EXPERIMENTS), metavar="CASE",
                   help="experiment names or files (default: the six built-in cases)")
    a.add_argument("--methods", nargs="+", choices=METHODS, default=list(DEFAULT_METHODS),
                   help="default: full ablation")
    a.add_argument("--iterations", type=_int_in(0), default=None, metavar="K",
                   help="optimisation iterations per run (default: the experiment's, 25)")
    a.add_argument("--first-seed", type=_int_in(0), default=0, metavar="S", help="seed of the first repetition (default 0)")
    a.add_argument("--final-hold-cycles", type=_int_in(0), default=333, metavar="N",
                   help="how long the last step's pose is held before the run is read, in 3 ms cycles (default 333, "
                        "1 s); the change of the object's slip over it is each run's final_hold_slip_mm, how far it "
                        "moved final_hold_motion_mm")
    a.add_argument("--noslip-iterations", type=_int_in(0, 1000), default=0, metavar="N",
                   help="MuJoCo's noslip post-processor in the simulated hand (default 0, MuJoCo's default: its soft "
                        "friction lets a grasp held still creep; N > 0 removes the creep)")
    a.add_argument("--perturb", action="store_true",
                   help="a hand that varies like a real one: each run's object size (2 %%), mass (10 %%), friction "
                        "(15 %%), encoder offsets (5 mrad) and initial posture (0.03 rad per joint) drawn from its "
                        "seed (standard deviations; allegro-sim --perturb-seed's)")
    eng = a.add_argument_group("where the runs run (dask.distributed)")
    eng.add_argument("--workers", type=_int_in(1), default=None, metavar="N",
                     help="processes of the LocalCluster (default: one per core of this machine)")
    eng.add_argument("--scheduler", default=None, metavar="ADDRESS",
                     help="run on an existing Dask cluster instead (tcp://host:8786; its workers need this project "
                          "installed, with make build's allegro_core_py)")
    eng.add_argument("--serial", action="store_true",
                     help="one run after the other in this process, no Dask (the same outcomes)")
    a.add_argument("--csv", metavar="FILE", help="also write every run as one row of FILE (CSV)")
    a.add_argument("--from-csv", metavar="FILE",
                   help="run nothing: print the table (or --json) of the runs a --csv FILE recorded")
    a.add_argument("--json", action="store_true", help="print runs and summary as one JSON object on stdout")
    a.add_argument("--markdown", action="store_true", help="print the summary as a Markdown table (planner/README.md's)")
    a.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    return a


def main(argv=None) -> int:
    return _cmd_ablation(build_parser().parse_args(argv))


def _cmd_ablation(args) -> int:
    if args.workers is not None and (args.scheduler or args.serial):
        print("allegro-ablation: --workers is for the LocalCluster (not with --scheduler or --serial)", file=sys.stderr)
        return 2
    if args.scheduler and args.serial:
        print("allegro-ablation: --scheduler and --serial exclude each other", file=sys.stderr)
        return 2
    if args.from_csv:
        try:
            outcomes = read_csv(args.from_csv)
        except (OSError, ValueError, TypeError, KeyError) as exc:
            print(f"allegro-ablation: {args.from_csv} is not a run file of allegro-ablation --csv: {exc}", file=sys.stderr)
            return 2
        return _report(outcomes, args)
    try:
        import allegro_core_py  # noqa: F401, PLC0415 - a probe: without the built bindings the message names make build
    except ImportError:
        print("allegro-ablation: allegro_core_py (the firmware core's bindings) is not built: make build",
              file=sys.stderr)
        return 1
    try:
        outcomes = run_ablation(args.cases, args.repetitions, tuple(args.methods), args.iterations,
                                args.first_seed, progress=not args.no_progress, perturb=args.perturb,
                                serial=args.serial, scheduler=args.scheduler, workers=args.workers,
                                final_hold_cycles=args.final_hold_cycles, noslip_iterations=args.noslip_iterations)
    except (GraspInputError, OSError, ValueError) as exc:
        print(f"allegro-ablation: {exc}", file=sys.stderr)
        return 2
    except SweepError as exc:
        print(f"allegro-ablation: {exc}", file=sys.stderr)
        return 1
    if args.csv:
        try:
            write_csv(outcomes, args.csv)
        except OSError as exc:
            print(f"allegro-ablation: cannot write {args.csv}: {exc}", file=sys.stderr)
            return 2
    return _report(outcomes, args)


def _report(outcomes: list[RunOutcome], args) -> int:
    rows = summary(outcomes)
    if args.json:
        json.dump({"runs": [dataclasses.asdict(o) for o in outcomes], "summary": rows}, sys.stdout)
        print()
    else:
        print(format_markdown(rows) if args.markdown else format_table(rows))
        if not args.markdown and any("(?)" in r["paper_success"] for r in rows):
            print(PAPER_CUBE_NOTE)
        for o in outcomes:
            if o.error or not o.started:
                why = o.error or f"could not start: the planner refused the first step ({o.stop_reason})"
                print(f"{o.case} {o.method} seed {o.seed}: {why}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
