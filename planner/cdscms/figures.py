"""The paper's figures of a run (its Figs. 3-8): (a) the stabilised virtual hand and the object
in the initial and the final configuration, (c) the Kt ellipsoids initial, targeted and obtained
with their principal axes (red main, blue secondary, black third) - in 3D, in the palm frame -
beside the errors, beta and alpha per iteration. Drawn with matplotlib (Agg) into a PNG."""
from __future__ import annotations

import numpy as np

from .kinematics import forward_kinematics
from .link_geometry import BOX, builtin_link_geometry
from .objects import Cuboid, Sphere

AXIS_COLOURS = ("red", "blue", "black")          # the paper's: main, secondary, third axis
_BOX_EDGES = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]


def _box_corners(T, half):
    signs = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)]) * 2.0 - 1.0
    return (signs * half) @ T[:3, :3].T + T[:3, 3]


def _draw_box(ax, T, half, **kw):
    c = _box_corners(T, np.asarray(half))
    for a, b in _BOX_EDGES:
        ax.plot(*np.stack([c[a], c[b]]).T, **kw)


def _draw_object(ax, obj, colour):
    if isinstance(obj, Sphere):
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
        r, c = obj.radius_m, obj.center
        ax.plot_wireframe(c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v),
                          c[2] + r * np.cos(v), color=colour, lw=0.4, alpha=0.6)
    elif isinstance(obj, Cuboid):
        _draw_box(ax, obj.pose, obj.half_extents_m, color=colour, lw=1.0)


def _draw_hand(ax, hand, q, colour, label, palm=None):
    """Each finger as the polyline of its joint origins to the fingertip sphere's centre, the tip
    as a dot; the palm as its collision box of the in-tree model (Allegro only)."""
    fr = forward_kinematics(hand, q)
    for f, finger in enumerate(hand.fingers):
        n = finger.n_joints
        pts = np.vstack([fr.o[f, :n], fr.tip_p[f]])
        ax.plot(*pts.T, "-o", color=colour, ms=2, lw=1.6, label=label if f == 0 else None)
        ax.scatter(*fr.tip_p[f], color=colour, s=25)
    if palm is not None:
        _draw_box(ax, *palm, color="0.5", lw=0.8)


def _palm_box(hand):
    g = builtin_link_geometry(hand)
    if g is None:
        return None
    i = next((i for i in range(g.n) if g.finger[i] == -1 and g.kind[i] == BOX), None)
    return None if i is None else (g.local[i], g.size[i])


def _ellipsoid(ax, K, centre, size, style, label):
    """The ellipsoid of K (semi-axes along its eigenvectors, proportional to the eigenvalues, the
    largest `size` long: a shape, each at its own scale) and its three principal axes."""
    w, V = np.linalg.eigh(np.asarray(K, dtype=float))
    w, V = w[::-1], V[:, ::-1]
    semi = size * np.maximum(w, 0) / w[0]
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 30), np.linspace(0, np.pi, 15))
    sph = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    pts = (sph * semi) @ V.T + centre
    ax.plot_wireframe(pts[..., 0], pts[..., 1], pts[..., 2], lw=0.3, alpha=0.5, **style, label=label)
    for k in range(3):
        a = V[:, k] * semi[k]
        ax.plot(*np.stack([centre - a, centre + a]).T, color=AXIS_COLOURS[k],
                ls=style.get("linestyle", "-"), lw=2.0 if k == 0 else 1.2)


def _equal_3d(ax, pts):
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c, r = (lo + hi) / 2, (hi - lo).max() / 2 * 1.05
    ax.set(xlim=(c[0] - r, c[0] + r), ylim=(c[1] - r, c[1] + r), zlim=(c[2] - r, c[2] + r),
           xlabel="x palmar (m)", ylabel="y index (m)", zlabel="z fingers (m)")
    ax.set_box_aspect((1, 1, 1))


