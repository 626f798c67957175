"""What the filter does with a persistently biased leader solution (re-initialisation plausibility).

Run as a script it prints, for biases along R, T, N of the chaser's Hill frame and fixed in ECEF
(x axis), of 200 m, 500 m and 1 km, held for one orbit from a converged state: whether the
filter re-initialised during the bias (adopting the biased solutions) or kept its propagated
state (flag REINIT_UNCONFIRMED), its largest estimation error during the bias, and when it was
converged again after the bias:

    python tests/reinit_bias.py

Truth: the numerical J2 truth of ``synthetic.py`` with white Table 2 noise on the leader's
position (its errors against the osculating truth are ~3-4 m when nothing is wrong).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from synthetic import cross3, default_formation, rtn_rows, run_flight  # noqa: E402
from taff_fmu.constants import OMEGA_EARTH_RAD_S  # noqa: E402
from taff_fmu.flight import Flag, NavSolution, TaffFlightSoftware  # noqa: E402

ORBIT_STEPS = 569
AXES = {"R": 0, "T": 1, "N": 2}


@dataclasses.dataclass(frozen=True)
class BiasOutcome:
    reinit_times_s: tuple[float, ...]
    """Re-initialisations during the bias (s)."""
    unconfirmed_epochs: int
    max_error_m: np.ndarray
    """Largest |estimate - truth| per ROE component during the bias (m)."""
    converged_again_s: float
    """Time from the end of the bias to the first converged estimate (s)."""


def biased_leader_run(axis: str, size_m: float, *, seed: int = 2) -> BiasOutcome:
    """A converged filter (one orbit), then one orbit of the leader's position biased by ``size_m`` along ``axis``, then one orbit clean."""
    truth = default_formation(mean_anomaly_rad=0.7)
    fsw = TaffFlightSoftware()
    rng = np.random.default_rng(seed)
    run_flight(fsw, truth, steps=ORBIT_STEPS, rng=rng)
    end_step = 2 * ORBIT_STEPS

    def corrupt(k, chaser, leader):
        if k > end_step:
            return chaser, leader
        if axis == "ECEF":
            bias = np.array([size_m, 0.0, 0.0])
        else:
            r_c = np.asarray(chaser.r_ecef_m)
            rows = rtn_rows(r_c, np.asarray(chaser.v_ecef_m_s) + cross3((0.0, 0.0, OMEGA_EARTH_RAD_S), r_c))
            bias = size_m * rows[AXES[axis]]
        return chaser, NavSolution(tuple(np.asarray(leader.r_ecef_m) + bias), leader.v_ecef_m_s, True)

    records = run_flight(fsw, truth, steps=2 * ORBIT_STEPS, rng=rng, start_step=ORBIT_STEPS + 1, corrupt=corrupt)
    t_end = 10.0 * end_step
    during = [(t, o, x) for t, o, x in records if t <= t_end]
    return BiasOutcome(
        reinit_times_s=tuple(t for t, o, _ in during if o.flags & Flag.FILTER_REINITIALIZED),
        unconfirmed_epochs=sum(1 for _, o, _ in during if o.flags & getattr(Flag, "REINIT_UNCONFIRMED", 0)),  # (absent before the pair and Du-law work)
        max_error_m=np.max(np.abs([o.roe_est_m - x for _, o, x in during]), axis=0),
        converged_again_s=next((t - t_end for t, o, _ in records if t > t_end and o.filter_converged), float("nan")),
    )


def main() -> None:
    print("| bias of the leader's position | re-initialised during the bias | epochs flagged REINIT_UNCONFIRMED | largest error Da / a|De| / a|Di| / aDu (m) | converged again after (s) |")
    print("|---|---|---|---|---|")
    for axis in ("R", "T", "N", "ECEF"):
        for size in (200.0, 500.0, 1000.0):
            o = biased_leader_run(axis, size)
            e = o.max_error_m
            reinit = ", ".join(f"{t:.0f} s" for t in o.reinit_times_s) or "no"
            print(
                f"| {size:.0f} m {axis} | {reinit} | {o.unconfirmed_epochs} | {e[0]:.0f} / {np.hypot(e[1], e[2]):.0f} / {np.hypot(e[3], e[4]):.0f} / {e[5]:.0f} "
                f"| {o.converged_again_s:.0f} |"
            )


if __name__ == "__main__":
    main()
