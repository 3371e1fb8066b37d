"""The hand's approach, contact and whole grasp against an independent reference (issue 16).

``tests/test_hand.py`` pins the hand's metrics and compares it with the single-finger law
bit for bit; here the continuous hand (``pl.hand.grasp()``'s defaults: three fingers of
set 1 scaled 0.9/1.0/1.1, gaps 20/30/40 µm, k_ob = 1/3.738 mN/µm, c_ob = 1e-3 mN s/µm,
s_a = 1.3 µm/mN, a free massless object, 5 nm noise, dt = 1e-4 s) runs against
``tests/reference.py``'s ``hand_approach_rhs``: the stages (1a)-(1b), the observers (4), the
contact (H1), (H3)-(H4), the object (H6), the approach generator of docs/hand.md 3.1 and the
corrected law (C3)-(C5), written again from docs/hand.md and docs/corrected-law.md.

Covered here first: the approach from rest and the first contact, up to the first detection
(43.5 ms, the contact at 43.4 ms), against both references below. Then the whole grasp
(``reference.HandGraspReference``, docs/hand.md 2-3.6: the detector (D1)-(D2), (E1)-(E3) and
Holt's trend, the bumpless switch, the force estimate, the force loop and (K1), the centring,
the release and retraction, ``sampled=True``) against the same fixed step only, and the
metrics of section 4 recomputed from the reference's records (``grasp_metrics_reference``):
trajectories within 1e-9 µm / mN (measured 1e-13), metrics within 1e-6 relative (1e-12),
and every discrete decision (detection sample, mode switch, the grasp's start, the settling
sample) exactly the same: same samples, same noise draw. The realistic digital grasp
(``condition="realistic"``, docs/hand.md 6.1) against ``reference.HandDigitalReference``
(the digital loop's ``StageReference`` and corrected law with the hand's layer): readings and
estimates equal, forces within 2e-13 mN, over the whole 2 s. The other estimators,
``calibrate="fit"`` and ``False``, ``adapt_stiffness``, grasp regulation, profiles, pushes, a
massive or rubbing object and the amplifier's bandwidth: ``tests/test_hand_reference_modes.py``
(docs/hand.md section 12 has the table).

Two references: (a) the same fixed Dormand-Prince step as the library (the textbook step of
``reference.explicit_rk_step``), the noise the documented seeded draw
(``default_rng(seed).standard_normal((n + 1, 3)) * noise_um``, held over each step): the two
agree to rounding, 1e-9 µm and 1e-9 mN; (b) ``solve_ivp`` (DOP853, rtol 1e-13, steps <= 1e-4 s) without
noise: the library's step error, about 4e-12 µm in free motion and 7e-5 µm / 6e-5 mN from
the step in which the contact starts (the kink of F = max(0, ...) inside a step), falling
with dt.
"""

import types

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import piezoloop as pl
from piezoloop.integrate import DORMAND_PRINCE

import reference as R


def _args(r):
    s = r.settings
    ns = lambda d: types.SimpleNamespace(**d)   # noqa: E731
    assert s["approach_speed_um_per_s"] == [500.0] * 3 and s["object_mass"] == 0.0
    return ([ns(f) for f in s["fingers"]], [ns(f) for f in s["models"]], pl.Gains(),
            s["gaps_um"], s["object_stiffness_mN_per_um"], s["object_damping"],
            s["actuator_compliance_um_per_mN"], s["support_damping"], 500.0, 300.0)


def _first_detection_step(r):
    t_det = min(v for v in r.metrics["contact_detected_s"] if v is not None)
    return int(round(t_det / r.settings["dt"]))


