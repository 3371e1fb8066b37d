"""Sampled-data loop: exact plant blocks, sensor and amplifier, the digital law, the
Controller's equivalence with the simulation, the loop analysis and the issue's targets.

The targets (issue "digital controller") use the realistic condition of
``piezoloop.digital.REALISTIC``: Ts = 1e-4 s, one sample of delay, 10 nm RMS
noise, 16-bit ADC over ±100 µm, 16-bit DAC over ±150 V, ±150 V, 10 V/ms,
modes (1 kHz, 0.02) and (3 kHz, 0.02), creep (0.03, 10 s); set 1, the paper's
reference 80 sin(0.2 pi t) µm and initial conditions, metrics over t >= 2 s.
"""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.signal import cont2discrete

import piezoloop as pl
from piezoloop import TABLE_I, Gains, PiezoloopError, analysis, digital, sampled
from piezoloop import _digital_kernels as DK

SET1 = TABLE_I[1]
MODES = ((1000.0, 0.02), (3000.0, 0.02))
_cache = {}


def realistic(**kw):
    key = tuple(sorted((k, repr(v)) for k, v in kw.items()))
    if key not in _cache:
        opts = dict(digital.REALISTIC, warn=False)
        opts.update(kw)
        _cache[key] = sampled.simulate_sampled(1, **opts)
    return _cache[key]


# --- plant blocks ------------------------------------------------------------------------

def bw_rk(h0, du, p):
    """(1a) in the voltage domain, integrated finely: dh/du = h_dot / u_dot along a
    monotone path, with h_dot from the continuous kernels' ``bouc_wen_rate``."""
    s = math.copysign(1.0, du)

    def rhs(u, h):
        return [DK.bouc_wen_rate.py_func(h[0], s, p.A_bw, p.B_bw, p.G_bw) / s]

    sol = solve_ivp(rhs, (0.0, du), [h0], method="DOP853", rtol=1e-13, atol=1e-14)
    return sol.y[0, -1]


@pytest.mark.parametrize("jump", [DK.bw_jump, DK.bw_jump.py_func], ids=["compiled", "py_func"])
@pytest.mark.parametrize("set_number", [1, 2, 3, 4])
@pytest.mark.parametrize("h0, du", [(-2.0, 10.0), (5.0, -20.0), (-30.0, 150.0), (0.0, 3.0),
                                    (0.0, -3.0), (10.0, 1e-6), (-1e-3, 40.0), (20.0, -300.0)])
def test_bw_jump_equals_fine_integration_of_1a_in_u(jump, set_number, h0, du):
    p = TABLE_I[set_number]
    assert jump(h0, du, p.A_bw, p.B_bw, p.G_bw) == pytest.approx(bw_rk(h0, du, p), abs=1e-10,
                                                                 rel=1e-10)


@given(st.floats(-60, 60), st.floats(-100, 100))
def test_bw_jump_crosses_zero_once_and_composes(h0, du):
    p = SET1
    full = DK.bw_jump(h0, du, p.A_bw, p.B_bw, p.G_bw)
    half = DK.bw_jump(DK.bw_jump(h0, du / 2, p.A_bw, p.B_bw, p.G_bw), du / 2, p.A_bw, p.B_bw,
                      p.G_bw)
    # a monotone path split in two gives the same state (rate independence of (1a))
    assert half == pytest.approx(full, abs=1e-11, rel=1e-11)
    assert DK.bw_jump(h0, 0.0, p.A_bw, p.B_bw, p.G_bw) == h0


def _segment_exact(h, du, p):
    """(1a) inside one region, h + (a - k h)(1 - e^(-k rho))/k, in 120-digit decimals
    (enough for k = B_bw - G_bw and the products of doubles to be exact)."""
    from decimal import Decimal, localcontext

    with localcontext() as ctx:
        ctx.prec = 120
        s = 1 if du > 0 else -1
        sigma = 1 if h > 0 else -1
        a = s * Decimal(p.A_bw)
        k = Decimal(p.B_bw) + s * sigma * Decimal(p.G_bw)
        rho, hd = abs(Decimal(du)), Decimal(h)
        inc = a * rho if k == 0 else (a - k * hd) * (1 - (-k * rho).exp()) / k
        return hd + inc, inc


@pytest.mark.parametrize("jump", [DK.model_jump, DK.model_jump.py_func],
                         ids=["compiled", "py_func"])
@pytest.mark.parametrize("set_number", [1, 2, 3, 4])
def test_model_jump_is_bw_jump_within_rounding(jump, set_number):
    """The controllers' jump: its series for short moves is within 3 ulps of the move's
    increment (and half an ulp of the result) of the exact (1a), as bw_jump's expm1 is;
    crossings, h = 0, long moves and du = 0 are bw_jump's own bits."""
    from decimal import Decimal

    p = TABLE_I[set_number]
    rng = np.random.default_rng(22)
    eps = np.finfo(float).eps
    n_series = 0
    for h, du in zip(rng.uniform(-40.0, 40.0, 3000), rng.uniform(-2.5, 2.5, 3000) ** 3):
        got = jump(h, du, p.A_bw, p.B_bw, p.G_bw)
        ref = DK.bw_jump(h, du, p.A_bw, p.B_bw, p.G_bw)
        k = p.B_bw + np.sign(du) * np.sign(h) * p.G_bw
        if abs(k * du) > DK.MODEL_SERIES_MAX or ref * h <= 0.0:
            assert got == ref            # a long move or a crossing: bw_jump itself
            continue
        n_series += 1
        exact, inc = _segment_exact(h, du, p)
        bound = 3 * eps * abs(float(inc)) + 0.5 * np.spacing(abs(float(exact)))
        assert float(abs(Decimal(got) - exact)) <= bound, (h, du)
        assert float(abs(Decimal(ref) - exact)) <= bound, (h, du)
    assert 1000 < n_series < 3000       # both paths taken
    for h, du in ((0.0, 0.7), (0.0, -0.7), (3.0, 0.0), (-2.0, 0.0)):
        assert jump(h, du, p.A_bw, p.B_bw, p.G_bw) == DK.bw_jump(h, du, p.A_bw, p.B_bw, p.G_bw)
    assert math.isnan(jump(math.nan, 0.5, p.A_bw, p.B_bw, p.G_bw))


