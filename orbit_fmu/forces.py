"""Force model and Earth orientation of the orbit unit, on brahe (no network access).

Each perturbation is one switch of :class:`~orbit_fmu.config.OrbitConfig`; this module
only translates the configuration into brahe's ``ForceModelConfig`` and owns the
data providers (Earth orientation parameters and space weather files bundled in
brahe's wheel). brahe's ``initialize_eop()`` / ``initialize_sw()`` are never called:
they download.
"""

from __future__ import annotations

import datetime as _dt
import functools
import os
from dataclasses import dataclass

import brahe as bh
import numpy as np

from .config import OrbitConfig, SpacecraftConfig

PARAM_MASS, PARAM_DRAG_AREA, PARAM_CD, PARAM_SRP_AREA, PARAM_CR = range(5)
"""Indices of brahe's parameter vector [mass, drag_area, Cd, srp_area, Cr]."""

BPN_NODE_S = 600.0
"""Spacing of the cached bias-precession-nutation matrices, s (see EarthOrientation)."""


@functools.cache
def _bundled_providers() -> tuple["bh.FileEOPProvider", "bh.FileSpaceWeatherProvider"]:
    """brahe's bundled EOP (held beyond its end) and space-weather files, parsed once per
    process (~40 ms; installing the parsed providers costs ~4 ms)."""
    return (bh.FileEOPProvider.from_default_standard(True, "Hold"),
            bh.FileSpaceWeatherProvider.from_default_file())


def use_bundled_data() -> None:
    """Point brahe at the EOP and space-weather files shipped in its wheel.

    Sets ``BRAHE_NETWORK_MODE=offline`` unless the caller chose a mode, so that no
    brahe call of this process can download anything. Idempotent; the files are read once
    per process, the global providers installed again at each call.
    """
    os.environ.setdefault("BRAHE_NETWORK_MODE", "offline")
    eop, space_weather = _bundled_providers()
    bh.set_global_eop_provider_from_file_provider(eop)
    bh.set_global_space_weather_provider(space_weather)


MJD_EPOCH_UTC = _dt.datetime(1858, 11, 17, tzinfo=_dt.timezone.utc)
"""Modified Julian Date 0 (the bundled files' time scale), UTC."""


def _utc_of_mjd(mjd: float) -> _dt.datetime:
    return MJD_EPOCH_UTC + _dt.timedelta(days=float(mjd))


@dataclass(frozen=True)
class DataSpan:
    """What the bundled Earth-orientation and space-weather files cover, as UTC dates.

    ``*_first`` .. ``*_last``: the whole file (observed and predicted values); ``*_observed``:
    the last day of measured values, beyond which the file holds predictions.
    """

    eop_first: _dt.datetime
    eop_observed: _dt.datetime
    eop_last: _dt.datetime
    space_weather_first: _dt.datetime
    space_weather_observed: _dt.datetime
    space_weather_last: _dt.datetime

    def problem(self, start: _dt.datetime, end: _dt.datetime) -> str | None:
        """Why a run from ``start`` to ``end`` (UTC) cannot use the files, or None when it can."""
        for what, first, last in (("Earth orientation", self.eop_first, self.eop_last),
                                  ("space weather", self.space_weather_first, self.space_weather_last)):
            if start < first or end > last:
                return (f"({_day(start)} to {_day(end)}) lies outside the {what} data brahe ships "
                        f"({_day(first)} to {_day(last)}): choose an epoch inside it")
        return None

    def notes(self, start: _dt.datetime, end: _dt.datetime) -> tuple[str, ...]:
        """What a run from ``start`` to ``end`` takes from predictions rather than measurements."""
        out = []
        if end > self.eop_observed:
            out.append(f"Earth orientation after {_day(self.eop_observed)} is the bundled file's prediction")
        if end > self.space_weather_observed:
            out.append(f"space weather after {_day(self.space_weather_observed)} is the bundled file's prediction")
        return tuple(out)


def _day(t: _dt.datetime) -> str:
    return t.strftime("%Y-%m-%d")


