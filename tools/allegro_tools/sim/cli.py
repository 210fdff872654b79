"""allegro-sim: a simulated Allegro Hand V4 on a SocketCAN bus (see README.md beside this file)."""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import textwrap

import can
import lcm
import mujoco
import numpy as np
from allegro_protocol.lcm_route import NotLocalError, require_local
from allegro_protocol.lcm_url import effective_url

from .. import can_bus
from .device import DeviceConfig
from .experiment_scene import experiment_scene
from .model_export import model_toml
from .perturbation import REALISTIC, Perturbation, describe
from .physics import GRAVITY_PRESETS, HandPhysics, JointDynamics, PhysicsConfig
from .runner import RunnerConfig, SimRunner
from .scene import CATALOGUE, object_from_args
from .simulator import SimConfig, SimHand

EXIT_OK, EXIT_RUNTIME, EXIT_USAGE = 0, 1, 2
G_M_PER_S2 = 9.81


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation palm -> world from fixed-axis roll, pitch, yaw [rad] (URDF convention: Rz Ry Rx)."""
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def gravity_palm(preset: str | None, rpy_deg: list[float] | None, vector: list[float] | None) -> tuple[float, float, float]:
    """Gravity in the palm frame [m/s^2] from exactly one of the three ways to give it."""
    given = [x is not None for x in (preset, rpy_deg, vector)]
    if sum(given) > 1:
        raise ValueError("give the palm orientation once: --palm, --palm-rpy-deg or --gravity-palm")
    if vector is not None:
        return tuple(float(x) for x in vector)  # type: ignore[return-value]
    if rpy_deg is not None:
        r = _rpy_matrix(*(math.radians(a) for a in rpy_deg))
        return tuple(float(x) for x in r.T @ np.array([0.0, 0.0, -G_M_PER_S2]))  # type: ignore[return-value]
    return GRAVITY_PRESETS[preset or "palm-up"]


IMU_UNIT = 16384   # raw value of 1.0 in the IMU quaternion (the real scale is not documented)


def imu_quat_raw(rpy_deg: list[float] | None, g_palm: tuple[float, float, float]) -> tuple[int, int, int, int]:
    """Palm orientation in the world (w, x, y, z) as the IMU frame reports it: from the roll/pitch/yaw
    if given, else the smallest rotation taking the palm's "up" (-gravity) to the world's +z."""

    q = np.array([1.0, 0.0, 0.0, 0.0])
    if rpy_deg is not None:
        mujoco.mju_mat2Quat(q, _rpy_matrix(*(math.radians(a) for a in rpy_deg)).reshape(-1))
    elif np.linalg.norm(g_palm) > 0:
        up = -np.asarray(g_palm, float) / np.linalg.norm(g_palm)
        z = np.array([0.0, 0.0, 1.0])
        c = float(np.dot(up, z))
        q = np.array([0.0, 1.0, 0.0, 0.0]) if c < -1 + 1e-12 else np.r_[1.0 + c, np.cross(up, z)]
        q /= np.linalg.norm(q)
    return tuple(int(round(x * IMU_UNIT)) for x in q)  # type: ignore[return-value]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="allegro-sim",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=textwrap.fill("A simulated Allegro Hand V4 on a SocketCAN bus: answers the V4 protocol like the real "
                    "hand (information/serial requests, servo on/off, periodic position reports, torque "
                    "frames) and moves a MuJoCo model of the hand, optionally holding an object, under the "
                    "torques it receives. Ground truth the real hand cannot give (object pose, contacts, "
                    "true torques, dropped flag) goes out on LCM; faults can be injected at run time.", 100),
        epilog="LCM channels: ALLEGRO_SIM_TRUTH (lcmt_sim_ground_truth), ALLEGRO_SIM_STATUS (lcmt_sim_status, "
               "10 Hz), ALLEGRO_SIM_CONTROL (lcmt_sim_control, in: faults and test actions).\n"
               "Exit status: 0 done (signal or --duration-s), 1 runtime error (bus/LCM), 2 bad options.\n"
               "Objects: " + "; ".join(f"{o.name} ({o.shape} {', '.join(f'{s * 1000:g}' for s in o.size_m)} mm "
                                       f"{'radius' if o.shape == 'sphere' else 'half-extents'}, {o.mass_kg * 1000:g} g, "
                                       f"mu {o.friction:g})" for o in CATALOGUE.values()))
    bus = p.add_argument_group("bus and device")
    bus.add_argument("--channel", default="vcan0",
                     help="the CAN bus: a SocketCAN interface (default vcan0) or slcan:<url> (the split rig's "
                          "hand line, $ALLEGRO_RIG_CAN_HOST)")
    bus.add_argument("--device-id", type=int, default=0, help="the hand's device ID 0..3 (low 2 ID bits; default 0)")
    bus.add_argument("--serial", default="SIM4R001", help="serial number answered to a serial request (8 ASCII chars)")
    bus.add_argument("--pwm-per-nm", type=float, default=1200.0,
                     help="PWM duty counts per Nm: applied torque = duty / this. Must equal the firmware's "
                          "constant or every torque is scaled wrongly (default 1200, the vendor drivers' value)")
    bus.add_argument("--torque-timeout-ms", type=int, default=None,
                     help="zero a finger's torque this long after its last torque frame. Default: keep the last "
                          "torque forever - the real hand's behaviour is undocumented, so the simulator assumes "
                          "the unsafe case and the firmware must not rely on the hand to stop")
    tm = p.add_argument_group("timing")
    tm.add_argument("--lockstep", action="store_true",
                    help="advance the hand's clock one position period per cycle of torque frames instead of "
                         "following the wall clock: identical results on a slow emulated machine (the vcan rig)")
    tm.add_argument("--lockstep-wait-ms", type=float, default=1000.0,
                    help="lockstep: wall time to wait for the 4 torque frames before advancing anyway (default 1000). "
                         "Longer than the host ever needs: torque frames that come after it are taken as the next "
                         "cycle's, which delays the loop by a cycle (counted as lockstep_waits_expired)")
    tm.add_argument("--duration-s", type=float, default=None, help="stop after this much simulated time (default: run until SIGINT/SIGTERM)")
    tm.add_argument("--steps-per-ms", type=int, default=1, help="MuJoCo steps per millisecond (default 1: 1 ms time step)")
    tm.add_argument("--seed", type=int, default=0, help="seed of encoder noise and fault decisions (same seed + same frames = same run)")
    ph = p.add_argument_group("physics")
    ph.add_argument("--palm", choices=sorted(GRAVITY_PRESETS), default=None,
                    help="palm orientation preset (default palm-up: palm faces the sky, a released object rests on it)")
    ph.add_argument("--palm-rpy-deg", type=float, nargs=3, metavar=("ROLL", "PITCH", "YAW"),
                    help="palm orientation in the world as fixed-axis roll/pitch/yaw [deg]; world gravity is -z")
    ph.add_argument("--gravity-palm", type=float, nargs=3, metavar=("GX", "GY", "GZ"),
                    help="gravity vector in the palm frame [m/s^2] (+x palmar, +y toward the index, +z along the fingers)")
    jd = JointDynamics()
    ph.add_argument("--damping", type=float, default=jd.damping_nm_s_per_rad,
                    help=f"joint viscous damping [Nm s/rad] (default {jd.damping_nm_s_per_rad}: motor back-EMF + gear loss)")
    ph.add_argument("--frictionloss", type=float, default=jd.frictionloss_nm,
                    help=f"joint Coulomb friction [Nm] (default {jd.frictionloss_nm}: gearbox friction)")
    ph.add_argument("--armature", type=float, default=jd.armature_kg_m2,
                    help=f"reflected rotor inertia [kg m^2] (default {jd.armature_kg_m2}: 1:369 gear)")
    ph.add_argument("--encoder-noise-counts", type=float, default=0.0,
                    help="standard deviation of encoder noise [counts of 8.876e-5 rad] (default 0: quantisation only)")
    ob = p.add_argument_group("object")
    ob.add_argument("--experiment", metavar="NAME|FILE",
                    help="the scene of a planner experiment (a built-in name or a file, e.g. one `cdscms experiment "
                         "new` wrote): its object (sphere or cuboid, size, mass; friction the catalogue object's it "
                         "names, else 0.8), its initial posture to solve the grasp near, and its gravity. Not with "
                         "--object, --object-shape/-size/-mass, --grasp-posture-rad or the palm orientation options")
    ob.add_argument("--object", default="none", choices=["none", "custom", *CATALOGUE],
                    help="object placed in a three-fingertip grasp at start (default none)")
    ob.add_argument("--object-shape", choices=["sphere", "box"], help="custom object shape (or override)")
    ob.add_argument("--object-size", type=float, nargs="+", metavar="M",
                    help="sphere: radius [m]; box: three half-extents [m] (x = half the grip width)")
    ob.add_argument("--object-mass", type=float, metavar="KG", help="object mass [kg]")
    ob.add_argument("--object-friction", type=float, help="object sliding friction coefficient")
    ob.add_argument("--object-hold-ms", type=int, default=500,
                    help="keep the object pinned in the grasp this long after the first Servo ON, so the host "
                         "can close the grasp (default 500; -1 = until released over ALLEGRO_SIM_CONTROL)")
    ob.add_argument("--grasp-posture-rad", type=float, nargs=16, metavar="Q",
                    help="16 joint angles [rad], bus order: the initial grasp is solved near this posture (an "
                         "experiment's extended, folded or middle grasp: allegro-demo passes the experiment's "
                         "[initial] q_rad) instead of the default one; cached in grasps.json for the built-in ones")
    ob.add_argument("--perturb-seed", type=int, default=None, metavar="N",
                    help="a hand that varies like a real one, drawn from seed N (allegro-ablation --perturb's): the "
                         "object's size, mass and friction scaled by 1 + sd * normal (sd 2 %%, 10 %%, 15 %%), "
                         "each encoder offset by sd 5 mrad, each joint of the initial posture (the one the grasp is "
                         "solved near) by sd 0.03 rad; printed at start. Default: the nominal hand")
    ob.add_argument("--drop-threshold-m", type=float, default=0.03,
                    help="the object counts as dropped once its centre has moved this far relative to the grasping fingertips (th, ff, mf), not the palm: the planner moves a held object on purpose (default 0.03)")
    out = p.add_argument_group("output")
    out.add_argument("--lcm-url", default=None, help="LCM provider URL (default: $LCM_DEFAULT_URL, else udpm ttl=0). Never udpm in the "
                                                     "host's own network namespace: use the rig or unshare -n")
    out.add_argument("--no-lcm", action="store_true", help="publish nothing on LCM and take no control messages")
    out.add_argument("--truth-period-ms", type=int, default=3, help="ground-truth period [ms of hand time] (default 3; 0 = off)")
    out.add_argument("--export-model", metavar="FILE",
                     help="write the simulated hand's kinematic + mass model (allegro-hand-model/1 TOML, for the "
                          "firmware's gravity compensation) to FILE ('-' = stdout) and exit")
    out.add_argument("--json", action="store_true", help="print the final counters as JSON on stdout at exit")
    return p


def _experiment_options(a: argparse.Namespace):
    """--experiment: the object, the grasp posture and gravity from the file (one source for each;
    the options that would give them again are refused)."""

    given = [name for name, v in (("--object", a.object != "none"), ("--object-shape", a.object_shape),
                                  ("--object-size", a.object_size), ("--object-mass", a.object_mass),
                                  ("--grasp-posture-rad", a.grasp_posture_rad), ("--palm", a.palm),
                                  ("--palm-rpy-deg", a.palm_rpy_deg), ("--gravity-palm", a.gravity_palm)) if v]
    if given:
        raise ValueError(f"--experiment gives the object, the posture and gravity: not with {', '.join(given)}")
    scene = experiment_scene(a.experiment)
    a.gravity_palm = list(scene.gravity_palm_m_per_s2)
    a.grasp_posture_rad = list(scene.posture_rad)
    obj = scene.object if a.object_friction is None else scene.object.with_(friction=a.object_friction)
    return obj, scene.object_pose


def _configs(a: argparse.Namespace):
    scene_object, scene_pose = _experiment_options(a) if a.experiment is not None else (None, None)
    g_palm = gravity_palm(a.palm, a.palm_rpy_deg, a.gravity_palm)
    physics = PhysicsConfig(steps_per_ms=a.steps_per_ms, gravity_palm_m_per_s2=g_palm,
                            joint=JointDynamics(armature_kg_m2=a.armature, damping_nm_s_per_rad=a.damping,
                                                frictionloss_nm=a.frictionloss))
    device = DeviceConfig(device_id=a.device_id, serial=a.serial, pwm_per_nm=a.pwm_per_nm,
                          torque_timeout_ms=a.torque_timeout_ms, imu_quat_raw=imu_quat_raw(a.palm_rpy_deg, g_palm))
    obj = scene_object or object_from_args(a.object, a.object_shape, tuple(a.object_size) if a.object_size else None,
                                           a.object_mass, a.object_friction)
    return SimConfig(device=device, physics=physics, object=obj, encoder_noise_counts=a.encoder_noise_counts,
                     seed=a.seed, object_hold_ms=a.object_hold_ms, drop_threshold_m=a.drop_threshold_m,
                     grasp_posture_rad=tuple(a.grasp_posture_rad) if a.grasp_posture_rad else None,
                     grasp_object_pose=scene_pose,
                     perturbation=REALISTIC if a.perturb_seed is not None else Perturbation(),
                     perturbation_seed=a.perturb_seed)


def main(argv: list[str] | None = None) -> int:
    a = _parser().parse_args(argv)
    try:
        cfg = _configs(a)

        rcfg = RunnerConfig(lockstep=a.lockstep, lockstep_wait_s=a.lockstep_wait_ms / 1000.0,
                            truth_period_ms=a.truth_period_ms, duration_s=a.duration_s)
    except ValueError as exc:
        print(f"allegro-sim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if a.export_model:

        text = model_toml(HandPhysics(cfg.physics))
        if a.export_model == "-":
            sys.stdout.write(text)
        else:
            try:
                with open(a.export_model, "w", encoding="utf-8") as fh:
                    fh.write(text)
            except OSError as exc:
                print(f"allegro-sim: cannot write {a.export_model}: {exc}", file=sys.stderr)
                return EXIT_RUNTIME
        return EXIT_OK

    try:
        sim = SimHand(cfg)
    except ValueError as exc:  # e.g. no initial grasp for this object
        print(f"allegro-sim: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if a.perturb_seed is not None:
        print(f"allegro-sim: perturbed hand (seed {a.perturb_seed}): "
              f"{describe(cfg.object, sim.object, sim.encoder_offset_rad, sim.posture_shift_rad)}", file=sys.stderr)

    try:
        bus = can_bus.open_bus(a.channel, receive_own_messages=False)   # a SocketCAN option only
    except (OSError, can.CanError, ValueError) as exc:
        print(f"allegro-sim: cannot open CAN bus {a.channel}: {exc}", file=sys.stderr)
        return EXIT_RUNTIME
    lc = None
    if not a.no_lcm:

        try:
            url = effective_url(a.lcm_url)
            require_local(url, "allegro-sim")
            lc = lcm.LCM(url)
        except (RuntimeError, NotLocalError) as exc:
            print(f"allegro-sim: cannot open LCM ({effective_url(a.lcm_url)}): {exc}", file=sys.stderr)
            bus.shutdown()
            return EXIT_RUNTIME

    runner = SimRunner(sim, bus, lc, rcfg)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: runner.stop())
    obj = f", object {cfg.object.name}" if cfg.object else ""
    print(f"allegro-sim: device {a.device_id} on {a.channel}, {'lockstep' if a.lockstep else 'real time'}{obj}; ready",
          file=sys.stderr, flush=True)
    try:
        runner.run()
    finally:
        bus.shutdown()
    summary = runner.summary()
    if a.json:
        print(json.dumps(summary, indent=2, sort_keys=True))
    else:
        print("allegro-sim: stopped at t = {sim_time_s:.3f} s; rx {frames_rx}, tx {frames_tx}, torque frames "
              "{torque_frames}, ignored {ignored}".format(**summary), file=sys.stderr)
    if a.lockstep:
        w = summary["wall_s"]
        print(f"allegro-sim: wall time {w['total']:.1f} s for {summary['position_cycles']} position cycles: physics "
              f"{w['physics']:.1f} s, waiting for the host's torques {w['waiting_for_host']:.1f} s, "
              f"the rest {w['total'] - w['physics'] - w['waiting_for_host']:.1f} s", file=sys.stderr)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
