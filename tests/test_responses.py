"""Response recovery (tension, axial force, section forces at nodes) against closed forms."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.responses import (
    PointLoadCorrection,
    Response,
    cable_response,
    influence_lines,
    point_load_correction,
    response_matrix,
    response_row,
    section_responses,
)
from trainbridge.models.bridge.structure import MonitorPoint, Structure, Support
from trainbridge.models.presets.beams import simple_beam

L, NE, E, I, A, m = 20.0, 10, 3.0e10, 0.8, 2.0, 1.0e4
EC, AC, H = 1.9e11, 4.0e-3, 8.0  # a vertical hanger from midspan to a fixed anchor H above


def beam_with_hanger(from_anchor: bool = False) -> Structure:
    """A simple beam whose midspan node hangs from a fixed point by one cable (cable 1).

    The cable runs from the deck node up to the anchor, or from the anchor down (``from_anchor``).
    """
    beam = simple_beam(L, NE, E, I, A, m)
    mid = NE // 2
    coords = np.vstack([beam.coords, [[L / 2, H]]])
    anchor = len(coords) - 1
    ends = [anchor, mid] if from_anchor else [mid, anchor]
    return dataclasses.replace(
        beam, name="hanger", coords=coords, conn=np.vstack([beam.conn, [ends]]),
        kind=beam.kind + ("cable",), E=np.append(beam.E, EC), A=np.append(beam.A, AC), I=np.append(beam.I, 0.0),
        mass_per_length=np.append(beam.mass_per_length, 30.0), group=beam.group + ("cable",),
        cable_no=np.append(beam.cable_no, 1), supports=beam.supports + (Support(anchor, (True, True, True)),),
    )


@pytest.mark.parametrize("from_anchor", [False, True])
def test_hanger_tension_influence_line_is_the_compatibility_solution(from_anchor):
    """Unit load at a: the beam's midspan deflection under (load - T) equals the cable's stretch."""
    s = beam_with_hanger(from_anchor)
    b = linearise(s, None)
    r = cable_response(b, 1)
    assert (r.quantity, r.name, r.element, r.key, r.unit) == ("tension", "cable1", NE, "tension:cable1", "N")
    a = np.linspace(0.0, L, 81)
    u = np.minimum(a, L - a)
    delta = u * (3 * L**2 - 4 * u**2) / (48 * E * I)  # midspan deflection per N at a (Maxwell)
    T = delta / (L**3 / (48 * E * I) + H / (EC * AC))
    np.testing.assert_allclose(influence_lines(b, [r], a)[0], T, rtol=1e-9, atol=1e-12)
    assert T.max() > 0.3  # the check is not vacuous: the hanger carries a good share of a midspan load


def test_axial_force_of_a_pulled_beam_and_tension_from_a_stretch():
    """A horizontal force H at the roller end is the axial force of every element; a cable's
    tension is E A / L times its elongation."""
    s = beam_with_hanger()
    b = linearise(s, None)
    f = np.zeros(s.n_dofs)
    f[3 * NE] = 1.0e5  # the roller end, pulled along +x
    d = np.linalg.solve(b.K.toarray(), np.asarray(b.T.T @ f).ravel())
    for e in (0, 3, NE - 1):
        assert response_row(b, Response("axial", "e", e, 0.5)) @ d == pytest.approx(1.0e5, rel=1e-9)
    # anchor fixed, midspan node moved: the cable shortens by the midspan uplift
    uplift = (np.asarray(b.T @ d).ravel())[3 * (NE // 2) + 1]
    tension = response_row(b, cable_response(b, 1)) @ d
    assert tension == pytest.approx(-EC * AC / H * uplift, rel=1e-9)


def test_response_kind_errors():
    s = beam_with_hanger()
    b = linearise(s, None)
    with pytest.raises(ValueError, match="tension is for cables; element 0 is a beam"):
        response_row(b, Response("tension", "x", 0))
    with pytest.raises(ValueError, match="moment is for beam sections; element 10 is a cable"):
        response_row(b, Response("moment", "x", NE))
    with pytest.raises(ValueError, match="unknown quantity 'torsion'"):
        response_row(b, Response("torsion", "x", 0))
    point = MonitorPoint("p", 0, 0.5)
    for bad in ("tension", "torsion"):
        with pytest.raises(ValueError, match=f"unknown section quantity '{bad}', expected one of deflection"):
            section_responses(point, ("moment", bad))
    assert response_matrix(b, []).shape == (0, b.n)
    assert [r.key for r in section_responses(point, ("moment", "shear"))] == ["moment:p", "shear:p"]


def test_nodal_shear_with_the_load_on_the_node_takes_no_correction():
    """A load exactly on a node is a nodal load: the shear just left of it is R_A = (L - a) / L
    and just right of it -a / L, from the ends of the two elements meeting there."""
    s = simple_beam(L, NE, E, I, A, m)
    b = linearise(s, None)
    le = L / NE
    for node in (3, 5):
        a = node * le
        rs = [Response("shear", "left", node - 1, 1.0), Response("shear", "right", node, 0.0),
              Response("moment", "left", node - 1, 1.0), Response("moment", "right", node, 0.0)]
        il = influence_lines(b, rs, np.array([a]))[:, 0]
        np.testing.assert_allclose(il, [(L - a) / L, -a / L, a * (L - a) / L, a * (L - a) / L], atol=1e-9)
        np.testing.assert_array_equal(point_load_correction(b, rs, np.array([a - le, a, a + le])), 0.0)


def test_correction_of_one_step_equals_the_per_newton_correction():
    """Adding the correction for one step (1-D positions) is the per-newton correction times the forces."""
    s = simple_beam(L, NE, E, I, A, m)
    b = linearise(s, None)
    rs = section_responses(s.section("mid"), ("moment", "shear", "deflection"))
    x = np.array([9.3, 4.0, 10.6])  # inside the section's element, on a node, elsewhere
    F = np.array([1.0e5, 2.0e5, 3.0e5])
    out = np.zeros(len(rs))
    PointLoadCorrection.of(b, rs).add_to(out, x, F)
    np.testing.assert_allclose(out, point_load_correction(b, rs, x) @ F, rtol=1e-12)
    assert out[0] != 0.0 and out[2] == 0.0
