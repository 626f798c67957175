"""Pure core of the probe unit: y = gain * u + offset (direct feedthrough), z = integral of v."""

from dataclasses import dataclass


@dataclass(frozen=True)
class ProbeOutputs:
    y_m: float
    z_m: float


def step(*, gain: float, offset_m: float, u_m: float, v_m_s: float, z_m: float, h_s: float) -> ProbeOutputs:
    """One step of length ``h_s``: y depends on u now, z only on the past (explicit Euler)."""
    return ProbeOutputs(y_m=gain * u_m + offset_m, z_m=z_m + v_m_s * h_s)
