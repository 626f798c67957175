"""Relative navigation observer: an extended Kalman filter of the ROE, Eqs. (23)-(24), (49)-(55).

State: the ROE vector (m) of :mod:`taff_fmu.roe`.  Initialisation from the first valid pair
of navigation solutions through Eq. (23); time update with the J2 state transition matrix
(Eqs. 49-51) and the maneuvers of either satellite (Eq. 24); scalar measurement updates of
the three components of the relative position in the chaser's Hill frame (Eqs. 52-55) with
innovation gating.  The covariance is carried as a square root S, P = S S^T: symmetric and
positive semi-definite by construction, whatever the rounding (no repair, no fallback).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .dynamics import maneuver_matrix, state_transition_matrix
from .interface import INTERFACE, PROCESS_NOISE_M2_S
from .roe import DA, DEX, DEY, DIX, DIY, DU, position_jacobian, roe_from_hill_state, roe_matrix
from .tuning import MEASUREMENT_SIGMA_RTN_M, TABLE2_GPS_SIGMA_RTN_M


def root_of_sum(root: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Lower-triangular square root S of R R^T + O O^T, R and O with 6 rows (m).

    ``other`` is O, or a vector of variances d (m^2) for O = diag(sqrt(d)).  Used for the time
    update (Eq. 51: R = Phi S, d = q dt) and for the execution covariance of a maneuver (Eq. 24).
    The Cholesky factor of the formed sum; when rounding leaves the formed sum indefinite
    (possible only along a direction with neither process noise nor prior uncertainty), the R
    factor of the QR decomposition of [R, O]^T, which never forms the sum: R^T R = R R^T + O O^T.
    Both are exact roots of a positive semi-definite matrix; the second cannot fail.
    """
    diagonal = other.ndim == 1
    total = root @ root.T
    if diagonal:
        total.reshape(-1)[:: total.shape[0] + 1] += other  # the diagonal, in place (a view of it)
    else:
        total += other @ other.T
    try:
        return np.linalg.cholesky(total)
    except np.linalg.LinAlgError:
        return np.linalg.qr(np.hstack((root, np.diag(np.sqrt(other)) if diagonal else other)).T, mode="r").T


def lower_triangular_inverse_3x3(l00: float, l10: float, l20: float, l11: float, l21: float, l22: float) -> tuple[float, float, float, float, float, float]:
    """The inverse of a lower-triangular 3x3 matrix, both given as (00, 10, 20, 11, 21, 22)."""
    i00, i11, i22 = 1.0 / l00, 1.0 / l11, 1.0 / l22
    i10 = -l10 * i00 * i11
    i21 = -l21 * i11 * i22
    i20 = -(l20 * i00 + l21 * i10) * i22
    return i00, i10, i20, i11, i21, i22


def joint_square_root_update(
    root: np.ndarray, x_m: np.ndarray, g_rows: np.ndarray, measured_m: list[float], sigma_m: tuple[float, float, float], gate_sigma: float
) -> tuple[np.ndarray, np.ndarray] | None:
    """The three scalar updates of Eq. (53), in Potter's square-root form, made at once: ``(x', S')``,
    or None when a component would be rejected by the gate (or rounding would need the sequential form).

    With F = G S (3x6, G the rows of Eq. 52) and V = diag(sigma), the innovation covariance
    A = F F^T + V^2 = W W^T (W lower triangular) holds what the sequential updates compute one by
    one: the k-th innovation variance alpha_k = W_kk^2, the k-th innovation W_kk (W^-1 nu)_k.  So
    component k passes the gate when (W^-1 nu)_k^2 <= gate^2, and with every component accepted
    x' = x + S F^T W^-T W^-1 nu and S' = S - S F^T W^-T (W + V)^-1 F (Andrews, "A square root
    formulation of the Kalman covariance equations", AIAA Journal 6(6), 1968): S' S'^T = P - P G^T
    A^-1 G P, the three updates of Eq. (53), and S' is the root the three Potter updates leave.
    None also when rounding leaves a pivot W_kk^2 below its sigma_k^2 (the sequential form keeps
    alpha >= sigma^2 whatever the rounding), or for an innovation that is not a number.
    """
    f = g_rows @ root
    w = _innovation_factor((f @ f.T).tolist(), sigma_m)
    if w is None:
        return None
    l00, l10, l20, l11, l21, l22 = w
    # the normalised sequential innovations y = W^-1 nu, and their gate
    h0, h1, h2 = (g_rows @ x_m).tolist()
    y0 = (measured_m[0] - h0) / l00
    y1 = (measured_m[1] - h1 - l10 * y0) / l11
    y2 = (measured_m[2] - h2 - l20 * y0 - l21 * y1) / l22
    gate2 = gate_sigma * gate_sigma
    if not (y0 * y0 <= gate2 and y1 * y1 <= gate2 and y2 * y2 <= gate2):
        return None
    weights, m = _update_weights(w, sigma_m, (y0, y1, y2))
    sf = root @ f.T
    return x_m + sf @ weights, root - sf @ (m @ f)


