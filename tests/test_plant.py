"""The plant (1a)-(1b): linear limit, Bouc-Wen bounds, the bounded class, disturbances.

Bounds (Ikhouane & Rodellar, Nonlinear Dyn. 42, 2005): for the classical
Bouc-Wen model with A_bw > 0, B_bw + G_bw > 0 and B_bw - G_bw >= 0, every
input gives |h(t)| <= max(|h(0)|, A_bw / (B_bw + G_bw)). Table I set 4
(B_bw - G_bw < 0) is outside the class, and a bounded voltage drives it away.
"""

import math
import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import signal

import reference as ref_impl
from piezoloop import (
    TABLE_I, BoucWenClassWarning, Disturbance, InitialConditions, PlantParams,
    boundedness_class, make_scenario, run, simulate,
)
from piezoloop import _kernels as K


def fl(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def respond(kernel, t, u, p, x0=0.0, h0=0.0, substeps=5):
    out_x, out_h = np.full_like(t, np.nan), np.full_like(t, np.nan)
    n = kernel(K.plant_response)(t, u, p.record(), x0, h0, substeps, out_x, out_h)
    return n, out_x, out_h


# --- bounded inputs ------------------------------------------------------------------

@st.composite
def sums_of_sines(draw, max_terms=4):
    n = draw(st.integers(1, max_terms))
    return [(draw(fl(-120.0, 120.0)), draw(fl(0.05, 3.0)), draw(fl(0.0, 2 * math.pi)))
            for _ in range(n)]


def evaluate(terms, t):
    return sum(a * np.sin(2 * np.pi * f * t + ph) for a, f, ph in terms)


@st.composite
def bounded_class_sets(draw):
    """Table I sets 1-3 or a random set with A_bw > 0, B_bw + G_bw > 0, B_bw - G_bw >= 0."""
    if draw(st.booleans()):
        return TABLE_I[draw(st.sampled_from([1, 2, 3]))]
    A_bw = draw(fl(0.05, 2.0))
    B_bw = draw(fl(1e-3, 0.1))
    G_bw = B_bw * draw(fl(-0.95, 1.0))
    return PlantParams(d_p=draw(fl(0.1, 10.0)), A_bw=A_bw, B_bw=B_bw, G_bw=G_bw)


T_GRID = np.linspace(0.0, 10.0, 2001)


@given(p=bounded_class_sets(), terms=sums_of_sines(), h0_scale=fl(-1.5, 1.5))
def test_bouc_wen_state_stays_within_its_bound(kernel, p, terms, h0_scale):
    cls = boundedness_class(p)
    assert cls["bounded"]
    bound = p.A_bw / (p.B_bw + p.G_bw)
    assert cls["h_bound"] == pytest.approx(bound)
    h0 = h0_scale * bound
    n, _, h = respond(kernel, T_GRID, evaluate(terms, T_GRID), p, h0=h0)
    assert n == len(T_GRID)
    limit = max(abs(h0), bound)
    assert np.max(np.abs(h)) <= limit * (1.0 + 1e-9) + 1e-12


@pytest.mark.parametrize("set_number", [1, 2, 3])
def test_large_monotone_input_drives_h_to_its_bound(kernel, set_number):
    """The bound is attained: a long monotone ramp saturates h at +-A_bw/(B_bw + G_bw)."""
    p = TABLE_I[set_number]
    bound = p.A_bw / (p.B_bw + p.G_bw)
    t = np.linspace(0.0, 2.0, 2001)
    ramp = 40.0 / (p.B_bw + p.G_bw)  # 40 "time constants" of the approach to the bound
    u = np.where(t <= 1.0, ramp * t, ramp * (3.0 - 2.0 * t))  # up to +ramp, down to -ramp
    _, _, h = respond(kernel, t, u, p, substeps=20)
    assert h[1000] == pytest.approx(bound, rel=1e-9)
    assert h[-1] == pytest.approx(-bound, rel=1e-9)
    assert np.max(np.abs(h)) <= bound * (1 + 1e-12)


def test_bouc_wen_is_rate_independent(kernel):
    """(1a) is homogeneous of degree one in u_dot: h depends on the path of u, not its speed."""
    p = TABLE_I[1]
    t = np.linspace(0.0, 5.0, 501)
    u = evaluate([(60.0, 0.3, 0.1), (20.0, 1.1, 2.0)], t)
    _, _, h_slow = respond(kernel, t, u, p, substeps=4)
    _, _, h_fast = respond(kernel, t / 7.0, u, p, substeps=4)
    np.testing.assert_allclose(h_fast, h_slow, rtol=1e-10, atol=1e-12)


# --- outside the class: set 4 -------------------------------------------------------------

def test_set_4_is_driven_unbounded_by_a_bounded_voltage(kernel):
    """Decrease u: h -> -A/(B+G) = -5.26; then increase u: beyond |h| = A/(G-B) = 4.76
    the slope dh/du = A_bw - (G_bw - B_bw)|h| is negative and h runs away."""
    p = TABLE_I[4]
    A, B, G = p.A_bw, p.B_bw, p.G_bw
    assert A / (B + G) == pytest.approx(5.263, rel=1e-3)
    assert A / (G - B) == pytest.approx(4.762, rel=1e-3)
    t = np.linspace(0.0, 3.0, 3001)
    u = np.where(t <= 1.0, -400.0 * t, -400.0 + 950.0 * (t - 1.0))  # |u| <= 1500 V
    assert np.max(np.abs(u)) <= 1500.0
    n, _, h = respond(kernel, t, u, p, substeps=10)
    i_turn = 1000
    assert h[i_turn] == pytest.approx(-A / (B + G), rel=1e-6)
    assert abs(h[i_turn]) > A / (G - B)
    rising = h[i_turn:n]
    assert np.all(np.diff(rising) < 0.0), "h must keep falling while u rises"
    assert n < len(t) or np.max(np.abs(h[:n])) > 1e20
    # the same voltage keeps an in-class set bounded
    p1 = TABLE_I[1]
    n1, _, h1 = respond(kernel, t, u, p1, substeps=10)
    assert n1 == len(t) and np.max(np.abs(h1)) <= p1.A_bw / (p1.B_bw + p1.G_bw) * (1 + 1e-9)


def test_set_4_open_loop_sine_is_reported_as_divergence():
    with pytest.warns(BoucWenClassWarning):
        r = simulate(set=4, controller="open-loop", u_amplitude=1000.0, u_frequency=0.1,
                     initial=InitialConditions(0.0, 0.0, 0.0, 0.0), t_end=10.0, dt=1e-3)
    assert r.diverged and r.metrics["diverged"]
    assert 0.0 < r.metrics["diverged_at_s"] < 10.0
    assert np.all(np.isfinite(r.h)) and np.max(np.abs(r.h)) <= 1e6


# --- the classification and its warning -----------------------------------------------------

@pytest.mark.parametrize("set_number", [1, 2, 3])
def test_table_i_sets_1_to_3_are_in_the_bounded_class(set_number):
    p = TABLE_I[set_number]
    cls = boundedness_class(p)
    assert cls["bounded"] and cls["violations"] == [] and cls["warning"] is None
    assert cls["h_bound"] == pytest.approx(p.A_bw / (p.B_bw + p.G_bw))


def test_table_i_set_4_is_outside_the_bounded_class():
    cls = boundedness_class(TABLE_I[4])
    assert not cls["bounded"]
    assert cls["violations"] == ["B_bw - G_bw >= 0"]
    assert cls["h_bound"] is None
    assert "4.762" in cls["warning"]


@pytest.mark.parametrize("params, violated", [
    (PlantParams(1.0, -0.1, 0.01, 0.0), "A_bw > 0"),
    (PlantParams(1.0, 0.4, -0.02, 0.01), "B_bw + G_bw > 0"),
    (PlantParams(1.0, 0.4, 0.0, 0.0), "B_bw + G_bw > 0"),
])
def test_boundedness_class_names_each_failed_condition(params, violated):
    cls = boundedness_class(params)
    assert not cls["bounded"] and violated in cls["violations"]
    assert cls["warning"] and violated in cls["warning"]


def test_make_scenario_warns_for_set_4_only():
    with pytest.warns(BoucWenClassWarning, match="outside the bounded class"):
        make_scenario(4, "corrected")
    with warnings.catch_warnings():
        warnings.simplefilter("error", BoucWenClassWarning)
        for s in (1, 2, 3):
            make_scenario(s, "corrected")
        make_scenario(4, "corrected", warn=False)


# --- linear limit: the nonlinear simulator equals the LTI response -------------------------

def lsim_response(t, u, p, x0, h0):
    """x for B_bw = G_bw = 0 by scipy.signal: h = h0 + A_bw (u - u0), X(s) = V(s)/(tau s + 1)."""
    h = h0 + p.A_bw * (u - u[0])
    v = p.d_p * u - h
    sys = signal.StateSpace([[-1.0 / p.tau]], [[1.0 / p.tau]], [[1.0]], [[0.0]])
    _, x, _ = signal.lsim(sys, v, t, X0=[x0])
    return x, h


def test_plant_response_linear_limit_equals_lsim(kernel):
    p = PlantParams(d_p=1.6, A_bw=0.9, B_bw=0.0, G_bw=0.0, tau=0.01)
    t = np.linspace(0.0, 1.0, 1001)
    u = evaluate([(50.0, 1.0, 0.0), (12.0, 4.3, 1.0)], t)
    n, x, h = respond(kernel, t, u, p, x0=2.0, h0=-1.0, substeps=4)
    x_ref, h_ref = lsim_response(t, u, p, 2.0, -1.0)
    np.testing.assert_allclose(h, h_ref, rtol=0, atol=1e-11)
    # lsim is exact for a piecewise-linear input, as is the RK4 result up to (dt/tau)^4
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-7 * np.max(np.abs(x_ref)))


