"""Prediction of the next step's interface values from past converged ones."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["extrapolate"]


_EXTRAPOLATION_WEIGHTS = {
    0: (1.0,),
    1: (2.0, -1.0),
    2: (3.0, -3.0, 1.0),
}


def extrapolate(history: Sequence[np.ndarray], order: int = 1) -> np.ndarray:
    """Predict the next value from past converged ones (equal step sizes).

    Parameters
    ----------
    history : sequence of numpy.ndarray
        Past values, oldest first (``history[-1]`` is the latest step).
    order : {0, 1, 2}
        Polynomial order: constant ``x_n``, linear ``2 x_n - x_{n-1}``,
        quadratic ``3 x_n - 3 x_{n-1} + x_{n-2}``. Exact for polynomials in
        time of that order. With fewer than ``order + 1`` entries the
        highest order the history allows is used (start-up).

    Returns
    -------
    numpy.ndarray
        A new array.
    """
    if isinstance(order, bool) or order not in _EXTRAPOLATION_WEIGHTS:
        raise ValueError(f"extrapolate option 'order' must be 0, 1 or 2; got {order!r}")
    if len(history) == 0:
        raise ValueError("extrapolate needs a non-empty 'history' of past values; got []")
    used = min(order, len(history) - 1)
    weights = _EXTRAPOLATION_WEIGHTS[used]
    result = weights[0] * np.asarray(history[-1], dtype=float)
    for back, w in enumerate(weights[1:], start=2):
        result += w * np.asarray(history[-back], dtype=float)
    return result
