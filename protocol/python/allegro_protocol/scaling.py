"""Unit conversions of the V4 protocol: position counts <-> rad, torque <-> PWM duty.

* angle [rad] = count * 333.3 / 65536 * pi / 180 (every V4 driver; the manual's formula is a typo).
* pwm [counts] = round(clamp(tau_nm * pwm_per_nm, -limit, +limit)) (ties away from zero), ``pwm_per_nm`` default 1200
  (vendor drivers' ``tau_cov_const``); ``limit`` = PWM_LIMITS[finger][joint] (min of the global
  1200 and the per-joint table). The "Nm" is really duty/1200, no calibrated torque constant exists.
See protocol/allegro_v4_can.md section 4.
"""

from __future__ import annotations

import math

from .ids import JOINTS_PER_FINGER, _is_int, check_finger

INT16_MIN = -32768
INT16_MAX = 32767
# Evaluated left to right in IEEE double, exactly like the C++ constexpr (so both agree bitwise).
RAD_PER_COUNT = 333.3 / 65536.0 * math.pi / 180.0
DEFAULT_PWM_PER_NM = 1200.0
PWM_LIMIT_GLOBAL = 1200  # V4 at 12 V ("maximum: 1200")
# Effective per-joint limits [counts], rows = finger (index, middle, ring, thumb), cols = joint 0..3.
PWM_LIMITS: tuple[tuple[int, int, int, int], ...] = (
    (375, 675, 450, 285),
    (375, 675, 450, 285),
    (375, 675, 450, 285),
    (525, 405, 270, 270),
)


def _check_joint(joint: object) -> int:
    if not _is_int(joint) or not 0 <= joint < JOINTS_PER_FINGER:
        raise ValueError(f"joint must be an integer in 0..3, got {joint!r}")
    return int(joint)


def _check_finite(x: object, name: str) -> float:
    if isinstance(x, bool):
        raise ValueError(f"{name} must be a finite number, got {x!r}")
    try:
        value = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {x!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


def check_pwm_per_nm(pwm_per_nm: object) -> float:
    """Return ``pwm_per_nm`` as float if finite and > 0, else ValueError."""
    value = _check_finite(pwm_per_nm, "pwm_per_nm")
    if value <= 0.0:
        raise ValueError(f"pwm_per_nm must be > 0, got {value!r}")
    return value


def pwm_limit(finger: int, joint: int) -> int:
    """Largest |PWM| [counts] this project ever sends to ``joint`` of ``finger``."""
    return PWM_LIMITS[check_finger(finger)][_check_joint(joint)]


def counts_to_rad(count: int) -> float:
    """Joint angle [rad] of a signed int16 position count."""
    if not _is_int(count) or not INT16_MIN <= count <= INT16_MAX:
        raise ValueError(f"count must be an int16, got {count!r}")
    return int(count) * RAD_PER_COUNT


def _round_half_away(x: float) -> int:
    # Exactly C++ std::round: ties away from zero (Python's round() rounds ties to even, and
    # floor(|x| + 0.5) is wrong for 0.49999999999999994). |x| - floor(|x|) is exact in binary.
    ax = abs(x)
    f = math.floor(ax)
    r = f + 1 if ax - f >= 0.5 else f
    return int(-r if x < 0 else r)


def rad_to_counts(q_rad: float) -> int:
    """Nearest int16 position count (ties away from zero) of ``q_rad``; ValueError if outside
    the int16 range (|q| > ~166.6 deg) or not finite."""
    q = _check_finite(q_rad, "q_rad")
    count = _round_half_away(q / RAD_PER_COUNT)
    if not INT16_MIN <= count <= INT16_MAX:
        raise ValueError(f"q_rad={q!r} is outside the int16 position range (|q| <= {INT16_MAX * RAD_PER_COUNT:.4f} rad)")
    return count


def clamp_pwm(pwm: int, finger: int, joint: int) -> int:
    """``pwm`` [counts] clamped to +-pwm_limit(finger, joint)."""
    if not _is_int(pwm):
        raise ValueError(f"pwm must be an integer, got {pwm!r}")
    limit = pwm_limit(finger, joint)
    return max(-limit, min(limit, int(pwm)))


def tau_to_pwm(tau_nm: float, finger: int, joint: int, pwm_per_nm: float = DEFAULT_PWM_PER_NM) -> int:
    """PWM duty [counts] for torque ``tau_nm`` [Nm-equivalent]: tau * pwm_per_nm, clamped to the
    joint's limit, rounded to the nearest count, ties away from zero (C round; the firmware's
    TorqueToPwm rounds the same way)."""
    tau = _check_finite(tau_nm, "tau_nm")
    k = check_pwm_per_nm(pwm_per_nm)
    limit = float(pwm_limit(finger, joint))
    return _round_half_away(max(-limit, min(limit, tau * k)))


def pwm_to_tau(pwm: int, pwm_per_nm: float = DEFAULT_PWM_PER_NM) -> float:
    """Torque [Nm-equivalent] that a PWM duty [counts] stands for: pwm / pwm_per_nm."""
    if not _is_int(pwm):
        raise ValueError(f"pwm must be an integer, got {pwm!r}")
    return pwm / check_pwm_per_nm(pwm_per_nm)
