"""The hand's other modes against an independent reference (issue 16).

``tests/test_hand_reference.py`` holds the default grasp (the ``observer`` estimate, each
finger regulating its own force, a constant set-point, no push) to
``reference.HandGraspReference``. Here the same reference (``reference.HandModesReference``
is its other name), written from docs/hand.md, with what that leaves out:

* the ``stiffness`` and ``both`` force estimators (section 2);
* ``force_regulation="grasp"`` (section 9): every press on the mean force estimate while
  all fingers hold, the centring loop at its 200 1/s;
* a force profile (section 9): a time-varying set-point, its rate fed forward through
  ``k_hat`` into the press and the reference filter;
* a push on the object (section 9, (H5)), and the push metrics of section 9 recomputed
  from the records (``reference.push_metrics_reference``);
* ``calibrate="fit"`` (the free elongation from the deficit fit, section 2; within 1e-7, the
  fit's extrapolation amplifying rounding) and ``calibrate=False``;
* ``adapt_stiffness`` (the force loop's gain from the stiffness the finger feels, 3.3);
* an object with mass and Coulomb friction under a push ((H6));
* the amplifier's bandwidth in the digital hand (slow; within the library's substep error).

and the same modes on the realistic digital grasp (docs/hand.md 6.1,
``reference.HandDigitalReference``, also named ``HandDigitalModesReference``).

Same fixed Dormand-Prince step, same seeded noise draw: the two agree to rounding, so the
tolerance is that of the default grasp's test, trajectories within 1e-9 µm / mN and
metrics within 1e-6 relative, and every discrete decision (detection sample, mode switch,
grasp start, stiffness snapshot) on the same sample. The slow test holds the library to the
fine-step reference (4 Dormand-Prince steps per step, the decisions still per step): its
step error, with the decisions unchanged.
"""

import math

import numpy as np
import pytest

import piezoloop as pl
from piezoloop.integrate import DORMAND_PRINCE
from piezoloop.signals import Steps

import reference as R
from test_hand_reference import assert_same_grasp as assert_same_default_grasp

TABLEAU = (DORMAND_PRINCE.a, DORMAND_PRINCE.b, DORMAND_PRINCE.c)
# a short run that holds every phase: the three detections (43-83 ms), the ramp from
# t_all, a hold window, the release at 0.33 s and the retraction
SHORT = dict(t_end=0.48, release_s=0.33, settle_window_s=0.05)


def modes_against_reference(profile=None, push=None, push_dir_deg=0.0, substeps=1, **kw):
    """(library HandResult, reference records, reference) of ``pl.hand.grasp(**kw)`` and
    ``reference.HandModesReference`` on the same seeded noise and fixed step; ``profile``,
    ``push``: the reference's own (value, rate) and value functions of the signals given
    to the library."""
    r = pl.hand.grasp(**kw)
    s = r.settings
    noise = np.random.default_rng(s["seed"]).standard_normal((r.t.size, 3)) * s["noise_um"]
    ref = R.HandModesReference(s, pl.Gains(), profile=profile, push=push,
                               push_dir_deg=push_dir_deg)
    rec = ref.run(noise, r.t.size - 1, TABLEAU, substeps=substeps)
    return r, rec, ref


def assert_same_grasp(r, rec, ref, atol=1e-9):
    """The default grasp's check (trajectories, every decision on the same sample), and the
    grasp's stiffness snapshot."""
    assert_same_default_grasp(r, rec, ref, atol)
    k = r.metrics["stiffness_estimate_mN_per_um"]
    assert (k is None and ref.k_est == 0.0) or k == pytest.approx(ref.k_est, rel=1e-9)


def assert_same_metrics(r, rec, ref, rtol=1e-6, atol=1e-9):
    s = r.settings
    mine = R.grasp_metrics_reference(rec["t"], rec["force"], rec["object_xy"],
                                     [d["t_det"] for d in ref.d], ref.t_all, s["force_mN"],
                                     s["ramp_s"], s["release_s"], s["settle_window_s"])
    for key in ("contact_time_s", "detection_delay_s", "peak_force_mN",
                "object_displacement_um", "contact_detected_s", "grasp_start_s"):
        np.testing.assert_allclose(r.metrics[key], mine[key], rtol=rtol, atol=atol,
                                   err_msg=key)
    return mine


