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

import numpy as np
from pythonfmu import Fmi2Slave

from fmu_support.slave import GuardedLifecycle, PickledInternalState, register_interface
from gnss_fmu.config import GnssConfig
from gnss_fmu.interface import INTERFACE, names
from gnss_fmu.model import GnssModel, TruthEcef

_NAMES = {(who, q): names(who, q) for who in ("leader", "chaser") for q in ("r", "v", "nav_r", "nav_v")}
"""The variable names of each copied 3-vector, formed once."""


class Gnss(GuardedLifecycle, PickledInternalState, Fmi2Slave):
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
    def _read(self, who: str, quantity: str) -> np.ndarray:
        return np.array([getattr(self, n) for n in _NAMES[who, quantity]], dtype=float)

    def _write(self, who: str, quantity: str, values: np.ndarray) -> None:
        for n, x in zip(_NAMES[who, quantity], np.asarray(values, dtype=float).tolist()):
            setattr(self, n, x)

    def _compute(self, t_s: float) -> None:
        truth = TruthEcef(self._read("leader", "r"), self._read("leader", "v"),
                          self._read("chaser", "r"), self._read("chaser", "v"))
        out = self._model.update(t_s, truth)
        self._write("leader", "nav_r", out.leader_nav_r_ecef_m)
        self._write("leader", "nav_v", out.leader_nav_v_ecef_m_s)
        self._write("chaser", "nav_r", out.chaser_nav_r_ecef_m)
        self._write("chaser", "nav_v", out.chaser_nav_v_ecef_m_s)
        self.leader_nav_valid = bool(out.leader_nav_valid)
        self.chaser_nav_valid = bool(out.chaser_nav_valid)
        self.isl_range = float(out.isl_range_m)
        self.leader_sats_used = int(out.leader_sats_used)
        self.chaser_sats_used = int(out.chaser_sats_used)
        self.shared_sats = int(out.shared_sats)
        self.leader_pdop = float(out.leader_pdop)
        self.chaser_pdop = float(out.chaser_pdop)

    # -- FMU state (canGetAndSetFMUstate, canSerializeFMUstate): the model behind the variables
    # (error processes, random generators, ...) is pickled with them (fmu_support.slave).
    _INTERNAL_STATE = ("_model", "_start_time", "_init_error")
