"""Every command the docs show runs as printed, in a new shell after `make setup` + activating .venv.

The README's first lines say how the programs get onto PATH (`source .venv/bin/activate`). Here each
shell line of every tracked Markdown file that starts with one of the project's programs is run in
that environment as `PROGRAM [SUBCOMMAND] --help` (the command itself needs a hand, a bus or a
recording): the program must exist and know the subcommand. Every `make TARGET` shown must be a
target of the Makefile."""
import os
import re
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PROGRAMS = set(tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"])
SHELL_FENCES = ("sh", "bash", "console", "shell", "")


def _docs() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "*.md"], cwd=REPO, capture_output=True, text=True, check=True)
    return [REPO / p for p in out.stdout.split() if "/models/" not in p]


def _shell_lines() -> list[tuple[str, str]]:
    lines = []
    for doc in _docs():
        raws, fence = [], None              # fence: the open block's language, None outside blocks
        for raw in doc.read_text().splitlines():
            if raw.startswith("```"):
                fence = raw[3:].strip() if fence is None else None
            elif fence in SHELL_FENCES or (fence is None and raw.startswith("    ")):
                raws.append(raw)
        for raw in raws:
            line = raw.split(" #")[0].strip()
            line = line[2:] if line.startswith("$ ") else line
            if line and not line.startswith("#"):
                lines.append((str(doc.relative_to(REPO)), line))
    return lines


def _commands(line: str) -> list[list[str]]:
    """The simple commands of a shell line (pipelines and && lists split), as words."""
    out = []
    for part in re.split(r"\|\||&&|\||;", line):
        try:
            out.append(shlex.split(part.split(">")[0]))
        except ValueError:
            pass
    return [w for w in out if w]


def _program_calls() -> list[tuple[str, str, list[str]]]:
    calls = set()
    for doc, line in _shell_lines():
        for words in _commands(line):
            while words and (words[0] in ("sudo", "env") or "=" in words[0]):
                words = words[1:]
            if words and words[0] in PROGRAMS:
                sub = words[1] if len(words) > 1 and re.fullmatch(r"[a-z][a-z-]*", words[1]) else None
                calls.add((doc, words[0], (sub,) if sub else ()))
    return sorted((d, p, list(s)) for d, p, s in calls)


def _make_targets() -> set[str]:
    text = (REPO / "Makefile").read_text()
    return set(re.findall(r"^([a-z][a-z-]*):", text, re.M))


CALLS = _program_calls()


def test_the_docs_show_the_programs():
    assert len({p for _, p, _ in CALLS}) >= 6, CALLS


@pytest.mark.parametrize("doc, program, sub", CALLS, ids=lambda v: v if isinstance(v, str) else " ".join(v))
def test_program_runs_as_printed_in_an_activated_shell(doc, program, sub):
    venv_bin = Path(sys.executable).parent
    assert (venv_bin / program).exists(), f"{doc}: {program} is not installed in {venv_bin} (make setup)"
    env = {"PATH": f"{venv_bin}{os.pathsep}/usr/bin:/bin", "HOME": os.environ.get("HOME", "/root"),
           "VIRTUAL_ENV": str(venv_bin.parent)}
    r = subprocess.run(["bash", "-c", shlex.join([program, *sub, "--help"])], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"{doc}: `{' '.join([program, *sub])} --help` failed: {r.stderr[-500:]}"


def test_every_make_target_shown_exists():
    targets = _make_targets()
    missing = set()
    for doc, line in _shell_lines():
        for words in _commands(line):
            if words[:1] == ["make"]:
                missing |= {(doc, w) for w in words[1:] if re.fullmatch(r"[a-z][a-z-]*", w) and w not in targets}
    assert missing == set()
