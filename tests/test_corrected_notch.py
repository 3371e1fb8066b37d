"""The digital corrected law with the delay's preview (``corrected-preview``: a Smith
predictor) and with the innovation notch (``corrected-notch``), docs/digital.md section 8."""

import math
import warnings

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import analysis, digital, tuning
from piezoloop.signals import Sine, Steps

REST = pl.InitialConditions(x=0.0, h=0.0, x_hat=0.0, h_hat=0.0, u=0.0)
REF = Sine(40.0, 10.0)


def _y(controller, delay):
    r = pl.simulate(1, controller, t_end=0.5, sample_time=1e-4, delay_samples=delay,
                    reference=REF, initial=REST, warn=False)
    return np.asarray(r.y)


def test_the_preview_removes_the_delay_from_an_exact_loop():
    """Exact model, no modes, no converters: the preview law computes at t_k the command
    of t_{k+d} on the state the model predicts there, so the loop does not depend on the
    delay: with one and with two samples its y is the same to a small fraction of what the
    extra sample changes for the plain law."""
    y1, y2 = _y("corrected", 1), _y("corrected", 2)
    p1, p2 = _y("corrected-preview", 1), _y("corrected-preview", 2)
    window = slice(1000, None)                   # after the start-up transient
    preview = np.max(np.abs(p2[window] - p1[window]))
    plain = np.max(np.abs(y2[window] - y1[window]))
    assert preview < 0.05 * plain


def _k_gain(kind, f_hz, gains):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = analysis.loop(pl.TABLE_I[1], gains, 1e-4, 1, digital.REALISTIC["modes"],
                          controller=kind)
    z = np.exp(2j * math.pi * f_hz * 1e-4)
    return abs(complex(a.K(z))), a


def test_the_innovation_notch_takes_the_mode_out_of_the_controller_only():
    """Same gains: at the 1 kHz mode the notched controller's gain from y to u is a
    fraction of the preview law's; at 10 Hz it is the same within 5 %; the loop gain at
    the mode falls below 0.1."""
    g = dict(digital.NOTCH_GAINS._asdict())
    k_notch_mode, a_notch = _k_gain("corrected-notch", 1000.0, g)
    k_prev_mode, a_prev = _k_gain("corrected-preview", 1000.0, g)
    assert k_notch_mode < 0.2 * k_prev_mode
    k_notch_low, _ = _k_gain("corrected-notch", 10.0, g)
    k_prev_low, _ = _k_gain("corrected-preview", 10.0, g)
    assert k_notch_low == pytest.approx(k_prev_low, rel=0.05)
    assert a_notch.mode_gains[1000.0] < 0.1 < a_prev.mode_gains[1000.0]


def test_default_notch_gains_meet_the_rule_at_the_nominal_and_the_highest_slope_corner():
    """NOTCH_GAINS on set 1 by the baselines' rule (tuning.notch_rule)."""
    res = tuning.notch_rule(pl.TABLE_I[1], digital.NOTCH_GAINS)
    assert res["passed"] and res["ms_nominal"] <= res["ms_high"] <= 1.35


def test_the_rule_scales_the_loop_by_the_baselines_highest_corner_slope():
    """The rule's highest slope is the one feedforward-pi is tuned with (the same function,
    baselines.slope_ratios, the same 32 corners), and the loop at it is the nominal loop
    with the plant's gain times that ratio: L(z) scales exactly, at every frequency."""
    from piezoloop import baselines as B

    m = pl.TABLE_I[1]
    r_hi = B.slope_ratios(m, "feedforward-pi")[1]
    assert tuning.notch_rule(m, digital.NOTCH_GAINS)["slope_ratio"] == r_hi
    R = digital.REALISTIC
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = analysis.loop(m, digital.NOTCH_GAINS, 1e-4, 1, R["modes"], creep=R["creep"],
                          controller="corrected-notch")
        b = analysis.loop(m, digital.NOTCH_GAINS, 1e-4, 1, R["modes"], creep=R["creep"],
                          controller="corrected-notch", slope_ratio=r_hi)
    z = np.exp(2j * math.pi * np.array([0.1, 10.0, 60.0, 1000.0]) * 1e-4)
    La = np.array([complex(a.L(x)) for x in z])
    Lb = np.array([complex(b.L(x)) for x in z])
    np.testing.assert_allclose(Lb, r_hi * La, rtol=1e-9)
    assert b.branch_slope == pytest.approx(r_hi * a.branch_slope)
    with pytest.raises(pl.PiezoloopError, match="slope_ratio"):
        analysis.loop(m, None, 1e-4, 1, R["modes"], controller="corrected-notch",
                      slope_ratio=0.0)


@pytest.mark.parametrize("set_no", [1, 2, 3])
def test_the_suites_gains_meet_the_baselines_rule(set_no):
    """Each set's NOTCH_GAINS_BY_SET by the same written rule as the baselines: Ms <= 1.35
    at the nominal and at the highest corner slope (set 2: 6.02), internal model's 5-20 Hz
    lines and its 50 Hz line each. The set 2 gains of before (p 1500, lambda 300, theta
    200, g 2, chosen at one corner of slope ratio 1.49) break it: Ms 3.5."""
    g = digital.NOTCH_GAINS_BY_SET[set_no]
    res = tuning.notch_rule(pl.TABLE_I[set_no], g)
    assert res["passed"], res
    if set_no == 2:
        old = pl.Gains(kappa_1=3000.0, kappa_I=2250000.0, lambda_=300.0, theta=200.0,
                       internal_model_rate=2.0)
        assert res["slope_ratio"] > 6.0
        assert tuning.notch_rule(pl.TABLE_I[2], old)["ms_high"] > 2.0


def test_sampled_only_laws_need_sample_time_and_the_notch_a_mode():
    with pytest.raises(pl.PiezoloopError, match="sample_time"):
        pl.simulate(1, "corrected-notch", t_end=0.1)
    with pytest.raises(pl.PiezoloopError, match="modes"):
        pl.simulate(1, "corrected-notch", t_end=0.1, sample_time=1e-4)
    with pytest.raises(pl.PiezoloopError, match="notch_hz"):
        pl.Controller("corrected", notch_hz=1000.0)


def test_controller_step_is_the_loops_law():
    """Controller.step driven by the loop's measurements returns the loop's commands."""
    r = pl.simulate(1, "corrected-notch", t_end=0.05, sample_time=1e-4, reference=REF,
                    initial=REST, modes=[(1000.0, 0.02)], warn=False)
    c = pl.Controller("corrected-notch", notch_hz=1000.0, notch_zeta=0.02, reference=REF,
                      initial=REST)
    u = [c.step(float(y)) for y in r.y_meas]
    np.testing.assert_array_equal(u, r.u_cmd)


