"""tools/setup/lock.py: the lock matches pyproject.toml, every pin has hashes, .venv is the lock."""
import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
_spec = importlib.util.spec_from_file_location("allegro_lock", REPO / "tools" / "setup" / "lock.py")
lock = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(lock)


def test_the_committed_lock_matches_pyproject_and_this_environment():
    assert lock.check() == []


def test_the_pins_of_the_named_dependencies_are_exact():
    pins = lock.read_pins()
    for name in ("numpy", "scipy", "mujoco", "lcm", "mcap", "python-can", "osqp", "uv", "pip", "setuptools"):
        assert name in pins and pins[name][0].isdigit(), name


@pytest.fixture
def copy(tmp_path, monkeypatch):
    """lock.py pointed at copies of pyproject.toml, tooling.in and the lock."""
    for attr in ("PYPROJECT", "TOOLING", "LOCK"):
        src = getattr(lock, attr)
        dst = tmp_path / src.name
        dst.write_text(src.read_text())
        monkeypatch.setattr(lock, attr, dst)
    return tmp_path


def test_a_changed_range_without_make_lock_is_reported(copy):
    pyproject = copy / "pyproject.toml"
    pyproject.write_text(pyproject.read_text().replace('"numpy>=1.26"', '"numpy>=1.27"'))
    assert any("make lock" in p for p in lock.check())


def test_a_locked_version_outside_the_range_is_reported(copy):
    pyproject = copy / "pyproject.toml"
    pyproject.write_text(pyproject.read_text().replace('"mcap>=1.6"', '"mcap>=99"'))
    lock.LOCK.write_text(lock.LOCK.read_text().replace(lock.LOCK.read_text().splitlines()[0],
                                                       lock.HEADER + lock.inputs_digest()))
    assert any("mcap==" in p and "outside" in p for p in lock.check())


def test_a_pin_without_hashes_and_a_version_not_installed_are_reported(copy):
    text = lock.LOCK.read_text()
    lock.LOCK.write_text(text + "zzz-not-a-package==1.0\n")
    problems = lock.check()
    assert any("zzz-not-a-package==1.0 has no hash" in p for p in problems)
    assert any("zzz-not-a-package==1.0 is locked but not installed" in p for p in problems)


def test_bootstrap_writes_the_locked_uv_with_its_hashes(tmp_path):
    out = tmp_path / "uv.txt"
    assert lock.main(["bootstrap", str(out)]) == 0
    text = out.read_text()
    assert text.startswith(f"uv=={lock.read_pins()['uv']} \\\n")
    assert text.count("--hash=sha256:") >= 2 and "#" not in text
