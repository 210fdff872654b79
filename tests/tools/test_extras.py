"""extras.py: a component's program names the extra it lacks, and runs its CLI when it is there."""
from __future__ import annotations

import tomllib
from pathlib import Path

from allegro_tools import extras

REPO = Path(__file__).resolve().parents[2]


def test_a_missing_extra_is_named_with_the_install_command(monkeypatch, capsys):
    monkeypatch.setitem(extras.EXTRAS, "nothing", ("json", "no_such_module_here", "json"))
    assert extras.missing(("nothing",)) == ["no_such_module_here"]
    main = extras.launcher("allegro-x", ("nothing",), "no_such_module_here:main")
    assert main() == 2
    err = capsys.readouterr().err
    assert "allegro-x: needs the Python modules no_such_module_here" in err and "pip install 'allegro-cdscms[nothing]'" in err


def test_with_the_extra_the_target_runs(monkeypatch):
    monkeypatch.setitem(extras.EXTRAS, "std", ("json",))
    assert extras.launcher("allegro-x", ("std",), "os:getpid")() > 0


def test_every_extra_of_the_launchers_is_one_of_pyproject(monkeypatch):
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert set(extras.EXTRAS) <= set(project["optional-dependencies"])
    assert extras.missing(tuple(extras.EXTRAS)) == []   # make setup installs every extra
    for name in ("allegro-sim", "allegro-ablation", "allegro-log", "allegro-demo"):
        module, function = project["scripts"][name].split(":")
        assert module == "allegro_tools.extras" and callable(getattr(extras, function))
