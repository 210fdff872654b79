"""firmware_config.py: the allegro-fw configuration of a simulated-hand run."""
import tomllib
from pathlib import Path

import allegro_core_py

from allegro_tools.sim.firmware_config import FW_MODEL, firmware_config_text


def test_firmware_config_takes_the_experiment_gravity():
    doc = tomllib.loads(firmware_config_text(FW_MODEL, (-9.81, 0.0, 0.0)))
    assert doc["format"] == "allegro-fw-config/1"
    assert doc["hand"]["palm_rpy_rad"] == [0.0, 0.0, 0.0]
    assert doc["hand"]["gravity_world_m_per_s2"] == [-9.81, 0.0, 0.0]
    model = Path(doc["hand"]["model_file"])
    assert model.is_absolute() and model.exists()
    assert doc["watchdog"]["setpoint_timeout_ms"] > 50      # room for the slow guest


def test_the_firmware_accepts_it():
    # the firmware's own parser and checks, not a re-reading of the text
    ctl = allegro_core_py.Controller.from_text(firmware_config_text(FW_MODEL, (0.0, 0.0, -9.81)), str(FW_MODEL.parent))
    assert abs(ctl.period_s - 0.003) < 1e-9
