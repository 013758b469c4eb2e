"""The monitored responses of bridge states: :class:`ResponseRecorder`."""
from __future__ import annotations

import numpy as np

from ..bridge.linear import LinearBridge
from ..bridge.modal_bridge import residual_responses
from ..bridge.responses import PointLoadCorrection, Response, response_matrix
from ..jit import Bound
from .kernel_args import Correction, MapWork, deck_arrays
from .kernel_args import csr_arrays as _csr_arrays


class ResponseRecorder:
    """Responses as ``R d + correction(x) F`` (point-load correction of nodal section forces).

    For a modal bridge (``op.modal``) the state is modal, ``R`` becomes ``R Phi``, and the
    truncated modes' static response to the wheel loads is added (mode acceleration).
    """

    def __init__(self, bridge: LinearBridge, responses: list[Response], op=None):
        R = response_matrix(bridge, responses).tocsr()
        self.correction = PointLoadCorrection.of(bridge, responses)
        self.bridge, self.residual = bridge, None
        if op is not None and op.modal:
            self.R = np.ascontiguousarray((R @ op.basis.shapes))
            self.dmap = op.dmap
            if op.reduction.static_correction:  # (n_dd + 1, n_resp): a deck DOF's row contiguous
                self.residual = np.ascontiguousarray(residual_responses(bridge, op.basis, R, op.deck_dofs).T)
        else:
            self.R = R
        self._op, self._one = op, None

    def one(self, d: np.ndarray, x: np.ndarray, F: np.ndarray) -> np.ndarray:
        """The responses of one state (n_resp,), as :meth:`__call__` of one step computes them;
        compiled (:func:`~trainbridge.models.solvers.partitioned_kernels.responses`) where numba is
        available and the recorder knows its operator."""
        if self._one is None:
            self._one = self._compiled_one()
        if not self._one:
            return self(d[None], np.asarray(x, dtype=float)[None], np.asarray(F, dtype=float)[None])[0]
        kernels, R, corr, residual, deck, work = self._one
        w = work.get(len(x))
        if w is None:
            w = work[len(x)] = MapWork.of(len(x), self._op.n_dd)
        out = np.empty(len(R.indptr) - 1)
        d, x, F = (np.ascontiguousarray(a, dtype=np.float64) for a in (d, x, F))
        kernels((d.flags.writeable, x.flags.writeable, F.flags.writeable), R, corr, residual, deck, d, x, F, w, out)
        return out

    def _compiled_one(self):
        from ..jit import available

        if self._op is None or not available():
            return ()
        from . import partitioned_kernels as kernels

        n_resp = self.R.shape[0]
        residual = self.residual if self.residual is not None else np.zeros((0, n_resp))
        return (Bound(kernels.responses), _csr_arrays(self.R), Correction.of(self.correction), np.ascontiguousarray(residual, dtype=float),
                deck_arrays(self.bridge, self._op.dmap), {})

    def __call__(self, d: np.ndarray, x: np.ndarray, F: np.ndarray) -> np.ndarray:
        """Responses of a block of steps: ``d`` (m, n), positions and forces (m, n_axles)."""
        out = np.asarray(self.R @ d.T).T
        if self.residual is not None:  # the static response of the truncated modes to f = -N_b^T F
            pts = self.bridge.deck_interpolation(np.ravel(x))
            G = self.residual[self.dmap[pts.index]]  # (m na, 4, n_resp)
            per_wheel = np.matmul(pts.N[:, None, :], G)[:, 0].reshape(np.shape(x) + (G.shape[-1],))
            out -= np.matmul(np.asarray(F)[..., None, :], per_wheel)[..., 0, :]
        self.correction.add_to(out, x, F)
        return out