def assert_push_metrics(r, rec, ref, push=None, direction=(1.0, 0.0), keys=None,
                        profile=False, rtol=1e-6, atol=1e-9):
    """Section 9's push and profile metrics of the library against
    ``reference.push_metrics_reference`` on its records: ``push`` the push's value (mN)
    as a function of t along the unit vector ``direction``, none for a profile alone;
    ``keys`` the metrics compared (all the reference's by default). Returns the
    reference's metrics."""
    s = r.settings
    if push is None:
        push_xy = np.zeros((rec["t"].size, 2))
    else:
        push_xy = np.outer(np.array([push(t) for t in rec["t"]]), direction)
    target = dict(profile=True) if profile else dict(F_d=s["force_mN"])
    mine = R.push_metrics_reference(rec["t"], rec["force"], rec["force_cmd"], push_xy,
                                    ref.t_all, s["ramp_s"], s["release_s"],
                                    s["settle_window_s"], **target)
    for key in mine if keys is None else keys:
        np.testing.assert_allclose(r.metrics[key], mine[key], rtol=rtol, atol=atol,
                                   err_msg=key)
    return mine


def _phases(rec, ref):
    """The run exercised what it claims: every finger detected, in contact, retracting."""
    assert set(np.unique(rec["mode"])) == {0, 1, 2} and (rec["mode"][-1] == 2).all()
    assert all(d["by_fit"] for d in ref.d) and ref.k_est > 0.0
    assert rec["force"][-1].max() == 0.0


@pytest.mark.parametrize("estimator", ["stiffness", "both"])
def test_stiffness_and_both_estimators_equal_the_reference(estimator):
    r, rec, ref = modes_against_reference(estimator=estimator, **SHORT)
    assert_same_grasp(r, rec, ref)
    mine = assert_same_metrics(r, rec, ref)
    np.testing.assert_allclose(r.metrics["force_error_pct"], mine["force_error_pct"],
                               rtol=1e-6, atol=1e-9)
    _phases(rec, ref)
    # the estimate is k_hat (y - g_hat): its contact points differ by the compression
    # the residual showed at detection (both) or not (stiffness)
    in_contact = rec["mode"] == 1
    y, Fh = rec["y"], rec["force_hat"]
    g = np.array([d["g_hat"] for d in ref.d])
    np.testing.assert_allclose(Fh[in_contact], (ref.k_hat * (y - g))[in_contact], rtol=1e-12,
                               atol=1e-12)


def test_grasp_regulation_under_a_push_equals_the_reference():
    # force_regulation="grasp" (the presses on the mean estimate, centring at 200 1/s)
    # and a 2 mN push along 30 deg for 0.06 s with 20 ms edges, within the hold
    times, levels, rise = (0.24, 0.30), (2.0, 0.0), 0.02
    push = pl.signals.Steps(times=times, levels=levels, rise_time=rise)
    r, rec, ref = modes_against_reference(
        force_regulation="grasp", push_mN=push, push_direction_deg=30.0,
        push=lambda t: R.quintic_steps(times, levels, rise)(t)[0], push_dir_deg=30.0,
        **SHORT)
    assert r.settings["centering_gain"] == 200.0 == ref.omega_c
    assert_same_grasp(r, rec, ref)
    assert_same_metrics(r, rec, ref)
    _phases(rec, ref)
    a = math.radians(30.0)
    mine = assert_push_metrics(r, rec, ref, lambda t: R.quintic_steps(times, levels, rise)(t)[0],
                               direction=(math.cos(a), math.sin(a)))
    # the push acted within the hold, and the forces moved by (P1)'s share
    assert mine["push_required_change_pct"] > 20.0


