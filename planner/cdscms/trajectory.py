"""The paper's command trajectory (method.md section 6, paper IV-B): each accepted configuration
goes to the hand as a linear trajectory of `steps` waypoints in joint reference q_r and common
stiffness alpha, from the previously commanded (q_r, alpha) to the new one. The firmware ramps
between consecutive waypoints itself (lcmt_allegro_setpoint.interpolation_cycles), so the joint
reference moves continuously over the whole step instead of jumping."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validate import GraspInputError, array, scalar

PAPER_STEPS = 5


@dataclass(frozen=True, eq=False)
class Waypoint:
    q_rad: np.ndarray          # joint reference, bus order
    alpha_nm_per_rad: float    # common-mode stiffness; k_q = alpha * gamma


def linear_trajectory(q_from_rad, alpha_from, q_to_rad, alpha_to, steps: int = PAPER_STEPS
                      ) -> tuple[Waypoint, ...]:
    """`steps` waypoints at fractions 1/steps, 2/steps, ..., 1 of the way (the start itself is
    already commanded, so it is not repeated; the last waypoint is exactly the target)."""
    q0 = array("q_from_rad", q_from_rad, (None,))
    q1 = array("q_to_rad", q_to_rad, (q0.size,))
    a0 = scalar("alpha_from", alpha_from, positive=True)
    a1 = scalar("alpha_to", alpha_to, positive=True)
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise GraspInputError(f"steps: must be an integer >= 1, got {steps!r}")
    out = []
    for k in range(1, steps + 1):
        s = k / steps
        q = q1.copy() if k == steps else q0 + s * (q1 - q0)
        out.append(Waypoint(q, a1 if k == steps else a0 + s * (a1 - a0)))
    return tuple(out)


def waypoint_cycles(step_dt_s: float, steps: int, cycle_period_s: float) -> int:
    """Control cycles the firmware takes to ramp between two waypoints so that the whole
    trajectory spans one optimisation step dt (at least 1 = a step change)."""
    dt = scalar("step_dt_s", step_dt_s, positive=True)
    period = scalar("cycle_period_s", cycle_period_s, positive=True)
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise GraspInputError(f"steps: must be an integer >= 1, got {steps!r}")
    return max(1, int(round(dt / steps / period)))