def test_the_rule_divides_by_the_laws_slope_floor():
    """The law divides by max(b_model, b_min): the rule's highest corner ratio is
    b_true / max(b_model, b_min) along the model's loop over the 32 corners (an obvious
    NumPy version on a finer grid here), the feedforward-pi's 6.02 on set 2 with the
    default floor, lower with a floor above the model's smallest slope (0.125 µm/V), and
    the nominal loop slows by q = b_low / b_min where the model's slope is below it."""
    from piezoloop import baselines as B

    m = pl.TABLE_I[2]
    b_low, _, h_max = B.branch_slopes(m)
    h = np.linspace(-h_max, h_max, 41)

    def r_hi(b_min):
        out = 0.0
        for s in (-1.0, 1.0):
            bm = m.d_p - m.A_bw + s * m.B_bw * h + m.G_bw * np.abs(h)
            for p in digital.corner_plants(m):
                bp = p.d_p - p.A_bw + s * p.B_bw * h + p.G_bw * np.abs(h)
                out = max(out, float(np.max(bp / np.maximum(bm, b_min))))
        return out

    assert B.slope_ratios(m, "corrected-notch")[1] == B.slope_ratios(m, "feedforward-pi")[1]
    assert B.slope_ratios(m, "corrected-notch")[1] == pytest.approx(r_hi(0.0), rel=1e-12)
    for b_min in (0.2, 0.5):
        assert B.slope_ratios(m, "corrected-notch", b_min=b_min)[1] == pytest.approx(
            r_hi(b_min), rel=1e-12)
    assert r_hi(0.5) < r_hi(0.2) < 0.7 * r_hi(0.0)
    g = digital.NOTCH_GAINS_BY_SET[2]
    res = tuning.notch_rule(m, g._replace(b_min=0.5))
    assert res["slope_ratio"] == pytest.approx(r_hi(0.5), rel=1e-12)
    assert res["slope_low"] == pytest.approx(b_low / 0.5)
    assert res["crossover_low_hz"] < res["crossover_hz"]
    assert tuning.notch_rule(m, g)["slope_low"] == 1.0


def test_the_law_sees_its_model_at_its_own_voltage_across_reversals():
    """(2h): with the mid-sample hold the last level is u - Ts u_dot / 2, and a v_hat taken
    there is off by (d_p - b) Ts u_dot / 2, which steps at every reversal where the model's
    slope jumps (set 2: 0.12 -> 1.28 µm/V after a reversal, so 12 Ts |v_dot| / 2 in v).
    Taken at u, set 2's realistic 1 Hz triangle (the suite's row) stays within 0.012 µm
    (0.0426 µm before, first order in Ts: 0.043, 0.024, 0.014 µm at 100, 50, 25 µs) and
    below the feedforward-pi's, which inverts the model exactly."""
    from piezoloop import benchmark_suite as S

    case = S.references()[4]
    assert case.name == "triangle 1 Hz"
    law = S.row_metrics(case, S.run_one("corrected-notch", case, "realistic", 2))
    ff = S.row_metrics(case, S.run_one("feedforward-pi", case, "realistic", 2))
    assert law["max_abs_error_um"] < 0.012
    assert law["max_abs_error_um"] < ff["max_abs_error_um"]


def test_the_integral_holds_while_the_slew_limit_cuts_the_law(monkeypatch):
    """(4s): on the suite's 80 % steps (128 µm in 20 ms, set 1 realistic) the law asks more
    than the amplifier's 10 V/ms for most of each ramp; were the integral to run on through
    the clamp it would overshoot after every ramp (30.4 µm max, settling to 1 % in 33 ms
    before (4s)). Held there, like the baselines' conditional integration at the rails, the
    position settles within 1 % by 23 ms after each ramp's start (under 22 ms with section
    15.1's gains, 22.2 ms with 15.2's; 23.9 µm max), below the feedforward's and the
    feedforward-pi's error on the same row. Same record types and driver as the suite's
    triangle rows: no new compilation. The settling is the law's without the pre-reversal
    (3v), whose overshoot after each ramp is its purpose (section 19); with it (the suite's
    gains) the max error falls further."""
    from piezoloop import benchmark_suite as S

    case = S.references()[12]
    assert case.name == "steps 80 %"
    suite = S.row_metrics(case, S.run_one("corrected-notch", case, "realistic", 1))
    g = digital.NOTCH_GAINS_BY_SET[1]
    assert g.pre_reverse > 0.0
    monkeypatch.setitem(digital.NOTCH_GAINS_BY_SET, 1, g._replace(pre_reverse=0.0))
    law = S.row_metrics(case, S.run_one("corrected-notch", case, "realistic", 1))
    ramps = sum(1 for t0 in case.signal.times if t0 >= S.METRICS_FROM_S)
    ramp_pct = 100.0 * ramps * case.signal.rise_time / (case.t_end - S.METRICS_FROM_S)
    assert law["slew_limited_pct"] > 0.5 * ramp_pct     # clamped over most of the ramps
    assert law["settling_time_s"] < case.signal.rise_time + 3e-3      # 33 ms without (4s)
    assert suite["max_abs_error_um"] < law["max_abs_error_um"]          # (3v): 23.9 -> 20.5
    for kind in ("feedforward", "feedforward-pi"):
        other = S.row_metrics(case, S.run_one(kind, case, "realistic", 1))
        assert law["max_abs_error_um"] < other["max_abs_error_um"], kind


# --- (1d) the disturbance observer (docs/digital.md section 15) --------------------------

def _dob_loop(plant, gains, reference, n, y_extra=None, notch=(1000.0, 0.02), initial=REST):
    """A closed loop of corrected-notch on an ideal SampledPlant (no modes, no converters),
    the compiled controller step and plant step the suite runs; returns (controller states
    after each step, commands, levels applied over each next sample)."""
    m = pl.TABLE_I[1]
    ctrl = digital.LawController("corrected-notch", model=m, sample_time=1e-4,
                                 delay_samples=1, gains=gains, reference=reference,
                                 initial=initial, notch_hz=notch[0], notch_zeta=notch[1])
    stage = digital.SampledPlant(plant, 1e-4, 1, n_samples=n + 1, initial=initial)
    states, u, lvl = [], np.empty(n), np.empty(n)
    for k in range(n):
        y = stage.measure() + (0.0 if y_extra is None else y_extra[k])
        u[k] = ctrl.step(y, stage.applied)
        states.append(ctrl.state.copy())
        stage.apply(u[k])
        lvl[k] = stage.applied
    return ctrl, np.array(states), u, lvl


