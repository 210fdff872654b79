"""Fixtures of the simulated-hand tests: the reference PD host (the rig's fixtures come from
tests/conftest.py)."""

from __future__ import annotations

import pytest

from allegro_tools.sim.reference_host import PdHost


@pytest.fixture
def pd_host():
    return PdHost
