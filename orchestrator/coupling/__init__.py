"""Implicit partitioned coupling of two subsystems within one communication step.

The engine in this package knows nothing about FMUs, bridges or vehicles. Per
communication step it receives two callables that each restore their own
subsystems to the start-of-step checkpoint, set the given end-of-step inputs,
step, and return their end-of-step outputs:

* ``first(x) -> y``  (for example the bridge: contact forces in, rail kinematics out),
* ``second(y) -> x`` (for example the vehicles: rail kinematics in, contact forces out).

It iterates until the two agree, i.e. until ``x = second(first(x))``. Three
independent, swappable parts define the iteration (the split used by preCICE):

* a coupling scheme (:data:`SCHEMES`): which values feed which subsystem;
* an acceleration (:data:`ACCELERATIONS`): how the next iterate is formed from
  the current one and the subsystems' answer;
* a convergence measure (:class:`ConvergenceMeasure` and its combinations).

Notation used throughout: ``v_k`` is the interface vector handed to the
subsystems in iteration ``k`` (``x_k`` for Gauss-Seidel, ``[x_k; y_k]`` for
Jacobi), ``v~_k`` what they return, and ``r_k = v~_k - v_k`` the residual.

Modules: :mod:`.schemes`, :mod:`.accelerations`, :mod:`.convergence`, :mod:`.config`
(:class:`CouplingConfig`), :mod:`.engine` (:class:`CouplingEngine`), :mod:`.predictor`
(:func:`extrapolate`) and :mod:`.errors`; :mod:`.lean` (:class:`~.lean.LeanCoupling`) runs the
commonest configurations (Gauss-Seidel with Newton's acceleration or none, the explicit pass) as
one compiled call per iteration (:mod:`.lean_kernels`), the engine being their reference.
"""

from __future__ import annotations

from .accelerations import (
    ACCELERATIONS,
    IQNILS,
    IQNIMVJ,
    Acceleration,
    AitkenRelaxation,
    ConstantRelaxation,
    NoAcceleration,
)
from .config import CouplingConfig
from .convergence import (
    NORMS,
    AbsoluteConvergence,
    AllOf,
    ConvergenceMeasure,
    IterationData,
    MinIterations,
    RelativeConvergence,
)
from .engine import CouplingEngine, StepResult
from .errors import CouplingDivergedError, CouplingError
from .predictor import extrapolate
from .schemes import SCHEMES, CouplingScheme, ExplicitScheme, GaussSeidelScheme, JacobiScheme, Subsystem

__all__ = [
    "ACCELERATIONS",
    "SCHEMES",
    "AbsoluteConvergence",
    "Acceleration",
    "AitkenRelaxation",
    "AllOf",
    "ConstantRelaxation",
    "ConvergenceMeasure",
    "CouplingConfig",
    "CouplingDivergedError",
    "CouplingEngine",
    "CouplingError",
    "CouplingScheme",
    "ExplicitScheme",
    "GaussSeidelScheme",
    "IQNILS",
    "IQNIMVJ",
    "IterationData",
    "JacobiScheme",
    "MinIterations",
    "NoAcceleration",
    "RelativeConvergence",
    "StepResult",
    "extrapolate",
]
