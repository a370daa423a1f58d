"""Identification of the plant from engine runs (maglev.sysid): a plant with k, R, L1 (and the data's position
offset delta) 20 % off Table 1, run by the spec sheet's controller (pinned, as a student's run is), with seeded
sensor noise in the loop and the same noise on the recorded signals, on three seeds.

The static law recovers k and delta within 2 %, the held-sphere step R and L within 2 %, the closed-loop
grey-box fit k and L1 within 5 %; the ARX fit's one-step NRMSE is reported (and its closed-loop bias seen)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import maglev
from maglev import sysid
from maglev.cli import main, write_csv
from maglev.config import load_config, with_overrides
from maglev.plant import PabstParams

pytestmark = pytest.mark.slow  # ~12 s of calls: three grey-box fits of 6-10 simulations each, and the CLI's

NOISE_X, NOISE_I = 1e-7, 1e-4  # [m], [A]; the thesis's PID saturates and hits the coil with 10 um on x
DELTA = 1e-3  #: [m] the data's position offset: x_data = x - delta (the engine's own x has none)
#: (seed, factor of k, of R, of L1, of delta): each parameter 20 % off Table 1, in both directions
CASES = [(1, 1.2, 0.8, 1.2, 1.2), (2, 0.8, 1.2, 0.8, 0.8), (3, 1.2, 1.2, 0.8, 0.8)]
NOM = load_config("pabst-pid")
PIN = sysid.controller_overrides(NOM)


def _true(case):
    _, fk, fr, fl, fd = case
    return {"plant.k": NOM.plant.k * fk, "plant.R": NOM.plant.R * fr, "plant.L1": NOM.plant.L1 * fl}, DELTA * fd


def _measured(res, seed, delta=0.0):
    """The recorded signals as sensors give them: x - delta and i, with the loop's noise levels."""
    rng = np.random.default_rng(1000 + seed)
    n = len(res.signals["t"])
    out = dict(res.signals)
    out["x"] = res.signals["x"] - delta + NOISE_X * rng.standard_normal(n)
    out["i"] = res.signals["i"] + NOISE_I * rng.standard_normal(n)
    return out


def _noise(seed):
    return {"disturbance.noise_x": NOISE_X, "disturbance.noise_i": NOISE_I, "disturbance.seed": seed}


STAIRCASE = {"reference.kind": "staircase", "reference.mean": 0.009, "reference.amplitude": 0.002,
             "reference.frequency": 1.0, "reference.step_time": 0.5, "reference.stairs": 5, "initial.x": "reference"}


