"""Integration orders read off the real kernels, every driver (Rodas4 included).

The exact problem of ``tests/test_integrate.py`` (the plant's linear limit,
B_bw = G_bw = 0, driven by the open-loop voltage U sin(2 pi f t)), run
through the compiled drivers with the step held fixed: the adaptive DOPRI5
and Rosenbrock (Rodas4, Rodas5, Rodas5P) drivers get ``dt_first = dt_max = h`` and tolerances so loose that
no step is rejected. The observer runs at theta = 1 1/s so that its poles do
not limit the explicit steps (it does not feed back in open loop). The slope
of log(error) against log(h) is the declared order within +-0.15
(STYLE.md, "Tests" 1).
"""

import numpy as np
import pytest

from piezoloop import _kernels as K
from piezoloop.integrate import DORMAND_PRINCE, RODAS4, RODAS5, RODAS5P, SAFETY, MIN_FACTOR, MAX_FACTOR
from piezoloop.params import InitialConditions
from piezoloop.api import make_scenario

import test_integrate as T

T_END = 1.0
LOOSE = 1e30     # tolerance: every step accepted


def _scenario():
    return make_scenario(None, "open-loop", params=T.LINEAR, warn=False, theta=1.0,
                         initial=InitialConditions(x=T.X0, h=T.H0, x_hat=0.0, h_hat=0.0),
                         u_amplitude=T.U_AMP, u_frequency=T.U_FREQ)


def _slope(hs, errors):
    return np.polyfit(np.log(hs), np.log(errors), 1)[0]


def _adaptive(n, dt_record):
    sc = _scenario()
    h = T_END / n
    n_rec = int(round(T_END / dt_record)) + 1
    rec = [np.empty(n_rec), np.empty((n_rec, 6)), np.empty((n_rec, 5))]
    z_end = np.empty(6)
    counters = np.array([0.0, 0.0, SAFETY, MIN_FACTOR, MAX_FACTOR])
    tab = DORMAND_PRINCE
    n_done, status, t = K.integrate_adaptive(
        sc.initial.to_state(), 0.0, T_END, dt_record, *tab.adaptive_stages,
        LOOSE, LOOSE, h, h, 10**6, sc.loop(), sc.law, 1e300, *rec, z_end, counters)
    assert status == K.STATUS_OK and n_done == n_rec and counters[0] == n
    return rec, z_end


def _stiff(n, kernel=K.integrate_rodas4, points_per_step=1):
    sc = _scenario()
    h = T_END / n
    m = n * points_per_step + 1
    rec = [np.empty(m), np.empty((m, 6)), np.empty((m, 5))]
    counters, scores, z_end = np.zeros(4), np.zeros(5), np.empty(6)
    n_done, status, t = kernel(
        sc.initial.to_state(), 0.0, T_END, h / points_per_step, m, LOOSE, LOOSE, h, h, 10**6,
        sc.loop(), sc.law, 1e300, 2.0, *rec, z_end, counters, scores)
    assert status == K.STATUS_OK and n_done == m
    assert counters[0] == n and counters[2] == 0        # n steps, none rejected
    return rec, z_end


def test_adaptive_driver_steps_at_order_5():
    ns = (64, 128, 256)     # from 16 steps on the error ratio is 45, 38, 35, 33: pre-asymptotic
    errors = [abs(_adaptive(n, T_END / n)[1][K.Z_X] - T.exact_x(T_END)) for n in ns]
    assert min(errors) > 1e-12 * abs(T.exact_x(T_END)), "error at round-off: the fit is meaningless"
    assert abs(_slope(T_END / np.array(ns), errors) - DORMAND_PRINCE.order) <= 0.15, errors


def test_adaptive_dense_output_has_order_4():
    """Points half-way through a step come from the continuous extension P (order 4).

    Its local error is O(h^5) and is not propagated, so the recorded midpoints
    converge like h^5, as the step ends do; an extension of order 3 would give 4.
    """
    ns = (64, 128, 256)
    errors = []
    for n in ns:
        rec, _ = _adaptive(n, T_END / (2 * n))
        mid = slice(1, None, 2)                      # the points half-way through a step
        errors.append(np.max(np.abs(rec[1][mid, K.Z_X] - T.exact_x(rec[0][mid]))))
    assert abs(_slope(T_END / np.array(ns), errors) - (4 + 1)) <= 0.15, errors


ROSENBROCK = [(K.integrate_rodas4, RODAS4, (16, 32, 64, 128)),
              (K.integrate_rodas5, RODAS5, (16, 32, 64)),     # 128: 1e-10 floor
              (K.integrate_rodas5p, RODAS5P, (16, 32, 64, 128))]


@pytest.mark.parametrize("kernel, tab, ns", ROSENBROCK, ids=[t.name for _, t, _ in ROSENBROCK])
def test_rosenbrock_driver_steps_at_its_order(kernel, tab, ns):
    errors = []
    for n in ns:
        rec, z_end = _stiff(n, kernel)
        np.testing.assert_array_equal(rec[1][-1], z_end)
        errors.append(abs(z_end[K.Z_X] - T.exact_x(T_END)))
    assert min(errors) > 1e-12 * abs(T.exact_x(T_END)), "error at round-off: the fit is meaningless"
    assert abs(_slope(T_END / np.array(ns), errors) - tab.order) <= 0.15, errors


def test_rodas5p_dense_output_has_order_4(kernel=K.integrate_rodas5p):
    """Points half-way through a step come from the method's dense output (order 4).

    Local error O(h^5), not propagated: the midpoints converge like h^5 (a
    cubic Hermite interpolant, order 3, would give 4).
    """
    # (Rodas5's midpoints converge the same way, more slowly: local slopes
    # 4.2, 4.6, 4.8, 4.9 from 8 steps on)
    ns = (32, 64, 128)
    errors = []
    for n in ns:
        rec, _ = _stiff(n, kernel, points_per_step=2)
        mid = slice(1, None, 2)
        errors.append(np.max(np.abs(rec[1][mid, K.Z_X] - T.exact_x(rec[0][mid]))))
    assert abs(_slope(T_END / np.array(ns), errors) - 5.0) <= 0.15, errors


@pytest.mark.parametrize("solver", ["ode5", "ode4", "ode2", "ode1"])
def test_fixed_drivers_general_path_keep_their_order(solver):
    """The general path (a Prandtl-Ishlinskii-free, Bouc-Wen plant given as a pack) too."""
    from piezoloop.integrate import FIXED_SOLVERS
    from piezoloop.api import run
    tab = FIXED_SOLVERS[solver]
    steps = T.STEPS[solver]
    volt = np.array([K.SIG_SINES, 0.0, 1.0, T.U_AMP, 2.0 * np.pi * T.U_FREQ, 0.0])
    errors = []
    for n in steps:
        sc = make_scenario(None, "open-loop", params=T.LINEAR, warn=False, voltage=volt,
                           initial=InitialConditions(x=T.X0, h=T.H0, x_hat=0.0, h_hat=0.0))
        assert not sc.fast
        r = run(sc, t_end=T_END, dt=T_END / n, solver=solver, record_dt=T_END, bound=1e300)
        errors.append(abs(r.x[-1] - T.exact_x(T_END)))
    assert abs(_slope(T_END / np.array(steps), errors) - tab.order) <= 0.15, errors
