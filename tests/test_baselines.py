"""Baseline controllers: tuning rule vs loop analysis, exact inverse feedforward,
anti-windup, compiled step vs its transfer function, kind dispatch."""

import math

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import _baseline_kernels as BK
from piezoloop import _digital_kernels as DK
from piezoloop import baselines as B
from piezoloop import digital
from piezoloop.signals import Constant, Sine

REST = pl.InitialConditions(x=0.0, h=0.0)


@pytest.mark.parametrize("kind", ["pi", "pi-notch", "feedforward-pi"])
def test_tuning_achieves_its_designed_crossover_and_margins(kind):
    model = pl.TABLE_I[1]
    t = B.tune(kind, model)
    assert t.crossover_hz == B.DESIGNED_CROSSOVER_HZ[(kind, 1)]
    # the PI zero cancels the stage pole: K_i / K_p = 1 / tau
    assert t.ki / t.kp == pytest.approx(1.0 / model.tau, rel=1e-12)
    a = B.loop_analysis(t, model)
    assert a.stable
    assert a.crossover_hz == pytest.approx(t.crossover_hz, rel=0.05)
    assert a.phase_margin_deg > 60.0
    assert a.peak_sensitivity <= B.MS_TARGET
    # the design criterion holds at the highest corner slope too
    _, r_hi = B.slope_ratios(model, kind)
    hi = B.loop_analysis(t, model, slope_ratio=r_hi)
    assert hi.stable and hi.peak_sensitivity <= B.MS_TARGET + 1e-3
    if kind != "pi":
        # the notch takes the first mode out of the loop: |L| there well below 1
        assert a.mode_gains[1000.0] < 0.2


def test_notch_sits_at_the_mode_and_has_unit_gain_away_from_it():
    b0, b1, b2, a1, a2 = B.notch(1000.0, 0.02, 1e-4)

    def gain(f):
        z = np.exp(2j * math.pi * f * 1e-4)
        return abs((b0 * z * z + b1 * z + b2) / (z * z + a1 * z + a2))

    assert gain(1000.0) == pytest.approx(0.02 / B.NOTCH_ZETA_POLE, rel=1e-6)
    assert gain(1e-3) == pytest.approx(1.0, abs=1e-9)
    assert gain(4999.0) == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_feedforward_inverts_the_model_exactly(delay):
    """Model = plant: v = w at every sample, so y is the linear stage's response to w."""
    p = pl.TABLE_I[1]
    Ts = 1e-4
    r = pl.simulate(1, "feedforward", t_end=1.0, sample_time=Ts, delay_samples=delay,
                    reference=Sine(60.0, 2.0), initial=REST)
    w = r.x_hat
    # true lumped input over sample k (h is recorded at t_k, before the jump of sample k)
    v = p.d_p * r.u[:-1] - r.h[1:]
    # the command issued at k acts from k + delay: v[k + delay] = w[k]
    np.testing.assert_allclose(v[delay:], w[:len(v) - delay], atol=1e-9)
    # and y is the ZOH response of (1b) to that staircase
    a = math.exp(-Ts / p.tau)
    y = np.zeros(len(v) + 1)
    for k in range(len(v)):
        y[k + 1] = a * y[k] + (1.0 - a) * v[k]
    np.testing.assert_allclose(r.y, y, atol=1e-9)
    # with the lead term the stage lag is inverted too: y tracks y_d to the ZOH's error
    assert np.max(np.abs(r.error[r.t > 0.1])) < 0.5


def test_compiled_step_is_the_controllers_transfer_function():
    import control

    t = B.tune("pi-notch", pl.TABLE_I[1])
    ctrl = pl.Controller("pi-notch", model=pl.TABLE_I[1], reference=Constant(0.0),
                         tuning=t)
    assert isinstance(ctrl, B.BaselineController)
    rng = np.random.default_rng(1)
    y = rng.standard_normal(300)
    u = np.array([ctrl.step(v) for v in y])
    K = B.controller_tf(t)
    ref = control.forced_response(K, T=np.arange(300) * 1e-4, U=y).outputs
    np.testing.assert_allclose(u, np.ravel(ref), rtol=1e-9, atol=1e-9)


def test_anti_windup_bounds_the_integrator_under_saturation():
    amp = digital.Amplifier(u_min=-20.0, u_max=20.0)
    out = {}
    for aw in (True, False):
        r = pl.simulate(1, "pi", t_end=3.0, sample_time=1e-4, amplifier=amp,
                        reference=Sine(80.0, 1.0), initial=REST, anti_windup=aw)
        t = B.tune("pi", pl.TABLE_I[1])
        out[aw] = (np.max(np.abs(t.ki * r.xi)), t.kp * np.max(np.abs(r.error)), r)
    ki_xi, kp_e, r = out[True]
    assert np.max(np.abs(r.u)) <= 20.0
    # conditional integration: the integral term never exceeds the limit plus K_p |e|
    assert ki_xi <= 20.0 + kp_e + 1e-9
    assert out[False][0] > 5.0 * ki_xi