def test_stage_zoh_equals_scipy_cont2discrete():
    sys = digital.linear_plant(1e-3, MODES, ((0.03, 10.0),), sensor_bandwidth_hz=5e3)
    Phi, Gam = digital.zoh(sys, 1e-4)
    Ad, Bd, *_ = cont2discrete((np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C),
                                np.zeros((2, 2))), 1e-4, method="zoh")
    np.testing.assert_allclose(Phi, Ad, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Gam, Bd, rtol=1e-10, atol=1e-14)


def test_linear_plant_dc_gain_and_creep_step():
    import control
    sys = digital.linear_plant(1e-3, MODES, ((0.03, 10.0), (0.01, 1.0)))
    # unit-DC-gain modes: a step of v settles at 1 + sum of the creep gains
    assert control.dcgain(sys)[0, 0] == pytest.approx(1.04, rel=1e-12)
    from scipy.linalg import expm
    one = digital.linear_plant(1e-3, (), ((0.03, 10.0),))
    A, B, C = (np.asarray(m) for m in (one.A, one.B, one.C))
    for t in (5e-3, 2.0, 20.0):
        # step response C A^-1 (e^{At} - I) B
        y = (C[0] @ np.linalg.solve(A, (expm(A * t) - np.eye(2)) @ B[:, 0]))
        assert y == pytest.approx(1.0 - np.exp(-t / 1e-3) + 0.03 * (1 - np.exp(-t / 10.0)),
                                  rel=1e-9)


def test_sensor_bandwidth_is_a_first_order_lag_of_the_true_position():
    """A stage at rest at 3 µm, sensed through 1 kHz: the reading follows a step of v
    as the cascade of the stage pole and the filter pole, and reads 3 µm at rest."""
    sensor = pl.Sensor(bandwidth_hz=1000.0)
    stage = digital.SampledPlant(SET1, 1e-4, 0, sensor=sensor, n_samples=100,
                                 initial=pl.InitialConditions(x=3.0, h=0.0, u=0.0))
    assert stage.measure() == stage.position == 3.0
    u = 10.0
    h1 = DK.bw_jump(0.0, u, SET1.A_bw, SET1.B_bw, SET1.G_bw)
    v = SET1.d_p * u - h1
    a, b = 1.0 / SET1.tau, 2 * math.pi * 1000.0
    for k in range(1, 20):
        stage.apply(u)
        t = k * 1e-4
        x = v + (3.0 - v) * math.exp(-a * t)
        f = v + (3.0 - v) * (b * math.exp(-a * t) - a * math.exp(-b * t)) / (b - a)
        assert stage.position == pytest.approx(x, rel=1e-12)
        assert stage.measure() == pytest.approx(f, rel=1e-11)


def test_amplifier_bandwidth_runs_close_to_the_staircase():
    """A 20 kHz amplifier lag barely changes the loop; the plant then takes substeps."""
    fast = sampled.simulate_sampled(1, sample_time=1e-4, delay_samples=1, t_end=3.0, warn=False,
                                    amplifier=pl.Amplifier(bandwidth_hz=2e4))
    zoh_ = sampled.simulate_sampled(1, sample_time=1e-4, delay_samples=1, t_end=3.0, warn=False)
    assert fast.metrics["max_abs_error_um"] < 0.002
    assert np.max(np.abs(fast.y - zoh_.y)) < 0.05


def test_one_sample_of_the_stage_is_exact_zoh():
    """No delta_h, no bandwidth: one substep per sample; x follows the exact (1b) solution."""
    p = SET1
    stage = digital.SampledPlant(p, 1e-4, delay_samples=0, n_samples=10)
    assert stage.pp.n_sub == 1
    x0, h0 = stage.position, stage.h
    stage.apply(7.0)
    h1 = DK.bw_jump(h0, 7.0, p.A_bw, p.B_bw, p.G_bw)
    v = p.d_p * 7.0 - h1
    expect = v + (x0 - v) * math.exp(-1e-4 / p.tau)
    assert stage.h == h1
    assert stage.position == pytest.approx(expect, rel=1e-13)


def test_amp_lag_matches_the_rate_clamped_lag_ode():
    wc, slew = 2 * math.pi * 2e3, 1e4
    for u0, level, dt in ((0.0, 5.0, 3e-4), (1.0, 0.9, 1e-4), (3.0, -2.0, 5e-5)):
        sol = solve_ivp(lambda t, u: [min(max(wc * (level - u[0]), -slew), slew)], (0, dt),
                        [u0], method="DOP853", rtol=1e-12, atol=1e-13, max_step=dt / 200)
        assert DK.amp_lag(u0, level, dt, wc, slew) == pytest.approx(sol.y[0, -1], abs=1e-9)


@pytest.mark.parametrize("make", [
    lambda S: S.Sine(80.0, 0.1),
    lambda S: S.MultiSine((10.0, 3.0), (0.5, 2.0), (0.1, 1.0), offset=5.0),
    lambda S: S.Triangle(40.0, 0.5),
    lambda S: S.Steps((0.1, 0.6), (20.0, -5.0), rise_time=0.2, initial=1.0),
], ids=["sine", "multisine", "triangle", "steps"])
def test_kernel_reference_equals_the_signal_pack_reference(make):
    from piezoloop import signals
    pack = make(signals).kernel_pack()
    t = np.linspace(-0.3, 4.7, 977)
    v, v1, v2 = signals.evaluate_pack(pack, t)
    got = np.array([DK.signal_eval(pack, 0, float(tk)) for tk in t])
    scale = max(1.0, np.max(np.abs(v2)))
    np.testing.assert_allclose(got[:, 0], v, atol=1e-9)
    np.testing.assert_allclose(got[:, 1], v1, atol=1e-9 * scale)
    np.testing.assert_allclose(got[:, 2], v2, atol=1e-9 * scale)


