""""Hold": a deliberately different flight-software FMU, for the testbed's bring-your-own-FMU tests.

It estimates nothing and never commands.  Its outputs are the taff unit's (the names, types and
units of docs/interfaces.md) but keep their initial values whatever the navigation says: NaN
estimates and sigmas, the filter never converged, command id 0 (no maneuver, ever), every state
machine in state 0.  It has the navigation inputs and none of the a-priori or telecommand inputs
(the testbed does not feed those), a parameter and an output of its own, a default step of 10 s
and no FMU-state support (so the testbed writes no checkpoint with it).  Written against
pythonfmu alone, as a team outside this project would write it: nothing of the project is
imported.  ``tests/foreign_fmus.py hold OUT.fmu`` builds it and writes the units into its
modelDescription.xml (pythonfmu 0.7 writes none) from :data:`VARIABLES`.
"""

from pythonfmu import Boolean, DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

NAN = float("nan")
ROE = ("da", "dex", "dey", "dix", "diy", "du")
WHO = ("leader", "chaser")

VARIABLES = (
    # (name, type, causality, variability, unit, initial value)
    ("log_every_steps", "Integer", "parameter", "fixed", "", 0),
    *((f"{who}_nav_{q}_ecef_{a}", "Real", "input", "continuous", "m" if q == "r" else "m/s", NAN)
      for who in WHO for q in ("r", "v") for a in "xyz"),
    *((f"{who}_nav_valid", "Boolean", "input", "discrete", "", False) for who in WHO),
    *((f"roe_est_{c}", "Real", "output", "discrete", "m", NAN) for c in ROE),
    *((f"roe_sigma_{c}", "Real", "output", "discrete", "m", NAN) for c in ROE),
    ("cmd_epoch", "Real", "output", "discrete", "s", 0.0),
    *((f"cmd_dv_rtn_{c}", "Real", "output", "discrete", "m/s", 0.0) for c in "rtn"),
    ("min_rn_separation", "Real", "output", "discrete", "m", NAN),
    ("da_drift_rate_est", "Real", "output", "discrete", "m/s", 0.0),
    ("fsm_inplane_state", "Integer", "output", "discrete", "", 0),
    ("fsm_outofplane_state", "Integer", "output", "discrete", "", 0),
    ("cmd_id", "Integer", "output", "discrete", "", 0),
    ("nav_flags", "Integer", "output", "discrete", "", 0),
    ("tc_refused_count", "Integer", "output", "discrete", "", 0),
    ("filter_converged", "Boolean", "output", "discrete", "", False),
    ("safety_alarm", "Boolean", "output", "discrete", "", False),
    ("valid_steps", "Integer", "output", "discrete", "", 0),
)
"""Every variable of the FMU, in its order."""

_CLASS = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_PY = {"Real": float, "Integer": int, "Boolean": bool}


class HoldTaff(Fmi2Slave):
    """Holds everything: counts the steps with both navigation solutions valid, and that is all."""

    author = "bring-your-own-FMU test of the TAFF testbed"
    description = "flight software that estimates nothing and never commands"
    default_experiment = DefaultExperiment(start_time=0.0, step_size=10.0)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, type_, causality, variability, _unit, value in VARIABLES:
            setattr(self, name, _PY[type_](value))
            self.register_variable(_CLASS[type_](name, causality=Fmi2Causality[causality],
                                                 variability=Fmi2Variability[variability]))
        self._steps = 0

    def do_step(self, current_time, step_size):
        self._steps += 1
        if self.leader_nav_valid and self.chaser_nav_valid:
            self.valid_steps += 1
        if self.log_every_steps > 0 and self._steps % self.log_every_steps == 0:
            self.log(f"hold: t = {current_time + step_size:.0f} s, {self.valid_steps} steps with both solutions valid")
        return True
