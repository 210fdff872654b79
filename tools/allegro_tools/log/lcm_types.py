"""The project's LCM types as the recorder and readers see them: fingerprint -> class, .lcm text.

Types are discovered from the lcm-gen'd package `allegro_lcm` at run time, so a type added to
`protocol/lcm/` (e.g. the simulator's ground truth) is recorded decoded after `make build`
without touching this code. The fingerprint is the only thing on the wire that names a type,
and it does not contain the type's name (LCM's type reference, "Fingerprint Computation"), so two types with identical fields
would collide: that is reported, and the first one (alphabetical) wins.
"""
from __future__ import annotations

import dataclasses
import importlib
import math
import os
import pkgutil
import re
import struct
from pathlib import Path

import allegro_lcm

PACKAGE = "allegro_lcm"

# bytes per LCM primitive (LCM's type reference); strings and nested types are variable
PRIMITIVE_SIZE = {"int8_t": 1, "byte": 1, "boolean": 1, "int16_t": 2, "int32_t": 4, "int64_t": 8,
                  "float": 4, "double": 8}

@dataclasses.dataclass(frozen=True)
class LcmType:
    """One lcm-gen'd type: its class, wire fingerprint and schema text."""
    cls: type
    name: str                 # "allegro_lcm.lcmt_allegro_state"
    fingerprint: bytes        # the 8 bytes every encoded message starts with
    schema_text: str          # the .lcm source (or a generated description when it is not found)
    sequence_offset: int | None  # byte offset of an int64 `sequence` field in the encoding, if fixed
    sequence_contiguous: bool    # the .lcm documents `sequence` as "+1 per" message: gaps = loss
    utime_offset: int | None     # byte offset of an int64 `utime` field [us since epoch], if fixed

    @property
    def short_name(self) -> str:
        return self.name.rpartition(".")[2]

    @property
    def fingerprint_hex(self) -> str:
        return self.fingerprint.hex()

    def decode(self, data: bytes):
        return self.cls.decode(data)

    def sequence_of(self, data: bytes) -> int | None:
        """The message's `sequence` field without a full decode (None if the type has none)."""
        off = self.sequence_offset
        if off is None or len(data) < off + 8:
            return None
        return struct.unpack_from(">q", data, off)[0]

    def utime_of(self, data: bytes) -> int | None:
        off = self.utime_offset
        if off is None or len(data) < off + 8:
            return None
        return struct.unpack_from(">q", data, off)[0]


def _fixed_offset(cls, field: str) -> int | None:
    """Offset of an int64 field when every field before it has a fixed size, else None."""
    slots, types, dims = cls.__slots__, cls.__typenames__, cls.__dimensions__
    if field not in slots or types[slots.index(field)] != "int64_t":
        return None
    off = 8  # fingerprint
    for name, typ, dim in zip(slots, types, dims):
        if name == field:
            return off
        if typ not in PRIMITIVE_SIZE or (dim and not all(isinstance(d, int) for d in dim)):
            return None
        n = 1
        for d in dim or ():
            n *= d
        off += PRIMITIVE_SIZE[typ] * n
    return None


def lcm_source_dirs() -> list[Path]:
    """Where the .lcm sources are looked up: $ALLEGRO_LCM_DIR, then the copy of protocol/lcm that
    the allegro_lcm package carries (protocol/tools/make_lcm_python.py), installed or not."""
    dirs = []
    if os.environ.get("ALLEGRO_LCM_DIR"):
        dirs.append(Path(os.environ["ALLEGRO_LCM_DIR"]))
    dirs.append(Path(allegro_lcm.__file__).resolve().parent / "lcm")
    return dirs


def _find_schema_text(short_name: str, cls) -> str:
    pattern = re.compile(r"\bstruct\s+" + re.escape(short_name) + r"\b")
    for d in lcm_source_dirs():
        for p in sorted(d.glob("*.lcm")) if d.is_dir() else ():
            text = p.read_text()
            if pattern.search(text):
                return text
    # Not found (installed without the sources): describe the layout so the file stays readable.
    lines = [f"package {PACKAGE};", "// generated from the Python class; .lcm source not found",
             f"struct {short_name}", "{"]
    for name, typ, dim in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        lines.append(f"  {typ} {name}{''.join(f'[{d}]' for d in dim or ())};")
    return "\n".join(lines + ["}"]) + "\n"