def _innovation_factor(ff: list[list[float]], sigma_m: tuple[float, float, float]) -> tuple[float, ...] | None:
    """W: the lower Cholesky factor of A = F F^T + V^2 (``ff`` = F F^T), as (W00, W10, W20, W11, W21, W22);
    None when rounding leaves a pivot W_kk^2 below its sigma_k^2 (:func:`joint_square_root_update`)."""
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = ff
    s0, s1, s2 = sigma_m
    v0, v1, v2 = s0 * s0, s1 * s1, s2 * s2
    l00 = math.sqrt(a00 + v0)
    l10, l20 = a01 / l00, a02 / l00
    d1 = a11 + v1 - l10 * l10
    if not d1 >= v1:
        return None
    l11 = math.sqrt(d1)
    l21 = (a12 - l20 * l10) / l11
    d2 = a22 + v2 - l20 * l20 - l21 * l21
    if not d2 >= v2:
        return None
    return l00, l10, l20, l11, l21, math.sqrt(d2)


def _update_weights(w: tuple[float, ...], sigma_m: tuple[float, float, float], y: tuple[float, float, float]) -> tuple[tuple[float, float, float], np.ndarray]:
    """W^-T y and M = W^-T (W + V)^-1 of :func:`joint_square_root_update`, from the two inverses (lower triangular)."""
    l00, l10, l20, l11, l21, l22 = w
    s0, s1, s2 = sigma_m
    y0, y1, y2 = y
    w00, w10, w20, w11, w21, w22 = lower_triangular_inverse_3x3(l00, l10, l20, l11, l21, l22)
    b00, b10, b20, b11, b21, b22 = lower_triangular_inverse_3x3(l00 + s0, l10, l20, l11 + s1, l21, l22 + s2)
    weights = (w00 * y0 + w10 * y1 + w20 * y2, w11 * y1 + w21 * y2, w22 * y2)
    m = np.array((
        (w00 * b00 + w10 * b10 + w20 * b20, w10 * b11 + w20 * b21, w20 * b22),
        (w11 * b10 + w21 * b20, w11 * b11 + w21 * b21, w21 * b22),
        (w22 * b20, w22 * b21, w22 * b22),
    ))
    return weights, m