def test_controller_closed_by_hand_reproduces_the_simulation():
    opts = dict(digital.REALISTIC)
    ref = Sine(40.0, 5.0)
    r = pl.simulate(1, "feedforward-pi", t_end=0.2, reference=ref, initial=REST, **opts)
    ctrl = pl.Controller("feedforward-pi", model=pl.TABLE_I[1], reference=ref,
                         amplifier=opts["amplifier"], sample_time=opts["sample_time"],
                         delay_samples=opts["delay_samples"], initial=REST)
    stage = digital.SampledPlant(pl.TABLE_I[1], opts["sample_time"], opts["delay_samples"],
                                 amplifier=opts["amplifier"], sensor=opts["sensor"],
                                 modes=opts["modes"], creep=opts["creep"], initial=REST,
                                 n_samples=len(r.t))
    y = []
    for _ in range(len(r.t)):
        y.append(stage.position)
        stage.apply(ctrl.step(stage.measure()))
    np.testing.assert_array_equal(np.array(y), r.y)


def test_compensator_solves_its_equation():
    p = pl.TABLE_I[3]
    for w, h, u0 in ((50.0, 3.0, 2.0), (-40.0, -1.0, 5.0), (0.3, 0.0, 0.0)):
        u = BK.compensate(w, h, u0, p.d_p, p.A_bw, p.B_bw, p.G_bw)
        v = p.d_p * u - DK.bw_jump(h, u - u0, p.A_bw, p.B_bw, p.G_bw)
        assert v == pytest.approx(w, abs=1e-9)


def test_bad_kind_and_bad_tuning_are_errors():
    with pytest.raises(pl.PiezoloopError, match="kind"):
        pl.Controller("pid")
    with pytest.raises(pl.PiezoloopError, match="crossover_hz"):
        B.tune("pi", pl.TABLE_I[1], crossover_hz=-1.0)
    with pytest.raises(pl.PiezoloopError, match="branch slope"):
        B.design_slope(pl.TABLE_I[4])


def test_branch_slopes_are_read_on_the_converged_80um_loop():
    """The design loop is the steady one (v spanning ±80 µm once converged), as
    docs/baselines.md says: four cycles agree with eight, and
    the largest slope is the branch formula's at the loop's extreme h."""
    m = pl.TABLE_I[2]
    four = np.array(B.branch_slopes(m, cycles=4))
    eight = np.array(B.branch_slopes(m, cycles=8))
    np.testing.assert_allclose(four, eight, rtol=1e-3)
    # the slopes on the loop match the branch-slope formula at the loop's extreme h
    b_min, b_max, h_max = four
    assert b_max == pytest.approx(m.d_p - m.A_bw + (m.B_bw + m.G_bw) * h_max, rel=1e-9)


@pytest.mark.parametrize("kind", ["pi", "feedforward-pi"])
def test_the_baselines_rotated_reference_stays_within_its_bound_of_libm(kind):
    """(1r): y_d of a one-sine reference by rotation (libm's every ROT_EXACT_EVERY samples)
    within the drift bound of ``_digital_kernels.ROT_EXACT_EVERY`` of libm's sine, and
    libm's bits at the exact samples."""
    a, f, ph, off = 80.0, 0.1, 0.3, 2.0
    ctrl = pl.Controller(kind, model=pl.TABLE_I[1], sample_time=1e-4, delay_samples=1,
                         reference=Sine(a, f, phase=ph, offset=off))
    cs, cp = ctrl.state, ctrl.pack
    assert cp[BK.BP_ROT] == 1.0
    w, p0 = cp[BK.BP_REF + 4], cp[BK.BP_REF + 5]
    bound = (DK.ROT_EXACT_EVERY + 1.0) * 3.0 * 2.0 ** -53
    rotated = 0
    for k in range(2000):
        ctrl.step(0.5 * math.sin(1e-3 * k))
        sn = math.sin(w * (float(k) * cp[BK.BP_TS]) + p0)
        if k % DK.ROT_EXACT_EVERY == 0:
            assert cs[BK.BS_SIN] == sn
        tol = a * (bound + 4.0 * 2.0 ** -53 * (abs(w * k * 1e-4) + abs(p0))) + 2.0 ** -50 * off
        assert abs(cs[BK.BS_Y_D] - (off + a * sn)) <= tol, k
        rotated += cs[BK.BS_SIN] != sn
    assert rotated > 0                          # the rotation acted between the exact samples


# --- (4q) the DAC's noise shaping as the baselines' option (docs/baselines.md 4a) ---------

