"""Fixtures of the simulated-hand tests."""

from __future__ import annotations

import pytest

from allegro_tools.sim.reference_host import PdHost


@pytest.fixture
def pd_host():
    return PdHost