def test_closed_loop_kernels_linear_limit_equal_lsim_and_closed_form():
    p = PlantParams(d_p=1.0773, A_bw=0.40648, B_bw=0.0, G_bw=0.0, tau=1e-3)
    scen = make_scenario(None, "open-loop", params=p, u_amplitude=70.0, u_frequency=0.1,
                         initial=InitialConditions(3.0, -2.0, 0.0, 0.0), warn=False)
    r = run(scen, t_end=2.0, dt=1e-4)
    x_ref, h_ref = lsim_response(r.t, r.u, p, 3.0, -2.0)
    np.testing.assert_allclose(r.h, h_ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(r.x, x_ref, rtol=0, atol=1e-5)
    x_exact = ref_impl.lti_first_order_sine(r.t, 3.0, p.tau, p.d_p - p.A_bw, 70.0, 0.1,
                                            offset=2.0)
    # ode5 at dt/tau = 0.1: 1e-9 µm in the initial transient, far less later
    np.testing.assert_allclose(r.x, x_exact, rtol=0, atol=1e-8)
    np.testing.assert_allclose(r.x[r.t > 0.05], x_exact[r.t > 0.05], rtol=0, atol=1e-11)


def test_disturbances_enter_as_rates_of_1a_and_1b():
    """Linear plant, u = 0: h = h0 + 25 (1 - cos t) and x obeys x' = (-x - h)/tau + 30."""
    p = PlantParams(d_p=1.0773, A_bw=0.40648, B_bw=0.0, G_bw=0.0, tau=0.05)
    dist = Disturbance(x_offset=30.0, h_amplitude=25.0, h_omega=1.0)
    scen = make_scenario(None, "open-loop", disturbance=dist, params=p, u_amplitude=0.0,
                         initial=InitialConditions(0.0, 0.5, 0.0, 0.0), warn=False)
    r = run(scen, t_end=3.0, dt=1e-3)
    np.testing.assert_allclose(r.h, 0.5 + 25.0 * (1.0 - np.cos(r.t)), atol=1e-10)
    sys = signal.StateSpace([[-1.0 / p.tau]], [[1.0]], [[1.0]], [[0.0]])
    forcing = -r.h / p.tau + 30.0
    _, x_ref, _ = signal.lsim(sys, forcing, r.t, X0=[0.0])
    # lsim interpolates the forcing linearly: O(dt^2) = 1e-6 of the signal
    np.testing.assert_allclose(r.x, x_ref, rtol=0, atol=1e-6 * np.max(np.abs(x_ref)))


def test_paper_disturbance_is_named_and_as_printed():
    from piezoloop import DISTURBANCES
    d = DISTURBANCES["paper"]
    t = np.linspace(0, 10, 11)
    dx, dh = d(t)
    np.testing.assert_allclose(dx, 30.0)
    np.testing.assert_allclose(dh, 25.0 * np.sin(t))
    np.testing.assert_allclose(np.array(DISTURBANCES["none"](t)), 0.0)
