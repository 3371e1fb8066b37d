"""The digital REALISTIC loop within tolerance of an independent reference (issue 16).

``tests/test_sampled_loop.py`` holds the driver to the loop closed by hand in Python with the
library's own blocks and steps, and ``tests/test_coded_law.py`` / ``test_export_c.py`` pin
bits; none of them says whether the loop is *right*. Here ``pl.simulate(set=1,
controller=kind, **digital.REALISTIC)`` (10 kHz, one sample of delay, 10 nm noise, 16-bit
ADC and DAC, ±150 V, 10 V/ms, modes at 1 and 3 kHz, creep) runs against
``tests/reference.py``'s sampled loop: the stage (the closed-form jump of (1a) and the exact
ZOH of the linear part, itself checked here against ``solve_ivp`` in u and in t), the
converters, the delay line and the amplifier, and the controller steps of every kind (the
corrected law, its preview and notch variants, the published law as printed and as coded,
the PI, the notched PI, the feedforward and the feedforward-PI), all written again from
docs/digital.md and docs/baselines.md in plain numpy/scipy.

Noise: the reference draws it itself from the documented seeded draw
(``reference.sensor_noise``: ``default_rng(seed).standard_normal(n) * noise_um``), not from
the library's result; the same measured ``y_m`` sample for sample is then the check that
the two draws agree.

Quantisation: the two loops agree to about 1e-13 µm / V, so a converter code flips only if
``y + n`` or a command lies within 1e-13 of a code edge (ADC step 3 nm, DAC step 4.6 mV: odds
about 1e-10 a sample); no flip happened over any horizon tried (up to 10 s, 100,000
samples), so the converters stay on and the comparison runs over the whole horizon. Were
one to flip, the first assertion to fail names the sample where the two loops part.

Tolerance (issue 16, "What must hold"): positions and levels within 1e-9 µm / V, metrics
within 1e-6 relative. The published law as coded is compared over 0.2 s only: its loop
amplifies rounding (a 1e-13 change of its own state grows to 1e-4 V in 0.5 s, the library
against itself), so it parts from any rounding-level twin at about 0.3 s.
"""

import math
import types

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import TABLE_I, baselines as B, digital

import reference as R

KINDS = ("corrected", "pi", "pi-notch", "feedforward", "feedforward-pi", "published",
         "published-as-coded", "corrected-preview", "corrected-notch")
LAWS = ("corrected", "published", "published-as-coded", "corrected-preview", "corrected-notch")
ATOL = 1e-9
RTOL = 1e-6


def _signal(reference):
    """A Reference / signals.Sine as the reference module's sine (offset, amplitude, ...)."""
    if reference is None:
        reference = pl.Reference()
    return types.SimpleNamespace(offset=reference.offset, amplitude=reference.amplitude,
                                 frequency=reference.frequency, phase=reference.phase)


def reference_loop(sc, n, reference=None, method="zoh"):
    """The reference loop of a library run's scenario ``sc`` (its inputs only: the plant,
    the model, the gains or tuning, the blocks, the initial state) over ``n`` samples."""
    ic, ref = sc.initial, _signal(reference)
    stage = R.StageReference(sc.plant, sc.sample_time, sc.delay_samples, sc.amplifier,
                             sc.sensor, sc.modes, sc.creep, ic.x, ic.h, ic.u, method=method)
    if sc.controller in LAWS:
        ba = R.notch_tustin(sc.notch[0], sc.notch[1], 0.5, sc.sample_time) if sc.notch else None
        g_im = getattr(sc.gains, "internal_model_rate", 0.0)
        lines = (R.internal_model_lines_of_sine(ref.frequency) if g_im > 0
                 and getattr(sc.gains, "internal_model_hz", 0.0) == 0.0 else ())
        ctrl = R.CorrectedLawReference(sc.model, sc.gains, sc.sample_time, sc.delay_samples,
                                       sc.amplifier, ref, ic.x_hat, ic.h_hat, ic.u,
                                       law=sc.controller, notch_ba=ba, im_lines=lines,
                                       im_rate=g_im, notch_hz=sc.notch[0] if sc.notch else None)
    else:
        tu = sc.gains
        ba = (R.notch_tustin(tu.notch_hz, tu.notch_zeta, 0.5, sc.sample_time)
              if tu.notch_hz else None)
        ctrl = R.BaselineReference(sc.controller, tu, sc.model, sc.sample_time,
                                   sc.delay_samples, sc.amplifier, ref, ic.h_hat, ic.u,
                                   notch_ba=ba)
    return R.sampled_loop(stage, ctrl, R.sensor_noise(sc.sensor, n), n)


