"""`cdscms run EXPERIMENT` and `cdscms table`: the paper's experiments offline (virtual hand)."""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from tqdm import tqdm

from . import tables
from ._validate import GraspInputError
from .experiment import builtin_experiments, load_experiment, table_row
from .experiment_new import BOX_RPY_RAD, NewExperiment, SynthesisError, new_experiment
from .figures import plot_run

RUN_HELP = """\
Run one experiment offline on the virtual hand: the stabilised initial grasp, then up to 25
CDS/CMS steps (method.md section 6), and print the paper's table row (theta1, theta2 in deg, beta,
alpha in Nm/rad, PCR; initial and final) next to the paper's numbers.

EXPERIMENT is a built-in name (apple1, apple2, apple3, cube, orange, crackers: the files in
planner/experiments/) or a path to a TOML file of the same form. Same file and seed, same
trajectory. PCR is the objective's index, the paper's scale (the stabilisation's 2-5 N bounds,
mu 0.8, PCR = 1 / V); "PCR authors" beside it is the PCR authors' own set (1-30 N, nc / V).
Targets are written in the paper's frame (method.md section 8)."""

TABLE_HELP = """\
Run all six experiments and print Tables I and II in the paper's layout, each measured row next to
the paper's. Takes a few minutes (each step is a constrained optimisation). --markdown prints the
same as the markdown table of planner/README.md; --markdown FILE rewrites that table in FILE
between its marker lines (the README's is generated this way, and a test reruns it)."""


def _config_overrides(exp, args):
    cfg = exp.config
    kw = {}
    if args.iterations is not None:
        kw["iterations"] = args.iterations
    if args.seed is not None:
        kw["seed"] = args.seed
    if args.ablation:
        kw.update(stabilise_each_step=False, pcr_term=False)
    if getattr(args, "solver", None) is not None:
        kw["solver"] = args.solver
    return dataclasses.replace(cfg, **kw) if kw else cfg


def _progress_bar(total, desc, enabled):
    if not enabled:
        return None, (lambda run, step: None)
    bar = tqdm(total=total, desc=desc, unit="step", file=sys.stderr, leave=False)

    def cb(run, step):
        if step is not None:
            bar.update(1)
            bar.set_postfix(theta1=f"{step.theta1_deg:.1f}", theta2=f"{step.theta2_deg:.1f}")
    return bar, cb


def run_one(exp, cfg, show_progress=True):
    bar, cb = _progress_bar(cfg.iterations, exp.name, show_progress)
    t0 = time.perf_counter()
    try:
        run = exp.run(cfg, progress=cb)
    finally:
        if bar is not None:
            bar.close()
    dt = time.perf_counter() - t0
    row = table_row(run)
    row["seconds"] = dt
    row["seconds_per_iteration"] = dt / max(1, row["iterations"])
    return run, row


def _fmt_row(label, vals):
    return f"  {label:<28s}" + "".join(f"{v:>10.4g}" for v in vals)


def print_rows(exp, row, out=None):
    out = sys.stdout if out is None else out
    keys = ("theta1", "theta2", "beta", "alpha", "pcr", "pcr_report")
    print(f"{exp.name}: {exp.title}; target {exp.target_label}", file=out)
    print(f"  {'':<28s}" + "".join(f"{k:>10s}" for k in ("theta1", "theta2", "beta", "alpha", "PCR", "PCR auth")), file=out)
    print(_fmt_row("init (measured)", [row[k][0] for k in keys]), file=out)
    print(_fmt_row(f"final (measured, it {row['iterations']})", [row[k][1] for k in keys]), file=out)
    if exp.paper:
        print(_fmt_row("init (paper)", [exp.paper.get(k, (float('nan'),) * 2)[0] for k in keys[:5]]), file=out)
        print(_fmt_row("final (paper)", [exp.paper.get(k, (float('nan'),) * 2)[1] for k in keys[:5]]), file=out)
    print(f"  stop: {row['stop_reason']}; {row['seconds_per_iteration']:.2f} s per iteration", file=out)


def pcr_names(cfg) -> str:
    return f"PCR: {cfg.pcr.name}; PCR auth: {cfg.pcr_report.name}"


