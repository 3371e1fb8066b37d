"""The internal model of the reference's lines (step (3i) of ``_controller_step``,
``Gains.internal_model_rate``; docs/digital.md section 10)."""

import math
import shutil
import warnings

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import _digital_kernels as DK
from piezoloop import analysis, digital
from piezoloop.signals import MultiSine, Sine, Steps, Triangle

REST = pl.InitialConditions(x=0.0, h=0.0, x_hat=0.0, h_hat=0.0, u=0.0)
R = digital.REALISTIC
TWO_PI = 2.0 * math.pi


def _hz(lines):
    return [w / TWO_PI for w in lines]


def test_the_lines_are_the_references_own_above_the_lowest():
    lines = digital.internal_model_lines
    pack = digital._signal_pack
    assert _hz(lines(pack(Sine(40.0, 10.0)))) == pytest.approx([10.0, 20.0], rel=1e-12)
    assert _hz(lines(pack(Triangle(60.0, 10.0)))) == pytest.approx([10.0, 20.0], rel=1e-12)
    ms = MultiSine((30.0, 8.0, 4.0, 2.0, 1.0), (0.1, 2.0, 5.0, 10.0, 50.0), (0.0,) * 5)
    assert _hz(lines(pack(ms))) == pytest.approx([5.0, 10.0], rel=1e-12)
    assert lines(pack(Sine(60.0, 1.0))) == ()          # fundamental below 5 Hz: none
    # a triangle's (or a given) fundamental in [1, 5) Hz: its first four odd harmonics from
    # itself (up to 20 Hz); below 1 Hz its first three odd harmonics from 5 Hz
    assert _hz(lines(pack(Triangle(60.0, 1.0)))) == pytest.approx([1.0, 3.0, 5.0, 7.0],
                                                                   rel=1e-12)
    assert _hz(lines(pack(Triangle(60.0, 2.0)))) == pytest.approx([2.0, 6.0, 10.0, 14.0],
                                                                   rel=1e-12)
    assert _hz(lines(pack(Triangle(60.0, 4.0)))) == pytest.approx([4.0, 12.0, 20.0], rel=1e-12)
    assert _hz(lines(pack(Triangle(60.0, 0.5)))) == pytest.approx([5.5, 6.5, 7.5], rel=1e-12)
    assert _hz(lines(pack(Sine(60.0, 1.0)), f0_hz=1.0)) == pytest.approx([1.0, 3.0, 5.0, 7.0],
                                                                          rel=1e-12)
    assert _hz(lines(pack(Sine(20.0, 50.0)))) == pytest.approx([50.0], rel=1e-12)  # alone
    assert lines(pack(Triangle(64.0, 100.0))) == ()    # above the highest fundamental
    assert lines(pack(Steps((0.5, 1.0), (10.0, 0.0), 0.02))) == ()
    assert _hz(lines(pack(Sine(60.0, 1.0)), f0_hz=5.0)) == pytest.approx(
        [5.0, 10.0, 15.0, 20.0], rel=1e-12)
    assert len(lines(pack(Sine(1.0, 5.0)), f_max_hz=1e3)) == DK.IM_MAX


