"""`allegro-log report`: a self-contained folder (index.html + PNGs + summary.json) about one run.

What is in it, when the run has the data for it:
- the paper-style table: theta1, theta2, beta, alpha, PCR initial and final, per experiment
  (from the planner's lcmt_cdscms_step_report);
- stiffness ellipsoids initial / target / final (paper Fig. 3c) and theta1/theta2/beta/alpha/PCR
  per iteration; the paper's figure (Figs. 3-8: the stabilised hand and the object initial and
  final, the Kt ellipsoids with their axes in 3D) drawn by the planner's own cdscms.figures from
  the recorded steps and the experiment file the run names;
- joint positions against their references, commanded torques, the control-loop period
  histogram (firmware's CLOCK_MONOTONIC cycle stamps), faults and counters from the status;
- from the simulator's ground truth: object drift and contact forces.
Everything is loaded column-wise (load.py), so an hour of hand data takes seconds.
"""
from __future__ import annotations

import html
import json
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from cdscms import transforms as tf
from cdscms._validate import GraspInputError
from cdscms.experiment import load_experiment
from cdscms.figures import figure as paper_figure

from ..sim.contact_links import other_link_contacts
from .load import ChannelData, load_run
from .sequence_gaps import gaps_of

STATE_FIELDS = ["sequence", "cycle_mono_utime", "fw_state", "q_rad", "q_ref_rad", "tau_cmd_nm"]
STATUS_FIELDS = ["state", "fault_flags", "fault_reason", "missed_cycles", "rx_dropped", "tx_errors",
                 "tx_backpressure", "frames_malformed", "error_frames", "setpoints_accepted",
                 "setpoints_rejected", "setpoint_timeouts", "state_publishes_skipped", "cycle_compute_max_us",
                 "cycle_compute_p99_us"]
TRUTH_FIELDS = ["sequence", "object_distance_m", "object_slip_m", "dropped", "num_contacts", "contact_finger", "contact_force_n",
                "contact_link", "object_held", "has_object", "object_name"]
PAPER_COLUMNS = [("theta1_deg", "theta1 [deg]"), ("theta2_deg", "theta2 [deg]"), ("beta", "beta"),
                 ("alpha_nm_per_rad", "alpha [Nm/rad]"), ("pcr", "PCR")]
FINGERS = ("index", "middle", "ring", "thumb")
MAX_PLOT_POINTS = 2000   # per line: about the width of the plot in pixels; keeps an hour's plots fast
STATUS_FAULT_STATE = 5


def by_type(run, short_name: str) -> ChannelData | None:
    """The first channel of a given lcm type (channel names are configurable, types are not).
    A channel whose type changed since the recording (load.py keeps its messages as raw bytes) is
    not analysed; run.problems says so."""
    for c in run.channels.values():
        if c.type_name.endswith("." + short_name) and len(c):
            if set(c.fields) == {"raw"}:
                note = (f"channel {c.topic}: its type {short_name} has changed since the recording (another "
                        f"LCM fingerprint); its {len(c)} messages are kept as bytes, not analysed")
                if note not in run.problems:
                    run.problems.append(note)
                continue
            return c
    return None