def test_the_disturbance_observer_recovers_a_known_input_gain_error():
    """A true d_p 20 % above the model's, nothing else wrong, and the observer (4)'s own
    correction of h made negligible (theta 1e-3): the lumped error in
    y_k = a y_{k-1} + b_Ts (v_{k-1} + w) is then w = 0.2 d_p u_{k-1} exactly, and the
    estimate (1d) is that error through the first-order filter at dob_hz: the same
    recursion run here on the levels the plant applied agrees to 1e-6 of the error once the
    step is held (to 2 % on the 20 ms ramp, where the innovation notch (1n) delays the
    innovation, which with theta 1e-3 carries the whole drift of x_hat from y), and there
    the estimate is 0.2 d_p u to 1e-6."""
    from piezoloop import _digital_kernels as DK
    from piezoloop.signals import Steps

    m = pl.TABLE_I[1]
    g = digital.NOTCH_GAINS_BY_SET[1]._replace(theta=1e-3, internal_model_rate=0.0,
                                               dob_hz=60.0)
    n = 1500
    ctrl, states, u, lvl = _dob_loop(m._replace(d_p=1.2 * m.d_p), g,
                                     Steps((0.0,), (30.0,), 0.02), n)
    w = states[:, DK.CS_DOB]
    alpha = -math.expm1(-2 * math.pi * 60.0 * 1e-4)
    mine = np.zeros(n)
    for k in range(1, n):      # the level over [t_{k-1}, t_k) is lvl[k - 1]
        mine[k] = mine[k - 1] + alpha * (0.2 * m.d_p * lvl[k - 1] - mine[k - 1])
    scale = np.max(np.abs(mine))
    assert scale > 1.0                                   # not vacuous: micrometres of v
    assert np.max(np.abs(w - mine)) < 2e-2 * scale
    assert np.max(np.abs(w - mine)[-500:]) < 1e-6 * scale
    assert w[-1] == pytest.approx(0.2 * m.d_p * lvl[-1], rel=1e-6)
    assert np.ptp(lvl[-200:]) < 1e-3 * abs(lvl[-1])      # held


def test_the_rules_loop_with_the_observer_is_the_loop_that_runs():
    """The rule's linearised loop (analysis.loop, the observer's estimate one more state of
    K) against the loop that runs: a 1e-4 µm sine added to the measurement from 0.4 s on
    moves the commands by K / (1 + L) of it (measured by a least-squares phasor over the
    last two of four periods, the loop linearised at the middle of that window), at 20 and
    60 Hz, to 0.5 %; the observer moves the same figure by more than 3 % there (the check
    sees it)."""
    m = pl.TABLE_I[1]
    g = digital.NOTCH_GAINS_BY_SET[1]._replace(internal_model_rate=0.0)
    Ts, n0, eps = 1e-4, 4000, 1e-4
    for f in (20.0, 60.0):
        n = n0 + int(round(4 / f / Ts))
        k = np.arange(n)
        first = n - int(round(2 / f / Ts))
        z = np.exp(2j * math.pi * f * Ts)
        pred = {}
        for f_d in (0.0, g.dob_hz):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                a = analysis.loop(m, g._replace(dob_hz=f_d), Ts, 1, (),
                                  controller="corrected-notch", notch_hz=1000.0,
                                  t_op=0.5 * (first + n) * Ts)
            pred[f_d] = complex(a.K(z)) / (1.0 + complex(a.L(z)))
        wave = np.where(k >= n0, eps * np.sin(2 * math.pi * f * (k - n0) * Ts), 0.0)
        _, _, u0, _ = _dob_loop(m, g, None, n, initial=None)
        _, _, u1, _ = _dob_loop(m, g, None, n, y_extra=wave, initial=None)
        t = (k[first:] - n0) * Ts
        X = np.column_stack([np.sin(2 * math.pi * f * t), np.cos(2 * math.pi * f * t),
                             np.ones_like(t), t])
        c = np.linalg.lstsq(X, (u1 - u0)[first:], rcond=None)[0]
        measured = complex(c[0], c[1]) / eps      # eps Im(T e^{i w t}) = eps (Re T sin + Im T cos)
        on = pred[g.dob_hz]
        assert abs(measured - on) < 0.005 * abs(on), f
        assert abs(pred[0.0] - on) > 0.03 * abs(on), f


def test_the_rule_chooses_the_observers_bandwidth_and_each_set_passes():
    """tuning.dob_rule on set 2 (no internal model: one loop a candidate) picks the largest
    crossover among the bandwidths that pass, the suite's; with the design re-derived with
    the observer in the loop (section 15.1) the gains pass only with it (Ms 1.62 at r_hi
    without), and the bandwidths either side of the choice break the rule at r_hi."""
    res = tuning.dob_rule(pl.TABLE_I[2], digital.NOTCH_GAINS_BY_SET[2], grid_hz=(5.0, 10.0, 20.0))
    by = {c["dob_hz"]: c for c in res["candidates"]}
    passing = [c for c in res["candidates"] if c["passed"]]
    assert res["dob_hz"] == max(passing, key=lambda c: c["crossover_low_hz"])["dob_hz"]
    assert res["dob_hz"] == digital.NOTCH_GAINS_BY_SET[2].dob_hz == 10.0
    assert not by[5.0]["passed"] and not by[20.0]["passed"]
    off = tuning.notch_rule(pl.TABLE_I[2], digital.NOTCH_GAINS_BY_SET[2]._replace(dob_hz=0.0))
    assert not off["passed"] and by[10.0]["ms_high"] < off["ms_high"]


def _faster_neighbours(set_no, knobs):
    """The suite's design and each one grid step from it on ``knobs`` (tuning.NOTCH_GRID)."""
    g = digital.NOTCH_GAINS_BY_SET[set_no]
    here = {"p": 0.5 * g.kappa_1, **{k: getattr(g, k) for k in knobs if k != "p"}}
    for k in knobs:
        values = tuning.NOTCH_GRID[k]
        i = values.index(here[k])
        for j in (i - 1, i + 1):
            if 0 <= j < len(values):
                v = values[j]
                yield k, v, (g._replace(kappa_1=2.0 * v, kappa_I=v * v) if k == "p"
                             else g._replace(**{k: v}))


def test_the_suites_set_2_gains_are_the_joint_rules_choice_among_their_neighbours():
    """Set 2's NOTCH_GAINS_BY_SET (no internal model: one loop a slope) is the written
    rule's choice among its one-knob neighbours on tuning.NOTCH_GRID: it passes, and every
    neighbour in p, lambda, theta and dob_hz either breaks Ms <= 1.35 at the nominal or at
    r_hi, or crosses lower. The full check, every set and the two-knob neighbours too, is
    tuning.notch_design (test_notch_design_returns_the_suites_gains, slow)."""
    m, g = pl.TABLE_I[2], digital.NOTCH_GAINS_BY_SET[2]
    here = tuning.notch_rule(m, g)
    assert here["passed"]
    n = 0
    for k, v, other in _faster_neighbours(2, ("p", "lambda_", "theta", "dob_hz")):
        res = tuning.notch_rule(m, other, faster_than_hz=here["crossover_low_hz"])
        assert not res["passed"], (k, v, res)
        n += 1
    assert n == 8


