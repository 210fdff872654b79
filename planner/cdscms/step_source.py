"""What `cdscms execute` needs from the optimisation: the stabilised initial grasp for the
measured joint angles, then one accepted configuration after another until the optimisation
stops. The executor only moves the hand; every grasp decision stays in the planner."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass(frozen=True, eq=False)
class PlanStep:
    """One accepted configuration (iteration 0 = the stabilised initial grasp)."""
    iteration: int
    q_r_rad: np.ndarray                 # stabilised joint reference to command, bus order
    alpha_nm_per_rad: float             # optimiser's alpha (reported)
    alpha_commanded_nm_per_rad: float   # alpha sent to the hand (>= the initial one, method.md 6)
    theta1_deg: float
    theta2_deg: float
    beta: float
    ke: float
    pcr: float
    cost: float
    kt_n_per_m: np.ndarray              # 3x3
    object_pose: np.ndarray             # 4x4 virtual-object estimate, palm frame
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Targets:
    """Fixed for the whole run: the target and initial translational stiffness (report fields)."""
    kt_d_n_per_m: np.ndarray
    kt_0_n_per_m: np.ndarray
    gamma: np.ndarray                   # 16 stiffness synergy, k_q = alpha * gamma
    # the hand's joint range: every commanded reference lies in it (the firmware refuses one outside)
    q_lower_rad: np.ndarray | None = None
    q_upper_rad: np.ndarray | None = None


class StepSource(Protocol):
    """The optimisation as `cdscms execute` drives it."""

    targets: Targets

    def initial(self, q_measured_rad: np.ndarray) -> PlanStep:
        """Stabilised initial grasp from the encoder angles (raises ValueError if there is none)."""

    def next(self, q_measured_rad: np.ndarray) -> PlanStep | None:
        """The next accepted configuration, or None when the optimisation has stopped."""

    @property
    def stop_reason(self) -> str:
        """Why the optimisation stopped ("" while it runs)."""