@dataclass(frozen=True)
class ObserverConfig:
    """Tuning of the observer (see docs/taff.md for where each number comes from)."""

    measurement_sigma_rtn_m: tuple[float, float, float] = MEASUREMENT_SIGMA_RTN_M
    """sigma of Eq. (53) for the R, T, N relative-position components (m): Table 2's GPS row made
    equivalent-white for a 60 s correlation time (x 3.30: 43.96, 18.51, 16.86 m; taff_fmu.tuning)."""
    process_noise_m2_s: tuple[float, float, float, float, float, float] = PROCESS_NOISE_M2_S
    """Diagonal process noise density of Eq. (51), Q = q dt, per ROE component (m^2/s)."""
    initial_sigma_m: tuple[float, float, float, float, float, float] = (50.0, 50.0, 50.0, 30.0, 30.0, 100.0)
    """1-sigma of the a-priori state from Eq. (23) (m)."""
    gate_sigma: float = INTERFACE["gate_sigma"].default
    """A scalar innovation larger than gate_sigma * sqrt(S) is rejected."""
    max_rejected_epochs: int = 30
    """Consecutive epochs with a rejected component before the filter may re-initialise (5 min)."""
    reinit_confirmation_epochs: int = 120
    """A re-initialisation needs this many consecutive raw solutions (Eq. 23, counted from the first
    rejected epoch) that agree with each other under the dynamics (Eq. 50): 20 min, a fifth of an
    orbit, over which the ROE signature of a bias fixed in the Hill frame turns by 75 deg (docs/taff.md)."""
    raw_position_sigma_rtn_m: tuple[float, float, float] = TABLE2_GPS_SIGMA_RTN_M
    """1-sigma of one relative-position sample, R/T/N, for the consistency of raw solutions (m):
    Table 2's GPS row (the per-sample error, not the equivalent-white one of Eq. 53)."""
    raw_velocity_sigma_m_s: float = 0.014
    """1-sigma of one relative-velocity sample per axis (m/s): two receivers of 0.01 m/s (docs/gnss.md)."""
    converged_sigma_m: tuple[float, float, float, float] = (1.5, 4.0, 4.0, 8.0)
    """Convergence: 1-sigma of Da, a|De|, a|Di|, aDu all below these (m)."""
    max_update_gap_s: float = 600.0
    """No measurement update for longer than this: the estimate is not used for control (s)."""
    max_propagation_s: float = 6.0 * 3600.0
    """A gap longer than this is not propagated: the filter re-initialises from the next valid pair (s)."""
    maneuver_magnitude_sigma: float = 0.02
    """Relative 1-sigma execution error of a maneuver, added to the covariance (Eq. 24)."""
    maneuver_direction_sigma_rad: float = math.radians(1.0)
    """1-sigma pointing error of a maneuver, added to the covariance (Eq. 24) (rad)."""

    @cached_property
    def process_noise_array_m2_s(self) -> np.ndarray:
        """``process_noise_m2_s`` as an array, formed once (m^2/s)."""
        return np.asarray(self.process_noise_m2_s, dtype=float)

    def __post_init__(self) -> None:
        for name in ("measurement_sigma_rtn_m", "process_noise_m2_s", "initial_sigma_m", "converged_sigma_m", "raw_position_sigma_rtn_m"):
            values = getattr(self, name)
            if not all(math.isfinite(v) and v >= 0.0 for v in values):
                raise ValueError(f"ObserverConfig.{name} must be finite and >= 0, got {values}")
        if min(self.measurement_sigma_rtn_m) <= 0.0:
            raise ValueError("ObserverConfig.measurement_sigma_rtn_m must be > 0")
        if not self.gate_sigma > 0.0:
            raise ValueError(f"ObserverConfig.gate_sigma must be > 0, got {self.gate_sigma}")
        if not (min(self.raw_position_sigma_rtn_m) > 0.0 and self.raw_velocity_sigma_m_s > 0.0):
            raise ValueError("ObserverConfig.raw_position_sigma_rtn_m and raw_velocity_sigma_m_s must be > 0")
        if not (isinstance(self.reinit_confirmation_epochs, int) and self.reinit_confirmation_epochs >= 1):
            raise ValueError(f"ObserverConfig.reinit_confirmation_epochs must be an integer >= 1, got {self.reinit_confirmation_epochs}")


