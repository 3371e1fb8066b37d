"""The hand as it is built (issue 21): wrong models, no false contact, limits reported,
force profiles, pushes, calibration. No timings here (``benchmarks/hand_cases.py``)."""

import dataclasses
import json
import math

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import hand as H

from cli_helpers import assert_one_error_line, call

K0 = H.K_OB_DEFAULT


def _with_d_p(factor, finger=0):
    true = list(H.default_fingers())
    true[finger] = true[finger]._replace(d_p=true[finger].d_p * factor)
    return true


@pytest.mark.parametrize("factor", [0.9, 1.2])
def test_the_issues_false_contact_case_detects_only_the_contact(factor):
    """Finger 0's true d_p 10 % below (20 % above) its model: before this change a
    false contact in free space at a few ms; now every finger is detected after its
    true contact and within 5 ms of it."""
    m = H.grasp(fingers=_with_d_p(factor), models=H.default_fingers()).metrics
    assert m["false_contact"] == [False, False, False]
    for c, d in zip(m["contact_time_s"], m["contact_detected_s"]):
        assert c > 0.03 and 0.0 <= d - c <= 5e-3
    assert m["targets"]["detected_within_5ms"] is True


@pytest.mark.parametrize("factor", [0.9, 1.2])
def test_a_model_that_missed_the_approach_is_reported(factor):
    """The issue's wrong finger: its model misses the free approach by far more than the
    force budget 2 % s_a_hat F_d (0.13 µm), so the metrics say its estimate rests on an
    extrapolation; the two exact fingers' deficits are noise."""
    m = H.grasp(fingers=_with_d_p(factor), models=H.default_fingers()).metrics
    assert m["model_consistent"] == [False, True, True]
    assert abs(m["approach_deficit_um"][0]) > 1.0
    assert all(abs(d) < 0.01 for d in m["approach_deficit_um"][1:])


@pytest.mark.parametrize("condition", [None, "realistic"])
def test_a_finger_touching_at_rest_is_detected_within_5ms(condition):
    """Gaps 0/30/40: finger 0 presses from the first sample, so its deficit grows with
    the motion like a gain error and the deficit fit absorbs it (detected after 57 ms,
    the object pushed 29 µm, 8 % force error before the envelope). Beyond what a 5 %
    model error can give at the current voltage (E1)-(E3), it is a contact within 5 ms,
    and the grasp meets its targets; the other fingers are detected at their own
    contacts, none falsely."""
    m = H.grasp(gaps_um=(0.0, 30.0, 40.0), condition=condition).metrics
    assert m["false_contact"] == [False, False, False]
    assert 0.0 <= m["detection_delay_s"][0] <= 5e-3
    assert m["targets"]["detected_within_5ms"] is True
    assert max(m["force_error_pct"]) <= 2.0
    assert m["targets"]["force_within_2pct"] is True
    assert m["object_displacement_um"] <= 1.0


def test_a_spread_stated_below_the_models_error_is_what_fools_the_envelope():
    """The issue's finger, d_p 10 % below its model: with the models' spread stated at
    the issue's 20 % (the default for given models) no false contact; stated as 0 %
    (exact models), the deficit the model error leaves is 'beyond any model error' and
    the envelope confirms a false contact in free space."""
    true = _with_d_p(0.9)
    ok = H.grasp(fingers=true, models=H.default_fingers(), t_end=0.3, release_s=0.25)
    assert ok.settings["model_spread"] == H.MODEL_SPREAD_GIVEN
    assert ok.metrics["false_contact"] == [False, False, False]
    bad = H.grasp(fingers=true, models=H.default_fingers(), model_spread=0.0, t_end=0.3,
                  release_s=0.25)
    assert bad.metrics["false_contact"][0] is True


