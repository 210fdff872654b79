#!/usr/bin/env python3
"""CDS/CMS optimisation benchmark: wall and CPU time per whole iteration (one step of eq. 2 -
by default the constrained sequential QP with osqp, or L-BFGS-B in the velocity box with
--solver lbfgsb - the virtual-object update, the stabilisation and the six checks) on the
paper's first apple case. Target: < 100 ms per iteration (the step dt), so the planner can run
in step with the hand."""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import cdscms  # noqa: F401  (single-threaded BLAS before numpy loads)
import numpy as np

from cdscms.experiment import load_experiment

TARGET_ITERATION_MS = 100.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--experiment", default="apple1", help="built-in experiment or TOML path")
    ap.add_argument("--iterations", type=int, default=5, help="optimisation steps to time")
    ap.add_argument("--solver", choices=("sqp", "lbfgsb"), default="sqp", help="the step's solver")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    exp = load_experiment(args.experiment)
    opt = exp.optimiser(dataclasses.replace(exp.config, iterations=args.iterations, solver=args.solver))
    t0 = time.perf_counter()
    opt.initial(exp.q0)
    t_init = time.perf_counter() - t0
    times, cpu = [], []
    while True:
        t, c = time.perf_counter(), time.process_time()
        s = opt.next()
        if s is None:
            break
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    ms = np.array(times) * 1e3
    cpu_ms = np.array(cpu) * 1e3
    out = {"experiment": exp.name, "solver": args.solver, "initial_grasp_ms": t_init * 1e3, "iterations": len(ms),
           "iteration_ms_median": float(np.median(ms)) if len(ms) else None,
           "iteration_ms_best": float(ms.min()) if len(ms) else None,
           "iteration_cpu_ms_median": float(np.median(cpu_ms)) if len(ms) else None,
           "target_ms": TARGET_ITERATION_MS,
           "stop_reason": opt.run_state.stop_reason}
    if args.json:
        json.dump(out, sys.stdout, indent=1)
        print()
    else:
        print(f"CDS/CMS optimisation ({exp.name}, {args.solver}; target < {TARGET_ITERATION_MS:g} ms per iteration)")
        print(f"  stabilised initial grasp  {out['initial_grasp_ms']:8.1f} ms")
        if len(ms):
            print(f"  per iteration             {out['iteration_ms_median']:8.1f} ms median, "
                  f"{out['iteration_ms_best']:.1f} ms best over {len(ms)} ({out['stop_reason']})")
            # CPU time is what the step costs on an idle machine; wall time includes waiting
            # for a core on a loaded one
            print(f"  per iteration, CPU time   {out['iteration_cpu_ms_median']:8.1f} ms median")
    return 0


if __name__ == "__main__":
    sys.exit(main())