def _row_json(exp, run, row):
    return {"experiment": exp.name, "title": exp.title, "target": exp.target_label,
            **{k: list(row[k]) for k in ("theta1", "theta2", "beta", "alpha", "pcr", "pcr_report")},
            "pcr_index": run_cfg_names(exp)[0], "pcr_report_index": run_cfg_names(exp)[1],
            "alpha_commanded_final": run.final.alpha_cmd, "iterations": row["iterations"],
            "stop_reason": row["stop_reason"], "rejected": run.rejected,
            "stable_throughout": all(bool(s.stable.all()) for s in run.steps),
            "in_contact_throughout": all(bool(s.in_contact.all()) for s in run.steps),
            "max_drift_mm": max(float(s.drift_m.max()) for s in run.steps) * 1e3,
            "max_link_depth_mm": max(s.link_depth_m for s in run.steps) * 1e3,
            "max_finger_overlap_mm": max(s.link_overlap_m for s in run.steps) * 1e3,
            "seconds": row["seconds"], "seconds_per_iteration": row["seconds_per_iteration"],
            "paper": {k: list(v) for k, v in exp.paper.items()}}


def run_cfg_names(exp) -> tuple[str, str]:
    return exp.config.pcr.name, exp.config.pcr_report.name


def _cmd_run(args) -> int:
    try:
        exp = load_experiment(args.experiment)
        cfg = _config_overrides(exp, args)
        run, row = run_one(exp, cfg, show_progress=not args.no_progress)
    except GraspInputError as exc:
        print(f"cdscms run: {exc}", file=sys.stderr)
        return 2
    if getattr(args, "plot", None):
        plot_run(exp, run, args.plot)
        print(f"cdscms run: plot written to {args.plot}", file=sys.stderr)
    if args.json:
        d = _row_json(exp, run, row)
        d["steps"] = [{"iteration": s.iteration, "theta1": s.theta1_deg, "theta2": s.theta2_deg, "beta": s.beta,
                       "Ke": s.Ke, "alpha": s.alpha, "alpha_cmd": s.alpha_cmd, "pcr": s.pcr,
                       "pcr_report": s.pcr_report, "cost": s.cost,
                       "q": s.q.tolist(), "q_r": s.q_r.tolist(), "object_pose": s.object_pose.tolist(),
                       "drift_mm": (s.drift_m * 1e3).tolist(), "link_depth_mm": s.link_depth_m * 1e3,
                       "finger_overlap_mm": s.link_overlap_m * 1e3} for s in run.steps]
        json.dump(d, sys.stdout, indent=1)
        print()
    else:
        print_rows(exp, row)
        print("  " + pcr_names(cfg))
    return 0


def _cmd_table(args) -> int:
    exps = [load_experiment(p) for p in builtin_experiments()]
    if args.markdown not in (None, "-"):         # a bad FILE is refused before minutes of runs

        try:
            tables.splice(Path(args.markdown).read_text(), "")
        except (OSError, ValueError) as exc:
            print(f"cdscms table: --markdown {args.markdown}: {exc}", file=sys.stderr)
            return 2
    order = {"apple1": 0, "apple2": 1, "apple3": 2, "cube": 3, "orange": 4, "crackers": 5}
    exps.sort(key=lambda e: order.get(e.name, 99))
    results = []
    for e in exps:
        run, row = run_one(e, _config_overrides(e, args), show_progress=not args.no_progress)
        results.append((e, run, row))
    if args.json:
        json.dump([_row_json(e, r, row) for e, r, row in results], sys.stdout, indent=1)
        print()
        return 0
    if args.markdown is not None:
        cfg = results[0][0].config
        text = tables.render([_row_json(e, r, row) for e, r, row in results], cfg.pcr.name, cfg.pcr_report.name)
        if args.markdown == "-":
            sys.stdout.write(text)
            return 0
        path = Path(args.markdown)
        try:
            path.write_text(tables.splice(path.read_text(), text))
        except (OSError, ValueError) as exc:
            print(f"cdscms table: --markdown {path}: {exc}", file=sys.stderr)
            return 2
        print(f"cdscms table: the table in {path} rewritten", file=sys.stderr)
        return 0
    for table, title in (("I", "TABLE I: apple"), ("II", "TABLE II: cube, orange, crackers pack")):
        print(title + (" (ablation: no stabilisation after the initial one, no PCR term)" if args.ablation else ""))
        for e, r, row in results:
            if e.table == table:
                print_rows(e, row)
        print()
    print(pcr_names(results[0][0].config))
    return 0


