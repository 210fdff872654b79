"""Protobuf mirrors (foxglove-sdk types) as Foxglove's JSON form, for `cat` and for checking them
against the JSON Schemas of @foxglove/schemas.

The protobuf is decoded with the schema embedded in the file (mcap-protobuf-support), then
written the way Foxglove's JSON schemas define the same message: every field present, times
and durations as {sec, nsec}, enums as integers, bytes as base64. (Protobuf's own JSON mapping
differs: camelCase names, RFC 3339 times, defaults left out.)
"""
from __future__ import annotations

import base64

from google.protobuf.descriptor import FieldDescriptor
from mcap_protobuf.decoder import DecoderFactory

_TIME_TYPES = {"google.protobuf.Timestamp": ("seconds", "nanos"), "google.protobuf.Duration": ("seconds", "nanos")}


def decoder(schema, message_encoding: str = "protobuf"):
    """A function bytes -> protobuf message for one MCAP schema, or None for another encoding."""
    return DecoderFactory().decoder_for(message_encoding, schema)


def to_foxglove_json(msg) -> dict:
    """A decoded protobuf message in Foxglove's JSON form."""
    full = msg.DESCRIPTOR.full_name
    if full in _TIME_TYPES:
        s, n = _TIME_TYPES[full]
        return {"sec": getattr(msg, s), "nsec": getattr(msg, n)}
    out = {}
    for f in msg.DESCRIPTOR.fields:
        v = getattr(msg, f.name)
        if f.is_repeated:
            out[f.name] = [_value(f, x) for x in v]
        else:
            out[f.name] = _value(f, v)
    return out


def _value(f, v):
    if f.type == FieldDescriptor.TYPE_MESSAGE:
        return to_foxglove_json(v)
    if f.type == FieldDescriptor.TYPE_BYTES:
        return base64.b64encode(v).decode()
    return v
