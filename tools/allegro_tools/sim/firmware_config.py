"""The allegro-fw configuration for a run against the simulated hand (allegro-demo in the rig,
allegro-ablation natively): the firmware's default model, with the experiment's gravity."""
from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
FW_MODEL = REPO / "firmware" / "config" / "allegro_v4_right.model.toml"   # the firmware's default model


def firmware_config_text(model_path: Path, gravity_palm_m_per_s2) -> str:
    """allegro-fw configuration for the simulated hand in the emulated rig: the defaults
    (firmware/config/allegro_v4_right.toml) except for the hand's orientation, given as gravity in
    the palm frame (palm_rpy 0), so tau_g matches the simulated hand and the planner exactly, and
    for three wall-clock bounds that only make sense in real time: the simulated hand runs in
    lockstep, far slower than real time in the emulated guest (a cycle takes tens of ms of wall
    time), so the cycle deadline, the start-up replies and the setpoint watchdog get room."""
    g = ", ".join(repr(float(x)) for x in gravity_palm_m_per_s2)
    return f"""# allegro-fw configuration written by allegro_tools.sim.firmware_config for allegro-sim
format = "allegro-fw-config/1"
[hand]
model_file = "{Path(model_path).resolve()}"
palm_rpy_rad = [0.0, 0.0, 0.0]
gravity_world_m_per_s2 = [{g}]   # the experiment's gravity; palm frame = world frame
[bus]
cycle_deadline_us = 1000000       # lockstep in the emulated guest: a cycle takes up to the sim's 0.7 s wait
startup_reply_timeout_ms = 5000
[watchdog]
setpoint_timeout_ms = 2000        # cdscms execute re-sends every 20 ms; the guest can stall for longer
"""