def test_the_dac_shaping_is_off_by_default_and_leaves_the_gains_as_they_are():
    """Off by default (no slot set in the pack); on, the taps are NTF's zeros at the first
    mode (the notch's, also for the kinds without one) and the gains are the same."""
    R = digital.REALISTIC
    for kind in B.KINDS:
        off = B.tune(kind, pl.TABLE_I[3], sample_time=1e-4, modes=R["modes"])
        on = B.tune(kind, pl.TABLE_I[3], sample_time=1e-4, modes=R["modes"], dac_shaping=True)
        assert off.shaping_hz is None and on.shaping_hz == R["modes"][0][0]
        assert (off.kp, off.ki, off.notch_coefficients) == (on.kp, on.ki, on.notch_coefficients)
        p_off = B.controller_pack(off, pl.TABLE_I[3], 1, R["amplifier"], None)
        p_on = B.controller_pack(on, pl.TABLE_I[3], 1, R["amplifier"], None)
        assert p_off[BK.BP_NS_ON] == 0.0 and p_on[BK.BP_NS_ON] == 1.0
        w = 2.0 * math.pi * R["modes"][0][0] * 1e-4
        z = complex(math.cos(w), -math.sin(w))                 # z^-1 at the mode
        ntf = 1.0 + p_on[BK.BP_NS] * z + p_on[BK.BP_NS + 1] * z * z
        assert abs(ntf) < 1e-12
        # without a DAC (the ideal amplifier) there is nothing to shape
        assert B.controller_pack(on, pl.TABLE_I[3], 1, None, None)[BK.BP_NS_ON] == 0.0
    with pytest.raises(pl.PiezoloopError, match="dac_shaping"):
        B.tune("pi", pl.TABLE_I[3], sample_time=1e-4, modes=(), dac_shaping=True)


def test_the_shaped_commands_are_codes_whose_error_has_no_line_at_the_mode():
    """pi on a seeded random measurement (no rail): every command a DAC code, its rounding
    error within q / 2; the command less the PI's output is the error through NTF(z) = 1 -
    2 cos(w_m Ts) z^-1 + z^-2 (the recursion on the state's errors), whose spectrum at the
    mode is orders below the plain rounding's (the DAC alone: code(c) - c)."""
    R = digital.REALISTIC
    amp = R["amplifier"]
    q = amp.quantum_V
    ctrl = B.BaselineController("pi", model=pl.TABLE_I[3], amplifier=amp, dac_shaping=True,
                                reference=Constant(0.0))
    rng = np.random.default_rng(7)
    y = rng.normal(0.0, 0.3, 8192)
    u, c, e = (np.empty(y.size) for _ in range(3))
    for k in range(y.size):
        u[k] = ctrl.step(y[k])
        c[k], e[k] = ctrl.state[BK.BS_C], ctrl.state[BK.BS_NS]
    assert np.max(np.abs(c)) < 100.0                          # off the rails
    codes = (u - amp.u_min) / q
    assert np.array_equal(codes, np.round(codes))
    assert np.max(np.abs(e)) <= 0.5 * q
    c_1 = -2.0 * math.cos(2.0 * math.pi * 1000.0 * 1e-4)
    e_1 = np.concatenate([[0.0], e[:-1]])
    e_2 = np.concatenate([[0.0, 0.0], e[:-2]])
    np.testing.assert_allclose(u - c, e + c_1 * e_1 + e_2, rtol=0, atol=1e-9 * q)
    plain = amp.u_min + np.round((c - amp.u_min) / q) * q - c

    def at_mode(d):
        P = np.abs(np.fft.rfft(d * np.hanning(d.size))) ** 2
        f = np.fft.rfftfreq(d.size, 1e-4)
        return P[(f > 990.0) & (f < 1010.0)].sum()
    assert at_mode(u - c) < 1e-3 * at_mode(plain)


def test_simulate_takes_dac_shaping_for_a_baseline_as_its_tuning_does():
    """``pl.simulate(controller=kind, dac_shaping=1)`` runs the tuning
    ``tune(..., dac_shaping=True)`` would give (the same commands, bit for bit, and not
    those of the unshaped tuning); a value other than 0 or 1, or an unshaped tuning with
    the option on, is refused."""
    R = digital.REALISTIC
    shaped = B.tune("pi-notch", pl.TABLE_I[3], sample_time=R["sample_time"], modes=R["modes"],
                    dac_shaping=True)
    run = dict(set=3, controller="pi-notch", t_end=0.02, **R)
    a = pl.simulate(dac_shaping=1, **run)
    b = pl.simulate(tuning=shaped, **run)
    c = pl.simulate(**run)
    np.testing.assert_array_equal(a.u_cmd, b.u_cmd)
    assert not np.array_equal(a.u_cmd, c.u_cmd)
    with pytest.raises(pl.PiezoloopError, match="dac_shaping must be 0 or 1"):
        pl.simulate(dac_shaping=0.5, **run)
    unshaped = B.tune("pi-notch", pl.TABLE_I[3], sample_time=R["sample_time"],
                      modes=R["modes"])
    with pytest.raises(pl.PiezoloopError, match="made without it"):
        pl.simulate(dac_shaping=1, tuning=unshaped, **run)