def assert_same_loop(r, rows, atol=ATOL):
    """The library's record against the reference rows, column by column; names the first
    sample where they part."""
    for name, lib, ref in (("t", r.t, rows[:, 0]), ("y", r.y, rows[:, 1]),
                           ("y_meas", r.y_meas, rows[:, 2]), ("u_cmd", r.u_cmd, rows[:, 3]),
                           ("u", r.u, rows[:, 4])):
        assert lib.shape == ref.shape, name
        d = np.abs(lib - ref)
        bad = np.nonzero(d > np.maximum(atol, RTOL * np.abs(ref)))[0]
        assert bad.size == 0, (f"{name} parts from the reference at sample {bad[0]} "
                               f"(t = {rows[bad[0], 0]:.4f} s): "
                               f"{lib[bad[0]]!r} against {ref[bad[0]]!r}; max gap {d.max():.3g}")


def reference_metrics(rows, y_d, metrics_from):
    """The study's metrics (docs/digital.md section 6, result.compute_metrics' definitions:
    ``|y - y_d|`` over ``t >= metrics_from``, max and RMS; max |applied level|; the largest
    spectral line above 200 Hz) from the reference rows."""
    t, y, u = rows[:, 0], rows[:, 1], rows[:, 4]
    mask = t >= metrics_from - 1e-12
    e = y[mask] - y_d[mask]
    lc_um, lc_hz = R.limit_cycle_line(t, y - y_d, metrics_from)
    return {"max_abs_error_um": float(np.max(np.abs(e))),
            "rms_error_um": float(np.sqrt(np.mean(e * e))),
            "max_abs_u_V": float(np.max(np.abs(u))),
            "limit_cycle_um": lc_um, "limit_cycle_hz": lc_hz}


def y_d_of(rows, reference=None):
    s = _signal(reference)
    return np.array([R.reference_signal(t, s)[0] for t in rows[:, 0]])


def assert_same_metrics(r, mine):
    for key, value in mine.items():
        assert r.metrics[key] == pytest.approx(value, rel=RTOL, abs=1e-12), key


# --- the reference's own pieces against finer or independent paths ----------------------------

@pytest.mark.parametrize("set_number", [1, 2, 3, 4])
def test_the_reference_jump_of_1a_equals_its_integration_in_u(set_number):
    # the closed form of docs/digital.md "Exact plant stepping" against DOP853 in u, with and
    # without a zero crossing inside the move, both directions
    p = pl.TABLE_I[set_number]
    rng = np.random.default_rng(set_number)
    crossed = 0
    h0s = np.r_[rng.uniform(-40, 40, 60), rng.uniform(-5, 5, 10)]
    dus = np.r_[rng.uniform(-120, 120, 60), 0.0 * h0s[60:]]
    dus[60:] = -np.sign(h0s[60:]) * rng.uniform(60, 120, 10)     # moves against h: through 0
    for h0, du in zip(h0s, dus):
        exact, fine = R.bw_jump_closed_form(h0, du, p), R.bw_jump_ode(h0, du, p)
        crossed += np.sign(exact) != np.sign(h0)
        assert exact == pytest.approx(fine, rel=1e-10, abs=1e-10)
    assert crossed >= 5


def test_the_reference_stage_zoh_equals_fine_integration_in_time():
    # the realistic stage (modes, creep, delay, DAC, slew) fed the same commands: the exact
    # ZOH path and solve_ivp in t with (1a) integrated in u agree over 150 samples
    sc = pl.simulate(set=1, controller="corrected", t_end=1e-4, **digital.REALISTIC).scenario
    ic = sc.initial
    stages = [R.StageReference(sc.plant, sc.sample_time, sc.delay_samples, sc.amplifier,
                               sc.sensor, sc.modes, sc.creep, ic.x, ic.h, ic.u, method=m)
              for m in ("zoh", "ivp")]
    cmds = 30.0 * np.sin(np.arange(150) * 0.1) + np.random.default_rng(1).normal(0, 2, 150)
    ys = np.array([[s.position() for _ in [s.apply(c)]] for c in cmds for s in stages])
    ys = ys.reshape(150, 2)
    assert np.ptp(ys[:, 0]) > 10.0
    assert np.max(np.abs(ys[:, 0] - ys[:, 1])) <= 1e-10


def test_the_reference_notch_equals_the_tunings_coefficients():
    # Tustin prewarped at the mode by scipy.signal.bilinear against python-control's c2d
    for kind in ("pi-notch", "feedforward-pi"):
        tu = pl.simulate(set=1, controller=kind, t_end=1e-4, **digital.REALISTIC).scenario.gains
        b, a = R.notch_tustin(tu.notch_hz, tu.notch_zeta, 0.5, 1e-4)
        np.testing.assert_allclose(np.r_[b, a[1:]], tu.notch_coefficients, rtol=0, atol=1e-12)


def test_the_baselines_tunings_follow_their_written_rule():
    # K_p = w_c tau / b, K_i = w_c / b (docs/baselines.md section 2): the reference takes the
    # tuning as an input, so it is checked against the rule here
    for kind in ("pi", "pi-notch", "feedforward-pi"):
        tu = pl.simulate(set=1, controller=kind, t_end=1e-4, **digital.REALISTIC).scenario.gains
        w_c = 2.0 * math.pi * tu.crossover_hz
        assert tu.kp == pytest.approx(w_c * pl.TABLE_I[1].tau / tu.slope, rel=1e-12)
        assert tu.ki == pytest.approx(w_c / tu.slope, rel=1e-12)


