#!/usr/bin/env python3
"""Write protocol/vectors/lcm_examples.json: one encoded example of every protocol/lcm/*.lcm type.

For each type the file holds its fingerprint, its constants, deterministic example field values
(every field set, variable-length arrays non-empty, negative and 64-bit values) and the exact
bytes `encode()` gives. tests/protocol/test_lcm_vectors.py regenerates the Python types with
lcm-gen and checks all of that, so any change of an LCM type - a field added, renamed, retyped
or reordered, a constant changed - fails a test until this script is run again and the new
examples are committed together with the type (a visible, reviewable wire change).

    .venv/bin/python protocol/tools/make_lcm_vectors.py          # rewrite the file
    .venv/bin/python protocol/tools/make_lcm_vectors.py --check  # exit 1 if it is stale
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

PROTOCOL_DIR = Path(__file__).resolve().parents[1]
LCM_DIR = PROTOCOL_DIR / "lcm"
OUT = PROTOCOL_DIR / "vectors" / "lcm_examples.json"
FORMAT = "allegro-lcm-examples/1"
PACKAGE = "allegro_lcm"

_CONST_RE = re.compile(r"^\s*const\s+(\w+)\s+(\w+)\s*=\s*([^;]+);", re.MULTILINE)
_INT_RANGES = {"int8_t": (-128, 127), "int16_t": (-32768, 32767), "int32_t": (-(2**31), 2**31 - 1),
               "int64_t": (-(2**63), 2**63 - 1), "byte": (0, 255)}


def lcm_gen() -> str:
    """Path of lcm-gen: the venv's (beside this Python), else PATH."""
    beside = Path(sys.executable).parent / "lcm-gen"
    found = str(beside) if beside.exists() else shutil.which("lcm-gen")
    if not found:
        raise SystemExit("make_lcm_vectors: lcm-gen not found (run `make setup`)")
    return found


def lcm_files(lcm_dir: Path = LCM_DIR) -> list[Path]:
    return sorted(lcm_dir.glob("*.lcm"))


def generate_python(out_dir: Path, lcm_dir: Path = LCM_DIR) -> None:
    """lcm-gen the Python types of every .lcm file into ``out_dir`` (package allegro_lcm)."""
    subprocess.run([lcm_gen(), "--python", "--ppath", str(out_dir), *map(str, lcm_files(lcm_dir))], check=True)


def load_types(py_dir: Path) -> dict[str, type]:
    """Type name -> generated class, loaded from ``py_dir`` under a private module name, so that
    an ``allegro_lcm`` the process already imported (protocol/python/allegro_lcm) is left alone."""
    types = {}
    for path in sorted((py_dir / PACKAGE).glob("lcmt_*.py")):
        spec = importlib.util.spec_from_file_location(f"_lcm_examples_{path.stem}", path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        types[path.stem] = getattr(module, path.stem)
    return types


def constants(lcm_file: Path) -> dict[str, object]:
    """The ``const`` declarations of an .lcm file, evaluated (ints and floats)."""
    out: dict[str, object] = {}
    for _type, name, value in _CONST_RE.findall(lcm_file.read_text()):
        text = value.strip()
        out[name] = float(text) if any(c in text for c in ".eE") and not text.lower().startswith("0x") else int(text, 0)
    return out


def _scalar(typename: str, i: int, k: int) -> object:
    """Deterministic example value of element ``k`` of field ``i``: exactly representable, varied sign."""
    sign = -1 if (i + k) % 2 else 1
    if typename == "double":
        return sign * (i + 0.125 + 0.5 * k)
    if typename == "float":
        return sign * (i + 0.5 + k)  # exact in float32
    if typename == "boolean":
        return (i + k) % 2 == 0
    if typename == "string":
        return f"example {i}.{k}"
    lo, hi = _INT_RANGES[typename]
    if typename == "int64_t":
        return sign * (1_700_000_000_123_456 + 1000 * i + k)  # needs all 64 bits' worth of range
    if typename == "byte":
        return (37 * i + 11 * k) % 256
    span = min(hi, 100 if typename == "int8_t" else 30000)
    return sign * ((97 * i + 13 * k + 1) % span)


def example(cls: type) -> object:
    """An instance of generated LCM class ``cls`` with every field set."""
    msg = cls()
    slots, typenames, dims = cls.__slots__, cls.__typenames__, cls.__dimensions__
    size_fields = {d for dd in dims if dd for d in dd if isinstance(d, str)}
    values: dict[str, object] = {}
    for i, (slot, tname) in enumerate(zip(slots, typenames)):  # sizes first: arrays refer to them
        if slot in size_fields:
            values[slot] = 16 if slot == "num_joints" else 3
    for i, (slot, tname, dd) in enumerate(zip(slots, typenames, dims)):
        if slot in size_fields:
            continue
        if not dd:
            values[slot] = _scalar(tname, i, 0)
            continue
        shape = [values[d] if isinstance(d, str) else d for d in dd]

        def build(level: int, offset: int, i: int = i, tname: str = tname, shape: list = shape) -> object:
            n = shape[level]
            if level == len(shape) - 1:
                items = [_scalar(tname, i, offset + k) for k in range(n)]
                return bytes(items) if tname == "byte" else items
            return [build(level + 1, (offset + k) * 10, i, tname, shape) for k in range(n)]

        values[slot] = build(0, 0)
    for slot, value in values.items():
        setattr(msg, slot, value)
    return msg


def fields_json(msg: object) -> dict[str, object]:
    def conv(v: object) -> object:
        if isinstance(v, (bytes, bytearray)):
            return {"hex": bytes(v).hex()}
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        return v

    return {slot: conv(getattr(msg, slot)) for slot in type(msg).__slots__}


def build(py_dir: Path, lcm_dir: Path = LCM_DIR) -> dict:
    types = load_types(py_dir)
    entries = []
    for lcm_file in lcm_files(lcm_dir):
        name = lcm_file.stem
        if name not in types:
            raise SystemExit(f"make_lcm_vectors: {lcm_file} does not define struct {name} (file name = type name)")
        cls = types[name]
        msg = example(cls)
        encoded = msg.encode()
        entries.append({
            "type": f"{PACKAGE}.{name}",
            "lcm_file": f"protocol/lcm/{lcm_file.name}",
            "fingerprint": cls._get_packed_fingerprint().hex(),
            "constants": constants(lcm_file),
            "fields": fields_json(msg),
            "encoded": encoded.hex(),
        })
    return {
        "format": FORMAT,
        "generated_by": "protocol/tools/make_lcm_vectors.py",
        "note": "encoded = the LCM encoding (8-byte fingerprint + fields); byte arrays as {\"hex\": ...}",
        "types": entries,
    }


def render(doc: dict) -> str:
    return json.dumps(doc, indent=1) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="do not write; exit 1 if the committed file differs")
    parser.add_argument("--out", type=Path, default=OUT, help="output file (default: %(default)s)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="lcm_vectors_") as tmp:
        generate_python(Path(tmp))
        text = render(build(Path(tmp)))
    if args.check:
        if not args.out.exists() or args.out.read_text() != text:
            print(f"stale: {args.out} (run protocol/tools/make_lcm_vectors.py and commit it with the .lcm change)", file=sys.stderr)
            return 1
        return 0
    args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
