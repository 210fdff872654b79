"""The committed Foxglove layout is what foxglove_layout.py builds, and every message path in it
names a topic and field the recorder's mirrors really carry."""
from __future__ import annotations

import json
import re
import subprocess
import sys

from allegro_tools.log import foxglove_layout, mirrors
from allegro_tools.log.sample_messages import make_state, make_status, make_step, make_truth
from allegro_protocol import channels


def _paths(node, out):
    if isinstance(node, dict):
        for k, v in node.items():
            if k in ("value", "topicPath") and isinstance(v, str) and v.startswith("/"):
                out.append(v)
            elif k == "topics" and isinstance(v, dict):
                out.extend(v)
            else:
                _paths(v, out)
    elif isinstance(node, list):
        for x in node:
            _paths(x, out)
    return out


def test_layout_file_is_current():
    r = subprocess.run([sys.executable, "-m", "allegro_tools.log.foxglove_layout", "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_every_path_of_the_layout_is_in_the_mirrors():
    produced = {}
    for type_name, msg, channel in (("lcmt_allegro_state", make_state(1), channels.STATE),
                                    ("lcmt_cdscms_step_report", make_step(1), channels.STEP),
                                    ("lcmt_allegro_status", make_status(1), channels.STATUS),
                                    ("lcmt_sim_ground_truth", make_truth(1), channels.SIM_TRUTH)):
        for m in mirrors.mirrors_for(type_name, msg, 0, channel):
            produced[m.topic] = m.message if m.schema_encoding == "jsonschema" else None
    for m in [*mirrors.hand_view(make_state(1), 0, channels.STATE), mirrors.hand_model(0, channels.STATE)]:
        produced[m.topic] = None
    paths = _paths(json.loads(foxglove_layout.LAYOUT_PATH.read_text()), [])
    assert len(paths) >= 10
    for p in paths:
        topic = next((t for t in sorted(produced, key=len, reverse=True) if p == t or p.startswith(t + ".")), None)
        assert topic is not None, f"{p}: no mirror topic"
        if p != topic and produced[topic] is not None:
            field, index = re.fullmatch(r"([a-z0-9_]+)(?:\[(\d+)\])?", p[len(topic) + 1:]).groups()
            assert field in produced[topic], p
            if index is not None:
                assert int(index) < len(produced[topic][field]), p