def test_force_profile_equals_the_reference():
    # 5 -> 8 mN over 0.15 s from 0.12 s, across the end of the force ramp (t_all + 0.1 s =
    # 0.18 s): the profile's rate fed forward through k_hat, weighted by the ramps
    times, levels, rise, initial = (0.12,), (8.0,), 0.15, 5.0
    prof = R.quintic_steps(times, levels, rise, initial)
    r, rec, ref = modes_against_reference(
        force_mN=Steps(times=times, levels=levels, rise_time=rise, initial=initial),
        profile=prof, **SHORT)
    assert r.settings["force_profile"]
    assert_same_grasp(r, rec, ref)
    assert_same_metrics(r, rec, ref)
    _phases(rec, ref)
    assert_push_metrics(r, rec, ref, keys=("force_error_pct", "squeeze_force_error_pct"),
                        profile=True)
    s = r.settings
    # the command followed the profile (8 mN held after the ramp, before the release)
    held = (rec["t"] > 0.3) & (rec["t"] < s["release_s"])
    np.testing.assert_allclose(rec["force_cmd"][held], 8.0, rtol=0, atol=1e-12)


def test_step_push_under_finger_regulation_equals_the_reference():
    # push_mN as a number: a step from push_start_s for push_duration_s with 1 ms quintic
    # edges (the grasp docstring); each finger on its own estimate, centring at 60 1/s
    start, duration, P = 0.25, 0.04, 2.0
    r, rec, ref = modes_against_reference(
        push_mN=P, push_start_s=start, push_duration_s=duration, push_direction_deg=-90.0,
        push=lambda t: R.quintic_steps((start, start + duration), (P, 0.0), 1e-3)(t)[0],
        push_dir_deg=-90.0, **SHORT)
    assert ref.omega_c == 60.0
    assert_same_grasp(r, rec, ref)
    assert_same_metrics(r, rec, ref)
    # along -y the finger at 90 deg must carry (2/3) P less, the two others (1/3) P more
    mine = assert_push_metrics(
        r, rec, ref, lambda t: R.quintic_steps((start, start + duration), (P, 0.0), 1e-3)(t)[0],
        direction=(0.0, -1.0))
    assert mine["push_required_change_pct"] == pytest.approx(100 * 2 / 3 * P / 5.0, rel=1e-9)


def test_stiffness_estimator_with_the_true_stiffness_on_a_softer_object():
    # k_ob / 3, told to the controller: the stiffness estimate is then right, and (K1)
    # normalises the loop on it; gaps 40/20/30 change the order of the contacts
    k = 1 / 3.738 / 3
    r, rec, ref = modes_against_reference(estimator="stiffness", object_stiffness_mN_per_um=k,
                                          assumed_stiffness_mN_per_um=k, gaps_um=(40, 20, 30),
                                          **SHORT)
    assert_same_grasp(r, rec, ref)
    assert_same_metrics(r, rec, ref)
    _phases(rec, ref)


# --- the whole horizon and the fine-step reference (slow) -------------------------------

@pytest.mark.slow
def test_section_9_profile_over_the_whole_grasp_equals_the_reference():
    # docs/hand.md section 9's profile, 1 -> 10 mN over 0.5 s from 0.3 s, the whole 2 s
    times, levels, rise, initial = (0.3,), (10.0,), 0.5, 1.0
    r, rec, ref = modes_against_reference(
        force_mN=Steps(times=times, levels=levels, rise_time=rise, initial=initial),
        profile=R.quintic_steps(times, levels, rise, initial))
    assert_same_grasp(r, rec, ref)
    assert_same_metrics(r, rec, ref)
    assert_push_metrics(r, rec, ref, keys=("force_error_pct",), profile=True)


@pytest.mark.slow
def test_section_9_grasp_regulated_push_over_the_whole_grasp_equals_the_reference():
    # the table's row: grasp regulation, a 2 mN push from 0.8 s for 0.2 s with 50 ms edges
    times, levels, rise = (0.8, 1.0), (2.0, 0.0), 0.05
    r, rec, ref = modes_against_reference(
        force_regulation="grasp", push_mN=pl.signals.Steps(times=times, levels=levels,
                                                           rise_time=rise),
        push=lambda t: R.quintic_steps(times, levels, rise)(t)[0])
    assert_same_grasp(r, rec, ref)
    assert_same_metrics(r, rec, ref)
    assert_push_metrics(r, rec, ref, lambda t: R.quintic_steps(times, levels, rise)(t)[0])


