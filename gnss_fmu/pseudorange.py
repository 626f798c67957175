"""One measurement-level GPS receiver: antenna visibility, channels, pseudoranges, range rates.

Per satellite k and receiver at r (ECEF, the orbit unit's truth), at each solution time:

    rho_k    = |r_k - r| + b + I_k + n_k + m_k + c_k          pseudorange, m
    rhodot_k = e_k . (v_k - v) + bdot + w_k                   range rate, m/s

with r_k, v_k the true satellite state (:class:`~gnss_fmu.constellation.NominalConstellation`),
c_k its broadcast clock error and the receiver's solution using the broadcast position
r_k + e_orbit,k (:class:`~gnss_fmu.constellation.BroadcastErrors`); b, bdot the receiver
clock (a two-state random walk); I_k the L1 ionospheric delay of the plasma above the
receiver (:mod:`gnss_fmu.ionosphere`); n_k the code error, a first-order Gauss-Markov process
per satellite with correlation time ``code_tau`` (the receiver's smoothing of its fixes over
about a minute, paper Sec. II.E; 0 makes it white) and the 1-sigma of a non-coherent
early-minus-late delay lock loop at the satellite's carrier-to-noise density (Kaplan &
Hegarty, Understanding GPS, DLL thermal noise):

    sigma_n = lambda_c sqrt( B d / (2 C/N0) [1 + 2 / ((2 - d) T C/N0)] ),   lambda_c = c / 1.023 MHz,
    C/N0(E) = C/N0_zenith + G_h (1 - sin E) + 20 log10(rho_zenith / rho)   (antenna gain, path loss; dB-Hz)

m_k the multipath error, a first-order Gauss-Markov process per satellite with 1-sigma
a + b exp(-E / 10 deg) (the elevation dependence of RTCA DO-229's airborne multipath model)
and correlation time ``mp_tau``; w_k white range-rate noise.  Noise, multipath and clock are
this receiver's own (independent between receivers); orbit, clock and ionosphere errors are
the same for both.

Visibility and channels (:class:`Channels`): the antenna points to the zenith (the radial
direction), a satellite is visible at elevation E >= mask.  A receiver has ``channels``
channels; a channel freed by a satellite setting below the mask is given to a visible
untracked satellite (highest elevation first, or at random), whose pseudorange enters the
solution only after acquisition (uniform in [0, ``acq_time_max``]) and the decoding of its
ephemeris (subframes 1-3 of the navigation message, 18 s, after waiting for the start of
subframe 1, uniform in [0, 30 s]; IS-GPS-200 frame structure).  These delays are drawn
independently for each receiver, so the two receivers of the formation track different
sets for a while after every rise, and for longer when channels are short.  At the first
solution the receiver is in steady state: it tracks the visible satellites the rule picks.

Every random number comes from this receiver's own generator, a fixed count per solution
time (74 normals, 72 uniforms) whatever is visible, so the streams never depend on the
geometry or on outages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gnss_fmu.constellation import GPS_SEMI_MAJOR_AXIS_M
from gnss_fmu.ionosphere import K_L1_M3, ObliquityTable
from gnss_fmu.measurement_config import MeasurementConfig
from gnss_fmu.point_solution import PointSolution, solve_position, solve_velocity
from gnss_fmu.constants import GM_EARTH_M3_S2

__all__ = [
    "SPEED_OF_LIGHT_M_S", "CA_CHIP_M", "EPHEMERIS_DECODE_S", "SUBFRAME1_PERIOD_S",
    "cn0_dbhz", "dll_noise_m", "multipath_sigma_m", "Channels", "ReceiverFix", "MeasurementReceiver",
]

SPEED_OF_LIGHT_M_S = 299_792_458.0
"""Speed of light in vacuum, m/s."""

CA_CHIP_M = SPEED_OF_LIGHT_M_S / 1.023e6
"""Length of one C/A code chip (1.023 Mchip/s), m."""

EPHEMERIS_DECODE_S = 18.0
"""Time to read subframes 1-3 (ephemeris and clock) of the navigation message, 3 x 6 s (IS-GPS-200)."""

SUBFRAME1_PERIOD_S = 30.0
"""Subframe 1 comes round once per 30-s frame (IS-GPS-200)."""

MULTIPATH_ELEVATION_SCALE_RAD = math.radians(10.0)
"""Elevation scale of the multipath 1-sigma a + b exp(-E / 10 deg) (RTCA DO-229 airborne model)."""

CLOCK_PHASE_NOISE_M_SQRT_S = 0.1
"""Receiver clock: random walk of the bias, m per sqrt(s) (white frequency noise of a TCXO, ~3e-10 at 1 s)."""

CLOCK_FREQUENCY_NOISE_M_S_SQRT_S = 0.01
"""Receiver clock: random walk of the drift, m/s per sqrt(s)."""

GUESS_MAX_AGE_S = 600.0
"""Oldest previous solution used as the initial guess of the iteration, s."""

N_NORMALS_PER_SAT = 3   # code noise, multipath drive, range-rate noise
N_UNIFORMS_PER_SAT = 3  # acquisition time, wait for subframe 1, random pick order


def cn0_dbhz(sin_elev: np.ndarray, range_m: np.ndarray, *, r_rx_m: float, cn0_zenith_dbhz: float,
             gain_horizon_db: float) -> np.ndarray:
    """Carrier-to-noise density, dB-Hz: zenith value, antenna gain roll-off G_h (1 - sin E), path loss re. zenith."""
    zenith_range_m = GPS_SEMI_MAJOR_AXIS_M - r_rx_m
    return cn0_zenith_dbhz + gain_horizon_db * (1.0 - sin_elev) + 20.0 * np.log10(zenith_range_m / range_m)


def dll_noise_m(cn0: np.ndarray, *, bandwidth_hz: float, spacing_chips: float, integration_s: float) -> np.ndarray:
    """1-sigma code tracking noise of a non-coherent early-minus-late DLL, m, at C/N0 ``cn0`` (dB-Hz)."""
    c_n0 = 10.0 ** (np.asarray(cn0) / 10.0)
    d = spacing_chips
    var_chips = bandwidth_hz * d / (2.0 * c_n0) * (1.0 + 2.0 / ((2.0 - d) * integration_s * c_n0))
    return CA_CHIP_M * np.sqrt(var_chips)


def multipath_sigma_m(elev_rad: np.ndarray, *, floor_m: float, low_m: float) -> np.ndarray:
    """1-sigma pseudorange multipath, a + b exp(-E / 10 deg), m."""
    return floor_m + low_m * np.exp(-np.asarray(elev_rad) / MULTIPATH_ELEVATION_SCALE_RAD)


def _gauss_markov_unit(x: np.ndarray, w: np.ndarray, dt_s: float, tau_s: float) -> np.ndarray:
    """Exact update of unit-variance first-order Gauss-Markov states over ``dt_s``; white for ``tau_s`` = 0."""
    if tau_s <= 0.0:
        return w.copy()
    return math.exp(-dt_s / tau_s) * x + math.sqrt(-math.expm1(-2.0 * dt_s / tau_s)) * w


class Channels:
    """Which satellites a receiver tracks and which of them are ready for the solution."""

    def __init__(self, n_sats: int, *, channels: int, rule: str, acq_time_max_s: float):
        if rule not in ("elevation", "random"):
            raise ValueError(f"Channels: unknown selection rule {rule!r}")
        self.n_channels = int(channels)
        self.rule = rule
        self.acq_time_max_s = float(acq_time_max_s)
        self.assigned = np.zeros(n_sats, dtype=bool)
        """A channel works on this satellite (acquiring, decoding or tracking)."""
        self.ready_s = np.full(n_sats, np.inf)
        """Time from which an assigned satellite's pseudorange is usable, s."""
        self.started = False

    def _pick(self, candidates: np.ndarray, elev: np.ndarray, u_pick: np.ndarray, n: int) -> np.ndarray:
        idx = np.flatnonzero(candidates)
        if idx.size == 0 or n <= 0:
            return idx[:0]
        key = -elev[idx] if self.rule == "elevation" else u_pick[idx]
        return idx[np.argsort(key, kind="stable")[:n]]

    def update(self, t_s: float, visible: np.ndarray, elev: np.ndarray, *, uniforms: np.ndarray) -> np.ndarray:
        """Advance to ``t_s`` with the satellites ``visible`` at elevations ``elev`` (rad); returns the
        satellites whose measurements are usable now (bool mask).  ``uniforms`` (3, n_sats): the
        acquisition times, the waits for subframe 1 and the pick order, as fractions in [0, 1)."""
        u_acq, u_frame, u_pick = uniforms
        if not self.started:  # steady state at the first solution: tracking, ephemerides in memory
            chosen = self._pick(visible, elev, u_pick, self.n_channels)
            self.assigned[chosen] = True
            self.ready_s[chosen] = -np.inf
            self.started = True
        else:
            lost = self.assigned & ~visible
            self.assigned[lost] = False
            self.ready_s[lost] = np.inf
            free = self.n_channels - int(np.count_nonzero(self.assigned))
            chosen = self._pick(visible & ~self.assigned, elev, u_pick, free)
            self.assigned[chosen] = True
            self.ready_s[chosen] = (t_s + self.acq_time_max_s * u_acq[chosen]
                                    + SUBFRAME1_PERIOD_S * u_frame[chosen] + EPHEMERIS_DECODE_S)
        return self.assigned & (self.ready_s <= t_s)


