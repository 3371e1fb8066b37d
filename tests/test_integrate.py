"""Butcher tableaux check themselves; the drivers converge at the declared order.

The exact problem is the linear limit of the plant (B_bw = G_bw = 0) under the
open-loop voltage u = U sin(2 pi f t): then (1a) gives h = h0 + A_bw (u - u0)
and (1b) is a first-order LTI system with sinusoidal forcing, whose closed-form
solution is ``reference.lti_first_order_sine``. The problem runs through the
real closed-loop kernels (observer included), not through a toy right-hand side.
"""

import math

import numpy as np
import pytest

import reference as ref_impl
from piezoloop import _kernels as K
from piezoloop.integrate import (
    CLASSIC_RK4, DORMAND_PRINCE, EULER, FIXED_SOLVERS, HEUN, MAX_FACTOR, MIN_FACTOR, SAFETY,
    ButcherTableau,
)
from piezoloop.params import InitialConditions, PlantParams
from piezoloop.api import make_scenario, run

ALL_TABLEAUX = [DORMAND_PRINCE, CLASSIC_RK4, HEUN, EULER]

# --- the exact problem -------------------------------------------------------------
TAU = 0.1          # s: slow enough that the truncation error is far above round-off
U_AMP = 10.0       # V
U_FREQ = 1.0       # Hz
X0, H0 = 3.0, -2.0
LINEAR = PlantParams(d_p=1.0773, A_bw=0.40648, B_bw=0.0, G_bw=0.0, tau=TAU)


def linear_scenario():
    return make_scenario(None, "open-loop", params=LINEAR, warn=False,
                         initial=InitialConditions(x=X0, h=H0, x_hat=0.0, h_hat=0.0),
                         u_amplitude=U_AMP, u_frequency=U_FREQ)


def exact_x(t):
    # u(0) = 0, so h = H0 + A_bw u and v = d_p u - h = (d_p - A_bw) u - H0
    return ref_impl.lti_first_order_sine(t, X0, TAU, LINEAR.d_p - LINEAR.A_bw, U_AMP, U_FREQ,
                                         offset=-H0)


def exact_h(t):
    return H0 + LINEAR.A_bw * U_AMP * np.sin(2.0 * np.pi * U_FREQ * np.asarray(t))


def fixed_final_x(integrate, tab, t_end, n_steps):
    scen = linear_scenario()
    P = scen.loop()
    # rows: step 0 and step n_steps (record_every = n_steps); numba does not bounds-check
    rec_t, rec_z, rec_o = np.empty(2), np.empty((2, K.N_STATE)), np.empty((2, K.N_OUT))
    z_end = np.empty(K.N_STATE)
    n_rec, status, t_stop = integrate(scen.initial.to_state(), 0.0, t_end / n_steps, n_steps,
                                  n_steps, *tab.stages, P,
                                  scen.law, 1e6, rec_t, rec_z, rec_o, z_end, 0)
    assert status == K.STATUS_OK and n_rec == 2
    assert t_stop == pytest.approx(t_end, rel=1e-13)
    np.testing.assert_array_equal(rec_z[1], z_end)
    return z_end


# --- tableau invariants --------------------------------------------------------------

@pytest.mark.parametrize("tab", ALL_TABLEAUX, ids=lambda t: t.name)
def test_tableau_invariants(tab):
    s = tab.b.shape[0]
    assert tab.a.shape == (s, s) and tab.c.shape == (s,)
    np.testing.assert_allclose(tab.a.sum(axis=1), tab.c, rtol=0, atol=1e-15)
    assert tab.b.sum() == pytest.approx(1.0, abs=1e-15)
    assert np.all(np.triu(tab.a) == 0.0), "explicit methods only"
    assert tab.c[0] == 0.0


@pytest.mark.parametrize("tab", ALL_TABLEAUX, ids=lambda t: t.name)
def test_tableau_satisfies_order_conditions_up_to_declared_order(tab):
    """The classical order conditions (up to order 5) hold to the declared order."""
    a, b, c = tab.a, tab.b, tab.c
    conditions = {
        1: [(b.sum(), 1.0)],
        2: [(b @ c, 1 / 2)],
        3: [(b @ c**2, 1 / 3), (b @ a @ c, 1 / 6)],
        4: [(b @ c**3, 1 / 4), (b @ (c * (a @ c)), 1 / 8), (b @ a @ c**2, 1 / 12),
            (b @ a @ a @ c, 1 / 24)],
        5: [(b @ c**4, 1 / 5), (b @ (c**2 * (a @ c)), 1 / 10), (b @ (c * (a @ c**2)), 1 / 15),
            (b @ (c * (a @ a @ c)), 1 / 30), (b @ (a @ c)**2, 1 / 20),
            (b @ a @ c**3, 1 / 20), (b @ a @ (c * (a @ c)), 1 / 40),
            (b @ a @ a @ c**2, 1 / 60), (b @ a @ a @ a @ c, 1 / 120)],
    }
    for order, conds in conditions.items():
        holds = all(abs(got - want) < 1e-13 for got, want in conds)
        assert holds == (order <= tab.order), (tab.name, order)


