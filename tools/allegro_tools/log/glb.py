"""A triangle mesh as a binary glTF 2.0 file (GLB): what Foxglove's ModelPrimitive embeds.

glTF is +y up; the project's frames (and Foxglove's) are +z up, and Foxglove turns every glTF
scene by +90 deg about x on loading it. So a vertex (x, y, z) of a +z-up frame is written as
(x, z, -y): it then appears where it belongs, whatever the panel's mesh-up-axis setting (which
applies to STL and OBJ only). No normals are written: glTF viewers shade such a mesh flat
(glTF 2.0, 3.7.2.1), which is what a CAD mesh of flat facets wants anyway.
"""
from __future__ import annotations

import json
import struct

import numpy as np

MEDIA_TYPE = "model/gltf-binary"
_MAGIC, _VERSION = 0x46546C67, 2           # "glTF"
_JSON, _BIN = 0x4E4F534A, 0x004E4942        # chunk types "JSON", "BIN\0"
_FLOAT, _USHORT, _UINT = 5126, 5123, 5125  # accessor component types
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_TRIANGLES = 4


def z_up_to_gltf(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, float)
    return np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1)


def gltf_to_z_up(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, float)
    return np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)


def mesh_glb(vertices_m, faces, rgba=(0.5, 0.5, 0.5, 1.0)) -> bytes:
    """GLB of one mesh: vertices (n x 3, metres, +z-up frame), faces (m x 3 vertex indices), one
    colour (an unlit-metal, fully rough material)."""
    v = np.asarray(vertices_m, float)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0 or not np.all(np.isfinite(v)):
        raise ValueError(f"vertices must be a non-empty finite n x 3 array, got shape {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0 or f.min() < 0 or f.max() >= len(v):
        raise ValueError(f"faces must be m x 3 indices into {len(v)} vertices")
    pos = z_up_to_gltf(v).astype("<f4")
    small = len(v) <= 0xFFFF
    idx = f.astype("<u2" if small else "<u4").ravel()
    pos_b, idx_b = pos.tobytes(), idx.tobytes()
    idx_b += b"\0" * (-len(idx_b) % 4)
    doc = {
        "asset": {"version": "2.0", "generator": "allegro-cdscms"},
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0,
                                    "mode": _TRIANGLES}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [float(c) for c in rgba],
                                                "metallicFactor": 0.0, "roughnessFactor": 1.0},
                       **({"alphaMode": "BLEND"} if rgba[3] < 1 else {})}],
        "buffers": [{"byteLength": len(pos_b) + len(idx_b)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(pos_b), "target": _ARRAY_BUFFER},
                        {"buffer": 0, "byteOffset": len(pos_b), "byteLength": idx.nbytes,
                         "target": _ELEMENT_ARRAY_BUFFER}],
        "accessors": [{"bufferView": 0, "componentType": _FLOAT, "count": len(pos), "type": "VEC3",
                       "min": pos.min(axis=0).tolist(), "max": pos.max(axis=0).tolist()},
                      {"bufferView": 1, "componentType": _USHORT if small else _UINT, "count": len(idx),
                       "type": "SCALAR"}],
    }
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    binary = pos_b + idx_b
    total = 12 + 8 + len(js) + 8 + len(binary)
    return (struct.pack("<III", _MAGIC, _VERSION, total) + struct.pack("<II", len(js), _JSON) + js
            + struct.pack("<II", len(binary), _BIN) + binary)


def read_mesh_glb(data: bytes) -> tuple[np.ndarray, np.ndarray, dict]:
    """(vertices in the +z-up frame, faces, the glTF JSON) of a GLB written by mesh_glb."""
    magic, version, total = struct.unpack_from("<III", data, 0)
    if magic != _MAGIC or version != _VERSION or total != len(data):
        raise ValueError("not a glTF 2.0 binary of the stated length")
    jlen, jtype = struct.unpack_from("<II", data, 12)
    doc = json.loads(data[20:20 + jlen])
    blen, btype = struct.unpack_from("<II", data, 20 + jlen)
    if jtype != _JSON or btype != _BIN:
        raise ValueError("GLB chunks are not JSON then BIN")
    binary = data[28 + jlen:28 + jlen + blen]
    prim = doc["meshes"][0]["primitives"][0]

    def accessor(i, dtype, width):
        a = doc["accessors"][i]
        bv = doc["bufferViews"][a["bufferView"]]
        arr = np.frombuffer(binary, dtype=dtype, count=a["count"] * width, offset=bv["byteOffset"])
        return arr.reshape(-1, width) if width > 1 else arr
    v = accessor(prim["attributes"]["POSITION"], "<f4", 3)
    ia = doc["accessors"][prim["indices"]]
    idx = accessor(prim["indices"], "<u2" if ia["componentType"] == _USHORT else "<u4", 1)
    return gltf_to_z_up(v), idx.reshape(-1, 3).astype(np.int64), doc