ROT_BOUND = (DK.ROT_EXACT_EVERY + 1.0) * 3.0 * 2.0 ** -53   # (3r), with the preview's one


@pytest.mark.parametrize("kind, w", [("corrected", 0.2 * math.pi),
                                     ("corrected-preview", 0.2 * math.pi),
                                     ("corrected", 2 * math.pi * 37.0)])
def test_the_rotated_reference_stays_within_its_bound_of_libm(kind, w):
    """(3r): the step's sin and cos of a one-sine reference's phase (a rotation a sample,
    libm's every ROT_EXACT_EVERY samples) stay within the drift bound of libm's, are
    libm's bits at the exact samples, and y_d follows; over 3000 samples, any frequency."""
    from piezoloop import signals
    ph, a, off = 0.3, 80.0, 2.0
    ctrl = pl.Controller(kind, model=SET1, sample_time=1e-4, delay_samples=1,
                         reference=signals.Sine(a, w / (2 * math.pi), phase=ph, offset=off))
    cs, cp = ctrl.state, ctrl.pack
    assert cp[DK.CP_ROT] == 1.0
    w, ph = cp[DK.CP_REF + 4], cp[DK.CP_REF + 5]      # the pack's, as the kernel reads them
    err = []
    for k in range(3000):
        ctrl.step(3.0 + 0.5 * math.sin(1e-3 * k))
        t = float(k) * cp[DK.CP_TS]
        sn, cn = math.sin(w * t + ph), math.cos(w * t + ph)
        if k % DK.ROT_EXACT_EVERY == 0:
            assert (cs[DK.CS_SIN], cs[DK.CS_COS]) == (sn, cn)
        # libm's own values carry the rounding of their argument w t + phase (at this
        # sample and at the last exact one): 2 ulps of it each
        bound = ROT_BOUND + 4.0 * 2.0 ** -53 * (abs(w * t) + abs(ph))
        e = max(abs(cs[DK.CS_SIN] - sn), abs(cs[DK.CS_COS] - cn))
        assert e <= bound, k
        err.append(e)
        assert abs(cs[DK.CS_Y_D] - (off + a * sn)) <= a * bound + 4.0 * 2.0 ** -53 * (off + a)
    assert max(err) > 0.0                       # the rotation did act between the exact samples


def test_the_rotation_restarts_exactly_after_a_jump_in_the_sample_index():
    ctrl = pl.Controller("corrected", model=SET1, sample_time=1e-4, delay_samples=1)
    for _ in range(5):
        ctrl.step(1.0)
    ctrl.state[DK.CS_K] = 12345.0               # not the last sample plus one: libm's again
    ctrl.step(1.0)
    w, ph = ctrl.pack[DK.CP_REF + 4], ctrl.pack[DK.CP_REF + 5]
    assert ctrl.state[DK.CS_SIN] == math.sin(w * (12345.0 * 1e-4) + ph)


def test_the_controller_with_rotation_commands_what_it_did_with_libm_every_sample():
    """Switching (3r) off in the pack gives the exact sin, cos every sample: the realistic
    10 s replay's commands agree to 1e-9 V (the DAC step is 4.6e-3 V)."""
    res = realistic(t_end=10.0)
    # contiguous, as Controller.steps hands it: a strided column is a signature of its own
    y, ua = np.ascontiguousarray(res.y_meas), np.concatenate([[0.0], res.u[:-1]])
    out = []
    for rot in (1.0, 0.0):
        ctrl = pl.Controller("corrected", model=SET1, sample_time=1e-4, delay_samples=1,
                             amplifier=digital.REALISTIC["amplifier"])
        ctrl.pack[DK.CP_ROT] = rot
        o = np.empty_like(y)
        DK.controller_steps(ctrl.state, ctrl.pack, y, ua, o)
        out.append(o)
    assert np.abs(out[0] - out[1]).max() <= 1e-9
    assert np.any(out[0] != out[1])


def test_signal_layout_constants_agree():
    from piezoloop import signals
    assert (DK.SIG_SINES, DK.SIG_PPOLY) == (signals.SIG_SINES, signals.SIG_PPOLY)


def test_a_signal_reference_drives_the_digital_loop():
    from piezoloop import signals
    r = sampled.simulate_sampled(1, sample_time=1e-4, delay_samples=0, t_end=6.0, warn=False,
                                 reference=signals.Triangle(40.0, 0.5))
    v, _, _ = signals.evaluate_pack(signals.Triangle(40.0, 0.5).kernel_pack(), r.t)
    assert np.array_equal(r.y_d, v) or np.max(np.abs(r.y_d - v)) < 1e-12
    assert r.metrics["max_abs_error_um"] < 0.01


# --- sensor and amplifier --------------------------------------------------------------

def test_the_compiled_converter_clips_far_out_of_range_values_to_the_right_rail():
    # numba's math.floor returns an int64: a value beyond 2^63 codes wrapped to -2^63 and
    # read as the bottom rail (1e19 V -> -100 V) until the value was clipped first
    from piezoloop import _digital_kernels as DK
    q = 200.0 / 2 ** 16
    for v in (150.0, 1e15, 1e19, 1e300, math.inf, -1e19, -1e300, -math.inf, 42.123):
        assert DK.quantise(v, -100.0, 100.0, q) == DK.quantise.py_func(v, -100.0, 100.0, q)
    assert DK.quantise(1e300, -100.0, 100.0, q) == 100.0 - q
    assert DK.amp_level(1e300, 0.0, -100.0, 100.0, q, 1e9) == 100.0 - q