@dataclass(frozen=True)
class ReceiverFix:
    """One receiver's solution at one time (NaN values when not valid) and what made it."""

    valid: bool
    r_ecef_m: np.ndarray
    v_ecef_m_s: np.ndarray
    clock_m: float
    used: np.ndarray
    """Satellites in the solution (bool mask over the constellation)."""
    n_used: int
    pdop: float
    """PDOP of the satellites used (NaN with fewer than 4)."""
    solution: PointSolution | None

    @classmethod
    def rejected(cls, used: np.ndarray, *, pdop: float = math.nan, solution: PointSolution | None = None) -> "ReceiverFix":
        """No valid fix from the satellites ``used``: NaN values, ``valid`` false."""
        nan3 = np.full(3, np.nan)
        return cls(False, nan3, nan3.copy(), math.nan, used, int(np.count_nonzero(used)), pdop, solution)


class MeasurementReceiver:
    """A receiver's channels, noise processes, clock and single-point solution."""

    def __init__(self, config: MeasurementConfig, n_sats: int, generator: np.random.Generator):
        self._cfg = config
        self._rng = generator
        self._n = n_sats
        self.channels = Channels(n_sats, channels=config.channels, rule=config.selection,
                                 acq_time_max_s=config.acq_time_max)
        self._code_unit = np.zeros(n_sats)    # unit-variance Gauss-Markov state of each satellite's code error
        self._mp_unit = np.zeros(n_sats)      # unit-variance Gauss-Markov state of each satellite's multipath
        self._clock = np.zeros(2)             # bias (m), drift (m/s)
        self._normals = np.zeros((N_NORMALS_PER_SAT, n_sats))
        self._uniforms = np.zeros((N_UNIFORMS_PER_SAT, n_sats))
        self._t_last_s: float | None = None
        self._last_fix: tuple[float, np.ndarray, np.ndarray, float, float] | None = None
        self._guess: tuple[float, np.ndarray | None, float] | None = None
        self._obliquity: ObliquityTable | None = None

    def advance(self, t_s: float) -> None:
        """Draw this time's random numbers and propagate the noise processes and the clock to ``t_s``."""
        if self._t_last_s is not None and t_s == self._t_last_s:
            return
        z = self._rng.standard_normal(N_NORMALS_PER_SAT * self._n + 2)
        self._uniforms = self._rng.random((N_UNIFORMS_PER_SAT, self._n))
        self._normals = z[:-2].reshape(N_NORMALS_PER_SAT, self._n)
        if self._t_last_s is None:
            self._code_unit = self._normals[0].copy()
            self._mp_unit = self._normals[1].copy()
        else:
            dt = t_s - self._t_last_s
            self._code_unit = _gauss_markov_unit(self._code_unit, self._normals[0], dt, self._cfg.code_tau)
            self._mp_unit = _gauss_markov_unit(self._mp_unit, self._normals[1], dt, self._cfg.mp_tau)
            bias, drift = self._clock
            self._clock = np.array((bias + drift * dt + CLOCK_PHASE_NOISE_M_SQRT_S * math.sqrt(dt) * z[-2],
                                    drift + CLOCK_FREQUENCY_NOISE_M_S_SQRT_S * math.sqrt(dt) * z[-1]))
        self._t_last_s = t_s

    def fix(self, t_s: float, r_m: np.ndarray, v_m_s: np.ndarray, *, sat_r_m: np.ndarray, sat_v_m_s: np.ndarray,
            sat_r_broadcast_m: np.ndarray, sat_clock_error_m: np.ndarray, vtec: float) -> ReceiverFix:
        """Measurements at ``t_s`` from the true state (r, v) and their least-squares solution (call after :meth:`advance`)."""
        cfg = self._cfg
        d = sat_r_m - r_m
        rng = np.sqrt(np.einsum("ij,ij->i", d, d))
        los = d / rng[:, None]
        r_norm = math.sqrt(float(r_m @ r_m))
        sin_e = los @ (r_m / r_norm)
        elev = np.arcsin(np.clip(sin_e, -1.0, 1.0))
        visible = elev >= math.radians(cfg.mask_deg)
        used = self.channels.update(t_s, visible, elev, uniforms=self._uniforms)
        n_used = int(np.count_nonzero(used))
        if n_used < 4:
            return ReceiverFix.rejected(used)
        if self._obliquity is None:
            self._obliquity = ObliquityTable(r_rx_m=r_norm, topside_scale_height_m=cfg.iono_topside_scale_height,
                                             plasmasphere_scale_height_m=cfg.iono_plasmasphere_scale_height,
                                             plasmasphere_fraction=cfg.iono_plasmasphere_fraction)
        e_u, rng_u, los_u = elev[used], rng[used], los[used]
        cn0 = cn0_dbhz(sin_e[used], rng_u, r_rx_m=r_norm, cn0_zenith_dbhz=cfg.cn0_zenith_dbhz,
                       gain_horizon_db=cfg.antenna_gain_horizon_db)
        sigma_code = dll_noise_m(cn0, bandwidth_hz=cfg.dll_bandwidth, spacing_chips=cfg.dll_spacing_chips,
                                 integration_s=cfg.dll_integration_time)
        sigma_mp = multipath_sigma_m(e_u, floor_m=cfg.mp_sigma_floor, low_m=cfg.mp_sigma_low)
        iono = K_L1_M3 * vtec * self._obliquity(e_u)
        bias, drift = self._clock
        rho = (rng_u + bias + iono + sigma_code * self._code_unit[used] + sigma_mp * self._mp_unit[used]
               + sat_clock_error_m[used])
        rhodot = (np.einsum("ij,ij->i", los_u, sat_v_m_s[used] - v_m_s) + drift
                  + cfg.range_rate_sigma * self._normals[2, used])
        if self._guess is None or self._guess[0] != t_s:  # the same instant again: the same iteration
            self._guess = (t_s, *self._initial_guess(t_s))
        _, r0, b0 = self._guess
        try:
            sol = solve_position(sat_r_broadcast_m[used], rho, r0_m=r0, clock0_m=b0)
            v_sol, drift_sol = solve_velocity(sat_v_m_s[used], rhodot, sol)
        except np.linalg.LinAlgError:
            return ReceiverFix.rejected(used)
        pdop = sol.pdop
        ok = sol.converged and pdop <= cfg.pdop_max and bool(np.all(np.isfinite(sol.r_ecef_m)))
        if sol.converged:
            self._last_fix = (t_s, sol.r_ecef_m, v_sol, sol.clock_m, drift_sol)
        if not ok:
            return ReceiverFix.rejected(used, pdop=pdop, solution=sol)
        return ReceiverFix(True, sol.r_ecef_m, v_sol, sol.clock_m, used, n_used, pdop, sol)

    def _initial_guess(self, t_s: float) -> tuple[np.ndarray | None, float]:
        """The last converged solution moved on by its velocity and the central gravity (the Earth's
        centre before any, or when it is older than :data:`GUESS_MAX_AGE_S`)."""
        if self._last_fix is None or t_s - self._last_fix[0] > GUESS_MAX_AGE_S:
            return None, 0.0
        t0, r0, v0, b0, bdot0 = self._last_fix
        dt = t_s - t0
        r0_norm = math.sqrt(float(r0 @ r0))
        return r0 + v0 * dt - (0.5 * GM_EARTH_M3_S2 * dt * dt / r0_norm**3) * r0, b0 + bdot0 * dt
