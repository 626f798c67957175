"""The gnss unit's model: two receivers, the ISL, scripted outages and outliers.

Plain Python, no FMI.  :class:`GnssModel` is configured once from a validated
:class:`~gnss_fmu.config.GnssConfig` and then called with :meth:`GnssModel.update` at each
solution time with the orbit unit's ECEF truth; it returns a :class:`GnssOutput`.

Two receiver models, chosen by ``GnssConfig.model``: "measurement" forms pseudoranges and
range rates to a GPS constellation and solves them (:mod:`gnss_fmu.measurement_model`);
"statistical" (the default) adds a generated error to the truth, below.  Outages, outliers
and the ISL act the same way on both.

Statistical error model (per receiver, per RTN axis, docs/gnss.md):
    e = GM(sigma_gm, tau) + white(sigma_w) [+ bias, leader only] [+ outlier in its windows]
    sigma_gm^2 = (1 - f) s^2,  sigma_w^2 = f s^2,  s = sigma_rel / sqrt(2 (1 - rho))
so that the relative-position error e_leader - e_chaser has per-axis standard deviation
sigma_rel (Table 2) and mean equal to the bias.

The random streams advance at every solution time whether or not a solution is
delivered, so scripted outages and outliers never change the other samples' values.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from gnss_fmu.config import GnssConfig
from gnss_fmu.windows import Window
from gnss_fmu.error_models import ConstantBias, GaussMarkov1, WhiteNoise
from gnss_fmu.frames import rtn_basis_ecef
from gnss_fmu.isl import IslLink, separation_m
from gnss_fmu.measurement_model import MeasurementReceivers, PairFix
from gnss_fmu.receiver import CorrelatedPairNormals, Receiver

__all__ = ["TruthEcef", "GnssOutput", "GnssModel"]

_NAN3 = np.full(3, np.nan)


class TruthEcef(NamedTuple):
    """True Earth-fixed states of both satellites at one time (m, m/s); a named tuple (one per step)."""

    leader_r_ecef_m: np.ndarray
    leader_v_ecef_m_s: np.ndarray
    chaser_r_ecef_m: np.ndarray
    chaser_v_ecef_m_s: np.ndarray


class GnssOutput(NamedTuple):
    """What the chaser's flight software receives at one time (NaN values when invalid).

    ``leader_*`` is the leader's solution as delivered over the ISL; the ``*_err_*`` fields
    are diagnostics (the error actually applied, RTN of that satellite; NaN when the
    receiver produced nothing) for tests, not FMU outputs.  Immutable; a named tuple rather
    than a frozen dataclass because one is made at every step (built in about a tenth of the time).
    """

    leader_nav_r_ecef_m: np.ndarray
    leader_nav_v_ecef_m_s: np.ndarray
    leader_nav_valid: bool
    chaser_nav_r_ecef_m: np.ndarray
    chaser_nav_v_ecef_m_s: np.ndarray
    chaser_nav_valid: bool
    isl_range_m: float
    leader_err_pos_rtn_m: np.ndarray
    chaser_err_pos_rtn_m: np.ndarray
    leader_err_vel_rtn_m_s: np.ndarray
    chaser_err_vel_rtn_m_s: np.ndarray
    leader_sats_used: int = 0
    """Satellites in the leader receiver's solution (measurement model; 0 without a solution and in the statistical model)."""
    chaser_sats_used: int = 0
    """Satellites in the chaser receiver's solution (as above)."""
    leader_pdop: float = math.nan
    """PDOP of the leader receiver's satellites (measurement model; NaN with fewer than 4 and in the statistical model)."""
    chaser_pdop: float = math.nan
    """PDOP of the chaser receiver's satellites (as above)."""
    shared_sats: int = 0
    """Satellites used by both solutions (0 unless both receivers delivered one)."""
    fixes: PairFix | None = None
    """The measurement model's fixes (diagnostics for tests and plots; None in the statistical model)."""


def _in_any(windows: tuple[Window, ...], t_s: float) -> bool:
    if not windows:
        return False
    return any(w.contains(t_s) for w in windows)


