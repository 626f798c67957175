"""pythonfmu slave of the probe unit (test data for master/build.py)."""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String

from tbuild_probe_fmu.model import step


class TbuildProbe(Fmi2Slave):
    """Probe: Real/Integer/Boolean/String variables of every causality the build handles."""

    author = "taff-cosim tests"
    description = "build machinery probe"

    FMU_UNITS = {
        "gain": "1",
        "offset_m": "m",
        "u_m": "m",
        "v_m_s": "m/s",
        "y_m": "m",
        "z_m": "m",
        "angle_deg": "deg",
        "accel_m_s2": "m/s2",
        "nav_m": "m",
    }
    FMU_DEPENDENCIES = {
        "y_m": ["u_m"],
        "z_m": [],
        "accel_m_s2": ["v_m_s", "u_m"],
        "count": [],
        "flag": ["cmd_id"],
    }

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.gain = 2.0
        self.offset_m = 1.0
        self.label = "probe"
        self.angle_deg = 0.0
        self.u_m = 0.0
        self.v_m_s = 0.0
        self.cmd_id = 0
        self.y_m = 0.0
        self.z_m = 0.0
        self.accel_m_s2 = 0.0
        self.count = 0
        self.flag = False
        self.nav_m = float("nan")  # "missing" as the gnss outputs say it: a NaN start value
        par, inp, out, loc = (Fmi2Causality.parameter, Fmi2Causality.input,
                              Fmi2Causality.output, Fmi2Causality.local)
        fixed, tunable, disc = Fmi2Variability.fixed, Fmi2Variability.tunable, Fmi2Variability.discrete
        self.register_variable(Real("gain", causality=par, variability=tunable))
        self.register_variable(Real("offset_m", causality=par, variability=fixed))
        self.register_variable(String("label", causality=par, variability=fixed))
        self.register_variable(Real("angle_deg", causality=loc))
        self.register_variable(Real("u_m", causality=inp))
        self.register_variable(Real("v_m_s", causality=inp))
        self.register_variable(Integer("cmd_id", causality=inp, variability=disc))
        self.register_variable(Real("y_m", causality=out))
        self.register_variable(Real("z_m", causality=out))
        self.register_variable(Real("accel_m_s2", causality=out))
        self.register_variable(Integer("count", causality=out, variability=disc))
        self.register_variable(Boolean("flag", causality=out, variability=disc))
        self.register_variable(Real("nav_m", causality=inp))

    def do_step(self, current_time, step_size):
        out = step(gain=self.gain, offset_m=self.offset_m, u_m=self.u_m, v_m_s=self.v_m_s,
                   z_m=self.z_m, h_s=step_size)
        self.y_m, self.z_m = out.y_m, out.z_m
        self.accel_m_s2 = 0.0
        self.count += 1
        self.flag = self.cmd_id % 2 == 1
        return True