def test_hand_approach_and_contact_equal_the_reference_step_for_step():
    r = pl.hand.grasp(t_end=0.05)
    args, dt, noise_um = _args(r), r.settings["dt"], r.settings["noise_um"]
    assert noise_um > 0
    k_det = _first_detection_step(r)
    noise = (np.random.default_rng(r.settings["seed"]).standard_normal((r.t.size, 3))
             * noise_um)
    z = np.zeros(29)
    y, F = [], []
    for k in range(k_det + 1):
        _, yk, Fk = R.hand_approach_rhs(k * dt, z, *args, noise[k])
        y.append(yk)
        F.append(Fk)
        z = R.explicit_rk_step(lambda t, zz: R.hand_approach_rhs(t, zz, *args, noise[k])[0],
                               k * dt, z, dt, DORMAND_PRINCE.a, DORMAND_PRINCE.b,
                               DORMAND_PRINCE.c)
    y, F = np.array(y), np.array(F)
    # the window holds the approach (20 µm and more) and the first contact's force
    assert np.ptp(y[:, 0]) > 15.0 and F[-1, 0] > 0.02 and F[-2, 0] > 0.0
    np.testing.assert_allclose(r.y[:k_det + 1], y, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.force[:k_det + 1], F, rtol=0, atol=1e-9)


def _gap_to_fine(dt):
    """(free-motion gap µm, contact gap µm, contact gap mN) of the noise-free hand at step dt
    against solve_ivp, over the records up to the first detection."""
    r = pl.hand.grasp(t_end=0.045, noise_um=0.0, dt=dt)
    args = _args(r)
    k_det = _first_detection_step(r)
    t = r.t[:k_det + 1]
    sol = solve_ivp(lambda tt, zz: R.hand_approach_rhs(tt, zz, *args, np.zeros(3))[0],
                    (0.0, t[-1]), np.zeros(29), method="DOP853", rtol=1e-13, atol=1e-14,
                    t_eval=t, max_step=1e-4)    # dense output over at most one step
    out = [R.hand_approach_rhs(tt, zz, *args, np.zeros(3)) for tt, zz in zip(t, sol.y.T)]
    y = np.array([o[1] for o in out])
    F = np.array([o[2] for o in out])
    free = F[:, 0] == 0.0
    gap_y = np.abs(r.y[:k_det + 1] - y).max(axis=1)
    gap_F = np.abs(r.force[:k_det + 1] - F).max(axis=1)
    assert (~free).sum() >= 1
    return gap_y[free].max(), gap_y[~free].max(), gap_F[~free].max()


def test_hand_approach_is_within_its_step_error_of_the_fine_reference():
    free, contact_um, contact_mN = _gap_to_fine(1e-4)
    assert free <= 1e-9
    assert contact_um <= 2e-4 and contact_mN <= 2e-4       # the stated tolerance
    _, contact_um_half, contact_mN_half = _gap_to_fine(5e-5)
    assert contact_um_half < 0.5 * contact_um and contact_mN_half < 0.5 * contact_mN


# --- the whole grasp: detection, switch, force loop, centring, release (docs/hand.md 3.2-3.6) --

def grasp_against_reference(**kw):
    """(library HandResult, reference records, reference): the grasp ``pl.hand.grasp(**kw)``
    and ``reference.HandGraspReference`` on the same seeded noise draw and fixed step."""
    r = pl.hand.grasp(**kw)
    s = r.settings
    noise = (np.random.default_rng(s["seed"]).standard_normal((r.t.size, 3)) * s["noise_um"]
             if s["noise_um"] > 0 else np.zeros((r.t.size, 3)))
    ref = R.HandGraspReference(s, pl.Gains())
    rec = ref.run(noise, r.t.size - 1, (DORMAND_PRINCE.a, DORMAND_PRINCE.b, DORMAND_PRINCE.c))
    return r, rec, ref


TRAJECTORIES = ("y", "force", "force_hat", "force_cmd", "object_xy")


def assert_same_grasp(r, rec, ref, atol=1e-9):
    """Trajectories within ``atol`` (µm, mN); every discrete decision on the same sample."""
    np.testing.assert_array_equal(r.t, rec["t"])
    # the detection samples, the grasp's start and every mode switch agree exactly
    np.testing.assert_array_equal(r.mode, rec["mode"])
    assert r.metrics["contact_detected_s"] == [d["t_det"] for d in ref.d]
    assert r.metrics["grasp_start_s"] == ref.t_all
    for key in TRAJECTORIES:
        np.testing.assert_allclose(getattr(r, key), rec[key], rtol=0, atol=atol, err_msg=key)


