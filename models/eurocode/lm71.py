"""The static load models of EN 1991-2 §6.3: Load Model 71 and SW/0, SW/2, placed on influence lines.

* **LM71** (§6.3.2, Figure 6.1): four axles of ``Q_vk = 250 kN`` every 1.6 m, in a zone of 6.4 m
  (0.8 m beyond the outer axles), and ``q_vk = 80 kN/m`` outside that zone, unlimited in length,
  applied only where it makes the effect worse (the unfavourable parts of the influence line).
* **SW/0** and **SW/2** (§6.3.3, Figure 6.2, Table 6.1): two lengths ``a`` of ``q_vk`` with a
  gap ``c`` between them: SW/0 133 kN/m, a = 15 m, c = 5.3 m; SW/2 150 kN/m, a = 25 m, c = 7.0 m.
  They are applied as a whole.
* ``alpha`` (§6.3.2(3)): the classification factor multiplying LM71 and SW/0 (0.75 to 1.46;
  1.33 for new lines of international traffic in many national annexes). SW/2, the heavy load
  model, is not multiplied by it.

Each effect is the worst placement of the model on an influence line: the response to 1 N
downward at each position of the deck (as :func:`~trainbridge.models.bridge.responses.influence_lines`
gives it), in both senses; the one of larger magnitude governs, with its sign. The distributed
parts are integrated exactly for an influence line that is linear between its points, so give
the line on a fine grid (a few centimetres).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The admissible range of the classification factor alpha (EN 1991-2 §6.3.2(3)).
ALPHA_RANGE = (0.75, 1.46)


@dataclass(frozen=True)
class LoadModel71:
    """Load Model 71 (EN 1991-2 Figure 6.1).

    Attributes
    ----------
    axle_load : float
        ``Q_vk`` of each axle, N.
    axle_spacing : float
        Between axles, m.
    n_axles : int
    end_gap : float
        From an outer axle to the end of the concentrated zone (no ``q_vk`` inside), m.
    q : float
        ``q_vk`` outside the zone, N/m.
    """

    axle_load: float = 250e3
    axle_spacing: float = 1.6
    n_axles: int = 4
    end_gap: float = 0.8
    q: float = 80e3

    @property
    def offsets(self) -> np.ndarray:
        """Axle positions from the zone's centre, m."""
        return (np.arange(self.n_axles) - (self.n_axles - 1) / 2.0) * self.axle_spacing

    @property
    def half_zone(self) -> float:
        """Half the length of the concentrated zone, m (3.2 m)."""
        return float(self.offsets[-1] + self.end_gap)


@dataclass(frozen=True)
class SeverWeight:
    """SW/0 or SW/2 (EN 1991-2 Figure 6.2, Table 6.1): two lengths ``a`` of ``q`` a gap ``c`` apart.

    Attributes
    ----------
    name : str
    q : float
        N/m.
    a : float
        Length of each loaded part, m.
    c : float
        The gap between them, m.
    alpha_applies : bool
        Whether the classification factor multiplies it (SW/0 yes, SW/2 no).
    """

    name: str
    q: float
    a: float
    c: float
    alpha_applies: bool


LM71 = LoadModel71()
SW0 = SeverWeight("SW/0", 133e3, 15.0, 5.3, True)
SW2 = SeverWeight("SW/2", 150e3, 25.0, 7.0, False)
SEVER_WEIGHTS = {"SW/0": SW0, "SW/2": SW2}


@dataclass(frozen=True)
class StaticEffect:
    """The governing effect of a static load model on one influence line.

    Attributes
    ----------
    model : str
        ``"LM71"``, ``"SW/0"`` or ``"SW/2"``.
    value : float
        Signed effect (the unit of the response), alpha included where it applies.
    position_m : float
        Where the model stands: LM71's zone centre, or the start of SW's first loaded part, m.
    alpha : float
        The factor applied (1 where it does not apply).
    """

    model: str
    value: float
    position_m: float
    alpha: float

    def as_dict(self) -> dict:
        return {"model": self.model, "value": self.value, "position_m": self.position_m, "alpha": self.alpha}


def check_alpha(alpha: float) -> float:
    """``alpha`` within :data:`ALPHA_RANGE`; ValueError naming it otherwise."""
    lo, hi = ALPHA_RANGE
    if isinstance(alpha, bool) or not np.isfinite(alpha) or not lo <= alpha <= hi:
        raise ValueError(f"alpha = {alpha!r}: expected a classification factor from {lo} to {hi} (EN 1991-2 6.3.2(3))")
    return float(alpha)


