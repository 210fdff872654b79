"""protocol/vectors/lcm_examples.json against freshly lcm-gen'd types: a changed LCM type (fields,
order, types, constants) fails here until make_lcm_vectors.py is re-run and committed with it."""

from __future__ import annotations

import importlib as il
import importlib.util
import json
import math

import pytest

from .vectors import ROOT

SCRIPT = ROOT / "protocol" / "tools" / "make_lcm_vectors.py"
EXAMPLES = json.loads((ROOT / "protocol" / "vectors" / "lcm_examples.json").read_text())
BY_FILE = {e["lcm_file"]: e for e in EXAMPLES["types"]}
LCM_FILES = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "protocol" / "lcm").glob("*.lcm"))
HINT = "run `.venv/bin/python protocol/tools/make_lcm_vectors.py` and commit lcm_examples.json with the .lcm change"


def _load_script():
    spec = importlib.util.spec_from_file_location("make_lcm_vectors", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def types(tmp_path_factory):
    gen = _load_script()
    out = tmp_path_factory.mktemp("lcm_py")
    gen.generate_python(out)
    return gen.load_types(out)


def _from_json(v):
    if isinstance(v, dict) and set(v) == {"hex"}:
        return bytes.fromhex(v["hex"])
    if isinstance(v, list):
        return [_from_json(x) for x in v]
    return v


def _same(a, b) -> bool:
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) or isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


def test_format():
    assert EXAMPLES["format"] == "allegro-lcm-examples/1"


@pytest.mark.parametrize("lcm_file", LCM_FILES)
def test_every_type_has_an_example(lcm_file):
    assert lcm_file in BY_FILE, f"no encoded example for {lcm_file}: {HINT}"


@pytest.mark.parametrize("lcm_file", sorted(BY_FILE))
def test_example_matches_type(lcm_file, types):
    entry = BY_FILE[lcm_file]
    name = entry["type"].split(".")[-1]
    assert name in types, f"{lcm_file} is gone or renamed: {HINT}"
    cls = types[name]
    assert cls._get_packed_fingerprint().hex() == entry["fingerprint"], f"fingerprint of {name} changed: {HINT}"
    assert list(entry["fields"]) == list(cls.__slots__), f"fields of {name} changed: {HINT}"
    msg = cls()
    for slot, value in entry["fields"].items():
        setattr(msg, slot, _from_json(value))
    assert msg.encode().hex() == entry["encoded"], f"encoding of {name} changed: {HINT}"
    back = cls.decode(bytes.fromhex(entry["encoded"]))
    for slot, value in entry["fields"].items():
        got = getattr(back, slot)
        assert _same(list(got) if isinstance(got, tuple) else got, _from_json(value)), slot
    for const, value in entry["constants"].items():
        assert getattr(cls, const) == value, f"constant {name}.{const} changed: {HINT}"


@pytest.mark.parametrize("lcm_file", LCM_FILES)
def test_constants_match_lcm_file(lcm_file):
    if lcm_file not in BY_FILE:
        pytest.fail(f"no example for {lcm_file}: {HINT}")
    gen = _load_script()
    assert gen.constants(ROOT / lcm_file) == BY_FILE[lcm_file]["constants"], HINT


def test_installed_types_match(types):
    """The types the apps import (protocol/python/allegro_lcm, protocol/tools/make_lcm_python.py) agree with the examples."""
    pytest.importorskip("allegro_lcm")

    for entry in EXAMPLES["types"]:
        module_name, _, name = entry["type"].rpartition(".")
        try:
            cls = getattr(il.import_module(f"{module_name}.{name}"), name)
        except ImportError:
            pytest.fail(f"{entry['type']} not importable: run `make build`")
        assert cls._get_packed_fingerprint().hex() == entry["fingerprint"], "protocol/python/allegro_lcm is stale: run `make build`"
