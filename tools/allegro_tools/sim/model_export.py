"""The hand model file ("allegro-hand-model/1", firmware/README.md "Hand model file") of the simulated hand.

Read from the compiled MuJoCo model the simulator runs (so the firmware's gravity compensation uses
exactly the simulated bodies): per joint the body's position and orientation in its parent at
q = 0, the joint axis and range, and the mass and centre of mass of every body the joint moves on
its own (the link; for the distal joint also the fixed tip body), centre of mass in the joint frame.
"""

from __future__ import annotations

import mujoco
import numpy as np

from .physics import FINGER_PREFIXES, HandPhysics

FORMAT = "allegro-hand-model/1"
FINGER_NAMES = ("index", "middle", "ring", "thumb")
LINKS = ("base", "proximal", "medial", "distal")


def _num(x: float) -> str:
    x = float(x)
    if x == 0.0:
        return "0"
    return f"{x:.9g}"


def _vec(v) -> str:
    return "[" + ", ".join(_num(x) for x in v) + "]"


def hand_model(phys: HandPhysics) -> list[dict]:
    """The four fingers (bus order) as dicts of joints, as the file describes them."""
    m = phys.model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)   # qpos0 = 0 for every hand joint
    fingers = []
    for fi, f in enumerate(FINGER_PREFIXES):
        joints = []
        for ji, link in enumerate(LINKS):
            body = m.body(f"{f}_{link}").id
            jid = m.joint(f"{f}j{ji}").id
            if np.any(m.jnt_pos[jid] != 0):
                raise ValueError(f"joint {f}j{ji} is not at its body origin; the file format needs it there")
            moved = [body] + ([m.body(f"{f}_tip").id] if link == "distal" else [])
            rot = d.xmat[body].reshape(3, 3)
            bodies = [{"name": m.body(b).name, "mass_kg": float(m.body_mass[b]),
                       "com_m": rot.T @ (d.xipos[b] - d.xpos[body])} for b in moved]
            joints.append({
                "name": f"joint_{4 * fi + ji}.0", "mujoco": f"{f}j{ji}",
                "xyz_m": m.body_pos[body].copy(), "quat_wxyz": m.body_quat[body].copy(),
                "axis": m.jnt_axis[jid].copy(), "lower_rad": float(m.jnt_range[jid, 0]),
                "upper_rad": float(m.jnt_range[jid, 1]), "bodies": bodies})
        fingers.append({"name": FINGER_NAMES[fi], "joints": joints})
    return fingers


def model_toml(phys: HandPhysics, source: str | None = None) -> str:
    """The TOML text of the simulated hand's model file."""
    total = sum(b["mass_kg"] for f in hand_model(phys) for j in f["joints"] for b in j["bodies"])
    src = source or (f"allegro-sim: packaged mujoco_menagerie wonik_allegro/right_hand.xml compiled with MuJoCo "
                     f"{mujoco.__version__}; masses from mesh volume x density (fingers {total:.4f} kg)")
    lines = [
        "# Allegro Hand V4, right hand, as simulated by allegro-sim (written by `allegro-sim --export-model`).",
        "# Format \"allegro-hand-model/1\" (firmware/README.md \"Hand model file\"). Bodies and masses are the",
        "# simulator's own, so gravity compensation configured from this file cancels the simulated gravity.",
        f'format = "{FORMAT}"',
        f'source = "{src}"',
    ]
    for finger in hand_model(phys):
        lines += ["", "[[fingers]]", f'name = "{finger["name"]}"']
        for j in finger["joints"]:
            lines += ["[[fingers.joints]]",
                      f'name = "{j["name"]}"  # MuJoCo {j["mujoco"]}',
                      f'xyz_m = {_vec(j["xyz_m"])}',
                      f'quat_wxyz = {_vec(j["quat_wxyz"])}',
                      f'axis = {_vec(j["axis"])}',
                      f'lower_rad = {_num(j["lower_rad"])}',
                      f'upper_rad = {_num(j["upper_rad"])}',
                      "bodies = ["]
            lines += [f'  {{ name = "{b["name"]}", mass_kg = {_num(b["mass_kg"])}, com_m = {_vec(b["com_m"])} }},'
                      for b in j["bodies"]]
            lines += ["]", ""]
    return "\n".join(lines).rstrip() + "\n"
