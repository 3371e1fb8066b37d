"""Closed loop: the numbers issue 2 names, as assertions, and divergence reporting.

The contract runs are the paper's full scenario (Section V): 10 s, ode5 at
1e-4 s, y_d = 80 sin(0.2 pi t) µm, plant [x, h] = [3, -2], observer at zero,
gains k_1 = 20, k_2 = 15, kappa_1 = 500, theta = 100. Metrics are over t >= 2 s.
"""

import math

import numpy as np
import pytest

from piezoloop import TABLE_I, PlantParams, make_scenario, run, simulate
from piezoloop.api import DIVERGENCE_BOUND, METRICS_FROM_S, compute_metrics

METRIC_KEYS = {"set", "controller", "disturbance", "diverged", "diverged_at_s", "divergence_kind",
               "max_abs_error_um", "rms_error_um", "max_abs_u_V", "max_abs_udot_V_per_s"}
SIGNALS = ("t", "y", "y_d", "u", "u_dot", "x", "h", "x_hat", "h_hat", "h_d", "xi")
_cache = {}


def paper_run(set_number, controller="corrected", disturbance="none", solver="ode5", **kw):
    """One full paper run, memoised: several tests read the same trajectory."""
    key = (set_number, controller, disturbance, solver, tuple(sorted(kw.items())))
    if key not in _cache:
        _cache[key] = simulate(set=set_number, controller=controller, disturbance=disturbance,
                               t_end=10.0, dt=1e-4, solver=solver, warn=False, **kw)
    return _cache[key]


def assert_metrics_consistent(r):
    m = r.metrics
    assert set(m) == METRIC_KEYS
    sc = r.scenario
    assert m["controller"] == sc.controller and m["disturbance"] == sc.disturbance_name
    assert m["diverged"] is r.diverged
    assert m["max_abs_u_V"] == pytest.approx(np.max(np.abs(r.u)), rel=1e-15)
    assert m["max_abs_udot_V_per_s"] == pytest.approx(np.max(np.abs(r.u_dot)), rel=1e-15)
    if r.diverged:
        assert m["max_abs_error_um"] is None and m["rms_error_um"] is None
        assert isinstance(m["diverged_at_s"], float)
    else:
        assert m["diverged_at_s"] is None
        window = r.t >= METRICS_FROM_S
        err = r.y[window] - r.y_d[window]
        assert m["max_abs_error_um"] == pytest.approx(np.max(np.abs(err)), rel=1e-12)
        assert m["rms_error_um"] == pytest.approx(np.sqrt(np.mean(err**2)), rel=1e-12)
        assert 0.0 <= m["rms_error_um"] <= m["max_abs_error_um"]


# --- the numbers it must reach ----------------------------------------------------------

@pytest.mark.parametrize("set_number", [1, 2, 3, 4])
def test_corrected_tracks_to_10_nm_without_disturbance(set_number):
    r = paper_run(set_number)
    assert not r.diverged
    assert r.metrics["set"] == set_number
    assert r.metrics["max_abs_error_um"] <= 0.01
    assert_metrics_consistent(r)
    # the reference really is the paper's, sampled at 1e-4 s over the whole horizon
    np.testing.assert_allclose(r.y_d, 80.0 * np.sin(0.2 * np.pi * r.t), atol=1e-12)
    assert len(r.t) == 100_001 and r.t[-1] == pytest.approx(10.0)
    assert np.all(np.diff(r.t) == pytest.approx(1e-4))
    assert (r.x[0], r.h[0], r.x_hat[0], r.h_hat[0]) == (3.0, -2.0, 0.0, 0.0)


@pytest.mark.parametrize("set_number", [1, 2, 3, 4])
def test_corrected_rejects_the_papers_disturbances_to_0_2_um(set_number):
    r = paper_run(set_number, disturbance="paper")
    assert not r.diverged
    assert r.metrics["disturbance"] == "paper"
    assert_metrics_consistent(r)
    assert r.metrics["max_abs_error_um"] <= 0.2


