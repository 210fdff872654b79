"""The committed vector files are exactly what protocol/tools/make_can_vectors.py writes."""

from __future__ import annotations

import subprocess
import sys

from .vectors import ROOT


def test_can_vectors_are_current():
    script = ROOT / "protocol" / "tools" / "make_can_vectors.py"
    result = subprocess.run([sys.executable, str(script), "--check"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
