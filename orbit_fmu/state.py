"""What the orbit unit's FMU state holds beside its variables (fmu_support/state_format.py).

The model is rebuilt from the state's parameters and continues from its snapshot
(:meth:`orbit_fmu.model.OrbitModel.snapshot`): the three random streams, the last command taken,
the burns pending and executed, the refusals, the next ground maneuver of each satellite, the time
and the outputs, and per satellite its burns and, per kept integration segment, its span, its
burns, its exact start state and every ``propagate_to`` target (brahe's integrator cannot be
copied: the segments are replayed, bit for bit).  The snapshot's keys and the fields of each
burn and refusal are declared below: anything else makes the state unwritable.
"""

from __future__ import annotations

from fmu_support.state_format import FLOAT, INT, RNG, STR, EnumOf, Keys, Nullable, Record, Seq, Tuple, dataclass_fields, f8, floats

from .interface import REPORT_OUTPUTS_INT, REPORT_OUTPUTS_REAL, STATE_OUTPUTS, WHO
from .model import OrbitModel
from .thrusters import Burn, BurnKind, Refusal, RefusalReason

BURN = Record(Burn, dataclass_fields(Burn, kind=EnumOf(BurnKind), dv_cmd_rtn=floats(3), dv_act_rtn=floats(3)))
REFUSAL = Record(Refusal, dataclass_fields(Refusal, reason=EnumOf(RefusalReason)))
SEGMENT = Tuple(FLOAT, FLOAT, Seq(BURN, as_tuple=True), f8(6), Seq(FLOAT), FLOAT)
"""(t_start, t_end, burns, GCRF start state, propagate_to targets, horizon) of one integration segment."""
SATELLITE = Keys({"burns": Seq(BURN), "segments": Seq(SEGMENT)})

SNAPSHOT = Keys({
    "rngs": Keys({name: RNG for name in ("command", "ground_leader", "ground_chaser")}),
    "last_cmd_id": INT,
    "pending": Seq(BURN),
    "executed": Seq(BURN),
    "refusals": Seq(REFUSAL),
    "_ground_next": Keys({who: INT for who in WHO}),
    "t": FLOAT,
    "out": Keys({**{name: FLOAT for name in STATE_OUTPUTS + REPORT_OUTPUTS_REAL}, **{name: INT for name in REPORT_OUTPUTS_INT}}),
    "sats": Keys({who: SATELLITE for who in WHO}),
})
"""An :meth:`OrbitModel.snapshot`."""
if set(SNAPSHOT.fields) != {*OrbitModel._STATE_FIELDS, "sats"}:  # pragma: no cover - a declaration out of date fails at import
    raise TypeError(f"orbit state declaration: snapshot fields {sorted(SNAPSHOT.fields)}, the model's {sorted(OrbitModel._STATE_FIELDS)}")

INTERNAL = Keys({"_model": Nullable(SNAPSHOT), "_init_error": STR})
"""The internal state of the orbit slave: the model's snapshot (None before initialization) and
why initialization failed ("" if it did not)."""

__all__ = ["INTERNAL", "SNAPSHOT"]
