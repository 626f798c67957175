"""Impulsive control laws, Eqs. (25), (29)-(30), (44).

In-plane: a pair of along-track maneuvers half an orbit apart corrects De and Da together
(Eqs. 29-30); the second one is recomputed just before execution from the current estimate
so that Da reaches its target exactly (Eq. 44).  Out-of-plane: one cross-track maneuver
(Eq. 25).  The signs follow Eq. (24): the chaser burns, the ROE are leader minus chaser.
Velocities in m/s, ROE in metres, angles in radians.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


class ImpulsePlan(NamedTuple):
    """One planned impulse: RTN velocity increment (m/s) at a mean argument of latitude (rad)."""

    dv_rtn_m_s: np.ndarray
    u_rad: float


def out_of_plane_maneuver(adi_correction_m: np.ndarray, n_rad_s: float) -> ImpulsePlan:
    """Single cross-track maneuver for a change a dDi, Eq. (25).

    dv_N = -n |a dDi| at u_M = atan2(dDiy, dDix) (the quadrant-correct form of Eq. 25).
    """
    size = float(np.linalg.norm(adi_correction_m))
    u_m = math.atan2(float(adi_correction_m[1]), float(adi_correction_m[0])) % (2.0 * math.pi)
    return ImpulsePlan(np.array([0.0, 0.0, -n_rad_s * size]), u_m)


def in_plane_maneuver_pair(ade_correction_m: np.ndarray, da_correction_m: float, n_rad_s: float) -> tuple[ImpulsePlan, ImpulsePlan]:
    """Pair of along-track maneuvers for the changes a dDe and dDa, Eqs. (29)-(30).

    dv_T1 = -(n/4) (|a dDe| + dDa) at u_M1 = atan2(dDey, dDex),
    dv_T2 = +(n/4) (|a dDe| - dDa) at u_M2 = u_M1 + pi.
    """
    size = float(np.linalg.norm(ade_correction_m))
    u1 = math.atan2(float(ade_correction_m[1]), float(ade_correction_m[0])) % (2.0 * math.pi)
    dv1 = -0.25 * n_rad_s * (size + da_correction_m)
    dv2 = 0.25 * n_rad_s * (size - da_correction_m)
    return (
        ImpulsePlan(np.array([0.0, dv1, 0.0]), u1),
        ImpulsePlan(np.array([0.0, dv2, 0.0]), (u1 + math.pi) % (2.0 * math.pi)),
    )


def along_track_pair_at_latitude(*, ade_correction_m: np.ndarray, da_correction_m: float, u1_rad: float, n_rad_s: float) -> tuple[float, float, float]:
    """Eqs. (29)-(30) with the location u_M1 already fixed: (dv_T1, dv_T2, c) in m/s, m/s, m.

    A pair at u1 and u1 + pi changes a De by -(2/n)(dv_T1 - dv_T2)(cos u1, sin u1) and Da by
    -(2/n)(dv_T1 + dv_T2) (Eq. 24), so only the component c of a dDe along (cos u1, sin u1)
    is achievable: dv_T1 = -(n/4)(c + dDa), dv_T2 = +(n/4)(c - dDa).  With u1 from Eq. (30)
    c = |a dDe| and this is Eq. (29).
    """
    c = float(ade_correction_m[0]) * math.cos(u1_rad) + float(ade_correction_m[1]) * math.sin(u1_rad)
    return -0.25 * n_rad_s * (c + da_correction_m), 0.25 * n_rad_s * (c - da_correction_m), c


def second_maneuver_dv_t(*, da_target_m: float, da_now_m: float, n_rad_s: float) -> float:
    """Along-track size of the second maneuver recomputed in real time, Eq. (44): -(n/2)(Da^T - Da) (m/s)."""
    return -0.5 * n_rad_s * (da_target_m - da_now_m)
