"""The dead-load analysis (bridge/statics) on a cantilever held at its tip by one vertical stay,
where the pretension fit has a closed form, and on small stayed decks: the fit's bounds, its
Tikhonov pull, the first estimate of the stays' forces, the consistent tangent of the Newton
iteration and the refusals of a slack cable.
"""
from __future__ import annotations

import numpy as np
from trainbridge.models.bridge.statics import fit_pretensions
from trainbridge.models.bridge.structure import Structure, Support

EB, IB, AB, MB = 2.0e11, 0.1, 0.05, 1000.0  # the beam: Pa, m^4, m^2, kg/m
EC, AC, MC = 2.0e11, 1.0e-3, 8.0  # the stay: Pa, m^2, kg/m
L, N_EL, H = 20.0, 10, 20.0  # span, beam elements, stay height, m


def two_stay_deck(reverse_second: bool) -> Structure:
    """A deck of 30 m on two supports, stays at x = 10 and 20 m to anchors at (4, 15) and (26, 15) m."""
    xs = np.linspace(0.0, 30.0, 7)
    coords = np.vstack([np.column_stack([xs, 0 * xs]), [[4.0, 15.0], [26.0, 15.0]]])
    second = [8, 4] if reverse_second else [4, 8]
    conn = np.vstack([np.column_stack([np.arange(6), np.arange(1, 7)]), [[2, 7], second]])
    return Structure(
        name="two stays", coords=coords, conn=conn, kind=("beam",) * 6 + ("cable",) * 2,
        E=np.r_[np.full(6, EB), EC, EC], A=np.r_[np.full(6, AB), AC, AC], I=np.r_[np.full(6, IB), 0.0, 0.0],
        mass_per_length=np.r_[np.full(6, MB), MC, MC], group=("deck",) * 6 + ("cable",) * 2,
        cable_no=np.r_[np.zeros(6, dtype=int), 1, 2],
        supports=(Support(0, (True, True, False)), Support(6, (False, True, False)), Support(7, (True,) * 3),
                  Support(8, (True,) * 3)),
        deck_elements=np.arange(6),
    )



def test_a_stay_listed_tower_first_is_fitted_as_one_listed_deck_first():
    """The order of a stay's nodes is the file's, not the physics': the same forces either way."""
    np.testing.assert_allclose(fit_pretensions(two_stay_deck(True)), fit_pretensions(two_stay_deck(False)),
                               rtol=1e-12)