@pytest.mark.parametrize("set_no", [1, 3])
def test_the_suites_set_1_and_3_gains_are_interior_in_lambda_and_g(set_no):
    """Sets 1 and 3's NOTCH_GAINS_BY_SET (docs/digital.md 15.2) pass the rule and sit inside
    tuning.NOTCH_GRID in the two knobs whose top 15.1's choice sat at (the grid now goes
    past lambda 500 and g 10), and no neighbour in them passes faster: lambda 800 and g 50
    above them break Ms <= 1.35 or cross lower, so the choice is not an artefact of the
    edge. Every knob, one and two steps: tuning.notch_design in
    test_notch_design_returns_the_suites_gains (slow)."""
    m, g = pl.TABLE_I[set_no], digital.NOTCH_GAINS_BY_SET[set_no]
    here = tuning.notch_rule(m, g)
    assert here["passed"] and here["ms_high"] <= tuning.MS_MAX
    knobs = ("lambda_", "internal_model_rate")
    n = 0
    for k, v, other in _faster_neighbours(set_no, knobs):
        res = tuning.notch_rule(m, other, faster_than_hz=here["crossover_low_hz"])
        assert not res["passed"], (k, v, res)
        n += 1
    assert n == 2 * len(knobs)          # two neighbours in every knob: interior


def test_notch_rule_stops_early_with_the_same_answer():
    """faster_than_hz changes which loops are evaluated, not whether a design passes faster."""
    m, g = pl.TABLE_I[2], digital.NOTCH_GAINS_BY_SET[2]
    full = tuning.notch_rule(m, g)
    assert tuning.notch_rule(m, g, faster_than_hz=full["crossover_low_hz"] - 0.1)["passed"]
    slower = tuning.notch_rule(m, g, faster_than_hz=full["crossover_low_hz"] + 0.1)
    assert slower["stopped"] and not slower["passed"] and slower["ms_high"] == 0.0
    over = g._replace(dob_hz=50.0)          # Ms 2.5 at r_hi, 20.4 Hz
    assert not tuning.notch_rule(m, over)["passed"]
    stopped = tuning.notch_rule(m, over, faster_than_hz=1.0)
    assert stopped["stopped"] and not stopped["passed"]


@pytest.mark.slow
@pytest.mark.parametrize("set_no", [1, 2, 3])
def test_notch_design_returns_the_suites_gains(set_no):
    """The regression test of NOTCH_GAINS_BY_SET: tuning.notch_design (the rule on p,
    lambda, theta, g, dob_hz jointly) started at the suite's gains finds no neighbour that
    passes faster, so it returns them; started at section 10's design with dob_rule's
    bandwidth it climbs to them (set 2: three rounds, 13.2 -> 21.2 Hz); sets 1 and 3 from
    15.1's choice at the old grid's edge climb to them on the extended grid (15.2)."""
    m, g = pl.TABLE_I[set_no], digital.NOTCH_GAINS_BY_SET[set_no]
    res = tuning.notch_design(m, g)
    assert res["converged"] and res["rounds"] == [] and res["gains"] == g
    if set_no == 2:
        before = g._replace(kappa_1=2500.0, kappa_I=1562500.0, lambda_=80.0, theta=50.0)
        climb = tuning.notch_design(m, before)
        assert climb["gains"] == g and len(climb["rounds"]) == 3
    else:
        edge = {1: dict(kappa_1=3000.0, kappa_I=2250000.0, lambda_=500.0, theta=100.0,
                        internal_model_rate=10.0, dob_hz=60.0),
                3: dict(kappa_1=3500.0, kappa_I=3062500.0, lambda_=500.0, theta=300.0,
                        internal_model_rate=10.0, dob_hz=60.0)}[set_no]
        climb = tuning.notch_design(m, g._replace(**edge))
        assert climb["converged"] and climb["gains"] == g
        assert climb["result"]["crossover_low_hz"] > climb["start_result"]["crossover_low_hz"]


def test_the_observer_is_an_option_of_corrected_notch_only():
    with pytest.raises(pl.PiezoloopError, match="dob_hz"):
        pl.Controller("corrected", dob_hz=10.0)
    with pytest.raises(pl.PiezoloopError, match="dob_hz"):
        pl.Controller("corrected-notch", notch_hz=1000.0, dob_hz=-1.0)
    with pytest.raises(pl.PiezoloopError, match="kappa_I"):
        pl.Controller("corrected-notch", notch_hz=1000.0, dob_hz=10.0, kappa_I=0.0)


def test_the_observer_step_equals_the_reference_and_its_export():
    """The realistic loop with the observer on (set 1's suite gains, lines off) equals
    tests/reference.py's independent step (1d), and the exported C replays its sequence,
    with faults, with the bits of Controller.step."""
    _assert_loop_and_export_replay(1, digital.NOTCH_GAINS_BY_SET[1]._replace(
        internal_model_rate=0.0))


def _assert_loop_and_export_replay(set_no, g):
    """The realistic loop with ``g`` equals tests/reference.py's step, and the exported C
    replays its measurement sequence, with faults, with the bits of Controller.step."""
    from test_digital_reference import assert_same_loop, reference_loop

    r = pl.simulate(set=set_no, controller="corrected-notch", t_end=0.1, metrics_from=0.05,
                    gains=g, **digital.REALISTIC)
    assert_same_loop(r, reference_loop(r.scenario, r.t.size))
    _assert_the_export_replays(g, r, set_no)


def _realistic_ctrl(g, set_no=1, reference=None):
    """corrected-notch with gains ``g`` on set ``set_no``'s realistic condition (``None``:
    the default reference, as ``pl.simulate``'s)."""
    R = digital.REALISTIC
    return pl.Controller("corrected-notch", model=pl.TABLE_I[set_no],
                         sample_time=R["sample_time"], amplifier=R["amplifier"],
                         delay_samples=R["delay_samples"], notch_hz=R["modes"][0][0],
                         notch_zeta=R["modes"][0][1], gains=g, reference=reference)


def _assert_the_export_replays(g, r, set_no=1, reference=None):
    """The exported C step of corrected-notch with gains ``g`` (set ``set_no``, realistic)
    replays Controller.step bit for bit on the measurements of the run ``r``, with faults."""
    import shutil
    import tempfile

    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler")
    from piezoloop.codegen import compile_c, export_c
    ctrl = _realistic_ctrl(g, set_no, reference)
    y = r.y_meas.copy()
    ua = np.concatenate([[0.0], r.u[:-1]])
    y[100:103] = math.nan
    y[400:402] = 1e7
    ua[::3] = math.nan
    ctrl.reset()
    mine = np.array([ctrl.step(float(a), float(b)) for a, b in zip(y, ua)])
    with tempfile.TemporaryDirectory() as d:
        export_c(ctrl, d)
        lib = compile_c(d)
        np.testing.assert_array_equal(lib.steps(y, ua).view(np.int64), mine.view(np.int64))


# --- (3f) the two-degree-of-freedom feedforward (docs/digital.md section 17) ------------

