"""The hand's link collision geometry, read from an MJCF file as data (xml, no MuJoCo): every
collision geom (box, capsule, sphere) of every body, attached to the joint frame it moves with.

Geoms are resolved as MuJoCo resolves them for this subset of MJCF: default classes (nested,
`childclass` inherited down the body tree, a geom's own `class`), `pos` and `quat` of bodies and
geoms; a geom is a collision geom unless both contype and conaffinity are 0. Every direct child
body of the palm starts a finger (in file order = the hand's finger order); each body with a
joint is the next joint level of its finger, bodies without a joint move with their parent.

The model file of the Allegro hand is the simulated hand's MJCF
(tools/allegro_tools/sim/models/wonik_allegro/right_hand.xml), one source for both; the planner
only reads it. `allegro_mjcf_path()` finds it in the source tree or in the installed
distribution without importing the tools package."""
from __future__ import annotations

import importlib.util
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from . import transforms as tf
from ._validate import GraspInputError
from .allegro import allegro_v4_right
from .hand import Hand

SPHERE, CAPSULE, BOX = 0, 1, 2
_TYPES = {"sphere": SPHERE, "capsule": CAPSULE, "box": BOX}
_UNSUPPORTED = ("euler", "axisangle", "xyaxes", "zaxis", "fromto")
_MODEL_REL = Path("sim") / "models" / "wonik_allegro" / "right_hand.xml"
PALM = -1                       # finger index of geoms fixed to the palm


def allegro_mjcf_path() -> Path:
    """The in-tree Allegro MJCF (the simulated hand's model): located through the import system's
    search path for the `allegro_tools` distribution directory (not imported), else the source
    tree beside this package."""
    spec = importlib.util.find_spec("allegro_tools")
    roots = list(spec.submodule_search_locations) if spec and spec.submodule_search_locations else []
    roots.append(Path(__file__).resolve().parents[2] / "tools" / "allegro_tools")
    for r in roots:
        p = Path(r) / _MODEL_REL
        if p.is_file():
            return p
    raise GraspInputError(f"link geometry: the Allegro model file {_MODEL_REL} was not found under {roots}")


def _floats(s, n, what):
    try:
        v = np.array([float(t) for t in s.split()])
    except ValueError:
        raise GraspInputError(f"{what}: expected {n} numbers, got {s!r}") from None
    if v.shape != (n,):
        raise GraspInputError(f"{what}: expected {n} numbers, got {s!r}")
    return v


def _pose(attrs, what) -> np.ndarray:
    for k in _UNSUPPORTED:
        if k in attrs:
            raise GraspInputError(f"{what}: orientation/placement by {k!r} is not supported (use pos and quat)")
    T = np.eye(4)
    if "quat" in attrs:
        q = _floats(attrs["quat"], 4, f"{what}.quat")
        T[:3, :3] = tf.quat_to_matrix(q / np.linalg.norm(q))
    if "pos" in attrs:
        T[:3, 3] = _floats(attrs["pos"], 3, f"{what}.pos")
    return T


@dataclass(frozen=True, eq=False)
class LinkGeometry:
    """G collision geoms. Geom g is fixed in the frame after joint `level[g]` of finger
    `finger[g]` (palm: finger = level = -1) at `local[g]` (4x4); `size` = box half-extents,
    (radius, half-length, 0) for a capsule along its z axis, (radius, 0, 0) for a sphere."""
    names: tuple                 # "body/index-in-body"
    body: tuple                  # body name of each geom
    kind: np.ndarray             # G: SPHERE, CAPSULE, BOX
    finger: np.ndarray           # G
    level: np.ndarray            # G
    local: np.ndarray            # G x 4 x 4
    size: np.ndarray             # G x 3
    leaf: np.ndarray             # G bool: on a finger's last body (the fingertip)
    parent_pairs: frozenset      # (g, h) on bodies in a parent-child relation (MuJoCo skips these)
    excluded_pairs: frozenset    # (g, h) excluded in the file's <contact><exclude>

    @property
    def n(self) -> int:
        return len(self.kind)

    def skipped(self, g: int, h: int) -> bool:
        key = (min(g, h), max(g, h))
        return key in self.parent_pairs or key in self.excluded_pairs


