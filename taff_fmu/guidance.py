"""Guidance with tolerance windows over a control period of N orbits, Eqs. (20)-(22), (31), (34)-(38), (43).

Each control cycle plans desired ("man") values of De and Di at the lower edge of their
tolerance windows, so that J2 lets them drift to the upper edge ("target" values) at the end
of the period, and a target Da^t after the in-plane maneuver pair that makes Du drift across
its window.  ROE in metres (a-scaled), angles in radians, times in seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .dynamics import eccentricity_phase_rate_rad_s, j2_gamma
from .roe import DEX, DEY, DIX, DIY, DU


def control_period_s(n_orbits: int, n_rad_s: float) -> float:
    """Control period T = (2 pi / n) N, Eq. (31) (s)."""
    return 2.0 * math.pi / n_rad_s * n_orbits


def rotation_2d(angle_rad: float) -> np.ndarray:
    """Elementary two-dimensional rotation matrix R(angle) of Eq. (22)."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s], [s, c]])


def eccentricity_phase_drift_rad(*, n_rad_s: float, a_m: float, i_rad: float, period_s: float) -> float:
    """Drift of the phase of De over one control period, delta phi_T = phi_dot T, Eq. (20) (rad)."""
    return eccentricity_phase_rate_rad_s(n_rad_s=n_rad_s, a_m=a_m, i_rad=i_rad) * period_s


def inclination_drift_m(*, adix_m: float, n_rad_s: float, a_m: float, i_rad: float, period_s: float) -> float:
    """Drift of a Diy over one control period, delta i_T = 3 n gamma sin^2 i aDix T, Eq. (21) (m)."""
    return 3.0 * n_rad_s * j2_gamma(a_m) * math.sin(i_rad) ** 2 * adix_m * period_s


def desired_eccentricity_vector_m(ade_nominal_m: np.ndarray, phase_drift_rad: float) -> np.ndarray:
    """De^man = R(-delta phi_T / 2) De^n, Eq. (22) (m)."""
    return rotation_2d(-0.5 * phase_drift_rad) @ ade_nominal_m


def desired_inclination_vector_m(adi_nominal_m: np.ndarray, inclination_drift_m_: float) -> np.ndarray:
    """Di^man = Di^n - (0, delta i_T / 2), Eq. (22) (m)."""
    return adi_nominal_m - np.array([0.0, 0.5 * inclination_drift_m_])


def du_excursion_maneuver_pair_m(*, ade_nominal_m: np.ndarray, phase_drift_rad: float) -> float:
    """Variation of a Du during the half orbit between the two maneuvers, Eq. (34) as printed (m).

    a dDu_dv = -(3 pi / 4) a |De^man - De^t| (Eqs. 32-34 with Da ~ 0 before the pair): the first
    maneuver raises Da by a |dDe| / 2 for half an orbit, so Du decreases.  |De^man - De^t| is the
    chord 2 |sin(delta phi_T / 2)| a de^n between the two edges of the phase window.
    """
    chord = 2.0 * abs(math.sin(0.5 * phase_drift_rad)) * float(np.linalg.norm(ade_nominal_m))
    return -0.75 * math.pi * chord


def du_excursion_stationary_m(*, ade_nominal_m: np.ndarray, phase_drift_rad: float, n_orbits: int) -> float:
    """Variation of a Du between the two maneuvers in the stationary control cycle (m).

    Eq. (34) takes Da = 0 before the pair; in the stationary cycle Da = Da^t, the target of the
    previous pair, and Eq. (43) with Du back at Du^t after each period gives
    Da^t = (dDu_other / (3 pi) - c / 4) / N (c the chord of Eq. 34, dDu_other the drift put
    into Eq. 43).  Between the maneuvers Da^1 = Da^t + c / 2 and the drift adds dDu_other / (2N),
    so a dDu_dv = -(3 pi / 2) Da^1 + dDu_other / (2N) = -(3 pi / 4) c (1 - 1/(2N)): Eq. (34)
    times (1 - 1/(2N)), whatever the drift (derivation in docs/taff.md).
    """
    return (1.0 - 0.5 / n_orbits) * du_excursion_maneuver_pair_m(ade_nominal_m=ade_nominal_m, phase_drift_rad=phase_drift_rad)


