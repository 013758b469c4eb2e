"""HSLM-A trains (EN 1991-2 Annex E): their data, and a resonant passage against a modal solution."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from trainbridge.models.bridge.linear import Damping, linearise
from trainbridge.models.bridge.responses import section_responses
from trainbridge.models.eurocode.hslm import HSLM_PRESETS, hslm_axles, hslm_vehicle
from trainbridge.models.presets.beams import simple_beam
from trainbridge.models.solvers.coupled import CoupledOptions, Passage, solve_coupled
from trainbridge.models.track.registry import make_irregularity
from trainbridge.models.vehicles.trains import train_from_vehicles, train_matrices

# EN 1991-2 Table E.1, typed from the standard: N, D (m), d (m), P (kN)
TABLE_E1 = {1: (18, 18, 2.0, 170), 2: (17, 19, 3.5, 200), 3: (16, 20, 2.0, 180), 4: (15, 21, 3.0, 190),
            5: (14, 22, 2.0, 170), 6: (13, 23, 2.0, 180), 7: (13, 24, 2.0, 190), 8: (12, 25, 2.5, 190),
            9: (11, 26, 2.0, 210), 10: (11, 27, 2.0, 210)}


@pytest.mark.parametrize("k", list(TABLE_E1))
def test_hslm_trains_have_the_data_of_table_e1(k):
    """N, D, d and P read back from the axles: the power cars' 4 + 4 axles, then bogies of two."""
    N, D, d, P = TABLE_E1[k]
    x, loads = hslm_axles(k)
    assert len(x) == 8 + 2 * (N + 3)  # N + 1 articulated bogies and two end-coach bogies
    np.testing.assert_array_equal(loads, P * 1e3)
    bogies = x[4:-4].reshape(-1, 2)
    np.testing.assert_allclose(bogies[:, 1] - bogies[:, 0], d)  # bogie axle spacing
    np.testing.assert_allclose(np.diff(bogies[1:-1, 0]), D)  # the articulated coaches
    np.testing.assert_allclose(x[:4], [0.0, 3.0, 14.0, 17.0])  # Figure E.1: the power car
    assert x[4] - x[3] == pytest.approx(3.525)
    assert bogies[1, 0] - bogies[0, 0] == pytest.approx(D - 1.7625 - d / 2)  # the end coach's bogie centres
    np.testing.assert_allclose(x[-1] - x[::-1], x)  # the train is symmetric


def hslm_train(preset, model="moving_force", g=9.81):
    return train_from_vehicles([hslm_vehicle(preset, model, g)])


def test_hslm_a1_is_the_published_length_and_runs_as_forces_or_masses():
    t = hslm_train("hslm_a1")
    assert t.n_axles == 50 and t.wheelbase == pytest.approx(397.525)
    assert not np.any(train_matrices(t).m_w)  # forces: no inertia
    m = hslm_train("hslm_a1", "moving_mass", g=9.81)
    np.testing.assert_allclose(m.static_loads, 170e3)
    np.testing.assert_allclose(train_matrices(m).m_w, 170e3 / 9.81)  # masses: P / g on each axle
    assert HSLM_PRESETS[0] == "hslm_a1" and len(HSLM_PRESETS) == 11 and HSLM_PRESETS[-1] == "hslm_b"
    with pytest.raises(ValueError, match="model = 'car_10dof'"):
        hslm_train("hslm_a1", "car_10dof")


def _modal_midspan(offsets, P, v, L, EI, m, zeta12, t, max_step=5e-4):
    """Midspan deflection of a simple beam under moving forces by its own sine modes (five), with
    Rayleigh damping of ratio ``zeta12`` at modes 1 and 2 (alpha = 2 zeta w1 w2 / (w1 + w2),
    beta = 2 zeta / (w1 + w2), zeta_n = alpha / (2 w_n) + beta w_n / 2)."""
    n = np.arange(1, 6)
    w = (n * np.pi / L) ** 2 * np.sqrt(EI / m)
    alpha, beta = 2 * zeta12 * w[0] * w[1] / (w[0] + w[1]), 2 * zeta12 / (w[0] + w[1])
    zeta = alpha / (2 * w) + beta * w / 2

    def rhs(time, y):
        q, qd = y[:5], y[5:]
        x = v * time - offsets
        on = (x >= 0) & (x <= L)
        f = -2.0 / (m * L) * (np.sin(np.outer(n, x[on]) * np.pi / L) @ P[on])
        return np.concatenate([qd, f - 2 * zeta * w * qd - w ** 2 * q])

    sol = solve_ivp(rhs, (0, t[-1]), np.zeros(10), t_eval=t, rtol=1e-10, atol=1e-14, method="DOP853",
                    max_step=max_step)
    return np.sin(n * np.pi / 2) @ sol.y[:5]


