"""What the hand's independent references did not cover (issue 16): the elastic contact,
tracking, and ``hand.monte_carlo`` and ``hand.calibrate`` as wholes.

``tests/test_hand_reference.py`` and ``tests/test_hand_reference_modes.py`` hold the grasp's
modes to ``reference.HandGraspReference`` and ``reference.HandDigitalReference`` (written
from docs/hand.md, nothing of the kernels). Here the same references with:

* ``object_damping=0``: the series springs (H3'), no indentation state, on the continuous and
  the realistic digital grasp;
* ``reference=``: every finger tracks a sine (the single-finger law), no detection, while
  two fingers press the object (a rubbing one, so that the forces build);
* ``hand.monte_carlo``: its table, row by row, against the draws made again from the
  documented process (``default_rng(seed)``: the stiffness log-uniform, the fingers uniform,
  then the noise seeds) and the reference grasp of each draw, its metrics by section 4's
  definitions (``reference.grasp_metrics_reference``); with ``calibrated=True`` (slow) the
  grasp on the draw's ``calibrate``;
* ``hand.calibrate``: each step against a reference run: the free-motion record (the
  documented excitation, the stage by ``solve_ivp``, the documented noise), the identified
  model's fit of it, and the spring press with its compliance by (H1)'s least squares.

Same fixed step and noise draw where the library steps in time: within 1e-9 µm / mN and
every decision on the same sample (measured 1e-13); the calibration's records come from
RK4 substeps against ``solve_ivp``, their measured gaps and tolerances are beside each test.
"""

import math

import numpy as np
import pytest

import piezoloop as pl

import reference as R
from test_hand_reference_modes import (BRIEF, TABLEAU, _phases, assert_same_grasp,
                                       assert_same_metrics, digital_modes_against_reference)


def against_reference(track=None, **kw):
    """``pl.hand.grasp(**kw)`` and ``reference.HandGraspReference`` (tracking ``track``) on
    the same seeded noise draw and fixed step."""
    r = pl.hand.grasp(reference=track, **kw)
    s = r.settings
    noise = np.random.default_rng(s["seed"]).standard_normal((r.t.size, 3)) * s["noise_um"]
    ref = R.HandGraspReference(s, pl.Gains(), track=track)
    return r, ref.run(noise, r.t.size - 1, TABLEAU), ref


# --- the elastic contact (H3') -----------------------------------------------------------

def test_elastic_contact_grasp_equals_the_reference():
    # object_damping = 0: F = max(0, k_ob q / (1 + k_ob s_a)), no indentation; every phase
    r, rec, ref = against_reference(object_damping=0.0, **BRIEF)
    assert ref.c_ob == 0.0
    assert_same_grasp(r, rec, ref)
    mine = assert_same_metrics(r, rec, ref)
    np.testing.assert_allclose(r.metrics["force_error_pct"], mine["force_error_pct"],
                               rtol=1e-6, atol=1e-9)
    _phases(rec, ref)
    # (H3') in the records themselves: the force is the series springs' on the reading's
    # overlap, F = k_ob (y - n - g + p . e) (y = x - s_a F)
    s = r.settings
    noise = np.random.default_rng(s["seed"]).standard_normal((r.t.size, 3)) * s["noise_um"]
    for i, a in enumerate(R.HAND_ANGLES_DEG):
        e = np.array([math.cos(math.radians(a)), math.sin(math.radians(a))])
        q = r.y[:, i] - noise[:, i] - s["gaps_um"][i] + r.object_xy @ e
        on = r.force[:, i] > 0.0
        np.testing.assert_allclose(r.force[on, i], ref.k_ob * q[on], rtol=1e-9, atol=1e-9)


def test_elastic_contact_on_the_realistic_digital_grasp_equals_the_reference():
    # a longer run than BRIEF: the finger at 30 µm touches at 62 ms but is detected only at
    # 204 ms (the trend-removed jump stays under its threshold while it presses with
    # 1.3-1.6 mN, docs/hand.md 12), and the library does the same to the sample
    r, rec, ref = digital_modes_against_reference(object_damping=0.0, t_end=0.55,
                                                  release_s=0.4, settle_window_s=0.05)
    assert ref.c_ob == 0.0
    assert_same_grasp(r, rec, ref)
    assert_same_metrics(r, rec, ref)
    np.testing.assert_array_equal(r.y, rec["y"])          # the same converter codes
    assert set(np.unique(rec["mode"])) == {0, 1, 2} and ref.k_est > 0.0


