"""Trains: ordered sequences of vehicles, their axle layout and their assembled matrices.

Convention (DESIGN.md section 3): the train moves in +x; at t = 0 its **leading axle** is at
``x_front0`` (0 by default, the bridge entrance; see :mod:`~trainbridge.models.solvers.kinematics`).
Axle positions are therefore expressed by
:attr:`Train.axle_offsets`, the distance of every axle behind the leading axle
(``axle_offsets[0] == 0``). The distance of the leading axle behind the train's front end is
:attr:`Train.front_axle_offset`.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .external import refuse_external
from .registry import Vehicle

__all__ = [
    "Train",
    "TrainMatrices",
    "train_from_vehicles",
    "train_matrices",
    "PAPER_N_CARRIAGES",
]

logger = logging.getLogger(__name__)

#: The paper's train: one locomotive followed by seven carriages.
PAPER_N_CARRIAGES = 7


@dataclass(frozen=True, eq=False)
class Train:
    """An ordered train of vehicles, front to back.

    Parameters
    ----------
    vehicles : tuple of Vehicle
        The vehicles, front to back.
    vehicle_offsets : ndarray, shape (n_vehicles,)
        Distance of each vehicle's front end behind the train's front end, m (cumulative
        lengths ``l3`` for coupled vehicles; non-decreasing, first entry 0).

    Notes
    -----
    Global axle order is vehicle order, then each vehicle's axle order; the axles must come out
    front to back (non-decreasing distance behind the front). Global upper-DOF order is likewise
    vehicle by vehicle.
    """

    vehicles: tuple[Vehicle, ...]
    vehicle_offsets: np.ndarray

    def __post_init__(self) -> None:
        vehicles = tuple(self.vehicles)
        if not vehicles:
            raise ValueError("vehicles = (): expected at least one vehicle")
        for i, v in enumerate(vehicles):
            if not isinstance(v, Vehicle):
                raise ValueError(f"vehicles[{i}] = {v!r}: expected a Vehicle")
        object.__setattr__(self, "vehicles", vehicles)
        try:
            offsets = np.array(self.vehicle_offsets, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"vehicle_offsets = {self.vehicle_offsets!r}: expected real numbers") from None
        if offsets.shape != (len(vehicles),):
            raise ValueError(
                f"vehicle_offsets: expected {len(vehicles)} entries (one per vehicle), got {offsets.size}"
            )
        if not np.all(np.isfinite(offsets)) or offsets[0] != 0.0 or np.any(np.diff(offsets) < 0.0):
            raise ValueError(
                f"vehicle_offsets = {offsets!r}: expected finite, non-decreasing offsets starting at 0 m"
            )
        offsets.setflags(write=False)
        object.__setattr__(self, "vehicle_offsets", offsets)
        behind_front = np.concatenate([o + v.axle_offsets for o, v in zip(offsets, vehicles)])
        if np.any(np.diff(behind_front) < -1e-12):
            raise ValueError(
                f"axles are not ordered front to back (distances behind the front {behind_front!r} m); "
                "order the vehicles and their axles from the front"
            )
        behind_front.setflags(write=False)
        object.__setattr__(self, "_behind_front", behind_front)

    # -- sizes and layout ------------------------------------------------------------------
    @property
    def n_vehicles(self) -> int:
        """Number of vehicles."""
        return len(self.vehicles)

    @property
    def n_axles(self) -> int:
        """Total number of axles."""
        return int(sum(v.n_axles for v in self.vehicles))

    @property
    def n_upper(self) -> int:
        """Total number of upper DOFs."""
        return int(sum(v.n_upper for v in self.vehicles))

    @property
    def front_axle_offset(self) -> float:
        """Distance of the leading axle behind the train's front end, m."""
        return float(self._behind_front[0])  # type: ignore[attr-defined]

    @property
    def axle_offsets(self) -> np.ndarray:
        """Distance of every axle behind the **leading axle**, m (``axle_offsets[0] == 0``)."""
        return self._behind_front - self._behind_front[0]  # type: ignore[attr-defined]

    @property
    def wheelbase(self) -> float:
        """Distance from the leading to the trailing axle, m."""
        return float(self.axle_offsets[-1])

    @property
    def static_loads(self) -> np.ndarray:
        """Static contact force of every axle, N, compression positive."""
        return np.concatenate([v.static_loads for v in self.vehicles])

    @property
    def m_w(self) -> np.ndarray:
        """Wheel mass of every axle, kg."""
        return np.concatenate([v.m_w for v in self.vehicles])

    @property
    def total_weight(self) -> float:
        """Sum of all static axle loads, N."""
        return float(np.sum(self.static_loads))

    @property
    def length(self) -> float:
        """Overall train length (front end of the first to rear end of the last vehicle), m."""
        return float(self.vehicle_offsets[-1] + self.vehicles[-1].length)

    @property
    def axle_vehicle(self) -> np.ndarray:
        """Index of the vehicle carrying each axle, shape (n_axles,)."""
        return np.repeat(np.arange(self.n_vehicles), [v.n_axles for v in self.vehicles])

    @property
    def axle_slices(self) -> tuple[slice, ...]:
        """Slice of each vehicle's axles in the global axle order."""
        return _slices([v.n_axles for v in self.vehicles])

    @property
    def upper_slices(self) -> tuple[slice, ...]:
        """Slice of each vehicle's upper DOFs in the global upper-DOF order."""
        return _slices([v.n_upper for v in self.vehicles])


