"""`cdscms`: the CDS/CMS grasp-stiffness planner's command line.

Exit codes: 0 success, 1 internal failure (a bug or a solver that did not converge), 2 bad
input (the message names the field and what is wrong; nothing is written to stdout)."""
from __future__ import annotations

import argparse
import json
import sys
import textwrap
from pathlib import Path

from . import experiments_cli
from ._validate import GraspInputError
from .examples import apple_grasp_json
from .execute_cli import add_command as _add_execute  # closed loop with the hand
from .grasp_io import analyze, parse_grasp

ANALYZE_HELP = textwrap.dedent("""\
    Read one grasp description (JSON) and print one JSON object with every grasp quantity of
    method.md sections 2-4: contact points and normals, G, J, Kc, K, Kt with its principal values
    and axes, the internal-force projector E E^T, the optimal contact forces lambda, the barrier
    cost, PCR, the constraint values sigma and the per-contact stability check (s = -0.01).
    With "Kt_d" also theta1_deg, theta2_deg, beta and Ke (eq. 3); with "stabilise": true the
    stabilised reference q_r of section 5.

    Input keys (SI units: m, N, rad, N/m, Nm/rad; palm frame):
      hand      {"model": "allegro_v4_right"} | {"mjcf": "path.xml"} |
                {"fingers": [{"name": "f1", "base": 4x4, "dh": [[alpha, a, theta, d], ...]},
                             {"name": "f2", "joints": [{"xyz": [..], "rpy": [..], "axis": [..]}, ...],
                              "tip": {"xyz": [..]}}]}
      q         joint angles stacked by finger (added to the DH theta column)
      contacts  [{"finger": "thumb"}, ...] fingertips, or {"finger": 0, "link": k, "along": s}
                (SynGrasp: on the link after joint k, 1-based, at fraction s); default: the
                hand's default set (Allegro: thumb, index, middle)
      object    {"center": [x, y, z]} (radial normals) | {"sphere": {"center", "radius", "mass"}}
                | {"cuboid": {"pose": 4x4, "half_extents": [hx, hy, hz], "mass"}}
      normals   optional, 3 per contact, unit, into the object
      Cs        structural compliance (m/N): a number (x I), nc numbers, or 3nc x 3nc (1e-4)
      kq        nq numbers, or {"alpha": a, "gamma": [...]} (gamma defaults to the hand's)
      w         external wrench on the object [f; moment about the centre] (default 0)
      mu, f_min, f_max, k   barrier parameters (default 0.8, 1, 30, 0.001: the PCR authors')
      Kt_d      optional desired Kt: 3x3, or {"axis": [0, 1, 0], "angle_deg": 45} to rotate Kt
      stabilise optional true: also the section-5 stabilisation (2-5 N bounds)

    Example (the extended apple grasp of the Allegro hand):
      {"hand": {"model": "allegro_v4_right"},
       "q": [0.215, 0.638, 0.507, 0.386, -0.192, 0.664, 0.522, 0.391,
             0, 0, 0, 0, 1.367, 0.225, 0.714, 0.436],
       "contacts": [{"finger": "thumb"}, {"finger": "index"}, {"finger": "middle"}],
       "object": {"sphere": {"center": [0.0943, 0.0258, 0.048], "radius": 0.039, "mass": 0.2}},
       "Cs": 1e-4, "kq": {"alpha": 4}, "w": [0, 0, -1.962, 0, 0, 0],
       "mu": 0.8, "f_min": 1, "f_max": 30, "k": 0.001,
       "Kt_d": {"axis": [0, 1, 0], "angle_deg": 45}}

    `cdscms analyze --example` prints a complete input like this one.""")


def _cmd_analyze(args) -> int:
    if args.example:
        json.dump(apple_grasp_json(), sys.stdout, indent=1)
        print()
        return 0
    if args.grasp is None:
        print("cdscms analyze: error: GRASP.json required (or --example)", file=sys.stderr)
        return 2
    path = Path(args.grasp)
    try:
        text = sys.stdin.read() if args.grasp == "-" else path.read_text()
    except OSError as exc:
        print(f"cdscms analyze: cannot read {args.grasp}: {exc.strerror}", file=sys.stderr)
        return 2
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        print(f"cdscms analyze: {args.grasp}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})",
              file=sys.stderr)
        return 2
    try:
        spec = parse_grasp(doc, path.parent if args.grasp != "-" else Path("."))
        result = analyze(spec)
    except GraspInputError as exc:
        print(f"cdscms analyze: {args.grasp}: {exc}", file=sys.stderr)
        return 2
    json.dump(result, sys.stdout, indent=None if args.compact else 1, allow_nan=False)
    print()
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="cdscms",
        description="CDS/CMS grasp-stiffness planner for the Allegro Hand V4 (and other hands): "
                    "grasp stiffness, contact forces, PCR, stabilisation.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Exit codes: 0 ok, 1 internal failure, 2 bad input. See planner/README.md.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    a = sub.add_parser("analyze", help="grasp quantities of one grasp description (JSON in, JSON out)",
                       description=ANALYZE_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    a.add_argument("grasp", nargs="?", metavar="GRASP.json", help="grasp description file ('-' = stdin)")
    a.add_argument("--example", action="store_true", help="print a complete example input and exit")
    a.add_argument("--compact", action="store_true", help="one-line JSON (default: indented)")
    a.set_defaults(func=_cmd_analyze)
    _add_experiment_commands(sub)
    _add_execute(sub)
    return p


def _add_experiment_commands(sub) -> None:
    experiments_cli.add_commands(sub)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