@pytest.mark.slow
def test_modes_are_within_their_step_error_of_the_fine_step_reference():
    # every mode at once (the both estimator, grasp regulation, a profile, a push), the
    # reference's continuous part in 4 Dormand-Prince steps per step, the decisions still
    # per step: the same samples, and the gap is the library's step error
    times, levels, rise, initial = (0.24,), (8.0,), 0.05, 5.0
    ptimes, plevels, prise = (0.24, 0.30), (2.0, 0.0), 0.02
    kw = dict(estimator="both", force_regulation="grasp",
              force_mN=Steps(times=times, levels=levels, rise_time=rise, initial=initial),
              push_mN=pl.signals.Steps(times=ptimes, levels=plevels, rise_time=prise),
              profile=R.quintic_steps(times, levels, rise, initial),
              push=lambda t: R.quintic_steps(ptimes, plevels, prise)(t)[0], **SHORT)
    gaps, ys = {}, {}
    for n in (1, 2, 4):
        r, rec, ref = modes_against_reference(substeps=n, **kw)
        np.testing.assert_array_equal(r.mode, rec["mode"])
        assert r.metrics["contact_detected_s"] == [d["t_det"] for d in ref.d]
        free = r.t < min(r.metrics["contact_time_s"])
        ys[n] = rec["y"]
        gaps[n] = (np.abs(r.y - rec["y"])[free].max(), np.abs(r.y - rec["y"]).max(),
                   np.abs(r.force - rec["force"]).max())
    # measured: 1e-13 / 1e-13 mN at n = 1; 1.05e-8 µm free, 4.0e-4 µm, 2.6e-4 mN at n = 4
    assert gaps[1][1] <= 1e-9 and gaps[1][2] <= 1e-9          # the same step: rounding
    assert gaps[4][0] <= 1e-7
    assert gaps[4][1] <= 1e-3 and gaps[4][2] <= 5e-4
    # the fine reference has converged well below that gap: halving its step again moves
    # it by a fraction of the library's step error (measured 0.14 of it: for an error
    # ~ dt^p that fraction is x / (1 + x), x = 2^-p, so p is about 2.6 over the grasp, the
    # kinks of F = max(0, ...) inside steps keeping it below the tableau's 5)
    assert np.abs(ys[2] - ys[4]).max() < 0.25 * gaps[4][1]


# --- the same modes on the realistic digital grasp (docs/hand.md 6.1) -------------------

PROFILE = (0.12,), (8.0,), 0.15, 5.0
PUSH = (0.24, 0.30), (2.0, 0.0), 0.02
DIGITAL_CASES = {
    "stiffness": dict(estimator="stiffness"),
    "both": dict(estimator="both"),
    "grasp regulation, push": dict(force_regulation="grasp", push_mN=Steps(*PUSH),
                                   push_direction_deg=30.0, push_dir_deg=30.0,
                                   push=lambda t: R.quintic_steps(*PUSH)(t)[0]),
    "profile": dict(force_mN=Steps(*PROFILE), profile=R.quintic_steps(*PROFILE)),
}


def digital_modes_against_reference(profile=None, push=None, push_dir_deg=0.0, **kw):
    """``pl.hand.grasp(condition="realistic", **kw)`` and ``HandDigitalModesReference`` on
    the sensor's seeded draw."""
    r = pl.hand.grasp(condition="realistic", **kw)
    s = r.settings
    noise = (np.random.default_rng(s["seed"]).standard_normal((r.t.size, 3))
             * s["sensor"]["noise_um"])
    ref = R.HandDigitalModesReference(s, profile=profile, push=push, push_dir_deg=push_dir_deg)
    rec = ref.run_digital(noise, r.t.size)
    return r, rec, ref


@pytest.mark.parametrize("case", list(DIGITAL_CASES))
def test_realistic_digital_modes_equal_the_reference(case):
    # the digital loop's stage, converters, slew, delay and law under the hand's layer with
    # each mode: the same ADC codes, estimates to rounding (measured forces 2.1e-13 mN)
    r, rec, ref = digital_modes_against_reference(**DIGITAL_CASES[case], **SHORT)
    assert_same_grasp(r, rec, ref)
    assert_same_metrics(r, rec, ref)
    np.testing.assert_array_equal(r.y, rec["y"])          # the same converter codes
    assert set(np.unique(rec["mode"])) == {0, 1, 2} and ref.k_est > 0.0


