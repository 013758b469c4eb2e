"""The state and map arrays of the bridge step served from C (:mod:`~trainbridge.models.solvers.served_bridge`).

The state array holds the time, flags, the bridge state ``d, v, a``, its history ``ha, hv, d*``
and the positions and contact forces of the last step (:class:`BridgeLayout`); the map array the
step's map, derived data keyed by the positions, speeds, step and the history itself
(:class:`MapLayout`): the affine ``A, b`` the numpy step makes and the factored contact system
the compiled step makes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

#: Header of the state array: time (s), pending end state, history valid, the history's step (s),
#: lazy responses stale.
T, PENDING, HIST_VALID, HIST_H, LAZY = range(5)
HEADER = 8
#: Header of the map array: valid, step (s), kind (:data:`AFFINE`, :data:`FACTORED` or
#: :data:`RAIL`), the Jacobian rows ``J`` of unilateral contact made for the set in ``jset``.
MAP_VALID, MAP_H, MAP_KIND, MAP_JSET = range(4)
MAP_HEADER = 4
#: The map's kinds: the affine ``A, b`` (made in Python, the numpy step), the contact system
#: factored (``partitioned_kernels.wheel_factors``, made by the compiled step), or the rail's
#: side alone (``H, fb``: the compiled unilateral step, whose active set chooses the system).
AFFINE, FACTORED, RAIL = 1.0, 2.0, 3.0


class BridgeViews(NamedTuple):
    """Views of a state array (:class:`BridgeLayout`): ``d, v, a`` (n; m, m/s, m/s^2, or modal),
    ``ha, hv, d_star`` (n; the history), ``hah`` (2n: ``[ha, hv]``), ``x`` (K; m), ``F`` (K; N)
    and, for unilateral contact, the wheels: ``air`` (K; 1 in the air, else 0) and their own
    ``wz, wzd, wzdd`` (K; m, m/s, m/s^2) at the end of the last step."""

    d: np.ndarray
    v: np.ndarray
    a: np.ndarray
    ha: np.ndarray
    hv: np.ndarray
    d_star: np.ndarray
    hah: np.ndarray
    x: np.ndarray
    F: np.ndarray
    air: np.ndarray
    wz: np.ndarray
    wzd: np.ndarray
    wzdd: np.ndarray


@dataclass(frozen=True)
class BridgeLayout:
    """The state array of a bridge of ``n`` DOFs (or modes) under ``K`` slots."""

    n: int
    K: int

    @property
    def size(self) -> int:
        return HEADER + 6 * self.n + 6 * self.K

    def views(self, work: np.ndarray) -> BridgeViews:
        n, K = self.n, self.K
        b = HEADER
        part = [work[b + i * n : b + (i + 1) * n] for i in range(6)]
        e = b + 6 * n
        slots = [work[e + i * K : e + (i + 1) * K] for i in range(6)]
        return BridgeViews(*part, work[b + 3 * n : b + 5 * n], *slots)


class MapViews(NamedTuple):
    """Views of a map array: its key ``x, v`` (K), ``hist`` (3n: ``ha, hv, d*``); the affine map
    ``A`` (4K, K), ``b`` (4K); the factored one (:class:`~.kernel_args.ContactFactors`: ``H``
    (3, K, K), ``lu`` (K, K), ``piv`` (K, int64), ``fb`` (4K)) and its Jacobian rows ``J`` (2K, K);
    for unilateral contact the wheels' start state of the key ``wkey`` (4K: ``air, z, zd, zdd``),
    their flight history ``whv, wha`` (K each) and the set ``jset`` (K) of ``J``."""

    x: np.ndarray
    v: np.ndarray
    hist: np.ndarray
    A: np.ndarray
    b: np.ndarray
    H: np.ndarray
    lu: np.ndarray
    piv: np.ndarray
    fb: np.ndarray
    J: np.ndarray
    wkey: np.ndarray
    whv: np.ndarray
    wha: np.ndarray
    jset: np.ndarray


@dataclass(frozen=True)
class MapLayout:
    """The map array of a bridge of ``n`` DOFs (or modes) under ``K`` slots."""

    n: int
    K: int

    @property
    def factored(self) -> int:
        """Offset of the factored map (``H, lu, piv, fb, J, wkey, whv, wha, jset`` in this order)."""
        return MAP_HEADER + 2 * self.K + 3 * self.n + 4 * self.K * self.K + 4 * self.K

    @property
    def size(self) -> int:
        K = self.K
        return self.factored + 6 * K * K + 12 * K

    def views(self, cache: np.ndarray) -> MapViews:
        n, K = self.n, self.K
        b = MAP_HEADER
        e = b + 2 * K + 3 * n
        f = self.factored
        kk = K * K
        return MapViews(cache[b : b + K], cache[b + K : b + 2 * K], cache[b + 2 * K : e],
                        cache[e : e + 4 * kk].reshape(4 * K, K), cache[e + 4 * kk : f],
                        cache[f : f + 3 * kk].reshape(3, K, K), cache[f + 3 * kk : f + 4 * kk].reshape(K, K),
                        cache[f + 4 * kk : f + 4 * kk + K].view(np.int64), cache[f + 4 * kk + K : f + 4 * kk + 5 * K],
                        cache[f + 4 * kk + 5 * K : f + 6 * kk + 5 * K].reshape(2 * K, K),
                        *(cache[f + 6 * kk + 5 * K + a : f + 6 * kk + 5 * K + b] for a, b in
                          ((0, 4 * K), (4 * K, 5 * K), (5 * K, 6 * K), (6 * K, 7 * K))))