EXPERIMENT_NEW_HELP = """\
Write a new experiment file (the form of planner/experiments/*.toml) for `cdscms run`: the
object, the posture the grasp starts near, the contacting fingers and the target. The initial
grasp is synthesised - the joint angles near the chosen posture whose fingertip spheres touch the
object, with the object centre free, a squeeze that balances without friction, and every other
link of the Allegro hand clear of the object - and checked: the file loads, and the stabilised
initial grasp holds the object. Nothing is written otherwise.

  object    --shape sphere --radius-m R | --shape cuboid --half-extents-m HX,HY,HZ; --mass-kg M
            (cuboid: --faces=F1,F2,... names the face each finger touches, in the cuboid's
            axes, e.g. --faces=-x,+x,+x - with "=", as the value starts with "-"; default the
            thumb on -x, the others on +x: gripped across the x extent; --rpy-rad=R,P,Y its
            orientation in the palm frame, default {box_rpy}: the crackers pack's, turned
            45 deg about the palm's y, which suits a thin pack gripped across its thin side (a
            60 mm cube finds no clear grip so); the file states both, and the simulated hand
            grips the box so)
  posture   --posture NAME (a pre-shape of the built-in files: extended, middle, folded) or
            --q-rad Q1,...,Q16 (joint angles, index middle ring thumb, 4 each)
  fingers   --fingers thumb,index,middle (the default)
  target    --rotate AXIS:DEG (Kt_d = R Kt0 R^T of the initial Kt, AXIS one of X, Y, Z) or
            --kt-diag-n-per-m K1,K2,K3 (Kt_d = diag); in --frame paper (default; the palm axes)

Examples:
  cdscms experiment new plum.toml --shape sphere --radius-m 0.03 --mass-kg 0.1 \\
      --posture folded --rotate Y:-30
  cdscms run plum.toml
  cdscms experiment new pack.toml --shape cuboid --half-extents-m 0.015,0.05,0.03 \\
      --mass-kg 0.08 --posture middle --kt-diag-n-per-m 2000,200,100

Exit codes: 0 written, 2 bad arguments (the message names the one) or OUT exists (--force
overwrites), 1 no touching posture near the start, or a grasp the hand would not hold.""".format(
    box_rpy=",".join(f"{v:g}" for v in BOX_RPY_RAD))


def _floats(text, what):
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise GraspInputError(f"--{what}: expected comma-separated numbers, got {text!r}") from None


def _spec_from_args(args):
    rotate = None
    if args.rotate is not None:
        axis, sep, deg = args.rotate.partition(":")
        if not sep:
            raise GraspInputError(f"--rotate: expected AXIS:DEG (e.g. Y:45), got {args.rotate!r}")
        rotate = (axis.strip().upper(), _floats(deg, "rotate")[0])
    if args.shape == "sphere":
        if args.radius_m is None or args.half_extents_m is not None:
            raise GraspInputError("--shape sphere: give --radius-m (and no --half-extents-m)")
        size = (args.radius_m,)
    else:
        if args.half_extents_m is None or args.radius_m is not None:
            raise GraspInputError("--shape cuboid: give --half-extents-m HX,HY,HZ (and no --radius-m)")
        size = _floats(args.half_extents_m, "half-extents-m")
    name = args.name or Path(args.out).stem
    return NewExperiment(
        name=name, shape=args.shape, size_m=size, mass_kg=args.mass_kg, posture=args.posture,
        q_rad=_floats(args.q_rad, "q-rad") if args.q_rad is not None else None,
        fingers=tuple(f.strip() for f in args.fingers.split(",")) if args.fingers else None,
        rotate=rotate, kt_diag_n_per_m=_floats(args.kt_diag_n_per_m, "kt-diag-n-per-m") if args.kt_diag_n_per_m else None,
        frame=args.frame, title=args.title,
        faces=tuple(f.strip() for f in args.faces.split(",")) if args.faces else None,
        center_m=_floats(args.center_m, "center-m") if args.center_m else None,
        rpy_rad=_floats(args.rpy_rad, "rpy-rad") if args.rpy_rad else None,
        gravity_palm_m_s2=_floats(args.gravity_palm_m_s2, "gravity-palm-m-s2") if args.gravity_palm_m_s2
        else (0.0, 0.0, -9.81),
        seed=args.seed, iterations=args.iterations)


def _cmd_experiment_new(args) -> int:
    out = Path(args.out)
    if out.exists() and not args.force:
        print(f"cdscms experiment new: {out} exists (--force overwrites it)", file=sys.stderr)
        return 2
    try:
        text = new_experiment(_spec_from_args(args))
    except GraspInputError as exc:
        print(f"cdscms experiment new: {exc}", file=sys.stderr)
        return 2
    except SynthesisError as exc:
        print(f"cdscms experiment new: {exc}", file=sys.stderr)
        return 1
    try:
        out.write_text(text)
    except OSError as exc:
        print(f"cdscms experiment new: cannot write {out}: {exc.strerror}", file=sys.stderr)
        return 1
    print(f"cdscms experiment new: {out} written (cdscms run {out})", file=sys.stderr)
    return 0


