"""Record the bilateral coupled runs that tests/test_unilateral.py holds the solver to, bit for bit.

``python tests/data/bilateral_reference.py OUT.npz`` runs a mixed train over a rough beam (both
steps: compiled and numpy) and the paper bridge (compiled, every 10th step kept) with bilateral
contact and saves contact forces and responses, with the fingerprint of the machine they were
computed on (:func:`fingerprint`): the bits depend on it. The compiled loops may round
differently on another CPU or compiler, and the numpy step on other OpenBLAS kernels (on an
AVX-512 machine, ``OPENBLAS_CORETYPE=SkylakeX`` changes 4 059 of the 6 090 numbers by 5e-11
relative), so the test compares bit for bit only where the fingerprint matches and to
:data:`RTOL` elsewhere.
"""
from __future__ import annotations

import ctypes
import glob
import json
import os
import platform
import sys

import numpy as np

#: Relative tolerance (of each array's largest magnitude) where the fingerprint differs.
RTOL = 1e-9


def cases():
    from trainbridge.models.bridge.linear import linearise
    from trainbridge.models.bridge.responses import section_responses
    from trainbridge.models.presets.beams import simple_beam
    from trainbridge.models.solvers.coupled import CoupledOptions, Passage, solve_coupled
    from trainbridge.models.track.registry import make_irregularity
    from trainbridge.models.vehicles.registry import (
        car_10dof,
        moving_force,
        moving_mass,
        sprung_mass,
    )
    from trainbridge.models.vehicles.trains import train_from_vehicles
    from trainbridge.orchestrator import factory, scenario

    s = simple_beam(25.0, 20, 2.87e9, 2.9, 1.0e3, 2303.0)
    loco = car_10dof(m_v=40e3, I_v=2e6, m_f=3e3, I_f=3e3, m_w=1.8e3, k_1=1.2e6, c_1=4e4, k_2=1.0e6, c_2=6e4,
                     l_1=6.0, l_2=1.25, l_3=8.0)
    train = train_from_vehicles([loco, sprung_mass(5750.0, 500.0, 1.595e6, 2e3, length=4.0),
                                 moving_mass(2e4, length=3.0), moving_force(1e5, length=3.0)])
    irr = make_irregularity({"kind": "sine", "amplitude": 0.002, "wavelength": 7.0}, 0, 25.0)
    args = (linearise(s, None), train, irr, Passage(30.0, start_x=-5.0, tail=0.2),
            section_responses(s.section("mid"), ("deflection", "moment", "shear")))
    out = {}
    for kernel in ("compiled", "numpy"):
        r = solve_coupled(*args, CoupledOptions(dt=2e-3, kernel=kernel))
        out[f"beam_{kernel}_contact"], out[f"beam_{kernel}_responses"] = r.contact, r.responses
    sc = scenario.load("paper")
    bridge, _ = factory.make_bridge(sc)
    r = solve_coupled(bridge, factory.make_train(sc), factory.make_track(sc, bridge), factory.make_passage(sc),
                      factory.monitored_responses(sc, bridge), CoupledOptions(dt=0.01))
    out["paper_contact"], out["paper_responses"] = r.contact[::10], r.responses[::10]
    return out


def target_cpu() -> str:
    import numba

    return f"{numba.config.CPU_NAME or ''}|{__import__('llvmlite.binding', fromlist=['x']).get_host_cpu_name()}"


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), platform.processor())
    except OSError:
        return platform.processor()


def openblas_core(module) -> str:
    """The OpenBLAS kernels (core type) that ``module`` (numpy or scipy) runs here, or '' if it
    bundles no OpenBLAS this can ask."""
    base = os.path.dirname(os.path.dirname(module.__file__))
    for lib in glob.glob(os.path.join(base, module.__name__ + ".libs", "*openblas*")):
        handle = ctypes.CDLL(lib)
        for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename", "openblas_get_corename"):
            fn = getattr(handle, name, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                return fn().decode()
    return ""


def fingerprint() -> dict[str, str]:
    """What the recorded bits depend on: the CPU (its model and numba's target), the OpenBLAS
    kernels of numpy and scipy, and the versions of numpy, scipy, numba and llvmlite."""
    import llvmlite
    import numba
    import scipy

    return {"cpu_model": _cpu_model(), "numba_cpu": target_cpu(), "openblas_numpy": openblas_core(np),
            "openblas_scipy": openblas_core(scipy), "numpy": np.__version__, "scipy": scipy.__version__,
            "numba": numba.__version__, "llvmlite": llvmlite.__version__}


def recorded_fingerprint(data) -> dict[str, str]:
    """The fingerprint saved with a reference (an older file has the numba target CPU only)."""
    if "fingerprint" in data:
        return json.loads(str(data["fingerprint"]))
    return {"numba_cpu": str(data["cpu"])}


if __name__ == "__main__":
    np.savez_compressed(sys.argv[1], cpu=np.array(target_cpu()), fingerprint=np.array(json.dumps(fingerprint())),
                        **cases())
