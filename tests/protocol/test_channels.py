"""channels.py: one table of the LCM channels - the firmware's generated header and its documented
default configuration say the same, and every channel's type is one of protocol/lcm."""
from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

from allegro_protocol import channels

ROOT = Path(__file__).resolve().parents[2]


def test_the_firmware_header_is_current():
    r = subprocess.run([sys.executable, str(ROOT / "protocol/tools/make_channels_header.py"), "--check"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_the_firmware_default_configuration_names_the_same_channels():
    cfg = tomllib.loads((ROOT / "firmware/config/allegro_v4_right.toml").read_text())
    assert cfg["lcm"]["setpoint_channel"] == channels.SETPOINT
    assert cfg["lcm"]["control_channel"] == channels.CONTROL
    assert cfg["lcm"]["state_channel"] == channels.STATE
    assert cfg["lcm"]["status_channel"] == channels.STATUS
    assert cfg["auth"]["signed_setpoint_channel"] == channels.SETPOINT_SIGNED
    assert cfg["auth"]["signed_control_channel"] == channels.CONTROL_SIGNED
    assert cfg["auth"]["signed_state_channel"] == channels.STATE_SIGNED
    assert cfg["auth"]["signed_status_channel"] == channels.STATUS_SIGNED


def test_every_channel_is_unique_and_has_an_lcm_type():
    names = [c for c, _, _ in channels.CHANNELS.values()]
    assert len(set(names)) == len(names)
    types = {p.stem for p in (ROOT / "protocol/lcm").glob("*.lcm")}
    for key, (channel, lcm_type, what) in channels.CHANNELS.items():
        assert lcm_type in types, (key, lcm_type)
        assert channel == getattr(channels, key) and what
    assert set(channels.FIRMWARE_CHANNELS) <= set(channels.CHANNELS)