@pytest.mark.parametrize("compiled", [True, False])
def test_deficit_envelope_bounds_every_stage_in_the_box_and_is_reached(compiled):
    """(E1) at rest of the lag (x_m_dot = 0): for seeded stages drawn in model * [1 - s,
    1 + s], the static deficit static_elongation(model) - static_elongation(true) on the
    rising branch never exceeds the envelope, and the corner (d_p low, A_bw high,
    B_bw and G_bw low) reaches it. The lag term: a stage of tau (1 + s) after a ramp
    of x_m_dot lags by at most s tau x_m_dot."""
    from piezoloop import _hand_kernels as HK
    env = HK.deficit_envelope if compiled else HK.deficit_envelope.py_func
    model = H.default_fingers()[1]
    s = 0.2
    f = HK.Finger.make(model, model, 1.0, 0.0, 90.0, 500.0)
    rng = np.random.default_rng(11)
    draws = model.to_array() * rng.uniform(1 - s, 1 + s, size=(200, 5))
    for u in (0.5, 5.0, 30.0, 70.0):
        x_m = H.static_elongation(model, u)
        h_m = model.d_p * u - x_m
        E = env(u, h_m, 0.0, f, s)
        worst = max(x_m - H.static_elongation(pl.PlantParams(*d), u) for d in draws)
        corner = model._replace(d_p=model.d_p * (1 - s), A_bw=model.A_bw * (1 + s),
                                B_bw=model.B_bw * (1 - s), G_bw=model.G_bw * (1 - s))
        assert worst <= E
        assert x_m - H.static_elongation(corner, u) == pytest.approx(E, rel=1e-9)
    # the lag: tau' x' + x' = v on a ramp v = a t settles to x' = a (t - tau'), so the
    # deficit against the model's lag is (tau' - tau) a <= s tau x_m_dot
    a = 500.0
    assert env(0.0, 0.0, a, f, s) == pytest.approx(s * model.tau * a, rel=1e-12)


def test_force_interval_holds_the_true_force_on_seeded_draws():
    """Every finger's d_p, A_bw, B_bw, G_bw, tau within +-20 % of its nominal model, the
    compliance within +-10 %: the interval the readings alone give (8.3) holds the true
    force at every hold time of every run, so its bound is at least the true error;
    the compliance's spread widens it beyond the model's alone, which it cannot remove
    (8.1)."""
    t = H.monte_carlo(4, seed=5, finger_spread=0.2, compliance_spread=0.1, models="nominal",
                      interval=True, t_end=0.8, release_s=0.7, workers=1)
    assert t["force_inside_interval"].all()
    assert np.all(t["force_bound_pct"] >= t["force_error_at_interval_pct"])
    rho = t["assumed_compliance_um_per_mN"] / t["compliance_um_per_mN"]
    assert np.all(t["force_bound_pct"] >= 100.0 * np.abs(rho - 1.0) - 1e-9)
    assert np.all(t["force_half_width_pct"] > t["force_model_half_width_pct"] + 5.0)


def test_force_interval_collapses_to_the_deficit_on_exact_models():
    """With the models exact and both spreads 0, the interval is the deficit of the
    identification's stage (driven by the recorded voltages) over the compliance, plus
    and minus 3 sigma of the reading: it holds the simulation's own force, an
    independent path to it, and its width is the noise's alone."""
    r = H.grasp(t_end=0.8, release_s=0.7)
    fi = H.force_interval(r, model_spread=0.0, compliance_spread=0.0)
    noise = 3.0 * r.settings["noise_um"] / r.settings["actuator_compliance_um_per_mN"]
    assert np.all((fi.force >= fi.force_lo) & (fi.force <= fi.force_hi))
    np.testing.assert_allclose(fi.force_hi - fi.force_lo, 2.0 * noise, rtol=1e-6)
    with pytest.raises(pl.PiezoloopError, match="sampled=True"):
        H.force_interval(dataclasses.replace(r, settings={**r.settings, "sampled": True}))
    for bad, match in ((dict(compliance_spread=1.0), "compliance_spread"),
                       (dict(model_spread=-0.1), "model_spread"), (dict(sigmas=0.0), "sigmas"),
                       (dict(n_times=0), "n_times")):
        with pytest.raises(pl.PiezoloopError, match=match):
            H.force_interval(r, **bad)


