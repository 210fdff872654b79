"""Experiment requests for the headless robot PC (``allegro-queue``, allegro-planner.service).

An operator on SSH submits a request (``allegro-queue submit apple1``); allegro-planner.path
notices the file and starts allegro-planner.service, which runs ``allegro-queue run``: it executes
the requests one at a time, oldest first, as ``cdscms execute <experiment> <args...>`` (no shell),
and files each one with its exit code under ``done/`` or ``failed/``. Output goes to the journal
(``journalctl -u allegro-planner``); the recorder records the session.

Queue layout (``--queue-dir``, default /var/lib/allegro-cdscms/requests)::

    incoming/<id>.json   submitted, waiting       running/<id>.json   being executed
    done/<id>.json       exit code 0              failed/<id>.json    non-zero, interrupted

A request found in ``running/`` when the runner starts was cut short (power loss, crash): it is
filed as failed and never re-run on its own, so a reboot never starts an experiment unattended.

Exit codes: 0 success (``run``: every request executed with exit code 0), 1 a request failed or
was interrupted, 2 usage error or bad request.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import json
import os
import re
import secrets
import signal
import subprocess
import sys
import tomllib
from collections.abc import Sequence
from pathlib import Path

DEFAULT_QUEUE_DIR = Path("/var/lib/allegro-cdscms/requests")
DEFAULT_COMMAND = ("cdscms", "execute")
STATES = ("incoming", "running", "done", "failed")
_EXPERIMENT = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
_ID = re.compile(r"^\d{8}T\d{6}\d{6}Z_[A-Za-z0-9_.-]+_[0-9a-f]{6}$")


class RequestError(ValueError):
    """A request that cannot be executed; the message says which field is wrong."""


@dataclasses.dataclass(frozen=True)
class Request:
    id: str
    experiment: str
    args: tuple[str, ...] = ()
    submitted_utc: str = ""
    submitted_by: str = ""

    def to_json(self) -> dict:
        return {"id": self.id, "experiment": self.experiment, "args": list(self.args),
                "submitted_utc": self.submitted_utc, "submitted_by": self.submitted_by}


def check_request(data: object) -> Request:
    """A validated Request from decoded JSON; raises RequestError naming the bad field."""
    if not isinstance(data, dict):
        raise RequestError("request must be a JSON object")
    unknown = set(data) - {"id", "experiment", "args", "submitted_utc", "submitted_by"}
    if unknown:
        raise RequestError(f"unknown field(s): {', '.join(sorted(unknown))}")
    rid, experiment, args = data.get("id"), data.get("experiment"), data.get("args", [])
    if not isinstance(rid, str) or not _ID.match(rid):
        raise RequestError(f"id must look like 20261213T023000123456Z_apple1_a1b2c3, got {rid!r}")
    if not isinstance(experiment, str) or not _EXPERIMENT.match(experiment):
        raise RequestError(f"experiment must match {_EXPERIMENT.pattern}, got {experiment!r}")
    if not isinstance(args, list) or not all(isinstance(a, str) and "\0" not in a for a in args):
        raise RequestError("args must be a list of strings")
    return Request(rid, experiment, tuple(args), str(data.get("submitted_utc", "")), str(data.get("submitted_by", "")))


def new_request(experiment: str, args: Sequence[str], now: dt.datetime, user: str) -> Request:
    """A request with a fresh id; ids sort by submission time (FIFO)."""
    stamp = now.astimezone(dt.timezone.utc).strftime("%Y%m%dT%H%M%S%fZ")
    return check_request({"id": f"{stamp}_{experiment}_{secrets.token_hex(3)}", "experiment": experiment,
                          "args": list(args), "submitted_utc": now.astimezone(dt.timezone.utc).isoformat(),
                          "submitted_by": user})


def next_request(names: Sequence[str]) -> str | None:
    """The file to run next among ``incoming/`` file names: the oldest id (pure)."""
    candidates = sorted(n for n in names if n.endswith(".json") and not n.startswith("."))
    return candidates[0] if candidates else None


def command_for(request: Request, prefix: Sequence[str]) -> list[str]:
    """argv of a request: the configured prefix, the experiment, its args (never a shell)."""
    return [*prefix, request.experiment, *request.args]


class Queue:
    """The queue directories (thin file-system shell)."""

    def __init__(self, root: Path) -> None:
        self.root = root

    def dir(self, state: str) -> Path:
        return self.root / state

    def ensure(self) -> None:
        for state in STATES:
            self.dir(state).mkdir(parents=True, exist_ok=True)

    def submit(self, request: Request) -> Path:
        """Write the request atomically (temporary file, then rename) into incoming/."""
        tmp = self.dir("incoming") / f".{request.id}.tmp"
        tmp.write_text(json.dumps(request.to_json(), indent=1) + "\n")
        final = self.dir("incoming") / f"{request.id}.json"
        os.replace(tmp, final)
        return final

    def entries(self, state: str) -> list[dict]:
        out = []
        for path in sorted(self.dir(state).glob("*.json")):
            try:
                out.append(json.loads(path.read_text()))
            except (OSError, json.JSONDecodeError) as exc:
                out.append({"id": path.stem, "error": f"unreadable: {exc}"})
        return out

    def file(self, record: dict, state: str, name: str) -> Path:
        path = self.dir(state) / name
        tmp = self.dir(state) / f".{name}.tmp"
        tmp.write_text(json.dumps(record, indent=1) + "\n")
        os.replace(tmp, path)
        return path


def _utc_now() -> str:
    return dt.datetime.now(dt.timezone.utc).isoformat()


def recover_interrupted(queue: Queue) -> list[str]:
    """File requests left in running/ as failed (never re-run them); returns their names."""
    names = []
    for path in sorted(queue.dir("running").glob("*.json")):
        try:
            record = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            record = {"id": path.stem}
        record["result"] = {"status": "interrupted", "detail": "found in running/ at runner start (crash or power loss); not re-run",
                            "filed_utc": _utc_now()}
        queue.file(record, "failed", path.name)
        path.unlink()
        names.append(path.name)
    return names


def run_queue(queue: Queue, prefix: Sequence[str], log=print) -> int:
    """Execute incoming requests until none is left; returns the exit code of the runner."""
    queue.ensure()
    worst = 0
    for name in recover_interrupted(queue):
        log(f"allegro-queue: {name} was interrupted earlier; filed under failed/, not re-run")
        worst = 1
    stop = {"requested": False, "child": None}

    def on_term(signum, _frame):
        stop["requested"] = True
        if stop["child"] is not None:
            stop["child"].send_signal(signum)  # cdscms execute stops cleanly, hand left holding

    old = {s: signal.signal(s, on_term) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        while not stop["requested"]:
            name = next_request([p.name for p in queue.dir("incoming").iterdir()])
            if name is None:
                break
            src = queue.dir("incoming") / name
            running = queue.dir("running") / name
            try:
                os.replace(src, running)  # claim it; a second runner cannot take it too
            except FileNotFoundError:
                continue
            try:
                request = check_request(json.loads(running.read_text()))
            except (OSError, json.JSONDecodeError, RequestError) as exc:
                record = {"id": name[:-5], "result": {"status": "rejected", "detail": str(exc), "filed_utc": _utc_now()}}
                queue.file(record, "failed", name)
                running.unlink()
                log(f"allegro-queue: {name}: rejected: {exc}")
                worst = max(worst, 1)
                continue
            argv = command_for(request, prefix)
            log(f"allegro-queue: {request.id}: running {' '.join(argv)}")
            started = _utc_now()
            try:
                child = subprocess.Popen(argv)
                stop["child"] = child
                code = child.wait()
                detail = ""
            except OSError as exc:
                code, detail = 127, f"cannot start {argv[0]}: {exc.strerror}"
            finally:
                stop["child"] = None
            status = "done" if code == 0 else ("interrupted" if stop["requested"] else "failed")
            record = request.to_json() | {"result": {"status": status, "exit_code": code, "started_utc": started,
                                                     "finished_utc": _utc_now(), "command": argv, "detail": detail}}
            queue.file(record, "done" if code == 0 else "failed", name)
            running.unlink()
            log(f"allegro-queue: {request.id}: {status} (exit code {code}){' ' + detail if detail else ''}")
            if code != 0:
                worst = max(worst, 1)
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
    return worst


def _load_config(path: Path | None) -> dict:
    if path is None or not path.exists():
        return {}
    table = tomllib.loads(path.read_text()).get("queue", {})
    unknown = set(table) - {"dir", "command"}
    if unknown:
        raise ValueError(f"{path}: unknown key(s) in [queue]: {', '.join(sorted(unknown))} (known: command, dir)")
    if "command" in table and not (isinstance(table["command"], list) and table["command"]
                                   and all(isinstance(c, str) for c in table["command"])):
        raise ValueError(f"{path}: [queue] command must be a non-empty list of strings")
    return table


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="allegro-queue", description=__doc__.split("\n")[0],
        epilog="Exit codes: 0 success, 1 a request failed or was interrupted, 2 usage error or bad request.")
    parser.add_argument("--config", type=Path, default=Path("/etc/allegro-cdscms/planner.toml"),
                        help="planner.toml; its [queue] table sets dir and command (default %(default)s)")
    parser.add_argument("--queue-dir", type=Path, default=None, help=f"queue directory (default {DEFAULT_QUEUE_DIR})")
    sub = parser.add_subparsers(dest="command", required=True)
    s = sub.add_parser("submit", help="queue one experiment: allegro-queue submit apple1 [-- ARGS for cdscms execute]")
    s.add_argument("experiment")
    s.add_argument("args", nargs=argparse.REMAINDER, help="passed to `cdscms execute EXPERIMENT` unchanged")
    ls = sub.add_parser("list", help="what is waiting, running, done and failed")
    ls.add_argument("--json", action="store_true")
    sub.add_parser("run", help="execute waiting requests one by one (allegro-planner.service runs this)")
    c = sub.add_parser("cancel", help="withdraw a waiting request (a running one: systemctl stop allegro-planner)")
    c.add_argument("id")
    args = parser.parse_args(argv)

    try:
        config = _load_config(args.config)
    except (OSError, ValueError, tomllib.TOMLDecodeError) as exc:
        print(f"allegro-queue: {exc}", file=sys.stderr)
        return 2
    queue = Queue(args.queue_dir or Path(config.get("dir", DEFAULT_QUEUE_DIR)))

    if args.command == "submit":
        extra = args.args[1:] if args.args[:1] == ["--"] else args.args
        try:
            request = new_request(args.experiment, extra, dt.datetime.now(dt.timezone.utc),
                                  os.environ.get("SUDO_USER") or os.environ.get("USER", ""))
            path = queue.submit(request)
        except RequestError as exc:
            print(f"allegro-queue: {exc}", file=sys.stderr)
            return 2
        except OSError as exc:
            print(f"allegro-queue: cannot write to {queue.dir('incoming')}: {exc.strerror} "
                  "(is allegro-cdscms installed, and are you in group allegro?)", file=sys.stderr)
            return 2
        print(request.id)
        print(f"queued {path}; follow with: journalctl -fu allegro-planner", file=sys.stderr)
        return 0
    if args.command == "list":
        state = {s: queue.entries(s) if queue.dir(s).is_dir() else [] for s in STATES}
        if args.json:
            print(json.dumps(state, indent=1))
        else:
            for s in STATES:
                for e in state[s]:
                    result = e.get("result", {})
                    code = f" exit {result['exit_code']}" if "exit_code" in result else ""
                    print(f"{s:9} {e.get('id', '?')}  {e.get('experiment', '')} {' '.join(e.get('args', []))}"
                          f"{'  ' + result.get('status', '') + code if result else ''}")
        return 0
    if args.command == "cancel":
        path = queue.dir("incoming") / f"{args.id}.json"
        try:
            record = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            print(f"allegro-queue: no waiting request {args.id} (allegro-queue list)", file=sys.stderr)
            return 2
        record["result"] = {"status": "cancelled", "filed_utc": _utc_now()}
        queue.file(record, "failed", path.name)
        path.unlink()
        print(f"cancelled {args.id}", file=sys.stderr)
        return 0
    return run_queue(queue, config.get("command", DEFAULT_COMMAND), log=lambda m: print(m, file=sys.stderr, flush=True))


if __name__ == "__main__":
    sys.exit(main())