def test_sensor_quantises_clips_and_seeds_its_noise():
    s = pl.Sensor(bits=16, range_um=(-100.0, 100.0))
    q = 200.0 / 2 ** 16
    assert s.quantum_um == q
    y = np.linspace(-99.0, 99.0, 2001)
    r = s.read(y)
    assert np.max(np.abs(r - y)) <= q / 2 + 1e-12
    np.testing.assert_allclose((r + 100.0) / q, np.round((r + 100.0) / q), atol=1e-6)
    assert s.read(150.0) == pytest.approx(100.0 - q) and s.read(-150.0) == -100.0
    n1, n2 = pl.Sensor(noise_um=0.01, seed=3).noise(20000), pl.Sensor(noise_um=0.01, seed=3).noise(20000)
    assert np.array_equal(n1, n2)
    assert not np.array_equal(n1, pl.Sensor(noise_um=0.01, seed=4).noise(20000))
    assert np.std(n1) == pytest.approx(0.01, rel=0.03)


def test_noise_reaches_the_record_and_is_reproducible():
    a = realistic()
    b = sampled.simulate_sampled(1, **dict(digital.REALISTIC, warn=False))
    assert np.array_equal(a.y_meas, b.y_meas) and np.array_equal(a.y, b.y)
    q = 200.0 / 2 ** 16
    codes = (a.y_meas + 100.0) / q
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-6)
    # the reading is the true position plus about 10 nm of noise (the modes
    # are sensed too: the sensor has no bandwidth here)
    assert np.std(a.y_meas - a.y) == pytest.approx(0.01, rel=0.1)


def test_amplifier_dac_clip_and_slew():
    amp = pl.Amplifier(u_min=-150.0, u_max=150.0, slew_V_per_ms=10.0, bits=16)
    q = 300.0 / 2 ** 16
    ap = amp.pack()
    lvl = DK.amp_level(1.234567, 1.2, ap[0], ap[1], ap[3], 1.0)
    assert abs(lvl - 1.234567) <= q / 2 and ((lvl + 150.0) / q) == pytest.approx(round((lvl + 150) / q))
    assert DK.amp_level(400.0, 149.5, ap[0], ap[1], ap[3], 10.0) == pytest.approx(150.0 - q)
    assert DK.amp_level(-400.0, -149.5, ap[0], ap[1], ap[3], 10.0) == -150.0
    # slew: a step of 100 V moves the staircase by at most slew * Ts per sample
    assert DK.amp_level(100.0, 0.0, ap[0], ap[1], ap[3], 1e4 * 1e-4) == 1.0
    uni = pl.Amplifier(u_min=0.0, u_max=150.0)
    up = uni.pack()
    assert DK.amp_level(-5.0, 3.0, up[0], up[1], up[3], math.inf) == 0.0
    r = realistic()
    assert np.max(np.abs(np.diff(r.u))) <= 1e4 * 1e-4 + 1e-12
    assert np.all(np.abs(r.u) <= 150.0)


def test_saturation_freezes_the_integral_and_clips_the_voltage():
    """A ±20 V amplifier cannot follow 80 µm: u sits at the limit, xi does not wind up."""
    amp = pl.Amplifier(u_min=-20.0, u_max=20.0)
    r = sampled.simulate_sampled(1, sample_time=1e-4, delay_samples=1, amplifier=amp,
                                 t_end=4.0, warn=False)
    assert np.max(np.abs(r.u)) <= 20.0 and np.max(np.abs(r.u_cmd)) <= 20.0
    at_limit = np.abs(r.u_cmd) >= 20.0
    assert at_limit.sum() > 1000
    frozen = at_limit[1:] & at_limit[:-1]
    assert np.all(np.diff(r.xi)[frozen[:len(r.xi) - 1]] == 0.0)
    wound = sampled.simulate_sampled(1, sample_time=1e-4, delay_samples=1, amplifier=amp,
                                     t_end=4.0, warn=False, freeze_integral=False)
    assert np.max(np.abs(wound.xi)) > 10 * np.max(np.abs(r.xi))


def test_slew_clamp_bounds_the_command_rate():
    amp = pl.Amplifier(slew_V_per_ms=1.0)
    r = sampled.simulate_sampled(1, sample_time=1e-4, delay_samples=1, amplifier=amp,
                                 t_end=1.0, warn=False)
    assert np.max(np.abs(r.u_dot)) <= 1e3 * (1 + 1e-12)
    assert np.max(np.abs(np.diff(r.u))) <= 1e3 * 1e-4 + 1e-12


# --- the digital law and the driver --------------------------------------------------------

def test_tiny_sample_time_approaches_the_continuous_loop():
    """With the paper's gains, no delay and ideal converters, Ts -> 0 gives simulate()'s y."""
    t_end = 0.5
    cont = pl.simulate(1, t_end=t_end, dt=1e-5, warn=False)
    errs = []
    for Ts in (1e-5, 1e-6):
        r = pl.simulate(1, t_end=t_end, sample_time=Ts, delay_samples=0, gains=Gains(),
                        warn=False)
        step = int(round(1e-5 / Ts))
        errs.append(np.max(np.abs(r.y[::step] - cont.y)))
    assert errs[1] < 0.2 * errs[0]
    assert errs[1] < 1e-3


def test_simulate_dispatches_and_keeps_continuous_defaults():
    r = pl.simulate(1, t_end=0.01, sample_time=1e-4, warn=False)
    assert isinstance(r, pl.Result) and r.sampled and r.u_cmd.shape == r.t.shape
    assert r.scenario.gains == digital.DIGITAL_GAINS
    c = pl.simulate(1, t_end=0.01, warn=False, sample_time=0)
    assert c.scenario.gains == Gains()
    with pytest.raises(TypeError):
        pl.simulate(1, t_end=0.01, sample_time=1e-4, kappa_9=1.0)
    with pytest.raises(PiezoloopError):
        pl.simulate(1, "open-loop", t_end=0.01, sample_time=1e-4)
    with pytest.raises(PiezoloopError):
        pl.simulate(1, t_end=0.01, sample_time=1e-4, delay_samples=-1)
    with pytest.raises(PiezoloopError):
        pl.Sensor(bits=12)
    with pytest.raises(PiezoloopError):
        pl.Amplifier(u_min=1.0, u_max=-1.0)
    with pytest.raises(PiezoloopError):
        pl.simulate(1, t_end=0.01, sample_time=1e-4, modes=[(1000.0, -0.1)])


