"""The generic record-dispatched drivers (piezoloop.solvers): exact solutions, orders, memory."""
from typing import NamedTuple

import numpy as np
import pytest
from numba import njit

from piezoloop import solvers as S
from piezoloop.integrate import FIXED_SOLVERS


class Oscillator(NamedTuple):      # x'' = -w^2 x, exact x = cos(w t)
    w: float


@njit
def _osc_rhs(s, t, z, mem, dz):
    dz[0] = z[1]
    dz[1] = -s.w * s.w * z[0]


@njit
def _osc_update(s, t, z, mem, out):
    out[0] = s.w * s.w * z[0] * z[0] + z[1] * z[1]   # the invariant w^2 x^2 + v^2


S.register(Oscillator, _osc_rhs, _osc_update)


class OscillatorSummedFirst(NamedTuple):   # the same equations, the other stage order
    w: float


S.register(OscillatorSummedFirst, _osc_rhs, _osc_update, scale_after_sum=True)


class Delayed(NamedTuple):         # x' = -g x_prev: a Simulink Memory block on x
    gain: float


@njit
def _del_rhs(s, t, z, mem, dz):
    dz[0] = -s.gain * mem[1]       # the Memory's output, constant within a step


@njit
def _del_update(s, t, z, mem, out):
    mem[1] = mem[0]                # output: the input of the previous major step
    mem[0] = z[0]                  # store this step's input
    out[0] = mem[1]


S.register(Delayed, _del_rhs, _del_update)


class Blowup(NamedTuple):          # x' = x^2 from x(0) = 1: infinite at t = 1
    unused: float


@njit
def _blow_rhs(s, t, z, mem, dz):
    dz[0] = z[0] * z[0]


@njit
def _blow_update(s, t, z, mem, out):
    out[0] = z[0]


S.register(Blowup, _blow_rhs, _blow_update)


@njit
def _fixed(s, z0, dt, n, every, mem, n_out, a, b, c):
    return S.rk_fixed(s, z0, 0.0, dt, n, every, mem, n_out, a, b, c)


@njit
def _adaptive(s, z0, t_out, mem, n_out, rtol, atol, h_max):
    return S.dopri(s, z0, t_out, mem, n_out, rtol, atol, h_max, 10 ** 6)


def _osc_error(name, dt):
    tab = FIXED_SOLVERS[name]
    n = int(round(2.0 / dt))
    T, Z, Y, st = _fixed(Oscillator(3.0), np.array([1.0, 0.0]), dt, n, n, np.zeros(1), 1,
                         np.ascontiguousarray(tab.a), np.ascontiguousarray(tab.b),
                         np.ascontiguousarray(tab.c))
    assert st == S.STATUS_OK and T[-1] == pytest.approx(2.0)
    return abs(Z[-1, 0] - np.cos(6.0))


@pytest.mark.parametrize("name", ["ode1", "ode2", "ode4", "ode5"])
def test_rk_fixed_converges_at_the_tableaus_order(name):
    order = FIXED_SOLVERS[name].order
    dt = {1: 1e-4, 2: 1e-3, 4: 1e-2, 5: 2e-2}[order]
    e1, e2 = _osc_error(name, dt), _osc_error(name, dt / 2)
    assert np.log2(e1 / e2) == pytest.approx(order, abs=0.25)


def test_rk_fixed_records_every_kth_step_and_its_outputs():
    a, b, c = S.ODE5
    T, Z, Y, st = _fixed(Oscillator(2.0), np.array([1.0, 0.0]), 1e-3, 1000, 10, np.zeros(1), 1,
                         a, b, c)
    assert T.shape == (101,) and np.allclose(T, np.linspace(0, 1, 101), atol=1e-12)
    assert np.allclose(Z[:, 0], np.cos(2.0 * T), atol=1e-10)
    assert np.allclose(Y[:, 0], 4.0, atol=1e-9)        # the invariant, written by update


