"""The measurement-level receiver pair: one constellation, one ionosphere, two receivers.

:class:`MeasurementReceivers` is what :class:`gnss_fmu.model.GnssModel` calls instead of the
statistical error generator when ``model = "measurement"``: at each solution time it
propagates the constellation and its broadcast errors (common to both receivers), evaluates
the ionosphere above each receiver, and lets each :class:`~gnss_fmu.pseudorange.MeasurementReceiver`
form its pseudoranges and range rates and solve for position, velocity and clock.

Random streams: three numpy ``Generator`` (PCG64) streams spawned from
``SeedSequence(seed)`` -- constellation (broadcast errors), leader receiver, chaser receiver
-- each consuming a fixed count of numbers per solution time, so one seed gives the same
bits, and nothing (an outage, a non-finite input, the satellites in view) shifts a stream.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fmu_support.interface import WHO
from gnss_fmu.constellation import BroadcastErrors, NominalConstellation
from gnss_fmu.ionosphere import VtecModel
from gnss_fmu.measurement_config import MeasurementConfig
from gnss_fmu.pseudorange import MeasurementReceiver, ReceiverFix

__all__ = ["PairFix", "MeasurementReceivers"]



@dataclass(frozen=True)
class PairFix:
    """Both receivers' fixes at one time (``None`` for a receiver whose truth input was not finite)."""

    leader: ReceiverFix | None
    chaser: ReceiverFix | None
    shared: int
    """Satellites used by both solutions (0 unless both receivers produced a valid one)."""

    def of(self, who: str) -> ReceiverFix | None:
        return self.leader if who == "leader" else self.chaser


def _finite(r: np.ndarray, v: np.ndarray) -> bool:
    return math.isfinite(float(np.sum(r)) + float(np.sum(v)))


class MeasurementReceivers:
    """GPS constellation, ionosphere and the two receivers.  Call :meth:`update` with non-decreasing times."""

    def __init__(self, config: MeasurementConfig, *, seed: int):
        self.config = config
        self.constellation = NominalConstellation(config.epoch_utc)
        n = self.constellation.size
        s_common, s_leader, s_chaser = np.random.SeedSequence(seed).spawn(3)
        self._rng_common = np.random.Generator(np.random.PCG64(s_common))
        self.broadcast = BroadcastErrors(n, sigma_m=(config.eph_sigma_r, config.eph_sigma_t, config.eph_sigma_n,
                                                     config.sat_clock_sigma), tau_s=config.eph_tau)
        self.vtec = VtecModel(config.epoch_utc, vtec_day=config.iono_vtec_day, vtec_night=config.iono_vtec_night)
        self.receivers = {
            "leader": MeasurementReceiver(config, n, np.random.Generator(np.random.PCG64(s_leader))),
            "chaser": MeasurementReceiver(config, n, np.random.Generator(np.random.PCG64(s_chaser))),
        }
        self._t_last_s: float | None = None

    def _advance(self, t_s: float) -> None:
        if self._t_last_s is not None and t_s == self._t_last_s:
            return
        w = self._rng_common.standard_normal((self.constellation.size, 4))
        if self._t_last_s is None:
            self.broadcast.start(w)
        else:
            self.broadcast.advance(t_s - self._t_last_s, w)
        for rx in self.receivers.values():
            rx.advance(t_s)
        self._t_last_s = t_s

    def update(self, t_s: float, states: dict[str, tuple[np.ndarray, np.ndarray]]) -> PairFix:
        """Fixes at ``t_s`` (s since the epoch) from ``states[who] = (r_ecef_m, v_ecef_m_s)`` (true)."""
        if not math.isfinite(t_s):
            raise ValueError(f"gnss: non-finite solution time {t_s!r}")
        if self._t_last_s is not None and t_s < self._t_last_s:
            raise ValueError(f"gnss: time went backwards, {t_s!r} s after {self._t_last_s!r} s")
        self._advance(t_s)
        sat_r, sat_v, frames = self.constellation.geometry(t_s)
        sat_r_broadcast = sat_r + self.broadcast.orbit_ecef_m(frames)
        fixes: dict[str, ReceiverFix | None] = {}
        for who in WHO:
            r, v = states[who]
            if not _finite(r, v) or not float(r @ r) > 0.0:
                fixes[who] = None
                continue
            fixes[who] = self.receivers[who].fix(
                t_s, np.asarray(r, dtype=float), np.asarray(v, dtype=float), sat_r_m=sat_r, sat_v_m_s=sat_v,
                sat_r_broadcast_m=sat_r_broadcast, sat_clock_error_m=self.broadcast.clock_m, vtec=self.vtec(t_s, r))
        lf, cf = fixes["leader"], fixes["chaser"]
        shared = int(np.count_nonzero(lf.used & cf.used)) if (lf is not None and cf is not None and lf.valid and cf.valid) else 0
        return PairFix(leader=lf, chaser=cf, shared=shared)
