"""The GPS constellation of the measurement-level receivers: the published 24-slot baseline,
propagated analytically in the Earth-fixed frame, with slowly varying broadcast orbit and
clock errors common to every user.

Slots: GPS SPS Performance Standard (3rd ed., Oct. 2001, Table 3-1 "Reference Orbit Slot
Assignments as of the Defined Epoch"): six planes A-F, right ascension of the ascending node RAAN and argument of
latitude u of each slot at the epoch 1993-07-01 00:00 UTC, when the Greenwich hour angle was
18 h 36 min 14.4 s; semi-major axis 26 559.7 km, inclination 55 deg, eccentricity 0.

Propagation (circular orbits, docs/gnss.md):

    lambda(t) = RAAN - GHA_0 + (Omega_dot - omega_E) dt     geographic longitude of the node
    u(t)      = u_0 + 2 (omega_E - Omega_dot) dt            two revolutions per node day
    Omega_dot = -3/2 n J2 (R_E / a)^2 cos i                 J2 nodal regression

The second line is the repeat-ground-track condition the constellation is maintained on
(the Performance Standard holds each slot's ground-track equatorial crossing to +-2 deg), so
the Earth-fixed geometry repeats every ``2 pi / (omega_E - Omega_dot)`` (one sidereal day
less ~9 s: 86 155 s, the GPS geometry's known return ~245 s earlier each solar day) and the phase of any date follows from the slot table without accumulating the
error of a Keplerian mean motion over decades.  Positions and velocities are in the
Earth-fixed frame of the orbit unit's ECEF truth (the z axis the Earth's rotation axis);
the velocity is the exact time derivative of the position.

Broadcast errors (:class:`BroadcastErrors`): per satellite a first-order Gauss-Markov
process in radial, along-track and cross-track orbit error and in clock error (m), common
to both receivers; the receivers compute the satellite positions from the broadcast
ephemeris, r_broadcast = r_true + e_orbit, and the pseudorange carries the clock error.
"""

from __future__ import annotations

import math
from datetime import datetime, timezone

import numpy as np

from gnss_fmu.constants import GM_EARTH_M3_S2, J2, OMEGA_EARTH_RAD_S, R_EARTH_M

__all__ = [
    "SPS_SLOTS", "SPS_EPOCH_UTC", "SPS_GHA_RAD", "GPS_SEMI_MAJOR_AXIS_M", "GPS_INCLINATION_RAD",
    "NODAL_RATE_RAD_S", "ARG_LAT_RATE_RAD_S", "REPEAT_PERIOD_S",
    "seconds_since_sps_epoch", "NominalConstellation", "BroadcastErrors",
]

SPS_SLOTS: tuple[tuple[str, float, float], ...] = (
    # slot, RAAN (deg), argument of latitude (deg) at SPS_EPOCH_UTC -- SPS PS 2001, Table 3-1
    ("A1", 272.847, 268.126), ("A2", 272.847, 161.786), ("A3", 272.847, 11.676), ("A4", 272.847, 41.806),
    ("B1", 332.847, 80.956), ("B2", 332.847, 173.336), ("B3", 332.847, 309.976), ("B4", 332.847, 204.376),
    ("C1", 32.847, 111.876), ("C2", 32.847, 11.796), ("C3", 32.847, 339.666), ("C4", 32.847, 241.556),
    ("D1", 92.847, 135.226), ("D2", 92.847, 265.446), ("D3", 92.847, 35.156), ("D4", 92.847, 167.356),
    ("E1", 152.847, 197.046), ("E2", 152.847, 302.596), ("E3", 152.847, 66.066), ("E4", 152.847, 333.686),
    ("F1", 212.847, 238.886), ("F2", 212.847, 345.226), ("F3", 212.847, 105.206), ("F4", 212.847, 135.346),
)
"""The 24 baseline slots: (name, RAAN deg, argument of latitude deg) at the defined epoch."""

