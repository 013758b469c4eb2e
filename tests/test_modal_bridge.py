"""The modal bridge: its basis, the Eurocode cutoff, Fryba's closed form and the paper bridge."""
from __future__ import annotations

import numpy as np
import pytest

from trainbridge.models.bridge.linear import linearise
from trainbridge.models.bridge.modal_bridge import ModalBasis, Reduction, eurocode_cutoff_hz
from trainbridge.models.bridge.responses import section_responses
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.solvers.coupled import CoupledOptions, Passage, solve_coupled
from trainbridge.models.track.registry import make_irregularity
from trainbridge.models.vehicles.registry import moving_force
from trainbridge.models.vehicles.trains import train_from_vehicles
from trainbridge.orchestrator import factory, scenario

# the Yang & Yau (1997) beam
L, E, I, m = 25.0, 2.87e9, 2.9, 2303.0
V = 100 / 3.6
P = 5750.0 * 9.81


@pytest.mark.parametrize("freqs, expected", [([0.52, 0.8, 1.1], 30.0),  # 30 Hz governs
                                             ([25.0, 30.0, 35.0], 37.5),  # 1.5 f0
                                             ([12.0, 20.0, 41.0], 41.0)])  # f3
def test_eurocode_cutoff_is_the_greatest_of_30_hz_one_and_a_half_f0_and_f3(freqs, expected):
    assert eurocode_cutoff_hz(np.array(freqs)) == pytest.approx(expected)


def test_axial_modes_do_not_count_as_f0_or_f3():
    """A planar beam of A = 1 m^2 has an axial mode at 11 Hz between its bending modes 1 (4.8 Hz)
    and 2 (19 Hz): f3 is the third bending mode (43 Hz), and n0 the first."""
    from trainbridge.models.bridge.modal_bridge import first_bending_hz, vertical_modes

    b = linearise(simple_beam(25.0, 20, 2.87e9, 2.9, 1.0, 2303.0), None)
    basis = ModalBasis.of(b, Reduction("modal"))
    bending = (np.arange(1, 4) * np.pi / 25.0) ** 2 * np.sqrt(2.87e9 * 2.9 / 2303.0) / (2 * np.pi)
    vertical = vertical_modes(b, basis.shapes)
    assert not vertical.all()  # the axial mode is in the basis, not among the vertical ones
    np.testing.assert_allclose(basis.freq_hz[vertical][:3], bending, rtol=1e-3)
    assert basis.cutoff_hz == pytest.approx(bending[2], rel=1e-3)
    assert first_bending_hz(b) == pytest.approx(bending[0], rel=1e-3)


def test_reduction_options_are_checked():
    with pytest.raises(ValueError, match="at most one"):
        Reduction("modal", modes=4, cutoff_hz=30.0)
    with pytest.raises(ValueError, match="modes = 0"):
        Reduction("modal", modes=0)
    with pytest.raises(ValueError, match="reduction = 'guyan'"):
        Reduction("guyan")


@pytest.fixture(scope="module")
def beam():
    s = simple_beam(L, 40, E, I, 1.0e3, m)
    return s, linearise(s, None)


def test_basis_is_mass_normalised_and_holds_every_mode_below_the_cutoff(beam):
    _, b = beam
    basis = ModalBasis.of(b, Reduction("modal", cutoff_hz=200.0))
    phi = basis.shapes
    np.testing.assert_allclose(phi.T @ (b.M @ phi), np.eye(len(basis.freq_hz)), atol=1e-9)
    np.testing.assert_allclose(phi.T @ (b.K @ phi), np.diag(basis.omega ** 2), rtol=1e-9, atol=1e-6 * basis.omega[-1] ** 2)
    assert basis.freq_hz[-1] <= 200.0
    f_all = ModalBasis.of(b, Reduction("modal", modes=len(basis.freq_hz) + 1)).freq_hz
    assert f_all[-1] > 200.0  # the next mode lies above the cutoff
    # the beam's own frequencies: (n pi / L)^2 sqrt(EI/m) / 2 pi
    n = np.arange(1, 4)
    np.testing.assert_allclose(basis.freq_hz[:3], (n * np.pi / L) ** 2 * np.sqrt(E * I / m) / (2 * np.pi), rtol=1e-5)


def _fryba_midspan(t, n_max):
    """Fryba (1972): midspan deflection of the undamped simple beam under a moving force P, the
    series over modes 1..n_max (odd ones: the even ones vanish at midspan), m."""
    y = np.zeros_like(t)
    for n in range(1, n_max + 1, 2):
        wn = (n * np.pi / L) ** 2 * np.sqrt(E * I / m)
        Om = n * np.pi * V / L
        y -= 2 * P / (m * L) * (np.sin(Om * t) - Om / wn * np.sin(wn * t)) / (wn ** 2 - Om ** 2) * np.sin(n * np.pi / 2)
    return y


def _run_beam(beam, reduction, dt=5e-5):
    s, b = beam
    return solve_coupled(b, train_from_vehicles([moving_force(P)]), make_irregularity({"kind": "none"}, 0, L),
                         Passage(V), section_responses(s.section("mid"), ("deflection", "moment")),
                         CoupledOptions(dt=dt, reduction=reduction))


def test_modal_beam_matches_frybas_series_over_the_same_modes(beam):
    """Three modes, no static correction: the closed form of those three modes, to 0.1 %."""
    h = _run_beam(beam, Reduction("modal", modes=3, static_correction=False))
    on = h.t <= L / V
    y = _fryba_midspan(h.t[on], 3)
    assert h.responses[on, 0].min() == pytest.approx(y.min(), rel=1e-3)
    np.testing.assert_allclose(h.responses[on, 0], y, atol=1e-3 * abs(y.min()))


