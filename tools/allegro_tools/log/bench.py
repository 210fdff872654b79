"""Recorder benchmark (`make bench`): loss vs lcm-logger, salvage after kill -9, report time.

    allegro-rig --netns -- .venv/bin/python -m allegro_tools.log.bench [--quick] [--json]

1. Loss: a publisher process sends paced phases (1k ... 100k msg/s, 300-byte messages, one LCM
   channel per phase) and back-to-back bursts (10 ... 10000 messages), then the nominal hand load
   (state 333 Hz, status 10 Hz, a step report per second). `allegro-log record` and lcm-logger
   (the binary in the lcm wheel, run directly so it can be stopped) each receive that same
   traffic - one after the other by default, so that on a 2-core machine they do not take CPU
   from each other (--side-by-side runs them together); received/sent per phase, side by side.
2. Salvage: the recorder under nominal load is killed with SIGKILL, then `recover` runs; how many
   messages came back and how much of the end (seconds) was lost.
3. Replay timing: a 333 Hz recording replayed over udpm; arrival vs recorded schedule.
4. Report: a synthetic hour of hand data (state + JSON mirror + status + step reports + 8 CAN
   frames per 3 ms cycle) is written, and `report` is timed on it.
udpm multicast needs a private network namespace (never the host's): it refuses to run the loss
and salvage parts unless ALLEGRO_RIG says it is inside the rig.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import struct
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import allegro_lcm
import can as pycan
import lcm
import numpy as np
from allegro_protocol import channels
from mcap.writer import CompressionType, Writer
from tqdm import tqdm

from . import mcap_scan, mirrors
from .can_frames import to_lcm
from .info import info
from .lcm_types import registry
from .load import load_run
from .recover import recover
from .report import write_report
from .sample_messages import make_state, make_status, make_step

URL = "udpm://239.255.76.67:7667?ttl=0"
PAYLOAD = 300
RATES = [1_000, 5_000, 10_000, 20_000, 50_000, 100_000]
BURSTS = [10, 30, 100, 1_000, 10_000]
QUICK_RATES, QUICK_BURSTS = [1_000, 10_000, 50_000], [30, 1_000]


def lcm_logger_binary() -> str:
    """The real lcm-logger binary; the pip console script is a wrapper that orphans it on kill."""
    p = Path(lcm.__file__).resolve().parent.parent / "bin" / "lcm-logger"
    if not p.exists():
        raise SystemExit(f"lcm-logger binary not found at {p}")
    return str(p)


# -- publisher (runs as its own process) -------------------------------------------------------

def _payload(seq: int) -> bytes:
    # 8 bytes that no project type uses as fingerprint, the sequence, then padding
    return b"BENCHMSG" + struct.pack(">q", seq) + bytes(PAYLOAD - 16)


def publish_phases(rates, bursts, seconds_per_rate: float, nominal_s: float) -> dict:
    lc = lcm.LCM(URL)
    sent = {}
    time.sleep(1.0)  # let the receivers settle
    for rate in rates:
        ch = f"BENCH_RATE_{rate}"
        n = int(rate * seconds_per_rate)
        t0 = time.perf_counter()
        batch = max(1, rate // 1000)  # send per millisecond, sleep in between: paced, no busy loop
        i = 0
        while i < n:
            for _ in range(min(batch, n - i)):
                lc.publish(ch, _payload(i))
                i += 1
            delay = t0 + i / rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        sent[ch] = n
        time.sleep(1.0)
    for size in bursts:
        ch = f"BENCH_BURST_{size}"
        for i in range(size):
            lc.publish(ch, _payload(i))
        sent[ch] = size
        time.sleep(1.5)
    if nominal_s > 0:
        n_state = int(nominal_s * 333)
        t0 = time.perf_counter()
        counts = {channels.STATE: 0, channels.STATUS: 0, channels.STEP: 0}
        states = [make_state(i).encode() for i in range(min(n_state, 2000))]
        for i in range(n_state):
            lc.publish(channels.STATE, states[i % len(states)][:16] + struct.pack(">q", i)
                       + states[i % len(states)][24:])
            counts[channels.STATE] += 1
            if i % 33 == 0:
                lc.publish(channels.STATUS, make_status(i // 33).encode())
                counts[channels.STATUS] += 1
            if i % 333 == 0:
                lc.publish(channels.STEP, make_step(i // 333).encode())
                counts[channels.STEP] += 1
            delay = t0 + (i + 1) * 0.003 - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        sent.update({"NOMINAL_" + k: v for k, v in counts.items()})
    return sent


# -- the side-by-side loss run -----------------------------------------------------------------

def _count_lcmlog(path: Path) -> dict:
    counts: dict[str, int] = {}
    log = lcm.EventLog(str(path), "r")
    for ev in log:
        counts[ev.channel] = counts.get(ev.channel, 0) + 1
    log.close()
    return counts


def _count_mcap(path: Path) -> dict:
    return {c["topic"]: c["messages"] for c in info(path)["channels"] if c["encoding"] == "lcm"}


def _start_receiver(tool: str, out: Path):
    if tool == "allegro_log":
        return subprocess.Popen([sys.executable, "-m", "allegro_tools.log.cli", "record", "-q", "--lcm-url", URL,
                                 "-o", str(out), "-e", "bench"], stdout=subprocess.DEVNULL)
    return subprocess.Popen([lcm_logger_binary(), "-q", "-f", "-l", URL, str(out)], stdout=subprocess.DEVNULL)


def _run_publisher(rates, bursts, seconds_per_rate: float, nominal_s: float) -> dict:
    """The traffic, from its own process (as a real sender would be); returns sent per channel."""
    pub = subprocess.run([sys.executable, "-c",
                          "import json; from allegro_tools.log.bench import publish_phases; "
                          f"print(json.dumps(publish_phases({rates!r}, {bursts!r}, {seconds_per_rate}, {nominal_s})))"],
                         capture_output=True, text=True, check=True)
    return json.loads(pub.stdout.strip().splitlines()[-1])


def _receive_once(work: Path, tool: str, rates, bursts, seconds_per_rate: float, nominal_s: float):
    """Start one receiver, run the publisher, stop the receiver; (sent, received) per channel."""
    out = work / ("bench.mcap" if tool == "allegro_log" else "bench.lcmlog")
    proc = _start_receiver(tool, out)
    time.sleep(2.0)
    sent = _run_publisher(rates, bursts, seconds_per_rate, nominal_s)
    time.sleep(2.0)  # let it drain its queue
    proc.send_signal(signal.SIGTERM if tool == "allegro_log" else signal.SIGINT)
    proc.wait(120)
    got = _count_mcap(out) if tool == "allegro_log" else _count_lcmlog(out)
    size = out.stat().st_size
    out.unlink()
    return sent, got, size


def loss_run(work: Path, rates, bursts, seconds_per_rate: float, nominal_s: float,
             side_by_side: bool = False) -> dict:
    """received/sent per phase for both recorders. One at a time by default (identical traffic,
    no CPU contention between the two on a small machine); side_by_side runs them together."""
    results = {}
    if side_by_side:
        mcap_path, lcmlog = work / "bench.mcap", work / "bench.lcmlog"
        rec, logger = _start_receiver("allegro_log", mcap_path), _start_receiver("lcm_logger", lcmlog)
        time.sleep(2.0)
        sent = _run_publisher(rates, bursts, seconds_per_rate, nominal_s)
        time.sleep(2.0)
        rec.send_signal(signal.SIGTERM)
        logger.send_signal(signal.SIGINT)
        rec.wait(120)
        logger.wait(60)
        results = {"allegro_log": (sent, _count_mcap(mcap_path), mcap_path.stat().st_size),
                   "lcm_logger": (sent, _count_lcmlog(lcmlog), lcmlog.stat().st_size)}
    else:
        for tool in ("allegro_log", "lcm_logger"):
            results[tool] = _receive_once(work, tool, rates, bursts, seconds_per_rate, nominal_s)
    sent = results["allegro_log"][0]
    rows = []
    for ch, n in sent.items():
        topic = ch.replace("NOMINAL_", "")
        rows.append({"phase": ch, "sent": n, **{tool: r[1].get(topic, 0) / n for tool, r in results.items()}})

    def first_loss(key):
        ok = [r for r in rows if r["phase"].startswith("BENCH_RATE_")]
        lossless = [int(r["phase"].rsplit("_", 1)[1]) for r in ok if r[key] >= 1.0]
        lossy = [int(r["phase"].rsplit("_", 1)[1]) for r in ok if r[key] < 1.0]
        return {"max_lossless_rate_tested": max(lossless, default=0), "first_lossy_rate": min(lossy, default=None)}
    return {"mode": "side by side" if side_by_side else "one at a time", "phases": rows,
            "allegro_log": first_loss("allegro_log"), "lcm_logger": first_loss("lcm_logger"),
            "mcap_bytes": results["allegro_log"][2], "lcmlog_bytes": results["lcm_logger"][2]}


# -- kill -9 and salvage -----------------------------------------------------------------------

def _readable(path: Path, topic: str) -> int:
    if not path.exists():
        return 0
    scan = mcap_scan.Scan(path=path, size=0)
    return sum(len(b.log_time_ns) for _c, b in mcap_scan.iter_blocks(path, [topic], scan))


def salvage_run(work: Path, seconds: float = 6.0, timeout_s: float = 300.0) -> dict:
    """Kill -9 the recorder `seconds` after the nominal traffic reached its file; recover."""
    path = work / "killed.mcap"
    rec = subprocess.Popen([sys.executable, "-m", "allegro_tools.log.cli", "record", "-q", "--lcm-url", URL,
                            "-o", str(path), "-e", "kill9"], stdout=subprocess.DEVNULL)
    pub = subprocess.Popen([sys.executable, "-c",
                            "from allegro_tools.log.bench import publish_phases; "
                            f"publish_phases([], [], 0, {timeout_s})"], stdout=subprocess.DEVNULL)
    t_end = time.monotonic() + timeout_s
    while _readable(path, channels.STATE) == 0 and time.monotonic() < t_end:
        time.sleep(0.2)  # progress wait: the first flushed hand state is on disk
    time.sleep(seconds)
    t_kill_ns = time.time_ns()
    rec.kill()
    rec.wait()
    pub.kill()
    pub.wait()
    res = recover(path)
    run = load_run(res["output"], topics=[channels.STATE], fields=["sequence"])
    if channels.STATE not in run:
        return {"recovered_messages": res["messages"], "recovered_state_messages": 0,
                "state_sequence_contiguous": False, "lost_tail_s": None, "problems": res["problems"]}
    st = run[channels.STATE]
    seq = st["sequence"]
    return {"killed_file_bytes": res["input_bytes"], "recovered_messages": res["messages"],
            "recovered_state_messages": len(st),
            "state_sequence_contiguous": bool((seq == seq[0] + np.arange(len(seq))).all()),
            "lost_tail_s": round((t_kill_ns - int(st.log_time_ns[-1])) / 1e9, 3), "problems": res["problems"]}


# -- replay timing -----------------------------------------------------------------------------

def replay_timing_run(work: Path, seconds: float = 5.0, speed: float = 1.0) -> dict:
    """Replay a 333 Hz recording over udpm; how far each arrival is from its recorded schedule."""

    path = work / "replay_src.mcap"
    write_long_run(path, seconds / 60.0, can=False)
    t_rec = load_run(path, topics=[channels.STATE], fields=["sequence"])[channels.STATE].log_time_ns
    lc = lcm.LCM(URL + "&recv_buf_size=8388608")
    arrivals = []
    lc.subscribe(channels.STATE, lambda ch, d: arrivals.append(time.time_ns())).set_queue_capacity(100000)
    p = subprocess.Popen([sys.executable, "-m", "allegro_tools.log.cli", "replay", str(path), "--speed", str(speed),
                          "--lcm-url", URL], stderr=subprocess.DEVNULL)
    while p.poll() is None:
        lc.handle_timeout(50)
    while lc.handle_timeout(300) > 0:
        pass
    n = min(len(arrivals), len(t_rec))
    if n < 2:
        return {"received": len(arrivals), "sent": len(t_rec)}
    a = np.asarray(arrivals[:n], float)
    want = (t_rec[:n] - t_rec[0]) / speed
    lag_ms = ((a - a[0]) - want) / 1e6          # how late message i arrived, against message 0
    offset = float(np.median(lag_ms))            # a constant start-up delay after the first message
    jitter_ms = np.abs(lag_ms - offset)
    return {"sent": len(t_rec), "received": len(arrivals), "speed": speed,
            "start_offset_ms": round(offset, 3),
            "jitter_median_ms": round(float(np.median(jitter_ms)), 3),
            "jitter_p99_ms": round(float(np.percentile(jitter_ms, 99)), 3),
            "jitter_max_ms": round(float(jitter_ms.max()), 3)}


# -- an hour of data, and the report on it -----------------------------------------------------

def write_long_run(path: Path, minutes: float, can: bool = True, progress=None) -> int:
    """A synthetic recording of `minutes` of hand data as the recorder writes it (same channels)."""

    reg = registry()
    n_cycles = int(minutes * 60 * 333)
    t0 = time.time_ns()
    total = 0
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, chunk_size=4 << 20)
        w.start(profile="", library="allegro-log bench")
        w.add_metadata("run", {"experiment": "long_run"})

        def chan(topic, tname):
            t = reg.for_schema_name(tname)
            sid = w.register_schema(t.name, "lcm", t.schema_text.encode())
            return w.register_channel(topic, "lcm", sid, {"lcm_fingerprint": t.fingerprint_hex, "lcm_type": t.name})
        c_state = chan(channels.STATE, "allegro_lcm.lcmt_allegro_state")
        c_status = chan(channels.STATUS, "allegro_lcm.lcmt_allegro_status")
        c_step = chan(channels.STEP, "allegro_lcm.lcmt_cdscms_step_report")
        c_can = chan("can/can0", "allegro_lcm.lcmt_can_frame")
        js0 = mirrors.joint_state(make_state(0), 0, channels.STATE)
        js = w.register_schema(js0.schema_name, js0.schema_encoding, js0.schema_data)
        c_js = w.register_channel(js0.topic, js0.message_encoding, js)
        templates = [make_state(i) for i in range(50)]
        enc = [m.encode() for m in templates]
        js_msgs = [mirrors.joint_state(m, 0, channels.STATE).encode() for m in templates]
        frame = to_lcm(pycan.Message(timestamp=0, arbitration_id=0x104, is_extended_id=False, data=bytes(8)),
                       allegro_lcm.lcmt_can_frame).encode()
        for i in range(n_cycles):
            t = t0 + i * 3_000_000
            e = enc[i % 50]
            w.add_message(c_state, log_time=t, publish_time=t, data=e[:16] + struct.pack(">q", i) + e[24:])
            w.add_message(c_js, log_time=t, publish_time=t, data=js_msgs[i % 50])
            total += 2
            if can:
                for k in range(8):
                    w.add_message(c_can, log_time=t - 100_000 + k, publish_time=t, data=frame)
                total += 8
            if i % 33 == 0:
                w.add_message(c_status, log_time=t, publish_time=t, data=make_status(i // 33).encode())
                total += 1
            if i % 3330 == 0:
                w.add_message(c_step, log_time=t, publish_time=t, data=make_step(i // 3330).encode())
                total += 1
            if progress is not None and i % 3330 == 0:
                progress(min(3330, n_cycles - i))
        w.finish()
    return total


def report_run(work: Path, minutes: float) -> dict:
    path = work / "long_run.mcap"
    n_cycles = int(minutes * 60 * 333)
    with tqdm(total=n_cycles, unit=" cycles", desc="writing long run", disable=None, file=sys.stderr) as bar:
        total = write_long_run(path, minutes, progress=bar.update)
    t, c = time.perf_counter(), time.process_time()
    s = write_report(path, work / "long_run_report")
    return {"minutes": minutes, "messages": total, "file_bytes": path.stat().st_size,
            "state_messages": s["channels"].get(channels.STATE), "report_seconds": round(time.perf_counter() - t, 2),
            "report_cpu_seconds": round(time.process_time() - c, 2)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="allegro-log-bench", description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer phases and a 10-minute long run")
    ap.add_argument("--seconds-per-rate", type=float, default=2.0)
    ap.add_argument("--long-run-minutes", type=float, default=None, help="default 60 (10 with --quick)")
    ap.add_argument("--skip", action="append", default=[], choices=["loss", "salvage", "replay", "report"])
    ap.add_argument("--side-by-side", action="store_true",
                    help="run both recorders at the same time on one stream (they then compete for CPU)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    rates, bursts = (QUICK_RATES, QUICK_BURSTS) if a.quick else (RATES, BURSTS)
    minutes = a.long_run_minutes or (10.0 if a.quick else 60.0)
    out: dict = {}
    failed: list[str] = []
    in_rig = bool(os.environ.get("ALLEGRO_RIG"))
    with tempfile.TemporaryDirectory(prefix="allegro-log-bench-") as d:
        work = Path(d)
        if "loss" not in a.skip or "salvage" not in a.skip:
            if not in_rig:
                print("allegro-log bench: loss and salvage need udpm in a private network namespace; "
                      "run under `allegro-rig --netns --` (skipped)", file=sys.stderr)
        parts = {"loss": lambda: loss_run(work, rates, bursts, a.seconds_per_rate, nominal_s=10.0,
                                          side_by_side=a.side_by_side),
                 "salvage": lambda: salvage_run(work), "replay": lambda: replay_timing_run(work),
                 "report": lambda: report_run(work, minutes)}
        for name, run_part in parts.items():
            if name in a.skip or (name != "report" and not in_rig):
                continue
            try:
                out[name] = run_part()
            except Exception:  # one broken part must not hide the others' numbers
                traceback.print_exc()
                failed.append(name)
    if a.json:
        print(json.dumps(out, indent=2))
        return 1 if failed else 0
    if "loss" in out:
        print(f"{'phase':<24} {'sent':>8} {'allegro-log':>12} {'lcm-logger':>11}   (received / sent, "
              f"{out['loss']['mode']})")
        for r in out["loss"]["phases"]:
            print(f"{r['phase']:<24} {r['sent']:>8} {r['allegro_log']:>12.4f} {r['lcm_logger']:>11.4f}")
        for k in ("allegro_log", "lcm_logger"):
            v = out["loss"][k]
            print(f"{k}: lossless up to {v['max_lossless_rate_tested']} msg/s tested; "
                  f"first loss at {v['first_lossy_rate'] or 'none of the tested rates'}")
    if "salvage" in out:
        s = out["salvage"]
        print(f"kill -9 under nominal load: recovered {s['recovered_messages']} messages "
              f"({s['recovered_state_messages']} hand states, contiguous: {s['state_sequence_contiguous']}), "
              f"lost the last {s['lost_tail_s']} s")
    if "replay" in out:
        r = out["replay"]
        print(f"replay at speed {r.get('speed')}: {r['received']}/{r['sent']} received; against the recorded "
              f"intervals: jitter median {r.get('jitter_median_ms')} ms, p99 {r.get('jitter_p99_ms')} ms, "
              f"max {r.get('jitter_max_ms')} ms (constant start offset {r.get('start_offset_ms')} ms)")
    if "report" in out:
        r = out["report"]
        print(f"report on {r['minutes']:.0f} min of data ({r['messages']} messages, {r['file_bytes'] / 1e6:.0f} MB): "
              f"{r['report_seconds']} s wall, {r['report_cpu_seconds']} s CPU (wall includes waiting for a shared CPU)")
    for name in failed:
        print(f"{name}: FAILED (see stderr)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
