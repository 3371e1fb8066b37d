"""Tuning the digital corrected law for an identified stage (issue 19): the written rule,
its agreement with docs/digital.md section 4 for set 1, the tuned loop on the true stage,
the CLI path from a stage file to a scenario file, and the Ms regression of
analysis.loop with modes and creep."""

import math

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import analysis, digital, tuning
from piezoloop.params import PiezoloopError, plant_from_set

from cli_helpers import assert_one_error_line, call

SET1 = plant_from_set(1)
R = digital.REALISTIC


def dense_ms(a, Ts, n=50_000):
    """max |S| on a dense log grid by python-control's own frequency response (point by
    point, 70 µs a point: 50 000 points, 5 000 a decade, find the three loops' peaks below
    to 7e-5 relative of 200 000's)."""
    w = np.geomspace(2 * math.pi * 1e-6, math.pi / Ts, n)
    return float(np.max(np.abs(1.0 / (1.0 + np.asarray(a.L(np.exp(1j * w * Ts))).ravel()))))


@pytest.mark.parametrize("Ts, creep", [(5e-5, ((0.03, 2.0),)), (5e-5, ((0.03, 10.0),)),
                                       (1e-4, ((0.05, 0.5),))])
def test_loop_ms_with_modes_and_creep_is_the_peak_of_the_sensitivity(Ts, creep):
    """Regression: python-control's margins grid, misled by creep's slow pole, gave Ms 184
    and 32 for the first two (loops peaking at 1.18); the 500 Hz mode case gave 2.46 for 2.15."""
    modes = ((1000.0, 0.02), (3000.0, 0.04)) if Ts == 5e-5 else ((500.0, 0.01),)
    a = analysis.loop(SET1, None, Ts, 1, modes, creep=creep)
    ref = dense_ms(a, Ts)
    assert a.peak_sensitivity >= ref - 1e-9
    assert a.peak_sensitivity == pytest.approx(ref, rel=2e-3)


def _radius(P, K, k):
    """Spectral radius of the sampled closed loop with the plant's gain times k."""
    import control

    return float(np.max(np.abs(control.feedback(P * k, K, sign=1).poles())))


def _check_margins(a, m, Ts):
    """The dense margins of ``m`` against two other paths: the closed loop's poles at the
    gain margin (stable 0.1 % below it, unstable 0.1 % above) and python-control's own
    evaluation of L at the gain and phase crossings."""
    assert math.isfinite(m["gain_margin"]) and m["gain_margin"] > 1.0
    assert _radius(a.P, a.K, m["gain_margin"] * 0.999) < 1.0
    assert _radius(a.P, a.K, m["gain_margin"] * 1.001) > 1.0
    assert m["gain_margin_low"] == 0.0 and _radius(a.P, a.K, 1e-3) < 1.0
    Lc = complex(np.asarray(a.L(np.exp(2j * math.pi * m["crossover_hz"] * Ts))).ravel()[0])
    assert abs(Lc) == pytest.approx(1.0, abs=1e-6)
    assert m["phase_margin_deg"] == pytest.approx(180.0 - math.degrees(abs(np.angle(Lc))),
                                                  abs=1e-6)
    Lp = complex(np.asarray(a.L(np.exp(2j * math.pi * m["phase_crossover_hz"] * Ts))).ravel()[0])
    assert Lp.real < 0 and abs(Lp.imag) < 1e-6 * abs(Lp)
    assert 1.0 / abs(Lp) == pytest.approx(m["gain_margin"], rel=1e-6)


def test_loop_margins_of_the_tuned_loop_agree_with_its_closed_loop_poles():
    """Regression: python-control's stability_margins gave GM 0.29 for this loop (set 1,
    realistic modes and creep, 10 kHz, the rule's p = 855.5), whose closed loop is stable
    from 0.001 to 22 times its gain."""
    a = analysis.loop(SET1, tuning.gains_for(855.5), 1e-4, 1, R["modes"], creep=R["creep"])
    m = analysis.loop_margins(a.L, 1e-4, a.poles, factors=(a.K, a.P))
    assert m["gain_margin"] == a.gain_margin and a.gain_margin > 10.0
    _check_margins(a, m, 1e-4)
    # L's own realisation in one solve, against its factors one by one (what loop uses)
    whole = analysis.loop_margins(a.L, 1e-4, a.poles)
    for key in ("gain_margin", "phase_margin_deg", "crossover_hz", "phase_crossover_hz"):
        assert whole[key] == pytest.approx(m[key], rel=1e-9)
    assert analysis.peak_sensitivity(a.L, 1e-4, a.poles) == pytest.approx(a.peak_sensitivity,
                                                                            rel=1e-9)


