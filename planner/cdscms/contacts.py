"""Contact locations on the hand (hard-finger model: 3 force components per contact).

A contact is on finger f, on the link after joint k (1-based, SynGrasp convention), at a point
fixed in that joint's frame. The default is the fingertip (centre of the fingertip sphere, i.e.
the tip-frame origin); SynGrasp's `SGaddContact(hand, 1, f, k, s)` is `link=k, along=s`: the point
at fraction s of that link (DH: s * a of row k, at height d)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validate import GraspInputError
from .hand import Hand


@dataclass(frozen=True, eq=False)
class ContactSet:
    finger: np.ndarray     # nc, finger index
    link: np.ndarray       # nc, 1-based joint count moving the contact
    local: np.ndarray      # nc x 3, point in the frame after joint `link`
    is_tip: np.ndarray     # nc bool
    labels: tuple          # human-readable, for messages

    @property
    def nc(self) -> int:
        return len(self.finger)

    @property
    def one_per_finger(self) -> bool:
        return len(set(self.finger.tolist())) == self.nc


def fingertip_contacts(hand: Hand, fingers=None) -> ContactSet:
    """Fingertip contacts on the given fingers (names or indices; default: the hand's default set)."""
    fingers = hand.default_contacts if fingers is None else fingers
    return make_contacts(hand, [{"finger": f} for f in fingers])


def make_contacts(hand: Hand, specs) -> ContactSet:
    """Contacts from a list of {"finger": name|index} or {"finger":..., "link": k, "along": s}."""
    if not isinstance(specs, (list, tuple)) or len(specs) == 0:
        raise GraspInputError("contacts: expected a non-empty list")
    fi, lk, loc, tip, labels = [], [], [], [], []
    for i, s in enumerate(specs):
        if not isinstance(s, dict) or "finger" not in s:
            raise GraspInputError(f"contacts[{i}]: expected an object with a 'finger' key")
        unknown = set(s) - {"finger", "link", "along"}
        if unknown:
            raise GraspInputError(f"contacts[{i}]: unknown keys {sorted(unknown)}")
        try:
            f = hand.finger_index(s["finger"])
        except GraspInputError as exc:
            raise GraspInputError(f"contacts[{i}].{exc}") from None
        finger = hand.fingers[f]
        n = finger.n_joints
        if ("link" in s) != ("along" in s):
            raise GraspInputError(f"contacts[{i}]: give both 'link' and 'along', or neither (fingertip)")
        if "link" not in s:
            fi.append(f); lk.append(n); loc.append(finger.tip[:3, 3]); tip.append(True)
            labels.append(f"{finger.name} tip")
            continue
        k, a = s["link"], s["along"]
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= n:
            raise GraspInputError(f"contacts[{i}].link: expected an integer 1..{n} (joints of "
                                  f"finger {finger.name}), got {k!r}")
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not 0.0 <= a <= 1.0:
            raise GraspInputError(f"contacts[{i}].along: expected a number in [0, 1], got {a!r}")
        st, en = finger.link_starts[k - 1], finger.link_ends[k - 1]
        fi.append(f); lk.append(int(k)); loc.append(st + a * (en - st)); tip.append(False)
        labels.append(f"{finger.name} link {k} at {a:g}")
    return ContactSet(finger=np.array(fi, dtype=int), link=np.array(lk, dtype=int),
                      local=np.array(loc, dtype=float).reshape(-1, 3),
                      is_tip=np.array(tip, dtype=bool), labels=tuple(labels))