def test_set_2_needs_the_dither_and_its_gain_explanation_holds():
    """Without the dither (C7) set 2 misses 0.2 µm under the paper's disturbances: its
    input gain dv/du = d_p - A_bw + B_bw sgn(u_dot) h (G_bw = 0) changes sign at
    h = 87.5 µm, which the disturbance pushes h past. The dither keeps h below it."""
    p = TABLE_I[2]
    assert (p.d_p - p.A_bw) / p.B_bw == pytest.approx(87.5)
    bare = paper_run(2, disturbance="paper", dither_V=0.0)
    assert not bare.diverged
    assert 0.2 < bare.metrics["max_abs_error_um"] < 1.0
    assert np.max(bare.h) > 95.0, "the disturbance pushes h past the gain's zero"
    dithered = paper_run(2, disturbance="paper")
    assert dithered.metrics["max_abs_error_um"] <= 0.1
    assert np.max(dithered.h) < 93.0


@pytest.mark.parametrize("set_number", [1, 3, 4])
@pytest.mark.parametrize("disturbance", ["none", "paper"])
def test_dither_stays_off_where_no_branch_slope_is_lost(set_number, disturbance):
    on = paper_run(set_number, disturbance=disturbance)
    off = paper_run(set_number, disturbance=disturbance, dither_V=0.0)
    np.testing.assert_array_equal(on.y, off.y)


def test_set_2_dither_result_does_not_depend_on_the_solver():
    fixed = paper_run(2, disturbance="paper")
    stiff = paper_run(2, disturbance="paper", solver="stiff", rtol=1e-8, atol=1e-8)
    assert not stiff.diverged
    window = fixed.t >= 2.0
    # ode5 resolves the 500 Hz dither with 20 steps a period: agreement to 0.01 µm
    assert np.max(np.abs(stiff.y[window] - fixed.y[window])) < 0.01
    assert stiff.metrics["max_abs_error_um"] <= 0.1


def test_ode5_and_adaptive_agree_on_the_papers_scenario():
    fixed = paper_run(1)
    adaptive = paper_run(1, solver="adaptive", rtol=1e-10, atol=1e-10)
    assert not adaptive.diverged
    np.testing.assert_allclose(adaptive.t, fixed.t, rtol=0, atol=1e-9)
    window = fixed.t >= 2.0
    assert np.max(np.abs(adaptive.y[window] - fixed.y[window])) <= 1e-6
    for key in ("max_abs_error_um", "rms_error_um"):
        assert adaptive.metrics[key] == pytest.approx(fixed.metrics[key], abs=1e-6)
    for key in ("max_abs_u_V", "max_abs_udot_V_per_s"):
        assert adaptive.metrics[key] == pytest.approx(fixed.metrics[key], rel=1e-6)
    assert {k: adaptive.metrics[k] for k in ("set", "controller", "disturbance", "diverged",
                                            "diverged_at_s")} == \
        {k: fixed.metrics[k] for k in ("set", "controller", "disturbance", "diverged",
                                      "diverged_at_s")}
    assert_metrics_consistent(adaptive)


def test_corrected_law_removes_the_hysteresis_loop_from_the_yd_y_map():
    """Fig. 7(b): past the transient, y against y_d is the identity line."""
    r = paper_run(1)
    last = r.t >= 2.0
    slope, intercept = np.polyfit(r.y_d[last], r.y[last], 1)
    assert slope == pytest.approx(1.0, abs=1e-6) and abs(intercept) < 1e-6


# --- divergence of the published law ----------------------------------------------------

def test_published_law_diverges_for_set_1_and_is_reported():
    r = paper_run(1, controller="published")
    m = r.metrics
    assert r.diverged and m["diverged"] is True
    assert isinstance(m["diverged_at_s"], float) and 0.0 < m["diverged_at_s"] < 2.0
    assert m["max_abs_error_um"] is None and m["rms_error_um"] is None
    assert_metrics_consistent(r)
    d = r.divergence
    assert d.time_s == m["diverged_at_s"]
    assert set(d.state) == {"x", "h", "x_hat", "h_hat", "u", "xi"}
    assert d.reason in ("state beyond bound", "non-finite state")
    assert any(not math.isfinite(v) or abs(v) > DIVERGENCE_BOUND for v in d.state.values())


