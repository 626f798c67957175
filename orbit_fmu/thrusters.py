"""Thrusters: TAFF commands and ground maneuvers as finite, constant-thrust burns.

An impulsive command dv (RTN, m/s) at epoch t_M becomes a burn of nominal duration
T = |dv| m / F centred on t_M. The thrust level carries a relative magnitude error
(1 sigma ``*_mag_sigma``) and, for the cold-gas system, a direction error: the unit
thrust vector is tilted by two independent normal angles (1 sigma
``thrust_dir_sigma_deg`` each) about the two axes perpendicular to it. The thrust
is constant in the satellite's RTN frame (Eq. 5) during the burn (attitude follows
the local orbital frame), so the RTN components of the integrated acceleration are
exactly the *actual* dv reported: dv_act = (1 + eps) |dv| R(dtheta) dv/|dv|.

Random draws come from separate numpy ``Generator`` streams, spawned from the unit's
``seed``: one for TAFF commands (in the order the commands arrive), one per satellite
for the ground plan (in maneuver order), so runs repeat bit for bit.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from .config import OrbitConfig


class BurnKind(enum.Enum):
    TAFF_COMMAND = "taff_command"
    GROUND = "ground"


class RefusalReason(enum.Enum):
    PAST_START = "burn would start before the current step"
    DV_TOO_LARGE = "|dv| above max_dv"
    TOO_LONG = "burn longer than half an orbit"
    INVALID = "dv or epoch not finite, or |dv| = 0"


@dataclass(frozen=True)
class Burn:
    """One scheduled finite burn of one satellite (times in s since the scenario epoch)."""

    kind: BurnKind
    who: str
    """'leader' or 'chaser'."""
    ident: int
    """TAFF command id, or the ground maneuver's ordinal (1, 2, ...)."""
    epoch: float
    """Burn centre t_M, s."""
    t_start: float
    t_end: float
    dv_cmd_rtn: tuple[float, float, float]
    """Commanded (planned) impulse, m/s, RTN."""
    dv_act_rtn: tuple[float, float, float]
    """Actual impulse, m/s, RTN (with the error model)."""

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start

    def accel_rtn(self) -> np.ndarray:
        """Constant acceleration of the burn in RTN, m/s^2."""
        if self.duration <= 0.0:
            return np.zeros(3)
        return np.asarray(self.dv_act_rtn) / self.duration


@dataclass(frozen=True)
class Refusal:
    ident: int
    reason: RefusalReason


def spawn_streams(seed: int) -> dict[str, np.random.Generator]:
    """Independent generators per purpose: 'command', 'ground_leader', 'ground_chaser'."""
    children = np.random.SeedSequence(int(seed)).spawn(3)
    return {
        "command": np.random.default_rng(children[0]),
        "ground_leader": np.random.default_rng(children[1]),
        "ground_chaser": np.random.default_rng(children[2]),
    }


def tilt(unit: np.ndarray, angle1_rad: float, angle2_rad: float) -> np.ndarray:
    """Tilt a unit vector by small angles about two axes perpendicular to it (exact rotation)."""
    u = unit / np.linalg.norm(unit)
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    p1 = np.cross(u, helper)
    p1 /= np.linalg.norm(p1)
    p2 = np.cross(u, p1)
    # rotation vector perpendicular to u: tilts u towards p2 by angle1 and towards -p1 by angle2
    rot = angle1_rad * p1 + angle2_rad * p2
    theta = np.linalg.norm(rot)
    if theta == 0.0:
        return u
    k = rot / theta
    # Rodrigues; k is perpendicular to u, so the k (k . u) term vanishes
    return u * math.cos(theta) + np.cross(k, u) * math.sin(theta)


def orbital_period(state_eci: np.ndarray, gm: float) -> float:
    """Osculating Keplerian period from a GCRF state (m, m/s), s (vis-viva)."""
    r = np.linalg.norm(state_eci[:3])
    v2 = float(np.dot(state_eci[3:6], state_eci[3:6]))
    a = 1.0 / (2.0 / r - v2 / gm)
    return 2.0 * math.pi * math.sqrt(a ** 3 / gm)


def plan_command_burn(
    *, ident: int, epoch: float, dv_rtn: np.ndarray, step_start: float,
    period_s: float, cfg: OrbitConfig, mass: float, rng: np.random.Generator,
) -> Burn | Refusal:
    """A TAFF command as a finite burn, or its refusal (no random draw when refused).

    Refused: non-finite input or |dv| = 0; |dv| > max_dv; duration > period/2;
    start epoch - T/2 before ``step_start`` (the current communication step's start).
    """
    dv = np.asarray(dv_rtn, dtype=float)
    if not (np.all(np.isfinite(dv)) and math.isfinite(epoch)):
        return Refusal(ident, RefusalReason.INVALID)
    mag = float(np.linalg.norm(dv))
    if mag == 0.0:
        return Refusal(ident, RefusalReason.INVALID)
    if mag > cfg.max_dv:
        return Refusal(ident, RefusalReason.DV_TOO_LARGE)
    duration = mag * mass / cfg.thrust_n
    if duration > 0.5 * period_s:
        return Refusal(ident, RefusalReason.TOO_LONG)
    t_start = epoch - 0.5 * duration
    if t_start < step_start:
        return Refusal(ident, RefusalReason.PAST_START)
    z_mag, z_a, z_b = rng.standard_normal(3)
    sigma_dir = math.radians(cfg.thrust_dir_sigma_deg)
    unit_act = tilt(dv / mag, sigma_dir * z_a, sigma_dir * z_b)
    dv_act = (1.0 + cfg.thrust_mag_sigma * z_mag) * mag * unit_act
    return Burn(
        kind=BurnKind.TAFF_COMMAND, who="chaser", ident=int(ident), epoch=float(epoch),
        t_start=t_start, t_end=epoch + 0.5 * duration,
        dv_cmd_rtn=tuple(float(x) for x in dv), dv_act_rtn=tuple(float(x) for x in dv_act))


def ground_plan_epoch_s(*, first_s: float, interval_s: float, ordinal: int) -> float:
    """Epoch (centre, s) of the ``ordinal``-th (1-based) maneuver of the ground plan: first + (ordinal - 1) interval."""
    return first_s + (ordinal - 1) * interval_s


def plan_ground_burn(
    *, who: str, ordinal: int, cfg: OrbitConfig, mass: float, rng: np.random.Generator,
) -> Burn | None:
    """The ``ordinal``-th (1-based) planned ground maneuver of ``who``: +T, ``ground_man_dv``,
    hydrazine thrust ``ground_thrust_n``, magnitude error only. None when the plan is off."""
    if cfg.ground_man_interval <= 0.0 or cfg.ground_man_dv <= 0.0:
        return None
    epoch = ground_plan_epoch_s(first_s=cfg.ground_man_first, interval_s=cfg.ground_man_interval, ordinal=ordinal)
    mag = cfg.ground_man_dv
    duration = mag * mass / cfg.ground_thrust_n
    z_mag = float(rng.standard_normal())
    dv_act = (0.0, (1.0 + cfg.ground_mag_sigma * z_mag) * mag, 0.0)
    return Burn(
        kind=BurnKind.GROUND, who=who, ident=int(ordinal), epoch=float(epoch),
        t_start=epoch - 0.5 * duration, t_end=epoch + 0.5 * duration,
        dv_cmd_rtn=(0.0, float(mag), 0.0), dv_act_rtn=dv_act)
