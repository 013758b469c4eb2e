"""A valid two-axle vehicle FMU of the trainbridge interface, version 2, that the bad sources of this
folder each break in one way (PythonFMU source; built beside each of them as a project file).

Two sprung masses ``mass`` (kg) on ``stiffness`` (N/m) and ``damping`` (N.s/m) over wheelsets of
``wheel_mass`` (kg), ``wheelbase`` (m) apart; Newmark average acceleration on each mass. A bad
source overrides one of the hooks below (``VERSION``, ``RAIL_INPUTS``, the output counts, the
position, speed or initial force of an axle). Stand-alone: PythonFMU only, no trainbridge code.
"""
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real

AXLES = 2


class SoundVehicle(Fmi2Slave):
    """The valid vehicle: see the module docstring."""

    #: The declared interface version (None: not declared).
    VERSION = 2
    #: The rail inputs per axle.
    RAIL_INPUTS = ("z", "zd")
    #: How many of each output it declares.
    OUTPUTS = {"x": AXLES, "v": AXLES, "F": AXLES}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.mass, self.stiffness, self.damping, self.wheel_mass, self.wheelbase, self.g = (
            20.0e3, 2.5e6, 4.5e4, 1.3e3, 9.0, 9.81)
        self.x0, self.speed, self.dt, self.t = 0.0, 27.0, 0.005, 0.0
        self.rail = {name: [0.0] * AXLES for name in self.RAIL_INPUTS}
        self.z, self.zd = self.rail["z"], self.rail["zd"]
        self.u, self.ud, self.udd = [0.0] * AXLES, [0.0] * AXLES, [0.0] * AXLES
        self.F = [self.static()] * AXLES
        par, out, inp = Fmi2Causality.parameter, Fmi2Causality.output, Fmi2Causality.input
        fixed, cont = Fmi2Variability.fixed, Fmi2Variability.continuous
        if self.VERSION is not None:
            self.register_variable(Integer("interface_version", causality=par, variability=fixed,
                                           getter=lambda: self.VERSION, setter=lambda value: None))
        for name in ("x0", "speed", "dt", "mass", "stiffness", "damping", "wheel_mass", "wheelbase", "g"):
            self.register_variable(Real(name, causality=par, variability=fixed))
        getters = {"x": self.position, "v": self.axle_speed, "F": lambda k: self.F[k]}
        for base, count in self.OUTPUTS.items():
            for i in range(count):
                self.register_variable(Real(f"{base}[{i + 1}]", causality=out, variability=cont,
                                            initial=Fmi2Initial.exact, getter=lambda k=i, g=getters[base]: g(k)))
        for name, values in self.rail.items():
            for i in range(AXLES):
                self.register_variable(Real(f"{name}[{i + 1}]", causality=inp, variability=cont,
                                            getter=lambda k=i, a=values: a[k],
                                            setter=lambda value, k=i, a=values: a.__setitem__(k, float(value))))

    def position(self, k):
        """Axle ``k`` (0-based), m: the leading one at x0, each next ``wheelbase`` behind."""
        return self.x0 - k * self.wheelbase + self.speed * self.t

    def axle_speed(self, k):
        return self.speed

    def static(self):
        return (self.mass + self.wheel_mass) * self.g

    def initial_forces(self):
        return [self.static()] * AXLES

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.t = float(start_time)

    def exit_initialization_mode(self):
        self.F = self.initial_forces()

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
        return True

    def _get_fmu_state(self):
        return {"t": self.t, "u": list(self.u), "ud": list(self.ud), "udd": list(self.udd), "F": list(self.F),
                **{name: list(values) for name, values in self.rail.items()}}

    def _set_fmu_state(self, state):
        self.t = state["t"]
        for name in ("u", "ud", "udd", "F"):
            getattr(self, name)[:] = state[name]
        for name, values in self.rail.items():
            values[:] = state[name]
