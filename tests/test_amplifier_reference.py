"""The amplifier's bandwidth in the sampled loop against an independent reference (issue 16).

With ``Amplifier(bandwidth_hz=...)`` the stage is driven by the amplifier's output ``u_a``,
the first-order lag of the slew-limited DAC staircase with its rate clamped to the slew
rate (docs/digital.md section 1, step 3, and the ``Amplifier`` Notes):

    u_a' = clip(w_c (level - u_a), -slew, slew),  h' = f(h, u_a')  (1a),
    s' = F s + G (d_p u_a - h)     (the linear stage: (1b), creep, modes)

``reference.LaggedStageReference`` integrates exactly that in time with ``solve_ivp``
(DOP853, rtol 1e-12, the kinks ``h = 0`` and the clamp's knee as events): no closed-form
lag, no jump of (1a), no ZOH matrix. The library advances a sample in ``substeps``
substeps: ``u_a`` in closed form, ``h`` exactly along it, and the substep's midpoint
``v`` into the ZOH matrices (docs/digital.md section 1: "second order in the substep").
So the tolerance is the library's substep error, and the tests check its order: the gap to
the reference falls 4x per halving of the substep (measured 3.996-4.00), its Richardson
extrapolation ``(4 y_2n - y_n) / 3`` meets the reference to 4e-8 µm (at n = 40), and at
the default 10 substeps the gap is 2.5e-4 µm on the realistic stage (26 µm of motion,
10 V/ms, 2 kHz) and 3.2e-3 µm with no slew limit and 130 µm moves.

The reference's own integration error: rtol 1e-12 against 1e-13 moves it by 3e-9 µm.
"""

import math
import types

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import digital

import reference as R

TS = 1e-4
MODES = ((1000.0, 0.02), (3000.0, 0.02))
CREEP = ((0.03, 10.0),)
AMP = pl.Amplifier(u_min=-150.0, u_max=150.0, slew_V_per_ms=10.0, bits=16, bandwidth_hz=2000.0)
NO_ADC = types.SimpleNamespace(range_um=None, bits=None)


def _commands(n=150):
    """A command sequence (V) with a sine, noise and a 140 V plateau (slew-limited)."""
    cmds = 60.0 * np.sin(np.arange(n) * 0.07) + np.random.default_rng(1).normal(0.0, 5.0, n)
    cmds[20:30] = 140.0
    return cmds


def _reference_open_loop(amp, modes, creep, cmds, ic, disturbance=None):
    st = R.LaggedStageReference(pl.TABLE_I[1], TS, 1, amp, NO_ADC, modes, creep, ic.x, ic.h,
                                ic.u, disturbance=disturbance)
    rows = [(st.apply(c), st.position()) for c in cmds]
    return np.array(rows)


def _library_open_loop(amp, modes, creep, cmds, substeps, disturbance=None):
    sp = digital.SampledPlant(pl.TABLE_I[1], TS, 1, amplifier=amp, modes=modes, creep=creep,
                              substeps=substeps, n_samples=len(cmds) + 1,
                              disturbance=disturbance)
    rows = [(sp.apply(c), sp.position) for c in cmds]
    return np.array(rows)


@pytest.mark.parametrize("amp, modes, creep, bound", [
    (AMP, MODES, CREEP, 5e-4),
    (pl.Amplifier(u_min=-150.0, u_max=150.0, bandwidth_hz=2000.0), (), (), 5e-3),
])
def test_sampled_plant_through_the_amplifier_bandwidth_converges_to_the_reference(
        amp, modes, creep, bound):
    cmds = _commands()
    ic = pl.InitialConditions()
    ref = _reference_open_loop(amp, modes, creep, cmds, ic)
    lib = {n: _library_open_loop(amp, modes, creep, cmds, n) for n in (None, 10, 20, 40)}
    # the staircase (DAC, clip, slew steps) is the same, sample for sample
    np.testing.assert_array_equal(lib[None][:, 0], ref[:, 0])
    np.testing.assert_array_equal(lib[None], lib[10])       # the default is 10 substeps
    assert np.ptp(ref[:, 1]) > 20.0
    gap = {n: np.abs(lib[n][:, 1] - ref[:, 1]).max() for n in (10, 20, 40)}
    assert gap[10] <= bound                                   # the stated tolerance
    # second order in the substep: 4x per halving
    assert 3.6 < gap[10] / gap[20] < 4.4 and 3.6 < gap[20] / gap[40] < 4.4
    # and its Richardson extrapolation is the reference's trajectory
    rich = (4.0 * lib[40][:, 1] - lib[20][:, 1]) / 3.0
    assert np.abs(rich - ref[:, 1]).max() <= 2e-6 and np.abs(rich - ref[:, 1]).max() < 0.05 * gap[40]


