"""A two-axle wagon as a vehicle FMU of the trainbridge interface, version 2 (PythonFMU source).

Copy this file to write your own vehicle: it uses PythonFMU only, no trainbridge code. Build it
with (see README.md next to it)::

    pythonfmu build -f wagon.py -d build --handle-state --serialize-state

The model
---------
A rigid body of mass ``body_mass`` (kg) and pitch inertia ``body_inertia`` (kg.m2) about its
centre rests on two identical suspensions (stiffness ``stiffness`` in N/m and viscous damping
``damping`` in N.s/m, one per axle) placed ``wheelbase`` (m) apart, symmetric about the centre.
Each suspension stands on a wheelset of mass ``wheel_mass`` (kg). The wheelsets follow the rail:
the inputs ``z[i]``, ``zd[i]`` are their elevation (m) and velocity (m/s), upward positive, and
their mass rides with the bridge (interface version 2), so this FMU integrates the body only.

Degrees of freedom, measured from the static equilibrium on a straight rail: the bounce ``y``
(m, upward positive) of the centre and the pitch ``theta`` (rad, positive when the leading end
rises). With ``a = wheelbase / 2``, the body elevation above axle 1 (leading) is
``y_1 = y + a theta`` and above axle 2 ``y_2 = y - a theta``. The suspension force on the body
at axle ``i`` (N, upward on the body) is ``f_i = k (z_i - y_i) + c (zd_i - yd_i)``; the body
obeys ``body_mass ydd = f_1 + f_2`` and ``body_inertia thetadd = a (f_1 - f_2)`` (gravity is
balanced by the static preload of the springs, which is why it does not appear). The force on
wheelset ``i`` (N, compression positive) is the output

    F[i] = (body_mass / 2 + wheel_mass) g + f_i,

the wheelset's weight plus its half of the body's weight plus the dynamic suspension force; it
does not contain the wheelset's inertia ``wheel_mass zdd`` (the bridge carries that).

Because the suspensions are symmetric the bounce and the pitch equations are uncoupled (both
the stiffness and the damping matrices are diagonal), and each is integrated by Newmark's
average-acceleration rule (gamma = 1/2, beta = 1/4), the rule the trainbridge master uses.

Decoupled ends: with ``body_inertia = body_mass (wheelbase / 2)**2`` the equations of
``y_1`` and ``y_2`` separate into ``(body_mass / 2) y_idd = f_i``: the wagon is then exactly
two independent sprung masses of ``body_mass / 2`` each on ``k``, ``c`` over a wheelset of
``wheel_mass``. Newmark's rule is linear, so the discrete steps separate the same way: the
outputs equal those of two single sprung masses up to floating-point rounding.

Default values: an illustrative loaded two-axle freight wagon (not one type's data sheet):
40 t body, 9 m wheelbase, 1.3 t wheelsets, i.e. about 209 kN per axle; suspension 2.5 MN/m
per axle (bounce about 1.8 Hz) with 45 kN.s/m of equivalent viscous damping (about 10 % of
critical for each end).
"""
import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

N_AXLES = 2
#: Version of the trainbridge vehicle FMU interface this source implements.
INTERFACE_VERSION = 2