def test_hslm_a1_at_resonance_on_a_simple_span_against_a_modal_solution():
    """HSLM-A1 at v = n0 D (first resonance, D = 18 m) over a 20 m span: the midspan deflection
    against modal superposition of the beam's own sine modes (scipy, five modes), to 1 %."""
    L, EI, m = 20.0, 3.0e10, 15000.0
    s = simple_beam(L, 20, EI / 1.0, 1.0, 1.0e3, m)
    b = linearise(s, None, Damping(ratios=(0.01, 0.01)))
    n0 = (np.pi / L) ** 2 * np.sqrt(EI / m) / (2 * np.pi)
    D = 18.0
    v = n0 * D  # 99.97 m/s
    train = hslm_train("hslm_a1")
    h = solve_coupled(b, train, make_irregularity({"kind": "none"}, 0, L), Passage(v),
                      section_responses(s.section("mid"), ("deflection",)), CoupledOptions(dt=5e-4))
    offsets, P = hslm_axles(1)
    t_end = h.t[-1]
    mid = _modal_midspan(offsets, P, v, L, EI, m, 0.01, h.t, max_step=2e-3)
    peak = np.abs(mid).max()
    assert peak > 3 * np.abs(mid[h.t < 0.5 * t_end][:10]).max()  # a resonance: the response builds up
    assert np.abs(h.responses[:, 0]).max() == pytest.approx(peak, rel=1e-2)
    np.testing.assert_allclose(h.responses[:, 0], mid, atol=1e-2 * peak)