# --- tracking (grasp(reference=...)) -----------------------------------------------------

TRACK = pl.Reference(amplitude=10.0, frequency=4.0, offset=5.0)
# x_d up to 15 µm: the fingers at 8 and 12 µm press the object, which the friction holds
# until their net force passes 1 mN; the third (30 µm) never reaches it
TRACK_KW = dict(gaps_um=(8.0, 12.0, 30.0), friction_mN=1.0, t_end=0.25, release_s=0.2)


@pytest.mark.parametrize("sampled", [False, True])
def test_tracking_with_contact_equals_the_reference(sampled):
    # sampled=True (3.6): the law on held samples, its rate held one sample late
    extra = dict(sampled=True, delay_samples=1) if sampled else {}
    r, rec, ref = against_reference(track=TRACK, **TRACK_KW, **extra)
    assert ref.sampled == sampled
    np.testing.assert_array_equal(r.t, rec["t"])
    np.testing.assert_array_equal(r.mode, rec["mode"])
    for key in ("y", "u", "force", "force_hat", "object_xy"):
        np.testing.assert_allclose(getattr(r, key), rec[key], rtol=0, atol=1e-9, err_msg=key)
    # the law tracked the sine: the recorded reference is x_d(t) of the docstring
    x_d = np.array([R.reference_signal(t, TRACK)[0] for t in r.t])
    np.testing.assert_allclose(r.y_d, np.repeat(x_d[:, None], 3, axis=1), rtol=0, atol=1e-12)
    # no detection, no grasp; two fingers pressed, the object moved once they beat the
    # friction; the third finger stayed free
    assert ref.t_all == math.inf and set(np.unique(rec["mode"])) <= {0, 2}
    assert r.metrics["contact_detected_s"] == [None] * 3
    assert rec["force"][:, 0].max() > 0.5 and rec["force"][:, 1].max() > 0.5
    assert rec["force"][:, 2].max() == 0.0
    assert np.abs(rec["object_xy"]).max() > 0.1


def test_tracking_is_refused_on_the_digital_loop():
    # the digital kernel has no tracking: reference= there ran the approach generator with
    # the detector off (the fingers drove into the object, 23 mN after 0.3 s, undetected)
    with pytest.raises(pl.PiezoloopError, match="reference"):
        pl.hand.grasp(reference=TRACK, condition="realistic", t_end=0.01)


# --- hand.monte_carlo as a whole -----------------------------------------------------------

K0 = 1.0 / 3.738
PARAMS = ("d_p", "A_bw", "B_bw", "G_bw", "tau")


def monte_carlo_draws(n, seed, factor=(1.0 / 3.0, 3.0), spread=0.1):
    """The draws of ``hand.monte_carlo``, made again from its documented process
    (``draw_hand``'s docstring): from ``default_rng(seed)``, the object stiffness
    log-uniform in K0 * factor, every parameter of every finger uniform in set 1 *
    [1 - spread, 1 + spread], then the noise seeds, integers in [0, 2^31 - 1)."""
    rng = np.random.default_rng(seed)
    k = K0 * np.exp(rng.uniform(math.log(factor[0]), math.log(factor[1]), size=n))
    base = np.array([pl.TABLE_I[1]._asdict()[p] for p in PARAMS])
    fingers = base * rng.uniform(1.0 - spread, 1.0 + spread, size=(n, 3, len(PARAMS)))
    return k, fingers, rng.integers(0, 2 ** 31 - 1, size=n)


def _targets(m, s):
    """docs/hand.md section 4's targets on the reference's metrics: force within 2 %,
    peak <= 1.2 F_d, object within 1 µm, detection within 5 ms (and no false contact)."""
    return (max(m["force_error_pct"]) <= 2.0
            and max(m["peak_force_mN"]) <= 1.2 * s["force_mN"]
            and m["object_displacement_um"] <= 1.0
            and max(m["detection_delay_s"]) <= 5e-3 and min(m["detection_delay_s"]) >= 0.0)


@pytest.mark.parametrize("condition", [None, pytest.param("realistic",
                                                          marks=pytest.mark.slow)])