def _prbs(mean, seed):
    return {"reference.kind": "constant", "reference.mean": mean, "initial.x": mean, "excitation.kind": "prbs",
            "excitation.amplitude": 5.0, "excitation.prbs_bit_samples": 4, "excitation.seed": seed, **_noise(seed)}


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"seed{c[0]}")
def test_static_law_from_a_staircase_recovers_k_and_delta_within_2_percent(case):
    plant, delta = _true(case)
    cfg = with_overrides(NOM, {**PIN, **plant, **STAIRCASE, **_noise(case[0])})
    res = maglev.simulate(cfg, duration=5.5)
    d = _measured(res, case[0], delta)
    x0, i0 = sysid.staircase_equilibria(d["t"], d["x"], d["i"], d["x_ref"])
    assert len(x0) == 6
    p = PabstParams()  # the spec sheet's m, g and buoyancy: the student weighs the sphere, not the coil
    fit = sysid.static_fit(x0, i0, m=p.m, g=p.g, f_e=p.f_e)
    assert fit.k == pytest.approx(plant["plant.k"], rel=0.02)
    assert fit.delta == pytest.approx(delta, rel=0.02)
    print(f"seed {case[0]}: k {fit.k / plant['plant.k'] - 1:+.3%} CI95 {fit.k_ci[0]:.5g}..{fit.k_ci[1]:.5g},"
          f" delta {fit.delta / delta - 1:+.3%} CI95 {fit.delta_ci[0]:.4g}..{fit.delta_ci[1]:.4g}, R^2 {fit.r2:.8f}")
    assert fit.k_ci[0] < fit.k < fit.k_ci[1] and fit.k_ci[1] - fit.k_ci[0] < 0.01 * fit.k
    assert fit.r2 > 0.9999


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"seed{c[0]}")
def test_held_sphere_voltage_step_recovers_R_and_L_within_2_percent(case):
    plant, _ = _true(case)
    x_h = 0.02
    cfg = with_overrides(NOM, {**PIN, **plant, **_noise(case[0]), "excitation.kind": "step", "excitation.held": True,
                               "excitation.held_x": x_h, "excitation.amplitude": 5.0, "excitation.start": 0.05})
    d = _measured(maglev.simulate(cfg, duration=1.0), case[0])
    fit = sysid.electrical_fit(d["t"], d["v"], d["i"], x_held=x_h, k=plant["plant.k"])
    L_true = plant["plant.L1"] + 2 * plant["plant.k"] / x_h
    print(f"seed {case[0]}: R {fit.R / plant['plant.R'] - 1:+.3%}, L {fit.L / L_true - 1:+.3%},"
          f" L1 {fit.L1 / plant['plant.L1'] - 1:+.3%}, tau {fit.tau * 1e3:.2f} ms")
    assert fit.R == pytest.approx(plant["plant.R"], rel=0.02)
    assert fit.L == pytest.approx(L_true, rel=0.02)
    assert fit.L1 == pytest.approx(plant["plant.L1"], rel=0.02)
    assert fit.R_ci[0] < fit.R < fit.R_ci[1] and fit.nrmse < 0.01


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"seed{c[0]}")
def test_arx_on_closed_loop_prbs_reports_its_one_step_nrmse(case, record_property):
    plant, _ = _true(case)
    cfg = with_overrides(NOM, {**PIN, **plant, **_prbs(0.02, case[0])})
    d = sysid.on_controller_grid(_measured(maglev.simulate(cfg, duration=2.0), case[0]), cfg.sampling.f0)
    fit = sysid.arx_fit(d["x"] - d["x"].mean(), d["v"] - d["v"].mean(), na=3, nb=3, nk=1, dt=1 / cfg.sampling.f0)
    record_property("arx_one_step_nrmse", fit.nrmse)
    print(f"seed {case[0]}: ARX(3,3,1) one-step NRMSE {fit.nrmse:.4g} ({fit.fit_percent:.2f} %), poles |z| "
          f"{np.round(np.abs(fit.poles()), 4)}")
    assert 0 < fit.nrmse < 0.05  # a fast-sampled one-step prediction is good ...
    # ... and yet the model is the closed loop's, not the plant's: no pole outside the unit circle where the
    # plant has sqrt(2 g / x0) = 31 1/s (z = 1.016): the bias the docstring warns of
    assert np.max(np.abs(fit.poles())) < 1.0
    assert fit.tf().dt == 1 / cfg.sampling.f0


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"seed{c[0]}")
def test_greybox_closed_loop_fit_recovers_k_and_L1_within_5_percent_and_validates_at_another_setpoint(case):
    plant, _ = _true(case)
    seed = case[0]
    d = _measured(maglev.simulate(with_overrides(NOM, {**PIN, **plant, **_prbs(0.02, seed)}), duration=1.5), seed)
    # what the student knows: the spec sheet, the controller that ran, R from the held-sphere experiment
    known = with_overrides(NOM, {**PIN, **_prbs(0.02, seed), "plant.R": plant["plant.R"]})
    fit = sysid.greybox_fit(known, d, t_from=0.1)
    assert fit.params["k"] == pytest.approx(plant["plant.k"], rel=0.05)
    assert fit.params["L1"] == pytest.approx(plant["plant.L1"], rel=0.05)
    assert abs(fit.params["delta"]) < 1e-5  # the engine's x is the force law's: no offset to find
    # a fresh run at 15 mm, another seed
    vseed = seed + 10
    fresh = maglev.simulate(with_overrides(NOM, {**PIN, **plant, **_prbs(0.015, vseed)}), duration=1.5)
    dv = _measured(fresh, vseed)
    val = sysid.validate(with_overrides(NOM, {**PIN, **_prbs(0.015, vseed), "plant.R": plant["plant.R"]}), dv,
                         fit.params, t_from=0.1, true_plant=PabstParams.from_config(fresh.config.plant))
    print(f"seed {seed}: k {fit.params['k'] / plant['plant.k'] - 1:+.2%}, L1 {fit.params['L1'] / plant['plant.L1'] - 1:+.2%}"
          f" ({fit.nfev} runs); validation at 15 mm: fit x {val.fit_percent['x']:.1f} %, i {val.fit_percent['i']:.1f} %;"
          f" r_eu outside x {val.whiteness['x'].outside_eu:.2f}; r_ee outside x {val.whiteness['x'].outside_ee:.2f};"
          f" pole {val.pole_identified:.3f} (true {val.pole_true:.3f}, sqrt(2 g/x0) {val.pole_theory:.3f}) 1/s")
    assert val.fit_percent["x"] > 90.0
    # the residual is coloured (the loop filters the sensor noise it feeds back: not white, and the sim has none),
    # but nothing of the input is left in it
    assert val.whiteness["x"].outside_eu < 0.1
    assert val.pole_identified == pytest.approx(val.pole_true, rel=0.01)
    assert val.pole_identified == pytest.approx(val.pole_theory, rel=0.01)
    assert val.pole_theory == pytest.approx(math.sqrt(2 * (9.81 - PabstParams().f_e / PabstParams().m) / val.x_e))


