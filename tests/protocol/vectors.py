"""Load protocol/vectors/*.json for the protocol tests (shared with firmware/test/can_codec_test.cc)."""

from __future__ import annotations

import json
import math
from pathlib import Path

from allegro_protocol import messages
from allegro_protocol.frame import Frame

ROOT = Path(__file__).resolve().parents[2]
VECTOR_DIR = ROOT / "protocol" / "vectors"
FORMAT = "allegro-v4-can-vectors/1"

CLASSES = {cls.name: cls for cls in messages.ALL_MESSAGES}


def load(name: str) -> dict:
    doc = json.loads((VECTOR_DIR / name).read_text())
    assert doc["format"] == FORMAT, name
    return doc


def num(x: object) -> float:
    """JSON number, or "nan"/"inf"/"-inf"."""
    return float(x)  # float("nan") etc. accept the strings


def frame_of(j: dict) -> Frame:
    data = bytes.fromhex(j["data"])
    return Frame(int(j["id"], 16), j["dlc"], data, is_remote=j["rtr"], is_extended=j["extended"])


def message_of(v: dict) -> messages.Message:
    fields = dict(v["fields"])
    for key in ("pwm", "counts", "quat_raw", "temperature_c"):
        if key in fields:
            fields[key] = tuple(fields[key])
    return CLASSES[v["message"]](device_id=v["device_id"], **fields)


MESSAGES = load("can_messages.json")["vectors"]
HELPERS = load("can_encode_helpers.json")
INVALID = load("can_invalid.json")


def ids(vectors: list[dict]) -> list[str]:
    return [v["name"] for v in vectors]


def isclose_exact(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))