@pytest.mark.slow
def test_section_9_realistic_grasp_regulated_push_equals_the_reference():
    # the table's realistic row (grasp regulation, 2 mN for 0.2 s, 50 ms edges), the whole 2 s
    times, levels, rise = (0.8, 1.0), (2.0, 0.0), 0.05
    r, rec, ref = digital_modes_against_reference(
        force_regulation="grasp", push_mN=Steps(times=times, levels=levels, rise_time=rise),
        push=lambda t: R.quintic_steps(times, levels, rise)(t)[0])
    assert_same_grasp(r, rec, ref)
    assert_same_metrics(r, rec, ref)
    assert_push_metrics(r, rec, ref, lambda t: R.quintic_steps(times, levels, rise)(t)[0])


# --- calibration, the felt stiffness, a massive or rubbing object, the amplifier's lag --------
# (issue 16: what the references did not cover yet). A short run that still holds every
# phase: detections at 43-83 ms, the ramp to about 0.18 s, a hold, the release from 0.25 s
# to 0.35 s and the retraction.
BRIEF = dict(t_end=0.4, release_s=0.25, settle_window_s=0.02)
STEP_PUSH = dict(push_mN=2.0, push_start_s=0.19, push_duration_s=0.03, push_direction_deg=30.0)


def _step_push(t):
    """The reference's own form of ``STEP_PUSH`` (2 mN, 1 ms quintic edges), mN."""
    return R.quintic_steps((0.19, 0.22), (2.0, 0.0), 1e-3)(t)[0]


# the deficit fit's extrapolation amplifies rounding: the reference against itself with every
# model's d_p moved by 1e-15 (relative) differs by 1.5e-9 mN, 6e-9 µm over BRIEF's run
# (test_deficit_fit_amplifies_rounding), so its tolerance is 1e-7, 10x the measured 1e-8
FIT_ATOL = 1e-7


def test_deficit_fit_calibration_equals_the_reference():
    # calibrate="fit" (docs/hand.md 2, 3.2): the free elongation is the model less the
    # deficit fitted on the approach, x_free = x_m - phi . theta, and the contact point
    # is the reading less the fit's innovation; every finger on nominal set 1 (+-10 %)
    r, rec, ref = modes_against_reference(calibrate="fit", models="nominal", **BRIEF)
    assert ref.fit
    assert_same_grasp(r, rec, ref, atol=FIT_ATOL)
    mine = assert_same_metrics(r, rec, ref)
    np.testing.assert_allclose(r.metrics["force_error_pct"], mine["force_error_pct"],
                               rtol=1e-6, atol=1e-9)
    _phases(rec, ref)


def test_felt_stiffness_and_no_calibration_equal_the_reference():
    # adapt_stiffness (docs/hand.md 3.3): the force loop's gain from F_hat / (y - g_hat),
    # clipped to [k_use / 5, 5 k_use]; on an object 3x softer than assumed, and with
    # calibrate=False (the free-motion model as it is, gamma = 1)
    r, rec, ref = modes_against_reference(adapt_stiffness=True, calibrate=False,
                                          object_stiffness_mN_per_um=1 / 3.738 / 3, **BRIEF)
    assert ref.felt and all(d["gamma"] == 1.0 for d in ref.d)
    assert_same_grasp(r, rec, ref)
    mine = assert_same_metrics(r, rec, ref)
    np.testing.assert_allclose(r.metrics["force_error_pct"], mine["force_error_pct"],
                               rtol=1e-6, atol=1e-9)
    _phases(rec, ref)


def test_massive_object_with_friction_under_a_push_equals_the_reference():
    # object_mass (1 g: m v' = dz(F_net) - c_s v) and friction_mN (dz(F) = F max(0, 1 -
    # F_c / |F|), (H6)); a 2 mN step push beyond the 0.5 mN friction makes it slide
    kw = dict(object_mass=1e-6, friction_mN=0.5, **STEP_PUSH, **BRIEF)
    r, rec, ref = modes_against_reference(push=_step_push, push_dir_deg=30.0, **kw)
    assert ref.mass == 1e-6 and ref.F_c == 0.5
    assert_same_grasp(r, rec, ref)
    assert_same_metrics(r, rec, ref)
    _phases(rec, ref)
    # the friction holds the object against the fingers' imbalance until the push, which
    # moves it: exactly at rest before, displaced after
    moved = np.hypot(rec["object_xy"][:, 0], rec["object_xy"][:, 1])
    assert moved[rec["t"] < 0.19].max() == 0.0 and moved.max() > 0.1


