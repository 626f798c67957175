"""What the gnss unit's FMU state holds beside its variables (fmu_support/state_format.py).

The model is rebuilt from the state's parameters (:class:`gnss_fmu.model.GnssModel`), then given
back what evolves: each receiver's error terms and last errors, the three random streams and
the unread part of their block, and for the measurement-level model the broadcast errors, the
channels, the code, multipath and clock processes, the last draws, fix and guess, the obliquity
table and every generator.  The configuration (sigmas, windows, the constellation's tables)
stays as built.  Every attribute of these objects is declared below, as state or as fixed
configuration: an attribute added without a declaration makes the state unwritable
(tests/test_fmu_state.py), so the state and its loader cannot drift apart.
"""

from __future__ import annotations

from fmu_support.state_format import (BOOL, FLOAT, INT, RNG, STR, Array, Attrs, ByClass, Keys, Nullable, Record, Seq, Tuple,
                                      f8)

from .constellation import BroadcastErrors
from .error_models import ConstantBias, GaussMarkov1, WhiteNoise
from .ionosphere import ObliquityTable
from .measurement_model import MeasurementReceivers
from .model import GnssModel
from .pseudorange import N_NORMALS_PER_SAT, N_UNIFORMS_PER_SAT, Channels, MeasurementReceiver
from .receiver import CorrelatedPairNormals, Receiver

_SIGMA = ("_sigma", "_sigma_list")
ERROR_TERM = ByClass(
    Attrs(GaussMarkov1, {"_x": Seq(FLOAT), "_step_dt_s": FLOAT, "_phi": FLOAT, "_gain": Seq(FLOAT)}, fixed=(*_SIGMA, "_tau_s")),
    Attrs(WhiteNoise, {}, fixed=_SIGMA),
    Attrs(ConstantBias, {}, fixed=("_bias",)),
)
RECEIVER = Attrs(Receiver, {"_pos_terms": Seq(ERROR_TERM, as_tuple=True), "_vel_terms": Seq(ERROR_TERM, as_tuple=True),
                            "_errors": f8(2, 3), "_started": BOOL}, fixed=("_n_draws", "_plan"))
"""A statistical receiver; its terms are those built from the parameters (``_plan`` refers to them), given back their state."""
PAIR_NORMALS = Attrs(CorrelatedPairNormals, {"_common": RNG, "_leader": RNG, "_chaser": RNG, "_w_leader": Seq(FLOAT),
                                             "_w_chaser": Seq(FLOAT), "_next": INT}, fixed=("_a", "_b"))

CHANNELS = Attrs(Channels, {"assigned": Array("|b1", (None,)), "ready_s": f8(None), "started": BOOL},
                 fixed=("n_channels", "rule", "acq_time_max_s"))
OBLIQUITY = Record(ObliquityTable, {"r_rx_km": INT, "values": f8(None)})
MEASUREMENT_RECEIVER = Attrs(MeasurementReceiver, {
    "_rng": RNG,
    "channels": CHANNELS,
    "_code_unit": f8(None),
    "_mp_unit": f8(None),
    "_clock": f8(2),
    "_normals": f8(N_NORMALS_PER_SAT, None),
    "_uniforms": f8(N_UNIFORMS_PER_SAT, None),
    "_t_last_s": Nullable(FLOAT),
    "_last_fix": Nullable(Tuple(FLOAT, f8(3), f8(3), FLOAT, FLOAT)),
    "_guess": Nullable(Tuple(FLOAT, Nullable(f8(3)), FLOAT)),
    "_obliquity": Nullable(OBLIQUITY),
}, fixed=("_cfg", "_n"))
MEASUREMENT_MODEL = Attrs(MeasurementReceivers, {
    "_rng_common": RNG,
    "broadcast": Attrs(BroadcastErrors, {"_x": f8(None, 4)}, fixed=("_sigma", "_tau_s", "n_draws")),
    "receivers": Keys({who: MEASUREMENT_RECEIVER for who in ("leader", "chaser")}),
    "_t_last_s": Nullable(FLOAT),
}, fixed=("config", "constellation", "vtec"))

GNSS_MODEL = Attrs(GnssModel, {
    "_leader": RECEIVER,
    "_chaser": RECEIVER,
    "_noise": PAIR_NORMALS,
    "_t_last_s": Nullable(FLOAT),
    "_measured": Nullable(MEASUREMENT_MODEL),
}, fixed=("_config", "_isl", "_rx_outages", "_outlier_windows", "_outlier_rtn"))
"""The gnss model's evolving state (statistical and, when chosen, measurement level)."""

INTERNAL = Keys({"_model": Nullable(GNSS_MODEL), "_start_time": FLOAT, "_init_error": STR})
"""The internal state of the gnss slave: the model (None before initialization), the start time
and why initialization failed ("" if it did not)."""

__all__ = ["GNSS_MODEL", "INTERNAL"]