def test_observer_is_driven_by_the_applied_voltage():
    """With a coarse DAC the observer's h_hat follows the quantised staircase, not u_cmd."""
    amp = pl.Amplifier(u_min=-150.0, u_max=150.0, bits=10)
    r = sampled.simulate_sampled(1, sample_time=1e-4, delay_samples=1, amplifier=amp,
                                 t_end=3.0, warn=False)
    assert r.metrics["max_abs_error_um"] < 0.5
    # the observer's h_hat stays within a DAC step's worth of h
    assert np.max(np.abs(r.h_hat[10000:] - r.h[10000:])) < 0.5


def test_discrete_observer_is_the_zoh_of_observer_4():
    """Its transition matrix has the eigenvalues exp(Ts eig(M)) of the paper's error
    matrix M (observer.error_matrix), and its input response equals solve_ivp of (4)'s
    linear part with u and y held."""
    from piezoloop import observer
    Ts, theta = 1e-4, 300.0
    Phi, Gam = digital.observer_zoh(SET1, theta, Ts)
    ev = np.sort_complex(np.linalg.eigvals(Phi))
    expect = np.sort_complex(np.exp(Ts * observer.error_rates(theta, SET1.A, SET1.B)))
    np.testing.assert_allclose(ev, expect, rtol=1e-12)
    u, y, z0 = 12.0, 7.0, np.array([3.0, -2.0])
    F = np.array([[SET1.A - 2 * theta, -SET1.B], [theta ** 2 / SET1.B, 0.0]])
    G = np.array([[SET1.B * SET1.d_p, 2 * theta], [0.0, -theta ** 2 / SET1.B]])
    sol = solve_ivp(lambda t, z: F @ z + G @ [u, y], (0, Ts), z0, method="DOP853", rtol=1e-13,
                    atol=1e-13)
    np.testing.assert_allclose(Phi @ z0 + Gam @ [u, y], sol.y[:, -1], rtol=1e-10, atol=1e-11)


def test_the_dither_is_not_taken_for_a_limit_cycle():
    """Set 2 under the paper's disturbances: the dither (C7) acts about 3 s and puts a
    500 Hz line on the error; that line is not an oscillation."""
    r = sampled.simulate_sampled(2, "corrected", "paper", sample_time=1e-4, delay_samples=0,
                                 warn=False)
    assert 2.0 < r.metrics["dither_s"] < 4.0
    assert not r.metrics["oscillating"]
    assert r.metrics["max_abs_error_um"] < 0.02
    t = np.arange(20000) * 1e-4
    line = 0.01 * np.sin(2 * np.pi * 500.0 * t)
    assert digital.limit_cycle(t, line, 0.0)[0] == pytest.approx(0.01, rel=0.16)
    assert digital.limit_cycle(t, line, 0.0, exclude_hz=500.0)[0] < 1e-4


def test_the_references_harmonics_are_not_a_limit_cycle_but_a_line_between_them_is():
    """The tracking error of a 50 Hz reference on a hysteretic plant has lines at its odd
    harmonics (250 Hz and up); they are not an oscillation. A line at 730 Hz, between
    harmonics, still is."""
    t = np.arange(2 ** 15) * 1e-4
    harmonics = sum(0.02 / k * np.sin(2 * np.pi * 50.0 * k * t + k) for k in (1, 3, 5, 7))
    amp, f = digital.limit_cycle(t, harmonics, 0.0)
    assert amp > digital.LIMIT_CYCLE_UM and f == pytest.approx(250.0, abs=1.0)
    amp, _ = digital.limit_cycle(t, harmonics, 0.0, reference_hz=50.0)
    assert amp < 0.05 * digital.LIMIT_CYCLE_UM
    cycle = harmonics + 0.003 * np.sin(2 * np.pi * 730.0 * t)
    amp, f = digital.limit_cycle(t, cycle, 0.0, reference_hz=50.0)
    assert amp == pytest.approx(0.003, rel=0.16) and f == pytest.approx(730.0, abs=1.0)


def test_the_limit_cycle_line_is_the_largest_bin_of_the_windowed_spectrum():
    """``limit_cycle`` picks its line on |X|^2, then |X| among the bins within rounding of
    the largest: the same (amplitude, frequency) as the argmax of numpy's |rfft| of the
    Hann-windowed error over the band (the formula it replaced), for noise with lines; an
    error with a NaN sample gives a NaN amplitude, not an exception; all zeros give 0."""
    rng = np.random.default_rng(7)
    n = 2 ** 14
    t = np.arange(n) * 1e-4
    for _ in range(20):
        e = rng.normal(scale=10.0 ** rng.uniform(-4, -1), size=n)
        for f_line in rng.uniform(50.0, 4000.0, size=3):
            e += rng.uniform(0.0, 0.01) * np.sin(2 * np.pi * f_line * t + rng.uniform(0, 6))
        w = np.hanning(n)
        spec = np.abs(np.fft.rfft((e - e.mean()) * w)) * 2.0 / w.sum()
        freq = np.fft.rfftfreq(n, 1e-4)
        band = freq >= digital.LIMIT_CYCLE_HZ
        k = np.argmax(spec[band])
        assert digital.limit_cycle(t, e, 0.0) == (spec[band][k], freq[band][k])
    bad = e.copy()
    bad[5000] = np.nan
    with np.errstate(invalid="ignore"):
        amp, f = digital.limit_cycle(t, bad, 0.0)
    assert math.isnan(amp) and f >= digital.LIMIT_CYCLE_HZ
    amp, f = digital.limit_cycle(t, np.zeros(n), 0.0)
    assert amp == 0.0 and f >= digital.LIMIT_CYCLE_HZ