@pytest.mark.parametrize("set_number", [1, 2, 3, 4])
def test_divergent_results_stop_at_the_divergence(set_number):
    """Every published run (all diverge) returns only valid samples, before diverged_at_s."""
    r = paper_run(set_number, controller="published")
    assert r.diverged
    t_div = r.metrics["diverged_at_s"]
    n = len(r.t)
    for name in SIGNALS:
        arr = getattr(r, name)
        assert len(arr) == n, name
        if name != "h_d":
            assert np.all(np.isfinite(arr)), name
    assert np.all(np.isfinite(r.h_d))
    assert r.t[-1] < t_div <= r.t[-1] + 1e-4 + 1e-12
    state = np.column_stack([r.x, r.h, r.x_hat, r.h_hat, r.u, r.xi])
    assert np.max(np.abs(state)) <= DIVERGENCE_BOUND
    assert_metrics_consistent(r)


def test_divergence_bound_is_respected_and_earlier_for_a_smaller_bound():
    big = paper_run(1, controller="published")
    small = simulate(set=1, controller="published", t_end=2.0, bound=1e3)
    assert small.diverged and small.divergence.reason == "state beyond bound"
    assert small.metrics["diverged_at_s"] < big.metrics["diverged_at_s"]
    state = np.column_stack([small.x, small.h, small.x_hat, small.h_hat, small.u, small.xi])
    assert np.max(np.abs(state)) <= 1e3


def test_non_finite_state_is_detected_without_returning_nan(no_class_warning):
    """No bound: B_bw + G_bw < 0 makes h grow like exp(0.1 u) until it overflows."""
    with np.errstate(all="ignore"):
        r = simulate(params=PlantParams(1.0, 0.5, -0.05, -0.05), controller="open-loop",
                     u_amplitude=1e4, t_end=3.0, bound=math.inf)
    assert r.diverged and r.divergence.reason == "non-finite state"
    assert r.metrics["diverged"] and r.metrics["diverged_at_s"] < 3.0
    assert r.t[-1] < r.metrics["diverged_at_s"]
    for name in SIGNALS:
        if name != "h_d":
            assert np.all(np.isfinite(getattr(r, name))), name
    assert np.max(np.abs(r.h)) > 1e300


def test_published_law_runs_away_exponentially_without_a_bound():
    """Without the 1e6 bound the published loop does not stop; it is still no solution."""
    r = simulate(set=1, controller="published", t_end=3.0, bound=math.inf)
    assert np.max(np.abs(r.y)) > 1e20


def test_adaptive_solver_reports_the_same_divergence():
    fixed = paper_run(1, controller="published")
    adaptive = simulate(set=1, controller="published", t_end=2.0, solver="adaptive")
    assert adaptive.diverged
    assert adaptive.metrics["diverged_at_s"] == pytest.approx(fixed.metrics["diverged_at_s"],
                                                              abs=0.01)
    assert np.all(np.isfinite(adaptive.y))


# --- metrics and results ---------------------------------------------------------------------

def test_compute_metrics_window_and_none_rules():
    r = paper_run(3)
    m = compute_metrics(r.scenario, r.t, r.y, r.y_d, r.u, r.u_dot, None, metrics_from=5.0)
    w = r.t >= 5.0
    assert m["max_abs_error_um"] == pytest.approx(np.max(np.abs(r.error[w])), rel=1e-12)
    # a window past the horizon gives no error metrics
    m = compute_metrics(r.scenario, r.t, r.y, r.y_d, r.u, r.u_dot, None, metrics_from=11.0)
    assert m["max_abs_error_um"] is None and m["rms_error_um"] is None


def test_open_loop_runs_have_no_tracking_metrics():
    r = simulate(set=1, controller="open-loop", u_amplitude=50.0, t_end=3.0, dt=1e-3)
    assert not r.diverged
    assert r.metrics["max_abs_error_um"] is None
    assert r.metrics["max_abs_u_V"] == pytest.approx(50.0, rel=1e-3)


def test_result_columns_carry_units():
    r = simulate(set=1, t_end=0.01)
    cols = r.columns()
    assert set(cols) == {"t_s", "y_um", "y_d_um", "u_V", "u_dot_V_per_s", "x_um", "h_um",
                         "x_hat_um", "h_hat_um", "h_d_um"}
    assert all(len(v) == len(r.t) for v in cols.values())
    np.testing.assert_array_equal(cols["y_um"], r.y)
    np.testing.assert_array_equal(r.error, r.y - r.y_d)


