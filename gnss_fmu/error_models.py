"""Error terms of the GNSS receivers: one small interface, composed by the receiver.

An :class:`ErrorTerm` is a vector-valued random process sampled at the communication
steps.  It does not own a random generator: the caller hands it standard-normal driving
samples ``w`` (shape ``(dim,)``, or none for a deterministic term), so that the receiver
pair can correlate the two receivers' driving noise (``rx_correlation``) and keep each
random stream's consumption independent of outages and outliers.

- :class:`GaussMarkov1`: first-order Gauss-Markov process, exact discretisation
  ``x_{k+1} = phi x_k + sqrt(1 - phi^2) sigma w_k``, ``phi = exp(-h / tau)``, started from
  its stationary distribution ``x_0 = sigma w_0`` (so it is stationary from the first sample
  on, with autocorrelation ``exp(-|dt| / tau)``).
- :class:`WhiteNoise`: ``x_k = sigma w_k``, independent between samples.
- :class:`ConstantBias`: ``x_k = b``, draws nothing.

Each term computes in plain Python floats (:meth:`ErrorTerm.start_floats`,
:meth:`ErrorTerm.advance_floats`: lists in, lists out), which is what the receivers call at every
step (a 3-vector costs microseconds per numpy operation); :meth:`~ErrorTerm.start` and
:meth:`~ErrorTerm.advance` are the same computation with numpy arrays in and out.  Every float
operation is the one the element-wise numpy expression performs, so both give the same bits.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

__all__ = ["ErrorTerm", "GaussMarkov1", "WhiteNoise", "ConstantBias"]


class ErrorTerm(ABC):
    """A sampled error process of dimension ``dim`` driven by standard-normal samples."""

    @property
    @abstractmethod
    def n_draws(self) -> int:
        """How many standard-normal numbers one sample consumes (0 for deterministic)."""

    @abstractmethod
    def start_floats(self, w: list[float]) -> list[float]:
        """First sample of the process, from ``n_draws`` standard-normal numbers ``w`` (the list
        returned is the term's own: read it, do not change it)."""

    @abstractmethod
    def advance_floats(self, dt_s: float, w: list[float]) -> list[float]:
        """Next sample, ``dt_s`` (s, > 0) after the previous one, from driving samples ``w``."""

    def start(self, w: np.ndarray) -> np.ndarray:
        """:meth:`start_floats` with numpy arrays."""
        return np.array(self.start_floats(np.asarray(w, dtype=float).tolist()), dtype=float)

    def advance(self, dt_s: float, w: np.ndarray) -> np.ndarray:
        """:meth:`advance_floats` with numpy arrays."""
        return np.array(self.advance_floats(dt_s, np.asarray(w, dtype=float).tolist()), dtype=float)


def _sigma_vector(sigma, name: str) -> np.ndarray:
    s = np.array(sigma, dtype=float).reshape(-1)
    if s.size == 0 or not np.all(np.isfinite(s)) or np.any(s < 0.0):
        raise ValueError(f"{name}: sigma must be finite and >= 0, got {sigma!r}")
    return s


class _PerAxisSigmaTerm(ErrorTerm):
    """A term driven by one standard-normal number per axis, scaled by a per-axis 1-sigma."""

    def __init__(self, sigma, name: str):
        self._sigma = _sigma_vector(sigma, name)
        self._sigma_list = self._sigma.tolist()

    @property
    def n_draws(self) -> int:
        return self._sigma.size

    @property
    def sigma(self) -> np.ndarray:
        """Stationary 1-sigma per axis (units of the process)."""
        return self._sigma.copy()


class GaussMarkov1(_PerAxisSigmaTerm):
    """First-order Gauss-Markov process with per-axis stationary 1-sigma ``sigma``, time constant ``tau_s``.

    Exact discrete update over a step ``h``: ``x_{k+1} = exp(-h/tau) x_k +
    sqrt(1 - exp(-2h/tau)) sigma w_k``; autocorrelation ``E[x(t) x(t+dt)] = sigma^2 exp(-|dt|/tau)``.

    >>> gm = GaussMarkov1([2.0], tau_s=60.0)
    >>> gm.start(np.array([1.0])).tolist()
    [2.0]
    >>> round(float(gm.advance(60.0, np.array([0.0]))[0]), 6)   # 2 * exp(-1)
    0.735759
    """

    def __init__(self, sigma, *, tau_s: float):
        super().__init__(sigma, "GaussMarkov1")
        if not (np.isfinite(tau_s) and tau_s > 0.0):
            raise ValueError(f"GaussMarkov1: tau_s must be finite and > 0 s, got {tau_s!r}")
        self._tau_s = float(tau_s)
        self._x = [math.nan] * self._sigma.size
        self._step_dt_s = math.nan
        self._phi = math.nan
        self._gain = [math.nan] * self._sigma.size

    @property
    def tau_s(self) -> float:
        """Correlation time, s."""
        return self._tau_s

    def start_floats(self, w: list[float]) -> list[float]:
        self._x = [s * x for s, x in zip(self._sigma_list, w, strict=True)]
        return self._x

    def _coefficients(self, dt_s: float) -> None:
        """phi = exp(-h/tau) and the gains q sigma, q = sqrt(1 - phi^2), of a step ``dt_s`` (kept for the next one)."""
        if not dt_s > 0.0:
            raise ValueError(f"GaussMarkov1: dt_s must be > 0 s, got {dt_s!r}")
        self._phi = float(np.exp(-dt_s / self._tau_s))
        # sqrt(1 - phi^2) written with expm1 to keep precision for dt << tau
        q = float(np.sqrt(-np.expm1(-2.0 * dt_s / self._tau_s)))
        self._gain = [q * s for s in self._sigma_list]
        self._step_dt_s = dt_s

    def advance_floats(self, dt_s: float, w: list[float]) -> list[float]:
        if dt_s != self._step_dt_s:
            self._coefficients(dt_s)
        phi = self._phi
        self._x = [phi * x + g * u for x, g, u in zip(self._x, self._gain, w, strict=True)]
        return self._x


class WhiteNoise(_PerAxisSigmaTerm):
    """Zero-mean white noise with per-axis 1-sigma ``sigma``: ``x_k = sigma w_k``."""

    def __init__(self, sigma):
        super().__init__(sigma, "WhiteNoise")

    def start_floats(self, w: list[float]) -> list[float]:
        return [s * x for s, x in zip(self._sigma_list, w, strict=True)]

    def advance_floats(self, dt_s: float, w: list[float]) -> list[float]:
        return [s * x for s, x in zip(self._sigma_list, w, strict=True)]


class ConstantBias(ErrorTerm):
    """A constant offset ``bias`` (draws no random numbers)."""

    def __init__(self, bias):
        self._bias = np.array(bias, dtype=float).reshape(-1)
        if not np.all(np.isfinite(self._bias)):
            raise ValueError(f"ConstantBias: bias must be finite, got {bias!r}")

    @property
    def n_draws(self) -> int:
        return 0

    def start_floats(self, w: list[float]) -> list[float]:
        return self._bias.tolist()

    def advance_floats(self, dt_s: float, w: list[float]) -> list[float]:
        return self._bias.tolist()
