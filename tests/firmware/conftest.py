"""The rig's fixtures (tests/rig/conftest.py: can_interface, lcm_url, the fail-loudly-outside-
the-rig hook) for the firmware's rig tests, loaded from that file rather than copied."""

from __future__ import annotations

import importlib.util
from pathlib import Path

_spec = importlib.util.spec_from_file_location("_allegro_rig_conftest", Path(__file__).parents[1] / "rig" / "conftest.py")
_rig = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_rig)

can_interface = _rig.can_interface
lcm_url = _rig.lcm_url
pytest_runtest_setup = _rig.pytest_runtest_setup
