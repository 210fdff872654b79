"""tools/allegro_tools/deploy/experiment_queue.py: requests, FIFO runner, crash recovery."""

import datetime as dt
import json
import sys

import pytest

from allegro_tools.deploy import experiment_queue as eq

NOW = dt.datetime(2026, 12, 13, 2, 30, 0, 123456, tzinfo=dt.timezone.utc)
# stands in for `cdscms execute`: exits with the code given as its first extra argument
FAKE = [sys.executable, "-c", "import sys; print('ran', sys.argv[1:]); sys.exit(int(sys.argv[2]) if len(sys.argv) > 2 else 0)"]


def test_new_request_is_valid_and_sorts_by_time():
    a = eq.new_request("apple1", ["--steps", "3"], NOW, "op")
    b = eq.new_request("apple1", [], NOW + dt.timedelta(seconds=1), "op")
    assert a.id.startswith("20261213T023000123456Z_apple1_")
    assert eq.check_request(a.to_json()) == a
    assert eq.next_request([b.id + ".json", a.id + ".json", ".tmp.json", "x.txt"]) == a.id + ".json"
    assert eq.next_request([]) is None


@pytest.mark.parametrize("bad, field", [
    ({"id": "x", "experiment": "apple1"}, "id"),
    ({"experiment": "apple1"}, "id"),
    ({"id": "20261213T023000123456Z_a_abcdef", "experiment": "../etc"}, "experiment"),
    ({"id": "20261213T023000123456Z_a_abcdef", "experiment": "-rf"}, "experiment"),
    ({"id": "20261213T023000123456Z_a_abcdef", "experiment": "a", "args": "x"}, "args"),
    ({"id": "20261213T023000123456Z_a_abcdef", "experiment": "a", "args": [1]}, "args"),
    ({"id": "20261213T023000123456Z_a_abcdef", "experiment": "a", "shell": "rm"}, "unknown field"),
    ([], "JSON object"),
])
def test_bad_requests_are_rejected(bad, field):
    with pytest.raises(eq.RequestError, match=field):
        eq.check_request(bad)


def test_command_never_uses_a_shell():
    r = eq.new_request("apple1", ["; rm -rf /", "$(x)"], NOW, "op")
    assert eq.command_for(r, ["cdscms", "execute"]) == ["cdscms", "execute", "apple1", "; rm -rf /", "$(x)"]


def test_runner_executes_fifo_and_files_results(tmp_path):
    q = eq.Queue(tmp_path)
    q.ensure()
    ok = eq.new_request("first", ["0"], NOW, "op")
    bad = eq.new_request("second", ["3"], NOW + dt.timedelta(seconds=1), "op")
    q.submit(bad)
    q.submit(ok)
    (q.dir("incoming") / "20261213T023005000000Z_x_abcdef.json").write_text("{not json")
    logs = []
    assert eq.run_queue(q, FAKE, log=logs.append) == 1
    assert list(q.dir("incoming").iterdir()) == [] and list(q.dir("running").iterdir()) == []
    done = q.entries("done")
    failed = {e["id"]: e for e in q.entries("failed")}
    assert [e["id"] for e in done] == [ok.id] and done[0]["result"]["exit_code"] == 0
    assert failed[bad.id]["result"] == failed[bad.id]["result"] | {"status": "failed", "exit_code": 3}
    assert failed["20261213T023005000000Z_x_abcdef"]["result"]["status"] == "rejected"
    assert logs.index(next(m for m in logs if "first" in m and "running" in m)) < logs.index(next(m for m in logs if "second" in m and "running" in m))


def test_interrupted_request_is_filed_not_rerun(tmp_path):
    q = eq.Queue(tmp_path)
    q.ensure()
    r = eq.new_request("apple1", [], NOW, "op")
    (q.dir("running") / f"{r.id}.json").write_text(json.dumps(r.to_json()))
    assert eq.run_queue(q, FAKE, log=lambda m: None) == 1
    [entry] = q.entries("failed")
    assert entry["id"] == r.id and entry["result"]["status"] == "interrupted"
    assert q.entries("done") == []


def test_missing_command_is_a_failed_request(tmp_path):
    q = eq.Queue(tmp_path)
    q.ensure()
    q.submit(eq.new_request("apple1", [], NOW, "op"))
    assert eq.run_queue(q, ["/nonexistent/cdscms", "execute"], log=lambda m: None) == 1
    [entry] = q.entries("failed")
    assert entry["result"]["exit_code"] == 127 and "cannot start" in entry["result"]["detail"]


def test_cli_submit_list_cancel_run(tmp_path, capsys):
    cfg = tmp_path / "planner.toml"
    cfg.write_text(f"[queue]\ndir = \"{tmp_path / 'q'}\"\ncommand = {json.dumps(FAKE)}\n")
    base = ["--config", str(cfg)]
    eq.Queue(tmp_path / "q").ensure()
    assert eq.main(base + ["submit", "apple1", "--", "0"]) == 0
    first = capsys.readouterr().out.strip()
    assert eq.main(base + ["submit", "apple2"]) == 0
    second = capsys.readouterr().out.strip()
    assert eq.main(base + ["cancel", second]) == 0
    assert eq.main(base + ["cancel", second]) == 2
    assert eq.main(base + ["submit", "../x"]) == 2
    capsys.readouterr()
    assert eq.main(base + ["run"]) == 0
    assert eq.main(base + ["list", "--json"]) == 0
    state = json.loads(capsys.readouterr().out)
    assert [e["id"] for e in state["done"]] == [first]
    assert state["done"][0]["args"] == ["0"]
    assert [e["result"]["status"] for e in state["failed"]] == ["cancelled"]
    cfg.write_text("[queue]\nshell = true\n")
    assert eq.main(base + ["list"]) == 2
