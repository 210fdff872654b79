"""The paper's figure of a run (cdscms.figures): the hand and object initial and final, the Kt
ellipsoids initial / target / final in 3D, with the principal axes where Kt has them."""
import dataclasses

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from cdscms.experiment import load_experiment
from cdscms.figures import AXIS_COLOURS, figure, plot_run, target_kt

matplotlib.use("Agg")


def _run(name, iterations=1):
    e = load_experiment(name)
    return e, e.run(dataclasses.replace(e.config, iterations=iterations))


def test_figure_has_the_hand_object_and_ellipsoids_in_3d(tmp_path):
    e, run = _run("cube")
    fig = figure(e, run)
    three_d = [a for a in fig.axes if a.name == "3d"]
    assert len(three_d) == 3
    hand_initial, hand_final, ellipsoids = three_d
    # four finger polylines (joint origins to the tip) in each hand panel, the cube's 12 edges
    assert sum(1 for ln in hand_initial.get_lines() if ln.get_marker() == "o") == 4
    assert len(hand_initial.get_lines()) >= 4 + 12
    # the main axis of each ellipsoid is drawn red along Kt's main eigenvector
    centre = run.initial.object_pose[:3, 3]
    red = [ln for ln in ellipsoids.get_lines() if ln.get_color() == AXIS_COLOURS[0]]
    assert len(red) == 3
    for ln, K in zip(red, (run.initial.Kt, target_kt(e, run), run.final.Kt)):
        x, y, z = ln.get_data_3d()
        d = np.array([x[1] - x[0], y[1] - y[0], z[1] - z[0]])
        u = np.linalg.eigh(K)[1][:, -1]
        assert abs(abs(d @ u) / np.linalg.norm(d) - 1) < 1e-9
        np.testing.assert_allclose([(x[0] + x[1]) / 2, (y[0] + y[1]) / 2, (z[0] + z[1]) / 2], centre, atol=1e-12)
    plt.close(fig)
    out = tmp_path / "cube.png"
    plot_run(e, run, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000


def test_target_of_a_rotation_is_the_rotated_initial():
    e, run = _run("apple1")
    R = e.target[1]
    np.testing.assert_allclose(target_kt(e, run), R @ run.initial.Kt @ R.T)
