"""On-board estimate of the slow drift of Da (differential drag), learned cycle by cycle, Eq. (36).

Estimation, not sequencing: the in-plane state machine (:mod:`taff_fmu.state_machine`) tells the
estimator, at each cycle's first maneuver, where Du is against the target of the plan that ends
there; the estimator turns the residual into a Da drift rate.  No density model on board.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TWO_PI = 2.0 * math.pi


@dataclass
class DriftEstimator:
    """The effective Da drift rate the control sees (m/s) and how fast it is learned."""

    gain: float = 0.3
    """Fraction of the distance to a cycle's observed rate the estimate moves (1)."""
    reference_span_orbits: float = 15.0
    """Plans spanning this many orbits or more update the estimate with the full gain."""
    da_rate_m_s: float = 0.0
    """The estimate: slow drift of Da, m/s (the FMU output ``da_drift_rate_est``)."""

    def learn(self, *, du_now_m: float, t_now_s: float, du_target_m: float, plan_t_start_s: float, plan_t_end_s: float,
              plan_other_m: float, plan_j2_m: float, n_rad_s: float, t_last_external_maneuver_s: float) -> None:
        """Learn from the Du residual ``du_now_m`` - ``du_target_m`` of the plan in force at ``t_now_s``.

        At the first maneuver of a cycle Du should sit at the target of the plan in force (Eq. 43,
        or the mid-period trim; both exact in the linear model).  The residual, plus the drift the
        plan assumed (``plan_other_m``), minus its J2 part (``plan_j2_m``, Eq. 35), is the observed
        drag drift over the plan's span S; through Eq. (36), a dDu_d = -3/4 n (dDa/dt) S^2, it gives
        an observed Da drift rate, and the estimate moves a fraction :attr:`gain` towards it.
        Plans disturbed by a ground maneuver (2 % of 5 cm/s: metres of Da) or not ending now are
        not used.  What is learned is the effective drift the control sees: besides drag it holds
        the filter's lag behind a drifting Da (measured: about 1.5 times 2 f_T / n, docs/validation.md).
        """
        if not math.isfinite(du_target_m):
            return
        if abs(t_now_s - plan_t_end_s) > 0.1 * TWO_PI / n_rad_s or t_last_external_maneuver_s >= plan_t_start_s:
            return
        span = plan_t_end_s - plan_t_start_s
        residual = du_now_m - du_target_m
        drag_observed = residual + plan_other_m - plan_j2_m
        rate_observed = drag_observed / (-0.75 * n_rad_s * span**2)
        # the residual's noise (metres, whatever the span) weighs 1/S^2 in the rate: short spans count less
        weight = min(1.0, (span / (self.reference_span_orbits * TWO_PI / n_rad_s)) ** 2)
        self.da_rate_m_s += self.gain * weight * (rate_observed - self.da_rate_m_s)
