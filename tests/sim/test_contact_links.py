"""contact_links.py: the links that touch the object, named from the ground truth's LINK_* codes."""
from allegro_lcm.lcmt_sim_ground_truth import lcmt_sim_ground_truth as T

from allegro_tools.sim.contact_links import LINK_NAMES, other_link_contacts
from allegro_tools.sim.lcm_messages import link_code
from allegro_tools.sim.physics import LINKS


def test_the_protocol_names_every_link_the_physics_knows():
    assert set(LINK_NAMES.values()) == set(LINKS)
    assert all(LINK_NAMES[link_code(name)] == name for name in LINKS)


def test_only_links_other_than_the_fingertips_are_named():
    assert other_link_contacts([0, 1, 2, 3], [T.LINK_TIP] * 4) == []
    assert other_link_contacts([-2], [T.LINK_FLOOR]) == []               # the floor is not a hand link
    assert other_link_contacts([0, 3, -1], [T.LINK_MEDIAL, T.LINK_DISTAL, T.LINK_PALM]) == \
        ["index medial", "thumb distal", "palm"]
    assert other_link_contacts([1], [42]) == ["middle link 42"]          # a code from a newer sender