def test_monte_carlo_rows_equal_the_reference_grasps_of_their_draws(condition):
    n, seed = 2, 11
    opts = dict(BRIEF) if condition is None else dict(BRIEF, condition=condition)
    table = pl.hand.monte_carlo(n, seed=seed, workers=1, **opts)
    k, fingers, seeds = monte_carlo_draws(n, seed)
    # the table's draws are the documented ones, exactly
    np.testing.assert_array_equal(table["object_stiffness_mN_per_um"], k)
    np.testing.assert_array_equal(table["noise_seed"], seeds)
    for i in range(3):
        for p, name in enumerate(PARAMS):
            np.testing.assert_array_equal(table[f"f{i}_{name}"], fingers[:, i, p])
    # the settings every draw shares (the options, the defaults they imply), from one grasp
    base = pl.hand.grasp(**opts).settings
    for j in range(n):
        stages = [dict(zip(PARAMS, row)) for row in fingers[j]]
        # each controller on its own finger's model, the draw's object and noise seed
        s = dict(base, fingers=stages, models=stages, object_stiffness_mN_per_um=k[j],
                 seed=int(seeds[j]))
        n_rec = int(round(s["t_end"] / s["dt"])) + 1
        noise = np.random.default_rng(int(seeds[j])).standard_normal((n_rec, 3))
        if condition is None:
            ref = R.HandGraspReference(s, pl.Gains())
            rec = ref.run(noise * s["noise_um"], n_rec - 1, TABLEAU)
        else:
            ref = R.HandDigitalReference(s)
            rec = ref.run_digital(noise * s["sensor"]["noise_um"], n_rec)
        m = R.grasp_metrics_reference(rec["t"], rec["force"], rec["object_xy"],
                                      [d["t_det"] for d in ref.d], ref.t_all, s["force_mN"],
                                      s["ramp_s"], s["release_s"], s["settle_window_s"])
        row = table[j]
        for column, value in (("max_force_error_pct", max(m["force_error_pct"])),
                              ("max_peak_force_mN", max(m["peak_force_mN"])),
                              ("max_detection_delay_s", max(m["detection_delay_s"])),
                              ("max_settling_time_s", max(m["settling_time_s"])),
                              ("object_displacement_um", m["object_displacement_um"])):
            assert row[column] == pytest.approx(value, rel=1e-6, abs=1e-9), (j, column)
        assert bool(row["all_targets_met"]) == _targets(m, s)
        assert not row["false_contact"] and all(d["mode"] == 2 for d in ref.d)
    # the draws differ (the rows are not one grasp twice)
    assert abs(k[0] - k[1]) > 0.01 * K0 and np.ptp(table["max_force_error_pct"]) > 0.0


@pytest.mark.slow
def test_calibrated_monte_carlo_row_equals_the_reference_grasp_on_its_calibration():
    # monte_carlo(calibrated=True): each draw's fingers calibrated (hand.calibrate, the
    # default compliance, the draw's noise seed as calibrate's seed; covered step by step
    # below), then the grasp on the identified models and the calibrated compliance
    seed = 4
    table = pl.hand.monte_carlo(1, seed=seed, workers=1, calibrated=True, **BRIEF)
    k, fingers, seeds = monte_carlo_draws(1, seed)
    stages = [pl.PlantParams(*row) for row in fingers[0]]
    cal = pl.hand.calibrate(stages, seed=int(seeds[0]))
    base = pl.hand.grasp(**BRIEF).settings
    s = dict(base, fingers=[p._asdict() for p in stages],
             models=[p._asdict() for p in cal.models], object_stiffness_mN_per_um=k[0],
             assumed_compliance_um_per_mN=cal.compliance_um_per_mN, seed=int(seeds[0]))
    n_rec = int(round(s["t_end"] / s["dt"])) + 1
    noise = np.random.default_rng(int(seeds[0])).standard_normal((n_rec, 3)) * s["noise_um"]
    ref = R.HandGraspReference(s, pl.Gains())
    rec = ref.run(noise, n_rec - 1, TABLEAU)
    m = R.grasp_metrics_reference(rec["t"], rec["force"], rec["object_xy"],
                                  [d["t_det"] for d in ref.d], ref.t_all, s["force_mN"],
                                  s["ramp_s"], s["release_s"], s["settle_window_s"])
    row = table[0]
    assert row["assumed_compliance_um_per_mN"] == cal.compliance_um_per_mN
    for column, value in (("max_force_error_pct", max(m["force_error_pct"])),
                          ("max_peak_force_mN", max(m["peak_force_mN"])),
                          ("max_detection_delay_s", max(m["detection_delay_s"])),
                          ("object_displacement_um", m["object_displacement_um"])):
        assert row[column] == pytest.approx(value, rel=1e-6, abs=1e-9), column
    assert bool(row["all_targets_met"]) == _targets(m, s)