def test_an_hslm_study_reports_the_envelope_code_factors_and_deck_acceleration(tmp_path):
    """A group of HSLM trains on a 20 m span: the CSV carries Phi_2, Phi_3 of the span (Table 6.2:
    one span, L_phi = L) and the Annex C factor of each speed; the report adds the EN 1991-2
    check and the HSLM envelope."""
    import csv

    from trainbridge.models.eurocode import code_factors as cf
    from trainbridge.orchestrator.cli import main

    path = tmp_path / "hslm.toml"
    path.write_text('[bridge]\npreset = "simple_beam"\nspan = 20.0\nelements = 10\nE = 3.0e10\nI = 1.0\n'
                    'mass_per_length = 15000.0\n[bridge.damping]\ndamping_ratios = [0.01, 0.01]\n'
                    '[train]\nspeed_kmh = 200.0\n[solver]\ndt = 0.002\n[study]\nstatic_step = 0.2\n'
                    '[[study.groups]]\nname = "HSLM-A, 200 and 360 km/h"\nspeeds_kmh = [200.0, 360.0]\ntrains = ["hslm_a1", "hslm_a4"]\n')
    out = tmp_path / "o"
    assert main(["study", str(path), "--workers", "1", "--out", str(out)]) == 0
    with open(out / "impact_factors.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["train"] for r in rows} == {"hslm_a1", "hslm_a4"} and {r["model"] for r in rows} == {"moving_force"}
    assert {r["groups"] for r in rows} == {"HSLM-A, 200 and 360 km/h"}  # a comma in a name: the CSV quotes it
    n0 = (np.pi / 20.0) ** 2 * np.sqrt(3.0e10 / 15000.0) / (2 * np.pi)
    for r in rows:
        assert float(r["phi2"]) == pytest.approx(cf.phi2(20.0)) and float(r["phi3"]) == pytest.approx(cf.phi3(20.0))
        v = float(r["speed_kmh"]) / 3.6
        assert float(r["annex_c"]) == pytest.approx(cf.real_train_factor(v, 20.0, n0), rel=1e-4)
        assert float(r["deck_acc_m_s2"]) > 0
    # a set determinant length replaces Table 6.2's
    path.write_text(path.read_text().replace("static_step = 0.2\n", "static_step = 0.2\ndeterminant_length_m = 8.0\n"))
    assert main(["study", str(path), "--workers", "1", "--out", str(tmp_path / "o8")]) == 0
    with open(tmp_path / "o8" / "impact_factors.csv", newline="") as f:
        assert all(float(r["phi2"]) == pytest.approx(float(cf.phi2(8.0))) for r in csv.DictReader(f))
    check = (out / "en1991_check.md").read_text()
    assert "case 2, hslm_a1, moving_force" in check and f"{cf.phi2(20.0):.3f}" in check
    envelope = (out / "hslm_envelope.md").read_text()
    best = max(rows, key=lambda r: float(r["I"]) if r["response"] == "moment:mid" else -1.0)
    assert f"{float(best['I']):.3f}" in envelope and best["train"].upper().replace("_", "-") in envelope


def test_an_hslm_train_is_checked_for_the_fmus_like_any_other_train(tmp_path):
    # HSLM trains run on the FMUs (tests/test_en1991_fmus.py): the checks before a compare or an
    # iterative run pass, and its FMU system is one single-axle instance per axle
    from trainbridge.orchestrator import budget
    from trainbridge.orchestrator.fmu_system import scenario_system
    from trainbridge.orchestrator.scenario import load

    path = tmp_path / "hslm.toml"
    path.write_text('[bridge]\npreset = "simple_beam"\nspan = 20.0\nE = 3.0e10\nI = 2.0\nmass_per_length = 15000.0\n'
                    '[train]\npreset = "hslm_a1"\nspeed_kmh = 250.0\n[solver]\nmethod = "iterative"\n')
    s = load(str(path))
    budget.refuse(s)
    budget.check(s, budget.estimate(s))
    assert len(scenario_system(s).vehicles) == 50


# ----------------------------------------------------------------------------------- HSLM-B
#: EN 1991-2 Annex E, Figure E.4 (HSLM-B for simply supported spans L < 7 m): span L (m) -> (N, d in m).
#: A reading of the figure's curves at the 13 spans it labels, typed here on its own so that a change
#: to one entry of the program's table fails; it is a reading of a chart, not a printed table of values.
FIGURE_E4_READING = {
    1.0: (10, 3.5), 1.6: (10, 3.0), 2.5: (10, 3.0), 2.8: (15, 3.0), 3.2: (15, 3.0),
    3.5: (20, 3.0), 3.8: (20, 3.25), 4.2: (20, 3.25), 4.5: (15, 3.5), 4.8: (20, 2.5),
    5.5: (10, 2.5), 5.8: (15, 3.5), 6.5: (10, 3.5),
}


def test_hslm_b_is_n_forces_of_170_kn_at_a_uniform_spacing():
    from trainbridge.models.eurocode.hslm import FIGURE_E4, hslm_b_axles, hslm_b_of_span

    x, P = hslm_b_axles(15, 3.25)
    np.testing.assert_allclose(x, 3.25 * np.arange(15))
    np.testing.assert_array_equal(P, 170e3)
    t = train_from_vehicles([hslm_vehicle("hslm_b", "moving_mass", 9.81, (10, 2.5))])
    assert t.n_axles == 10 and t.wheelbase == pytest.approx(22.5)
    np.testing.assert_allclose(train_matrices(t).m_w, 170e3 / 9.81)
    for bad, match in [((9, 3.0), "n = 9: expected a whole number of forces from 10 to 20"),
                       ((12.5, 3.0), "n = 12.5"), ((10, 3.6), "d = 3.6: expected a spacing from 2.5 to 3.5 m")]:
        with pytest.raises(ValueError, match=match):
            hslm_b_axles(*bad)
    with pytest.raises(ValueError, match="needs its N and d"):
        hslm_vehicle("hslm_b")
    # Figure E.4 (spans under 7 m): N from 10 to 20, d from 2.5 to 3.5 m, at each labelled span
    assert FIGURE_E4 == FIGURE_E4_READING
    for L, (n, d) in FIGURE_E4_READING.items():
        assert hslm_b_of_span(L) == (n, d) and len(hslm_b_axles(n, d)[0]) == n
    with pytest.raises(ValueError, match="span = 5.0 m: Figure E.4 labels N and d at 1, 1.6"):
        hslm_b_of_span(5.0)


def test_hslm_b_at_resonance_on_a_short_span_against_a_modal_solution():
    """HSLM-B of a 5.5 m span (Figure E.4: ten forces every 2.5 m) at v = n0 d, the first resonance
    of its spacing: the midspan deflection against the beam's own modes, to 1 %."""
    from trainbridge.models.eurocode.hslm import hslm_b_axles, hslm_b_of_span

    L, EI, m = 5.5, 4.0e9, 8000.0
    s = simple_beam(L, 20, EI, 1.0, 1.0e3, m)
    b = linearise(s, None, Damping(ratios=(0.02, 0.02)))
    n0 = (np.pi / L) ** 2 * np.sqrt(EI / m) / (2 * np.pi)  # 36.7 Hz
    N, d = hslm_b_of_span(L)
    v = n0 * d
    assert 80.0 < v < 100.0  # 330 km/h
    h = solve_coupled(b, train_from_vehicles([hslm_vehicle("hslm_b", hslm_b=(N, d))]),
                      make_irregularity({"kind": "none"}, 0, L), Passage(v),
                      section_responses(s.section("mid"), ("deflection",)), CoupledOptions(dt=2e-4))
    offsets, P = hslm_b_axles(N, d)
    mid = _modal_midspan(offsets, P, v, L, EI, m, 0.02, h.t)
    peak = np.abs(mid).max()
    assert peak > 1.5 * np.abs(mid[h.t < offsets[1] / v]).max()  # the forces build the response up
    assert np.abs(h.responses[:, 0]).max() == pytest.approx(peak, rel=1e-2)
    np.testing.assert_allclose(h.responses[:, 0], mid, atol=1e-2 * peak)


def test_hslm_b_in_a_scenario_and_a_study(tmp_path):
    import csv

    from trainbridge.orchestrator import scenario as sc
    from trainbridge.orchestrator.cli import main

    beam = {"preset": "simple_beam", "span": 5.5, "elements": 10, "E": 3.0e10, "I": 0.15, "mass_per_length": 8000.0}
    got = sc.validate({"bridge": beam, "train": {"preset": "hslm_b", "speed_kmh": 200.0}})
    assert got["train"]["hslm_b"] == {"n": 10, "d": 2.5}  # Figure E.4 at 5.5 m
    given = sc.validate({"bridge": beam, "train": {"preset": "hslm_b", "speed_kmh": 200.0, "hslm_b": {"n": 12, "d": 3.0}}})
    assert given["train"]["hslm_b"] == {"n": 12, "d": 3.0}
    with pytest.raises(sc.ScenarioError, match="train.hslm_b.*Figure E.4 labels N and d"):
        sc.validate({"bridge": {**beam, "span": 5.0}, "train": {"preset": "hslm_b", "speed_kmh": 200.0}})
    path = tmp_path / "b.toml"
    path.write_text('[bridge]\npreset = "simple_beam"\nspan = 5.5\nelements = 10\nE = 3.0e10\nI = 0.15\n'
                    'mass_per_length = 8000.0\n[solver]\ndt = 0.001\n[study]\nstatic_step = 0.1\n'
                    '[[study.groups]]\nname = "HSLM"\nspeeds_kmh = [150.0, 300.0]\ntrains = ["hslm_a1", "hslm_b"]\n')
    out = tmp_path / "o"
    assert main(["study", str(path), "--workers", "1", "--out", str(out)]) == 0
    with open(out / "impact_factors.csv", newline="") as f:
        assert {r["train"] for r in csv.DictReader(f)} == {"hslm_a1", "hslm_b"}
    assert "Trains: hslm_a1, hslm_b;" in (out / "hslm_envelope.md").read_text()


def test_hslm_names_and_bad_input_are_stated_in_full():
    """The names a report shows (HSLM-A7, HSLM-B) and every refusal, whole."""
    from trainbridge.models.eurocode.hslm import hslm_number

    assert hslm_vehicle("hslm_a7").name == "HSLM-A7"
    assert hslm_vehicle("hslm_b", hslm_b=(10, 3.0)).name == "HSLM-B"
    assert hslm_number("hslm_a10") == 10
    every = "hslm_a1, hslm_a2, hslm_a3, hslm_a4, hslm_a5, hslm_a6, hslm_a7, hslm_a8, hslm_a9, hslm_a10, hslm_b"
    for preset in ("hslm_b", "hslm_a11"):  # HSLM-B has no number in Table E.1
        with pytest.raises(ValueError, match=f"^preset = '{preset}': expected one of {every}$"):
            hslm_number(preset)
    with pytest.raises(ValueError, match="^model = 'car_10dof': expected one of moving_force, moving_mass "
                                         "for an HSLM train$"):
        hslm_vehicle("hslm_a1", "car_10dof")
    with pytest.raises(ValueError, match=r"^HSLM-B needs its N and d \(Figure E.4\): hslm_b = \(n, d\)$"):
        hslm_vehicle("hslm_b")
    with pytest.raises(ValueError, match=r"give them for this span \(\[train\] hslm_b = \{ n = \.\.\., d = \.\.\. \}\)$"):
        from trainbridge.models.eurocode.hslm import hslm_b_of_span

        hslm_b_of_span(5.0)
