"""The project's LCM channels: the one place their default names are written. Every program
takes these as defaults (allegro-fw's configuration can rename its channels; the firmware's
defaults come from this table through the generated firmware/src/config/channels.h, which
protocol/tools/make_channels_header.py writes and a test keeps current)."""
from __future__ import annotations

# name -> (channel, LCM type, what): the firmware's channels first
CHANNELS = {
    "SETPOINT": ("ALLEGRO_SETPOINT", "lcmt_allegro_setpoint", "planner -> allegro-fw: impedance setpoint (local mode)"),
    "CONTROL": ("ALLEGRO_CONTROL", "lcmt_allegro_control", "operator -> allegro-fw: arm, hold, disarm, clear-fault (local mode)"),
    "STATE": ("ALLEGRO_STATE", "lcmt_allegro_state", "allegro-fw -> all: joint state, every control cycle"),
    "STATUS": ("ALLEGRO_STATUS", "lcmt_allegro_status", "allegro-fw -> all: health and counters, 10 Hz"),
    "SETPOINT_SIGNED": ("ALLEGRO_SETPOINT_SIGNED", "lcmt_signed_setpoint",
                        "planner -> allegro-fw: signed setpoint (network mode)"),
    "CONTROL_SIGNED": ("ALLEGRO_CONTROL_SIGNED", "lcmt_signed_setpoint",
                       "operator -> allegro-fw: signed command (network mode)"),
    "STATE_SIGNED": ("ALLEGRO_STATE_SIGNED", "lcmt_signed_setpoint",
                     "allegro-fw -> all: signed copy of every state (network mode, auth.feedback_key_id)"),
    "STATUS_SIGNED": ("ALLEGRO_STATUS_SIGNED", "lcmt_signed_setpoint",
                      "allegro-fw -> all: signed copy of every status (network mode, auth.feedback_key_id)"),
    "STEP": ("CDSCMS_STEP", "lcmt_cdscms_step_report", "cdscms execute -> all: one report per CDS/CMS iteration"),
    "SIM_TRUTH": ("ALLEGRO_SIM_TRUTH", "lcmt_sim_ground_truth", "allegro-sim -> all: what the real hand cannot measure"),
    "SIM_STATUS": ("ALLEGRO_SIM_STATUS", "lcmt_sim_status", "allegro-sim -> all: the simulated device's counters"),
    "SIM_CONTROL": ("ALLEGRO_SIM_CONTROL", "lcmt_sim_control", "tests, demo -> allegro-sim: faults, object hold/release"),
    "RECORDER_STATUS": ("ALLEGRO_RECORDER_STATUS", "lcmt_recorder_status", "allegro-log record -> all: 1 Hz"),
}

SETPOINT = CHANNELS["SETPOINT"][0]
CONTROL = CHANNELS["CONTROL"][0]
STATE = CHANNELS["STATE"][0]
STATUS = CHANNELS["STATUS"][0]
SETPOINT_SIGNED = CHANNELS["SETPOINT_SIGNED"][0]
CONTROL_SIGNED = CHANNELS["CONTROL_SIGNED"][0]
STATE_SIGNED = CHANNELS["STATE_SIGNED"][0]
STATUS_SIGNED = CHANNELS["STATUS_SIGNED"][0]
STEP = CHANNELS["STEP"][0]
SIM_TRUTH = CHANNELS["SIM_TRUTH"][0]
SIM_STATUS = CHANNELS["SIM_STATUS"][0]
SIM_CONTROL = CHANNELS["SIM_CONTROL"][0]
RECORDER_STATUS = CHANNELS["RECORDER_STATUS"][0]

# the channels allegro-fw opens (configurable in its [lcm] and [auth] tables)
FIRMWARE_CHANNELS = ("SETPOINT", "CONTROL", "STATE", "STATUS", "SETPOINT_SIGNED", "CONTROL_SIGNED",
                     "STATE_SIGNED", "STATUS_SIGNED")
