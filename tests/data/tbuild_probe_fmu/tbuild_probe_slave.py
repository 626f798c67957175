"""pythonfmu slave of the probe unit (test data for master/fmutools/build.py)."""

from pythonfmu import Fmi2Slave

from fmu_support.interface import BOOLEAN, DISCRETE, FIXED, INPUT, INTEGER, OUTPUT, PARAMETER, REAL, STRING, Interface, Range, Var
from fmu_support.slave import register_interface
from tbuild_probe_fmu.model import step

INTERFACE = Interface("probe", (
    Var("gain", REAL, PARAMETER, "tunable", "1", 2.0, Range(0.0, 10.0), "gain of y"),
    Var("offset_m", REAL, PARAMETER, FIXED, "m", 1.0, None, "offset of y"),
    Var("label", STRING, PARAMETER, FIXED, "", "probe"),
    Var("angle_deg", REAL, "local", "continuous", "deg", 0.0),
    Var("u_m", REAL, INPUT, "continuous", "m", 0.0),
    Var("v_m_s", REAL, INPUT, "continuous", "m/s", 0.0),
    Var("cmd_id", INTEGER, INPUT, DISCRETE, "", 0, Range(0, 100)),
    Var("y_m", REAL, OUTPUT, "continuous", "m", 0.0, depends=("u_m",)),
    Var("z_m", REAL, OUTPUT, "continuous", "m", 0.0),
    Var("accel_m_s2", REAL, OUTPUT, "continuous", "m/s2", 0.0, depends=("v_m_s", "u_m")),
    Var("count", INTEGER, OUTPUT, DISCRETE, "", 0),
    Var("flag", BOOLEAN, OUTPUT, DISCRETE, "", False, depends=("cmd_id",)),
    Var("nav_m", REAL, INPUT, "continuous", "m", float("nan")),  # "missing" as the gnss outputs say it: a NaN start value
))


class TbuildProbe(Fmi2Slave):
    """Probe: Real/Integer/Boolean/String variables of every causality the build handles."""

    author = "taff-cosim tests"
    description = "build machinery probe"

    INTERFACE = INTERFACE

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        register_interface(self, INTERFACE)

    def do_step(self, current_time, step_size):
        out = step(gain=self.gain, offset_m=self.offset_m, u_m=self.u_m, v_m_s=self.v_m_s,
                   z_m=self.z_m, h_s=step_size)
        self.y_m, self.z_m = out.y_m, out.z_m
        self.accel_m_s2 = 0.0
        self.count += 1
        self.flag = self.cmd_id % 2 == 1
        return True