@functools.cache
def bundled_data_span() -> DataSpan:
    """The span of brahe's bundled EOP (IERS finals, observed then predicted) and CSSI space-weather files."""
    eop, sw = _bundled_providers()
    return DataSpan(
        eop_first=_utc_of_mjd(eop.mjd_min()), eop_observed=_utc_of_mjd(eop.mjd_last_lod()),
        eop_last=_utc_of_mjd(eop.mjd_max()),
        space_weather_first=_utc_of_mjd(sw.mjd_min()), space_weather_observed=_utc_of_mjd(sw.mjd_last_observed()),
        space_weather_last=_utc_of_mjd(sw.mjd_max()),
    )


def spacecraft_params(sc: SpacecraftConfig) -> np.ndarray:
    """brahe's parameter vector [mass kg, drag area m2, Cd, SRP area m2, Cr]."""
    return np.array([sc.mass, sc.drag_area, sc.cd, sc.srp_area, sc.cr], dtype=float)


def force_model(cfg: OrbitConfig) -> "bh.ForceModelConfig":
    """brahe force model of ``cfg``: EGM2008 n x n (or point mass), NRLMSISE-00 drag,
    SRP with conical shadow, Sun and Moon (brahe's analytical ephemerides, bundled),
    relativity; Earth orientation IAU 2006/2000A with the bundled EOP (full rotation).
    """
    src = bh.ParameterSource
    if cfg.gravity_degree >= 2:
        gravity = bh.GravityConfiguration(degree=cfg.gravity_degree, order=cfg.gravity_degree)
    else:
        gravity = bh.GravityConfiguration.point_mass()
    kwargs = {
        "gravity": gravity,
        "relativity": bool(cfg.relativity_enabled),
        "mass": src.parameter_index(PARAM_MASS),
    }
    if cfg.drag_enabled:
        kwargs["drag"] = bh.DragConfiguration(
            model=bh.AtmosphericModel.NRLMSISE00,
            area=src.parameter_index(PARAM_DRAG_AREA),
            cd=src.parameter_index(PARAM_CD))
    if cfg.srp_enabled:
        kwargs["srp"] = bh.SolarRadiationPressureConfiguration(
            area=src.parameter_index(PARAM_SRP_AREA),
            cr=src.parameter_index(PARAM_CR),
            eclipse_model=bh.EclipseModel.CONICAL)
    if cfg.third_body_enabled:
        # LowPrecision = brahe's analytical Sun/Moon series (no SPICE kernel download).
        kwargs["third_body"] = [
            bh.ThirdBodyConfiguration(bh.ThirdBody.SUN, ephemeris_source=bh.EphemerisSource.LowPrecision),
            bh.ThirdBodyConfiguration(bh.ThirdBody.MOON, ephemeris_source=bh.EphemerisSource.LowPrecision),
        ]
    return bh.ForceModelConfig(**kwargs)


def propagation_config(cfg: OrbitConfig) -> "bh.NumericalPropagationConfig":
    """RKF78 (adaptive Runge-Kutta-Fehlberg 7(8); not RKN1210, which must not carry drag)
    with the configured tolerances, storing accelerations for quintic Hermite output.

    RKF78 rather than brahe's default DP54: at the accuracy needed (< 1 mm after a day in
    the two-body case) it takes ~6x fewer force evaluations (docs/orbit-convergence.md).
    """
    return (bh.NumericalPropagationConfig.with_method(bh.IntegrationMethod.RKF78)
            .with_abs_tol(cfg.abs_tol)
            .with_rel_tol(cfg.rel_tol)
            .with_store_accelerations(True))


