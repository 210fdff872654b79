"""allegro-rig's native path for real: inside the rig the kernel has CAN, so `--mode native`
must give the command a private network namespace with its own vcan interface."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import STARTUP_TIMEOUT_S

pytestmark = pytest.mark.rig


def test_native_mode_creates_a_private_vcan_and_keeps_the_status(can_interface):
    rig = Path(sys.executable).with_name("allegro-rig")
    inner = "ip -o link show; ip route show; echo \"$ALLEGRO_RIG $ALLEGRO_RIG_CAN\"; exit 4"
    proc = subprocess.run([str(rig), "--mode", "native", "--can-interface", "rigtest0", "--",
                           "/bin/sh", "-c", inner], capture_output=True, text=True,
                          timeout=STARTUP_TIMEOUT_S)
    assert proc.returncode == 4, proc.stderr
    links = [line.split(":")[1].strip() for line in proc.stdout.splitlines() if ": <" in line]
    assert sorted(links) == ["lo", "rigtest0"]        # not the rig's own can_interface
    assert "224.0.0.0/4 dev lo" in proc.stdout and "native rigtest0" in proc.stdout
    outer = subprocess.run(["ip", "-o", "link", "show"], capture_output=True, text=True).stdout
    assert "rigtest0" not in outer and can_interface in outer