def load_link_geometry(path, hand: Hand, palm_body: str = "palm") -> LinkGeometry:
    """Collision geoms of an MJCF hand, matched to `hand`'s fingers and joints (checked: the file
    must have as many fingers, and joints per finger, as the hand)."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise GraspInputError(f"link geometry: cannot read {path}: {exc}") from None
    defaults: dict[str, dict] = {}

    def walk_defaults(el, inherited, name):
        geom = dict(inherited)
        g = el.find("geom")
        if g is not None:
            geom.update(g.attrib)
        defaults[name] = geom
        for child in el.findall("default"):
            walk_defaults(child, geom, child.get("class", name))

    for d in root.findall("default"):
        walk_defaults(d, {}, d.get("class", "main"))
    wb = root.find("worldbody")
    palm = next((b for b in wb.iter("body") if b.get("name") == palm_body), None) if wb is not None else None
    if palm is None:
        raise GraspInputError(f"link geometry: no body named {palm_body!r} in {path}")

    def childclass_of(target):
        # childclass in force at the palm: the nearest ancestor's (or the palm's own)
        chain, found = [], False

        def rec(el, acc):
            nonlocal found, chain
            if el is target:
                found, chain = True, acc + [el]
                return
            for b in el.findall("body"):
                if not found:
                    rec(b, acc + [el])
        rec(wb, [])
        cc = "main"
        for el in chain:
            cc = el.get("childclass", cc)
        return cc

    names, bodies, kinds, fingers, levels, locals_, sizes, leaves = [], [], [], [], [], [], [], []
    body_geoms: dict[str, list] = {}
    parent_of: dict[str, str] = {}

    def add_geoms(body_el, cls, finger, level, T_frame, leaf):
        bname = body_el.get("name", f"body{len(body_geoms)}")
        body_geoms.setdefault(bname, [])
        for k, g in enumerate(body_el.findall("geom")):
            attrs = dict(defaults.get(g.get("class", cls), {}))
            if g.get("class") is not None and g.get("class") not in defaults:
                raise GraspInputError(f"link geometry: geom {k} of body {bname!r}: unknown class {g.get('class')!r}")
            attrs.update(g.attrib)
            if attrs.get("contype", "1") == "0" and attrs.get("conaffinity", "1") == "0":
                continue
            typ = attrs.get("type", "sphere")
            if typ not in _TYPES:
                raise GraspInputError(f"link geometry: geom {k} of body {bname!r}: collision type {typ!r} "
                                      f"is not supported (box, capsule, sphere)")
            size = np.zeros(3)
            need = {"sphere": 1, "capsule": 2, "box": 3}[typ]
            vals = _floats(attrs.get("size", ""), len(attrs.get("size", "").split()) or need,
                           f"geom {k} of body {bname!r}.size")
            if len(vals) < need:
                raise GraspInputError(f"link geometry: geom {k} of body {bname!r}: {typ} needs {need} sizes")
            size[:need] = vals[:need]
            names.append(f"{bname}/{k}")
            bodies.append(bname)
            kinds.append(_TYPES[typ])
            fingers.append(finger)
            levels.append(level)
            locals_.append(T_frame @ _pose(attrs, f"geom {k} of body {bname!r}"))
            sizes.append(size)
            leaves.append(leaf)
            body_geoms[bname].append(len(names) - 1)

    palm_cls = palm.get("childclass", childclass_of(palm))
    add_geoms(palm, palm_cls, PALM, -1, np.eye(4), False)
    chains = palm.findall("body")
    if len(chains) != len(hand.fingers):
        raise GraspInputError(f"link geometry: {path.name} has {len(chains)} fingers, the hand {len(hand.fingers)}")
    for f, first in enumerate(chains):
        level, cls, T_frame, el, parent = -1, palm_cls, None, first, palm.get("name")
        while el is not None:
            cls = el.get("childclass", cls)
            T_body = _pose(el.attrib, f"body {el.get('name')!r}")
            if el.find("joint") is not None:
                if len(el.findall("joint")) != 1:
                    raise GraspInputError(f"link geometry: body {el.get('name')!r}: one hinge joint per body expected")
                level, T_frame = level + 1, np.eye(4)
            else:
                T_frame = (np.eye(4) if T_frame is None else T_frame) @ T_body
            kids = el.findall("body")
            if len(kids) > 1:
                raise GraspInputError(f"link geometry: body {el.get('name')!r}: a finger is a single chain")
            add_geoms(el, cls, f, level, T_frame, not kids)
            parent_of[el.get("name", "")] = parent
            parent, el = el.get("name", ""), (kids[0] if kids else None)
        if level + 1 != hand.fingers[f].n_joints:
            raise GraspInputError(f"link geometry: finger {f} of {path.name} has {level + 1} joints, "
                                  f"the hand's {hand.fingers[f].name} {hand.fingers[f].n_joints}")

    def pairs_of(b1, b2):
        return {(min(g, h), max(g, h)) for g in body_geoms.get(b1, []) for h in body_geoms.get(b2, [])}

    parent_pairs = set()
    for child, par in parent_of.items():
        parent_pairs |= pairs_of(child, par)
    excluded = set()
    contact = root.find("contact")
    for ex in (contact.findall("exclude") if contact is not None else []):
        excluded |= pairs_of(ex.get("body1"), ex.get("body2"))
    return LinkGeometry(tuple(names), tuple(bodies), np.array(kinds), np.array(fingers), np.array(levels),
                        np.array(locals_), np.array(sizes), np.array(leaves, dtype=bool),
                        frozenset(parent_pairs), frozenset(excluded))


@lru_cache(maxsize=None)
def allegro_link_geometry() -> LinkGeometry:
    return load_link_geometry(allegro_mjcf_path(), allegro_v4_right())


def builtin_link_geometry(hand: Hand) -> LinkGeometry | None:
    """The collision geometry of a built-in hand model (the in-tree MJCF of the simulated hand),
    None for a hand without one: what keeps a grasp's and a plan's links out of the object."""
    return allegro_link_geometry() if hand.name == "allegro_v4_right" else None