# --- hand.calibrate, step by step ----------------------------------------------------------

def test_calibrate_steps_equal_their_reference_runs():
    rng = np.random.default_rng(3)
    base = np.array(pl.TABLE_I[1])
    true = [pl.PlantParams(*(base * rng.uniform(0.8, 1.2, 5))) for _ in range(3)]
    s_a, noise_um, seed, duration = 1.3 * 1.08, 0.01, 1, 1.0
    cal = pl.hand.calibrate(true, actuator_compliance_um_per_mN=s_a, noise_um=noise_um,
                            seed=seed, excitation=dict(duration=duration))
    # the noise of finger i's record and press: the documented seeds, SeedSequence(seed)
    seeds = np.random.SeedSequence(seed).generate_state(6)
    # (1) the free-motion record: the excitation of the documented formula (defaults of
    # CALIBRATION_DEFAULTS and piezoloop.excite), the stage from rest, white noise
    t, u = R.excitation_reference(duration, 2000.0, 100.0, 25.0, 0.1, 10.0, 5)
    x = R.plants_response(t, u, true)
    models = [res.params for res in cal.identification]
    # the identified model as identify scores it: from its h0 and the first reading less
    # the offset (x0 = y_0 - y_offset)
    ids = cal.identification
    x_m = R.plants_response(t, u, models, h0s=[res.h0 for res in ids],
                            x0s=[res.y[0] - res.y_offset for res in ids])
    for i, res in enumerate(cal.identification):
        np.testing.assert_allclose(res.t, t, rtol=0, atol=0)
        np.testing.assert_allclose(res.u, u, rtol=0, atol=1e-12)
        y_ref = x[i] + np.random.default_rng(int(seeds[2 * i])).normal(0.0, noise_um, t.size)
        # the library's record: RK4 in 4 substeps per sample (piezoloop.excite) against
        # solve_ivp, measured 8.4e-6 µm; its own 8 substeps come to 1.1e-6 µm: the step
        # error, of order about 3, not 4 (the |h| kink of (1a) at each reversal falls
        # inside an interval)
        gap = np.abs(res.y - y_ref).max()
        assert gap <= 3e-5
        if i == 0:
            y8 = pl.excite.simulate_response(t, u, true[i], noise_um=noise_um,
                                             seed=int(seeds[0]), substeps=8)
            gap8 = np.abs(y8 - y_ref).max()
            assert gap8 < gap / 4.0
        # the identified model's response as identify reports it (y_model: 2 RK4 substeps
        # per sample, identification.SUBSTEPS), measured within 1.8e-5 - 4.3e-5 µm of
        # solve_ivp's, and its fit of the record recomputed: the rmse as reported (measured
        # within 1.3e-5 - 3.5e-5 relative, both integrators' step errors) and the noise's
        # (the model explains the record)
        y_m = x_m[i] + res.y_offset
        rmse = math.sqrt(np.mean((y_ref - y_m) ** 2))
        assert np.abs(res.y_model - y_m).max() <= 2e-4
        assert res.metrics["rmse_um"] == pytest.approx(rmse, rel=2e-4)
        assert 0.9 * noise_um < rmse < 1.1 * noise_um
        assert cal.models[i] == res.params
    # (2) the spring press: the ramp to u_V over ramp_s and the hold, at the record's rate
    spr = pl.hand.REFERENCE_SPRING
    tp = np.arange(int(round((spr["ramp_s"] + spr["hold_s"]) * 2000.0)) + 1) / 2000.0
    up = spr["u_V"] * np.minimum(tp / spr["ramp_s"], 1.0)
    xp = R.plants_response(tp, up, true + models)
    for i in range(3):
        n_p = np.random.default_rng(int(seeds[2 * i + 1])).standard_normal(tp.size) * noise_um
        s_hat, _ = R.spring_press_compliance(xp[i], xp[3 + i], s_a, spr["stiffness_mN_per_um"],
                                             spr["gap_um"], n_p)
        # measured 1.5e-9 - 2.9e-9 relative (the records' step errors above)
        assert cal.finger_compliance_um_per_mN[i] == pytest.approx(s_hat, rel=1e-6)
        assert s_hat == pytest.approx(s_a, rel=2e-2)
    assert cal.compliance_um_per_mN == pytest.approx(np.mean(cal.finger_compliance_um_per_mN),
                                                     rel=1e-15)