def test_dormand_prince_error_weights_and_dense_output():
    tab = DORMAND_PRINCE
    assert tab.e.shape == (tab.b.shape[0] + 1,)
    assert abs(tab.e.sum()) < 1e-15
    # b_hat = b - e (with the FSAL stage) is the embedded 4th-order solution
    b_hat = np.append(tab.b, 0.0) - tab.e
    a7 = np.zeros((7, 7))
    a7[:6, :6] = tab.a
    a7[6, :6] = tab.b  # FSAL: the 7th stage is evaluated at the new solution
    c7 = np.append(tab.c, 1.0)
    assert b_hat.sum() == pytest.approx(1.0, abs=1e-15)
    for got, want in [(b_hat @ c7, 1 / 2), (b_hat @ c7**2, 1 / 3), (b_hat @ a7 @ c7, 1 / 6),
                      (b_hat @ c7**3, 1 / 4), (b_hat @ a7 @ a7 @ c7, 1 / 24)]:
        assert got == pytest.approx(want, abs=1e-14)
    assert abs(b_hat @ c7**4 - 1 / 5) > 1e-6, "the embedded solution is order 4, not 5"
    # dense output: at sigma = 1 the polynomial reproduces b (with a zero FSAL weight)
    np.testing.assert_allclose(tab.P.sum(axis=1), np.append(tab.b, 0.0), atol=1e-14)


def test_step_controller_constants_are_sane():
    assert 0.0 < SAFETY < 1.0 and 0.0 < MIN_FACTOR < 1.0 < MAX_FACTOR


def _ok_parts():
    return dict(a=np.array([[0.0, 0.0], [1.0, 0.0]]), b=np.array([0.5, 0.5]),
                c=np.array([0.0, 1.0]))


@pytest.mark.parametrize("change, match", [
    (dict(c=np.array([0.0, 0.9])), "row sums"),
    (dict(b=np.array([0.5, 0.6])), "sum\\(b\\)"),
    (dict(a=np.array([[0.0, 0.1], [1.0, 0.0]]), c=np.array([0.1, 1.0])), "lower triangular"),
    (dict(a=np.zeros((3, 3))), "shapes"),
    (dict(c=np.zeros(3)), "shapes"),
    (dict(e=np.array([0.1, 0.0, 0.0])), "error weights"),
])
def test_bad_tableau_raises(change, match):
    parts = _ok_parts()
    parts.update(change)
    with pytest.raises(ValueError, match=match):
        ButcherTableau("bad", order=2, **parts)


def test_fixed_solvers_are_named_by_their_simulink_names():
    assert FIXED_SOLVERS == {"ode5": DORMAND_PRINCE, "ode4": CLASSIC_RK4, "ode2": HEUN,
                             "ode1": EULER}


# --- convergence order on the exact problem ------------------------------------------------

STEPS = {"ode5": (50, 100, 200, 400), "ode4": (80, 160, 320, 640),
         "ode2": (80, 160, 320, 640), "ode1": (160, 320, 640, 1280)}


@pytest.mark.parametrize("solver", ["ode5", "ode4", "ode2", "ode1"])
def test_fixed_step_convergence_order(kernel, solver):
    """Slope of log(error) against log(dt) is the tableau's declared order (+-0.15)."""
    tab = FIXED_SOLVERS[solver]
    t_end = 1.0
    errors, steps = [], []
    for n in STEPS[solver]:
        z_end = fixed_final_x(kernel(K.integrate_fixed), tab, t_end, n)
        err = abs(z_end[K.Z_X] - exact_x(t_end))
        assert err > 1e-13 * abs(exact_x(t_end)), "error at round-off: the fit is meaningless"
        errors.append(err)
        steps.append(t_end / n)
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert abs(slope - tab.order) <= 0.15, (solver, slope, errors)


@pytest.mark.parametrize("solver", ["ode5", "ode4", "ode2", "ode1"])
def test_hysteresis_state_is_exact_quadrature_in_the_linear_limit(solver):
    """With B_bw = G_bw = 0, h' = A_bw u_dot(t) is pure quadrature: its error is tiny."""
    r = run(linear_scenario(), t_end=1.0, dt=1.0 / 400, solver=solver)
    tab_order = FIXED_SOLVERS[solver].order
    bound = {5: 1e-11, 4: 1e-9, 2: 1e-4, 1: 1e-1}[tab_order]
    assert np.max(np.abs(r.h - exact_h(r.t))) < bound


def test_run_api_matches_exact_solution_on_a_recording_grid():
    r = run(linear_scenario(), t_end=2.0, dt=1e-3, solver="ode5", record_dt=1e-2)
    assert not r.diverged
    np.testing.assert_allclose(r.t, np.arange(201) * 1e-2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.x, exact_x(r.t), rtol=0, atol=1e-10)
    np.testing.assert_allclose(r.y, r.x)
    np.testing.assert_allclose(r.h, exact_h(r.t), rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.u, U_AMP * np.sin(2 * np.pi * U_FREQ * r.t), atol=1e-12)
    np.testing.assert_allclose(r.u_dot, U_AMP * 2 * np.pi * U_FREQ
                               * np.cos(2 * np.pi * U_FREQ * r.t), atol=1e-10)


