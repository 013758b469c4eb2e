"""Record the bilateral coupled runs that tests/test_unilateral.py holds the solver to, bit for bit.

``python tests/data/bilateral_reference.py OUT.npz`` runs a mixed train over a rough beam (both
steps: compiled and numpy) and the paper bridge (compiled, every 10th step kept) with bilateral
contact and saves contact forces and responses, with the numba target CPU they were computed on
(the compiled loops may round differently on another CPU).
"""
from __future__ import annotations

import sys

import numpy as np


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


if __name__ == "__main__":
    np.savez_compressed(sys.argv[1], cpu=np.array(target_cpu()), **cases())
