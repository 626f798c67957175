"""One GNSS receiver's navigation solution, and the correlated noise of the receiver pair.

A :class:`Receiver` composes :class:`~gnss_fmu.error_models.ErrorTerm` objects into a
position error and a velocity error, both expressed in the satellite's own Hill frame
(R/T/N, Eq. 5 with the inertial velocity of Eq. 45), and adds them to the Earth-fixed
truth:

    r_nav = r_EF + M (e_pos + outlier),   v_nav = v_EF + M e_vel,   M = [e_R e_T e_N] (ECEF axes)

The velocity error is applied to the Earth-fixed velocity (the difference from the
inertial one, omega_E x e_pos, is below 1e-3 m/s for 13 m of position error).  It is an
independent process, not the derivative of the position error: a receiver's velocity comes
from Doppler / carrier-phase rates, its position from pseudoranges, and the derivative of a
Gauss-Markov position error (not defined for the continuous process; about 0.5 m/s as a
10-s finite difference of 9 m with tau = 60 s) is not what a receiver outputs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from gnss_fmu.error_models import ErrorTerm
from gnss_fmu.frames import rtn_basis_ecef

__all__ = ["Receiver", "ReceiverSample", "CorrelatedPairNormals"]


@dataclass(frozen=True)
class ReceiverSample:
    """One receiver output: ECEF solution (m, m/s) and the errors that made it (RTN)."""

    r_ecef_m: np.ndarray
    v_ecef_m_s: np.ndarray
    err_pos_rtn_m: np.ndarray
    err_vel_rtn_m_s: np.ndarray


class Receiver:
    """Sum of position error terms and of velocity error terms (each 3-vectors, RTN).

    ``draws`` handed to :meth:`start` / :meth:`advance` hold :attr:`n_draws` standard-normal
    numbers, consumed in the order position terms then velocity terms.
    """

    def __init__(self, *, pos_terms: Sequence[ErrorTerm], vel_terms: Sequence[ErrorTerm]):
        self._pos_terms = tuple(pos_terms)
        self._vel_terms = tuple(vel_terms)
        self._err_pos = np.full(3, np.nan)
        self._err_vel = np.full(3, np.nan)
        self._started = False
        self._n_draws = sum(t.n_draws for t in self._pos_terms + self._vel_terms)

    @property
    def n_draws(self) -> int:
        """Standard-normal numbers one sample consumes."""
        return self._n_draws

    @property
    def started(self) -> bool:
        return self._started

    def _sample(self, draws, step) -> None:
        draws = draws.tolist() if isinstance(draws, np.ndarray) else list(draws)
        if len(draws) != self.n_draws:
            raise ValueError(f"Receiver: expected {self.n_draws} draws, got {len(draws)}")
        i = 0
        sums = []
        for terms in (self._pos_terms, self._vel_terms):
            t0 = t1 = t2 = 0.0
            for term in terms:
                x0, x1, x2 = step(term, draws[i:i + term.n_draws])
                t0, t1, t2 = t0 + x0, t1 + x1, t2 + x2
                i += term.n_draws
            sums.append(np.array((t0, t1, t2)))
        self._err_pos, self._err_vel = sums

    def start(self, draws) -> None:
        """Draw the first (stationary) error sample (``draws``: an array or a list of floats)."""
        self._sample(draws, lambda term, w: term.start_floats(w))
        self._started = True

    def advance(self, dt_s: float, draws) -> None:
        """Propagate the errors by ``dt_s`` (s, > 0)."""
        if not self._started:
            raise RuntimeError("Receiver: advance() before start()")
        self._sample(draws, lambda term, w: term.advance_floats(dt_s, w))

    def solution(self, r_ecef_m: np.ndarray, v_ecef_m_s: np.ndarray,
                 outlier_rtn_m: np.ndarray | None = None) -> ReceiverSample:
        """Navigation solution from the truth with the current errors (and an optional outlier jump)."""
        m = rtn_basis_ecef(r_ecef_m, v_ecef_m_s)
        e_pos = self._err_pos if outlier_rtn_m is None else self._err_pos + outlier_rtn_m
        return ReceiverSample(
            r_ecef_m=np.asarray(r_ecef_m, dtype=float) + m @ e_pos,
            v_ecef_m_s=np.asarray(v_ecef_m_s, dtype=float) + m @ self._err_vel,
            err_pos_rtn_m=e_pos.copy(),
            err_vel_rtn_m_s=self._err_vel.copy(),
        )


class CorrelatedPairNormals:
    """Standard-normal driving samples for two receivers with correlation ``rho`` (0 <= rho < 1).

    Three independent numpy ``Generator`` streams spawned from ``SeedSequence(seed)``:
    common, leader, chaser.  ``w_who = sqrt(rho) c + sqrt(1 - rho) u_who``, so each
    ``w`` is standard normal and corr(w_leader, w_chaser) = rho, component by component.
    Every call consumes ``n`` numbers from each stream whatever ``rho`` is.
    """

    def __init__(self, seed: int, rho: float):
        if not 0.0 <= rho < 1.0:
            raise ValueError(f"CorrelatedPairNormals: rho must be in [0, 1), got {rho!r}")
        common, leader, chaser = np.random.SeedSequence(seed).spawn(3)
        self._common = np.random.Generator(np.random.PCG64(common))
        self._leader = np.random.Generator(np.random.PCG64(leader))
        self._chaser = np.random.Generator(np.random.PCG64(chaser))
        self._a = np.sqrt(rho)
        self._b = np.sqrt(1.0 - rho)

    def draw(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(w_leader, w_chaser), each of shape (n,)."""
        c = self._common.standard_normal(n)
        u_l = self._leader.standard_normal(n)
        u_c = self._chaser.standard_normal(n)
        return self._a * c + self._b * u_l, self._a * c + self._b * u_c