def test_the_two_dof_term_is_the_equation():
    """One step from a state where the compensator's h_f (-2 µm) is not the observer's h
    (1 µm; no delay, k = 0, u at the level applied, so the law's h is that h): the option
    moves the law's rate by v_ff_dot (1 / b_f - 1 / b) exactly (to rounding), with
    v_ff_dot = (x_d_ddot - A x_d_dot) / B of the reference and both slopes (1a) in the
    direction of their own rates; with h_f = h the rate is the law's, bit for bit."""
    from piezoloop import _digital_kernels as DK

    m = pl.TABLE_I[1]
    # gains fixed here (section 15.1's set 1 design), not the suite's: the state below puts
    # the law's rate u_dot up with them, so the two slopes differ (with 15.2's it falls, and
    # both slopes are the one of h_f's direction: the term would be 0, the check vacuous)
    g = digital.NOTCH_GAINS_BY_SET[1]._replace(kappa_1=3000.0, kappa_I=2250000.0, lambda_=500.0,
                                               theta=100.0, internal_model_rate=0.0,
                                               dob_hz=0.0)
    ref = Sine(40.0, 10.0, offset=0.0, phase=0.3)
    ctrl = digital.LawController("corrected-notch", model=m, sample_time=1e-4,
                                 delay_samples=0, gains=g, reference=ref, notch_hz=1000.0)
    cs0 = ctrl.state.copy()
    cs0[DK.CS_H_HAT], cs0[DK.CS_FF_H] = 1.0, -2.0
    cs0[DK.CS_U] = cs0[DK.CS_U_APPLIED] = cs0[DK.CS_U_NEXT] = 20.0
    cp_off, cp_on = ctrl.pack.copy(), ctrl.pack.copy()
    cp_on[DK.CP_FF] = 1.0
    s_off, s_on, s_same = cs0.copy(), cs0.copy(), cs0.copy()
    s_same[DK.CS_FF_H] = 1.0
    DK.controller_step(s_off, cp_off, 0.0, math.nan)
    DK.controller_step(s_on, cp_on, 0.0, math.nan)
    DK.controller_step(s_same, cp_on, 0.0, math.nan)
    Ts = 1e-4
    u_dot = (s_off[DK.CS_U] - 20.0) / Ts
    w = 2 * math.pi * 10.0
    x_dot, x_ddot = 40.0 * w * math.cos(0.3), -40.0 * w * w * math.sin(0.3)
    v_ff_dot = (x_ddot - m.A * x_dot) / m.B

    def slope(h, s):
        return max(m.d_p - m.A_bw + math.copysign(1.0, s) * m.B_bw * h + m.G_bw * abs(h),
                   g.b_min)

    want = v_ff_dot * (1.0 / slope(-2.0, v_ff_dot) - 1.0 / slope(1.0, u_dot))
    assert abs(want) > 10.0                                       # V/s: not vacuous
    assert (s_on[DK.CS_U] - s_off[DK.CS_U]) / Ts == pytest.approx(want, rel=1e-9)
    assert s_same[DK.CS_U] == s_off[DK.CS_U]


def test_on_the_nominal_plant_the_two_dof_loop_is_the_laws():
    """Model = plant, no modes, no converters, both started at rest: the compensator's h_f
    (along the law's voltage) follows the observer's h (along the levels the model
    applied; the two paths differ by the mid-sample hold's half step at each reversal), so
    the inversion on b_f is the law's own and the loop runs as without the option: the
    commands agree to 5e-3 of what the option moves them by on a plant with a 20 % d_p
    error (measured 1.4e-3: 7e-5 against 0.05 V)."""
    from piezoloop.signals import Steps

    m = pl.TABLE_I[1]
    g = digital.NOTCH_GAINS_BY_SET[1]._replace(internal_model_rate=0.0)
    ref = Steps((0.0, 0.03), (30.0, -10.0), 0.02)
    n = 800
    _, _, u_off, _ = _dob_loop(m, g, ref, n)
    _, _, u_on, _ = _dob_loop(m, g._replace(two_dof=1.0), ref, n)
    _, _, u_off_err, _ = _dob_loop(m._replace(d_p=1.2 * m.d_p), g, ref, n)
    _, _, u_on_err, _ = _dob_loop(m._replace(d_p=1.2 * m.d_p), g._replace(two_dof=1.0), ref, n)
    moved = np.max(np.abs(u_on_err - u_off_err))
    assert moved > 1e-3                                             # V
    assert np.max(np.abs(u_on - u_off)) < 5e-3 * moved


def test_the_two_dof_feedforward_leaves_the_loops_ms():
    """The option inverts the reference's share of the rate on another slope; at the rule's
    operating point (the reference rising at 48 µm/s) the linearised loop's Ms is the
    same to 1e-3 at the nominal slope and at r_hi (the rule's pass is unchanged)."""
    g = digital.NOTCH_GAINS_BY_SET[1]
    for ratio in (1.0, 1.55):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ms = [analysis.loop_peak_sensitivity(
                pl.TABLE_I[1], gg, 1e-4, 1, digital.REALISTIC["modes"],
                controller="corrected-notch", slope_ratio=ratio)[1]
                for gg in (g, g._replace(two_dof=1.0))]
        assert ms[1] == pytest.approx(ms[0], rel=1e-3)


def test_two_dof_is_an_option_of_corrected_notch_only_and_exports():
    """Refused on another law and off {0, 1}; the exported C step replays Controller.step
    with it on, with faults, bit for bit."""
    with pytest.raises(pl.PiezoloopError, match="two_dof"):
        pl.Controller("corrected", two_dof=1.0)
    with pytest.raises(pl.PiezoloopError, match="two_dof"):
        pl.Controller("corrected-notch", notch_hz=1000.0, two_dof=0.5)
    g = digital.NOTCH_GAINS_BY_SET[1]._replace(internal_model_rate=0.0, two_dof=1.0)
    r = pl.simulate(set=1, controller="corrected-notch", t_end=0.1, metrics_from=0.05,
                    gains=g, **digital.REALISTIC)
    _assert_the_export_replays(g, r)


def test_the_dither_rule_puts_the_band_where_a_corner_slope_reaches_zero():
    # docs/digital.md section 16: b_warn is the model's smaller branch slope at the |h|
    # where the smallest slope over the ±20 % box reaches zero; checked here against the
    # 32 corners themselves (each slope is affine in one parameter, so a corner is the min)
    from piezoloop import baselines

    m = pl.TABLE_I[2]
    b_warn, h_star = tuning.dither_rule(m)

    def b_low(p, h):
        return (p.d_p - p.A_bw) + (p.G_bw - p.B_bw) * h

    corners = digital.corner_plants(m)
    assert min(b_low(p, h_star) for p in corners) == pytest.approx(0.0, abs=1e-12)
    assert min(b_low(p, 0.99 * h_star) for p in corners) > 0.0
    assert b_warn == pytest.approx(b_low(m, h_star), rel=1e-12)
    assert 0.0 < h_star < baselines.branch_slopes(m)[2]        # inside the model's loop
    # the model's own slope never reaches zero on its loop: with no spread, off
    assert tuning.dither_rule(m, spread=0.0) == (0.0, math.inf)
    for s in (1, 3):                       # the box's slopes stay positive on sets 1 and 3
        assert tuning.dither_rule(pl.TABLE_I[s]) == (0.0, math.inf)