def test_lagged_reference_tends_to_the_staircase_as_the_bandwidth_grows():
    # the reference's own check: with the lag 100x shorter than a sample and no slew limit,
    # it is the staircase stage of reference.StageReference (exact jump and ZOH), within
    # the lag's effect, which falls like 1 / w_c (measured 0.073 and 0.037 µm: the lag
    # delays each step of v by about 1 / w_c = 0.8 µs, x by that share of tau)
    cmds = _commands(60)
    gaps = []
    for f in (2e5, 4e5):
        amp = pl.Amplifier(u_min=-150.0, u_max=150.0, bandwidth_hz=f)
        lag = R.LaggedStageReference(pl.TABLE_I[1], TS, 1, amp, NO_ADC, (), (), 0.0, 0.0, 0.0)
        zoh = R.StageReference(pl.TABLE_I[1], TS, 1, amp, NO_ADC, (), (), 0.0, 0.0, 0.0)
        y = np.array([[lag.apply(c), lag.position(), zoh.apply(c), zoh.position()]
                      for c in cmds])
        gaps.append(np.abs(y[:, 1] - y[:, 3]).max())
        assert np.ptp(y[:, 3]) > 20.0
    assert gaps[0] < 0.1 and 1.8 < gaps[0] / gaps[1] < 2.2


# --- the closed loop: pl.simulate through the amplifier's bandwidth -----------------------

def _reference_loop(sc, n):
    ic = sc.initial
    p0 = pl.Reference()
    ref = types.SimpleNamespace(offset=p0.offset, amplitude=p0.amplitude,
                                frequency=p0.frequency, phase=p0.phase)
    stage = R.LaggedStageReference(sc.plant, sc.sample_time, sc.delay_samples, sc.amplifier,
                                   sc.sensor, sc.modes, sc.creep, ic.x, ic.h, ic.u,
                                   disturbance=sc.disturbance)
    ctrl = R.CorrectedLawReference(sc.model, sc.gains, sc.sample_time, sc.delay_samples,
                                   sc.amplifier, ref, ic.x_hat, ic.h_hat, ic.u)
    return R.sampled_loop(stage, ctrl, R.sensor_noise(sc.sensor, n), n)


def test_closed_loop_through_the_amplifier_bandwidth_converges_to_the_reference():
    # the realistic condition's blocks with a 2 kHz amplifier and no converters (so that the
    # loop's gap is the plant's substep error, not a converter code flipped by it):
    # pl.simulate's record against the reference loop, at 10 and 20 substeps
    kw = dict(digital.REALISTIC)
    kw["amplifier"] = pl.Amplifier(u_min=-150.0, u_max=150.0, slew_V_per_ms=10.0,
                                   bandwidth_hz=2000.0)
    kw["sensor"] = pl.Sensor(noise_um=0.01, seed=0)
    runs = {n: pl.simulate(set=1, controller="corrected", t_end=0.03, substeps=n, **kw)
            for n in (None, 20)}
    rows = _reference_loop(runs[None].scenario, runs[None].t.size)
    assert np.ptp(rows[:, 1]) > 1.0 and np.std(rows[:, 2] - rows[:, 1]) > 0.005
    gaps = {}
    for n, r in runs.items():
        np.testing.assert_array_equal(r.t, rows[:, 0])
        gaps[n] = {key: np.abs(col - rows[:, j]).max()
                   for key, col, j in (("y", r.y, 1), ("u_cmd", r.u_cmd, 3), ("u", r.u, 4))}
    assert gaps[None]["y"] <= 1e-4 and gaps[None]["u"] <= 1e-3
    for key in ("y", "u_cmd", "u"):
        assert 3.5 < gaps[None][key] / gaps[20][key] < 4.5, key