def _loop(gains, plant=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return analysis.loop(pl.TABLE_I[1], gains, R["sample_time"], R["delay_samples"],
                             R["modes"], controller="corrected-notch", plant=plant)


def _sensitivity(a, f_hz):
    z = np.exp(1j * TWO_PI * f_hz * R["sample_time"])
    return abs(1.0 / (1.0 + complex(a.L(z))))


def test_the_internal_model_puts_a_zero_of_the_sensitivity_on_each_line():
    """Internal model principle: the controller's poles at exp(+-i w Ts) of each line are
    zeros of S = 1 / (1 + L); off the lines S is what it was without the model."""
    base = digital.NOTCH_GAINS._replace(internal_model_hz=10.0)
    without = _loop(base)
    with_im = _loop(base._replace(internal_model_rate=5.0))
    assert with_im.stable
    for f in (10.0, 20.0):
        assert _sensitivity(without, f) > 0.01
        assert _sensitivity(with_im, f) < 1e-6 * _sensitivity(without, f)
    assert _sensitivity(with_im, 300.0) == pytest.approx(_sensitivity(without, 300.0), rel=0.05)


def _error_line(r, f_hz, t_from):
    t = np.asarray(r.t)
    e = np.asarray(r.y_d) - np.asarray(r.y)
    keep = t >= t_from
    return 2.0 * abs(np.mean(e[keep] * np.exp(-1j * TWO_PI * f_hz * t[keep])))


def test_the_internal_model_removes_a_model_errors_lines_from_the_error():
    """A 20 % gain error (the stage's d_p and A_bw 20 % above the model's), 10 Hz sine,
    realistic delay and modes, no noise or converters: the error's 10 Hz component (over
    whole periods after 1.5 s) falls by more than 1000x with the internal model (its lines
    10 and 20 Hz; the 20 Hz component is below 1e-4 µm either way, hysteresis being odd);
    the 30 Hz one, not a line, stays."""
    m = pl.TABLE_I[1]
    plant = m._replace(d_p=1.2 * m.d_p, A_bw=1.2 * m.A_bw)
    opts = dict(sample_time=R["sample_time"], delay_samples=R["delay_samples"],
                modes=R["modes"], notch_hz=R["modes"][0][0], notch_zeta=R["modes"][0][1],
                reference=Sine(40.0, 10.0), initial=REST, params=plant, model=m,
                t_end=2.0, warn=False)
    g = digital.NOTCH_GAINS
    off = pl.simulate(1, "corrected-notch", gains=g, **opts)
    on = pl.simulate(1, "corrected-notch", gains=g._replace(internal_model_rate=5.0), **opts)
    assert _error_line(off, 10.0, 1.5) > 0.5                       # 0.88 µm
    assert _error_line(on, 10.0, 1.5) < 1e-3 * _error_line(off, 10.0, 1.5)
    # the third harmonic (30 Hz) is above the model's highest line: left as it was
    assert _error_line(on, 30.0, 1.5) == pytest.approx(_error_line(off, 30.0, 1.5), rel=0.05)


def test_the_internal_model_is_refused_where_it_does_not_act():
    with pytest.raises(pl.PiezoloopError, match="internal_model_rate"):
        pl.Controller("corrected", sample_time=1e-4, internal_model_rate=5.0)
    with pytest.raises(pl.PiezoloopError, match="internal_model_rate"):
        pl.simulate(1, "corrected", t_end=0.01, internal_model_rate=5.0)
    with pytest.raises(pl.PiezoloopError, match=">= 0"):
        pl.Controller("corrected-notch", sample_time=1e-4, notch_hz=1000.0,
                      internal_model_rate=-1.0)


def test_the_suites_tunings_meet_the_rule_with_their_internal_model():
    """Each set's corrected-notch tuning with its internal model (lines 5, 10, 15, 20 Hz,
    which hold every line set of the suite's references below 20 Hz, and the one 50 Hz
    line of the 50 Hz sine): Ms <= 1.35 at the nominal and at the highest ±20 % corner
    slope (the baselines' rule, docs/baselines.md section 2, ``tuning.notch_rule``); sets 1
    and 3 carry the model (set 2's rule leaves none: every rate tried lowers its crossover)."""
    from piezoloop import tuning

    for s, g in digital.NOTCH_GAINS_BY_SET.items():
        assert (g.internal_model_rate > 0.0) == (s != 2)
        res = tuning.notch_rule(pl.TABLE_I[s], g, lines_hz=(5.0, 50.0))
        assert res["passed"], (s, res)


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                    reason="no C compiler")
def test_the_exported_c_step_has_the_bits_of_the_internal_model(tmp_path):
    from piezoloop.codegen import compile_c, export_c

    ref = MultiSine((30.0, 4.0, 2.0), (0.1, 5.0, 10.0), (0.0, 1.0, 2.0))
    opts = dict(model=pl.TABLE_I[1], sample_time=R["sample_time"], amplifier=R["amplifier"],
                delay_samples=R["delay_samples"], notch_hz=R["modes"][0][0],
                notch_zeta=R["modes"][0][1], reference=ref, internal_model_rate=5.0)
    res = pl.simulate(1, "corrected-notch", t_end=2.0, reference=ref,
                      internal_model_rate=5.0, warn=False, **R)
    y = res.y_meas.copy()
    u_applied = np.concatenate([[0.0], res.u[:-1]])
    u_applied[::3] = math.nan
    y[500:503] = math.nan
    ctrl = pl.Controller("corrected-notch", **opts)
    assert ctrl.pack[DK.CP_IM_N] == 2
    reference = np.array([ctrl.step(float(a), float(b)) for a, b in zip(y, u_applied)])
    export_c(ctrl, tmp_path)
    lib = compile_c(tmp_path)
    out = lib.steps(y, u_applied)
    np.testing.assert_array_equal(np.asarray(out).view(np.int64), reference.view(np.int64))


def test_the_c_state_struct_holds_the_internal_models_slots():
    """The templates' fixed-size ``im[16]`` is the kernel's 2 IM_MAX phasor slots."""
    from importlib import resources
    text = resources.files("piezoloop").joinpath("c", "piezoloop_controller.h.in").read_text()
    assert f"im[{2 * DK.IM_MAX}]" in text
    assert DK.CS_BUF - DK.CS_IM == 2 * DK.IM_MAX


def test_the_suites_corrected_notch_runs_with_its_internal_model():
    """The benchmark's (and the quick suite's) corrected-notch rows run the set's tuning,
    internal model included, and on a 10 Hz sine the model has its two lines."""
    from piezoloop import benchmark_suite as S
    case = S.Case("sine 10 Hz", Sine(40.0, 10.0), 0.05, "sine", 10.0)
    r = S.run_one("corrected-notch", case, "realistic", 1, metrics_from=0.0)
    assert r.scenario.gains == digital.NOTCH_GAINS_BY_SET[1]
    assert r.scenario.gains.internal_model_rate > 0.0
    ctrl = pl.Controller("corrected-notch", reference=case.signal, notch_hz=1000.0,
                         sample_time=R["sample_time"], gains=r.scenario.gains)
    assert ctrl.pack[DK.CP_IM_N] == 2