def test_a_reversal_on_a_negative_slope_branch_snaps_by_the_bouc_wen_integral():
    # docs/digital.md section 16: set 2's corner d_p -20 %, A_bw +20 %, B_bw +20 % reaches the
    # 0.1 Hz sine's extreme at h = -45 µm; raising u from there (the only way back) first
    # lowers v = d_p u - h until h = (A_bw - d_p) / B_bw, by
    # (d_p / B) ln((A - B h0) / (A - B h1)) - (h1 - h0): the plant's exact jump (1a) agrees
    from piezoloop._digital_kernels import bw_jump

    p = digital.corner_plants(pl.TABLE_I[2])[14]
    assert (p.d_p, p.A_bw, p.B_bw) == pytest.approx((1.28, 1.08, 0.0096))
    h0, h1 = -45.0, (p.A_bw - p.d_p) / p.B_bw
    du = np.full(20000, 1e-3)              # raise u in 1 mV moves
    h, v, vs, hs = h0, 0.0, [], []
    for d in du:
        h_new = bw_jump.py_func(h, d, p.A_bw, p.B_bw, p.G_bw)
        v += p.d_p * d - (h_new - h)
        h = h_new
        vs.append(v)
        hs.append(h)
    k = int(np.argmin(vs))
    dip = vs[k]
    exact = p.d_p / p.B_bw * math.log((p.A_bw - p.B_bw * h0) / (p.A_bw - p.B_bw * h1)) - (h1 - h0)
    assert dip == pytest.approx(exact, rel=1e-3)
    assert -2.0 < exact < -1.9             # the 1.77 µm of the row (plus y_d's own motion)
    assert hs[k] == pytest.approx(h1, abs=0.01) and vs[-1] > dip   # then v rises again


def test_the_observer_holding_the_mean_measurement_removes_its_half_sample_lag():
    """Regression (docs/digital.md section 16): the observer (4)'s ZOH held y_{k-1} over the
    sample, half a sample behind the measurement; with an exact model and no noise its
    correction turned that lag into an error of h_hat that grows with theta (set 2's
    theta 300: 5e-3 µm rms at 10 Hz, 100 kHz). Holding (y_{k-1} + y_k) / 2
    (``observer_mid_y``) takes the lag out: the error falls by more than 100x; with theta
    small enough that the observer's own correction is negligible both holds give an exact
    h_hat (the lag acts only through the correction)."""
    from piezoloop import benchmark_suite as bs

    case = bs.Case("sine 10 Hz", Sine(40.0, 10.0), 0.3, "sine", 10.0)
    g = digital.NOTCH_GAINS_BY_SET[2]._replace(dob_hz=0.0)
    err = {}
    for theta in (1e-3, 300.0):
        for mid in (0.0, 1.0):
            r = bs.run_one("corrected-notch", case, "ideal", 2, metrics_from=0.1,
                           gains=g._replace(theta=theta, observer_mid_y=mid))
            m = np.asarray(r.t) >= 0.1
            err[theta, mid] = np.sqrt(np.mean((np.asarray(r.h_hat) - np.asarray(r.h))[m] ** 2))
    assert err[300.0, 0.0] > 1e-3                       # the lag's error, at theta 300
    assert err[300.0, 1.0] < 1e-2 * err[300.0, 0.0]     # gone with the mean
    assert err[1e-3, 0.0] < 1e-8 and err[1e-3, 1.0] < 1e-8   # no correction, no lag


def test_the_mean_measurement_step_equals_the_reference_and_its_export():
    """Set 2's suite gains (with (1y) and the observer (1d)): the realistic loop equals
    tests/reference.py's independent step, and the exported C replays its sequence, with
    faults, with the bits of Controller.step."""
    g = digital.NOTCH_GAINS_BY_SET[2]
    assert g.observer_mid_y == 1.0
    _assert_loop_and_export_replay(2, g)


def test_the_mean_measurement_is_an_option_of_corrected_notch_only():
    with pytest.raises(pl.PiezoloopError, match="observer_mid_y"):
        pl.simulate(set=2, controller="corrected-preview", t_end=0.01, sample_time=1e-4,
                    gains=digital.NOTCH_GAINS._replace(observer_mid_y=1.0))
    with pytest.raises(pl.PiezoloopError, match="0 or 1"):
        pl.simulate(set=2, controller="corrected-notch", t_end=0.01, notch_hz=1000.0,
                    sample_time=1e-4, gains=digital.NOTCH_GAINS._replace(observer_mid_y=0.5))


# --- (4q) the DAC's error fed back, zeros at the notched mode (docs/digital.md section 18) --

def _shaped_controller(g, r):
    R = digital.REALISTIC
    return pl.Controller("corrected-notch", model=pl.TABLE_I[3], sample_time=R["sample_time"],
                         amplifier=R["amplifier"], delay_samples=R["delay_samples"],
                         notch_hz=R["modes"][0][0], notch_zeta=R["modes"][0][1], gains=g,
                         reference=Sine(40.0, 0.1), initial=REST)


def test_the_shaped_command_is_a_dac_code_whose_error_has_a_zero_at_the_mode():
    """Set 3's measurements of a realistic 0.1 Hz sine replayed through Controller.step:
    with (4q) every command is a DAC code, the rounding error e stays within q / 2, the
    command is the code nearest the law's mid-sample voltage (4m) plus c_1 e_{k-1} +
    c_2 e_{k-2}, and the command's departure from that voltage has (almost) no 1 kHz
    content: its DFT there is the edges' few q, against the plain rounding's sqrt(N) q."""
    from piezoloop import _digital_kernels as DK

    g = digital.NOTCH_GAINS_BY_SET[3]._replace(dac_shaping=1.0)
    R = digital.REALISTIC
    r = pl.simulate(set=3, controller="corrected-notch", t_end=2.0, metrics_from=1.0,
                    gains=g, reference=Sine(40.0, 0.1), initial=REST, **R)
    q = R["amplifier"].quantum_V
    w_m = 2.0 * math.pi * R["modes"][0][0] * R["sample_time"]
    c_1 = -2.0 * math.cos(w_m)
    ctrl = _shaped_controller(g, r)
    n = r.t.size
    cmd, mid, err = np.empty(n), np.empty(n), np.empty(n)
    ua = np.concatenate([[0.0], r.u[:-1]])
    for k in range(n):
        u0 = ctrl.state[DK.CS_U]
        cmd[k] = ctrl.step(float(r.y_meas[k]), float(ua[k]))
        mid[k] = 0.5 * (u0 + ctrl.state[DK.CS_U])            # (4m) off the limits
        err[k] = ctrl.state[DK.CS_NS]
    np.testing.assert_array_equal(cmd, r.u_cmd)          # the loop's own commands
    codes = (cmd - R["amplifier"].u_min) / q
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-6)
    assert np.max(np.abs(err)) <= 0.5 * q * (1 + 1e-9)
    e1 = np.concatenate([[0.0], err[:-1]])
    e2 = np.concatenate([[0.0, 0.0], err[:-2]])
    target = mid + c_1 * e1 + e2
    np.testing.assert_allclose(cmd, target + err, atol=1e-9)
    assert np.max(np.abs(cmd - target)) <= 0.5 * q * (1 + 1e-9)
    ph = np.exp(-1j * w_m * np.arange(n))
    shaped = abs(np.sum((cmd - mid) * ph))
    plain_err = R["amplifier"].u_min + q * np.round((mid - R["amplifier"].u_min) / q) - mid
    plain = abs(np.sum(plain_err * ph))
    assert shaped < 4.0 * q                 # |1 + c_1 + c_2| q / 2 at each end and rounding
    assert plain > 10.0 * shaped


