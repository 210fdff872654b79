"""Columnar decoding of many LCM messages of one type at once: (n, L) bytes -> one array per field.

Decoding an hour of 333 Hz hand state with lcm-gen's per-message `decode` takes tens of seconds;
reading each field as a big-endian numpy column of an (n, L) byte matrix takes well under one.
It works because messages of one type and one length almost always share one layout (same array
counts, same string lengths). The layout is taken from the first row, every row is checked
against it (count fields and string length prefixes), and rows that differ are decoded one by
one with lcm-gen's own decoder, so the result is always what `decode` would give.
"""
from __future__ import annotations

import numpy as np

from .lcm_types import PRIMITIVE_SIZE

_NP = {"int8_t": ">i1", "byte": "u1", "boolean": "u1", "int16_t": ">i2", "int32_t": ">i4",
       "int64_t": ">i8", "float": ">f4", "double": ">f8"}


def _layout(cls, first):
    """[(field, offset, numpy dtype or 'string', shape)] for the layout of decoded message `first`,
    plus [(offset, width, expected bytes)] that every row must match; None if not columnar."""
    off, fields, checks = 8, [], []
    for name, typ, dims in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        shape = []
        for d in dims or ():
            shape.append(d if isinstance(d, int) else int(getattr(first, d)))
        if typ == "string":
            if shape:
                return None
            raw = getattr(first, name).encode("utf-8")
            n = len(raw) + 1
            checks.append((off, 4, n.to_bytes(4, "big")))
            fields.append((name, off, "string", (n,)))
            off += 4 + n
        elif typ in PRIMITIVE_SIZE:
            count = int(np.prod(shape)) if shape else 1
            fields.append((name, off, "bool" if typ == "boolean" else _NP[typ], tuple(shape)))
            if typ in ("int8_t", "int16_t", "int32_t", "int64_t") and not shape and any(
                    name in (dd for dd in (d2 or ()) if isinstance(dd, str)) for d2 in cls.__dimensions__):
                size = PRIMITIVE_SIZE[typ]
                checks.append((off, size, np.array(getattr(first, name), dtype=_NP[typ]).tobytes()))
            off += PRIMITIVE_SIZE[typ] * count
        else:
            return None  # nested LCM type: per-message decode
    return fields, checks, off


def _slow(cls, rows, names):
    out = {n: [] for n in names}
    for r in rows:
        m = cls.decode(bytes(r))
        for n in names:
            out[n].append(getattr(m, n))
    return {n: np.asarray(v) if v and not isinstance(v[0], str) else np.asarray(v, dtype=object)
            for n, v in out.items()}


def decode_columns(cls, mat: np.ndarray, fields=None) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Columns of the (n, L) uint8 matrix `mat` of encoded `cls` messages.

    Returns ({field: array with one row per message}, ok) where `ok` marks the rows that decoded;
    a row that does not decode (wrong fingerprint, corrupt) is left out of the columns.
    Numeric fields come out in native byte order; strings as object arrays.
    """
    names = [n for n in cls.__slots__ if fields is None or n in fields]
    n = mat.shape[0]
    if n == 0:
        return {k: np.zeros(0) for k in names}, np.zeros(0, bool)
    fp = np.frombuffer(cls._get_packed_fingerprint(), np.uint8)
    ok = np.all(mat[:, :8] == fp, axis=1) if mat.shape[1] >= 8 else np.zeros(n, bool)
    first_i = int(np.argmax(ok)) if ok.any() else -1
    lay = None
    if first_i >= 0:
        try:
            first = cls.decode(bytes(mat[first_i]))
            lay = _layout(cls, first)
        except Exception:  # lcm-gen raises ValueError / struct.error on bad bytes
            ok[first_i] = False
    if lay is None or lay[2] != mat.shape[1]:
        good = []
        for i in np.nonzero(ok)[0]:
            try:
                cls.decode(bytes(mat[i]))
                good.append(i)
            except Exception:
                ok[i] = False
        return _slow(cls, mat[good], names), ok
    fields_l, checks, _ = lay
    same = ok.copy()
    for o, w, expect in checks:
        same &= np.all(mat[:, o:o + w] == np.frombuffer(expect, np.uint8), axis=1)
    cols = {}
    fast = mat[same]
    for name, o, dt, shape in fields_l:
        if name not in names:
            continue
        if dt == "string":
            width = shape[0] - 1
            cols[name] = np.array([bytes(r[o + 4:o + 4 + width]).decode("utf-8", "replace") for r in fast],
                                  dtype=object)
            continue
        raw_dt = "u1" if dt == "bool" else dt
        width = np.dtype(raw_dt).itemsize * (int(np.prod(shape)) if shape else 1)
        col = np.ascontiguousarray(fast[:, o:o + width]).view(raw_dt).reshape((len(fast),) + shape)
        cols[name] = col.astype(bool) if dt == "bool" else col.astype(np.dtype(raw_dt).newbyteorder("="))
    other = np.nonzero(ok & ~same)[0]
    if len(other):  # rows with another layout: exact per-row decode, merged back in row order
        good = []
        for i in other:
            try:
                cls.decode(bytes(mat[i]))
                good.append(i)
            except Exception:
                ok[i] = False
        slow = _slow(cls, mat[good], names)
        idx_fast, idx_slow = np.nonzero(same)[0], np.asarray(good, dtype=np.int64)
        order = np.argsort(np.concatenate([idx_fast, idx_slow]), kind="stable")
        merged = {}
        for k in names:
            a, b = cols[k], slow[k]
            if a.dtype == object or b.dtype == object or a.shape[1:] != b.shape[1:]:
                merged[k] = np.array(list(a) + list(b), dtype=object)[order]
            else:
                merged[k] = np.concatenate([a, b.astype(a.dtype)])[order]
        cols = merged
    return cols, ok