def _decimate(n: int) -> slice:
    return slice(None, None, max(1, n // MAX_PLOT_POINTS))


def paper_table(steps: ChannelData | None) -> list[dict]:
    """One row per experiment: the five quantities at the first and the last iteration."""
    if steps is None:
        return []
    rows = []
    exps = steps["experiment"]
    for exp in dict.fromkeys(exps):
        idx = np.nonzero(exps == exp)[0]
        it = steps["iteration"][idx]
        first, last = idx[np.argmin(it)], idx[-1]
        row = {"experiment": exp, "iterations": int(it.max()),
               "stop_reason": steps["stop_reason"][last] if "stop_reason" in steps.fields else ""}
        for f, _label in PAPER_COLUMNS:
            row[f + "_initial"] = float(steps[f][first])
            row[f + "_final"] = float(steps[f][last])
        rows.append(row)
    return rows


def ellipsoid_points(k, n=24):
    """Surface points of the ellipsoid {K u : |u| = 1} (semi-axes = eigenvalues) of a 3x3 K."""
    w, v = np.linalg.eigh(0.5 * (np.asarray(k, float) + np.asarray(k, float).T))
    u, t = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n // 2))
    sphere = np.stack([np.cos(u) * np.sin(t), np.sin(u) * np.sin(t), np.cos(t)])
    pts = np.einsum("ij,j,jkl->ikl", v, np.clip(w, 0, None), sphere)
    return pts[0], pts[1], pts[2]


def timing(state: ChannelData | None) -> dict:
    if state is None or len(state) < 2:
        return {}
    period_us = np.diff(state["cycle_mono_utime"]).astype(float)
    period_us = period_us[period_us > 0]
    arrival_us = np.diff(state.log_time_ns) / 1e3
    if len(period_us) == 0:
        return {}
    return {"cycles": int(len(state)), "period_mean_us": float(period_us.mean()),
            "period_std_us": float(period_us.std()), "period_p99_us": float(np.percentile(period_us, 99)),
            "period_max_us": float(period_us.max()), "period_min_us": float(period_us.min()),
            "late_cycles_over_1.5x": int((period_us > 1.5 * np.median(period_us)).sum()),
            "recorder_arrival_p99_us": float(np.percentile(arrival_us, 99)),
            "_period_us": period_us, "_arrival_us": arrival_us}


def state_loss(state: ChannelData | None, status: ChannelData | None) -> dict:
    """Missing ALLEGRO_STATE sequence numbers, and how many of them the firmware itself never
    published (its status counter state_publishes_skipped, over the recording's status window):
    the rest were lost between the firmware and the recorder."""
    if state is None or len(state) < 2:
        return {}

    gaps, lost, _restarts = gaps_of(np.asarray(state["sequence"], np.int64))
    out = {"state_sequence_gaps": gaps, "state_sequence_missing": lost}
    if status is not None and len(status) and "state_publishes_skipped" in status.fields:
        sk = np.asarray(status["state_publishes_skipped"], np.int64)
        skipped = int(sk[-1] - sk[0])
        out.update({"skipped_by_firmware": skipped, "lost_after_firmware": max(0, lost - skipped)})
    return out


def faults(status: ChannelData | None) -> dict:
    if status is None:
        return {}
    last = {f: (status[f][-1].item() if hasattr(status[f][-1], "item") else status[f][-1])
            for f in STATUS_FIELDS if f in status.fields and f != "fault_reason"}
    flags = status["fault_flags"]
    t = (status.log_time_ns - status.log_time_ns[0]) / 1e9
    events = []
    change = np.nonzero(np.diff(np.concatenate([[0], flags])) != 0)[0]
    for i in change[:50]:
        events.append({"t_s": float(t[i]), "fault_flags": int(flags[i]), "reason": status["fault_reason"][i]})
    return {"last_counters": last, "fault_events": events,
            "time_in_fault_s": float(np.sum(np.diff(t)[status["state"][:-1] == STATUS_FAULT_STATE]))
            if len(t) > 1 else 0.0}


def contact_force_per_finger(truth: ChannelData):
    """(n, 4) total contact force magnitude per finger [N] (palm and floor contacts left out)."""
    n = len(truth)
    out = np.zeros((n, 4))
    fingers, forces = truth["contact_finger"], truth["contact_force_n"]
    for i in range(n):
        f = np.asarray(fingers[i], int).reshape(-1)
        if f.size == 0:
            continue
        mag = np.linalg.norm(np.asarray(forces[i], float).reshape(-1, 3), axis=1)
        for k in range(4):
            out[i, k] = mag[f == k].sum()
    return out


def other_links_touched(truth: ChannelData) -> dict[str, int]:
    """Ground-truth samples (after the start-up pin) in which a hand link other than a fingertip
    touched the object, per link; {} for a recording made before contact_link existed."""
    if "contact_link" not in truth.fields:
        return {}
    out: dict[str, int] = {}
    held = truth["object_held"] if "object_held" in truth.fields else np.zeros(len(truth), bool)
    for i in range(len(truth)):
        if held[i]:
            continue
        for name in set(other_link_contacts(np.asarray(truth["contact_finger"][i]).reshape(-1),
                                            np.asarray(truth["contact_link"][i]).reshape(-1))):
            out[name] = out.get(name, 0) + 1
    return out


PAPER_FIGURE_FIELDS = ["q_r_rad", "object_position_m", "object_quat_wxyz", "alpha_commanded_nm_per_rad"]


def paper_run(steps: ChannelData):
    """The recorded steps as the planner's figure reads a run (cdscms.figures): the accepted ones,
    iteration 0 first; None without them. Kt is the recorded one; the virtual object's pose too."""
    ok = [i for i in range(len(steps)) if bool(steps["accepted"][i])]
    if not ok or int(steps["iteration"][ok[0]]) != 0:
        return None

    def step(i):
        pose = tf.make_transform(tf.quat_to_matrix(steps["object_quat_wxyz"][i]), steps["object_position_m"][i])
        return SimpleNamespace(iteration=int(steps["iteration"][i]), theta1_deg=float(steps["theta1_deg"][i]),
                               theta2_deg=float(steps["theta2_deg"][i]), beta=float(steps["beta"][i]),
                               alpha=float(steps["alpha_nm_per_rad"][i]),
                               alpha_cmd=float(steps["alpha_commanded_nm_per_rad"][i]),
                               q_r=np.asarray(steps["q_r_rad"][i], float), object_pose=pose,
                               Kt=np.asarray(steps["kt_n_per_m"][i], float))
    seq = [step(i) for i in ok]
    reasons = [r for r in steps["stop_reason"] if r]
    return SimpleNamespace(steps=seq, initial=seq[0], final=seq[-1], stop_reason=reasons[-1] if reasons else "")


def _paper_figure(out: Path, steps: ChannelData, save) -> str | None:
    """The paper's Figs. 3-8 of the recorded run (cdscms.figures, as `cdscms run --plot` draws them)
    into paper_figure.png; the reason when it cannot be drawn."""
    missing = [f for f in PAPER_FIGURE_FIELDS if f not in steps.fields]
    if missing:
        return f"paper figure: the step reports lack {missing} (a recording of an older version)"
    run = paper_run(steps)
    if run is None:
        return "paper figure: no accepted initial step (iteration 0) in the step reports"
    name = str(steps["experiment"][0])
    try:
        exp = load_experiment(name)
    except (GraspInputError, ValueError) as exc:
        return f"paper figure: experiment {name!r} not readable here: {exc}"
    save(paper_figure(exp, run), "paper_figure.png", "The paper's figure: hand, object and Kt ellipsoids, initial and final",
         margins=False)            # laid out by the planner's figure itself
    return None


def _plots(out: Path, run, state, steps, status, truth, tim) -> list[tuple[str, str]]:
    import matplotlib  # noqa: PLC0415 - with pyplot below: 2.2 s to import, only when drawing
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - pyplot takes 2.2 s to import (python -X importtime, this machine): only when drawing
    made = []

    def save(fig, name, title, margins=True):
        # fixed margins: tight_layout costs seconds on the 4x4 grids and changes nothing here
        if margins:
            fig.subplots_adjust(left=0.08, right=0.98, bottom=0.08, top=0.93, wspace=0.3, hspace=0.35)
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        made.append((name, title))

    t0 = min((c.log_time_ns[0] for c in run.channels.values() if len(c)), default=0)
    if steps is not None:
        fig = plt.figure(figsize=(6, 5))
        ax = fig.add_subplot(projection="3d")
        lim = 1.0
        for k, name, color in ((steps["kt_0_n_per_m"][0], "initial", "0.5"),
                               (steps["kt_d_n_per_m"][-1], "target", "tab:green"),
                               (steps["kt_n_per_m"][-1], "final", "tab:red")):
            if np.all(np.isfinite(k)):
                pts = ellipsoid_points(k)
                lim = max(lim, float(np.max(np.abs(pts))))
                ax.plot_wireframe(*pts, color=color, linewidth=0.6, label=name)
        for set_lim in (ax.set_xlim, ax.set_ylim, ax.set_zlim):  # equal axes: shapes are not distorted
            set_lim(-lim, lim)
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlabel("x [N/m]")
        ax.set_ylabel("y [N/m]")
        ax.set_zlabel("z [N/m]")
        ax.legend()
        ax.set_title("translational grasp stiffness Kt (palm frame)")
        save(fig, "ellipsoids.png", "Stiffness ellipsoids: initial, target, final")
        problem = _paper_figure(out, steps, save)
        if problem:
            run.problems.append(problem)

        fig, axs = plt.subplots(len(PAPER_COLUMNS), 1, figsize=(7, 9), sharex=True)
        for ax, (f, label) in zip(axs, PAPER_COLUMNS):
            for exp in dict.fromkeys(steps["experiment"]):
                sel = steps["experiment"] == exp
                ax.plot(steps["iteration"][sel], steps[f][sel], ".-", label=exp)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axs[0].legend(fontsize=7)
        axs[-1].set_xlabel("iteration")
        save(fig, "iterations.png", "theta1, theta2, beta, alpha, PCR per iteration")

    if state is not None and len(state):
        s = _decimate(len(state))
        t = (state.log_time_ns[s] - t0) / 1e9
        for field, name, title, ylabel in (("q_rad", "joints.png", "Joint positions (solid) and references (dashed)", "q [rad]"),
                                           ("tau_cmd_nm", "torques.png", "Commanded joint torques", "tau [Nm]")):
            fig, axs = plt.subplots(4, 4, figsize=(13, 9), sharex=True)
            nj = min(16, state[field].shape[1])
            for j in range(nj):
                ax = axs[j // 4, j % 4]
                ax.plot(t, state[field][s, j], lw=0.8)
                if field == "q_rad":
                    ax.plot(t, state["q_ref_rad"][s, j], "--", lw=0.8)
                ax.set_title(f"{FINGERS[j // 4]} {j % 4}", fontsize=8)
                ax.tick_params(labelsize=7)
            for ax in axs[-1]:
                ax.set_xlabel("t [s]", fontsize=8)
            axs[0, 0].set_ylabel(ylabel)
            save(fig, name, title)
    if tim:
        fig, axs = plt.subplots(1, 2, figsize=(11, 4))
        axs[0].hist(tim["_period_us"], bins=200, log=True)
        axs[0].set_xlabel("control period [us] (firmware CLOCK_MONOTONIC)")
        axs[0].set_ylabel("cycles")
        axs[1].hist(tim["_arrival_us"], bins=200, log=True, color="tab:orange")
        axs[1].set_xlabel("state arrival interval at the recorder [us]")
        save(fig, "timing.png", "Loop timing")
    if status is not None and len(status) > 1:
        fig, axs = plt.subplots(2, 1, figsize=(9, 4), sharex=True)
        t = (status.log_time_ns - t0) / 1e9
        axs[0].step(t, status["state"], where="post")
        axs[0].set_ylabel("fw state")
        axs[1].step(t, status["fault_flags"], where="post", color="tab:red")
        axs[1].set_ylabel("fault flags")
        axs[1].set_xlabel("t [s]")
        save(fig, "faults.png", "Firmware state and fault flags")
    if truth is not None and len(truth):
        s = _decimate(len(truth))
        sub = ChannelData(truth.topic, truth.type_name, truth.message_encoding, truth.log_time_ns[s],
                          truth.publish_time_ns[s], {k: v[s] for k, v in truth.fields.items()})
        t = (sub.log_time_ns - t0) / 1e9
        fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        axs[0].plot(t, sub["object_distance_m"] * 1e3, label="carried (palm frame)")
        if "object_slip_m" in sub.fields:
            axs[0].plot(t, sub["object_slip_m"] * 1e3, label="slip (relative to the fingertips)")
        axs[0].set_ylabel("object motion [mm]")
        axs[0].legend(fontsize=7)
        forces = contact_force_per_finger(sub)
        for k in range(4):
            axs[1].plot(t, forces[:, k], lw=0.8, label=FINGERS[k])
        axs[1].set_ylabel("contact force [N]")
        axs[1].set_xlabel("t [s]")
        axs[1].legend(fontsize=7)
        save(fig, "ground_truth.png", "Simulator ground truth: object motion and contact forces")
    return made


def _table(rows: list[dict]) -> str:
    if not rows:
        return "<p>none</p>"
    keys = list(rows[0])
    head = "".join(f"<th>{html.escape(k)}</th>" for k in keys)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(r.get(k)))}</td>" for k in keys) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def write_report(path, out_dir) -> dict:
    """Write the report folder; return the summary (also written as summary.json)."""
    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    wanted = set(STATE_FIELDS + STATUS_FIELDS + TRUTH_FIELDS + ["experiment", "iteration", "stop_reason",
                 "kt_n_per_m", "kt_d_n_per_m", "kt_0_n_per_m", "accepted"] + [f for f, _ in PAPER_COLUMNS]
                 + PAPER_FIGURE_FIELDS)
    run = load_run(path, fields=wanted, types={"lcmt_allegro_state", "lcmt_cdscms_step_report",
                                               "lcmt_allegro_status", "lcmt_sim_ground_truth"})
    state = by_type(run, "lcmt_allegro_state")
    steps = by_type(run, "lcmt_cdscms_step_report")
    status = by_type(run, "lcmt_allegro_status")
    truth = by_type(run, "lcmt_sim_ground_truth")
    tim = timing(state)
    tracking = {}
    if state is not None and len(state):
        err = state["q_ref_rad"] - state["q_rad"]
        tracking = {"rms_error_rad": float(np.sqrt(np.mean(err ** 2))),
                    "max_abs_error_rad": float(np.max(np.abs(err))),
                    "rms_error_per_joint_rad": np.sqrt(np.mean(err ** 2, axis=0)).round(6).tolist()}
    drift = {}
    if truth is not None and len(truth):
        drift = {"object_drift_max_m": float(np.max(truth["object_distance_m"])),
                 "object_drift_final_m": float(truth["object_distance_m"][-1]),
                 "dropped": bool(np.any(truth["dropped"]))}
        if "object_slip_m" in truth.fields:
            drift["object_slip_max_m"] = float(np.max(truth["object_slip_m"]))
        if "contact_link" in truth.fields:
            touched = other_links_touched(truth)
            drift["other_links_touched"] = (", ".join(f"{k} ({n} samples)" for k, n in sorted(touched.items()))
                                            or "none: only the fingertips")
    plots = _plots(out, run, state, steps, status, truth, tim)
    span = [c.log_time_ns for c in run.channels.values() if len(c)]
    summary = {
        "file": str(path), "complete": run.complete, "problems": run.problems,
        "experiment": run.metadata.get("run", {}).get("experiment", ""),
        "duration_s": float((max(s[-1] for s in span) - min(s[0] for s in span)) / 1e9) if span else 0.0,
        "channels": {k: len(c) for k, c in run.channels.items()},
        "paper_table": paper_table(steps), "tracking": tracking,
        "timing": {k: v for k, v in tim.items() if not k.startswith("_")} | state_loss(state, status),
        "faults": faults(status), "ground_truth": drift,
        "plots": [p for p, _ in plots],
    }
    summary["report_seconds"] = round(time.perf_counter() - t_start, 3)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    meta = run.metadata.get("run", {})
    parts = [f"<h1>{html.escape(summary['experiment'] or Path(path).name)}</h1>",
             f"<p>{html.escape(str(path))} &mdash; {summary['duration_s']:.1f} s, started "
             f"{html.escape(meta.get('started_utc', '?'))}, git {html.escape(meta.get('git_revision', '?')[:12])}"
             f"{'' if run.complete else ' &mdash; <b>file not finished/damaged: read what was readable</b>'}</p>"]
    if run.problems:
        parts.append("<h2>Problems</h2><ul>" + "".join(f"<li>{html.escape(p)}</li>" for p in run.problems) + "</ul>")
    parts += ["<h2>CDS/CMS result (paper table)</h2>", _table(summary["paper_table"]),
              "<h2>Tracking</h2>", _table([{k: v for k, v in tracking.items() if k != "rms_error_per_joint_rad"}]
                                          if tracking else []),
              "<h2>Timing</h2>", _table([summary["timing"]] if summary["timing"] else []),
              "<h2>Faults and counters</h2>", _table([summary["faults"]["last_counters"]] if status is not None else []),
              _table(summary["faults"].get("fault_events", [])) if status is not None else "",
              "<h2>Ground truth</h2>", _table([drift] if drift else []),
              "<h2>Channels</h2>", _table([{"channel": k, "messages": v} for k, v in summary["channels"].items()])]
    for name, title in plots:
        parts.append(f"<h2>{html.escape(title)}</h2><img src='{name}' style='max-width:100%'>")
    style = ("body{font-family:sans-serif;max-width:1300px;margin:auto}table{border-collapse:collapse}"
             "td,th{border:1px solid #ccc;padding:2px 6px;font-size:13px}")
    (out / "index.html").write_text(f"<!doctype html><html><head><meta charset='utf-8'><title>"
                                    f"{html.escape(summary['experiment'])} report</title><style>{style}</style>"
                                    f"</head><body>{''.join(parts)}</body></html>")
    return summary