# --- the realistic loop -------------------------------------------------------------------------

T_SHORT = 0.2       # 2000 samples: the start from rest, the slew and DAC, the modes' ringing


@pytest.mark.parametrize("kind", KINDS)
def test_realistic_loop_equals_the_reference_loop(kind):
    r = pl.simulate(set=1, controller=kind, t_end=T_SHORT, metrics_from=0.05,
                    **digital.REALISTIC)
    rows = reference_loop(r.scenario, r.t.size)
    # not vacuous: the loop moves, the noise and the converters act, the modes ring
    assert np.ptp(rows[:, 1]) > 2.0
    assert np.std(rows[:, 2] - rows[:, 1]) > 0.005
    assert_same_loop(r, rows)
    assert r.metrics["dither_s"] == 0.0     # the reference law has no dither (C7)
    assert_same_metrics(r, reference_metrics(rows, y_d_of(rows), 0.05))


@pytest.mark.parametrize("kind", ["pi-notch", "feedforward-pi"])
def test_realistic_baseline_loop_with_the_dac_shaping_equals_the_reference_loop(kind):
    # set 3 (one DAC code 0.044 µm), the baselines' (4q) option: the reference requantises
    # by its own converter, taps written again from NTF's zeros at the first mode
    tu = B.tune(kind, TABLE_I[3], sample_time=1e-4, modes=digital.REALISTIC["modes"],
                dac_shaping=True)
    assert tu.shaping_hz == digital.REALISTIC["modes"][0][0]
    r = pl.simulate(set=3, controller=kind, t_end=T_SHORT, metrics_from=0.05, tuning=tu,
                    **digital.REALISTIC)
    rows = reference_loop(r.scenario, r.t.size)
    q = 300.0 / 2 ** 16
    codes = (rows[:, 3] + 150.0) / q
    assert np.array_equal(codes, np.round(codes))            # every command a DAC code
    assert_same_loop(r, rows)


def test_realistic_corrected_loop_equals_the_fine_step_reference():
    # the same loop with the stage integrated by solve_ivp (DOP853, rtol 1e-12) in time and
    # (1a) in u: no ZOH matrix and no closed-form jump on the stage's side
    r = pl.simulate(set=1, controller="corrected", t_end=0.05, **digital.REALISTIC)
    rows = reference_loop(r.scenario, r.t.size, method="ivp")
    assert_same_loop(r, rows)


@pytest.mark.parametrize("corner", [None, pytest.param(31, marks=pytest.mark.slow),
                                    pytest.param(6, marks=pytest.mark.slow)])
def test_realistic_study_metrics_equal_the_reference(corner):
    # the digital REALISTIC study (docs/digital.md sections 5-6): 10 s, metrics over
    # t >= 2 s, the nominal plant and (slow) two of the 32 +-20 % corners
    kw = dict(digital.REALISTIC)
    if corner is not None:
        kw.update(params=digital.corner_plants(pl.TABLE_I[1])[corner], model=pl.TABLE_I[1])
    r = pl.simulate(None if corner is not None else 1, "corrected", t_end=10.0, **kw)
    rows = reference_loop(r.scenario, r.t.size)
    assert_same_loop(r, rows)
    mine = reference_metrics(rows, y_d_of(rows), 2.0)
    assert_same_metrics(r, mine)
    assert r.metrics["oscillating"] is (mine["limit_cycle_um"] > 0.002)
    assert mine["max_abs_error_um"] < 0.02      # the study's target (docs/digital.md 6)


def test_the_coded_published_loop_amplifies_rounding_the_corrected_does_not():
    # why published-as-coded is compared over 0.2 s only: its loop amplifies a 1e-13 change
    # of its own initial h_hat about 1e9-fold within 0.5 s (the library against itself), so
    # two loops that agree to rounding part at about 0.3 s; the corrected law's loop keeps
    # the same change at its size (measured: 1.4e-4 V against 1.1e-13 V)
    gaps = {}
    for kind in ("published-as-coded", "corrected"):
        a = pl.simulate(set=1, controller=kind, t_end=0.5, **digital.REALISTIC)
        ic = a.scenario.initial
        b = pl.simulate(set=1, controller=kind, t_end=0.5, initial=ic._replace(h_hat=1e-13),
                        **digital.REALISTIC)
        gaps[kind] = np.max(np.abs(a.u_cmd - b.u_cmd))
    assert gaps["published-as-coded"] > 1e-6 and gaps["corrected"] < 1e-11


@pytest.mark.slow
@pytest.mark.parametrize("kind", [k for k in KINDS[1:] if k != "published-as-coded"])
def test_realistic_loop_10_s_equals_the_reference(kind):
    r = pl.simulate(set=1, controller=kind, t_end=10.0, **digital.REALISTIC)
    rows = reference_loop(r.scenario, r.t.size)
    assert_same_loop(r, rows)
    assert_same_metrics(r, reference_metrics(rows, y_d_of(rows), 2.0))