@pytest.mark.parametrize("tol", [1e-6, 1e-8, 1e-10])
def test_adaptive_meets_its_tolerance_on_the_exact_problem(tol):
    r = run(linear_scenario(), t_end=2.0, dt=1e-2, solver="adaptive", rtol=tol, atol=tol)
    assert not r.diverged
    np.testing.assert_allclose(r.t, np.arange(201) * 1e-2, rtol=0, atol=1e-12)
    err = np.max(np.abs(r.x - exact_x(r.t)))
    # global error stays within a modest multiple of the local tolerance
    assert err < 50.0 * tol * (1.0 + np.max(np.abs(r.x)))
    assert r.stats["steps"] > 0


def test_adaptive_takes_fewer_steps_for_looser_tolerance():
    loose = run(linear_scenario(), t_end=2.0, dt=1e-2, solver="adaptive", rtol=1e-5, atol=1e-5)
    tight = run(linear_scenario(), t_end=2.0, dt=1e-2, solver="adaptive", rtol=1e-10, atol=1e-10)
    assert loose.stats["steps"] < tight.stats["steps"]
    # for a 5th-order pair, 1e5 in tolerance costs about 10**(5/5) = 10x in steps
    ratio = tight.stats["steps"] / loose.stats["steps"]
    assert 3.0 < ratio < 30.0, ratio


def test_fixed_driver_steps_count_and_grid():
    r = run(linear_scenario(), t_end=0.5, dt=1e-3, solver="ode4", record_dt=5e-3)
    assert r.stats["steps"] == 500
    assert r.stats["rhs_evaluations"] == 4 * 500
    assert len(r.t) == 101 and r.t[-1] == pytest.approx(0.5, rel=1e-13)


def test_record_dt_must_be_a_multiple_of_dt():
    from piezoloop import PiezoloopError
    with pytest.raises(PiezoloopError, match="record_dt"):
        run(linear_scenario(), t_end=0.1, dt=1e-3, solver="ode5", record_dt=1.5e-3)
    with pytest.raises(PiezoloopError, match="t_end"):
        run(linear_scenario(), t_end=0.10005, dt=1e-3, solver="ode5")


def test_exact_solution_helper_solves_its_ode():
    """The exact solution itself: x(0) = x0 and x' = (-x + k sin(wt) + offset)/tau."""
    t = np.linspace(0.0, 1.0, 2001)
    x = exact_x(t)
    assert x[0] == pytest.approx(X0, abs=1e-14)
    k = (LINEAR.d_p - LINEAR.A_bw) * U_AMP
    rhs = (-x + k * np.sin(2 * np.pi * U_FREQ * t) - H0) / TAU
    dxdt = np.gradient(x, t, edge_order=2)
    np.testing.assert_allclose(dxdt[1:-1], rhs[1:-1], atol=1e-3 * np.max(np.abs(rhs)))
    assert math.isfinite(float(exact_x(1.0)))


# --- Rosenbrock tableaux ---------------------------------------------------------

from piezoloop.integrate import (  # noqa: E402
    RODAS4, RODAS5, RODAS5P, ROSENBROCK_SOLVERS, RosenbrockTableau,
)


@pytest.mark.parametrize("tab", [RODAS4, RODAS5, RODAS5P], ids=lambda t: t.name)
def test_rosenbrock_tableau_is_registered_and_stiffly_accurate(tab):
    assert ROSENBROCK_SOLVERS[tab.name] is tab
    assert tab.order_embedded == tab.order - 1
    # the last stages sit at t + h and the solution is the last stage point plus k_s
    assert tab.c[-1] == 1.0 and tab.d[-1] == 0.0
    np.testing.assert_array_equal(tab.weights(False)[:-1], tab.weights(True)[:-1])


def _parts(tab):
    return dict(gamma=tab.gamma, a=tab.a.copy(), C=tab.C.copy(), c=tab.c.copy(),
                d=tab.d.copy(), order=tab.order, order_embedded=tab.order_embedded,
                H=tab.H.copy())


@pytest.mark.parametrize("where, value, match", [
    ("d", (1, 0.0), "row sums of Gamma"),
    ("c", (2, 0.5), "row sums of alpha"),
    ("a", ((6, 3), 2.0), "row sums of alpha"),
    ("C", ((7, 6), -5.0), "order-|L-stab"),
    ("a", ((0, 1), 1.0), "lower triangular"),
    ("H", (slice(0, 1), 0.0), "H must be"),
])
def test_bad_rosenbrock_tableau_raises(where, value, match):
    parts = _parts(RODAS5P)
    idx, v = value
    if where == "H":
        parts["H"] = parts["H"][:2]
    else:
        parts[where][idx] = v
    with pytest.raises(ValueError, match=match):
        RosenbrockTableau("bad", **parts)


def test_rosenbrock_declared_order_too_high_raises():
    parts = _parts(RODAS4)
    parts["order"] = 5
    with pytest.raises(ValueError, match="order-5"):
        RosenbrockTableau("bad", **parts)
