"""The orbit unit's model: two satellites, thrusters, ground plan, outputs by contract name.

Plain Python (no FMI): ``OrbitModel(cfg)`` resets to the scenario epoch;
``update(t_start, t_end, command)`` integrates one communication step and returns the
outputs at ``t_end`` keyed by the variable names of docs/interfaces.md.
"""

from __future__ import annotations

import copy
import logging
import math
from dataclasses import dataclass

import brahe as bh
import numpy as np

from . import forces
from .config import OrbitConfig, parse_epoch_utc
from .elements import chaser_elements_from_roe
from .interface import REPORT_OUTPUTS_INT, REPORT_OUTPUTS_REAL, STATE_OUTPUTS, WHO
from .propagator import SatellitePropagator
from .thrusters import (Burn, BurnKind, Refusal, ground_plan_epoch_s, orbital_period, plan_command_burn,
                        plan_ground_burn, spawn_streams)

log = logging.getLogger(__name__)


MAX_STEPS_AHEAD = 128
"""Most epochs whose state outputs are computed in one batch (:meth:`OrbitModel._states_ahead`;
61 with the default 600 s look-ahead and 10 s steps)."""

GM_EARTH = bh.GM_EARTH
"""Earth's gravitational parameter used by brahe's point-mass term, m^3/s^2 (the interface's
``GM_EARTH_M3_S2`` is the same number for those who do not import brahe; tested equal)."""


@dataclass(frozen=True)
class Command:
    """TAFF command inputs held over a step (a new ``cmd_id`` value is a new command)."""

    cmd_id: int = 0
    cmd_epoch: float = 0.0
    """Burn centre, s since the scenario epoch."""
    cmd_dv_rtn: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Impulse in the chaser's RTN frame, m/s."""


def brahe_epoch(cfg: OrbitConfig) -> "bh.Epoch":
    t = parse_epoch_utc(cfg.epoch_utc)
    return bh.Epoch.from_datetime(t.year, t.month, t.day, t.hour, t.minute,
                                  float(t.second), float(t.microsecond) * 1e3, bh.TimeSystem.UTC)


def initial_states(cfg: OrbitConfig) -> tuple[np.ndarray, np.ndarray]:
    """GCRF states (m, m/s) of leader and chaser at t0 from the leader's osculating
    elements and the initial ROE (Eq. 4 inverted, chaser's a as scale)."""
    d2r = math.pi / 180.0
    leader_oe = np.array([cfg.leader_a, cfg.leader_e, cfg.leader_i_deg * d2r,
                          cfg.leader_raan_deg * d2r, cfg.leader_argp_deg * d2r,
                          cfg.leader_mean_anomaly_deg * d2r])
    roe = np.array([cfg.roe0_da, cfg.roe0_dex, cfg.roe0_dey, cfg.roe0_dix, cfg.roe0_diy, cfg.roe0_du])
    chaser_oe = chaser_elements_from_roe(leader_oe, roe)
    x_l = np.asarray(bh.state_koe_to_eci(leader_oe, bh.AngleFormat.RADIANS), dtype=float)
    x_c = np.asarray(bh.state_koe_to_eci(chaser_oe, bh.AngleFormat.RADIANS), dtype=float)
    return x_l, x_c