@pytest.mark.parametrize("n_periods, offset", [(5, 0.5), (2, 0.5), (2, 0.2), (9, 0.1)])
def test_dense_harmonics_are_averaged_out_and_a_line_between_them_is_kept(n_periods, offset):
    """A 10 Hz reference's harmonics 10 Hz apart in a short window (4 bins apart at
    0.5 s: too dense for the bin mask) are the periodic part of the error and are removed
    by averaging the window's periods; a line a fraction ``offset`` of the way between two
    harmonics keeps at least |sin(pi offset)| of its amplitude (all of it at 0.5)."""
    t = np.arange(1000 * n_periods + 37) * 1e-4         # not a whole number of periods
    harmonics = sum(0.1 / k * np.sin(2 * np.pi * 10.0 * k * t + k)
                    for k in range(1, 60, 2))           # odd harmonics to 590 Hz
    amp, f = digital.limit_cycle(t, harmonics, 0.0)
    assert amp > digital.LIMIT_CYCLE_UM                 # unmasked: a false oscillation
    amp, _ = digital.limit_cycle(t, harmonics, 0.0, reference_hz=10.0)
    assert amp < 1e-12
    f_line = 10.0 * (31 + offset)
    cycle = harmonics + 0.005 * np.sin(2 * np.pi * f_line * t + 0.3)
    amp, f = digital.limit_cycle(t, cycle, 0.0, reference_hz=10.0)
    assert f == pytest.approx(f_line, abs=10.0 / n_periods)
    kept = math.sin(math.pi * offset) if n_periods == 2 else 0.8
    assert 0.85 * kept * 0.005 <= amp <= 1.16 * 0.005


def test_ten_hz_triangle_rows_do_not_oscillate():
    """Regression (issue 20): every controller's 10 Hz triangle over 80 % of the stroke was
    flagged oscillating at 209.96 Hz, the reference's 21st harmonic (8-28 nm), the open-loop
    feedforward's too; what is left above 200 Hz after the periods' average is 0.3 nm of
    noise for the closed loops."""
    from piezoloop import benchmark_suite as S
    case = next(c for c in S.references() if c.name == "triangle 10 Hz 80 %")
    for controller in ("feedforward", "corrected-notch"):
        r = S.run_one(controller, case, "realistic", 2)
        assert r.metrics["oscillating"] is False
        assert S.row_metrics(case, r)["oscillating"] is False
        assert r.metrics["limit_cycle_um"] < 0.25 * digital.LIMIT_CYCLE_UM


def test_open_loop_feedforward_on_the_pi_plant_does_not_oscillate():
    """Regression: the benchmark flagged the open-loop feedforward's 50 Hz row on the
    Prandtl-Ishlinskii plant as oscillating, at 249 Hz (the reference's 5th harmonic)."""
    from piezoloop import benchmark_suite as S
    case = next(c for c in S.references() if c.name == "sine 50 Hz")
    r = S.run_one("feedforward", case, "pi-plant", 1)
    assert r.metrics["oscillating"] is False
    assert S.row_metrics(case, r)["oscillating"] is False
    # the harmonics are there: without the reference's fundamental they would be flagged
    t, e = np.asarray(r.t), np.asarray(r.y - r.y_d)
    amp, f = digital.limit_cycle(t, e, S.METRICS_FROM_S)
    assert amp > digital.LIMIT_CYCLE_UM and abs(f / 50.0 - round(f / 50.0)) < 0.05


# --- Controller.step: the same compiled code ---------------------------------------------

@pytest.mark.parametrize("delay", [0, 1, 2])
def test_controller_step_closed_by_hand_reproduces_the_simulation(delay):
    opts = dict(digital.REALISTIC, delay_samples=delay)
    t_end = 0.3
    sim = sampled.simulate_sampled(1, t_end=t_end, warn=False, disturbance="paper", **opts)
    n = sim.t.size
    ctrl = pl.Controller("corrected", model=SET1, sample_time=opts["sample_time"],
                         amplifier=opts["amplifier"], delay_samples=delay)
    stage = digital.SampledPlant(SET1, opts["sample_time"], delay, amplifier=opts["amplifier"],
                                 sensor=opts["sensor"], modes=opts["modes"],
                                 creep=opts["creep"], disturbance=pl.DISTURBANCES["paper"],
                                 n_samples=n)
    y_true, u_cmd = np.empty(n), np.empty(n)
    for k in range(n):
        y_true[k] = stage.position
        u_cmd[k] = ctrl.step(stage.measure())   # the controller's own amplifier model
        stage.apply(u_cmd[k])
    assert np.array_equal(u_cmd, sim.u_cmd)
    assert np.array_equal(y_true, sim.y)


def test_controller_reset_and_reported_voltage():
    ctrl = pl.Controller("corrected", model=SET1, sample_time=1e-4)
    a = [ctrl.step(3.0 + 0.01 * k) for k in range(50)]
    ctrl.reset()
    b = [ctrl.step(3.0 + 0.01 * k) for k in range(50)]
    assert a == b
    ctrl.reset()
    c = [ctrl.step(3.0 + 0.01 * k, u_applied=a[k - 2] if k >= 2 else 0.0) for k in range(50)]
    assert c == a    # reporting what the model predicts changes nothing
    ctrl.reset()
    assert [type(ctrl).step(ctrl, 3.0 + 0.01 * k) for k in range(50)] == a  # the method
    with pytest.raises(TypeError):
        pl.Controller("corrected", model=SET1, kapa=1.0)
    with pytest.raises(PiezoloopError):
        pl.Controller("open-loop", model=SET1)