def du_drift_j2_m(*, adix_m: float, n_rad_s: float, a_m: float, i_rad: float, period_s: float) -> float:
    """Variation of a Du over one control period caused by J2, Eq. (35): -12 n gamma sin(2i) aDix T (m)."""
    return -12.0 * n_rad_s * j2_gamma(a_m) * math.sin(2.0 * i_rad) * adix_m * period_s


def du_drift_differential_drag_m(*, da_rate_m_s: float, n_rad_s: float, period_s: float) -> float:
    """Variation of a Du over one control period caused by a constant drift of Da, Eq. (36) (m).

    A constant differential along-track acceleration f_T (leader minus chaser) makes Da drift at
    dDa/dt = 2 f_T / n (Gauss's equation, near-circular orbit); Eq. (19) integrated gives
    a dDu_d = -3/2 n (dDa/dt) T^2 / 2 = -3/4 n (dDa/dt) T^2.  In terms of the paper's drag
    parameters f_T = -rho v^2 (B_2 - B_1) / 2, this is +3/4 rho v^2 (B_2 - B_1) T^2 (the
    paper prints a factor 1/4; see docs/taff.md).  The flight software has no density model:
    ``da_rate_m_s`` is the on-board estimate of the differential-drag drift of Da.
    """
    return -0.75 * n_rad_s * da_rate_m_s * period_s**2


def target_du_m(*, adu_nominal_m: float, du_excursion_total_m: float) -> float:
    """Targeted a Du at the end of the control period, Du^t = Du^n - dDu_T / 2, Eqs. (37)-(38) (m)."""
    return adu_nominal_m - 0.5 * du_excursion_total_m


def target_da_m(*, adu_target_m: float, adu_now_m: float, da_now_m: float, ade_correction_norm_m: float, n_orbits: int, du_drift_other_m: float = 0.0) -> float:
    """Target relative semimajor axis after the maneuver pair, Eq. (43) (m).

    From Eqs. (39)-(42): a (Du^t - Du) = -3 pi (Da / 4 + a |dDe| / 4 + (N - 1/4) Da^t).
    ``du_drift_other_m`` is the part of the Du variation over the period not caused by Da
    (the J2 drift of Eq. 35, and the differential-drag drift of Eq. 36 when compensating);
    the paper's law leaves it out (0).
    """
    du_from_da = adu_target_m - adu_now_m - du_drift_other_m
    return (-du_from_da / (3.0 * math.pi) - da_now_m / 4.0 - ade_correction_norm_m / 4.0) / (n_orbits - 0.25)


@dataclass(frozen=True)
class CycleGuidance:
    """The guidance of one control cycle: desired ROE and the Du target (all m)."""

    ade_desired_m: np.ndarray
    adi_desired_m: np.ndarray
    adu_target_m: float
    du_drift_other_m: float
    """The Du drift over the period put into Eq. (43): J2, plus drag when compensating; 0 with the paper's law (m)."""
    du_drift_j2_m: float
    """The J2 drift of Du over the period, Eq. (35) (m)."""
    period_s: float
    du_excursion_m: float
    """dDu_T the Du window is centred on (Eqs. 37-38): Du stays within |dDu_T| / 2 of Du^n (m)."""
    j2_in_law: bool
    """The J2 drift is in Eq. (43) (always, except with the paper's law and no drift compensation)."""
    drag_in_law: bool
    """The differential-drag drift (Eq. 36, from the on-board Da drift estimate) is in Eq. (43)."""

    @property
    def du_window_half_width_m(self) -> float:
        """Half-width of the Du window the guidance promises about Du^n, |dDu_T| / 2 (Eq. 38) (m)."""
        return 0.5 * abs(self.du_excursion_m)

    def du_drift_other_over_m(self, span_s: float, *, da_rate_m_s: float, n_rad_s: float) -> float:
        """The Du drift not caused by the maneuvers that the law puts into Eq. (43) over ``span_s`` (m).

        J2 (Eq. 35) grows linearly with the span; the drag drift of a Da drifting from the start
        of the span at ``da_rate_m_s`` is Eq. (36) over it.
        """
        other = self.du_drift_j2_m * (span_s / self.period_s) if self.j2_in_law else 0.0
        if self.drag_in_law:
            other = other + du_drift_differential_drag_m(da_rate_m_s=da_rate_m_s, n_rad_s=n_rad_s, period_s=span_s)
        return other


