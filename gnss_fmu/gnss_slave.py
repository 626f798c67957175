"""FMI 2.0 co-simulation adapter of the gnss unit (``fmus/gnss.fmu``): a thin shell over
:class:`gnss_fmu.model.GnssModel`.

Timing: at ``do_step(t, h)`` the inputs hold the orbit unit's truth at ``t + h`` (the master
steps orbit, then gnss, then taff); the outputs are the solutions at ``t + h``.  At exit of
initialization mode the model is built from the parameters and the solutions at the start
time are computed from the inputs then set.

Lifecycle (:class:`fmu_support.slave.GuardedLifecycle`): no method raises into the FMI layer;
an invalid parameter is logged (fmi2Error, the message naming the parameter) at exit of
initialization mode, the outputs stay NaN / invalid, and every ``do_step`` then returns
``False``, which pythonfmu reports as **fmi2Discard**; any internal failure of a step likewise.
Variables: :data:`gnss_fmu.interface.INTERFACE` (docs/interfaces.md, docs/gnss.md).
"""

from __future__ import annotations

from operator import itemgetter

import numpy as np
from pythonfmu import Fmi2Slave

from fmu_support.slave import DataState, GuardedLifecycle, ValueTables, register_interface, state_layout
from gnss_fmu.config import GnssConfig
from gnss_fmu.interface import INTERFACE, names
from gnss_fmu.model import GnssModel, TruthEcef
from gnss_fmu.state import INTERNAL

_TRUTH = tuple(itemgetter(*names(who, q)) for who in ("leader", "chaser") for q in ("r", "v"))
"""The gathers of the four truth 3-vectors (leader r, v; chaser r, v) from the slave's attributes."""
_VECTOR_OUTPUTS = tuple(n for who in ("leader", "chaser") for q in ("nav_r", "nav_v") for n in names(who, q))
_SCALAR_OUTPUTS = ("leader_nav_valid", "chaser_nav_valid", "isl_range", "leader_sats_used", "chaser_sats_used",
                   "shared_sats", "leader_pdop", "chaser_pdop")


class Gnss(GuardedLifecycle, DataState, ValueTables, Fmi2Slave):
    """GNSS receivers of leader (TSX) and chaser (TDX) and the ISL: ECEF truth in, navigation solutions out."""

    author = "TAFF co-simulation project"
    description = ("GNSS navigation solutions of leader and chaser (statistical: Gauss-Markov + white "
                   "errors tuned to the paper's Table 2 GPS row; or measurement level: GPS constellation, "
                   "pseudoranges, least-squares fixes); the leader's through the ISL")

    INTERFACE = INTERFACE

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        register_interface(self, INTERFACE)
        self._model = None
        self._start_time = 0.0
        self._init_error = ""

    # ------------------------------------------------------------------ lifecycle
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._start_time = float(start_time)

    def _build(self) -> GnssModel:
        self._model = GnssModel(GnssConfig.from_fmu_values(self.parameter_values()))
        self._compute(self._start_time)
        return self._model

    def _step(self, t_s: float, h_s: float) -> None:
        self._compute(t_s + h_s)

    # ------------------------------------------------------------------ copy in / out
    def _compute(self, t_s: float) -> None:
        """Truth in from the attributes, the model's update, the outputs out in one ``dict.update``."""
        d = self.__dict__
        truth = TruthEcef(*(np.array(gather(d), dtype=float) for gather in _TRUTH))
        out = self._model.update(t_s, truth)
        vectors = (out.leader_nav_r_ecef_m, out.leader_nav_v_ecef_m_s, out.chaser_nav_r_ecef_m, out.chaser_nav_v_ecef_m_s)
        d.update(zip(_VECTOR_OUTPUTS, [x for v in vectors for x in np.asarray(v, dtype=float).tolist()]))
        d.update(zip(_SCALAR_OUTPUTS, (bool(out.leader_nav_valid), bool(out.chaser_nav_valid), float(out.isl_range_m),
                                       int(out.leader_sats_used), int(out.chaser_sats_used), int(out.shared_sats),
                                       float(out.leader_pdop), float(out.chaser_pdop))))

    # -- FMU state (canGetAndSetFMUstate, canSerializeFMUstate): the variables and the model
    # behind them (error processes, random generators, ...) in the data-only format, as
    # gnss_fmu/state.py declares them (fmu_support.slave.DataState).
    STATE = state_layout(INTERFACE, INTERNAL)

    def _fresh(self, name: str) -> GnssModel | None:
        return GnssModel(GnssConfig.from_fmu_values(self.parameter_values())) if name == "_model" else None