def _line(x, il) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=float)
    il = np.asarray(il, dtype=float)
    if x.ndim != 1 or x.shape != il.shape or len(x) < 2 or np.any(np.diff(x) <= 0):
        raise ValueError("an influence line: expected positions ascending and one value per position")
    if not np.all(np.isfinite(il)):
        raise ValueError("an influence line with non-finite values")
    return x, il


def _cumulative(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``int_{x0}^{x_k} y dx`` of a piecewise linear ``y`` (trapezoids: exact)."""
    return np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(x))])


def _positive_part(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The points of ``max(y, 0)`` of a piecewise linear ``y``, with its zero crossings added."""
    s = y[:-1] * y[1:] < 0
    k = np.flatnonzero(s)
    xz = x[k] - y[k] * (x[k + 1] - x[k]) / (y[k + 1] - y[k])
    xa = np.concatenate([x, xz])
    ya = np.concatenate([np.maximum(y, 0.0), np.zeros(len(xz))])
    order = np.argsort(xa, kind="stable")
    return xa[order], ya[order]


def _lm71_sense(x: np.ndarray, y: np.ndarray, model: LoadModel71) -> tuple[float, float]:
    """The largest LM71 effect on the line ``y`` (one sense) and the zone centre giving it."""
    xp, yp = _positive_part(x, y)
    Fp = _cumulative(xp, yp)
    h = model.half_zone
    # an axle at each point of the line (where its kinks are), the zone's ends too
    centres = np.unique(np.concatenate([x[:, None] - model.offsets[None, :], x[:, None] + h, x[:, None] - h],
                                       axis=1).ravel())
    axles = np.interp(centres[:, None] + model.offsets[None, :], x, y, left=0.0, right=0.0).sum(axis=1)
    inside = np.interp(centres + h, xp, Fp) - np.interp(centres - h, xp, Fp)
    effect = model.axle_load * axles + model.q * (Fp[-1] - inside)
    k = int(np.argmax(effect))
    return float(effect[k]), float(centres[k])


def lm71_effect(x, il, alpha: float = 1.0, model: LoadModel71 = LM71) -> StaticEffect:
    """The governing effect of ``alpha`` x LM71 on an influence line.

    Parameters
    ----------
    x : array (m,)
        Load positions along the deck, ascending, m.
    il : array (m,)
        The response to 1 N downward at each position (response unit per N; zero off the deck).
    alpha : float
        The classification factor (EN 1991-2 §6.3.2(3)).
    model : LoadModel71, optional

    Returns
    -------
    StaticEffect
        Signed: the sense (of the two) with the larger magnitude.
    """
    x, il = _line(x, il)
    a = check_alpha(alpha)
    up, at_up = _lm71_sense(x, il, model)
    down, at_down = _lm71_sense(x, -il, model)
    if up >= down:
        return StaticEffect("LM71", a * up, at_up, a)
    return StaticEffect("LM71", -a * down, at_down, a)


def _sw_sense(x: np.ndarray, y: np.ndarray, model: SeverWeight) -> tuple[float, float]:
    """The largest effect of SW on ``y`` (one sense) and the start of its first part."""
    F = _cumulative(x, y)
    a, c = model.a, model.c
    starts = np.unique(np.concatenate([x - a, x, x - a - c, x - 2 * a - c]))

    def load(lo):
        return np.interp(lo + a, x, F) - np.interp(lo, x, F)  # F is constant off the line

    effect = model.q * (load(starts) + load(starts + a + c))
    k = int(np.argmax(effect))
    return float(effect[k]), float(starts[k])


def sw_effect(x, il, model: SeverWeight, alpha: float = 1.0) -> StaticEffect:
    """The governing effect of SW/0 (times ``alpha``) or SW/2 on an influence line.

    Parameters are those of :func:`lm71_effect`; ``alpha`` is applied only where the model
    takes it (:attr:`SeverWeight.alpha_applies`).
    """
    x, il = _line(x, il)
    a = check_alpha(alpha) if model.alpha_applies else 1.0
    up, at_up = _sw_sense(x, il, model)
    down, at_down = _sw_sense(x, -il, model)
    if up >= down:
        return StaticEffect(model.name, a * up, at_up, a)
    return StaticEffect(model.name, -a * down, at_down, a)


def governing(effects) -> StaticEffect:
    """The effect of largest magnitude among several (LM71 and SW/0, say)."""
    effects = list(effects)
    if not effects:
        raise ValueError("governing of no effects")
    return max(effects, key=lambda e: abs(e.value))