def test_dac_shaping_takes_the_modes_ringing_out_of_set_3s_slow_rows():
    """Set 3 (d_p 10 µm/V: one DAC code is 0.044 µm) realistic 0.1 Hz sine: without (4q)
    most of the error's power sits at the 1 kHz mode (the DAC's one-code steps ringing it)
    and its max |e| is above the feedforward-pi's; with it the mode's band loses most of
    its power and the max |e| falls below half the feedforward-pi's without it. The
    feedforward-pi with the same output stage (its (4q) option, the suite's on set 3: issue
    20) has the same cause and the same cure: its mode's band and max |e| fall too."""
    from piezoloop import baselines
    from piezoloop import benchmark_suite as bs

    case = bs.references()[0]
    g = digital.NOTCH_GAINS_BY_SET[3]

    def run(controller, **kw):
        r = bs.run_one(controller, case, "realistic", 3, **kw)
        m = np.asarray(r.t) >= bs.METRICS_FROM_S
        e = (np.asarray(r.y) - np.asarray(r.y_d))[m]
        P = np.abs(np.fft.rfft(e)) ** 2
        f = np.fft.rfftfreq(e.size, 1e-4)
        return np.max(np.abs(e)), P[(f > 700) & (f < 1500)].sum() / P.sum()

    off, band_off = run("corrected-notch", gains=g._replace(dac_shaping=0.0))
    on, band_on = run("corrected-notch", gains=g._replace(dac_shaping=1.0))
    ff, ff_band = run("feedforward-pi", tuning=baselines.tune(
        "feedforward-pi", pl.TABLE_I[3], modes=digital.REALISTIC["modes"]))
    ff_on, ff_band_on = run("feedforward-pi")
    assert bs.baseline_shaping(3) and not bs.baseline_shaping(1)
    assert band_off > 0.5 and band_on < 0.5 * band_off
    assert off > ff and on < 0.5 * ff
    assert ff_band_on < 0.5 * ff_band and ff_on < 0.5 * ff


def test_dac_shaping_is_an_option_of_corrected_notch_only_and_exports():
    """Refused on another law and off {0, 1}; the realistic loop with it equals
    tests/reference.py's step and the exported C replays it, with faults, bit for bit; the
    rule's linear loop (no DAC in it) does not see it."""
    with pytest.raises(pl.PiezoloopError, match="dac_shaping"):
        pl.Controller("corrected", dac_shaping=1.0)
    with pytest.raises(pl.PiezoloopError, match="dac_shaping"):
        pl.Controller("corrected-notch", notch_hz=1000.0, dac_shaping=0.5)
    g = digital.NOTCH_GAINS_BY_SET[3]._replace(dac_shaping=1.0)
    _assert_loop_and_export_replay(3, g)
    R = digital.REALISTIC
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ms = [analysis.loop(pl.TABLE_I[3], gg, 1e-4, 1, R["modes"], creep=R["creep"],
                            controller="corrected-notch").peak_sensitivity
              for gg in (g, g._replace(dac_shaping=0.0))]
    assert ms[0] == ms[1]
# --- (3g) the feasible-reference governor, (4h) the hold after the slew clamp ------------
# (docs/digital.md section 19)

def _model_slope(m, h, s, b_min):
    return max(m.d_p - m.A_bw + math.copysign(1.0, s) * m.B_bw * h + m.G_bw * abs(h), b_min)


@pytest.mark.parametrize("compiled", [True, False])
def test_the_governor_is_a_rate_limiter_at_the_models_slope(compiled):
    """Within one sample's v_max Ts the reference passes as it is (its rate clipped at
    v_max); beyond, r moves by v_max Ts towards it, v_max = rate_v b, b the model's slope
    (1a) in the direction of the move at the law's h (clipped at h_sat)."""
    from piezoloop import _digital_kernels as DK
    from piezoloop._kernels import LawModel

    f = DK.feasible_reference if compiled else DK.feasible_reference.py_func
    p = pl.TABLE_I[1]
    m = LawModel(p.d_p, p.A_bw, p.B_bw, p.G_bw, -1.0 / p.tau, 1.0 / p.tau)
    Ts, rate_v, b_min = 1e-4, 5e3, 1e-2
    for h, s in ((3.0, 1.0), (3.0, -1.0), (-4.0, 1.0)):
        v_max = rate_v * _model_slope(p, h, s, b_min)
        # far: one sample's feasible move
        r, r_dot, r_ddot = f(10.0, 10.0 + s * 5.0, 7.0, 3.0, h, rate_v, Ts, m, b_min, 0.0)
        assert (r, r_dot, r_ddot) == (10.0 + s * v_max * Ts, s * v_max, 0.0)
        # near, slow: the reference itself, bit for bit
        near = 10.0 + s * 0.5 * v_max * Ts
        assert f(10.0, near, 0.5 * v_max, 3.0, h, rate_v, Ts, m, b_min, 0.0) == (
            near, 0.5 * v_max, 3.0)
        # near, fast: its position, the rate clipped
        assert f(10.0, near, 2.0 * v_max, 3.0, h, rate_v, Ts, m, b_min, 0.0) == (
            near, v_max, 0.0)
    # h_sat: the slope at the clipped h
    v_sat = rate_v * _model_slope(p, 2.0, 1.0, b_min)
    assert f(0.0, 5.0, 0.0, 0.0, 3.0, rate_v, Ts, m, b_min, 2.0)[0] == pytest.approx(
        v_sat * Ts, rel=1e-15)


