"""How to print one of the project's commands so that a person can run it as printed.

`make setup` installs the programs into .venv/bin, which is on PATH only in a shell that activated
the venv. A hint such as "allegro-log info FILE" is printed with the bare name when that name
resolves to this installation's program, and with its path otherwise (relative to the current
directory where it lies below it, e.g. `.venv/bin/allegro-log`)."""
from __future__ import annotations

import shlex
import shutil
import sys
from pathlib import Path


def program(name: str) -> str:
    """`name` if running it from PATH starts this installation's program, else its path."""
    here = Path(sys.executable).parent / name
    if not here.exists():
        return name
    found = shutil.which(name)
    if found and Path(found).resolve() == here.resolve():
        return name
    try:
        return str(here.relative_to(Path.cwd()))   # has a slash (".venv/bin/name"): a path to the shell
    except ValueError:
        return str(here)


def command(name: str, *args: object) -> str:
    """The command line `name args...`, quoted for a POSIX shell, runnable as printed."""
    return " ".join([shlex.quote(program(name)), *(shlex.quote(str(a)) for a in args)])
