"""Fixtures of the simulated-hand tests: the reference host, allegro-fw's control cycle holding a
joint reference (the rig's fixtures come from tests/conftest.py)."""

from __future__ import annotations

import pytest
from allegro_tools.sim.reference_host import FirmwareHost


@pytest.fixture
def fw_host():
    return FirmwareHost
