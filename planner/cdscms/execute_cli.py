"""`cdscms execute EXPERIMENT`: the command line of the closed loop (execute.py)."""
from __future__ import annotations

import argparse
import dataclasses
import json
import signal
import sys
import textwrap

from allegro_protocol.lcm_route import NotLocalError
from allegro_protocol.lcm_url import effective_url
from allegro_protocol.signed_feedback import add_feedback_arguments, feedback_from_args
from allegro_protocol.signed_publish import (add_command_key_argument, add_key_arguments, command_signer_from_args,
                                             signer_from_args)

from ._validate import GraspInputError
from .execute import ExecuteConfig, ExecutionError, Executor
from .execute_source import OptimiserSource
from .experiment import load_experiment
from .hand_link import HandLink
from .methods import METHOD_CONFIG, METHOD_HELP, METHODS
from .settle import SettleConfig

EXECUTE_HELP = textwrap.dedent("""\
    Run one experiment closed loop with the hand through allegro-fw (LCM):

      1. wait for the firmware's state (ALLEGRO_STATE) and status; arm it if it is idle
         (lcmt_allegro_control ARM: servo on, holding the measured position);
      2. read the encoder angles: they are the initial grasp (the object pose is fitted to the
         fingertips); stabilise it (method.md section 5) and command it;
      3. for every accepted optimisation step send the 5-waypoint linear trajectory of joint
         reference q_r and stiffness alpha (k_q = alpha * Gamma) over dt, then wait until the
         hand has settled (counted in control cycles, so lockstep simulation works too);
      4. publish lcmt_cdscms_step_report on CDSCMS_STEP for every iteration (theta1, theta2,
         beta, alpha, PCR, cost, Kt, object estimate, q_r), the last one with the stop reason;
      5. keep the final grasp for --final-hold-cycles, then leave the hand holding (HOLD).

    Ctrl-C (SIGINT) or SIGTERM stops at once and leaves the hand holding (firmware HOLD: the
    measured position with its safe stiffness), never limp. The optimiser runs in a worker thread
    while the active setpoint is re-sent every 20 ms, so the firmware's setpoint watchdog
    (50 ms) never engages during a long optimisation step.""")

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def add_command(sub) -> None:
    e = sub.add_parser("execute", help="run one experiment closed loop on the hand (allegro-fw over LCM)",
                       description=EXECUTE_HELP, formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="Exit codes: 0 done, 1 hand or firmware failure (the message says which), "
                              "2 bad experiment or options, 130 interrupted (hand left holding).")
    e.add_argument("experiment", metavar="EXPERIMENT",
                   help="experiment name (planner/experiments/NAME.toml) or file")
    e.add_argument("--lcm-url", default=None,
                   help="LCM URL (default: $LCM_DEFAULT_URL, else udpm://239.255.76.67:7667?ttl=0, the firmware's default too)")
    e.add_argument("--method", choices=METHODS, default="full",
                   help="full (default): the method; ablation / ablation-offset: the paper's comparison "
                        "without stabilisation and PCR term - " + METHOD_HELP)
    e.add_argument("--max-iterations", type=int, default=None, metavar="N",
                   help="stop after N accepted steps (reduced runs, e.g. the rig test); default: the method's")
    e.add_argument("--release-object", action="store_true",
                   help="simulated hand only: once the stabilised initial grasp has settled, end allegro-sim's "
                        "start-up hold of the object (ALLEGRO_SIM_CONTROL), so that from then on only the "
                        "fingers hold it")
    e.add_argument("--release-after-cycles", type=int, default=150, metavar="N",
                   help="with --release-object: control cycles between the settled initial grasp and the release "
                        "(default 150: the squeeze must have built up on the hand, not only in the firmware)")
    e.add_argument("--connect-timeout-s", type=float, default=10.0, metavar="S",
                   help="wall time to wait for allegro-fw's first state and status (default 10; the emulated "
                        "rig needs more while the other programs start)")
    e.add_argument("--settle-timeout-cycles", type=int, default=333, metavar="N",
                   help="control cycles (3 ms) to wait for the hand to settle after a step before going on "
                        "with a warning (default 333 = 1 s of hand time)")
    e.add_argument("--settle-min-cycles", type=int, default=30, metavar="N",
                   help="never call the hand settled sooner than N cycles after a command (default 30): torques "
                        "reach the hand later than its positions reach the planner, and a hand that has not "
                        "started to move yet looks still")
    e.add_argument("--final-hold-cycles", type=int, default=333, metavar="N",
                   help="control cycles to keep the final grasp before the final report (default 333)")
    e.add_argument("--sender", default=None, help="sender name in the setpoints (default 'cdscms execute EXPERIMENT')")
    e.add_argument("--json", action="store_true", help="print the run's result as one JSON object on stdout")
    add_key_arguments(e, "setpoints and commands")
    add_command_key_argument(e)
    add_feedback_arguments(e)
    e.set_defaults(func=_cmd_execute)