def test_realistic_loop_with_converters_through_the_bandwidth_equals_the_reference():
    # the whole realistic condition (16-bit ADC and DAC, noise, delay, slew, modes, creep)
    # with a 2 kHz amplifier: the plant's substep error (3.4e-5 µm at most) flips no ADC
    # code over these 300 samples (a flip needs y + n within that of a code edge, 3 nm
    # apart), so the readings are the same codes and the commands the same to rounding
    kw = dict(digital.REALISTIC)
    kw["amplifier"] = pl.Amplifier(u_min=-150.0, u_max=150.0, slew_V_per_ms=10.0, bits=16,
                                   bandwidth_hz=2000.0)
    r = pl.simulate(set=1, controller="corrected", t_end=0.03, **kw)
    rows = _reference_loop(r.scenario, r.t.size)
    assert np.ptp(rows[:, 1]) > 1.0
    flipped = np.nonzero(r.y_meas != rows[:, 2])[0]
    assert flipped.size == 0, f"an ADC code differs first at sample {flipped[:1]}"
    np.testing.assert_allclose(r.u_cmd, rows[:, 3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.u, rows[:, 4], rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.y, rows[:, 1], rtol=0, atol=1e-4)


# --- the disturbances' substep path (docs/digital.md section 1) ---------------------------
# delta_x enters (1b) and delta_h (1a); the library integrates delta_h exactly over each
# substep and puts the midpoint v (and delta_x) into the ZOH matrices: second order in the
# substep, like the bandwidth's path. The reference adds both to the same solve_ivp.

FAST = pl.Disturbance(x_offset=30.0, x_amplitude=500.0, x_omega=2 * math.pi * 500,
                      h_amplitude=200.0, h_omega=2 * math.pi * 300)
DELTA_H = pl.Disturbance(h_amplitude=200.0, h_omega=2 * math.pi * 300)
STAIRCASE = pl.Amplifier(u_min=-150.0, u_max=150.0, slew_V_per_ms=10.0)


def _substep_gaps(amp, dist, modes=(), creep=()):
    cmds = _commands()
    ic = pl.InitialConditions()
    ref = _reference_open_loop(amp, modes, creep, cmds, ic, dist)
    return {n: np.abs(_library_open_loop(amp, modes, creep, cmds, n, dist)[:, 1]
                      - ref[:, 1]).max() for n in (None, 20, 40)}


def test_disturbances_on_the_staircase_converge_to_the_reference_at_second_order():
    # 500 µm/s at 500 Hz into (1b), 200 µm/s at 300 Hz into (1a), no amplifier bandwidth:
    # measured 1.1e-5 / 2.7e-6 / 6.9e-7 µm at 10 / 20 / 40 substeps (4.00x)
    g = _substep_gaps(STAIRCASE, FAST)
    assert g[None] <= 2e-5
    assert 3.6 < g[None] / g[20] < 4.4 and 3.6 < g[20] / g[40] < 4.4


def test_bandwidth_with_delta_h_converges_to_the_reference():
    # the amplifier's lag and delta_h together on the realistic stage: within 5e-4 µm at the
    # default 10 substeps (measured 2.2e-4 / 5.3e-5 / 2.4e-5 µm at 10 / 20 / 40) and
    # converging, but the second halving gains only 2.16x (the first 4.11x, while the lag's
    # second-order term still dominates): a first-order term before (3s), see the next test
    g = _substep_gaps(AMP, DELTA_H, MODES, CREEP)
    assert g[None] <= 5e-4
    assert g[None] / g[20] > 1.8 and g[20] / g[40] > 1.8


def test_bandwidth_with_delta_h_converges_at_second_order():
    # advance_along's Strang splitting of (1a) along the output and delta_h's integral,
    # (3s); its Lie splitting before gave 4.11x, then 2.16x per halving (first order)
    g = _substep_gaps(AMP, DELTA_H, MODES, CREEP)
    assert 3.6 < g[None] / g[20] < 4.4 and 3.6 < g[20] / g[40] < 4.4


def test_realistic_loop_under_the_papers_disturbance_equals_the_reference():
    # pl.simulate(disturbance="paper") on the realistic condition (converters on, no
    # bandwidth): the substeps' error is 1e-9 µm, so the codes are the same and the
    # commands the reference's to rounding
    r = pl.simulate(set=1, controller="corrected", disturbance="paper", t_end=0.05,
                    **digital.REALISTIC)
    rows = _reference_loop(r.scenario, r.t.size)
    assert r.scenario.disturbance == pl.DISTURBANCES["paper"]
    np.testing.assert_array_equal(r.y_meas, rows[:, 2])
    np.testing.assert_allclose(r.u_cmd, rows[:, 3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.y, rows[:, 1], rtol=0, atol=1e-8)