DIGITAL_MORE = {
    "deficit fit": dict(calibrate="fit", models="nominal"),
    "felt stiffness": dict(adapt_stiffness=True, calibrate=False,
                           object_stiffness_mN_per_um=1 / 3.738 / 3),
    "massive object, friction, push": dict(object_mass=1e-6, friction_mN=0.5, **STEP_PUSH,
                                           push=_step_push, push_dir_deg=30.0),
}


@pytest.mark.parametrize("case", list(DIGITAL_MORE))
def test_realistic_digital_calibration_and_object_equal_the_reference(case):
    # the same on condition="realistic": the same ADC codes, the estimates to rounding (the
    # deficit fit: to its amplified rounding). The fit's case caught the digital loop's
    # force estimate reading the level of the sample before (0.03 mN, 0.07 µm; fixed)
    r, rec, ref = digital_modes_against_reference(**DIGITAL_MORE[case], **BRIEF)
    atol = FIT_ATOL if ref.fit else 1e-9
    assert_same_grasp(r, rec, ref, atol=atol)
    assert_same_metrics(r, rec, ref)
    np.testing.assert_array_equal(r.y, rec["y"])          # the same converter codes
    assert set(np.unique(rec["mode"])) == {0, 1, 2} and ref.k_est > 0.0
    assert ref.felt == (case == "felt stiffness")


@pytest.mark.slow
def test_deficit_fit_amplifies_rounding():
    # why FIT_ATOL: the reference against itself, every model's d_p moved by 1e-15 relative,
    # moves by about as much as the library differs from it (measured 1.5e-9 mN, 6.4e-9 µm;
    # the library 2.8e-9 mN, 1.1e-8 µm with its own models, the fit's covariance conditioned
    # 4e8): rounding, amplified by the extrapolation of the fit beyond the approach
    r, rec, ref = modes_against_reference(calibrate="fit", **BRIEF)
    s = r.settings
    s2 = dict(s, models=[dict(m, d_p=m["d_p"] * (1 + 1e-15)) for m in s["models"]])
    noise = np.random.default_rng(s["seed"]).standard_normal((r.t.size, 3)) * s["noise_um"]
    rec2 = R.HandGraspReference(s2, pl.Gains()).run(noise, r.t.size - 1, TABLEAU)
    self_gap = np.abs(rec2["force_hat"] - rec["force_hat"]).max()
    lib_gap = np.abs(r.force_hat - rec["force_hat"]).max()
    assert 1e-10 < self_gap and lib_gap < 20 * self_gap and lib_gap < FIT_ATOL


@pytest.mark.slow
def test_amplifier_bandwidth_in_the_digital_hand_is_within_its_substep_error():
    # Amplifier(bandwidth_hz=2000): the stage driven by the lag of the DAC's staircase,
    # which the library advances in 10 substeps (second order, docs/digital.md section 1)
    # and reference.LaggedStageReference integrates in time (solve_ivp, the kinks as
    # events); no ADC, so that the gap is not a converter code. Through the three
    # detections and into the ramp: the same samples, and the gap is the substep error
    # (measured 8.7e-4 µm, 2.6e-4 mN over the first 60 ms; the open-loop stage's is
    # 2.5e-4 µm, tests/test_amplifier_reference.py)
    amp = pl.Amplifier(u_min=-150.0, u_max=150.0, slew_V_per_ms=10.0, bits=16,
                       bandwidth_hz=2000.0)
    r, rec, ref = digital_modes_against_reference(amplifier=amp,
                                                  sensor=pl.Sensor(noise_um=0.01),
                                                  t_end=0.1, release_s=0.33)
    assert isinstance(ref.stages[0], R.LaggedStageReference)
    np.testing.assert_array_equal(r.mode, rec["mode"])
    assert r.metrics["contact_detected_s"] == [d["t_det"] for d in ref.d]
    assert all(d["mode"] == 1 for d in ref.d)
    assert np.abs(r.y - rec["y"]).max() <= 3e-3
    assert np.abs(r.force - rec["force"]).max() <= 1e-3
    assert np.abs(r.force_hat - rec["force_hat"]).max() <= 1e-3