# Only a sequence documented as "+1 per ..." (state: per cycle, status: per message) is checked for
# gaps; setpoint and control sequences are merely increasing, so a jump there is not a loss.
_CONTIGUOUS = re.compile(r"int64_t\s+sequence\s*;\s*//[^\n]*\+1 per")


class Registry:
    """All types of the `allegro_lcm` package, looked up by fingerprint or by name."""

    def __init__(self, package: str = PACKAGE):
        self.by_fingerprint: dict[bytes, LcmType] = {}
        self.by_name: dict[str, LcmType] = {}
        self.collisions: list[tuple[str, str]] = []
        try:
            pkg = importlib.import_module(package)
        except ImportError:
            return  # no generated types: everything is recorded raw
        names = sorted(n for n in dir(pkg) if not n.startswith("_"))
        if hasattr(pkg, "__path__"):
            names = sorted(set(names) | {m.name for m in pkgutil.iter_modules(pkg.__path__)})
        for short in names:
            cls = getattr(pkg, short, None)
            if cls is None:
                try:
                    cls = getattr(importlib.import_module(f"{package}.{short}"), short)
                except (ImportError, AttributeError):
                    continue
            if not isinstance(cls, type) or not hasattr(cls, "_get_packed_fingerprint"):
                continue
            t = LcmType(cls=cls, name=f"{package}.{short}", fingerprint=cls._get_packed_fingerprint(),
                        schema_text=_find_schema_text(short, cls),
                        sequence_offset=_fixed_offset(cls, "sequence"),
                        sequence_contiguous=False,
                        utime_offset=_fixed_offset(cls, "utime"))
            t = dataclasses.replace(t, sequence_contiguous=t.sequence_offset is not None
                                    and _CONTIGUOUS.search(t.schema_text) is not None)
            if t.fingerprint in self.by_fingerprint:
                self.collisions.append((self.by_fingerprint[t.fingerprint].name, t.name))
                continue
            self.by_fingerprint[t.fingerprint] = t
            self.by_name[t.name] = t

    def identify(self, data: bytes) -> LcmType | None:
        return self.by_fingerprint.get(bytes(data[:8]))

    def for_schema_name(self, name: str) -> LcmType | None:
        return self.by_name.get(name)


_DEFAULT: Registry | None = None


def registry() -> Registry:
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = Registry()
    return _DEFAULT


def to_jsonable(msg) -> dict:
    """A decoded lcm-gen object as plain JSON types (tuples -> lists, bytes -> list of ints)."""
    out = {}
    for name in msg.__slots__:
        out[name] = _jsonable(getattr(msg, name))
    return out


def _jsonable(v):
    if isinstance(v, (bytes, bytearray)):
        return list(v)
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if hasattr(v, "__slots__") and hasattr(v, "encode"):
        return to_jsonable(v)
    if isinstance(v, float) and not math.isfinite(v):
        return None  # NaN and inf are not JSON
    return v


_JSON_TYPE = {"int8_t": "integer", "int16_t": "integer", "int32_t": "integer", "int64_t": "integer",
              "byte": "integer", "float": "number", "double": "number", "boolean": "boolean",
              "string": "string"}


def json_schema(t: LcmType) -> dict:
    """A JSON Schema of `to_jsonable(decoded message)`, for the Foxglove-decodable mirror: every
    field required, no others; fixed-size arrays with their length."""
    props = {}
    for name, typ, dim in zip(t.cls.__slots__, t.cls.__typenames__, t.cls.__dimensions__):
        s = {"type": _JSON_TYPE.get(typ, "object")}
        if typ in ("float", "double"):
            s = {"type": ["number", "null"]}
        elif typ == "byte":
            s = {"type": "integer", "minimum": 0, "maximum": 255}
        for d in reversed(dim or ()):
            s = {"type": "array", "items": s}
            if isinstance(d, int):
                s.update(minItems=d, maxItems=d)
        props[name] = s
    return {"title": t.name, "type": "object", "properties": props, "required": list(props),
            "additionalProperties": False}
