"""The GLB writer: round trip, the z-up/y-up convention, and the Khronos glTF validator on every hand mesh."""
from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from allegro_tools.log import glb, hand_scene

VALIDATOR_DIR = Path(__file__).resolve().parents[2] / "tools" / "foxglove-schemas"   # npm gltf-validator (make setup)


def test_round_trip_keeps_vertices_and_faces():
    rng = np.random.default_rng(3)
    v = rng.uniform(-0.05, 0.05, (70_000, 3))       # above 65535 vertices: 32-bit indices
    f = rng.integers(0, len(v), (1000, 3))
    v2, f2, doc = glb.read_mesh_glb(glb.mesh_glb(v, f, (0.2, 0.3, 0.4, 1.0)))
    np.testing.assert_allclose(v2, v, atol=1e-8)     # float32 of centimetre-scale coordinates
    np.testing.assert_array_equal(f2, f)
    assert doc["accessors"][1]["componentType"] == 5125
    assert doc["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] == [0.2, 0.3, 0.4, 1.0]
    small = glb.read_mesh_glb(glb.mesh_glb(v[:3], [[0, 1, 2]]))[2]
    assert small["accessors"][1]["componentType"] == 5123


def test_z_up_is_written_as_gltf_y_up():
    _v, _f, doc = glb.read_mesh_glb(glb.mesh_glb([[0, 0, 1.0], [1.0, 0, 0], [0, 1.0, 0]], [[0, 1, 2]]))
    # glTF's accessor bounds are in its own axes: +z of the frame is glTF's +y, +y of the frame is glTF's -z
    assert doc["accessors"][0]["max"] == [1.0, 1.0, 0.0] and doc["accessors"][0]["min"] == [0.0, 0.0, -1.0]


@pytest.mark.parametrize("v, f", [([[0, 0, float("nan")]] * 3, [[0, 1, 2]]), ([[0, 0, 0]] * 3, [[0, 1, 3]]),
                                  (np.zeros((0, 3)), [[0, 1, 2]]), ([[0, 0, 0]] * 3, [[0, 1]])])
def test_bad_meshes_are_refused(v, f):
    with pytest.raises(ValueError):
        glb.mesh_glb(v, f)


def test_every_hand_mesh_passes_the_khronos_validator(tmp_path):
    if shutil.which("node") is None or not (VALIDATOR_DIR / "node_modules" / "gltf-validator").is_dir():
        pytest.fail("node or gltf-validator missing: `make setup` installs them (tools/foxglove-schemas)")
    files = []
    for i, (body, _p, _q, _rgba, data) in enumerate(hand_scene.hand_scene().visuals):
        files.append(str(tmp_path / f"{i}_{body}.glb"))
        Path(files[-1]).write_bytes(data)
    script = ('const v=require("gltf-validator"),fs=require("fs");Promise.all(process.argv.slice(1).map(f=>'
              'v.validateBytes(new Uint8Array(fs.readFileSync(f))).then(r=>[f,r.issues])))'
              '.then(x=>process.stdout.write(JSON.stringify(x)))')
    out = subprocess.run(["node", "-e", script, *files], cwd=VALIDATOR_DIR, check=True, capture_output=True, text=True)
    reports = json.loads(out.stdout)
    assert len(reports) == len(files) == 21
    for f, issues in reports:
        assert issues["numErrors"] == issues["numWarnings"] == 0, (f, issues["messages"][:3])
