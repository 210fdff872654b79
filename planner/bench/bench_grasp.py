#!/usr/bin/env python3
"""Grasp-model benchmark (issue 4): time per evaluation for a new q (contact points, G, J, Kc, K,
Kt axis errors of eq. 3) and per converged PCR solve, for a three-finger grasp.

Reference on this machine: SynGrasp under Octave takes 5.66 ms per evaluation and 201.7 ms per
converged PCR (76.7 ms with its authors' loose tolerance) on a comparable 3-finger, 9-joint grasp.
Targets (100x faster): <= 56 us and <= 2 ms. Timings are the median (and the best) of several
repeats of many calls, so a noisy shared machine shows up as a gap between the two."""
from __future__ import annotations

import argparse
import json
import sys
import time
import timeit

import cdscms  # noqa: F401  (single-threaded BLAS before numpy loads)
import numpy as np

from cdscms import transforms as tf
from cdscms.allegro import allegro_v4_right
from cdscms.contacts import fingertip_contacts, make_contacts
from cdscms.examples import APPLE_EXTENDED_CENTER_M, APPLE_EXTENDED_Q, APPLE_RADIUS_M
from cdscms.forces import PCR_PARAMS, internal_force_basis, optimise_forces, particular_forces
from cdscms.grasp import StiffnessTarget, rotated_target
from cdscms.hand import Finger, Hand
from cdscms.objects import CenterOnly, Sphere, gravity_wrench
from cdscms.state import GraspModel

TARGET_EVAL_US = 56.0
TARGET_PCR_MS = 2.0


TIMER = time.perf_counter


def _time(fn, number: int, repeat: int) -> tuple[float, float]:
    runs = timeit.repeat(fn, number=number, repeat=repeat, timer=TIMER)
    per = sorted(r / number for r in runs)
    return per[len(per) // 2], per[0]


def three_finger_9_joint():
    """A SynGrasp-like 3-finger hand, 3 DH joints per finger, bases 120 degrees apart."""
    fingers = []
    for i, ang in enumerate(np.radians([0, 120, 240])):
        base = tf.make_transform(tf.rot_z(ang), [0.04 * np.cos(ang), 0.04 * np.sin(ang), 0.0])
        dh = [[np.pi / 2, 0.0, 0.0, 0.0], [0.0, 0.05, 0.0, 0.0], [0.0, 0.04, 0.0, 0.0]]
        fingers.append(Finger.from_dh(f"f{i}", dh, base, gamma=[1.0, 0.95, 0.8]))
    hand = Hand("syngrasp_like_3x3", tuple(fingers))
    q = np.tile([0.0, 1.2, 0.8], 3)
    return hand, make_contacts(hand, [{"finger": i} for i in range(3)]), q, CenterOnly([0, 0, 0.075])


def bench_case(name, hand, contacts, q0, obj, number, repeat):
    model = GraspModel(hand, contacts, 1e-4)
    kq = hand.kq(4.0)
    st0 = model.evaluate(q0, kq, obj)
    target = StiffnessTarget(rotated_target(st0.Kt, tf.rot_y(np.pi / 4)))
    rng = np.random.default_rng(0)
    qs = [q0 + rng.uniform(-0.01, 0.01, hand.nq) for _ in range(64)]   # a new q every call
    it = iter(range(1 << 62))

    def evaluate():
        s = model.evaluate(qs[next(it) & 63], kq, obj)
        return target.error(s.K[:3, :3])

    ev_med, ev_min = _time(evaluate, number, repeat)
    w = gravity_wrench(0.2)
    E = internal_force_basis(st0.G, st0.J, kq, model.Cs)
    lam_p = particular_forces(st0.G, w)

    def solve():
        return optimise_forces(E, lam_p, st0.normals, PCR_PARAMS)

    def pcr_full():
        E_ = internal_force_basis(st0.G, st0.J, kq, model.Cs)
        return optimise_forces(E_, particular_forces(st0.G, w), st0.normals, PCR_PARAMS)

    n_pcr = max(1, number // 50)
    solve_med, solve_min = _time(solve, n_pcr, repeat)
    full_med, full_min = _time(pcr_full, n_pcr, repeat)
    sol = solve()
    return {"case": name, "nq": hand.nq, "nc": contacts.nc,
            "eval_us_median": ev_med * 1e6, "eval_us_best": ev_min * 1e6,
            "pcr_solve_ms_median": solve_med * 1e3, "pcr_solve_ms_best": solve_min * 1e3,
            "pcr_with_basis_ms_median": full_med * 1e3, "pcr_with_basis_ms_best": full_min * 1e3,
            "pcr": sol.pcr, "newton_iterations": sol.iterations,
            "relative_suboptimality_bound": sol.newton_decrement2 / 2 / sol.cost}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--number", type=int, default=2000, help="calls per repeat of the evaluation (PCR: /50)")
    ap.add_argument("--repeat", type=int, default=7, help="repeats; the median and best are reported")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    ap.add_argument("--cpu", action="store_true",
                    help="time with this process's CPU time instead of the wall clock: on a shared, "
                         "loaded machine that is close to what an idle one measures")
    ap.add_argument("--check", action="store_true",
                    help="exit 1 if a median is above its target (off by default: a loaded machine is slow)")
    args = ap.parse_args(argv)
    global TIMER
    TIMER = time.process_time if args.cpu else time.perf_counter
    h = allegro_v4_right()
    cases = [bench_case("allegro thumb+index+middle (12 joints)", h, fingertip_contacts(h), APPLE_EXTENDED_Q,
                        Sphere(APPLE_EXTENDED_CENTER_M, APPLE_RADIUS_M), args.number, args.repeat),
             bench_case("3-finger 9-joint DH hand", *three_finger_9_joint(), args.number, args.repeat)]
    ok = all(c["eval_us_median"] <= TARGET_EVAL_US and c["pcr_with_basis_ms_median"] <= TARGET_PCR_MS
             for c in cases)
    if args.json:
        json.dump({"targets": {"eval_us": TARGET_EVAL_US, "pcr_ms": TARGET_PCR_MS}, "cases": cases,
                   "within_targets": ok}, sys.stdout, indent=1)
        print()
    else:
        clock = "CPU time" if args.cpu else "wall clock"
        print(f"grasp model (targets: eval <= {TARGET_EVAL_US:g} us, PCR <= {TARGET_PCR_MS:g} ms; median / best, {clock})")
        for c in cases:
            print(f"  {c['case']}")
            print(f"    eval (contacts, G, J, Kc, K, eq.3 errors)  {c['eval_us_median']:7.1f} / {c['eval_us_best']:7.1f} us")
            print(f"    PCR solve (Newton, converged)             {c['pcr_solve_ms_median']:7.3f} / {c['pcr_solve_ms_best']:7.3f} ms"
                  f"  ({c['newton_iterations']} steps, V - V* <= {c['relative_suboptimality_bound']:.1e} V)")
            print(f"    PCR incl. internal-force basis E          {c['pcr_with_basis_ms_median']:7.3f} / {c['pcr_with_basis_ms_best']:7.3f} ms")
        print("  within targets" if ok else "  ABOVE TARGET (median) - machine loaded, or a regression")
    return 1 if (args.check and not ok) else 0


if __name__ == "__main__":
    sys.exit(main())
