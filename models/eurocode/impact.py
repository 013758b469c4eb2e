"""Impact factors, eq. (31): ``I = (R_d - R_s) / R_s``.

* ``R_s``: the largest static response over all train positions, from the static influence
  lines of the linearised bridge and the static axle loads (the train stepped along the bridge
  every ``ds`` metres). Its sign ``s`` (the sense of the governing static effect) is kept.
* ``R_d``: the largest dynamic response in the same sense, ``max_t s * r(t)``, where ``r(t)`` is
  measured from the dead-load state.

So a hogging moment that governs statically is compared with the largest dynamic hogging moment;
deflections (downward) and cable tension increments likewise. ``R_s`` and ``R_d`` are reported
as positive magnitudes.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..bridge.linear import LinearBridge
from ..bridge.responses import Response, influence_lines
from ..vehicles.trains import Train


@dataclass(frozen=True)
class StaticEnvelope:
    """Governing static response of each monitored response to the train's static axle loads.

    Attributes
    ----------
    keys : list of str
    value : ndarray
        Signed governing static response (largest magnitude over positions), SI units.
    front_x : ndarray
        Leading-axle position where it occurs, m.
    """

    keys: list[str]
    value: np.ndarray
    front_x: np.ndarray

    @property
    def magnitude(self) -> np.ndarray:
        return np.abs(self.value)

    @property
    def sense(self) -> np.ndarray:
        return np.where(self.value >= 0, 1.0, -1.0)


def static_envelope(bridge: LinearBridge, train: Train, responses: list[Response], ds: float = 0.05) -> StaticEnvelope:
    """Static responses of the train at every position (leading axle every ``ds`` m) and their extremes."""
    x0, x1 = bridge.x_range
    grid = np.arange(x0, x1 + ds / 2, ds)
    il = influence_lines(bridge, responses, grid)  # (n_resp, n_grid), per N downward
    front = np.arange(x0, x1 + train.wheelbase + ds / 2, ds)
    xa = front[:, None] - train.axle_offsets[None, :]  # (n_pos, n_axles)
    P = train.static_loads
    value = np.empty(len(responses))
    where = np.empty(len(responses))
    for j in range(len(responses)):
        s = (np.interp(xa, grid, il[j], left=0.0, right=0.0) * P).sum(axis=1)
        k = int(np.argmax(np.abs(s)))
        value[j], where[j] = s[k], front[k]
    return StaticEnvelope([r.key for r in responses], value, where)


def impact_factors(envelope: StaticEnvelope, histories: np.ndarray, keys: list[str]) -> dict[str, dict[str, float]]:
    """``R_s``, ``R_d`` and ``I`` per response key.

    ``histories`` (n_rows, n_responses) holds every step, or any rows that hold each response's
    extremes (such as its minimum and maximum over the passage): only those decide ``R_d``.
    """
    order = {k: j for j, k in enumerate(keys)}
    out = {}
    for j, key in enumerate(envelope.keys):
        Rs = float(envelope.magnitude[j])
        Rd = float(np.max(envelope.sense[j] * histories[:, order[key]]))
        out[key] = {"R_s": Rs, "R_d": Rd, "I": (Rd - Rs) / Rs if Rs > 0 else float("nan")}
    return out
