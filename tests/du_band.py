"""The band of a Du over a steady control period, in closed loop on the mean-element J2 truth.

Run as a script it prints, for a Dix of +120 m and -120 m (the paper's worked example,
Di = 0.001 deg) and N = 5, the band of the true a Du about its nominal value with the drift
compensation off and on, beside the half-width the guidance promises (Eq. 38: the window
|Du^n - Du^t| either side of Du^n), without measurement noise (the law alone) and with the
white Table 2 noise of ``synthetic.run_flight``:

    python tests/du_band.py            # the law in force (default telecommands)
    python tests/du_band.py --paper    # the paper's Du law (telecommand tc_paper_du_law)

The truth is ``synthetic.SecularJ2Truth`` (secular J2, exact impulses; its ROE are mean
ROE, without the +-3 m orbit-frequency oscillation of the osculating ROE of ``synthetic.py``).
The band is taken over one steady period: from the second first maneuver of the run to the
third (the first period starts from the initial formation, not from the stationary cycle).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from synthetic import secular_formation  # noqa: E402
from synthetic import TABLE2_GPS_SIGMA_RTN_M, run_flight  # noqa: E402
from taff_fmu.flight import TaffFlightSoftware  # noqa: E402
from taff_fmu.guidance import plan_cycle  # noqa: E402
from taff_fmu.roe import DU  # noqa: E402
from taff_fmu.telecommands import Telecommands  # noqa: E402

ORBIT_S = 5690.0
NOMINAL_M = (0.0, -150.0, -259.0, 0.0, 500.0, 65.0)


@dataclasses.dataclass(frozen=True)
class DuBand:
    """Band of the true a Du over one steady period, about Du^n, and the guidance's promise (m)."""

    low_m: float
    high_m: float
    promised_half_width_m: float

    @property
    def peak_m(self) -> float:
        return max(abs(self.low_m), abs(self.high_m))

    @property
    def centre_m(self) -> float:
        return 0.5 * (self.low_m + self.high_m)


def measure_du_band(*, adix_m: float, n_orbits: int = 5, compensate: bool = False, paper_law: bool | None = None, noise_scale: float = 1.0, seed: int = 21) -> DuBand:
    """Closed loop with in-plane control on, nominal and initial ROE the TanDEM-X formation with a Dix.

    ``noise_scale`` multiplies the Table 2 relative-position noise of the measurements (0: none, the
    law alone).  ``paper_law`` None leaves the telecommand at its default (so that the same helper
    measures a flight software that does not have it).  The promise is |Du^n - Du^t| of the
    guidance the flight software plans with.
    """
    nominal = list(NOMINAL_M)
    nominal[3] = adix_m
    extra = {} if paper_law is None else {"paper_du_law": paper_law}
    tc = Telecommands(inplane_enabled=True, control_period_orbits=n_orbits, roe_nominal_m=tuple(nominal), drift_compensation=compensate, **extra)
    truth = secular_formation(roe0_m=tuple(nominal), mean_anomaly_rad=0.3)
    fsw = TaffFlightSoftware(telecommands=tc)
    steps = int((1.5 + 2 * n_orbits + 0.3) * ORBIT_S / 10.0)
    records = run_flight(
        fsw, truth, steps=steps, rng=np.random.default_rng(seed), tc=tc, sigma_rtn_m=noise_scale * TABLE2_GPS_SIGMA_RTN_M
    )
    firsts = [c.epoch_s for _, o, _ in records if (c := o.new_command) is not None and c.source == "inplane-1"]
    if len(firsts) < 3:
        raise RuntimeError(f"only {len(firsts)} first maneuvers in the run")
    du = np.array([x[DU] for t, _, x in records if firsts[1] <= t <= firsts[2]]) - nominal[DU]
    f = fsw.filter
    g = plan_cycle(
        roe_nominal_m=np.asarray(nominal), n_orbits=n_orbits, n_rad_s=f.n_rad_s, a_m=f.a_m, i_rad=f.i_rad, compensate_drift=compensate, **extra
    )
    return DuBand(float(du.min()), float(du.max()), abs(nominal[DU] - g.adu_target_m))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paper", action="store_true", help="the paper's Du law (tc_paper_du_law = true)")
    args = parser.parse_args()
    paper = True if args.paper else None
    print("| a Dix (m) | drift compensation | promised (m) | band, noise-free (m) | peak (m) | band, Table 2 noise (m) | peak (m) |")
    print("|---|---|---|---|---|---|---|")
    for adix in (120.0, -120.0):
        for compensate in (False, True):
            clean = measure_du_band(adix_m=adix, compensate=compensate, paper_law=paper, noise_scale=0.0)
            noisy = measure_du_band(adix_m=adix, compensate=compensate, paper_law=paper)
            print(
                f"| {adix:+.0f} | {'on' if compensate else 'off'} | {clean.promised_half_width_m:.1f} "
                f"| [{clean.low_m:+.1f}, {clean.high_m:+.1f}] | {clean.peak_m:.1f} | [{noisy.low_m:+.1f}, {noisy.high_m:+.1f}] | {noisy.peak_m:.1f} |"
            )


if __name__ == "__main__":
    main()