SPS_EPOCH_UTC = datetime(1993, 7, 1, 0, 0, 0, tzinfo=timezone.utc)
"""Defined epoch of the slot table (0000Z, 1 July 1993)."""

SPS_GHA_RAD = math.radians((18.0 + 36.0 / 60.0 + 14.4 / 3600.0) * 15.0)
"""Greenwich hour angle at the defined epoch, 18 h 36 min 14.4 s, rad."""

GPS_SEMI_MAJOR_AXIS_M = 26_559_700.0
"""Reference semi-major axis, m (SPS PS: 26 559.7 km)."""

GPS_INCLINATION_RAD = math.radians(55.0)
"""Reference inclination, rad (SPS PS: 55 deg)."""

_N_KEPLER_RAD_S = math.sqrt(GM_EARTH_M3_S2 / GPS_SEMI_MAJOR_AXIS_M**3)

NODAL_RATE_RAD_S = -1.5 * _N_KEPLER_RAD_S * J2 * (R_EARTH_M / GPS_SEMI_MAJOR_AXIS_M) ** 2 * math.cos(GPS_INCLINATION_RAD)
"""Secular J2 regression of the node, Omega_dot = -3/2 n J2 (R_E/a)^2 cos i, rad/s (about -0.0388 deg/day)."""

ARG_LAT_RATE_RAD_S = 2.0 * (OMEGA_EARTH_RAD_S - NODAL_RATE_RAD_S)
"""Rate of the argument of latitude on the repeat ground track (2 revolutions per node day), rad/s."""

REPEAT_PERIOD_S = 2.0 * math.pi / (OMEGA_EARTH_RAD_S - NODAL_RATE_RAD_S)
"""Period after which the Earth-fixed constellation repeats, s."""


def parse_epoch_utc(text: str) -> datetime:
    """An ISO 8601 UTC time (``2012-06-01T00:00:00Z``) as an aware datetime; ``ValueError`` if malformed."""
    stamp = datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    if stamp.tzinfo is None:
        stamp = stamp.replace(tzinfo=timezone.utc)
    return stamp.astimezone(timezone.utc)


def seconds_since_sps_epoch(epoch_utc: str) -> float:
    """UTC seconds from the slot table's epoch to ``epoch_utc`` (leap seconds not counted: < 20 s)."""
    return (parse_epoch_utc(epoch_utc) - SPS_EPOCH_UTC).total_seconds()