@dataclass
class RawSolutionRun:
    """Consecutive raw solutions (Eq. 23) that agree with the first of them under the dynamics (Eq. 50)."""

    count: int = 0
    t0_s: float = math.nan
    """Epoch of the first solution of the run (s)."""
    t_last_s: float = math.nan
    anchor_m: np.ndarray = field(default_factory=lambda: np.zeros(6))
    """The first solution of the run (m)."""
    anchor_cov_m2: np.ndarray = field(default_factory=lambda: np.zeros((6, 6)))
    sum_m: np.ndarray = field(default_factory=lambda: np.zeros(6))
    """Sum of the run's solutions, each propagated to t_last_s (m)."""


@dataclass(frozen=True)
class KnownManeuver:
    """A maneuver known to the observer a priori: epoch (s), RTN dv (m/s) of the satellite that burns."""

    epoch_s: float
    dv_rtn_m_s: tuple[float, float, float]
    by_leader: bool
    magnitude_sigma: float
    direction_sigma_rad: float
    own: bool = False
    """True for the flight software's own commands fed back; False for a-priori ground maneuvers."""


@dataclass
class RelativeNavigationFilter:
    """Extended Kalman filter of the ROE (Sec. II.E).  Plain state, no I/O."""

    config: ObserverConfig = field(default_factory=ObserverConfig)
    initialized: bool = False
    t_s: float = 0.0
    x_m: np.ndarray = field(default_factory=lambda: np.zeros(6))
    sqrt_p_m: np.ndarray = field(default_factory=lambda: np.eye(6))
    """A square root S of the covariance, P = S S^T (m)."""
    u_rad: float = 0.0
    i_rad: float = 0.0
    n_rad_s: float = 0.0
    a_m: float = 0.0
    t_last_update_s: float = -math.inf
    updates_since_init: int = 0
    rejected_epochs: int = 0
    pending: list[KnownManeuver] = field(default_factory=list)
    t_last_external_maneuver_s: float = -math.inf
    """Epoch of the last ground (not own) maneuver applied: its 2 % error disturbs Da for a while (s)."""
    t_last_jump_s: float = -math.inf
    """Epoch of the filter's last start from raw solutions (Eq. 23): the first initialisation, one after a
    propagation gap, or a confirmed re-initialisation after a jump nobody announced (s).  What the
    controller knew of the relative orbit before that epoch no longer holds."""
    confirmation: RawSolutionRun = field(default_factory=lambda: RawSolutionRun())
    """The raw solutions collected while measurements are rejected: the candidate for a re-initialisation."""

    def initialize(self, *, t_s: float, dr_rtn_m: np.ndarray, dv_rtn_m_s: np.ndarray, u_rad: float, i_rad: float, n_rad_s: float, a_m: float) -> None:
        """A-priori state from Eq. (23) and the configured a-priori covariance."""
        x = roe_from_hill_state(dr_rtn_m, dv_rtn_m_s, u_rad=u_rad, i_rad=i_rad, n_rad_s=n_rad_s)
        self._start(t_s=t_s, x_m=x, u_rad=u_rad, i_rad=i_rad, n_rad_s=n_rad_s, a_m=a_m)

    def _start(self, *, t_s: float, x_m: np.ndarray, u_rad: float, i_rad: float, n_rad_s: float, a_m: float) -> None:
        """The filter (re)started from the state x_m at t_s with the configured a-priori covariance."""
        self.x_m = x_m
        self.t_last_jump_s = t_s
        self.confirmation = RawSolutionRun()
        self.sqrt_p_m = np.diag(np.asarray(self.config.initial_sigma_m, dtype=float))
        self.t_s, self.u_rad, self.i_rad, self.n_rad_s, self.a_m = t_s, u_rad, i_rad, n_rad_s, a_m
        self.initialized = True
        self.t_last_update_s = t_s
        self.updates_since_init = 0
        self.rejected_epochs = 0
        # maneuvers already executed are contained in the measured state
        self.pending = [m for m in self.pending if m.epoch_s > t_s]

    def add_maneuver(self, maneuver: KnownManeuver) -> None:
        """Announce a maneuver (own command fed back, or a ground maneuver from a-priori information)."""
        self.pending.append(maneuver)

    def time_update(self, t_s: float, *, u_rad: float | None = None, i_rad: float | None = None, n_rad_s: float | None = None, a_m: float | None = None) -> None:
        """Propagate state and covariance to t_s, Eqs. (49)-(51), and apply maneuvers with epoch <= t_s, Eq. (24).

        ``u_rad``/``i_rad``/``n_rad_s``/``a_m`` are the chaser's current geometry when a
        navigation solution gives it; otherwise u is propagated with n.
        """
        dt = t_s - self.t_s
        if dt > 0.0:
            stm = state_transition_matrix(dt_s=dt, n_rad_s=self.n_rad_s, a_m=self.a_m, i_rad=self.i_rad)
            self.x_m = stm @ self.x_m
            # Phi P Phi^T + Q dt (Eq. 51) as the triangular root of [Phi S, sqrt(Q dt)]
            self.sqrt_p_m = root_of_sum(stm @ self.sqrt_p_m, self.config.process_noise_array_m2_s * dt)
        u_now = (self.u_rad + self.n_rad_s * dt) % (2.0 * math.pi) if u_rad is None else u_rad
        self.t_s = t_s
        self.u_rad = u_now
        if i_rad is not None:
            self.i_rad = i_rad
        if n_rad_s is not None:
            self.n_rad_s = n_rad_s
        if a_m is not None:
            self.a_m = a_m
        due = [m for m in self.pending if m.epoch_s <= t_s]
        if due:
            self.pending = [m for m in self.pending if m.epoch_s > t_s]
            for m in due:
                self._apply_maneuver(m)

    def _apply_maneuver(self, m: KnownManeuver) -> None:
        """Eq. (24) at the current time for an impulse at m.epoch_s, with its execution covariance."""
        b = self._maneuver_map(m, self.t_s)
        dv = np.asarray(m.dv_rtn_m_s, dtype=float)
        self.x_m = self.x_m + b @ dv
        if not m.own:
            self.t_last_external_maneuver_s = max(self.t_last_external_maneuver_s, m.epoch_s)
        size = float(np.linalg.norm(dv))
        if size > 0.0:
            unit = dv / size
            along = np.outer(unit, unit)
            # the execution covariance (sigma_m s)^2 u u^T + (sigma_d s)^2 (I - u u^T) and its symmetric root
            root_dv = m.magnitude_sigma * size * along + m.direction_sigma_rad * size * (np.eye(3) - along)
            self.sqrt_p_m = root_of_sum(self.sqrt_p_m, b @ root_dv)

    def measurement_update(self, dr_rtn_m: np.ndarray, *, u_rad: float, i_rad: float) -> tuple[int, int]:
        """Updates with the three relative-position components, Eqs. (52)-(55).

        Eq. (53) in square-root form, one scalar update per component (Potter): with f = S^T g and
        alpha = f.f + sigma^2 (the innovation variance, >= sigma^2 > 0), K = S f / alpha and
        S' = S - gamma K f^T, gamma = 1 / (1 + sqrt(sigma^2 / alpha)), so that S' S'^T = P - K g^T P
        exactly: the same update as Eq. (53).  The three in sequence are computed at once
        (:func:`joint_square_root_update`), which gives the same state and root; where a component
        is rejected, or rounding leaves a joint pivot below its sigma^2, they are made one by one
        (:meth:`_sequential_update`).
        Returns ``(accepted, rejected)`` component counts; a component whose innovation exceeds
        the gate is rejected.  While the latest epoch had a rejection the estimate is suspect
        (not converged); ``max_rejected_epochs`` such epochs in a row mark the filter for
        re-initialisation.
        """
        g_all = position_jacobian(u_rad, i_rad)
        measured = [float(v) for v in dr_rtn_m]
        joint = joint_square_root_update(self.sqrt_p_m, self.x_m, g_all, measured, self.config.measurement_sigma_rtn_m, self.config.gate_sigma)
        if joint is None:
            accepted, rejected = self._sequential_update(g_all, measured)
        else:
            self.x_m, self.sqrt_p_m = joint
            accepted, rejected = 3, 0
        if accepted:
            self.t_last_update_s = self.t_s
            self.updates_since_init += 1
        # a state that keeps disagreeing with any measured component is suspect (a partial
        # acceptance would otherwise let it diverge behind the gate)
        if rejected:
            self.rejected_epochs += 1
        else:
            self.rejected_epochs = 0
            self.confirmation.count = 0  # the state agrees again: no candidate for a re-initialisation
        return accepted, rejected

    def _sequential_update(self, g_all: np.ndarray, measured: list[float]) -> tuple[int, int]:
        """The scalar updates of Eq. (53) one component after the other, each gated on the state and
        root the previous ones left (Potter's form, :meth:`measurement_update`); returns ``(accepted, rejected)``."""
        accepted = rejected = 0
        sigmas = self.config.measurement_sigma_rtn_m
        gate2 = self.config.gate_sigma**2
        root = self.sqrt_p_m
        for k in range(3):
            g = g_all[k]
            f = g @ root
            var_meas = sigmas[k] ** 2
            alpha = float(f @ f) + var_meas
            innovation = measured[k] - float(g @ self.x_m)
            if innovation * innovation > gate2 * alpha:
                rejected += 1
                continue
            pg = root @ f
            self.x_m = self.x_m + pg * (innovation / alpha)
            root = root - (1.0 / (alpha + math.sqrt(var_meas * alpha))) * (pg[:, np.newaxis] * f)  # K f^T scaled: np.outer(pg, f)
            accepted += 1
        self.sqrt_p_m = root
        return accepted, rejected

    @property
    def p_m2(self) -> np.ndarray:
        """The covariance P = S S^T (m^2)."""
        return self.sqrt_p_m @ self.sqrt_p_m.T

    def variances_m2(self) -> np.ndarray:
        """The diagonal of P, each a sum of squares of a row of S (m^2)."""
        return np.add.reduce(self.sqrt_p_m * self.sqrt_p_m, axis=1)

    @property
    def needs_reinitialization(self) -> bool:
        """Too many consecutive epochs with a rejected measurement: the state may be lost."""
        return self.rejected_epochs >= self.config.max_rejected_epochs

    def raw_solution_covariance_m2(self) -> np.ndarray:
        """Covariance of one raw solution of Eq. (23) at the current u, i, n (m^2): M diag(sigma_r^2, (sigma_v / n)^2) M^T."""
        m = roe_matrix(self.u_rad, self.i_rad)
        sv = self.config.raw_velocity_sigma_m_s / self.n_rad_s
        return (m * np.square((*self.config.raw_position_sigma_rtn_m, sv, sv, sv))) @ m.T

    def offer_raw_solution(self, dr_rtn_m: np.ndarray, dv_rtn_m_s: np.ndarray) -> int:
        """Add the raw solution of this epoch (Eq. 23, t = t_s) to the confirmation run; returns its length.

        The run is a sequence of consecutive raw solutions each within the gate of the first one
        propagated to its epoch (Eq. 50, the covariance of both); one outside starts a new run.
        A persistent bias of a solution is not a relative orbit: seen in the ROE of Eq. (23) it
        turns at the orbit rate (a radial or cross-track bias, one fixed in ECEF) or drifts against
        the Du it implies (a radial one), and breaks the run within a few epochs.
        """
        z = roe_from_hill_state(dr_rtn_m, dv_rtn_m_s, u_rad=self.u_rad, i_rad=self.i_rad, n_rad_s=self.n_rad_s)
        run = self.confirmation
        cov = self.raw_solution_covariance_m2()
        if run.count:
            from_anchor = state_transition_matrix(dt_s=self.t_s - run.t0_s, n_rad_s=self.n_rad_s, a_m=self.a_m, i_rad=self.i_rad)
            d = z - from_anchor @ run.anchor_m
            d_var = np.einsum("ij,jk,ik->i", from_anchor, run.anchor_cov_m2, from_anchor) + np.diagonal(cov)
            if np.all(d * d <= self.config.gate_sigma**2 * d_var):
                since_last = state_transition_matrix(dt_s=self.t_s - run.t_last_s, n_rad_s=self.n_rad_s, a_m=self.a_m, i_rad=self.i_rad)
                run.sum_m = since_last @ run.sum_m + z
                run.count += 1
                run.t_last_s = self.t_s
                return run.count
        self.confirmation = RawSolutionRun(count=1, t0_s=self.t_s, t_last_s=self.t_s, anchor_m=z, anchor_cov_m2=cov, sum_m=z.copy())
        return 1

    def reinitialize_from_confirmation(self) -> None:
        """Restart from the mean of the confirmed raw solutions (propagated to now) with the a-priori covariance."""
        run = self.confirmation
        self._start(t_s=self.t_s, x_m=run.sum_m / run.count, u_rad=self.u_rad, i_rad=self.i_rad, n_rad_s=self.n_rad_s, a_m=self.a_m)

    def sigma_m(self) -> np.ndarray:
        """1-sigma of each ROE component (m)."""
        return np.sqrt(self.variances_m2())

    def group_sigma_m(self, variances_m2: np.ndarray | None = None) -> tuple[float, float, float, float]:
        """1-sigma of Da, a|De|, a|Di|, aDu (the vector ones as root-sum-square of components) (m).

        ``variances_m2``: the diagonal of P when the caller has it already (:meth:`variances_m2`).
        """
        s2 = (self.variances_m2() if variances_m2 is None else variances_m2).tolist()
        return (
            math.sqrt(s2[DA]),
            math.sqrt(s2[DEX] + s2[DEY]),
            math.sqrt(s2[DIX] + s2[DIY]),
            math.sqrt(s2[DU]),
        )

    def converged(self, variances_m2: np.ndarray | None = None) -> bool:
        """Estimate usable for control: every group 1-sigma under its threshold, a recent update, no rejection."""
        if not self.initialized or self.rejected_epochs or self.t_s - self.t_last_update_s > self.config.max_update_gap_s:
            return False
        s, limit = self.group_sigma_m(variances_m2), self.config.converged_sigma_m
        return s[0] < limit[0] and s[1] < limit[1] and s[2] < limit[2] and s[3] < limit[3]  # Da, a|De|, a|Di|, aDu

    def predict(self, t_s: float) -> np.ndarray:
        """State predicted to t_s >= t with the J2 model and the pending known maneuvers (no covariance)."""
        dt = t_s - self.t_s
        x = state_transition_matrix(dt_s=dt, n_rad_s=self.n_rad_s, a_m=self.a_m, i_rad=self.i_rad) @ self.x_m
        for m in self.pending:
            if m.epoch_s <= t_s:
                x = x + self._maneuver_map(m, t_s) @ np.asarray(m.dv_rtn_m_s)
        return x

    def _maneuver_map(self, m: KnownManeuver, t_s: float) -> np.ndarray:
        return self.maneuver_map(epoch_s=m.epoch_s, t_eval_s=t_s, by_leader=m.by_leader)

    def maneuver_map(self, *, epoch_s: float, t_eval_s: float, by_leader: bool = False) -> np.ndarray:
        """Signed 6x3 map of Eq. (24): ROE change seen at t_eval_s >= epoch_s per m/s of a maneuver at epoch_s.

        The maneuver's argument of latitude is extrapolated from the filter's current u with n.
        """
        u_m = self.u_rad + self.n_rad_s * (epoch_s - self.t_s)
        b = maneuver_matrix(u_rad=u_m, i_rad=self.i_rad, n_rad_s=self.n_rad_s, dt_since_maneuver_s=t_eval_s - epoch_s)
        return -b if by_leader else b