def test_memory_is_the_previous_major_steps_value():
    """x' = -g x_{k-1} is the explicit Euler recursion x_{k+1} = x_k - g dt x_{k-1},
    whatever the tableau: the memory is constant within a step."""
    a, b, c = S.ODE5
    g, dt, n = 5.0, 1e-2, 50
    T, Z, Y, st = _fixed(Delayed(g), np.array([1.0]), dt, n, 1, np.array([1.0, 1.0]), 1, a, b, c)
    x = np.empty(n + 1)
    x[0] = 1.0
    prev = 1.0
    for k in range(n):
        x[k + 1] = x[k] - g * dt * prev
        prev = x[k]
    assert np.allclose(Z[:, 0], x, rtol=0, atol=1e-14)
    assert np.allclose(Y[1:, 0], x[:-1], rtol=0, atol=1e-14)   # the Memory's output


def test_a_nonfinite_state_stops_the_run_with_nan_rows():
    a, b, c = S.ODE5
    T, Z, Y, st = _fixed(Blowup(0.0), np.array([1.0]), 0.01, 300, 1, np.zeros(1), 1, a, b, c)
    assert st == S.STATUS_NONFINITE
    last = np.flatnonzero(np.isfinite(Z[:, 0]))[-1]
    assert 0.9 < T[last] < 1.2 and np.all(np.isnan(Z[last + 1:]))


@pytest.mark.parametrize("rtol", [1e-4, 1e-7])
def test_dopri_meets_its_tolerance_and_lands_on_every_output_time(rtol):
    t_out = np.linspace(0.0, 5.0, 11)
    Z, Y, acc, rej, st = _adaptive(Oscillator(3.0), np.array([1.0, 0.0]), t_out, np.zeros(1),
                                   1, rtol, rtol * 1e-2, 0.0)
    assert st == S.STATUS_OK
    err = np.max(np.abs(Z[:, 0] - np.cos(3.0 * t_out)))
    assert err < 50 * rtol
    assert acc > 10
    if rtol == 1e-7:
        Z4, *_ = _adaptive(Oscillator(3.0), np.array([1.0, 0.0]), t_out, np.zeros(1), 1,
                           1e-4, 1e-6, 0.0)
        assert err < np.max(np.abs(Z4[:, 0] - np.cos(3.0 * t_out)))   # tighter is closer


def test_dopri_reports_a_blowup_and_h_max_bounds_the_step():
    t_out = np.linspace(0.0, 2.0, 3)
    Z, Y, acc, rej, st = _adaptive(Blowup(0.0), np.array([1.0]), t_out, np.zeros(1), 1,
                                   1e-6, 1e-9, 0.0)
    assert st != S.STATUS_OK
    Z, Y, acc, rej, st = _adaptive(Oscillator(1.0), np.array([1.0, 0.0]), np.array([0.0, 1.0]),
                                   np.zeros(1), 1, 1e-3, 1e-6, 1e-2)
    assert st == S.STATUS_OK and acc >= 100


def test_both_stage_orders_are_the_same_method_to_rounding():
    """``scale_after_sum`` changes only the rounding of the stages: the two orders agree to
    a few ulps per step, far inside ode5's error, which both keep at the order's slope."""
    a, b, c = S.ODE5
    runs = [_fixed(cls(3.0), np.array([1.0, 0.0]), 2e-2, 100, 1, np.zeros(1), 1, a, b, c)
            for cls in (Oscillator, OscillatorSummedFirst)]
    (T, Z, _, st), (T2, Z2, _, st2) = runs
    assert st == st2 == S.STATUS_OK and np.array_equal(T, T2)
    err = np.max(np.abs(Z[:, 0] - np.cos(3.0 * T)))
    assert np.max(np.abs(Z - Z2)) < 1e-13 < err
    assert not np.array_equal(Z, Z2)     # the orders are two roundings, not one


def test_a_record_class_registers_once():
    with pytest.raises(ValueError, match="already registered"):
        S.register(Oscillator, _osc_rhs, _osc_update)
