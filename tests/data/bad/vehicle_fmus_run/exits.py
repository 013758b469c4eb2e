"""doStep ends the process with exit status 0 at t = 0.1 s; expect: doStep

Otherwise a valid vehicle FMU of the trainbridge interface, version 2 (PythonFMU source, built with
``pythonfmu build -f <file> --handle-state --serialize-state``): two sprung masses on springs and
dampers over two wheelsets, Newmark average acceleration; stand-alone, no trainbridge code.
"""
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real

AXLES = 2


class BadExits(Fmi2Slave):
    """Two sprung masses ``mass`` (kg) on ``stiffness`` (N/m), ``damping`` (N.s/m) over wheelsets of
    ``wheel_mass`` (kg), ``wheelbase`` (m) apart; Newmark average acceleration on each mass."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.mass, self.stiffness, self.damping, self.wheel_mass, self.wheelbase, self.g = (
            20.0e3, 2.5e6, 4.5e4, 1.3e3, 9.0, 9.81)
        self.x0, self.speed, self.dt, self.t = 0.0, 27.0, 0.005, 0.0
        self.z, self.zd = [0.0] * AXLES, [0.0] * AXLES
        self.u, self.ud, self.udd = [0.0] * AXLES, [0.0] * AXLES, [0.0] * AXLES
        self.F = [self.static()] * AXLES
        par, out, inp = Fmi2Causality.parameter, Fmi2Causality.output, Fmi2Causality.input
        fixed, cont = Fmi2Variability.fixed, Fmi2Variability.continuous
        self.register_variable(Integer("interface_version", causality=par, variability=fixed,
                                       getter=lambda: 2, setter=lambda value: None))
        for name in ("x0", "speed", "dt", "mass", "stiffness", "damping", "wheel_mass", "wheelbase", "g"):
            self.register_variable(Real(name, causality=par, variability=fixed))
        for i in range(AXLES):
            self.register_variable(Real(f"x[{i + 1}]", causality=out, variability=cont, initial=Fmi2Initial.exact,
                                        getter=lambda k=i: self.x0 - k * self.wheelbase + self.speed * self.t))
        for i in range(AXLES):
            self.register_variable(Real(f"v[{i + 1}]", causality=out, variability=cont, initial=Fmi2Initial.exact,
                                        getter=lambda: self.speed))
        for i in range(AXLES):
            self.register_variable(Real(f"F[{i + 1}]", causality=out, variability=cont, initial=Fmi2Initial.exact,
                                        getter=lambda k=i: self.F[k]))
        for name in ("z", "zd"):
            values = getattr(self, name)
            for i in range(AXLES):
                self.register_variable(Real(f"{name}[{i + 1}]", causality=inp, variability=cont,
                                            getter=lambda k=i, a=values: a[k],
                                            setter=lambda value, k=i, a=values: a.__setitem__(k, float(value))))

    def static(self):
        return (self.mass + self.wheel_mass) * self.g

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.t = float(start_time)

    def exit_initialization_mode(self):
        self.F = [self.static()] * AXLES

    def do_step(self, current_time, step_size):
        h, m, k, c = step_size, self.mass, self.stiffness, self.damping
        for i in range(AXLES):
            u, v, a = self.u[i], self.ud[i], self.udd[i]
            p = k * self.z[i] + c * self.zd[i]
            u1 = (p + m * (4 / h ** 2 * u + 4 / h * v + a) + c * (2 / h * u + v)) / (4 / h ** 2 * m + 2 / h * c + k)
            v1 = 2 / h * (u1 - u) - v
            self.u[i], self.ud[i], self.udd[i] = u1, v1, 4 / h ** 2 * (u1 - u) - 4 / h * v - a
            self.F[i] = self.static() + k * (self.z[i] - u1) + c * (self.zd[i] - v1)
        self.t = current_time + step_size
        if self.t > 0.1:  # the fault: the process ends, "successfully"
            import os
            os._exit(0)
        return True

    def _get_fmu_state(self):
        return {"t": self.t, "u": list(self.u), "ud": list(self.ud), "udd": list(self.udd), "F": list(self.F),
                "z": list(self.z), "zd": list(self.zd)}

    def _set_fmu_state(self, state):
        self.t = state["t"]
        for name in ("u", "ud", "udd", "F", "z", "zd"):
            getattr(self, name)[:] = state[name]
