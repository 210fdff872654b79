"""The benchmark's synthetic long run is what the recorder would write (so its timing means something)."""
from __future__ import annotations

import struct

from allegro_protocol import channels
from allegro_tools.log import bench, info
from allegro_tools.log.load import load_run


def test_synthetic_long_run_is_a_valid_recording(tmp_path):
    p = tmp_path / "long.mcap"
    total = bench.write_long_run(p, minutes=0.05)   # 3 s of hand data
    d = info.info(p)
    assert d["complete"] and d["messages"] == total
    ch = {c["topic"]: c for c in d["channels"]}
    assert ch[channels.STATE]["messages"] == 999 and ch[channels.STATE]["sequence_lost"] == 0
    assert ch["can/can0"]["messages"] == 8 * 999
    assert ch["/viz/ALLEGRO_STATE/joint_states"]["messages"] == 999
    run = load_run(p, types={"lcmt_can_frame"})
    assert set(run.channels) == {"can/can0"} and run["can/can0"]["can_id"][0] == 0x104


def test_payload_carries_its_sequence():
    assert struct.unpack(">q", bench._payload(12345)[8:16])[0] == 12345
    assert len(bench._payload(0)) == bench.PAYLOAD
