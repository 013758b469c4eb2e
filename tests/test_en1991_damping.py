"""Damping of a code check: one ratio for every mode up to the cutoff, checked through the modes.

The modes are computed here (a dense eigensolution of the bridge's K and M) and each mode's ratio
read from the damping the solver integrates: ``phi^T C phi / (2 w)`` of the full model's matrix,
the modal bridge's own ``2 zeta w``.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from trainbridge.models.bridge.linear import Damping, linearise
from trainbridge.models.bridge.modal_bridge import ModalBasis, Reduction
from trainbridge.models.presets.beams import simple_beam
from trainbridge.orchestrator.errors import ScenarioError
from trainbridge.orchestrator.factory import make_bridge
from trainbridge.orchestrator.scenario import load, set_reduction, validate

ZETA = 0.01


def _modes(bridge):
    """Frequencies (Hz), mass-normalised shapes and whether each bends the deck (vertical deck DOFs move)."""
    w2, phi = sla.eigh(bridge.K.toarray(), bridge.M.toarray())
    dof = bridge.deck_index[:, [0, 2]].ravel()
    dof = np.unique(dof[dof < bridge.n])
    bending = np.abs(phi[dof]).max(axis=0) > 1e-6 * np.abs(phi).max(axis=0)
    return np.sqrt(w2) / (2 * np.pi), phi, bending


def _cutoff(f_bending):
    return max(30.0, 1.5 * f_bending[0], f_bending[2])  # EN 1991-2 6.4.6.5(4)


def test_shipped_example_full_model_damps_no_bending_mode_up_to_the_cutoff_above_the_ratio():
    scenario = load("en1991_hslm")
    assert dict(scenario.bridge.damping.items) == {"ratio": ZETA}
    bridge, _ = make_bridge(scenario)
    f, phi, bending = _modes(bridge)
    assert not bending[1]  # the second-lowest mode is axial (A = 1 m^2): a fit there would be wrong
    fb = f[bending]
    fc = _cutoff(fb)
    ratios = np.einsum("ik,ij,jk->k", phi, bridge.C.toarray(), phi) / (4 * np.pi * f)
    kept = bending & (f <= fc * (1 + 1e-9))
    assert kept.sum() >= 3
    assert np.all(ratios[kept] <= ZETA * (1 + 1e-6))
    assert ratios[kept][0] == pytest.approx(ZETA, rel=1e-6)   # fitted at f1 ...
    assert ratios[kept][-1] == pytest.approx(ZETA, rel=1e-6)  # ... and at the cutoff (f3 here)
    # the fit at the two lowest modes (one of them axial) damps the bending modes 2 and 3 more
    old = linearise(bridge.structure, None, Damping(ratios=(ZETA, ZETA)))
    old_ratios = np.einsum("ik,ij,jk->k", phi, old.C.toarray(), phi) / (4 * np.pi * f)
    assert old_ratios[kept][2] > 2 * ZETA


def test_shipped_example_modal_bridge_gives_every_retained_mode_the_ratio():
    scenario = set_reduction(load("en1991_hslm"), "modal")
    bridge, _ = make_bridge(scenario)
    basis = ModalBasis.of(bridge, Reduction("modal"))
    f, _, bending = _modes(bridge)
    fc = _cutoff(f[bending])
    assert basis.cutoff_hz == pytest.approx(fc)
    np.testing.assert_allclose(basis.freq_hz, f[f <= fc * (1 + 1e-9)], rtol=1e-8)  # every mode up to the cutoff
    np.testing.assert_allclose(basis.damping / (2 * basis.omega), ZETA, rtol=1e-12)


def test_the_full_model_warns_with_the_ratio_of_each_mode(caplog):
    s = simple_beam(30.0, 20, 3.5e10, 3.0, 1.0, 20000.0)
    with caplog.at_level("WARNING"):
        linearise(s, None, Damping(ratio=0.02))
    message = " ".join(r.getMessage() for r in caplog.records)
    assert "damping ratio 0.02 fitted by Rayleigh damping" in message
    assert message.count(" % (") >= 3  # one per bending mode up to the cutoff
    # a modal bridge needs no such warning: every mode gets the ratio
    caplog.clear()
    with caplog.at_level("WARNING"):
        linearise(s, None, Damping(ratio=0.02, modal=True))
    assert not caplog.records


@pytest.mark.parametrize("value", [-0.01, 0.6, "1 %"])
def test_a_bad_ratio_is_named(value):
    text = load("en1991_hslm").as_dict()
    text["bridge"]["damping"] = {"ratio": value}
    with pytest.raises(ScenarioError, match="bridge.damping.ratio"):
        validate(text)


def test_two_damping_forms_are_refused():
    text = load("en1991_hslm").as_dict()
    text["bridge"]["damping"] = {"ratio": 0.01, "damping_ratios": [0.01, 0.01]}
    with pytest.raises(ScenarioError, match="only one of damping_case"):
        validate(text)
