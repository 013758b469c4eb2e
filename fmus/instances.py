"""The vehicles of a train as vehicle FMU instances: parameters, contact slots, consists.

A train's consecutive identical cars share one vehicle FMU instance, a consist
(``TrainbridgeCar10dof_x7.fmu``): per-instance overhead dominates the iterative master's cost, and
the consist steps all its cars in one vectorised product (``consist=False`` gives one instance per
vehicle, with the single-car FMUs).
"""
from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from trainbridge.models.presets.vehicle_specs import VehicleSpec
from trainbridge.models.vehicles.trains import Train, train_from_vehicles

from . import interface as I


@dataclass(frozen=True)
class VehicleInstance:
    """One vehicle of a train (or a consist of identical cars) as an FMU instance.

    Attributes
    ----------
    name : str
        Instance (component) name.
    model : str
        Vehicle model type (selects the FMU).
    parameters : dict
        FMU parameter values by name (``x0`` in m, ``speed`` in m/s, ``dt`` in s, ...).
    slots : tuple of int
        Bridge slot (1-based) of each of its axles, axle 1 first.
    n_cars : int
        Number of identical cars of the instance (1, or the size of a consist).
    """

    name: str
    model: str
    parameters: dict[str, Any]
    slots: tuple[int, ...]
    n_cars: int = 1
    fmu: str | None = None  # a user's FMU file (model "fmu"): nothing is built for it

    @property
    def fmu_key(self) -> str:
        """Its vehicle FMU type: the model, plus ``_x<n>`` for a consist of n cars.

        The FMU file itself is built for the instance's role (its parameter values,
        ``build.build_fmus``); ``SystemFMUs.fmu`` gives it.
        """
        return self.model if self.n_cars == 1 else f"{self.model}_x{self.n_cars}"


#: The ``model`` of an instance served by a user's vehicle FMU (``models.vehicles.external``).
USER_MODEL = "fmu"


@dataclass(frozen=True)
class UserVehicleFMU:
    """A user's vehicle FMU in a train: its file and the model parameter values a scenario binds.

    Attributes
    ----------
    fmu : str
        The FMU file.
    parameters : dict
        Parameter values by FMU variable name (the master adds ``x0``, ``speed`` and ``dt``).
    """

    fmu: str
    parameters: dict[str, Any]
    model: str = USER_MODEL


def instance_name(j: int, n_vehicles: int) -> str:
    """The instance name of vehicle ``j`` (0-based) of a train of ``n_vehicles``: ``vehicle01``, ..."""
    return f"vehicle{j + 1:0{max(2, len(str(n_vehicles)))}d}"


def vehicle_parameters(spec: VehicleSpec) -> dict[str, Any]:
    """The model parameter values of the vehicle FMU of ``spec`` (kinematics apart).

    The slave maps them back to a spec with :func:`interface.spec_fields` and builds the vehicle
    from it: both directions are defined in the interface module.
    """
    return I.fmu_parameters(spec.model, spec.preset, spec.damping_case, dict(spec.params), spec.g)


def _consist_of(train: Train, j0: int, m: int) -> bool:
    """True if vehicles ``j0 .. j0 + m - 1`` of ``train`` sit as a consist FMU would place them."""
    first, last = train.axle_slices[j0].start, train.axle_slices[j0 + m - 1].stop
    expected = train_from_vehicles([train.vehicles[j0]] * m).axle_offsets
    actual = train.axle_offsets[first:last] - train.axle_offsets[first]
    return expected.shape == actual.shape and bool(np.allclose(actual, expected, rtol=0.0, atol=1e-9))


def _param_names(model: str) -> set[str]:
    return {v.name for v in I.VEHICLE_KINDS[model].parameters}


def _groups(specs: Sequence[VehicleSpec], params: list[dict[str, Any]], train: Train, consist: bool,
            external: Collection[str], pinned: Collection[str], single) -> list[list[int]]:
    """Runs of vehicle indices sharing one instance (see :func:`vehicle_instances`)."""
    groups: list[list[int]] = []
    for j, spec in enumerate(specs):
        model = spec.model
        if (consist and groups and model not in external and model != USER_MODEL and "l_3" in _param_names(model)
                and single(j) not in pinned and single(groups[-1][0]) not in pinned
                and specs[groups[-1][0]].model == model and params[groups[-1][0]] == params[j]
                and _consist_of(train, groups[-1][0], len(groups[-1]) + 1)):
            groups[-1].append(j)
        else:
            groups.append([j])
    return groups


def vehicle_instances(specs: Sequence[VehicleSpec], train: Train, *, speed: float, start_x: float, dt: float,
                      external_models: Collection[str] = (), pinned_names: Collection[str] = (),
                      consist: bool = True) -> list[VehicleInstance]:
    """The vehicles of a train as FMU instances, front to back.

    Parameters
    ----------
    specs : sequence of VehicleSpec
        The train's vehicles, front to back (``train`` was built from them).
    train : Train
        Its layout: slot k carries the train's axle k, and ``x0`` of each instance is its leading
        axle at t = 0.
    speed : float
        Train speed, m/s.
    start_x : float
        Position of the train's leading axle at t = 0, m.
    dt : float
        Communication step, s.
    external_models : collection of str
        Models served by user-supplied FMUs: one vehicle per instance.
    pinned_names : collection of str
        Instance names that user parameters address: those vehicles get one instance each.
    consist : bool, default True
        Consecutive identical car-type vehicles (same model, same parameters apart from the
        position, coupled at their length ``l_3``) form one instance with ``n_cars > 1``, named
        after its first and last vehicle (``vehicle02_08``); single vehicles are named
        ``vehicle01``, ... Point vehicles (``sprung_mass``, ``moving_mass``, ``moving_force``)
        always get one instance each (their FMUs do not know the vehicle length).
    """
    specs = list(specs)
    if len(specs) != train.n_vehicles:
        raise RuntimeError(f"{len(specs)} vehicle specs for a train of {train.n_vehicles} vehicles")
    width = max(2, len(str(len(specs))))
    params = []
    for j, (spec, sl) in enumerate(zip(specs, train.axle_slices)):
        if isinstance(spec, UserVehicleFMU):  # its axles are what it reported (the train was built from them)
            p = dict(spec.parameters)
        else:
            kind = I.VEHICLE_KINDS[spec.model]
            if sl.stop - sl.start != kind.n_axles:
                raise RuntimeError(f"vehicle {j + 1}: {sl.stop - sl.start} axles in the train, {kind.n_axles} in the FMU")
            p = vehicle_parameters(spec)
        p.update(speed=speed, dt=float(dt))
        params.append(p)
    single = lambda j: instance_name(j, len(specs))  # noqa: E731
    out = []
    for g in _groups(specs, params, train, consist, set(external_models), set(pinned_names), single):
        j0, j1 = g[0], g[-1]
        first, last = train.axle_slices[j0].start, train.axle_slices[j1].stop
        p = dict(params[j0], x0=float(start_x - train.axle_offsets[first]))
        name = single(j0) + (f"_{j1 + 1:0{width}d}" if len(g) > 1 else "")
        user = specs[j0].fmu if isinstance(specs[j0], UserVehicleFMU) else None
        out.append(VehicleInstance(name, specs[j0].model, p, tuple(range(first + 1, last + 1)), len(g), user))
    return out