def test_the_slew_hold_keeps_the_observer_after_a_clamped_sample_only():
    """(4h) One step of a state with the disturbance observer's estimate at 0.3 µm: after a
    slew-clamped sample the estimate is held to the bit; without the hold, or without the
    flag, it moves; the step sets the flag where its own clamp cut the law's rate."""
    from piezoloop import _digital_kernels as DK

    g = digital.NOTCH_GAINS_BY_SET[1]._replace(internal_model_rate=0.0)
    ctrl = _realistic_ctrl(g)
    cs0 = ctrl.state.copy()
    cs0[DK.CS_K], cs0[DK.CS_DOB], cs0[DK.CS_SLEWED] = 5.0, 0.3, 1.0
    cp_on = ctrl.pack.copy()
    cp_on[DK.CP_SLEW_HOLD] = 1.0
    held, free, unflagged = cs0.copy(), cs0.copy(), cs0.copy()
    unflagged[DK.CS_SLEWED] = 0.0
    y = 40.0            # far from the state: the law's rate is past the slew limit
    DK.controller_step(held, cp_on, y, math.nan)
    DK.controller_step(free, ctrl.pack, y, math.nan)
    DK.controller_step(unflagged, cp_on, y, math.nan)
    assert held[DK.CS_DOB] == 0.3
    assert free[DK.CS_DOB] != 0.3 and unflagged[DK.CS_DOB] == free[DK.CS_DOB]
    assert abs(held[DK.CS_U] - cs0[DK.CS_U]) == pytest.approx(
        ctrl.pack[DK.CP_SLEW] * 1e-4, rel=1e-9)                   # this step was clamped
    assert held[DK.CS_SLEWED] == 1.0 and free[DK.CS_SLEWED] == 1.0   # the hold's flag only
    assert free[DK.CS_SLEWED] == cs0[DK.CS_SLEWED]


def test_the_governor_and_the_slew_hold_are_options_of_corrected_notch_only_and_export():
    """Refused on another law, below 0 and off {0, 1}; with both on, on a run where the
    governor binds and the slew clamp acts, the exported C step replays Controller.step bit
    for bit with faults; with the governor at a fraction the reference never asks for,
    the run is the run without it, bit for bit."""
    from piezoloop import _digital_kernels as DK

    with pytest.raises(pl.PiezoloopError, match="ref_slew"):
        pl.Controller("corrected", ref_slew=0.5)
    with pytest.raises(pl.PiezoloopError, match="ref_slew"):
        pl.Controller("corrected-notch", notch_hz=1000.0, ref_slew=-0.5)
    with pytest.raises(pl.PiezoloopError, match="slew_hold"):
        pl.Controller("corrected-notch", notch_hz=1000.0, slew_hold=0.5)
    with pytest.raises(pl.PiezoloopError, match="slew_hold"):
        pl.Controller("corrected", slew_hold=1.0)
    base = digital.NOTCH_GAINS_BY_SET[1]._replace(internal_model_rate=0.0)
    r0 = pl.simulate(set=1, controller="corrected-notch", t_end=0.1, metrics_from=0.05,
                     gains=base, **digital.REALISTIC)
    r1 = pl.simulate(set=1, controller="corrected-notch", t_end=0.1, metrics_from=0.05,
                     gains=base._replace(ref_slew=10.0), **digital.REALISTIC)
    np.testing.assert_array_equal(r1.u, r0.u)
    g = base._replace(ref_slew=0.5, slew_hold=1.0)
    step = Steps(times=[0.03], levels=[60.0], rise_time=0.005, initial=0.0)
    r = pl.simulate(set=1, controller="corrected-notch", t_end=0.1, metrics_from=0.05,
                    gains=g, reference=step, **digital.REALISTIC)
    # not vacuous: the governor's r leaves the reference, the clamp acts
    ctrl = _realistic_ctrl(g, reference=step)
    gov, slewed = [], []
    for y_k in r.y_meas:
        ctrl.step(float(y_k))
        gov.append(ctrl.state[DK.CS_GOV_R] - ctrl.state[DK.CS_Y_D])
        slewed.append(ctrl.state[DK.CS_SLEWED])
    assert max(abs(v) for v in gov) > 1.0 and sum(slewed) > 0
    _assert_the_export_replays(g, r, reference=step)


def test_the_pre_reversal_follows_only_a_move_the_law_did_not_follow():
    """(3v) After a 30 µm move measured at 0 (the law's error E = 30 µm) the pre-reversal's
    amplitude is sgn(D) min(a |D|, E) and it starts where the reference comes to rest;
    after the same move measured on the reference (E = 0) there is none."""
    from piezoloop import _digital_kernels as DK

    a = 0.15
    g = digital.NOTCH_GAINS_BY_SET[1]._replace(internal_model_rate=0.0, pre_reverse=a)
    step = Steps(times=[0.002], levels=[-30.0], rise_time=0.005, initial=0.0)
    lagging, following = _realistic_ctrl(g, reference=step), _realistic_ctrl(g, reference=step)
    for k in range(100):                                 # 10 ms: the move ends at 7 ms
        lagging.step(0.0)
        following.step(float(step.evaluate(k * 1e-4)[0]))
    assert lagging.state[DK.CS_PR_AMP] == pytest.approx(-a * 30.0, rel=1e-12)
    t_rest = 0.007 - lagging.pack[DK.CP_PREVIEW_T]      # the law runs one preview ahead
    assert 0.0 <= lagging.state[DK.CS_PR_T0] - (t_rest + 1e-4) < 1.5e-4
    assert following.state[DK.CS_PR_AMP] == 0.0
    assert following.state[DK.CS_PR_EMAX] < digital.PRE_REVERSE_MIN_ERROR * 30.0


def test_the_pre_reversal_holds_the_level_at_a_smaller_voltage_and_exports():
    """Set 1's slowest corner (run 9 of the benchmark's steps), an 80 µm edge the slew limit
    cuts: with the pre-reversal the stage holds the new level (to 0.1 µm, 60 ms on) at a
    smaller |u| than without (the reversal's inner branch); the exported C step replays it."""
    g0 = digital.NOTCH_GAINS_BY_SET[1]._replace(pre_reverse=0.0)
    p = digital.corner_plants(pl.TABLE_I[1])[9]
    step = Steps(times=[0.05, 0.15], levels=[40.0, -40.0], rise_time=0.02, initial=0.0)
    u_rest = []
    for g in (g0, g0._replace(pre_reverse=0.15)):
        r = pl.simulate(set=1, controller="corrected-notch", t_end=0.25, metrics_from=0.0,
                        gains=g, reference=step, params=p, **digital.REALISTIC)
        t = np.asarray(r.t)
        rest = (t > 0.23) & (t < 0.25)
        assert np.max(np.abs(np.asarray(r.y)[rest] + 40.0)) < 0.1
        u_rest.append(np.mean(np.abs(np.asarray(r.u)[rest])))
    assert u_rest[1] < u_rest[0] - 1.0                     # V
    _assert_the_export_replays(g, r, reference=step)