class EarthOrientation:
    """GCRF -> ITRF transformation, the same IAU 2006/2000A model and EOP as the force model.

    R(t) = W(t) E(t) Q(t) (brahe's polar_motion, earth_rotation, bias_precession_nutation).
    Q, which costs ~35 us an evaluation, is taken at nodes every ``BPN_NODE_S`` s and
    interpolated linearly (error < 1e-12 rad, a few micrometres at the orbit radius;
    tests check against ``brahe.state_gcrf_to_itrf``); E and W (~1 us together) are evaluated
    at each epoch.  v_itrf = W (E Q v - omega x E Q r), omega = (0, 0, OMEGA_EARTH) (brahe's
    convention).

    Many epochs at once (:meth:`gcrf_to_itrf_batch`): numpy's operations on small arrays cost
    ~0.5-1 us a call whatever their size, so the products of all epochs are formed together
    (stacked matrix products: numpy calls the same BLAS product for each epoch as for one, the
    same bits; bench/profile-orbit.md).
    """

    def __init__(self, epoch0: "bh.Epoch") -> None:
        self._epoch0 = epoch0
        self._nodes: dict[int, np.ndarray] = {}
        self._omega_z = float(bh.OMEGA_EARTH)

    def _bpn_node(self, k: int) -> np.ndarray:
        q = self._nodes.get(k)
        if q is None:
            if len(self._nodes) > 8:
                self._nodes.clear()
            q = np.asarray(bh.bias_precession_nutation(self._epoch0 + k * BPN_NODE_S))
            self._nodes[k] = q
        return q

    def _bpn(self, times_s: np.ndarray) -> np.ndarray:
        """Q at ascending epochs (K x 3 x 3): Q_k + f (Q_k+1 - Q_k), f the fraction of node interval k
        (Q_k itself where f = 0)."""
        k = np.floor(times_s / BPN_NODE_S)
        f = (times_s / BPN_NODE_S - k)[:, None, None]
        first = int(k[0])
        idx = (k - first).astype(int)
        nodes = np.array([self._bpn_node(first + i) for i in range(int(idx[-1]) + 2)])
        q0 = nodes[idx]
        return np.where(f == 0.0, q0, q0 + f * (nodes[1:] - nodes[:-1])[idx])

    def rotations(self, times_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(E, W, Q), each K x 3 x 3, at K ascending epochs (s after epoch0); R_gcrf_to_itrf = W E Q."""
        e, w = [], []
        for t in times_s:
            epc = self._epoch0 + t
            e.append(bh.earth_rotation(epc))
            w.append(bh.polar_motion(epc))
        return np.array(e), np.array(w), self._bpn(np.asarray(times_s, dtype=float))

    def gcrf_to_itrf_batch(self, times_s, states_gcrf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """ITRF positions (m) and velocities (m/s), each K x n x 3, of GCRF states (K x n x 6,
        C-contiguous: n satellites at each of K ascending epochs, s after epoch0)."""
        e, w, q = self.rotations(times_s)
        eq = e @ q
        x = states_gcrf
        k, n = x.shape[:2]
        pef = x.reshape(k, 2 * n, 3) @ eq.transpose(0, 2, 1)   # rows r_1, v_1, r_2, v_2, ... (E Q)
        r_pef, v_pef = pef[:, 0::2], pef[:, 1::2]
        om = self._omega_z
        dv = np.empty((k, n, 3))  # v_pef - omega x r_pef, omega x r = (-om r_y, om r_x, 0)
        dv[..., 0] = v_pef[..., 0] - -om * r_pef[..., 1]
        dv[..., 1] = v_pef[..., 1] - om * r_pef[..., 0]
        dv[..., 2] = v_pef[..., 2] - 0.0
        return x[..., :3] @ (w @ eq).transpose(0, 2, 1), dv @ w.transpose(0, 2, 1)

    def gcrf_to_itrf(self, t_s: float, states_gcrf: np.ndarray) -> np.ndarray:
        """ITRF states (n x 6, m, m/s) of GCRF states (n x 6, or one 6-vector) at t_s seconds after epoch0."""
        x = np.ascontiguousarray(np.atleast_2d(states_gcrf), dtype=float)
        r, v = self.gcrf_to_itrf_batch([t_s], x[None])
        return np.concatenate((r[0], v[0]), axis=1)