def _slices(sizes: Sequence[int]) -> tuple[slice, ...]:
    ends = np.cumsum(sizes)
    return tuple(slice(int(e - s), int(e)) for s, e in zip(sizes, ends))


def train_from_vehicles(vehicles: Sequence[Vehicle]) -> Train:
    """Couple vehicles front to back, each one's front end at the previous one's rear end.

    Parameters
    ----------
    vehicles : sequence of Vehicle
        Front to back.
    """
    vehicles = tuple(vehicles)
    if not vehicles:
        raise ValueError("vehicles = (): expected at least one vehicle")
    lengths = np.array([getattr(v, "length", np.nan) for v in vehicles], dtype=float)
    offsets = np.concatenate([[0.0], np.cumsum(lengths[:-1])])
    return Train(vehicles=vehicles, vehicle_offsets=offsets)


@dataclass(frozen=True, eq=False)
class TrainMatrices:
    """Block-diagonal assembly of all vehicles' matrices (global upper and axle order).

    Attributes are the blocks of eq. (8) for the whole train: ``M_uu (nu, nu)``,
    ``m_w (na,)``, ``C_uu, K_uu (nu, nu)``, ``C_ul, K_ul (nu, na)``, ``C_lu, K_lu (na, nu)``,
    ``C_ll, K_ll (na, na)``, ``static_loads (na,)``; SI units as in :class:`Vehicle`.
    """

    M_uu: np.ndarray
    m_w: np.ndarray
    C_uu: np.ndarray
    C_ul: np.ndarray
    C_lu: np.ndarray
    C_ll: np.ndarray
    K_uu: np.ndarray
    K_ul: np.ndarray
    K_lu: np.ndarray
    K_ll: np.ndarray
    static_loads: np.ndarray

    @classmethod
    def of(cls, obj) -> "TrainMatrices":
        """The blocks of one :class:`Vehicle` (or a copy of another ``TrainMatrices``)."""
        names = ("M_uu", "m_w", "C_uu", "C_ul", "C_lu", "C_ll", "K_uu", "K_ul", "K_lu", "K_ll", "static_loads")
        return cls(**{n: np.array(getattr(obj, n), dtype=float) for n in names})


def _block_diag(blocks: Sequence[np.ndarray]) -> np.ndarray:
    rows = sum(b.shape[0] for b in blocks)
    cols = sum(b.shape[1] for b in blocks)
    out = np.zeros((rows, cols))
    r = c = 0
    for b in blocks:  # scipy's block_diag mishandles (0, n) blocks, so place them by hand
        out[r : r + b.shape[0], c : c + b.shape[1]] = b
        r += b.shape[0]
        c += b.shape[1]
    return out


def train_matrices(train: Train) -> TrainMatrices:
    """Assemble the train's block-diagonal matrices (vehicles are not coupled to each other).

    Raises
    ------
    ModelInputError
        A vehicle is known by its axles alone (:mod:`.external`): its matrices are in its FMU.
    """
    vs = train.vehicles
    refuse_external(vs, "coupled solver")
    return TrainMatrices(
        M_uu=_block_diag([v.M_uu for v in vs]),
        m_w=train.m_w,
        C_uu=_block_diag([v.C_uu for v in vs]),
        C_ul=_block_diag([v.C_ul for v in vs]),
        C_lu=_block_diag([v.C_lu for v in vs]),
        C_ll=_block_diag([v.C_ll for v in vs]),
        K_uu=_block_diag([v.K_uu for v in vs]),
        K_ul=_block_diag([v.K_ul for v in vs]),
        K_lu=_block_diag([v.K_lu for v in vs]),
        K_ll=_block_diag([v.K_ll for v in vs]),
        static_loads=train.static_loads,
    )