class GnssModel:
    """Both receivers and the ISL.  Call :meth:`update` with strictly increasing times."""

    def __init__(self, config: GnssConfig):
        self._config = config
        f = config.white_fraction
        tau = config.gm_tau
        s_pos = np.array(config.pos_sigma_rx_rtn)
        s_vel = np.array(config.vel_sigma_rx_rtn)

        def receiver(bias) -> Receiver:
            pos_terms = [GaussMarkov1(s_pos * math.sqrt(1.0 - f), tau_s=tau), WhiteNoise(s_pos * math.sqrt(f))]
            if bias is not None:
                pos_terms.append(ConstantBias(bias))
            vel_terms = [GaussMarkov1(s_vel * math.sqrt(1.0 - f), tau_s=tau), WhiteNoise(s_vel * math.sqrt(f))]
            return Receiver(pos_terms=pos_terms, vel_terms=vel_terms)

        self._leader = receiver(config.pos_bias_rel_rtn)
        self._chaser = receiver(None)
        self._noise = CorrelatedPairNormals(config.seed, config.rx_correlation)
        self._isl = IslLink(max_range_m=config.isl_max_range, outages=config.windows("isl_outages"))
        self._rx_outages = {who: config.windows(f"{who}_rx_outages") for who in ("leader", "chaser")}
        self._outlier_windows = {who: config.windows(f"{who}_outlier_windows") for who in ("leader", "chaser")}
        self._outlier_rtn = {who: np.array(config.outlier_rtn(who)) for who in ("leader", "chaser")}
        self._t_last_s: float | None = None
        self._measured = (MeasurementReceivers(config.measurement, seed=config.seed)
                          if config.model == "measurement" else None)

    @property
    def config(self) -> GnssConfig:
        return self._config

    def _advance_errors(self, t_s: float) -> None:
        if not math.isfinite(t_s):
            raise ValueError(f"gnss: non-finite solution time {t_s!r}")
        if self._t_last_s is None:
            w_l, w_c = self._noise.draw_floats(self._leader.n_draws)
            self._leader.start(w_l)
            self._chaser.start(w_c)
        else:
            dt_s = t_s - self._t_last_s
            if dt_s < 0.0:
                raise ValueError(f"gnss: time went backwards, {t_s!r} s after {self._t_last_s!r} s")
            if dt_s == 0.0:
                return  # same instant again: same errors, solution recomputed from the inputs
            w_l, w_c = self._noise.draw_floats(self._leader.n_draws)
            self._leader.advance(dt_s, w_l)
            self._chaser.advance(dt_s, w_c)
        self._t_last_s = t_s

    def _solve(self, who: str, rx: Receiver, t_s: float, r, v):
        """(r_nav, v_nav, valid, err_pos, err_vel) of one receiver, NaN when it has no solution."""
        if _in_any(self._rx_outages[who], t_s):
            return _NAN3.copy(), _NAN3.copy(), False, _NAN3.copy(), _NAN3.copy()
        outlier = self._outlier_rtn[who] if _in_any(self._outlier_windows[who], t_s) else None
        try:
            s = rx.solution(r, v, outlier)
        except ValueError:  # non-finite or degenerate state (the Hill frame refuses it): no solution rather than garbage
            return _NAN3.copy(), _NAN3.copy(), False, _NAN3.copy(), _NAN3.copy()
        return s.r_ecef_m, s.v_ecef_m_s, True, s.err_pos_rtn_m, s.err_vel_rtn_m_s

    def _solve_measured(self, who: str, fixes: PairFix, t_s: float, r, v):
        """(r_nav, v_nav, valid, err_pos, err_vel, n_used, pdop) of one measurement-level receiver."""
        fix = fixes.of(who)
        if fix is None or _in_any(self._rx_outages[who], t_s):
            return _NAN3.copy(), _NAN3.copy(), False, _NAN3.copy(), _NAN3.copy(), 0, math.nan
        if not fix.valid:
            return _NAN3.copy(), _NAN3.copy(), False, _NAN3.copy(), _NAN3.copy(), fix.n_used, fix.pdop
        try:
            m = rtn_basis_ecef(r, v)
        except ValueError:
            return _NAN3.copy(), _NAN3.copy(), False, _NAN3.copy(), _NAN3.copy(), 0, math.nan
        r_nav = fix.r_ecef_m
        if _in_any(self._outlier_windows[who], t_s):
            r_nav = r_nav + m @ self._outlier_rtn[who]
        err_pos = m.T @ (r_nav - np.asarray(r, dtype=float))
        err_vel = m.T @ (fix.v_ecef_m_s - np.asarray(v, dtype=float))
        return r_nav, fix.v_ecef_m_s.copy(), True, err_pos, err_vel, fix.n_used, fix.pdop

    def update(self, t_s: float, truth: TruthEcef) -> GnssOutput:
        """Navigation solutions of both receivers at ``t_s`` (s since epoch) from the truth at ``t_s``."""
        if self._measured is not None:
            return self._update_measured(float(t_s), truth)
        self._advance_errors(float(t_s))
        l_r, l_v, l_ok, l_ep, l_ev = self._solve("leader", self._leader, t_s,
                                                 truth.leader_r_ecef_m, truth.leader_v_ecef_m_s)
        c_r, c_v, c_ok, c_ep, c_ev = self._solve("chaser", self._chaser, t_s,
                                                 truth.chaser_r_ecef_m, truth.chaser_v_ecef_m_s)
        return self._deliver(t_s, truth, (l_r, l_v, l_ok, l_ep, l_ev), (c_r, c_v, c_ok, c_ep, c_ev))

    def _update_measured(self, t_s: float, truth: TruthEcef) -> GnssOutput:
        fixes = self._measured.update(t_s, {"leader": (truth.leader_r_ecef_m, truth.leader_v_ecef_m_s),
                                            "chaser": (truth.chaser_r_ecef_m, truth.chaser_v_ecef_m_s)})
        *leader, l_n, l_pdop = self._solve_measured("leader", fixes, t_s, truth.leader_r_ecef_m, truth.leader_v_ecef_m_s)
        *chaser, c_n, c_pdop = self._solve_measured("chaser", fixes, t_s, truth.chaser_r_ecef_m, truth.chaser_v_ecef_m_s)
        shared = fixes.shared if (leader[2] and chaser[2]) else 0
        return self._deliver(t_s, truth, tuple(leader), tuple(chaser), sats=(l_n, c_n), pdop=(l_pdop, c_pdop),
                             shared=shared, fixes=fixes)

    def _deliver(self, t_s: float, truth: TruthEcef, leader: tuple, chaser: tuple, *, sats=(0, 0),
                 pdop=(math.nan, math.nan), shared: int = 0, fixes: PairFix | None = None) -> GnssOutput:
        """The output with the ISL applied to the leader's solution."""
        l_r, l_v, l_ok, l_ep, l_ev = leader
        c_r, c_v, c_ok, c_ep, c_ev = chaser
        rng = separation_m(truth.leader_r_ecef_m, truth.chaser_r_ecef_m)
        if l_ok and not self._isl.is_up(t_s, rng):
            l_r, l_v, l_ok = _NAN3.copy(), _NAN3.copy(), False
        return GnssOutput(
            leader_nav_r_ecef_m=l_r, leader_nav_v_ecef_m_s=l_v, leader_nav_valid=l_ok,
            chaser_nav_r_ecef_m=c_r, chaser_nav_v_ecef_m_s=c_v, chaser_nav_valid=c_ok,
            isl_range_m=rng,
            leader_err_pos_rtn_m=l_ep, chaser_err_pos_rtn_m=c_ep,
            leader_err_vel_rtn_m_s=l_ev, chaser_err_vel_rtn_m_s=c_ev,
            leader_sats_used=int(sats[0]), chaser_sats_used=int(sats[1]),
            leader_pdop=float(pdop[0]), chaser_pdop=float(pdop[1]), shared_sats=int(shared), fixes=fixes,
        )
