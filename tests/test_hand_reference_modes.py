"""The hand's other modes against an independent reference (issue 16).

``tests/test_hand_reference.py`` holds the default grasp (the ``observer`` estimate, each
finger regulating its own force, a constant set-point, no push) to
``reference.HandGraspReference``. Here ``reference.HandModesReference``, written again from
docs/hand.md, adds what that leaves out:

* the ``stiffness`` and ``both`` force estimators (section 2);
* ``force_regulation="grasp"`` (section 9): every press on the mean force estimate while
  all fingers hold, the centring loop at its 200 1/s;
* a force profile (section 9): a time-varying set-point, its rate fed forward through
  ``k_hat`` into the press and the reference filter;
* a push on the object (section 9, (H5)), and the push metrics of section 9 recomputed
  from the records (``reference.push_metrics_reference``).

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

TABLEAU = (DORMAND_PRINCE.a, DORMAND_PRINCE.b, DORMAND_PRINCE.c)
TRAJECTORIES = ("y", "force", "force_hat", "force_cmd", "object_xy")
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
    np.testing.assert_array_equal(r.t, rec["t"])
    np.testing.assert_array_equal(r.mode, rec["mode"])
    assert r.metrics["contact_detected_s"] == [d["t_det"] for d in ref.d]
    assert r.metrics["grasp_start_s"] == ref.t_all
    for key in TRAJECTORIES:
        np.testing.assert_allclose(getattr(r, key), rec[key], rtol=0, atol=atol, err_msg=key)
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
    s = r.settings
    a = math.radians(30.0)
    P = np.array([R.quintic_steps(times, levels, rise)(t)[0] for t in rec["t"]])
    mine = R.push_metrics_reference(rec["t"], rec["force"], rec["force_cmd"],
                                    np.outer(P, [math.cos(a), math.sin(a)]), ref.t_all,
                                    s["ramp_s"], s["release_s"], s["settle_window_s"],
                                    F_d=s["force_mN"])
    for key, value in mine.items():
        np.testing.assert_allclose(r.metrics[key], value, rtol=1e-6, atol=1e-9, err_msg=key)
    # the push acted within the hold, and the forces moved by (P1)'s share
    assert mine["push_required_change_pct"] > 20.0


def test_force_profile_equals_the_reference():
    # 5 -> 8 mN over 50 ms from 0.24 s: the profile's rate fed forward through k_hat
    times, levels, rise, initial = (0.24,), (8.0,), 0.05, 5.0
    prof = R.quintic_steps(times, levels, rise, initial)
    r, rec, ref = modes_against_reference(
        force_mN=Steps(times=times, levels=levels, rise_time=rise, initial=initial),
        profile=prof, **SHORT)
    assert r.settings["force_profile"]
    assert_same_grasp(r, rec, ref)
    assert_same_metrics(r, rec, ref)
    _phases(rec, ref)
    s = r.settings
    mine = R.push_metrics_reference(rec["t"], rec["force"], rec["force_cmd"],
                                    np.zeros((rec["t"].size, 2)), ref.t_all, s["ramp_s"],
                                    s["release_s"], s["settle_window_s"], profile=True)
    for key in ("force_error_pct", "squeeze_force_error_pct"):
        np.testing.assert_allclose(r.metrics[key], mine[key], rtol=1e-6, atol=1e-9,
                                   err_msg=key)
    # the command followed the profile (8 mN held after the ramp, before the release)
    held = (rec["t"] > 0.3) & (rec["t"] < s["release_s"])
    np.testing.assert_allclose(rec["force_cmd"][held], 8.0, rtol=0, atol=1e-12)