def test_record_dt_subsamples_the_same_trajectory():
    full = simulate(set=1, t_end=0.5)
    sub = simulate(set=1, t_end=0.5, record_dt=1e-2)
    np.testing.assert_allclose(sub.t, full.t[::100], atol=1e-12)
    np.testing.assert_array_equal(sub.y, full.y[::100])


def test_make_scenario_plus_run_equals_simulate():
    a = simulate(set=3, controller="corrected", disturbance="paper", t_end=0.2, theta=120.0)
    b = run(make_scenario(3, "corrected", "paper", theta=120.0), t_end=0.2)
    np.testing.assert_array_equal(a.y, b.y)
    assert a.metrics == b.metrics


# --- the corrected law's designed dynamics, recovered exactly -----------------------------------

def designed_matrix(gains, B):
    """(xi, x_tilde, e_v)' for w = 0 and b_hat >= b_min (docs/corrected-law.md, C2-C6):
    xi' = x_tilde, x_tilde' = -kappa_1 x_tilde - kappa_I xi + B e_v, e_v' = -lambda e_v."""
    return np.array([[0.0, 1.0, 0.0], [-gains.kappa_I, -gains.kappa_1, B],
                     [0.0, 0.0, -gains.lambda_]])


def designed_coordinates(r):
    # e_v = v_hat - v_d with v_hat = d_p u - h_hat and v_d = d_p u - h_d
    return np.column_stack([r.xi, r.y - r.y_d, r.h_d - r.h_hat])


@pytest.mark.parametrize("set_number", [1, 2, 3])
def test_corrected_loop_is_exactly_its_designed_linear_system(set_number):
    """Observer started at the truth and no disturbance make w = 0; while b_hat >= b_min the
    nonlinear hysteretic loop then follows expm(M t) of its design to round-off."""
    from scipy.linalg import expm
    from piezoloop import Gains, InitialConditions
    r = simulate(set=set_number, t_end=0.1, initial=InitialConditions(3.0, -2.0, 3.0, -2.0))
    p = TABLE_I[set_number]
    b_hat = (p.d_p - p.A_bw + np.sign(r.u_dot) * p.B_bw * r.h_hat + p.G_bw * np.abs(r.h_hat))
    assert np.min(b_hat) >= Gains().b_min
    M = designed_matrix(Gains(), 1.0 / p.tau)
    s = designed_coordinates(r)
    assert s[0, 1] == 3.0 and s[0, 2] != 0.0
    want = np.array([expm(M * t) @ s[0] for t in r.t[::25]])
    np.testing.assert_allclose(s[::25], want, rtol=0, atol=1e-9 * np.max(np.abs(s[0])))


def test_set_4_leaves_the_designed_system_only_where_b_hat_hits_its_floor():
    """d_p = A_bw: b_hat vanishes at h_hat = 0, the floor b_min engages there and the
    loop departs (slightly) from its design."""
    from scipy.linalg import expm
    from piezoloop import Gains, InitialConditions
    r = simulate(set=4, t_end=0.1, initial=InitialConditions(3.0, -2.0, 3.0, -2.0), warn=False)
    p = TABLE_I[4]
    b_hat = (np.sign(r.u_dot) * p.B_bw * r.h_hat + p.G_bw * np.abs(r.h_hat))
    floored = b_hat < Gains().b_min
    assert floored.any()
    s = designed_coordinates(r)
    want = np.array([expm(designed_matrix(Gains(), 1.0 / p.tau) * t) @ s[0] for t in r.t])
    dev = np.max(np.abs(s - want), axis=1)
    # h_hat crosses zero within the first steps (between samples, so the floor's onset
    # is not resolved on the grid); the departure is small and never recovers exactly
    assert 1e-9 < np.max(dev) < 0.01


@pytest.mark.parametrize("kind", ["pi", "pi-notch", "feedforward", "feedforward-pi"])
def test_a_sampled_only_controller_without_sample_time_names_sample_time(kind):
    """``simulate(controller="pi")`` used to list only the continuous laws."""
    from piezoloop import PiezoloopError

    with pytest.raises(PiezoloopError, match="sampled-data loop only: give sample_time"):
        simulate(set=1, controller=kind, t_end=0.1)
