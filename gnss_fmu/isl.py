"""Inter-satellite link (ISL): carries the leader's navigation solution to the chaser.

The paper's S-band ISL "can work at a distance of up to 4 km" (Sec. I).  The link is up at
time t when the true separation is finite and ``<= max_range_m`` and t is outside every
scripted outage window.  A solution that does not come through is reported invalid with
NaN values by :class:`gnss_fmu.model.GnssModel` (never a stale value).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gnss_fmu.frames import norm_m
from gnss_fmu.windows import Window

__all__ = ["IslLink", "separation_m"]


def separation_m(leader_r_ecef_m: np.ndarray, chaser_r_ecef_m: np.ndarray) -> float:
    """True separation |r_leader - r_chaser|, m (NaN if either position is not finite)."""
    d = np.asarray(leader_r_ecef_m, dtype=float) - np.asarray(chaser_r_ecef_m, dtype=float)
    d0, d1, d2 = d.tolist()
    if not (math.isfinite(d0) and math.isfinite(d1) and math.isfinite(d2)):
        return float("nan")
    return norm_m(d)


@dataclass(frozen=True)
class IslLink:
    """Range gate and scripted outages of the ISL."""

    max_range_m: float = 4000.0
    """Largest separation at which the link works, m."""
    outages: tuple[Window, ...] = ()
    """Scripted outage windows ``[t0, t1)``, s since epoch."""

    def is_up(self, t_s: float, range_m: float) -> bool:
        """True when a solution sent at ``t_s`` over a separation ``range_m`` (m) arrives."""
        if not math.isfinite(range_m) or range_m > self.max_range_m:
            return False
        return not any(w.contains(t_s) for w in self.outages)