def _add_experiment_new(sub) -> None:
    e = sub.add_parser("experiment", help="experiment files: `experiment new` writes one",
                       description="Experiment files (planner/experiments/*.toml and your own).")
    esub = e.add_subparsers(dest="experiment_command", metavar="SUBCOMMAND", required=True)
    p = esub.add_parser("new", help="write a new experiment file with a synthesised initial grasp",
                        description=EXPERIMENT_NEW_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", metavar="OUT.toml", help="the file to write")
    p.add_argument("--shape", choices=("sphere", "cuboid"), required=True, help="the object's shape")
    p.add_argument("--radius-m", type=float, help="sphere radius (m)")
    p.add_argument("--half-extents-m", metavar="HX,HY,HZ", help="cuboid half extents (m), in its axes")
    p.add_argument("--mass-kg", type=float, required=True, help="object mass (kg)")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--posture", help="a named pre-shape of the built-in files (extended, middle, folded)")
    g.add_argument("--q-rad", metavar="Q1,...,Q16", help="joint angles to start near (rad)")
    p.add_argument("--fingers", metavar="F1,F2,...", help="contacting fingers (default thumb,index,middle)")
    t = p.add_mutually_exclusive_group(required=True)
    t.add_argument("--rotate", metavar="AXIS:DEG", help="target Kt_d = R Kt0 R^T, R about X, Y or Z by DEG")
    t.add_argument("--kt-diag-n-per-m", metavar="K1,K2,K3", help="target Kt_d = diag(K1, K2, K3) (N/m)")
    p.add_argument("--frame", default="paper", help="the target's frame: paper (default), palm, syngrasp-example")
    p.add_argument("--faces", metavar="F1,F2,...", help="cuboid: the face each finger touches (+x, -x, +y, ...)")
    p.add_argument("--rpy-rad", metavar="R,P,Y", help="cuboid: its orientation in the palm frame (roll, pitch, "
                                                      "yaw; with '=' when it starts with '-'; default "
                                                      + ",".join(f"{v:g}" for v in BOX_RPY_RAD) + ", the crackers pack's)")
    p.add_argument("--center-m", metavar="X,Y,Z", help="where the object centre starts (default: among the "
                                                       "fingertips of the posture)")
    p.add_argument("--gravity-palm-m-s2", metavar="GX,GY,GZ",
                   help="gravity in the palm frame (default 0,0,-9.81: fingers up, the built-in files')")
    p.add_argument("--name", help="the experiment's name (default: OUT's stem)")
    p.add_argument("--title", help="its title (default: from the choices)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random initial velocities (0)")
    p.add_argument("--iterations", type=int, default=25, help="iteration limit (25)")
    p.add_argument("--force", action="store_true", help="overwrite OUT if it exists")
    p.set_defaults(func=_cmd_experiment_new)


def add_commands(sub) -> None:
    _add_experiment_new(sub)
    for name, help_, desc, fn in (("run", "run one experiment offline and print its table row", RUN_HELP, _cmd_run),
                                  ("table", "run all six experiments; print Tables I and II", TABLE_HELP, _cmd_table)):
        p = sub.add_parser(name, help=help_, description=desc, formatter_class=argparse.RawDescriptionHelpFormatter)
        if name == "run":
            p.add_argument("experiment", metavar="EXPERIMENT", help="built-in name or TOML path")
            p.add_argument("--plot", metavar="PNG", help="also write the paper's figure of the run: errors "
                                                          "per iteration, the stabilised hand and object initial "
                                                          "and final, the Kt ellipsoids initial / target / final "
                                                          "(3D, palm frame)")
        p.add_argument("--iterations", type=int, help="override the iteration limit (paper: 25)")
        p.add_argument("--seed", type=int, help="override the seed of the random initial velocities")
        p.add_argument("--solver", choices=("sqp", "lbfgsb"),
                       help="each step: sqp = the constrained sequential QP (osqp; default), lbfgsb = "
                            "L-BFGS-B in the velocity box only (no clearance constraints)")
        p.add_argument("--ablation", action="store_true",
                       help="the paper's comparison: no stabilisation after the initial one, no PCR term")
        p.add_argument("--json", action="store_true", help="machine-readable output (run: with every step)")
        p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
        if name == "table":
            p.add_argument("--markdown", nargs="?", const="-", metavar="FILE",
                           help="the markdown table (stdout), or rewrite it in FILE between its markers")
        p.set_defaults(func=fn)
