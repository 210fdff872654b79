"""Allegro Hand V4 CAN protocol: the Python codec, as specified in protocol/allegro_v4_can.md.

    from allegro_protocol import decode, encode_torque_nm, parse_cansend
    decode(parse_cansend("084#0010FF7F00800000")).q_rad()

Pure functions on immutable values (Frame, the messages in .messages); python-can conversion in
.pycan; the `allegro-can` CLI in .cli.
"""

from .codec import (
    decode,
    encode,
    encode_position,
    encode_position_rad,
    encode_request,
    encode_servo_off,
    encode_servo_on,
    encode_set_period,
    encode_torque,
    encode_torque_nm,
    message_name,
)
from .errors import CODES, DecodeError
from .frame import Frame, format_cansend, parse_candump_line, parse_cansend
from .ids import make_can_id, split_can_id
from .scaling import PWM_LIMITS, RAD_PER_COUNT, counts_to_rad, pwm_limit, rad_to_counts, tau_to_pwm

__all__ = [
    "CODES", "PWM_LIMITS", "RAD_PER_COUNT", "DecodeError", "Frame", "counts_to_rad", "decode", "encode",
    "encode_position", "encode_position_rad", "encode_request", "encode_servo_off", "encode_servo_on",
    "encode_set_period", "encode_torque", "encode_torque_nm", "format_cansend", "make_can_id", "message_name",
    "parse_candump_line", "parse_cansend", "pwm_limit", "rad_to_counts", "split_can_id", "tau_to_pwm",
]