def assert_same_metrics(r, rec, ref, rtol=1e-6, atol=1e-9):
    """The library's metrics against section 4's definitions on the reference's records."""
    s = r.settings
    mine = R.grasp_metrics_reference(rec["t"], rec["force"], rec["object_xy"],
                                     [d["t_det"] for d in ref.d], ref.t_all, s["force_mN"],
                                     s["ramp_s"], s["release_s"], s["settle_window_s"])
    for key, value in mine.items():
        np.testing.assert_allclose(r.metrics[key], value, rtol=rtol, atol=atol, err_msg=key)
    # threshold crossings: the same samples
    dt = r.settings["dt"]
    np.testing.assert_array_equal(np.round(np.array(r.metrics["settling_time_s"]) / dt),
                                  np.round(np.array(mine["settling_time_s"]) / dt))
    np.testing.assert_array_equal(r.metrics["contact_time_s"], mine["contact_time_s"])
    k = r.metrics["stiffness_estimate_mN_per_um"]
    assert k == pytest.approx(ref.k_est, rel=1e-9)
    return mine


def test_grasp_equals_the_reference_through_the_force_loop_centring_and_release():
    # the default grasp with the release brought forward, so that one short run holds every
    # phase: approach, the three detections, the ramp, the hold, the release, the retraction
    r, rec, ref = grasp_against_reference(t_end=0.55, release_s=0.4)
    assert_same_grasp(r, rec, ref)
    mine = assert_same_metrics(r, rec, ref)
    # the run exercised what it claims: every finger detected by the fit, in contact, then
    # retracting; the centring loop moved the grip; the force held near F_d, then released
    assert all(d["by_fit"] for d in ref.d)
    assert set(np.unique(rec["mode"])) == {0, 1, 2} and (rec["mode"][-1] == 2).all()
    assert np.abs(rec["grip"]).max() > 1e-3
    assert max(mine["force_error_pct"]) < 2.0 and rec["force"][-1].max() == 0.0
    assert ref.k_est > 0.0


def test_softer_object_stiffness_estimate_equals_the_reference():
    # k_ob / 3: the grasp's stiffness estimate (K1) is not clipped, the force loop runs on it
    r, rec, ref = grasp_against_reference(object_stiffness_mN_per_um=1 / 3.738 / 3,
                                          gaps_um=(40, 20, 30), t_end=0.3)
    assert_same_grasp(r, rec, ref)
    assert 0.2 * ref.k_hat < ref.k_est < 0.9 * ref.k_hat
    assert r.metrics["stiffness_estimate_mN_per_um"] == pytest.approx(ref.k_est, rel=1e-9)


def test_finger_at_rest_is_confirmed_by_the_envelope_as_in_the_reference():
    # gap 0: the deficit's excess over the model-error envelope (E1)-(E3) confirms it, not
    # the fit; the switch then takes the jump as the deficit itself
    r, rec, ref = grasp_against_reference(gaps_um=(0, 30, 40), t_end=0.1)
    assert_same_grasp(r, rec, ref)
    assert ref.d[0]["by_fit"] is False and ref.d[1]["by_fit"] and ref.d[2]["by_fit"]
    assert ref.d[0]["t_det"] < 5e-3


def test_sampled_hand_equals_the_reference():
    # docs/hand.md 3.6: held samples, the held rate one sample late, a 16-bit converter
    r, rec, ref = grasp_against_reference(t_end=0.25, sampled=True, delay_samples=1,
                                          adc_step_um=100 / 2 ** 16)
    assert_same_grasp(r, rec, ref)
    assert set(np.unique(rec["mode"])) == {0, 1}


