"""Numerical propagation of leader and chaser with finite burns, on brahe.

Why the propagation looks the way it does: stopping brahe's integrator at every 10 s
communication step costs ~8x a bare propagation (each stop truncates a step of
~40 s and restarts). Instead each satellite is integrated *ahead* (to ``lookahead_s``
beyond the step end, 600 s by default, in one ``propagate_to``) with brahe's RKF78
integrator storing every accepted step with its acceleration, and the states at the
communication points are taken from brahe's quintic Hermite interpolation of that
trajectory (error < 1 mm, measured in the tests and docs/orbit-convergence.md). Not inside
a burn: brahe stores the force model's accelerations without the control input, so there the
interpolation would miss the thrust (3 cm, 2 mm/s inside a 1 N burn); a burn segment is
integrated to each communication point instead (burns are short: a few stops each).
(brahe 1.8's ``step()`` / ``step_past()`` are not used: they took ~1000x more
trajectory points than ``propagate_to`` and slowed down quadratically when measured.) Burn start/end epochs are hard boundaries: the integrator
lands exactly on them and a new *segment* (a fresh brahe propagator with the burns
active in it as a control acceleration) starts from that exact state. When a new
command's burn starts inside the already-integrated span, the span is cut back to
the last accepted integrator step before the burn start (an exact state, not an
interpolated one) and integration resumes from there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import brahe as bh
import numpy as np

from .elements import rtn_basis
from .thrusters import Burn

_ZERO3 = np.zeros(3)


def _make_control(accel_rtn: np.ndarray):
    """brahe control input: constant RTN acceleration (m/s^2) of the active burns."""
    a_rtn = np.array(accel_rtn, dtype=float)

    def control(_t: float, x: np.ndarray, _params: np.ndarray) -> np.ndarray:
        out = np.zeros(6)
        out[3:6] = rtn_basis(x) @ a_rtn
        return out

    return control


@dataclass
class _Segment:
    """Span [t_start, t_end] of constant thrust, integrated so far up to ``horizon``."""

    t_start: float
    t_end: float
    burns: tuple[Burn, ...]
    prop: object
    state0: np.ndarray
    """Exact GCRF state at ``t_start`` the segment started from."""
    horizon: float = field(init=False)
    targets: list[float] = field(init=False, default_factory=list)
    """Every ``propagate_to`` target so far: replaying them from ``state0`` repeats the bits."""

    def __post_init__(self) -> None:
        self.horizon = self.t_start


def _check_segments(segments) -> None:
    """Segments of a snapshot as :meth:`SatellitePropagator.advance_to` leaves them, else ValueError:
    at least one, in ascending order of start, each with its targets ascending from its start to
    its horizon, which does not pass its end; finite times and start states."""
    if not segments:
        raise ValueError("orbit: a satellite's snapshot has no segment")
    t_prev = -math.inf
    for t_start, t_end, _burns, state0, targets, horizon in segments:
        times = [t_start, *targets, horizon]
        if not all(math.isfinite(t) for t in times) or not np.all(np.isfinite(state0)):
            raise ValueError(f"orbit: segment from t = {t_start!r} s: times or start state not finite")
        if t_start < t_prev or any(b < a for a, b in zip(times, times[1:])) or not horizon <= t_end:
            raise ValueError(f"orbit: segment from t = {t_start!r} s: not after the one before, or targets not ascending to its horizon within its end")
        t_prev = t_start


class SatellitePropagator:
    """One satellite: GCRF truth from brahe with scheduled finite burns.

    ``advance_to(t)`` integrates at least up to t (s since ``epoch0``); ``state(t)``
    returns the GCRF state (m, m/s) there; ``schedule(burn)`` adds a burn (its start
    must not precede the last queried step start).
    """

    def __init__(self, *, epoch0: "bh.Epoch", t0: float, state0: np.ndarray, params: np.ndarray,
                 force_config, propagation_config_factory, lookahead_s: float) -> None:
        self._epoch0 = epoch0
        self._params = np.asarray(params, dtype=float)
        self._force_config = force_config
        self._pconf_factory = propagation_config_factory
        self._lookahead_s = float(lookahead_s)
        self._burns: list[Burn] = []
        self._segments: list[_Segment] = [self._open_segment(t0, np.asarray(state0, dtype=float))]

    # -- segments --------------------------------------------------------------------
    def _boundary_after(self, t: float) -> float:
        nxt = math.inf
        for b in self._burns:
            if b.t_start > t and b.t_start < nxt:
                nxt = b.t_start
            if b.t_end > t and b.t_end < nxt:
                nxt = b.t_end
        return nxt

    def _open_segment(self, t_start: float, state: np.ndarray) -> _Segment:
        active = tuple(b for b in self._burns if b.t_start <= t_start < b.t_end)
        return _Segment(t_start, self._boundary_after(t_start), active, self._propagator(t_start, state, active), np.array(state, dtype=float))

    def _propagator(self, t_start: float, state: np.ndarray, active: tuple[Burn, ...]):
        accel = sum((b.accel_rtn() for b in active), _ZERO3)
        control = _make_control(accel) if active else None
        prop = bh.NumericalOrbitPropagator(
            self._epoch0 + t_start, state, self._pconf_factory(), self._force_config,
            self._params, control_input=control)
        prop.set_trajectory_mode(bh.TrajectoryMode.ALL_STEPS)
        prop.set_interpolation_method(bh.InterpolationMethod.HERMITE_QUINTIC)
        prop.set_eviction_policy_max_age(4.0 * self._lookahead_s + 3600.0)
        return prop

    # -- state (FMU get/set state) ----------------------------------------------------
    def snapshot(self) -> dict:
        """Everything needed to continue bit for bit: the burns and, per kept segment, its start
        state and its ``propagate_to`` targets (brahe's integrator cannot be copied)."""
        return {"burns": list(self._burns),
                "segments": [(s.t_start, s.t_end, s.burns, s.state0.copy(), list(s.targets), s.horizon) for s in self._segments]}

    def restore(self, snap: dict) -> None:
        """Rebuild the segments of a :meth:`snapshot` by replaying their integration from the
        exact start states (same calls, same adaptive steps: the same bits)."""
        _check_segments(snap["segments"])
        self._burns = list(snap["burns"])
        segments = []
        for t_start, t_end, burns, state0, targets, horizon in snap["segments"]:
            prop = self._propagator(t_start, np.array(state0, dtype=float), tuple(burns))
            for target in targets:
                prop.propagate_to(self._epoch0 + target)
            seg = _Segment(t_start, t_end, tuple(burns), prop, np.array(state0, dtype=float))
            seg.horizon, seg.targets = horizon, list(targets)
            segments.append(seg)
        self._segments = segments

    @property
    def horizon(self) -> float:
        """How far the truth is integrated, s since epoch0."""
        return self._segments[-1].horizon

    def advance_to(self, t: float) -> None:
        """Integrate at least to t (and up to ``lookahead_s`` beyond, never across a boundary).

        Inside a burn the integration stops at t itself: brahe's stored accelerations leave the
        control input out, so its Hermite interpolation there would miss the thrust (3 cm and
        2 mm/s inside a 1 N burn; tests/test_orbit_model.py); the state at t is then the
        integrator's own.
        """
        while self._segments[-1].horizon < t:
            seg = self._segments[-1]
            if seg.horizon >= seg.t_end:
                state = np.asarray(seg.prop.current_state())
                self._segments.append(self._open_segment(seg.t_end, state))
                if len(self._segments) > 4:
                    del self._segments[:-4]
                continue
            target = min(seg.t_end, t if seg.burns else t + self._lookahead_s)
            seg.targets.append(target)
            seg.prop.propagate_to(self._epoch0 + target)
            seg.horizon = target

    def state(self, t: float) -> np.ndarray:
        """GCRF state (m, m/s) at t; t must lie in the integrated span of a kept segment."""
        for seg in reversed(self._segments):
            if seg.t_start <= t <= seg.horizon:
                if t == seg.horizon:
                    return np.asarray(seg.prop.current_state())
                return np.asarray(seg.prop.state_eci(self._epoch0 + t))
        raise RuntimeError(f"orbit: state at t={t} s outside the integrated span")

    def states(self, times: list[float]) -> np.ndarray:
        """GCRF states (K x 6, m, m/s) at K ascending times, each as :meth:`state` gives it (one
        brahe call when they all lie in the last segment)."""
        seg = self._segments[-1]
        if not seg.t_start <= times[0] <= times[-1] <= seg.horizon:
            return np.array([self.state(t) for t in times])
        x = np.array(seg.prop.states_eci([self._epoch0 + t for t in times]))
        if times[-1] == seg.horizon:
            x[-1] = seg.prop.current_state()
        return x

    # -- burns -----------------------------------------------------------------------
    def schedule(self, burn: Burn, *, keep_from: float) -> None:
        """Add a burn; cut the integrated span back if it already passed the burn start.

        ``keep_from`` (s): states from this epoch on must stay available (the current
        step start); a cut-back restarts from an integrator step at or before
        min(burn start, keep_from).
        """
        self._burns.append(burn)
        # forget burns that ended long ago (they can no longer be a boundary)
        keep_after = self._segments[0].t_start
        self._burns = [b for b in self._burns if b.t_end > keep_after]
        if burn.t_start < self.horizon:
            self._cut_back(min(burn.t_start, keep_from))
        else:
            last = self._segments[-1]
            last.t_end = min(last.t_end, burn.t_start)

    def _cut_back(self, t_cut: float) -> None:
        while len(self._segments) > 1 and self._segments[-1].t_start > t_cut:
            self._segments.pop()
        seg = self._segments[-1]
        if seg.t_start > t_cut:
            raise RuntimeError(f"orbit: cannot schedule a burn at t={t_cut} s, before the kept span")
        t_node, x_node = seg.t_start, None
        traj = seg.prop.trajectory
        n = traj.len()
        # last accepted integrator step at or before t_cut (exact states, not interpolated)
        for idx in range(n - 1, -1, -1):
            t_i = traj.epoch_at_idx(idx) - self._epoch0
            if t_i <= t_cut:
                t_node, x_node = t_i, np.asarray(traj.state_at_idx(idx))
                break
        if x_node is None or t_node < seg.t_start:
            t_node, x_node = seg.t_start, np.asarray(seg.prop.initial_state())
        self._segments[-1] = self._open_segment(t_node, x_node)