def test_baseline_tunings_report_the_margins_of_their_loops():
    """Each baseline's tuning for the stage, with GM / PM / Ms of its loop from the same
    dense analysis as the corrected law's, checked against the closed loop's poles."""
    from piezoloop import baselines as B

    base = tuning.baseline_tunings(SET1, 1e-4, 1, R["modes"], R["creep"])
    assert set(base) == set(tuning.BASELINE_KINDS)
    for kind, entry in base.items():
        t, m = entry["tuning"], entry["margins"]
        assert t.crossover_hz == B.DESIGNED_CROSSOVER_HZ[(kind, 1)]
        a = B.loop_analysis(t, SET1, delay_samples=1, modes=R["modes"], creep=R["creep"])
        assert m["stable"] and m["peak_sensitivity"] == a.peak_sensitivity
        assert m["peak_sensitivity"] == pytest.approx(dense_ms(a, 1e-4, n=50_000), rel=2e-3)
        assert m["peak_sensitivity"] <= B.MS_TARGET + 1e-3
        _check_margins(a, m, 1e-4)


def test_gains_for_passes_through_digital_gains():
    g = tuning.gains_for(750.0)
    D = digital.DIGITAL_GAINS
    assert (g.kappa_1, g.kappa_I, g.lambda_, g.theta) == pytest.approx(
        (D.kappa_1, D.kappa_I, D.lambda_, D.theta))


@pytest.fixture(scope="module")
def set1_tuning():
    return tuning.tune({"params": SET1, "modes": R["modes"], "creep": R["creep"]},
                       sample_time=1e-4, delay_samples=1, sensor=R["sensor"],
                       amplifier=R["amplifier"], uncertainty=0.2)


def test_set1_tuning_meets_the_rule_and_is_near_digital_gains(set1_tuning):
    tu = set1_tuning
    m = tu.margins
    assert m["worst_corner_peak_sensitivity"] <= tuning.MS_MAX
    # the largest such p, to the bisection's resolution: 4 % more fails on some corner
    plants = digital.corner_plants(SET1, 0.2)
    above = tuning.worst_peak_sensitivity(SET1, tuning.gains_for(1.04 * tu.p), 1e-4, 1,
                                          R["modes"], R["creep"], plants)
    assert above > tuning.MS_MAX
    # docs/digital.md section 4 chose p = 750 by hand (Ms 1.33 there): within 25 %
    assert 750.0 <= tu.p <= 1.25 * 750.0
    assert m["stable"] and m["phase_margin_deg"] > 45.0


def test_tuned_loop_on_the_true_stage_meets_the_targets(set1_tuning):
    """The identified-stage path in miniature: model = the truth +0.1 % (the identification's
    error is 1e-4), the true stage with the realistic sensor and amplifier, at 10 kHz."""
    tu = set1_tuning
    model = SET1._replace(d_p=SET1.d_p * 1.001, A_bw=SET1.A_bw * 0.999)
    r = pl.simulate(params=SET1, model=model, modes=R["modes"], creep=R["creep"],
                    sample_time=1e-4, delay_samples=1, sensor=R["sensor"],
                    amplifier=R["amplifier"], gains=tu.gains, t_end=10.0)
    assert r.metrics["max_abs_error_um"] < 0.02
    assert r.metrics["rms_error_um"] < 0.003


def test_tune_refuses_a_prandtl_ishlinskii_stage():
    from piezoloop.models import PrandtlIshlinskii

    pi = PrandtlIshlinskii((0.0, 50.0), (0.7, 0.3), 1e-3)
    with pytest.raises(PiezoloopError, match="Bouc-Wen"):
        tuning.tune({"params": pi, "modes": (), "creep": ()})


def test_cli_tune_writes_a_scenario_that_simulate_runs(tmp_path, capsys, set1_tuning):
    from piezoloop.io import save_toml
    from piezoloop.scenario import load_scenario

    stage = tmp_path / "stage.toml"
    save_toml({"plant": {"kind": "bouc-wen", **SET1._asdict()},
               "stage": {"modes": [list(m) for m in R["modes"]],
                         "creep": [list(c) for c in R["creep"]]}}, stage)
    run = tmp_path / "run.toml"
    rc, out, err = call(capsys, "tune", stage, "--sample-time", "1e-4", "--out", run,
                        "--t-end", "3", "--baselines")
    assert rc == 0, err
    lines = [ln for ln in out.splitlines() if ln.startswith("baseline ")]
    assert [ln.split()[1] for ln in lines] == list(tuning.BASELINE_KINDS)
    assert all("gain margin" in ln and "phase margin" in ln for ln in lines)
    kw = load_scenario(run).simulate_kwargs()
    assert kw["gains"].kappa_1 == pytest.approx(set1_tuning.gains.kappa_1, rel=1e-9)
    assert kw["sample_time"] == 1e-4
    rc, out, err = call(capsys, "simulate", "--scenario", run)
    assert rc == 0, err
    # bad input: one error line, nothing overwritten
    before = run.read_bytes()
    assert_one_error_line(*call(capsys, "tune", stage, "--sample-time", "1e-4", "--out", run))
    assert run.read_bytes() == before
    missing = tmp_path / "nostage.toml"
    missing.write_text("d_p = 1.0\n")
    line = assert_one_error_line(*call(capsys, "tune", missing, "--sample-time", "1e-4",
                                       "--out", tmp_path / "x.toml"))
    assert "no [plant] table" in line
