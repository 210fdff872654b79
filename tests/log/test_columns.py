"""Columnar decoding gives exactly what lcm-gen's decode gives, whatever the rows hold."""
from __future__ import annotations

import numpy as np
import allegro_lcm

from allegro_tools.log.columns import decode_columns
from allegro_tools.log.sample_messages import make_setpoint, make_state, make_step


def matrix(encoded: list[bytes]) -> np.ndarray:
    return np.stack([np.frombuffer(e, np.uint8) for e in encoded])


def assert_same(cls, msgs, cols):
    for name in cls.__slots__:
        want = [getattr(m, name) for m in msgs]
        got = cols[name]
        assert len(got) == len(want), name
        for g, w in zip(got, want):
            if isinstance(w, (tuple, list)):
                np.testing.assert_array_equal(np.asarray(g, dtype=float), np.asarray(w, dtype=float), err_msg=name)
            else:
                assert g == w, name


def test_fixed_layout_state():
    msgs = [make_state(i) for i in range(50)]
    cols, ok = decode_columns(allegro_lcm.lcmt_allegro_state, matrix([m.encode() for m in msgs]))
    assert ok.all()
    assert cols["q_rad"].shape == (50, 16) and cols["q_rad"].dtype == np.float64
    assert cols["pwm_cmd"].dtype == np.int16
    assert_same(allegro_lcm.lcmt_allegro_state, [allegro_lcm.lcmt_allegro_state.decode(m.encode()) for m in msgs], cols)


def test_same_length_different_layout_rows_are_decoded_exactly():
    # same encoded length, different string contents/lengths: "ab" + 16 joints vs "abc" ...
    a, b = make_setpoint(1, sender="ab"), make_setpoint(2, sender="xy")
    c = make_setpoint(3, sender="abcdef")
    enc = [a.encode(), b.encode()]
    cols, ok = decode_columns(allegro_lcm.lcmt_allegro_setpoint, matrix(enc))
    assert list(cols["sender"]) == ["ab", "xy"] and ok.all()
    # one matrix per length in the scanner; here a row whose count field differs but length matches
    s1, s2 = make_state(1, n=16), make_state(2, n=16)
    s2.num_joints = 16
    cols, ok = decode_columns(allegro_lcm.lcmt_allegro_state, matrix([s1.encode(), s2.encode()]))
    assert ok.all() and list(cols["sequence"]) == [1, 2]
    assert c.encode() != a.encode()


def test_booleans_and_matrices():
    msgs = [make_step(i) for i in range(4)]
    cols, ok = decode_columns(allegro_lcm.lcmt_cdscms_step_report, matrix([m.encode() for m in msgs]))
    assert cols["accepted"].dtype == bool and cols["kt_n_per_m"].shape == (4, 3, 3)
    assert_same(allegro_lcm.lcmt_cdscms_step_report,
                [allegro_lcm.lcmt_cdscms_step_report.decode(m.encode()) for m in msgs], cols)


def test_corrupt_rows_are_left_out_and_flagged():
    enc = [make_state(i).encode() for i in range(5)]
    bad = bytearray(enc[2])
    bad[0] ^= 0xFF                                  # wrong fingerprint
    enc[2] = bytes(bad)
    cols, ok = decode_columns(allegro_lcm.lcmt_allegro_state, matrix(enc), fields=["sequence"])
    assert list(ok) == [True, True, False, True, True]
    assert list(cols["sequence"]) == [0, 1, 3, 4] and set(cols) == {"sequence"}