def test_static_correction_recovers_the_full_series_and_the_moment(beam):
    """One mode plus the static correction: the deflection of Fryba's full series to 0.1 %, and the
    midspan moment of the full FE model to 1 % of its peak; without the correction the moment is
    off by far more."""
    h = _run_beam(beam, Reduction("modal", modes=1))
    on = h.t <= L / V
    y = _fryba_midspan(h.t[on], 99)
    np.testing.assert_allclose(h.responses[on, 0], y, atol=1e-3 * abs(y.min()))
    fe = _run_beam(beam, Reduction())
    peak = np.abs(fe.responses[:, 1]).max()
    assert np.abs(h.responses[:, 1] - fe.responses[:, 1]).max() < 1e-2 * peak
    bare = _run_beam(beam, Reduction("modal", modes=1, static_correction=False))
    assert np.abs(bare.responses[:, 1] - fe.responses[:, 1]).max() > 5e-2 * peak


def test_compiled_and_numpy_modal_steps_agree(beam):
    red = Reduction("modal", modes=6)
    a = solve_coupled(*_args(beam), CoupledOptions(dt=1e-3, reduction=red))
    b = solve_coupled(*_args(beam), CoupledOptions(dt=1e-3, reduction=red, kernel="numpy"))
    err = np.abs(a.responses - b.responses).max(axis=0) / np.abs(b.responses).max(axis=0)
    assert np.all(err < 1e-10), err


def _args(beam):
    s, b = beam
    return (b, train_from_vehicles([moving_force(P), moving_force(P, length=3.0)]),
            make_irregularity({"kind": "sine", "amplitude": 0.002, "wavelength": 5.0}, 0, L), Passage(V, tail=0.1),
            section_responses(s.section("mid"), ("deflection", "moment", "shear")))


@pytest.fixture(scope="module")
def paper_runs(paper_bridge_model):
    sc = scenario.load("paper")
    bridge, _ = paper_bridge_model
    args = (bridge, factory.make_train(sc), factory.make_track(sc, bridge), factory.make_passage(sc),
            factory.monitored_responses(sc, bridge))
    fe = solve_coupled(*args, CoupledOptions(dt=sc.solver.dt))
    modal = solve_coupled(*args, CoupledOptions(dt=sc.solver.dt, reduction=Reduction("modal")))
    return fe, modal


def test_paper_bridge_at_100_kmh_every_monitored_response_against_the_full_model(paper_runs):
    """The Eurocode cutoff (30 Hz here: 53 modes) with the static correction: every monitored
    response within 1 % of its range over the passage, and its peak within 1 %."""
    fe, modal = paper_runs
    assert modal.bridge_model["modes"] == 53 and modal.bridge_model["cutoff_hz"] == 30.0
    span = np.abs(fe.responses).max(axis=0)
    err = np.abs(modal.responses - fe.responses).max(axis=0) / span
    assert np.all(err < 1e-2), dict(zip(fe.response_keys, err.round(4)))
    peaks = np.abs(modal.responses.max(axis=0) - fe.responses.max(axis=0)) / span
    assert np.all(peaks < 1e-2), dict(zip(fe.response_keys, peaks.round(4)))
    assert np.abs(modal.contact - fe.contact).max() < 1e-3 * np.abs(fe.contact).max()


def test_reduction_flag_of_run_overrides_the_scenario(tmp_path):
    from cli_runs import run_summary  # tests/cli_runs.py

    path = tmp_path / "modal.toml"
    path.write_text('[bridge]\npreset = "simple_beam"\nspan = 25.0\nelements = 20\nE = 2.87e9\nI = 2.9\n'
                    'mass_per_length = 2303.0\nreduction = "modal"\nmodes = 3\n'
                    '[train]\nspeed_kmh = 100.0\nvehicles = [{ model = "moving_force", force = 56407.5 }]\n')
    assert run_summary(path, tmp_path / "a")["bridge_model"]["modes"] == 3
    summary = run_summary(path, tmp_path / "b", "--reduction", "none")
    assert "bridge_model" not in summary and "reduction" not in summary["scenario"]["bridge"]
    model = run_summary(path, tmp_path / "c", "--reduction", "modal")["bridge_model"]
    f3 = 9 * (np.pi / 25.0) ** 2 * np.sqrt(2.87e9 * 2.9 / 2303.0) / (2 * np.pi)  # the third bending mode, 43 Hz
    assert model["cutoff_hz"] == pytest.approx(f3, rel=1e-3)  # the Eurocode default, not modes = 3 ...
    assert model["modes"] > 3  # ... and the beam's axial mode (11 Hz with A = 1 m^2) is kept but not counted as f3


def test_a_study_runs_on_the_modal_bridge_and_agrees_with_the_full_one(tmp_path):
    import csv
    from pathlib import Path

    from trainbridge.orchestrator.cli import main

    tiny = str(Path(__file__).parent / "data" / "tiny_study.toml")
    I = {}
    for kind in ("none", "modal"):
        assert main(["study", tiny, "--reduction", kind, "--workers", "1", "--out", str(tmp_path / kind)]) == 0
        with open(tmp_path / kind / "impact_factors.csv", newline="") as f:
            I[kind] = {(r["speed_kmh"], r["response"]): float(r["I"]) for r in csv.DictReader(f)}
    assert I["none"].keys() == I["modal"].keys() and len(I["none"]) > 0
    for k, v in I["none"].items():  # the beam's modes up to f3 (86 Hz) with the static correction
        assert abs(I["modal"][k] - v) < 0.01, (k, v, I["modal"][k])
    assert any(I["modal"][k] != v for k, v in I["none"].items())  # and it is another model