def test_compiled_step_is_callable_from_numba():
    from numba import njit

    step = digital.controller_step_kernel

    @njit
    def loop(cs, cp, ys):
        out = np.empty(ys.shape[0])
        for i in range(ys.shape[0]):
            out[i] = step(cs, cp, ys[i], math.nan)
        return out

    ctrl = pl.Controller("corrected", model=SET1, sample_time=1e-4)
    ys = 3.0 + np.linspace(0, 1, 100)
    a = loop(ctrl.state, ctrl.pack, ys)
    ctrl.reset()
    assert np.array_equal(a, [ctrl.step(y) for y in ys])


def test_controller_step_cfunc_equals_the_kernel():
    import ctypes
    cf = digital.controller_step_cfunc()
    ctrl = pl.Controller("corrected", model=SET1, sample_time=1e-4,
                         amplifier=digital.REALISTIC["amplifier"])
    ys = 3.0 + np.linspace(0, 2, 300)
    a = [ctrl.step(y) for y in ys]
    ctrl.reset()
    dp = ctypes.POINTER(ctypes.c_double)
    cs, cp = ctrl.state, ctrl.pack
    b = [cf.ctypes(cs.ctypes.data_as(dp), cs.size, cp.ctypes.data_as(dp), cp.size, y, math.nan)
         for y in ys]
    assert a == b


def test_controller_step_py_func_equals_compiled():
    """The readable reference (``.py_func``) and the compiled step agree to round-off."""
    ctrl = pl.Controller("corrected", model=SET1, sample_time=1e-4, delay_samples=1)
    cs_py = ctrl.state.copy()
    ys = 3.0 + 0.5 * np.sin(np.linspace(0, 3, 400))
    a = np.array([ctrl.step(y) for y in ys])
    b = np.array([DK._controller_step.py_func(cs_py, ctrl.pack, y, math.nan) for y in ys])
    np.testing.assert_allclose(b, a, rtol=1e-11, atol=1e-11)


# --- loop analysis ---------------------------------------------------------------------------

@pytest.mark.parametrize("controller, notch, Ts, d", [
    ("corrected", None, 1e-4, 1), ("corrected-preview", None, 5e-5, 2),
    ("corrected-notch", (1000.0, 0.02), 2e-4, 0)])
def test_operating_point_is_the_loop_closed_by_hand(controller, notch, Ts, d):
    """The compiled driver's operating point (``analysis.operating_point``) has the bits of
    the same loop closed sample by sample from Python through ``SampledPlant`` and the
    controller's ``step``, on a ±20 % corner (plant and model differ)."""
    plant = digital.corner_plants(SET1, 0.2)[5]
    gains = digital.NOTCH_GAINS if notch else None
    cs, cp, y, h = analysis.operating_point(SET1, gains, Ts, d, plant, 0.3, controller, notch)
    ctrl = digital.LawController(controller, model=SET1, sample_time=Ts, delay_samples=d,
                                 gains=gains, **({"notch_hz": notch[0], "notch_zeta": notch[1]}
                                                 if notch else {}))
    n = int(round(0.3 / Ts))
    stage = digital.SampledPlant(plant, Ts, d, n_samples=n + 1)
    for _ in range(n):
        stage.apply(ctrl.step(stage.measure(), stage.applied))
    assert np.array_equal(cs, ctrl.state) and np.array_equal(cp, ctrl.pack)
    assert (y, h) == (stage.measure(), stage.h) and ctrl.state[DK.CS_K] == n


def test_controller_linearisation_predicts_the_step():
    cs, cp, y, _ = analysis.operating_point(SET1, digital.DIGITAL_GAINS, 1e-4, 1)
    A, B, C, D = analysis.controller_linearisation(cs, cp, y)
    slots = list(analysis.STATE_SLOTS) + list(range(DK.N_CS_FIXED, cs.shape[0]))
    dx = 1e-5 * np.linspace(1, 2, len(slots))
    c1 = cs.copy()
    c1[slots] += dx
    c0 = cs.copy()
    u0 = DK.controller_step(c0, cp, y + 1e-5, math.nan)
    u1 = DK.controller_step(c1, cp, y + 1e-5, math.nan)
    assert u1 - u0 == pytest.approx((C @ dx)[0], rel=1e-4)
    np.testing.assert_allclose(c1[slots] - c0[slots], A @ dx, rtol=1e-4, atol=1e-12)


def test_loop_analysis_matches_the_simulation_on_stability():
    """Unstable linearisation <-> limit cycle in the simulation, and stable <-> none.

    Gains kappa_1 1500, kappa_I 562,500, lambda 2000, theta 400 at 10 kHz with
    one delay: a 500 Hz mode with zeta 0.01 is unstable, the realistic modes not.
    """
    g = Gains(kappa_1=1500.0, kappa_I=562500.0, lambda_=2000.0, theta=400.0)
    with pytest.warns(UserWarning, match="unstable"):
        bad = analysis.loop(SET1, g, 1e-4, 1, ((500.0, 0.01),))
    good = analysis.loop(SET1, g, 1e-4, 1, MODES)
    assert not bad.stable and good.stable
    # an unstable loop's margins are not reported as a healthy loop's (issue 17)
    assert math.isnan(bad.gain_margin) and math.isnan(bad.peak_sensitivity)
    assert math.isnan(bad.phase_margin_deg)
    assert bad.min_damping < 0.0 < good.min_damping
    assert good.gain_margin > 2.0 and good.peak_sensitivity < 2.0
    r = sampled.simulate_sampled(1, sample_time=1e-4, delay_samples=1, modes=((500.0, 0.01),),
                                 gains=g, t_end=3.0, warn=False)
    assert r.metrics["oscillating"]
    assert r.diverged or 400.0 < r.metrics["limit_cycle_hz"] < 600.0
    r = sampled.simulate_sampled(1, sample_time=1e-4, delay_samples=1, modes=MODES, gains=g,
                                 t_end=3.0, warn=False)
    assert not r.metrics["oscillating"]


