"""Single-point least-squares position, velocity and clock solution from pseudoranges and range rates.

Position and clock (Gauss-Newton on the pseudorange equations, unweighted):

    rho_k = |r_k - r| + b,    H_k = [-(r_k - r)^T / |r_k - r|, 1],    dx = (H^T H)^-1 H^T (rho - rho_hat)

iterated from an initial guess until the correction is below 0.1 mm (the pseudorange
equations are only mildly non-linear at GPS distances: three iterations from a guess within
a few km).  Velocity and clock drift from the range rates with the same line-of-sight
matrix, one linear step:

    rhodot_k - e_k . v_k = -e_k . v + bdot,   e_k = (r_k - r) / |r_k - r|

Dilution of precision from Q = (H^T H)^-1: PDOP = sqrt(Q_xx + Q_yy + Q_zz); the position
block rotated into the receiver's R/T/N gives the per-axis DOPs.  The geometry is taken at
one instant in the Earth-fixed frame, for the simulated measurements and for the solution
alike (no light time, no Sagnac term: a real receiver models both; leaving both out on both
sides changes no error).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PointSolution", "solve_position", "solve_velocity", "dop_matrix", "MAX_ITERATIONS", "CONVERGED_M"]

MAX_ITERATIONS = 10
"""Gauss-Newton iterations before a solution counts as not converged."""

CONVERGED_M = 1e-4
"""Norm of the last position/clock correction below which the iteration stops, m."""


@dataclass(frozen=True)
class PointSolution:
    """Result of :func:`solve_position`: ECEF position (m), receiver clock as a range (m), Q = (H^T H)^-1."""

    r_ecef_m: np.ndarray
    clock_m: float
    q: np.ndarray
    iterations: int
    converged: bool
    line_of_sight: np.ndarray
    """Unit vectors receiver -> satellite at the solution, shape (n, 3)."""

    @property
    def pdop(self) -> float:
        """Position dilution of precision sqrt(Q_xx + Q_yy + Q_zz) (NaN for a numerically broken Q)."""
        trace = float(self.q[0, 0] + self.q[1, 1] + self.q[2, 2])
        return math.sqrt(trace) if trace >= 0.0 else math.nan


def dop_matrix(line_of_sight: np.ndarray) -> np.ndarray:
    """Q = (H^T H)^-1 for H = [-e, 1] (4 x 4; position block in the frame of ``line_of_sight``)."""
    h = np.empty((line_of_sight.shape[0], 4))
    h[:, :3] = -line_of_sight
    h[:, 3] = 1.0
    return np.linalg.inv(h.T @ h)


def solve_position(sat_r_m: np.ndarray, rho_m: np.ndarray, *, r0_m: np.ndarray | None = None,
                   clock0_m: float = 0.0) -> PointSolution:
    """Least-squares position and clock from ``n >= 4`` pseudoranges ``rho_m`` to satellites at ``sat_r_m`` (n, 3).

    ``r0_m`` is the initial guess (the Earth's centre if None).  A singular geometry raises
    ``numpy.linalg.LinAlgError``; fewer than four satellites raise ``ValueError``.
    """
    n = rho_m.shape[0]
    if n < 4:
        raise ValueError(f"solve_position: {n} pseudoranges, at least 4 needed")
    r = np.zeros(3) if r0_m is None else np.array(r0_m, dtype=float)
    b = float(clock0_m)
    h = np.empty((n, 4))
    h[:, 3] = 1.0
    converged = False
    it = 0
    while it < MAX_ITERATIONS and not converged:
        it += 1
        d = sat_r_m - r
        rng = np.sqrt(np.einsum("ij,ij->i", d, d))
        e = d / rng[:, None]
        h[:, :3] = -e
        q = np.linalg.inv(h.T @ h)
        dx = q @ (h.T @ (rho_m - rng - b))
        r = r + dx[:3]
        b += float(dx[3])
        converged = float(dx @ dx) < CONVERGED_M * CONVERGED_M
    # q and e are those of the last linearisation, less than CONVERGED_M from the solution
    return PointSolution(r_ecef_m=r, clock_m=b, q=q, iterations=it, converged=converged, line_of_sight=e)


def solve_velocity(sat_v_m_s: np.ndarray, rhodot_m_s: np.ndarray, solution: PointSolution) -> tuple[np.ndarray, float]:
    """(ECEF velocity m/s, clock drift m/s) from range rates, with the geometry of ``solution``."""
    e = solution.line_of_sight
    y = rhodot_m_s - np.einsum("ij,ij->i", e, sat_v_m_s)
    h = np.empty((e.shape[0], 4))
    h[:, :3] = -e
    h[:, 3] = 1.0
    x = solution.q @ (h.T @ y)
    return x[:3], float(x[3])