def test_greybox_finds_the_position_offset_of_the_data():
    plant, delta = _true(CASES[0])
    d = _measured(maglev.simulate(with_overrides(NOM, {**PIN, **plant, **_prbs(0.02, 4)}), duration=1.0), 4, delta)
    known = with_overrides(NOM, {**PIN, **_prbs(0.02, 4), "plant.R": plant["plant.R"]})
    fit = sysid.greybox_fit(known, d, t_from=0.1)
    assert fit.params["delta"] == pytest.approx(delta, rel=0.02)
    assert fit.params["k"] == pytest.approx(plant["plant.k"], rel=0.05)


def test_static_fit_line_and_intervals_on_exact_data():
    p = PabstParams()
    x0 = np.linspace(0.008, 0.02, 5)
    i0 = math.sqrt(p.m * p.g / p.k) * (x0 + 0.5e-3)
    fit = sysid.static_fit(x0, i0, m=p.m, g=p.g)
    assert fit.k == pytest.approx(p.k, rel=1e-12) and fit.delta == pytest.approx(0.5e-3, rel=1e-9)
    assert fit.r2 == pytest.approx(1.0)
    with pytest.raises(sysid.SysidError):
        sysid.static_fit([0.01, 0.01, 0.01], [1.0, 1.0, 1.0], m=p.m)


def test_first_order_response_is_the_exact_zoh_recursion():
    v = np.r_[np.zeros(3), 5.0 * np.ones(6), -2.0 * np.ones(4)]
    R, L, T, i0 = 0.5, 0.06, 1e-3, 0.2
    a = math.exp(-T * R / L)
    ref = [i0]
    for vn in v[:-1]:
        ref.append(a * ref[-1] + (1 - a) * vn / R)  # i[n+1] from i[n] and the v held over [n T, (n+1) T)
    assert np.allclose(sysid.first_order_response(v, i0, R, L, T), ref, rtol=1e-13, atol=0)


def test_residual_tests_pass_white_noise_and_catch_a_leftover_input():
    rng = np.random.default_rng(0)
    u = rng.standard_normal(4000)
    w = sysid.residual_tests(rng.standard_normal(4000), u)
    assert w.outside_ee < 0.1 and w.outside_eu < 0.1
    e = np.convolve(u, [0.0, 0.0, 1.0], mode="same") + 0.1 * rng.standard_normal(4000)
    assert sysid.residual_tests(e, u).outside_eu > 0


def _csv(tmp_path, res, name="run.csv", lang="en"):
    path = tmp_path / name
    with open(path, "w", newline="") as fh:
        write_csv(res, fh)
    if lang == "pt":  # the live lab's pt-BR export: BOM, comments, ';' and decimal comma
        text = path.read_text()
        lines = text.splitlines()
        body = [lines[0].replace(",", ";")] + [ln.replace(",", ";").replace(".", ",") for ln in lines[1:]]
        path.write_text("\ufeff# Maglev Lab\n# experimento\n" + "\n".join(body) + "\n", encoding="utf-8")
    return path