def target_kt(exp, run) -> np.ndarray:
    """Kt_d as the optimiser used it: a rotation of the initial Kt, or given directly."""
    if isinstance(exp.target, tuple):
        R = exp.target[1]
        return R @ run.initial.Kt @ R.T
    return np.asarray(exp.target, dtype=float)


def plot_run(exp, run, path) -> None:
    """The figure of `figure` written to path (PNG)."""
    import matplotlib.pyplot as plt  # noqa: PLC0415 - pyplot takes 2.2 s to import (python -X importtime, this machine): only when drawing
    fig = figure(exp, run)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure(exp, run):
    """Top: axis errors (with the paper's finals), beta, alpha per iteration. Bottom, in 3D in the
    palm frame: the stabilised hand (commanded q_r) and the object at the initial and at the final
    configuration; the Kt ellipsoids initial / target / final at the object centre."""
    import matplotlib  # noqa: PLC0415 - with pyplot below: 2.2 s to import, only when drawing
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - pyplot takes 2.2 s to import (python -X importtime, this machine): only when drawing
    steps = run.steps
    it = [s.iteration for s in steps]
    fig = plt.figure(figsize=(15, 9.5))
    a = fig.add_subplot(2, 3, 1)
    a.plot(it, [s.theta1_deg for s in steps], "o-", label="theta1")
    a.plot(it, [s.theta2_deg for s in steps], "s-", label="theta2")
    if exp.paper:
        a.axhline(exp.paper["theta1"][1], color="C0", ls=":", label="paper final theta1")
        a.axhline(exp.paper["theta2"][1], color="C1", ls=":", label="paper final theta2")
    a.set(xlabel="iteration", ylabel="axis error (deg)", title="eq. (3) axis errors")
    a.legend(fontsize=8)
    a = fig.add_subplot(2, 3, 2)
    a.plot(it, [s.beta for s in steps], "o-")
    a.set(xlabel="iteration", ylabel="beta", title="ratio error beta")
    a = fig.add_subplot(2, 3, 3)
    a.plot(it, [s.alpha for s in steps], "o-", label="optimiser")
    a.plot(it, [s.alpha_cmd for s in steps], "x--", label="commanded")
    a.set(xlabel="iteration", ylabel="alpha (Nm/rad)", title="CMS alpha")
    a.legend(fontsize=8)
    palm = _palm_box(exp.hand)
    extent = []
    for k, (s, name, colour) in enumerate(((run.initial, "initial", "C0"), (run.final, "final", "C3"))):
        ax = fig.add_subplot(2, 3, 4 + k, projection="3d")
        obj = exp.obj.moved(s.object_pose)
        _draw_hand(ax, exp.hand, s.q_r, colour, f"stabilised hand, {name} (q_r)", palm)
        _draw_object(ax, obj, "0.3")
        pts = np.vstack([forward_kinematics(exp.hand, s.q_r).o.reshape(-1, 3), obj.center])
        extent.append(pts)
        _equal_3d(ax, np.vstack([pts, [[0, 0, -0.095]]]))
        ax.set_title(f"(a) {name}: iteration {s.iteration}", fontsize=9)
        ax.legend(fontsize=7, loc="upper left")
    ax = fig.add_subplot(2, 3, 6, projection="3d")
    centre = run.initial.object_pose[:3, 3]
    size = 0.04
    _ellipsoid(ax, run.initial.Kt, centre, size, {"color": "C0"}, "initial")
    _ellipsoid(ax, target_kt(exp, run), centre, size, {"color": "k", "linestyle": "--"}, "target")
    _ellipsoid(ax, run.final.Kt, centre, size, {"color": "C3"}, "final")
    _equal_3d(ax, np.vstack([centre - size, centre + size]))
    ax.set_title("(c) Kt initial / target / final\n(red main, blue secondary, black third axis)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{exp.name}: {exp.title}; target {exp.target_label}\n{run.stop_reason}", fontsize=10)
    fig.tight_layout()
    return fig
