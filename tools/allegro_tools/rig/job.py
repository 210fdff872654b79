"""The command as it runs in the guest: its argv, working directory and environment.

The job is a POSIX sh script (the host's /bin/sh runs it, chrooted into the host's root) that
exports the caller's environment, changes to the caller's directory and execs the command, so
that the same command line behaves the same inside and outside the guest.
"""

from __future__ import annotations

import re
import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path

# Environment that describes the host session rather than the command, and means nothing (or
# something wrong) in the guest: agent sockets, the desktop session, make's jobserver file
# descriptors, the caller's shell bookkeeping.
DROPPED_ENV: frozenset[str] = frozenset({
    "SSH_AUTH_SOCK", "SSH_AGENT_PID", "SSH_CONNECTION", "SSH_CLIENT", "SSH_TTY",
    "DBUS_SESSION_BUS_ADDRESS", "XDG_RUNTIME_DIR", "DISPLAY", "WAYLAND_DISPLAY",
    "MAKEFLAGS", "MFLAGS", "OLDPWD", "PWD", "SHLVL", "_",
})
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
EXIT_NO_CWD = 125  # the rig's own failure code (see cli.py)


def guest_environment(environ: Mapping[str, str], mode: str, can_interface: str | None,
                      stdout_is_tty: bool, extra: Mapping[str, str] = {}) -> dict[str, str]:
    """The environment the command sees in the rig.

    Everything from `environ` except DROPPED_ENV and names a shell cannot export, plus
    ALLEGRO_RIG=<mode> (so tests know where they run) and ALLEGRO_RIG_CAN=<interface>; `extra`
    (from --env) wins. The guest's stdout is a serial line, so TERM=dumb unless the host's
    stdout is a terminal (keeps pytest & co from writing colour codes into a log).
    """
    env = {k: v for k, v in environ.items() if k not in DROPPED_ENV and _NAME.fullmatch(k)}
    env["ALLEGRO_RIG"] = mode
    if can_interface:
        env["ALLEGRO_RIG_CAN"] = can_interface
    else:
        env.pop("ALLEGRO_RIG_CAN", None)
    if mode == "qemu" and not stdout_is_tty:
        env["TERM"] = "dumb"
    for k, v in extra.items():
        if not _NAME.fullmatch(k):
            raise ValueError(f"--env: {k!r} is not a valid environment variable name")
        env[k] = v
    return env


def parse_env_assignments(items: Sequence[str]) -> dict[str, str]:
    """`NAME=VALUE` strings (from --env) -> dict; ValueError naming the bad item."""
    out: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not _NAME.fullmatch(name):
            raise ValueError(f"--env expects NAME=VALUE, got {item!r}")
        out[name] = value
    return out


def job_script(argv: Sequence[str], cwd: str, env: Mapping[str, str]) -> str:
    """POSIX sh text that reproduces `env`, enters `cwd` and execs `argv`.

    Exit status: the command's; 127 if it is not found (sh's convention); EXIT_NO_CWD if `cwd`
    does not exist in the guest (outside the host root and the work folder).
    """
    if not argv:
        raise ValueError("no command given (usage: allegro-rig [options] -- COMMAND...)")
    if not cwd.startswith("/"):
        raise ValueError(f"cwd must be absolute: {cwd!r}")
    for k in env:
        if not _NAME.fullmatch(k):
            raise ValueError(f"environment variable name {k!r} cannot be exported by sh")
    q = shlex.quote
    lines = ["# allegro-rig job: environment, working directory, command"]
    lines += [f"export {k}={q(v)}" for k, v in sorted(env.items())]
    lines.append(f"cd {q(cwd)} || {{ echo 'allegro-rig: working directory not available in the guest:'"
                 f" {q(cwd)} >&2; exit {EXIT_NO_CWD}; }}")
    lines.append("exec " + " ".join(q(a) for a in argv))
    return "\n".join(lines) + "\n"


def find_workdir(cwd: Path) -> Path:
    """The folder exported read-write: the enclosing git checkout of `cwd`, else `cwd` itself.

    The whole checkout (build tree, .venv, caches) has to be writable, not just the directory
    the command was started in.
    """
    for d in (cwd, *cwd.parents):
        if (d / ".git").exists():
            return d
    return cwd
