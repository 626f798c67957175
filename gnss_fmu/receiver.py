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

from typing import NamedTuple, Sequence

import numpy as np

from gnss_fmu.error_models import ErrorTerm
from gnss_fmu.frames import rtn_axes_ecef

__all__ = ["Receiver", "ReceiverSample", "CorrelatedPairNormals"]


class ReceiverSample(NamedTuple):
    """One receiver output: ECEF solution (m, m/s) and the errors that made it (RTN); a named tuple (one per receiver and step)."""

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
        self._errors = np.full((2, 3), np.nan)
        """Rows: position error (m), velocity error (m/s), RTN."""
        self._started = False
        self._n_draws = sum(t.n_draws for t in self._pos_terms + self._vel_terms)
        plan, i = [], 0
        for terms in (self._pos_terms, self._vel_terms):
            group = []
            for term in terms:
                group.append((term, i, i + term.n_draws))
                i += term.n_draws
            plan.append(tuple(group))
        self._plan = tuple(plan)
        """Per error (position, velocity): (term, first draw, end of its draws)."""

    @property
    def n_draws(self) -> int:
        """Standard-normal numbers one sample consumes."""
        return self._n_draws

    @property
    def started(self) -> bool:
        return self._started

    def _sample(self, draws, dt_s: float | None) -> None:
        """Sum the terms' next samples (their first with ``dt_s`` None) from ``draws``, in plain floats."""
        draws = draws.tolist() if isinstance(draws, np.ndarray) else list(draws)
        if len(draws) != self._n_draws:
            raise ValueError(f"Receiver: expected {self._n_draws} draws, got {len(draws)}")
        sums = []
        for terms in self._plan:
            t0 = t1 = t2 = 0.0
            for term, i, j in terms:
                x0, x1, x2 = term.start_floats(draws[i:j]) if dt_s is None else term.advance_floats(dt_s, draws[i:j])
                t0 += x0
                t1 += x1
                t2 += x2
            sums.append((t0, t1, t2))
        self._errors = np.array(sums)

    def start(self, draws) -> None:
        """Draw the first (stationary) error sample (``draws``: an array or a list of floats)."""
        self._sample(draws, None)
        self._started = True

    def advance(self, dt_s: float, draws) -> None:
        """Propagate the errors by ``dt_s`` (s, > 0)."""
        if not self._started:
            raise RuntimeError("Receiver: advance() before start()")
        self._sample(draws, dt_s)

    def solution(self, r_ecef_m, v_ecef_m_s, outlier_rtn_m: np.ndarray | None = None) -> ReceiverSample:
        """Navigation solution from the truth with the current errors (and an optional outlier jump).

        Both errors are rotated to ECEF in one matrix product, ``[e_pos; e_vel] @ [e_R; e_T; e_N]``
        (row i of the result is ``M @ e_i``: the same fused multiply-adds, in the same order, as
        numpy's ``M @ e_i``, so the same bits).
        """
        truth = np.array((r_ecef_m, v_ecef_m_s), dtype=float)
        axes = np.array(rtn_axes_ecef(*truth.tolist()))
        errors = self._errors.copy()
        if outlier_rtn_m is not None:
            errors[0] += outlier_rtn_m
        r_nav, v_nav = truth + errors.dot(axes)
        return ReceiverSample(r_ecef_m=r_nav, v_ecef_m_s=v_nav, err_pos_rtn_m=errors[0], err_vel_rtn_m_s=errors[1])


BLOCK_DRAWS = 1024
"""Standard-normal numbers drawn from each stream in one generator call (about 85 steps of both
receivers); the numbers, and their order, are those of drawing them step by step."""


class CorrelatedPairNormals:
    """Standard-normal driving samples for two receivers with correlation ``rho`` (0 <= rho < 1).

    Three independent numpy ``Generator`` streams spawned from ``SeedSequence(seed)``:
    common, leader, chaser.  ``w_who = sqrt(rho) c + sqrt(1 - rho) u_who``, so each
    ``w`` is standard normal and corr(w_leader, w_chaser) = rho, component by component.
    Every call consumes ``n`` numbers from each stream whatever ``rho`` is.

    The streams are read :data:`BLOCK_DRAWS` numbers at a time and handed out in order: a
    generator fills its output value after value, so one call for ``k n`` numbers gives the
    numbers of ``k`` calls for ``n``, and the combination above is elementwise (the same
    rounding in numpy as in Python floats): the samples are those of step-by-step draws, bit
    for bit (tests/test_gnss_model.py).  The unread part of a block is part of the state.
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
        self._w_leader: list[float] = []
        self._w_chaser: list[float] = []
        self._next = 0
        """Index of the next unread sample in the current block."""

    def _read_block(self, n: int) -> None:
        """Keep the unread samples and append a block of at least ``n`` new ones."""
        size = max(BLOCK_DRAWS, n)
        c = self._common.standard_normal(size)
        ac = self._a * c
        w_l = (ac + self._b * self._leader.standard_normal(size)).tolist()
        w_c = (ac + self._b * self._chaser.standard_normal(size)).tolist()
        self._w_leader = self._w_leader[self._next:] + w_l
        self._w_chaser = self._w_chaser[self._next:] + w_c
        self._next = 0

    def draw_floats(self, n: int) -> tuple[list[float], list[float]]:
        """(w_leader, w_chaser), each a list of ``n`` floats."""
        if self._next + n > len(self._w_leader):
            self._read_block(n)
        i, j = self._next, self._next + n
        self._next = j
        return self._w_leader[i:j], self._w_chaser[i:j]