def digital_against_reference(**kw):
    """(library HandResult, reference records, reference) on the digital loop (docs/hand.md
    section 6): ``pl.hand.grasp(condition="realistic", **kw)`` and
    ``reference.HandDigitalReference`` on the sensor's seeded draw."""
    r = pl.hand.grasp(condition="realistic", **kw)
    s = r.settings
    noise = (np.random.default_rng(s["seed"]).standard_normal((r.t.size, 3))
             * s["sensor"]["noise_um"])
    ref = R.HandDigitalReference(s)
    rec = ref.run_digital(noise, r.t.size)
    return r, rec, ref


def test_realistic_digital_grasp_and_its_metrics_equal_the_reference():
    # the whole 2 s on the realistic condition: stage with creep and modes, converters, slew,
    # delay, the digital law, the free-motion gain refitted at detection, the object by RK4
    r, rec, ref = digital_against_reference()
    assert_same_grasp(r, rec, ref)
    assert_same_metrics(r, rec, ref)
    assert not any(law.dither_could_act for law in ref.laws)   # (C7) is left out
    assert set(np.unique(rec["mode"])) == {0, 1, 2}
    assert all(d["gamma"] != 1.0 for d in ref.d)                # the refit acted


@pytest.mark.slow
def test_default_grasp_and_its_metrics_equal_the_reference_over_the_whole_horizon():
    r, rec, ref = grasp_against_reference()
    assert_same_grasp(r, rec, ref)
    assert_same_metrics(r, rec, ref)


@pytest.mark.slow
def test_default_sampled_grasp_equals_the_reference_over_the_whole_horizon():
    # without the converter: with it, the loop amplifies its own rounding (next test) and a
    # code flips near 1 s, the library against itself as against the reference
    r, rec, ref = grasp_against_reference(sampled=True, delay_samples=1)
    assert_same_grasp(r, rec, ref)
    assert_same_metrics(r, rec, ref)


def test_the_quantised_sampled_hand_amplifies_its_own_rounding():
    # the library alone: a 1e-15 relative change of each model's d_p (the controller's
    # arithmetic, not the plant's) grows about 1e3-fold per 0.25 s on the 16-bit sampled loop,
    # so the comparison with the reference holds 1e-9 only over its first 0.5 s
    kw = dict(sampled=True, delay_samples=1, adc_step_um=100 / 2 ** 16, t_end=0.9)
    a = pl.hand.grasp(**kw)
    b = pl.hand.grasp(models=[p._replace(d_p=p.d_p * (1 + 1e-15))
                              for p in pl.hand.default_fingers()], model_spread=0.05, **kw)
    gap = lambda T: np.abs(a.force_hat - b.force_hat)[a.t <= T].max()   # noqa: E731
    assert gap(0.25) < 1e-11 and gap(0.5) < 1e-9 and gap(0.9) > 1e3 * gap(0.5)


@pytest.mark.slow
def test_grasp_is_within_its_step_error_of_the_fine_step_reference():
    # the reference's continuous part in 4 Dormand-Prince steps per step, the decisions still
    # per step: the same samples, and the gap is the library's step error (1e-4 µm from the
    # first contact's kink inside a step, 3e-4 µm once the ramp has moved the object)
    r = pl.hand.grasp(t_end=0.3)
    s = r.settings
    noise = np.random.default_rng(s["seed"]).standard_normal((r.t.size, 3)) * s["noise_um"]
    ref = R.HandGraspReference(s, pl.Gains())
    rec = ref.run(noise, r.t.size - 1, (DORMAND_PRINCE.a, DORMAND_PRINCE.b, DORMAND_PRINCE.c),
                  substeps=4)
    np.testing.assert_array_equal(r.mode, rec["mode"])
    assert r.metrics["contact_detected_s"] == [d["t_det"] for d in ref.d]
    free = r.t < min(r.metrics["contact_time_s"])      # before the first touch
    assert np.abs(r.y - rec["y"])[free].max() <= 1e-7
    assert np.abs(r.y - rec["y"]).max() <= 1e-3 and np.abs(r.force - rec["force"]).max() <= 5e-4