def test_read_csv_reads_the_english_and_the_portuguese_export(tmp_path):
    res = maglev.simulate("pabst-pid", duration=0.02)
    for lang in ("en", "pt"):
        d = sysid.read_csv(_csv(tmp_path, res, f"r-{lang}.csv", lang))
        assert set(d) == set(res.signals)
        assert np.allclose(d["x"], res.signals["x"], rtol=1e-9)


def test_cli_identify_static_and_electrical(tmp_path, capsys):
    plant = {"plant.k": NOM.plant.k * 1.2, "plant.R": NOM.plant.R * 0.8}
    res = maglev.simulate(with_overrides(NOM, {**PIN, **plant, **STAIRCASE}), duration=5.5)
    assert main(["identify", str(_csv(tmp_path, res, "stairs.csv")), "--model", "static", "--json"]) == 0
    import json

    out = json.loads(capsys.readouterr().out)
    assert out["k"] == pytest.approx(plant["plant.k"], rel=1e-3) and abs(out["delta"]) < 1e-6
    held = maglev.simulate(with_overrides(NOM, {**plant, "excitation.kind": "step", "excitation.held": True,
                                                "excitation.amplitude": 5.0, "excitation.start": 0.05}), duration=1.0)
    assert main(["identify", str(_csv(tmp_path, held, "held.csv", "pt")), "--model", "electrical",
                 "--set", "excitation.held_x=0.02"]) == 0
    text = capsys.readouterr().out
    assert "R = 0.4" in text and "L1 = " in text


def test_cli_identify_arx_and_greybox(tmp_path, capsys):
    plant = {"plant.k": NOM.plant.k * 0.8, "plant.L1": NOM.plant.L1 * 1.2}
    exp = {"reference.kind": "constant", "reference.mean": 0.02, "initial.x": 0.02, "excitation.kind": "prbs",
           "excitation.amplitude": 5.0, "excitation.prbs_bit_samples": 4}
    res = maglev.simulate(with_overrides(NOM, {**PIN, **plant, **exp}), duration=1.0)
    path = _csv(tmp_path, res, "prbs.csv")
    assert main(["identify", str(path), "--model", "arx", "--preset", "pabst-pid"]) == 0
    assert "one-step NRMSE" in capsys.readouterr().out
    fresh = maglev.simulate(with_overrides(NOM, {**PIN, **plant, **exp, "reference.mean": 0.015, "initial.x": 0.015}),
                            duration=1.0)
    fresh_path = _csv(tmp_path, fresh, "fresh.csv")
    sets = sum((["--set", f"{k}={v}"] for k, v in exp.items()), [])
    assert main(["identify", str(path), "--model", "greybox", "--preset", "pabst-pid", "--json", *sets,
                 "--validate", str(fresh_path), "--validate-set", "reference.mean=0.015",
                 "--validate-set", "initial.x=0.015"]) == 0
    import json

    out = json.loads(capsys.readouterr().out)
    assert out["params"]["k"] == pytest.approx(plant["plant.k"], rel=0.05)
    assert out["params"]["L1"] == pytest.approx(plant["plant.L1"], rel=0.05)
    val = out["validation"]
    assert val["fit_percent"]["x"] > 90 and val["x_e"] == pytest.approx(0.015, abs=1e-4)
    assert val["unstable_pole"] == pytest.approx(val["pole_theory"], rel=0.01)


@pytest.mark.parametrize("argv, words", [
    (["identify", "/nonexistent.csv", "--model", "static"], "cannot be read"),
    (["identify", "{bad}", "--model", "arx"], "no header"),
])
def test_cli_identify_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, words):
    argv = [a.replace("{bad}", str(tmp_path / "bad.csv")) for a in argv]
    (tmp_path / "bad.csv").write_text("just one line\n")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err


def test_cli_identify_names_a_missing_column(tmp_path, capsys):
    (tmp_path / "few.csv").write_text("t [s],x [m]\n0,0.02\n0.0001,0.02\n")
    assert main(["identify", str(tmp_path / "few.csv"), "--model", "electrical"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "'v'" in err
