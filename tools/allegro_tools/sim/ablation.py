"""allegro-ablation: the paper's ablation statistics (issue 6; paper section V: 20 repetitions per
case and method, 100 % success with the stabilisation after every step, 0-20 % without).

Each run is the closed loop of `cdscms execute` (execute.Executor: measured initial grasp,
stabilised, then every accepted step as the 5-waypoint trajectory of (q_r, alpha) over dt, settle)
on the native hand (native_hand.py: allegro-sim's MuJoCo physics + allegro-fw's own control core,
333 Hz). It lives beside the simulator because it drives it; the planner knows nothing of it. Methods: "full" (CDS/CMS with stabilisation after every step and the 1/PCR term) and
"ablation" (no stabilisation after the initial one, no PCR term: OptimiseConfig.ablation). The
repetition's seed sets the optimiser's random start, the encoder noise and a sub-millimetre jitter
of the object's placement. A run fails when the physics says the object left the hand (moved more
than allegro-sim's drop threshold relative to the grasping fingertips) or the firmware faulted."""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import textwrap
from dataclasses import dataclass

from cdscms.experiment_file import ALL_EXPERIMENTS
from cdscms.methods import DEFAULT_METHODS, METHOD_CONFIG, METHODS

from .firmware_config import FW_MODEL, firmware_config_text

# paper section V: success over 20 repetitions per case
PAPER_SUCCESS = {"full": "100 %", "ablation": "0-20 %", "ablation-offset": "0-20 %"}


@dataclass(frozen=True)
class RunOutcome:
    case: str
    method: str
    seed: int
    held: bool                     # finished, object never dropped, no firmware fault
    dropped: bool
    max_object_slip_mm: float      # relative to the grasping fingertips, after the release
    max_object_travel_mm: float    # palm frame, from the grasp position (moved by the steps too)
    accepted_steps: int
    stop_reason: str
    error: str = ""                # firmware fault / executor error, "" if none


def native_executor(*args, **kw):
    """execute.Executor with the optimiser run in the loop's thread: the native hand's clock only
    moves in poll, so it waits for the optimiser as the lockstep rig's hand does (and the run does
    not depend on the machine's speed). Imported late: `cdscms --help` must not load numpy."""
    from cdscms.execute import Executor

    class NativeExecutor(Executor):
        def _compute(self, fn, *args):
            return fn(*args)
    return NativeExecutor(*args, **kw)


