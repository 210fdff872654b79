#!/usr/bin/env python3
"""The Python lock: one file with the exact version and hashes of every package in .venv.

    lock.py compile [UV-ARGS...]   re-resolve tools/setup/requirements.lock (make lock)
    lock.py check                  the lock matches pyproject.toml and .venv matches the lock
    lock.py bootstrap OUT          write the locked uv requirement (with its hashes) to OUT

The lock is written by uv (`uv pip compile --generate-hashes`) in the requirements format, so a
fresh machine installs it with nothing but the pip that `python3 -m venv` brings (hash-checked), and
uv then syncs .venv to it exactly (removing what the lock does not list). pyproject.toml keeps the
compatible ranges for people who install the library into an environment of their own.

The lock's first line records a hash of everything it was resolved from (pyproject's requirements,
tools/setup/tooling.in, the resolver flags); `check` fails when those changed without `make lock`,
when a locked version falls outside pyproject's range, or when .venv holds other versions.
Standard library only (runs before .venv exists), except `check`, which needs `packaging`.
"""
from __future__ import annotations

import hashlib
import json
import re
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
PYPROJECT = REPO / "pyproject.toml"
TOOLING = HERE / "tooling.in"
LOCK = HERE / "requirements.lock"
# One target: Debian 12's CPython 3.11 on x86_64 (robot PC, CI). The pinned versions also ship
# wheels for aarch64 and newer CPythons; their hashes are in the lock as well.
UV_FLAGS = ["--python-version", "3.11", "--python-platform", "x86_64-unknown-linux-gnu",
            "--generate-hashes", "--all-extras"]
HEADER = "# inputs-sha256: "
_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)")


def inputs_digest() -> str:
    """Hash of what the lock is resolved from; changes whenever a dependency range does."""
    project = tomllib.loads(PYPROJECT.read_text())
    inputs = {
        "build-system": project["build-system"]["requires"],
        "requires-python": project["project"].get("requires-python"),
        "dependencies": project["project"]["dependencies"],
        "optional-dependencies": project["project"].get("optional-dependencies", {}),
        "tooling": [ln.split("#")[0].strip() for ln in TOOLING.read_text().splitlines() if ln.split("#")[0].strip()],
        "uv-flags": UV_FLAGS,
    }
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


def read_pins(text: str | None = None) -> dict[str, str]:
    """{normalised package name: version} of every requirement in the lock."""
    pins = {}
    for line in (LOCK.read_text() if text is None else text).splitlines():
        m = _PIN.match(line)
        if m:
            pins[_normalise(m.group(1))] = m.group(2)
    return pins


def _normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _blocks(text: str) -> list[list[str]]:
    """The lock's requirements, each as its lines (pin, continuation lines with hashes)."""
    blocks: list[list[str]] = []
    for line in text.splitlines():
        if _PIN.match(line):
            blocks.append([line])
        elif blocks and line.startswith("    --hash="):
            blocks[-1].append(line)
    return blocks


def compile_lock(uv: str, extra_args: list[str]) -> int:
    cmd = [uv, "pip", "compile", str(PYPROJECT), str(TOOLING), *UV_FLAGS,
           "--custom-compile-command", "make lock", "-o", str(LOCK), "--quiet", *extra_args]
    rc = subprocess.run(cmd, cwd=REPO).returncode
    if rc != 0:
        return rc
    body = LOCK.read_text()
    body = "".join(ln + "\n" for ln in body.splitlines() if not ln.startswith(HEADER))
    LOCK.write_text(f"{HEADER}{inputs_digest()}\n{body}")
    return 0


def check() -> list[str]:
    """What is wrong with the lock or .venv (empty: nothing)."""
    from packaging.requirements import Requirement  # noqa: PLC0415 - only here: .venv has it, bare python3 may not

    problems = []
    text = LOCK.read_text()
    first = text.splitlines()[0] if text else ""
    if first != HEADER + inputs_digest():
        problems.append("pyproject.toml or tools/setup/tooling.in changed since the lock was made: run `make lock`")
    pins = read_pins(text)
    for block in _blocks(text):
        if not any("--hash=sha256:" in ln for ln in block):
            problems.append(f"{block[0].split()[0]} has no hash in the lock")
    project = tomllib.loads(PYPROJECT.read_text())["project"]
    direct = list(project["dependencies"]) + [r for group in project.get("optional-dependencies", {}).values()
                                              for r in group]
    for spec in direct:
        req = Requirement(spec)
        locked = pins.get(_normalise(req.name))
        if locked is None:
            problems.append(f"{req.name} is required by pyproject.toml but not in the lock")
        elif not req.specifier.contains(locked, prereleases=True):
            problems.append(f"{req.name}=={locked} in the lock is outside pyproject's range {req.specifier}")
    for name, version in sorted(pins.items()):
        try:
            installed = metadata.version(name)
        except metadata.PackageNotFoundError:
            problems.append(f"{name}=={version} is locked but not installed in this environment: run `make setup`")
            continue
        if installed != version:
            problems.append(f"{name} {installed} is installed, the lock pins {version}: run `make setup`")
    return problems


def main(argv: list[str]) -> int:
    if argv[:1] == ["compile"] and len(argv) >= 1:
        uv = str(Path(sys.executable).with_name("uv"))
        return compile_lock(uv, argv[1:])
    if argv == ["check"]:
        problems = check()
        for p in problems:
            print(f"lock: {p}", file=sys.stderr)
        if not problems:
            print(f"lock: {LOCK.relative_to(REPO)} matches pyproject.toml; .venv holds exactly its "
                  f"{len(read_pins())} pinned versions")
        return 1 if problems else 0
    if len(argv) == 2 and argv[0] == "bootstrap":
        uv = [b for b in _blocks(LOCK.read_text()) if _normalise(_PIN.match(b[0]).group(1)) == "uv"]
        if not uv:
            print("lock: uv is not in the lock (tools/setup/tooling.in lists it)", file=sys.stderr)
            return 1
        Path(argv[1]).write_text(" \\\n".join(ln.rstrip(" \\") for ln in uv[0]) + "\n")
        return 0
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