def _cmd_execute(args) -> int:
    log = lambda msg: print(f"cdscms execute: {msg}", file=sys.stderr, flush=True)  # noqa: E731
    try:
        name, source = _load_source(args.experiment, args.method)
        cfg = ExecuteConfig(settle=SettleConfig(timeout_cycles=args.settle_timeout_cycles,
                                                min_cycles=args.settle_min_cycles),
                            connect_timeout_s=args.connect_timeout_s, release_object=args.release_object,
                            release_after_cycles=args.release_after_cycles,
                            final_hold_cycles=args.final_hold_cycles, max_iterations=args.max_iterations)
    except (GraspInputError, OSError) as exc:
        print(f"cdscms execute: {args.experiment}: {exc}", file=sys.stderr)
        return EXIT_USAGE

    try:
        signer = signer_from_args(args)
        command_signer = command_signer_from_args(args)
        if command_signer is not None and signer is None:
            raise ValueError("--command-key-file goes with --key-file (the planner's key signs the setpoints)")
        feedback = feedback_from_args(args)
    except ValueError as exc:   # KeyFileError, or a missing / bad --hand-id
        print(f"cdscms execute: {exc}", file=sys.stderr)
        return EXIT_USAGE
    try:
        link = HandLink(args.lcm_url, args.sender or f"cdscms execute {name}", signer=signer, feedback=feedback,
                        command_signer=command_signer)
    except NotLocalError as exc:
        print(exc, file=sys.stderr)
        return EXIT_USAGE
    except (RuntimeError, OSError) as exc:
        print(f"cdscms execute: cannot open LCM ({effective_url(args.lcm_url)}): {exc}", file=sys.stderr)
        return EXIT_FAILED
    ex = Executor(link, source, name, cfg, log=log)

    def on_term(*_):
        raise KeyboardInterrupt
    old = signal.signal(signal.SIGTERM, on_term)
    rc = EXIT_OK
    try:
        res = ex.run()
        log(f"done: {res.stop_reason}; {len(res.steps) - 1} accepted steps, {res.settle_timeouts} settle timeouts, "
            f"{res.watchdog_holds} watchdog holds, {res.stale_rejects} overtaken re-sends; "
            f"{res.compute_s:.1f} s of it planning")
    except KeyboardInterrupt:
        log("interrupted: leaving the hand holding")
        rc = EXIT_INTERRUPTED
    except ExecutionError as exc:
        log(f"error: {exc}")
        rc = EXIT_FAILED
    except GraspInputError as exc:
        log(f"error: {exc}")
        rc = EXIT_FAILED
    finally:
        try:
            ex.hold()
        finally:
            signal.signal(signal.SIGTERM, old)
            link.close()
    if args.json:
        r = ex.result
        json.dump({"experiment": name, "exit": rc, "stop_reason": r.stop_reason, "settle_timeouts": r.settle_timeouts,
                   "watchdog_holds": r.watchdog_holds, "stale_rejects": r.stale_rejects,
                   "steps": [{"iteration": s.iteration, "theta1_deg": s.theta1_deg, "theta2_deg": s.theta2_deg,
                              "beta": s.beta, "alpha_nm_per_rad": s.alpha_nm_per_rad,
                              "alpha_commanded_nm_per_rad": s.alpha_commanded_nm_per_rad, "pcr": s.pcr,
                              "q_r_rad": s.q_r_rad.tolist()} for s in r.steps]}, sys.stdout)
        print()
    return rc


def _load_source(experiment: str, method: str = "full"):
    """(name, StepSource) of an experiment name or file, optimised with `method` (ablation.py)."""

    exp = load_experiment(experiment)
    return exp.name, OptimiserSource(exp.optimiser(dataclasses.replace(exp.config, **METHOD_CONFIG[method])), exp.faces)
