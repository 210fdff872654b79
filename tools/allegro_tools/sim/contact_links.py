"""Which hand links touch the object, from the ground truth's contact_finger / contact_link
(lcmt_sim_ground_truth.LINK_*). The planner's grasp touches the object with the fingertip spheres
only, so any other link in contact is a pose the plan did not intend. No numpy, no MuJoCo: the
demo reads it in the emulated guest."""
from __future__ import annotations

from allegro_lcm.lcmt_sim_ground_truth import lcmt_sim_ground_truth

FINGER_NAMES = ("index", "middle", "ring", "thumb")   # bus order
# LINK_MEDIAL -> "medial": the names of the type's own constants, not a second table
LINK_NAMES = {getattr(lcmt_sim_ground_truth, c): c[len("LINK_"):].lower()
              for c in dir(lcmt_sim_ground_truth) if c.startswith("LINK_")}


def other_link_contacts(contact_finger, contact_link) -> list[str]:
    """The hand links other than the fingertips touching the object in one ground-truth sample
    ("index medial", "palm"); the floor is not a hand link. Unknown codes are named by number."""
    out = []
    for finger, code in zip(contact_finger, contact_link):
        link = LINK_NAMES.get(int(code), f"link {int(code)}")
        if link in ("tip", "floor"):
            continue
        finger = int(finger)
        out.append(f"{FINGER_NAMES[finger]} {link}" if link != "palm" and 0 <= finger < len(FINGER_NAMES) else link)
    return out