# --- the targets (accuracy properties) ---------------------------------------------

def test_target_ideal_sampling_10kHz():
    r = sampled.simulate_sampled(1, sample_time=1e-4, delay_samples=0, warn=False)
    assert r.metrics["max_abs_error_um"] <= 1e-3


def test_target_paper_disturbances_ideal_sampling():
    r = sampled.simulate_sampled(1, "corrected", "paper", sample_time=1e-4, delay_samples=0,
                                 warn=False)
    assert r.metrics["max_abs_error_um"] <= 5e-3


def test_target_realistic_nominal():
    m = realistic().metrics
    assert not m["oscillating"]
    assert m["max_abs_error_um"] <= 0.02
    assert m["rms_error_um"] <= 0.003


def worst(rows):
    return max(r["max_abs_error_um"] if r["max_abs_error_um"] is not None else math.inf
               for r in rows)


def test_target_realistic_four_corners():
    """The four worst of the 32 corners at 10 kHz and 5 kHz (benchmarks/digital.py):
    d_p -20 %, A_bw and G_bw +20 % (the smallest slope dv/du), B_bw and tau at either end."""
    worst_family = [SET1._replace(d_p=SET1.d_p * 0.8, A_bw=SET1.A_bw * 1.2, G_bw=SET1.G_bw * 1.2,
                                  B_bw=SET1.B_bw * fb, tau=SET1.tau * ft)
                    for fb in (0.8, 1.2) for ft in (0.8, 1.2)]
    rows = sampled.corners(1, plants=worst_family, **digital.REALISTIC)
    assert len(rows) == 4
    assert not any(r["oscillating"] for r in rows)
    assert worst(rows) <= 0.02


@pytest.mark.slow       # 32 corners x 2 (the 4-corner test covers it in make test)
@pytest.mark.parametrize("Ts", [1e-4, 2e-4])
def test_target_realistic_all_32_corners(Ts):
    rows = sampled.corners(1, **dict(digital.REALISTIC, sample_time=Ts))
    assert len(rows) == 32
    assert not any(r["oscillating"] for r in rows)
    assert worst(rows) <= 0.02


def test_paper_gains_limit_cycle_at_5kHz_where_the_digital_gains_do_not():
    """The independent study's finding: with the paper's gains at 5 kHz some corners fall
    into a 1 kHz limit cycle (here d_p +20 %, A_bw -20 %, G_bw +20 %, tau -20 %); the
    digital defaults track the same corner."""
    corner = SET1._replace(d_p=SET1.d_p * 1.2, A_bw=SET1.A_bw * 0.8, B_bw=SET1.B_bw * 0.8,
                           G_bw=SET1.G_bw * 1.2, tau=SET1.tau * 0.8)
    opts = dict(digital.REALISTIC, sample_time=2e-4, params=corner, model=SET1)
    paper = realistic(**opts, gains=Gains())
    assert paper.metrics["oscillating"]
    assert 950.0 < paper.metrics["limit_cycle_hz"] < 1100.0
    assert paper.metrics["limit_cycle_um"] > 0.005
    ours = realistic(**opts)
    assert not ours.metrics["oscillating"] and ours.metrics["max_abs_error_um"] <= 0.02


@pytest.mark.parametrize("f", [500.0, 1000.0, 2000.0])
def test_target_single_mode_does_not_oscillate(f):
    r = realistic(modes=((f, 0.01),))
    assert not r.metrics["oscillating"]
    assert r.metrics["max_abs_error_um"] <= 0.02


# --- the public entry points document every parameter --------------------------------------

@pytest.mark.parametrize("func", [sampled.simulate_sampled, sampled.corners,
                                  sampled.make_sampled_scenario, digital.controller_pack,
                                  digital.linear_plant, digital.plant_record, analysis.loop,
                                  pl.Controller, digital.LawController, pl.Sensor, pl.Amplifier,
                                  digital.SampledPlant],
                         ids=lambda f: f.__name__)
def test_digital_entry_points_document_every_parameter(func):
    import inspect
    doc = inspect.getdoc(func)
    assert "Parameters" in doc
    params_section = doc.split("Parameters", 1)[1]
    for name, par in inspect.signature(func).parameters.items():
        shown = f"**{name}" if par.kind is inspect.Parameter.VAR_KEYWORD else name
        assert shown in params_section, f"{func.__name__}: parameter {name!r} undocumented"


@pytest.mark.parametrize("kw", [dict(initial=pl.InitialConditions(x=math.nan)),
                                dict(disturbance=pl.Disturbance(x_offset=math.inf)),
                                dict(sample_time=math.nan), dict(sample_time=-1e-4),
                                dict(delay_samples=1.5), dict(creep=[(0.03, 0.0)]),
                                dict(sensor=pl.Sensor(), amplifier="150 V")],
                         ids=["initial", "disturbance", "nan Ts", "negative Ts", "delay 1.5",
                              "creep T 0", "amplifier type"])
def test_bad_sampled_inputs_are_rejected(kw):
    args = dict(set=1, t_end=0.01, sample_time=1e-4)
    args.update(kw)
    with pytest.raises(PiezoloopError):
        sampled.simulate_sampled(**args)


def test_gains_as_a_mapping_override_the_digital_defaults():
    """A dict of gains changes only its fields; the rest stay DIGITAL_GAINS (not Gains())."""
    import piezoloop as pl
    from piezoloop.digital import DIGITAL_GAINS
    ctrl = pl.Controller("corrected", sample_time=1e-4, gains={"theta": 250.0})
    assert ctrl.gains == DIGITAL_GAINS._replace(theta=250.0)
    with pytest.raises(pl.PiezoloopError, match="unknown key"):
        pl.Controller("corrected", sample_time=1e-4, gains={"thetta": 250.0})