class TwoAxleWagon(Fmi2Slave):
    """Rigid wagon body (bounce and pitch) on two suspensions over two wheelsets.

    Parameters (FMI parameters, fixed): ``body_mass`` kg, ``body_inertia`` kg.m2 (pitch, about
    the centre), ``wheelbase`` m, ``stiffness`` N/m and ``damping`` N.s/m (each suspension),
    ``wheel_mass`` kg (each wheelset), ``g`` m/s2; and the interface's ``x0`` m (leading axle
    at t = 0), ``speed`` m/s (+x) and ``dt`` s (expected step; any step size is accepted).
    """

    description = "Two-axle wagon (body bounce and pitch) for the trainbridge vehicle FMU interface v2"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # model parameters: the defaults described in the module docstring
        self.body_mass = 40.0e3
        self.body_inertia = 6.5e5
        self.wheelbase = 9.0
        self.stiffness = 2.5e6
        self.damping = 4.5e4
        self.wheel_mass = 1.3e3
        self.g = 9.81
        # interface parameters
        self.x0 = 0.0
        self.speed = 100.0 / 3.6
        self.dt = 0.005
        # inputs: rail elevation and its rate under each wheel, at the end of the coming step
        self.z = [0.0] * N_AXLES
        self.zd = [0.0] * N_AXLES
        self.t = 0.0
        # body state (bounce y in m, pitch th in rad) with rates and accelerations
        self.y = self.yd = self.ydd = 0.0
        self.th = self.thd = self.thdd = 0.0
        self.F = [self._static_load()] * N_AXLES

        self.register_variable(Integer(
            "interface_version", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
            description="trainbridge vehicle FMU interface version (always 2)",
            getter=lambda: INTERFACE_VERSION, setter=self._check_version))
        for name, text in (("x0", "position of the leading axle at t = 0 [m]"),
                           ("speed", "constant speed along +x [m/s]"),
                           ("dt", "expected communication step [s]"),
                           ("body_mass", "body mass [kg]"),
                           ("body_inertia", "pitch inertia of the body about its centre [kg.m2]"),
                           ("wheelbase", "distance between the two axles [m]"),
                           ("stiffness", "vertical stiffness of each suspension [N/m]"),
                           ("damping", "viscous damping of each suspension [N.s/m]"),
                           ("wheel_mass", "mass of each wheelset [kg]"),
                           ("g", "gravitational acceleration [m/s2]")):
            self._parameter(name, text)
        # Outputs are declared initial="exact": PythonFMU writes no ModelStructure/InitialUnknowns,
        # and FMI 2.0 requires one entry there for every output left "calculated" (the default),
        # so "exact" (with the start value PythonFMU reads from the getter) is what validates.
        for i in range(1, N_AXLES + 1):
            self._output(f"x[{i}]", f"position of axle {i} [m]", lambda k=i - 1: self._position(k))
        for i in range(1, N_AXLES + 1):
            self._output(f"v[{i}]", f"horizontal speed of axle {i} [m/s]", lambda: self.speed)
        for i in range(1, N_AXLES + 1):
            self._output(f"F[{i}]", f"force of the wagon on wheelset {i}, weight included, compression "
                         f"positive [N]", lambda k=i - 1: self.F[k])
        for name, text in (("z", "rail elevation under wheel {i}, upward positive [m]"),
                           ("zd", "time derivative of z[{i}] [m/s]")):
            for i in range(1, N_AXLES + 1):
                self._input(name, i, text.format(i=i))
        # The wheelset masses for the master. A calculatedParameter would also need an
        # InitialUnknowns entry, which PythonFMU does not write: a fixed parameter mirroring
        # wheel_mass validates, and its setter refuses a change (set wheel_mass instead).
        for i in range(1, N_AXLES + 1):
            self.register_variable(Real(
                f"m_w[{i}]", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=f"mass of wheelset {i}: reports wheel_mass (read only) [kg]",
                getter=lambda: self.wheel_mass, setter=lambda value, i=i: self._check_mirror(i, value)))

    # -------------------------------------------------------------- registration helpers
    def _parameter(self, name, text):
        self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                                    description=text))

    def _output(self, name, text, getter):
        self.register_variable(Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                    initial=Fmi2Initial.exact, description=text, getter=getter))

    def _input(self, name, i, text):
        values = getattr(self, name)

        def setter(value, k=i - 1):
            values[k] = float(value)

        self.register_variable(Real(f"{name}[{i}]", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous, description=text,
                                    getter=lambda k=i - 1: values[k], setter=setter))

    @staticmethod
    def _check_version(value):
        if int(value) != INTERFACE_VERSION:
            raise ValueError(f"interface_version = {value}: this FMU implements version {INTERFACE_VERSION} only")

    def _check_mirror(self, i, value):
        # setting the value it already has is harmless (some masters set every parameter)
        if float(value) != self.wheel_mass:
            raise ValueError(f"m_w[{i}] = {value}: it reports wheel_mass ({self.wheel_mass} kg); set wheel_mass")

    # -------------------------------------------------------------- model
    def _static_load(self):
        """Static force on each wheelset (N): half the body's weight plus the wheelset's own."""
        return (0.5 * self.body_mass + self.wheel_mass) * self.g

    def _position(self, k):
        """Position of axle k + 1 (m): the leading axle at x0, the trailing one a wheelbase behind."""
        return self.x0 - k * self.wheelbase + self.speed * self.t

    def _forces(self):
        """Suspension forces f_i on the body at each axle (N, upward on the body), from the inputs."""
        a = 0.5 * self.wheelbase
        above = (self.y + a * self.th, self.y - a * self.th)
        rates = (self.yd + a * self.thd, self.yd - a * self.thd)
        return [self.stiffness * (self.z[k] - above[k]) + self.damping * (self.zd[k] - rates[k])
                for k in range(N_AXLES)]

    def _check_parameters(self):
        for name in ("body_mass", "body_inertia", "wheelbase", "stiffness"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} = {value}: expected a finite value > 0")
        for name in ("damping", "wheel_mass", "g", "dt"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} = {value}: expected a finite value >= 0")

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.t = float(start_time)

    def exit_initialization_mode(self):
        self._check_parameters()
        # At rest in the static equilibrium; the accelerations follow from the inputs given at
        # initialisation (zero on a straight rail at rest), so the first step starts consistent.
        a = 0.5 * self.wheelbase
        f1, f2 = self._forces()
        self.ydd = (f1 + f2) / self.body_mass
        self.thdd = a * (f1 - f2) / self.body_inertia
        self.F = [self._static_load() + f for f in (f1, f2)]

    @staticmethod
    def _newmark(h, m, c, k, p, u, v, acc):
        """One step of Newmark's average-acceleration rule for ``m udd + c ud + k u = p``.

        ``p`` is the load at the end of the step, ``u, v, acc`` the state at its start; returns
        the state at its end.
        """
        u1 = (p + m * (4.0 / h ** 2 * u + 4.0 / h * v + acc) + c * (2.0 / h * u + v)) / (
            4.0 / h ** 2 * m + 2.0 / h * c + k)
        v1 = 2.0 / h * (u1 - u) - v
        return u1, v1, 4.0 / h ** 2 * (u1 - u) - 4.0 / h * v - acc

    def do_step(self, current_time, step_size):
        h, k, c = step_size, self.stiffness, self.damping
        if not h > 0.0:
            self.log(f"step size {h}: expected > 0", status=Fmi2Status.discard)
            return False  # the step fails, nothing changed
        a = 0.5 * self.wheelbase
        z1, z2 = self.z
        zd1, zd2 = self.zd
        # loads of the uncoupled bounce and pitch equations at the end of the step
        p_bounce = k * (z1 + z2) + c * (zd1 + zd2)
        p_pitch = a * (k * (z1 - z2) + c * (zd1 - zd2))
        self.y, self.yd, self.ydd = self._newmark(h, self.body_mass, 2.0 * c, 2.0 * k, p_bounce,
                                                  self.y, self.yd, self.ydd)
        self.th, self.thd, self.thdd = self._newmark(h, self.body_inertia, 2.0 * c * a * a, 2.0 * k * a * a,
                                                     p_pitch, self.th, self.thd, self.thdd)
        self.F = [self._static_load() + f for f in self._forces()]
        self.t = current_time + step_size
        return True

    # -------------------------------------------------------------- FMU state
    # PythonFMU's default state holds the registered variables only; the body's motion lives in
    # attributes of its own, so a master that saves and restores the state to iterate a step
    # would otherwise restart from a body that kept moving. The state is plain floats and lists
    # so that PythonFMU's JSON serialisation (canSerializeFMUstate) can write it.
    _STATE = ("t", "y", "yd", "ydd", "th", "thd", "thdd")

    def _get_fmu_state(self):
        state = {name: getattr(self, name) for name in self._STATE}
        state.update(z=list(self.z), zd=list(self.zd), F=list(self.F))
        return state

    def _set_fmu_state(self, state):
        for name in self._STATE:
            setattr(self, name, float(state[name]))
        # in place: the input setters hold these lists
        self.z[:] = state["z"]
        self.zd[:] = state["zd"]
        self.F = list(state["F"])
