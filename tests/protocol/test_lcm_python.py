"""protocol/python/allegro_lcm (committed) is what lcm-gen of the locked lcm makes of protocol/lcm
today, with a copy of those sources; and it is the allegro_lcm this environment imports."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import allegro_lcm

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "protocol" / "tools" / "make_lcm_python.py"


def test_the_committed_types_are_lcm_gens_output_of_protocol_lcm():
    r = subprocess.run([sys.executable, str(TOOL), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_every_lcm_type_has_its_class_and_its_source():
    package = Path(allegro_lcm.__file__).resolve().parent
    assert package == ROOT / "protocol" / "python" / "allegro_lcm"
    for source in (ROOT / "protocol" / "lcm").glob("*.lcm"):
        assert getattr(allegro_lcm, source.stem).__name__ == source.stem
        assert (package / "lcm" / source.name).read_text() == source.read_text()


def test_check_names_a_stale_file(tmp_path, monkeypatch):
    sys.path.insert(0, str(TOOL.parent))
    try:
        import make_lcm_python  # noqa: PLC0415 - the tool is not a package: importable only while its folder is on sys.path
    finally:
        sys.path.remove(str(TOOL.parent))
    copy = tmp_path / "allegro_lcm"
    copy.mkdir()
    for rel, text in make_lcm_python.render().items():
        (copy / rel).parent.mkdir(parents=True, exist_ok=True)
        (copy / rel).write_text(text)
    monkeypatch.setattr(make_lcm_python, "PACKAGE", copy)
    assert make_lcm_python.main(["--check"]) == 0
    (copy / "lcmt_allegro_control.py").write_text("# edited by hand\n")
    (copy / "lcmt_gone.py").write_text("")
    assert make_lcm_python.main(["--check"]) == 1
    assert make_lcm_python.main([]) == 0           # rewrites the edited file, removes the stray one
    assert make_lcm_python.main(["--check"]) == 0 and not (copy / "lcmt_gone.py").exists()
