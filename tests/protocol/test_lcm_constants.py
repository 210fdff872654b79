"""lcm_constants: the names and numbers of the .lcm constants, as lcm-gen's classes carry them."""
from __future__ import annotations

from allegro_lcm import lcmt_allegro_control, lcmt_allegro_status, lcmt_recorder_status

from allegro_protocol.lcm_constants import constants, names


def test_names_are_the_constants_lower_case_by_value():
    assert names(lcmt_allegro_control, "COMMAND_") == {
        lcmt_allegro_control.COMMAND_ARM: "arm", lcmt_allegro_control.COMMAND_HOLD: "hold",
        lcmt_allegro_control.COMMAND_DISARM: "disarm", lcmt_allegro_control.COMMAND_CLEAR_FAULT: "clear_fault"}
    assert names(lcmt_recorder_status, "STATE_")[lcmt_recorder_status.STATE_FAILED] == "failed"


def test_constants_are_sorted_by_value_and_only_of_the_prefix():
    states = constants(lcmt_allegro_status, "STATE_")
    assert [v for _, v in states] == sorted(v for _, v in states)
    assert ("FAULT", lcmt_allegro_status.STATE_FAULT) in states
    assert all(not n.startswith(("FAULT_", "REJECT_")) for n, _ in states)
    assert constants(lcmt_allegro_status, "NO_SUCH_") == ()