class OrbitModel:
    """Leader and chaser truth with TAFF-commanded and ground-planned finite burns."""

    def __init__(self, cfg: OrbitConfig | None = None) -> None:
        self.cfg = cfg if cfg is not None else OrbitConfig()
        self.reset()

    def reset(self) -> None:
        cfg = self.cfg
        cfg.validate()
        forces.use_bundled_data()
        self.epoch0 = brahe_epoch(cfg)
        self.earth = forces.EarthOrientation(self.epoch0)
        force_config = forces.force_model(cfg)
        x_l, x_c = initial_states(cfg)

        def pconf():
            return forces.propagation_config(cfg)

        self.sats = {
            who: SatellitePropagator(
                epoch0=self.epoch0, t0=0.0, state0=x, params=forces.spacecraft_params(getattr(cfg, who)),
                force_config=force_config, propagation_config_factory=pconf,
                lookahead_s=cfg.lookahead_s)
            for who, x in zip(WHO, (x_l, x_c))
        }
        self._sat_list = tuple(self.sats[who] for who in WHO)
        self.rngs = spawn_streams(cfg.seed)
        self.last_cmd_id = 0
        self.pending: list[Burn] = []
        """Scheduled burns not yet reported as completed, sorted by end time."""
        self.executed: list[Burn] = []
        self.refusals: list[Refusal] = []
        self._ground_next = {who: 1 for who in WHO}
        self._ground_due = self._next_ground_start()
        self.t = 0.0
        self.out: dict[str, float | int] = {name: 0.0 for name in STATE_OUTPUTS + REPORT_OUTPUTS_REAL}
        self.out.update({name: 0 for name in REPORT_OUTPUTS_INT})
        self._ahead: dict[float, list[float]] = {}
        """State output values already computed for the steps ahead, by step end (s)."""
        self._foresee = True
        """False once a step ended where none was foreseen: each step's states computed alone."""
        self._write_states(0.0)

    # -- state (FMU get/set state) ----------------------------------------------------
    _STATE_FIELDS = ("rngs", "last_cmd_id", "pending", "executed", "refusals", "_ground_next", "t", "out")

    def snapshot(self) -> dict:
        """The whole evolving state, as an independent copy: random generators, burns, reports,
        outputs and each satellite's propagation (:meth:`SatellitePropagator.snapshot`)."""
        snap = copy.deepcopy({name: getattr(self, name) for name in self._STATE_FIELDS})
        snap["sats"] = {who: copy.deepcopy(sat.snapshot()) for who, sat in self.sats.items()}
        return snap

    def restore(self, snap: dict) -> None:
        """Continue from a :meth:`snapshot` of a model with the same configuration."""
        state = copy.deepcopy(snap)
        sats = state.pop("sats")
        for who, sat in self.sats.items():
            sat.restore(sats[who])
        for name in self._STATE_FIELDS:
            setattr(self, name, state[name])
        self._ground_due = self._next_ground_start()
        self._ahead, self._foresee = {}, True

    # -- inputs ----------------------------------------------------------------------
    def _take_command(self, t_start: float, cmd: Command) -> None:
        if cmd.cmd_id == self.last_cmd_id:
            return
        self.last_cmd_id = cmd.cmd_id
        if cmd.cmd_id == 0:
            return  # 0 is "no command" (taff's initial value)
        sat = self.sats["chaser"]
        sat.advance_to(t_start)
        x_c = sat.state(t_start)
        result = plan_command_burn(
            ident=cmd.cmd_id, epoch=float(cmd.cmd_epoch), dv_rtn=np.asarray(cmd.cmd_dv_rtn, dtype=float),
            step_start=t_start, period_s=orbital_period(x_c, GM_EARTH), cfg=self.cfg,
            mass=self.cfg.chaser.mass, rng=self.rngs["command"])
        if isinstance(result, Refusal):
            self.refusals.append(result)
            self.out["cmd_refused_count"] = len(self.refusals)
            self.out["cmd_refused_id"] = int(result.ident)
            log.warning("orbit: command %d refused at t=%.1f s: %s", result.ident, t_start,
                        result.reason.value)
            return
        self._schedule(result, t_start)

    def _schedule(self, burn: Burn, keep_from: float) -> None:
        self._ahead.clear()
        self.sats[burn.who].schedule(burn, keep_from=keep_from)
        self.pending.append(burn)
        self.pending.sort(key=lambda b: b.t_end)

    def _plan_ground(self, t_start: float, t_end: float) -> None:
        # Schedule each planned maneuver well before the integration reaches it (no cut-back).
        reach = t_end + 2.0 * self.cfg.lookahead_s + 60.0
        if reach < self._ground_due:
            return
        for who in WHO:
            while True:
                burn = plan_ground_burn(who=who, ordinal=self._ground_next[who], cfg=self.cfg,
                                        mass=getattr(self.cfg, who).mass, rng=self.rngs[f"ground_{who}"]) \
                    if self._peek_ground_start(who) <= reach else None
                if burn is None:
                    break
                self._ground_next[who] += 1
                self._schedule(burn, t_start)
        self._ground_due = self._next_ground_start()

    def _next_ground_start(self) -> float:
        """Start (s) of the earliest ground maneuver not yet scheduled (inf: none planned)."""
        return min(self._peek_ground_start(who) for who in WHO)

    def _peek_ground_start(self, who: str) -> float:
        cfg = self.cfg
        if cfg.ground_man_interval <= 0.0 or cfg.ground_man_dv <= 0.0:
            return math.inf
        epoch = ground_plan_epoch_s(first_s=cfg.ground_man_first, interval_s=cfg.ground_man_interval, ordinal=self._ground_next[who])
        return epoch - 0.5 * cfg.ground_man_dv * getattr(cfg, who).mass / cfg.ground_thrust_n

    # -- outputs ---------------------------------------------------------------------
    def _write_states(self, t: float, h: float = 0.0) -> None:
        """The state outputs at t (GCRF and ITRF of both satellites), from the states ahead when
        they hold t, else computed for t and the steps of length h (s) that follow it within the
        integrated span (:meth:`_states_ahead`)."""
        values = self._ahead.pop(t, None)
        if values is None:
            if self._ahead:  # the steps were not those foreseen: compute each step alone from now on
                self._ahead.clear()
                self._foresee = False
            values = self._states_ahead(t, h if self._foresee else 0.0)
        self.out.update(zip(STATE_OUTPUTS, values))

    def _states_ahead(self, t: float, h: float) -> list[float]:
        """The state output values at t; those at t + h, t + 2h, ... up to the end of the span
        both satellites are integrated over are kept in ``_ahead`` (by time, s).

        The states there are final once integrated: only a newly scheduled burn changes them
        (it cuts the span back), and :meth:`_schedule` then forgets ``_ahead``.  Computing many
        epochs in one batch costs ~4 us an epoch instead of ~14 (bench/profile-orbit.md); the
        values are the same bits.
        """
        times = [t]
        if h > 0.0:
            horizon = min(sat.horizon for sat in self._sat_list)
            while times[-1] + h <= horizon and len(times) < MAX_STEPS_AHEAD:
                times.append(times[-1] + h)
        x = np.stack([sat.states(times) for sat in self._sat_list], axis=1)
        r_itrf, v_itrf = self.earth.gcrf_to_itrf_batch(times, x)
        # per epoch and satellite: r, v GCRF, r, v ITRF, the order of STATE_OUTPUTS
        rows = np.concatenate((x, r_itrf, v_itrf), axis=2).reshape(len(times), -1).tolist()
        self._ahead = dict(zip(times[1:], rows[1:]))
        return rows[0]

    def _report(self, burn: Burn) -> None:
        out = self.out
        self.executed.append(burn)
        if burn.kind is BurnKind.TAFF_COMMAND:
            out["chaser_cmd_exec_id"] = burn.ident
            out["chaser_cmd_exec_epoch"] = burn.epoch
            for axis, v in zip("rtn", burn.dv_act_rtn):
                out[f"chaser_cmd_exec_dv_rtn_{axis}"] = v
        elif burn.kind is BurnKind.GROUND:
            p = burn.who
            out[f"{p}_ground_man_count"] = burn.ident
            out[f"{p}_ground_man_epoch"] = burn.epoch
            for axis, vc, va in zip("rtn", burn.dv_cmd_rtn, burn.dv_act_rtn):
                out[f"{p}_ground_man_dv_cmd_rtn_{axis}"] = vc
                out[f"{p}_ground_man_dv_rtn_{axis}"] = va
        else:
            raise ValueError(f"orbit: unknown burn kind {burn.kind!r}")

    # -- step ------------------------------------------------------------------------
    def update(self, t_start: float, t_end: float, cmd: Command = Command()) -> dict[str, float | int]:
        """Integrate [t_start, t_end] (s since epoch) with the command held over the step;
        return the outputs at t_end (the dict is reused: copy it to keep a snapshot)."""
        if not t_end > t_start:
            raise ValueError(f"orbit: step end {t_end} must be after its start {t_start}")
        self._plan_ground(t_start, t_end)
        self._take_command(t_start, cmd)
        for sat in self.sats.values():
            sat.advance_to(t_end)
        self._write_states(t_end, t_end - t_start)
        while self.pending and self.pending[0].t_end <= t_end:
            self._report(self.pending.pop(0))
        self.t = t_end
        return self.out