def test_force_interval_holds_the_true_force_on_the_realistic_condition():
    """The issue's draws on the realistic 10 kHz condition (+-20 % models, +-10 %
    compliance, 10 nm noise, 16-bit ADC, creep and modes): the interval of the digital
    family (held levels, creep and modes exactly, the ADC's step in the noise terms,
    8.3) holds the true force at every hold time of every run, and its bound is at
    least the true error and the compliance's own share. Two workers run it at once:
    BLAS's thread count is back as it was after (the one-thread limit is reentrant)."""
    from threadpoolctl import threadpool_info

    def blas_threads():
        return [d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"]
    before = blas_threads()
    t = H.monte_carlo(3, seed=5, finger_spread=0.2, compliance_spread=0.1, models="nominal",
                      interval=True, condition="realistic", t_end=0.8, release_s=0.7,
                      workers=2)
    assert blas_threads() == before
    assert t["force_inside_interval"].all()
    assert np.all(t["force_bound_pct"] >= t["force_error_at_interval_pct"])
    rho = t["assumed_compliance_um_per_mN"] / t["compliance_um_per_mN"]
    assert np.all(t["force_bound_pct"] >= 100.0 * np.abs(rho - 1.0) - 1e-9)
    assert np.all(t["force_half_width_pct"] > t["force_model_half_width_pct"] + 5.0)


def test_digital_stage_family_is_the_realistic_plant():
    """Without noise and ADC, the digital family at the true factors, driven by the
    recorded held levels, reproduces every free-approach reading exactly and, with
    both spreads 0, the interval closes on the simulation's own force through the
    hold, creep and modes included: an independent path to the force. With the
    realistic sensor its width is the reading's bound alone, 2 (3 noise + q / 2) / s_a;
    refused with an amplifier bandwidth (not a held level)."""
    sens = pl.Sensor(noise_um=0.0, bits=None, range_um=(-100.0, 100.0))
    r = H.grasp(condition="realistic", t_end=0.8, release_s=0.7, sensor=sens)
    s = r.settings
    family = H._DigitalStageFamily(s)
    for i in range(3):
        md = s["models"][i]
        n = int(np.argmax(r.force[:, i] > 0.0))        # the free approach: no force yet
        x = family.elongation(np.ascontiguousarray(r.u[:, i]), md)(
            np.ones(4), md["B_bw"] / (md["B_bw"] + md["G_bw"]), n)
        np.testing.assert_allclose(x, r.y[:n, i], rtol=0.0, atol=1e-9)
        assert r.y[n - 1, i] > 0.9 * s["gaps_um"][i]      # the approach covers the gap
    fi = H.force_interval(r, model_spread=0.0, compliance_spread=0.0)
    np.testing.assert_allclose(fi.force_lo, fi.force, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(fi.force_hi, fi.force, rtol=0.0, atol=1e-9)
    r = H.grasp(condition="realistic", t_end=0.8, release_s=0.7)
    fi = H.force_interval(r, model_spread=0.0, compliance_spread=0.0)
    q = 200.0 / 2.0 ** 16
    e = (3.0 * r.settings["sensor"]["noise_um"] + 0.5 * q) / s["actuator_compliance_um_per_mN"]
    assert np.all((fi.force >= fi.force_lo) & (fi.force <= fi.force_hi))
    np.testing.assert_allclose(fi.force_hi - fi.force_lo, 2.0 * e, rtol=1e-6)
    amp = {**r.settings["amplifier"], "bandwidth_hz": 5000.0}
    with pytest.raises(pl.PiezoloopError, match="bandwidth"):
        H.force_interval(dataclasses.replace(r, settings={**r.settings, "amplifier": amp}))


def test_contact_statistic_is_standard_normal_in_free_motion():
    """Exact models, object out of reach: the deficit fit's statistic is the innovation
    over its own standard deviation, so on white sensor noise it has unit variance."""
    r = H.grasp(gaps_um=(200.0, 200.0, 200.0), t_end=0.3, release_s=0.25, noise_um=0.01)
    z = r.contact_statistic[r.t > 0.02]
    assert abs(z.mean()) < 0.1
    assert 0.85 < z.std() < 1.15
    assert not any(r.metrics["false_contact"])


def test_detection_statistics_on_seeded_draws():
    """Every finger's d_p, A_bw, B_bw, G_bw, tau within +-20 % of its (nominal) model,
    the compliance within +-10 %: no false contact, every contact within 5 ms, and the
    statistic stays below its threshold in free motion."""
    t = H.monte_carlo(8, seed=3, finger_spread=0.2, compliance_spread=0.1, models="nominal",
                      t_end=0.3, release_s=0.25, workers=1)
    assert not t["false_contact"].any()
    assert np.all(t["max_detection_delay_s"] >= 0.0)
    assert np.all(t["max_detection_delay_s"] <= 5e-3)
    assert np.all(t["max_free_statistic"] < 6.0)
    # the deficit never exceeds the model-error envelope by more than the noise's tail,
    # and its cumulative sum stays far below the limit that confirms a contact (E3)
    from piezoloop import _hand_kernels as HK
    assert np.all(t["max_free_excess"] < 6.0)
    assert np.all(t["max_free_cusum"] < 0.5 * HK.EXCESS_LIMIT)
    # the compliance draws: the assumed one fixed, the true one within +-10 %
    ratio = t["compliance_um_per_mN"] / t["assumed_compliance_um_per_mN"]
    assert np.all((ratio >= 0.9) & (ratio <= 1.1)) and ratio.std() > 0.01


def test_compliance_draws_leave_the_other_draws_of_a_seed_alone():
    a = H.monte_carlo(3, seed=4, t_end=0.05, release_s=0.04, workers=1)
    b = H.monte_carlo(3, seed=4, t_end=0.05, release_s=0.04, workers=1, compliance_spread=0.1)
    for name in ("object_stiffness_mN_per_um", "noise_seed", "f0_d_p", "f2_tau"):
        np.testing.assert_array_equal(a[name], b[name])
    assert np.all(a["compliance_um_per_mN"] == H.S_A_DEFAULT)
    assert not np.any(b["compliance_um_per_mN"] == H.S_A_DEFAULT)


def test_compliance_error_scales_the_force_by_the_ratio():
    """docs/hand.md 2.1: F = (s_a_hat / s_a) F_hat, so with exact models and a true
    compliance 10 % above the assumed one the held force is F_d / 1.1, within the
    estimator's own 2 %."""
    r = H.grasp(actuator_compliance_um_per_mN=1.43, assumed_compliance_um_per_mN=1.3)
    hold = (r.t > 0.5) & (r.t < 1.4)
    rho = 1.3 / 1.43
    assert np.abs(r.force[hold] / (rho * 5.0) - 1.0).max() < 0.02
    assert min(r.metrics["force_error_pct"]) > 100 * (1 - rho) - 2.0


def test_targets_not_evaluated_are_none_and_the_others_keep_their_values():
    """One finger out of reach: no grasp forms, so the force target is not evaluated
    (None), the object and peak targets keep their values."""
    m = H.grasp(gaps_um=(20.0, 30.0, 1e3), t_end=0.5, release_s=0.4).metrics
    t = m["targets"]
    assert t["force_within_2pct"] is None and t["detected_within_5ms"] is None
    assert t["peak_within_20pct"] is True and t["object_within_1um"] in (True, False)
    assert m["all_targets_met"] is (False if False in t.values() else None)


def test_a_grasp_the_sensor_cannot_measure_is_refused_before_the_run():
    with pytest.raises(pl.PiezoloopError, match="sensor's range"):
        H.grasp(condition="realistic", force_mN=20.0)
    m = H.grasp(condition="realistic", force_mN=20.0, gaps_um=(5.0, 5.0, 5.0)).metrics
    assert m["all_targets_met"] and all(m["force_estimate_valid"])
    assert m["sensor_clipped"] == [False, False, False]


def test_a_clipped_sensor_is_reported_and_invalidates_the_estimate():
    """A true object 3x softer than k_hat: the reach check passes, the finger at the
    40 µm gap presses its reading into the ADC's top; the metrics say so."""
    r = H.grasp(condition="realistic", object_stiffness_mN_per_um=K0 / 3,
                gaps_um=(40.0, 20.0, 30.0), force_mN=8.0)
    m = r.metrics
    top = r.settings["sensor"]["range_um"][1]
    for i in range(3):
        clipped = bool((r.y[:, i] >= top - 2 * 200 / 2**16).any())
        assert m["sensor_clipped"][i] == clipped
        assert m["force_estimate_valid"][i] == (not clipped)
    assert m["sensor_clipped"][0]
    assert m["amplifier_saturated_pct"][0] >= 0.0


@pytest.mark.parametrize("condition", [None, "realistic"])
def test_force_profile_ramp_is_tracked_within_2pct(condition):
    """A ramp 1 -> 10 mN over 0.5 s (smooth Steps) tracked within 2 % after its first 50 ms."""
    prof = pl.signals.Steps(times=(0.3,), levels=(10.0,), rise_time=0.5, initial=1.0)
    r = H.grasp(force_mN=prof, condition=condition)
    assert r.metrics["grasp_start_s"] < 0.3 - 0.1     # grasp formed before the ramp
    sel = (r.t >= 0.35) & (r.t <= 1.4)
    F_d = prof.evaluate(r.t[sel])[0]
    assert np.abs(r.force_cmd[sel] - F_d[:, None]).max() < 1e-9
    assert np.abs(r.force[sel] / F_d[:, None] - 1.0).max() < 0.02


def test_push_is_held_by_the_centring_loop_and_the_squeeze_force_holds():
    """2 mN along x for 0.2 s (50 ms edges), every press on the mean estimate: the
    object within 1 µm, the squeeze force within 5 %; the three forces balance the push."""
    push = pl.signals.Steps(times=(0.8, 1.0), levels=(2.0, 0.0), rise_time=0.05)
    r = H.grasp(push_mN=push, force_regulation="grasp")
    m = r.metrics
    sel = (r.t >= 0.75) & (r.t <= 1.3)
    assert np.hypot(*r.object_xy[sel].T).max() <= 1.0
    assert m["squeeze_force_error_pct"] <= 5.0
    k = int(np.searchsorted(r.t, 0.92))
    e = np.array([[math.cos(math.radians(a)), math.sin(math.radians(a))]
                  for a in H.ANGLES_DEG])
    net = -(r.force[k][:, None] * e).sum(axis=0) + np.array([2.0, 0.0])
    assert np.hypot(*net) < 0.05       # the massless object is in equilibrium
    # the same push with each finger on its own estimate moves the object more
    own = H.grasp(push_mN=push)
    assert np.hypot(*own.object_xy[sel].T).max() > 2.0


def test_push_metrics_score_each_finger_against_its_required_share():
    """Under a push the fingers must change by (2/3) P . e_i (docs/hand.md P1): the
    metrics score each finger against that share and the squeeze force against F_d,
    the 2 % target outside the push; a 1 ms step, which the grip cannot follow, fails
    the push target instead of hiding in a mean."""
    push = pl.signals.Steps(times=(0.8, 1.0), levels=(2.0, 0.0), rise_time=0.05)
    r = H.grasp(push_mN=push, force_regulation="grasp")
    m = r.metrics
    e = np.array([[math.cos(math.radians(a)), math.sin(math.radians(a))]
                  for a in H.ANGLES_DEG])
    # the largest required change: 2 mN along x, fingers at 210 and 330 deg
    assert m["push_required_change_pct"] == pytest.approx(
        100 * (2 / 3) * 2.0 * math.cos(math.radians(30)) / 5.0, rel=1e-9)
    # the share, computed here from the recorded forces and the push's own signal
    P = push.evaluate(r.t)[0]
    req = 5.0 + (2 / 3) * P[:, None] * e[:, 0][None, :]
    acting = np.abs(P) > 1e-12
    last = np.maximum.accumulate(np.where(acting, r.t, -np.inf))
    hold = r.t >= m["grasp_start_s"] + 0.1 + 0.2 - 1e-12
    win = hold & (r.t - last <= 0.2 + 1e-12) & (r.t <= 1.5)
    share = 100 * np.abs(r.force[win] / req[win] - 1).max(axis=0)
    assert np.allclose(m["push_force_error_pct"], share, rtol=1e-9)
    assert max(m["push_force_error_pct"]) <= 5.0 and m["squeeze_force_error_pct"] <= 5.0
    # against F_d alone the pushed fingers are far off: that is the push, not an error
    assert 100 * np.abs(r.force[win] / 5.0 - 1).max() > 15.0
    assert m["targets"]["push_force_within_5pct"] and m["targets"]["force_within_2pct"]
    assert m["targets"]["peak_within_20pct"] and m["all_targets_met"]
    step = H.grasp(push_mN=pl.signals.Steps(times=(0.8, 1.0), levels=(2.0, 0.0),
                                            rise_time=1e-3), force_regulation="grasp")
    assert step.metrics["targets"]["push_force_within_5pct"] is False
    assert not step.metrics["all_targets_met"]
    # no push: no push metric, no push target
    plain = H.grasp().metrics
    assert plain["push_force_error_pct"] is None
    assert "push_force_within_5pct" not in plain["targets"]


@pytest.mark.parametrize("condition", [None, "realistic"])
def test_force_loop_gain_follows_the_grasps_stiffness(condition):
    """An object 3x softer than assumed: the grasp's stiffness estimate (frozen at the
    ramp's end) recovers k_ob within 25 % and the force loop runs near K_F instead of
    K_F / 3, so the force has settled when the error window opens (docs/hand.md 3.3);
    the same grasp on k_hat throughout is slower and further off."""
    kw = dict(object_stiffness_mN_per_um=K0 / 3, gaps_um=(40, 20, 30), condition=condition)
    norm = H.grasp(**kw).metrics
    off = H.grasp(normalise_force_gain=False, **kw).metrics
    assert norm["stiffness_estimate_mN_per_um"] == pytest.approx(K0 / 3, rel=0.25)
    assert off["stiffness_estimate_mN_per_um"] is None
    assert max(norm["force_error_pct"]) <= 0.5
    assert max(off["force_error_pct"]) > 2 * max(norm["force_error_pct"])
    assert max(norm["settling_time_s"]) < max(off["settling_time_s"])


def test_stiffer_object_keeps_the_assumed_gain_bit_for_bit():
    """A stiffer object than assumed leaves the gain at k_hat (the estimate is clipped
    there): the grasp is the one without the normalisation, bit for bit."""
    kw = dict(object_stiffness_mN_per_um=3 * K0, gaps_um=(30, 40, 20))
    a = H.grasp(**kw)
    b = H.grasp(normalise_force_gain=False, **kw)
    assert a.metrics["stiffness_estimate_mN_per_um"] == pytest.approx(K0, rel=1e-12)
    assert np.array_equal(a.force, b.force)


def test_calibrate_recovers_the_fingers_and_the_compliance():
    """Fingers drawn +-20 % off set 1, compliance 8 % off: calibrate identifies each
    finger (10 nm noise) and the compliance against the reference spring; the grasp on
    those models holds the force within 1 %."""
    rng = np.random.default_rng(3)
    base = np.array(pl.TABLE_I[1])
    true = [pl.PlantParams(*(base * rng.uniform(0.8, 1.2, 5))) for _ in range(3)]
    s_a = 1.3 * 1.08
    cal = H.calibrate(true, actuator_compliance_um_per_mN=s_a, seed=1)
    for md, st in zip(cal.models, true):
        np.testing.assert_allclose(np.array(md), np.array(st), rtol=1e-2)
    assert cal.compliance_um_per_mN == pytest.approx(s_a, rel=1e-2)
    assert cal.experiment_s > 0 and cal.wall_s > 0
    m = H.grasp(fingers=true, models=cal, actuator_compliance_um_per_mN=s_a).metrics
    assert max(m["force_error_pct"]) <= 1.0 and m["all_targets_met"]
    # against the nominal models and the nominal compliance the same hand misses
    raw = H.grasp(fingers=true, models="nominal", actuator_compliance_um_per_mN=s_a).metrics
    assert max(raw["force_error_pct"]) > 2.0


def test_cli_models_push_and_profile(tmp_path, capsys):
    (tmp_path / "m.toml").write_text("d_p = 1.0773\nA_bw = 0.40648\nB_bw = 0.00833\n"
                                     "G_bw = 0.00833\n")
    (tmp_path / "p.toml").write_text('kind = "steps"\ntimes = [0.3]\nlevels = [8.0]\n'
                                     'rise_time = 0.3\ninitial = 2.0\n')
    m_file = str(tmp_path / "m.toml")
    rc, out, err = call(capsys, "hand", "--out", tmp_path / "o", "--models", m_file,
                        "--models", m_file, "--models", m_file, "--force-profile",
                        tmp_path / "p.toml", "--push", "1,1.2,0.1,30", "--regulation", "grasp")
    assert rc == 0, err
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["force_mN"] == 8.0 and "sensor_clipped" in m and "false_contact" in m
    summary = (tmp_path / "o" / "summary.md").read_text()
    assert "force estimate valid" in summary


def test_cli_sets_the_force_gain_normalisation_and_the_model_spread(tmp_path, capsys):
    """--no-normalise-force-gain keeps the assumed stiffness (no estimate is made) and
    --model-spread reaches the grasp; the scenario file sets the same keys, and the
    grasp's own defaults are what the CLI gives without them."""
    args = ("--scenario", tmp_path / "s.toml")
    (tmp_path / "s.toml").write_text("t_end = 0.5\nrelease_s = 0.4\n")
    rc, _, err = call(capsys, "hand", "--out", tmp_path / "a", *args)
    assert rc == 0, err
    a = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert a["stiffness_estimate_mN_per_um"] is not None
    rc, _, err = call(capsys, "hand", "--out", tmp_path / "b", *args,
                      "--no-normalise-force-gain", "--model-spread", "0.1")
    assert rc == 0, err
    b = json.loads((tmp_path / "b" / "metrics.json").read_text())
    assert b["stiffness_estimate_mN_per_um"] is None
    direct = H.grasp(t_end=0.5, release_s=0.4, normalise_force_gain=False,
                     model_spread=0.1).metrics
    assert b["force_error_pct"] == pytest.approx(direct["force_error_pct"], rel=1e-12)
    (tmp_path / "s2.toml").write_text("t_end = 0.5\nrelease_s = 0.4\n"
                                      "normalise_force_gain = false\nmodel_spread = 0.1\n")
    rc, _, err = call(capsys, "hand", "--out", tmp_path / "c", "--scenario", tmp_path / "s2.toml")
    assert rc == 0, err
    c = json.loads((tmp_path / "c" / "metrics.json").read_text())
    assert c["force_error_pct"] == b["force_error_pct"]


@pytest.mark.parametrize("argv, match", [
    (["--model-spread", "1.5"], "model_spread"),
    (["--model-spread", "x"], "--model-spread"),
    (["--scenario", "flag.toml"], "normalise_force_gain"),
    (["--models", "m.toml"], "three parameter files"),
    (["--push", "two"], "--push"),
    (["--push", "1,2,3,4,5"], "--push"),
    (["--force-profile", "missing.toml"], "not found"),
    (["--condition", "realistic", "--scenario", "s20.toml"], "sensor's range"),
])
def test_cli_bad_hand_options_are_one_error_line(tmp_path, capsys, monkeypatch, argv, match):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.toml").write_text("d_p = 1.0\nA_bw = 0.4\nB_bw = 0.008\nG_bw = 0.008\n")
    (tmp_path / "s20.toml").write_text("force_mN = 20.0\n")
    (tmp_path / "flag.toml").write_text('normalise_force_gain = "yes"\n')
    line = assert_one_error_line(*call(capsys, "hand", "--out", "o", *argv))
    assert match in line
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("bad, match", [
    (dict(force_mN=pl.signals.Steps(times=(0.1,), levels=(-1.0,), rise_time=0.1, initial=1.0)),
     "profile"),
    (dict(force_regulation="each"), "force_regulation"),
    (dict(calibrate="yes"), "calibrate"),
    (dict(assumed_compliance_um_per_mN=0.0), "assumed_compliance"),
    (dict(push_mN=1.0, push_duration_s=1e-4), "push_duration_s"),
    (dict(detection_sigmas=-1.0), "detection_sigmas"),
    (dict(model_spread=1.0), "model_spread"),
    (dict(model_spread=-0.1), "model_spread"),
    (dict(normalise_force_gain="no"), "normalise_force_gain"),
    (dict(adapt_stiffness=1), "adapt_stiffness"),
])
def test_bad_model_and_profile_input_raises(bad, match):
    with pytest.raises(pl.PiezoloopError, match=match):
        H.grasp(**bad)


def _hand(est, det):
    """A :class:`Hand` for the event tests: three fingers on the model (1, 0.4, 0.008,
    0.009, tau 1 ms), ramp 0.1 s, release at 1.5 s, the given estimator and detector."""
    from piezoloop import _hand_kernels as HK
    m = HK.LawModel(1.0, 0.4, 0.008, 0.009, -1e3, 1e3)
    f = HK.Finger(m, m, 0.0, 0.0, 1e-3, 0.0, 0.0, 0.0, 0.0)
    return HK.Hand((f, f, f), HK.HandGains(0.0, 0.0, 0.0, 0.0), HK.HandObject.make(1.0, 0.0, 1.3, 0.0, 1.0, 0.0), est,
                   HK.ForceLoop.make(0.0, 0.1, 1.5, 0.0, 0.0, 0.0, 0, 0.0, 0.0), det,
                   HK.Sampling(0, 0, 0.0), HK.Tracking.make(None), 0.0, 0.0)


def test_events_with_the_deficit_fit_compiled_equal_python():
    """_events (the Holt jump, the deficit fit's update and the detection), compiled and as
    py_func, from the same state of a real run's packs."""
    from piezoloop import _hand_kernels as HK
    rng = np.random.default_rng(7)
    r = H.grasp(t_end=0.01)
    hand = _hand(est=HK.Estimator.make(HK.EST_OBSERVER, 1, 0.27, 1.3, 1.0, 0, 0),
                 det=HK.Detection.make(0.02, 2, 0.05, 0.001, 0.005, 6.0, 0.0))
    z = rng.uniform(0, 20, HK.N_Z)
    dsc = H._new_dsc()
    dsc[:, HK.D_TH:HK.D_TH + HK.N_PHI] = rng.normal(0, 0.1, (3, HK.N_PHI))
    dsc[:, HK.D_COUNT] = [0, 1, 1]
    res = np.array([0.001, 0.5, 0.01])
    # finger 1: a converged fit (small P, theta 0) and a deficit of 1 µm: a contact
    o = HK.N_FS
    dsc[1, HK.D_TH:HK.D_TH + HK.N_PHI] = 0.0
    dsc[1, HK.D_P:HK.D_P + HK.N_PHI * HK.N_PHI] = np.eye(HK.N_PHI).ravel() * 1e-6
    z[o + HK.S_X_M] = z[o + HK.S_X_HAT] - res[1] + 1.0
    d1, d2 = dsc.copy(), dsc.copy()
    z1, z2 = z.copy(), z.copy()
    t1 = HK._events(0.05, z1, hand, d1, math.inf, np.zeros(3), res)
    t2 = HK._events.py_func(0.05, z2, hand, d2, math.inf, np.zeros(3), res)
    assert t1 == t2 == math.inf
    np.testing.assert_allclose(d1, d2, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(z1, z2, rtol=1e-13, atol=1e-13)
    assert d1[1, HK.D_MODE] == HK.MODE_CONTACT and d1[0, HK.D_MODE] == HK.MODE_APPROACH
    # the fit's statistic is the innovation over its standard deviation
    S = 0.005 ** 2 + 1e-6 * sum(v * v for v in HK.deficit_regressors.py_func(
        z[o + HK.S_X_M], z[o + HK.S_H_M], z[o + HK.S_U], hand.fingers[1].model))
    assert d1[1, HK.D_STAT] == pytest.approx(1.0 / math.sqrt(S), rel=1e-12)
    assert d1[1, HK.D_E] == pytest.approx(1.0, rel=1e-12)
    assert r.t.size == 101


def test_approach_blind_spread_is_a_branch_the_approach_accepts():
    """The branch approach_blind_spread returns fits the approach within its
    chi-square misfit and differs at the hold by what it reports (both checked on
    static_elongation, the closed form of the rising branch); more noise, a wider
    blind spread; a box of zero width, none."""
    st = H.TABLE_I[1]
    n, noise = 435, 0.005
    gap, f = H.approach_blind_spread(st, 30.4, 60.2, n, noise_um=noise)
    beta = st.B_bw + st.G_bw
    other = st._replace(d_p=st.d_p * f[0], A_bw=st.A_bw * f[1],
                        B_bw=st.B_bw * f[2], G_bw=st.G_bw * f[2])
    assert (other.B_bw + other.G_bw) == pytest.approx(beta * f[2], rel=1e-12)
    ua = np.linspace(0.0, 30.4, n)
    mis = np.array([H.static_elongation(other, u) - H.static_elongation(st, u) for u in ua])
    # within SLSQP's feasibility tolerance
    assert np.sqrt(np.mean(mis ** 2)) <= 3 * noise / np.sqrt(n) * 1.01
    assert abs(H.static_elongation(other, 60.2) - H.static_elongation(st, 60.2)) == \
        pytest.approx(gap, rel=1e-9)
    assert gap > 10 * np.abs(mis).max()     # the hold lies beyond what the approach saw
    assert H.approach_blind_spread(st, 30.4, 60.2, n, noise_um=0.02)[0] > gap
    assert H.approach_blind_spread(st, 30.4, 60.2, n, spread=0.0)[0] == pytest.approx(0, abs=1e-12)


@pytest.mark.parametrize("compiled", [True, False])
def test_stiffness_freeze_is_the_increment_of_the_sums(compiled):
    """_events at the ramp's end freezes k_est = Delta sum F_hat / Delta sum y (K1) from
    the snapshot, each F_hat the observer estimate (x_free0 + gamma (x_m - x_m0) - y) /
    s_a_hat, computed here in NumPy; compiled and as py_func."""
    HK = H.HK
    rng = np.random.default_rng(5)
    hand = _hand(est=HK.Estimator.make(HK.EST_OBSERVER, 0, 0.27, 1.3, 0.0, 0, 1),
                 det=HK.Detection.make(0.0, 0, 0.0, 0.0, 0.0, 0.0, 0.0))
    dsc = H._new_dsc()
    dsc[:, HK.D_MODE] = HK.MODE_CONTACT
    dsc[:, HK.D_GAMMA] = rng.uniform(0.9, 1.1, 3)
    dsc[:, HK.D_X_FREE0] = rng.uniform(20, 40, 3)
    dsc[:, HK.D_X_M0] = rng.uniform(20, 40, 3)
    z = np.zeros(HK.N_Z)
    z[HK.S_X_HAT::HK.N_FS][:3] = rng.uniform(20, 60, 3)
    z[HK.S_X_M::HK.N_FS][:3] = rng.uniform(40, 80, 3)
    res = rng.uniform(0, 1, 3)
    y = z[HK.S_X_HAT::HK.N_FS][:3] - res
    F = (dsc[:, HK.D_X_FREE0] + dsc[:, HK.D_GAMMA] * (z[HK.S_X_M::HK.N_FS][:3]
         - dsc[:, HK.D_X_M0]) - y) / 1.3
    # a snapshot such that the increment reads 0.1 mN/µm (inside [k_hat / 5, k_hat])
    dsc[0, HK.D_K_SET], dsc[0, HK.D_K_Y0] = 1.0, y.sum() - 30.0
    dsc[0, HK.D_K_F0] = F.sum() - 3.0
    ev = HK._events if compiled else HK._events.py_func
    t_all = ev(0.2, z, hand, dsc, 0.1, np.zeros(3), res)
    assert t_all == 0.1
    assert dsc[:, HK.D_K_EST] == pytest.approx([0.1] * 3, rel=1e-12)
    # before the ramp's end nothing is frozen
    dsc[:, HK.D_K_EST] = 0.0
    ev(0.19, z, hand, dsc, 0.1, np.zeros(3), res)
    assert (dsc[:, HK.D_K_EST] == 0.0).all()
