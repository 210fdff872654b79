"""tests/conftest.py: under make test (ALLEGRO_FAIL_ON_SKIP=1) a skipped test fails the run, named."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent


def _run_pytest(tmp_path: Path, fail_on_skip: bool) -> subprocess.CompletedProcess:
    (tmp_path / "test_sample.py").write_text(
        "import pytest\n\ndef test_skips():\n    pytest.skip('no widget here')\n\ndef test_passes():\n    pass\n")
    env = os.environ | {"PYTHONPATH": str(TESTS), "ALLEGRO_FAIL_ON_SKIP": "1" if fail_on_skip else "0"}
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "conftest", "-c", os.devnull,
                           "--rootdir", str(tmp_path), str(tmp_path / "test_sample.py")],
                          cwd=tmp_path, env=env, capture_output=True, text=True)


@pytest.mark.parametrize("fail_on_skip", [True, False])
def test_a_skip_fails_the_run_only_under_make_test(tmp_path, fail_on_skip):
    r = _run_pytest(tmp_path, fail_on_skip)
    if fail_on_skip:
        assert r.returncode == 1, r.stdout
        assert "test_sample.py::test_skips" in r.stdout and "no widget here" in r.stdout
    else:
        assert r.returncode == 0, r.stdout