def _du_law(ade_n: np.ndarray, dphi: float, du_j2: float, *, n_orbits: int, compensate_drift: bool, paper_du_law: bool) -> tuple[float, bool]:
    """(Du excursion m, J2 in Eq. 43) of the cycle's Du law: the stationary excursion of the pair with the
    J2 drift in the law; the paper's (Eq. 34 as printed, :func:`plan_cycle`), the J2 drift in the
    window unless compensating."""
    if paper_du_law:
        excursion = du_excursion_maneuver_pair_m(ade_nominal_m=ade_n, phase_drift_rad=dphi)
        j2_in_law = compensate_drift
        if not j2_in_law:
            excursion = excursion + du_j2
    else:
        excursion = du_excursion_stationary_m(ade_nominal_m=ade_n, phase_drift_rad=dphi, n_orbits=n_orbits)
        j2_in_law = True
    return excursion, j2_in_law


def plan_cycle(
    *,
    roe_nominal_m: np.ndarray,
    n_orbits: int,
    n_rad_s: float,
    a_m: float,
    i_rad: float,
    da_rate_m_s: float = 0.0,
    compensate_drift: bool = False,
    paper_du_law: bool = False,
) -> CycleGuidance:
    """Desired De, Di and targeted Du of one control cycle, Eqs. (20)-(22), (31), (34)-(38).

    The J2 drift of Du (Eq. 35) is deterministic: it goes into the control law (Eq. 43) and the
    Du window is centred on the stationary excursion of the pair alone
    (:func:`du_excursion_stationary_m`).  ``compensate_drift`` adds the differential-drag drift
    (Eq. 36, from the on-board estimate ``da_rate_m_s``) to Eq. (43).  ``paper_du_law`` restores
    the paper's law: Eq. (34) as printed, and, unless compensating, the J2 drift left out of
    Eq. (43) and added to the window instead (Eqs. 37-38).
    """
    period = control_period_s(n_orbits, n_rad_s)
    ade_n = np.array((roe_nominal_m[DEX], roe_nominal_m[DEY]))
    adi_n = np.array((roe_nominal_m[DIX], roe_nominal_m[DIY]))
    dphi = eccentricity_phase_drift_rad(n_rad_s=n_rad_s, a_m=a_m, i_rad=i_rad, period_s=period)
    di_t = inclination_drift_m(adix_m=adi_n[0], n_rad_s=n_rad_s, a_m=a_m, i_rad=i_rad, period_s=period)
    du_j2 = du_drift_j2_m(adix_m=adi_n[0], n_rad_s=n_rad_s, a_m=a_m, i_rad=i_rad, period_s=period)
    excursion, j2_in_law = _du_law(ade_n, dphi, du_j2, n_orbits=n_orbits, compensate_drift=compensate_drift, paper_du_law=paper_du_law)
    guidance = CycleGuidance(
        ade_desired_m=desired_eccentricity_vector_m(ade_n, dphi),
        adi_desired_m=desired_inclination_vector_m(adi_n, di_t),
        adu_target_m=target_du_m(adu_nominal_m=float(roe_nominal_m[DU]), du_excursion_total_m=excursion),
        du_drift_other_m=0.0,
        du_drift_j2_m=du_j2,
        period_s=period,
        du_excursion_m=excursion,
        j2_in_law=j2_in_law,
        drag_in_law=compensate_drift,
    )
    other = guidance.du_drift_other_over_m(period, da_rate_m_s=da_rate_m_s, n_rad_s=n_rad_s)
    return replace(guidance, du_drift_other_m=other)