class NominalConstellation:
    """The 24 slots as circular orbits in the Earth-fixed frame.

    ``t_s`` of :meth:`states_ecef` is seconds since ``epoch_utc`` (the scenario epoch).

    >>> c = NominalConstellation("1993-07-01T00:00:00Z")
    >>> r, v = c.states_ecef(0.0)
    >>> r.shape, round(float(np.linalg.norm(r[0])), 1)
    ((24, 3), 26559700.0)
    """

    def __init__(self, epoch_utc: str):
        self.names = tuple(s[0] for s in SPS_SLOTS)
        self._lambda0_rad = np.radians([s[1] for s in SPS_SLOTS]) - SPS_GHA_RAD
        self._u0_rad = np.radians([s[2] for s in SPS_SLOTS])
        # phase of the scenario epoch within the repeat period (exact, no long-time rounding)
        self._phase_s = math.fmod(seconds_since_sps_epoch(epoch_utc), REPEAT_PERIOD_S)
        self._cos_i = math.cos(GPS_INCLINATION_RAD)
        self._sin_i = math.sin(GPS_INCLINATION_RAD)

    @property
    def size(self) -> int:
        return len(self.names)

    def angles_rad(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(geographic longitude of the node, argument of latitude) of each slot at ``t_s``, rad."""
        dt_s = self._phase_s + float(t_s)
        lam = self._lambda0_rad + (NODAL_RATE_RAD_S - OMEGA_EARTH_RAD_S) * dt_s
        u = self._u0_rad + ARG_LAT_RATE_RAD_S * dt_s
        return lam, u

    def states_ecef(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Earth-fixed positions (24, 3) m and velocities (24, 3) m/s at ``t_s`` s since the epoch."""
        r, v, _ = self.geometry(t_s)
        return r, v

    def geometry(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(positions (24, 3) m, velocities (24, 3) m/s, orbit frames (24, 3, 3)) at ``t_s``.

        ``frames[k]`` holds the unit radial, along-track and cross-track vectors of slot k (rows).
        With e_R = (cl cu - sl su ci, sl cu + cl su ci, su si) the position is a e_R and the
        velocity a (lambda_dot z x e_R + u_dot e_T), e_T = d e_R / du.
        """
        lam, u = self.angles_rad(t_s)
        cl, sl, cu, su = np.cos(lam), np.sin(lam), np.cos(u), np.sin(u)
        ci, si = self._cos_i, self._sin_i
        frames = np.empty((lam.size, 3, 3))
        frames[:, 0, 0] = cl * cu - sl * su * ci
        frames[:, 0, 1] = sl * cu + cl * su * ci
        frames[:, 0, 2] = su * si
        frames[:, 1, 0] = -cl * su - sl * cu * ci
        frames[:, 1, 1] = -sl * su + cl * cu * ci
        frames[:, 1, 2] = cu * si
        frames[:, 2, 0] = sl * si
        frames[:, 2, 1] = -cl * si
        frames[:, 2, 2] = ci
        e_r, e_t = frames[:, 0], frames[:, 1]
        a = GPS_SEMI_MAJOR_AXIS_M
        lam_dot = NODAL_RATE_RAD_S - OMEGA_EARTH_RAD_S
        v = a * ARG_LAT_RATE_RAD_S * e_t
        v[:, 0] -= a * lam_dot * e_r[:, 1]
        v[:, 1] += a * lam_dot * e_r[:, 0]
        return a * e_r, v, frames


class BroadcastErrors:
    """Broadcast orbit (R, T, N) and clock errors of every satellite: first-order Gauss-Markov, m.

    ``sigma_m`` = (radial, along-track, cross-track, clock) stationary 1-sigma, ``tau_s`` the
    correlation time.  Each :meth:`start` / :meth:`advance` consumes ``4 n_sats`` standard
    normals ``w`` (shape (n_sats, 4)); exact discrete update as :class:`gnss_fmu.error_models.GaussMarkov1`.
    """

    def __init__(self, n_sats: int, *, sigma_m: tuple[float, float, float, float], tau_s: float):
        self._sigma = np.asarray(sigma_m, dtype=float).reshape(1, 4)
        self._tau_s = float(tau_s)
        self._x = np.zeros((n_sats, 4))
        self.n_draws = 4 * n_sats

    def start(self, w: np.ndarray) -> None:
        self._x = self._sigma * w

    def advance(self, dt_s: float, w: np.ndarray) -> None:
        phi = math.exp(-dt_s / self._tau_s)
        q = math.sqrt(-math.expm1(-2.0 * dt_s / self._tau_s))
        self._x = phi * self._x + q * self._sigma * w

    @property
    def orbit_rtn_m(self) -> np.ndarray:
        """Orbit error of each satellite in its own (R, T, N), shape (n_sats, 3), m."""
        return self._x[:, :3]

    @property
    def clock_m(self) -> np.ndarray:
        """Clock error of each satellite as a range, shape (n_sats,), m (adds to the pseudorange)."""
        return self._x[:, 3]

    def orbit_ecef_m(self, frames: np.ndarray) -> np.ndarray:
        """Orbit errors in ECEF, shape (n_sats, 3), from the frames of :meth:`NominalConstellation.geometry`."""
        return np.einsum("sk,skx->sx", self.orbit_rtn_m, frames)
