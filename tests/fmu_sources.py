"""FMU sources shared by the tests, and the build of a PythonFMU script into a test's folder.

:func:`third_party_sprung_mass` is a vehicle written against the documented trainbridge FMU
interface (version 2) only, as a user would write one: no trainbridge code inside.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

THIRD_PARTY_SPRUNG_MASS = '''
"""A sprung-mass vehicle written against the documented trainbridge FMU interface (version 2) only."""
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real


class ThirdPartySprungMass(Fmi2Slave):
    """Mass m on a spring k and dashpot c over a wheelset of mass m_w; Newmark average acceleration.

    The wheelset follows the rail (z, zd at the end of the step); its mass rides with the bridge,
    so F is what the car puts on it: its weight, the sprung mass's and the suspension force.
    """

    description = "third-party sprung mass"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.m, self.m_w, self.k, self.c, self.g, self.x0, self.speed = 5750.0, 0.0, 1.595e6, 0.0, 9.81, 0.0, 27.0
        self.z = self.zd = 0.0
        self.t = self.y = self.yd = self.ydd = 0.0
        self.F = (self.m + self.m_w) * self.g
        out, inp, par = Fmi2Causality.output, Fmi2Causality.input, Fmi2Causality.parameter

        def reg(name, attr, causality, writable):
            setter = (lambda value: setattr(self, attr, value)) if writable else None
            initial = None if causality == inp else Fmi2Initial.exact
            variability = Fmi2Variability.fixed if causality == par else Fmi2Variability.continuous
            self.register_variable(Real(name, causality=causality, initial=initial, variability=variability,
                                        getter=lambda: getattr(self, attr), setter=setter))

        reg("x[1]", "x_out", out, False)
        reg("v[1]", "speed", out, False)
        reg("F[1]", "F", out, False)
        for name in ("z", "zd"):
            reg(f"{name}[1]", name, inp, True)
        for name, attr in (("mass", "m"), ("wheel_mass", "m_w"), ("stiffness", "k"), ("damping", "c"), ("g", "g"),
                           ("x0", "x0"), ("speed", "speed")):
            reg(name, attr, par, True)
        # the interface version this FMU implements: read by the master, never set
        self.interface_version = 2
        self.register_variable(Integer("interface_version", causality=par, variability=Fmi2Variability.fixed,
                                       getter=lambda: self.interface_version))

    @property
    def x_out(self):
        return self.x0 + self.speed * self.t

    def exit_initialization_mode(self):
        self.F = (self.m + self.m_w) * self.g

    def do_step(self, current_time, step_size):
        h, m, k, c = step_size, self.m, self.k, self.c
        A, Bv = 4.0 / (h * h), 2.0 / h               # a1 = A y1 + ah,  v1 = Bv y1 + vh
        ah = -A * (self.y + h * self.yd) - self.ydd
        vh = self.yd + 0.5 * h * self.ydd + 0.5 * h * ah
        y = (k * self.z + c * self.zd - m * ah - c * vh) / (m * A + c * Bv + k)
        self.y, self.yd, self.ydd = y, Bv * y + vh, A * y + ah
        # weights plus the suspension's compression force on the wheelset (its inertia is the bridge's)
        self.F = (m + self.m_w) * self.g + k * (self.z - y) + c * (self.zd - self.yd)
        self.t = current_time + step_size
        return True

    def _get_fmu_state(self):
        return {key: getattr(self, key) for key in ("t", "y", "yd", "ydd", "F", "z", "zd")}

    def _set_fmu_state(self, state):
        for key, value in state.items():
            setattr(self, key, value)
'''


def third_party_sprung_mass(class_name: str = "ThirdPartySprungMass", step_parameter: bool = False) -> str:
    """The source of the third-party sprung mass; ``class_name`` is its model identifier.

    ``step_parameter`` adds the parameter ``dt`` (s) of the shipped vehicle FMUs' interface,
    which the FMI master binds like every other parameter of an instance.
    """
    src = THIRD_PARTY_SPRUNG_MASS.replace("class ThirdPartySprungMass", f"class {class_name}")
    if step_parameter:
        src = (src.replace('("speed", "speed")):', '("speed", "speed"), ("dt", "dt")):')
               .replace("self.z = self.zd = 0.0", "self.z = self.zd = 0.0\n        self.dt = 0.005"))
    return src


def build_script_fmu(source: str, script: Path, dest: Path, **options) -> Path:
    """Write ``source`` to ``script`` and build it with PythonFMU's command into ``dest``.

    ``options`` are PythonFMU's model options (default: state saving and serialisation, which an
    iterating master needs). The build runs in its own process: in a process that has run FMUs,
    ``import pythonfmu`` may find an FMU's embedded copy, which has no binaries, and would build
    FMUs without their library.
    """
    script, dest = Path(script), Path(dest)
    script.write_text(source)
    options = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True, **options}
    flags = {"canGetAndSetFMUstate": "--handle-state", "canSerializeFMUstate": "--serialize-state"}
    unknown = sorted(set(options) - set(flags))
    if unknown:
        raise ValueError(f"PythonFMU options {unknown}: expected some of {sorted(flags)}")
    exe = Path(sys.executable).parent / "pythonfmu"
    command = [str(exe) if exe.exists() else "pythonfmu", "build", "-f", str(script), "-d", str(dest)]
    command += [flags[k] for k, on in options.items() if on]
    dest.mkdir(parents=True, exist_ok=True)
    before = set(dest.glob("*.fmu"))
    run = subprocess.run(command, capture_output=True, text=True, timeout=300)
    if run.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed: {run.stdout}{run.stderr}")
    (fmu,) = set(dest.glob("*.fmu")) - before or dest.glob("*.fmu")
    return fmu