def run_once(case: str, method: str, seed: int, iterations: int | None = None,
             final_hold_cycles: int = 333, perturb: bool = False) -> RunOutcome:
    """One closed-loop run of experiment `case` (name or file) with `method` and `seed`; `perturb`:
    the object's size, mass, friction and the encoder offsets drawn from the seed
    (perturbation.REALISTIC)."""
    # late: numpy, scipy and MuJoCo are not needed for --help
    from cdscms._validate import GraspInputError
    from cdscms.execute import ExecuteConfig, ExecutionError
    from cdscms.execute_source import OptimiserSource
    from cdscms.experiment import load_experiment

    from .experiment_scene import experiment_scene
    from .native_hand import NativeHand, NativeHandConfig
    from .perturbation import REALISTIC, Perturbation

    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    exp = load_experiment(case)
    scene = experiment_scene(exp.path)
    opt_cfg = dataclasses.replace(exp.config, seed=seed, **METHOD_CONFIG[method])
    if iterations is not None:
        opt_cfg = dataclasses.replace(opt_cfg, iterations=iterations)
    hand = NativeHand(NativeHandConfig(scene.object, scene.gravity_palm_m_per_s2, seed=seed,
                                       grasp_posture_rad=scene.posture_rad,
                                       perturbation=REALISTIC if perturb else Perturbation()),
                      firmware_config_text(FW_MODEL, scene.gravity_palm_m_per_s2), str(FW_MODEL.parent))
    ex = native_executor(hand, OptimiserSource(exp.optimiser(opt_cfg)), exp.name,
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
    return RunOutcome(case=exp.name, method=method, seed=seed, held=not hand.dropped and not error,
                      dropped=hand.dropped, max_object_slip_mm=hand.max_object_slip_m * 1000,
                      max_object_travel_mm=hand.max_object_distance_m * 1000,
                      accepted_steps=max(0, len(res.steps) - 1), stop_reason=res.stop_reason, error=error)


def run_ablation(cases, repetitions: int, methods=DEFAULT_METHODS, iterations: int | None = None,
                 first_seed: int = 0, progress: bool = True, perturb: bool = False) -> list[RunOutcome]:
    """Every case x method x repetition (seeds first_seed, first_seed + 1, ...)."""
    from tqdm import tqdm

    jobs = [(c, m, first_seed + r) for c in cases for m in methods for r in range(repetitions)]
    out = []
    with tqdm(jobs, desc="ablation", unit="run", disable=not progress, file=sys.stderr) as bar:
        for case, method, seed in bar:
            bar.set_postfix_str(f"{case} {method} seed {seed}")
            out.append(run_once(case, method, seed, iterations, perturb=perturb))
    return out


def summary(outcomes: list[RunOutcome]) -> list[dict]:
    """Success rate per case and method, beside the paper's."""
    rows = []
    for case in dict.fromkeys(o.case for o in outcomes):
        for method in METHODS:
            runs = [o for o in outcomes if o.case == case and o.method == method]
            if runs:
                held = sum(o.held for o in runs)
                rows.append({"case": case, "method": method, "runs": len(runs), "held": held,
                             "dropped": sum(o.dropped for o in runs), "errors": sum(bool(o.error) for o in runs),
                             "success_pct": 100.0 * held / len(runs), "paper_success": PAPER_SUCCESS[method],
                             "max_object_slip_mm": max(o.max_object_slip_mm for o in runs)})
    return rows


def format_table(rows: list[dict]) -> str:
    lines = [f"{'case':10s} {'method':9s} {'held/runs':>9s} {'dropped':>7s} {'errors':>6s} {'success':>8s} "
             f"{'paper':>8s} {'max slip':>10s}"]
    for r in rows:
        lines.append(f"{r['case']:10s} {r['method']:9s} {r['held']:>4d}/{r['runs']:<4d} {r['dropped']:7d} {r['errors']:6d} "
                     f"{r['success_pct']:7.0f}% "
                     f"{r['paper_success']:>8s} {r['max_object_slip_mm']:7.1f} mm")
    return "\n".join(lines)


ABLATION_HELP = textwrap.dedent("""\
    The paper's ablation statistics, natively: for every case and method, N closed-loop runs with
    different seeds, each driving the simulated hand (allegro-sim's MuJoCo physics, the catalogue
    object in allegro-sim's grasp near the experiment's initial posture, as allegro-demo starts the
    rig) through allegro-fw's own control core (allegro_core_py, 333 Hz)
    exactly as `cdscms execute` drives the rig: measured initial grasp, stabilised; the start-up
    pin of the object released; every accepted step as a 5-waypoint trajectory, settle; final hold.
    A run succeeds when the object never left the hand (moved by more than the simulator's drop
    threshold, 30 mm, relative to the grasping fingertips) and the firmware never faulted. Methods:
      full             stabilisation after every step, 1/PCR term (the method);
      ablation         the paper's ablation: no stabilisation after the initial one, no PCR term;
                       the optimised poses are commanded as they are (the initial squeeze is
                       given up with the first step);
      ablation-offset  as ablation, but the initial squeeze offset q_r0 - q0 is carried along
                       (a milder reading of the paper's sentence; not run unless asked).
    The seed sets the optimiser's
    random start, the encoder noise (1 count) and a 0.3 mm jitter of the object placement.
    Needs the bindings: make build (pybind11-dev).""")


def build_parser() -> argparse.ArgumentParser:
    a = argparse.ArgumentParser(prog="allegro-ablation", description=ABLATION_HELP,
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="Exit codes: 0 done (whatever the rates), 1 a run could not be executed, 2 bad options.")
    a.add_argument("--repetitions", "-n", type=int, default=20, metavar="N",
                   help="runs per case and method (default 20, the paper's; each takes tens of seconds)")
    a.add_argument("--cases", nargs="+", default=list(ALL_EXPERIMENTS), metavar="CASE",
                   help="experiment names or files (default: the six built-in cases)")
    a.add_argument("--methods", nargs="+", choices=METHODS, default=list(DEFAULT_METHODS),
                   help="default: full ablation")
    a.add_argument("--iterations", type=int, default=None, metavar="K",
                   help="optimisation iterations per run (default: the experiment's, 25)")
    a.add_argument("--first-seed", type=int, default=0, metavar="S", help="seed of the first repetition (default 0)")
    a.add_argument("--perturb", action="store_true",
                   help="a hand that varies like a real one: each run's object size (2 %%), mass (10 %%), friction "
                        "(15 %%) and encoder offsets (5 mrad) drawn from its seed (standard deviations)")
    a.add_argument("--json", action="store_true", help="print runs and summary as one JSON object on stdout")
    a.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    return a


def main(argv=None) -> int:
    return _cmd_ablation(build_parser().parse_args(argv))


def _cmd_ablation(args) -> int:
    from cdscms._validate import GraspInputError

    if args.repetitions < 1 or (args.iterations is not None and args.iterations < 0):
        print("allegro-ablation: --repetitions must be >= 1 and --iterations >= 0", file=sys.stderr)
        return 2
    try:
        import allegro_core_py  # noqa: F401
    except ImportError:
        print("allegro-ablation: allegro_core_py (the firmware core's bindings) is not built: make build",
              file=sys.stderr)
        return 1
    try:
        outcomes = run_ablation(args.cases, args.repetitions, tuple(args.methods), args.iterations,
                                args.first_seed, progress=not args.no_progress, perturb=args.perturb)
    except (GraspInputError, OSError, ValueError) as exc:
        print(f"allegro-ablation: {exc}", file=sys.stderr)
        return 2
    rows = summary(outcomes)
    if args.json:
        json.dump({"runs": [dataclasses.asdict(o) for o in outcomes], "summary": rows}, sys.stdout)
        print()
    else:
        print(format_table(rows))
        for o in outcomes:
            if o.error:
                print(f"{o.case} {o.method} seed {o.seed}: {o.error}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
