"""The fast paths of ``_kernels.py`` against the slow entry points and references.

* the assembler ``_rhs_row`` on the loop record is ``closed_loop_rhs`` (compiled and
  ``.py_func``) and ``tests/reference.py``;
* ``integrate_fixed`` gives the bits of a loop of ``rk_step`` +
  ``closed_loop_rhs`` (the pre-optimisation driver), compiled and ``.py_func``;
* ``integrate_stiff`` (Rodas5P, ``solver="stiff"``) and ``integrate_rodas4``
  agree with ode5 at a fine step within 1 nm, compiled and ``.py_func``;
* ``import piezoloop`` compiles nothing.

No timings here: they live in ``benchmarks/run.py``.
"""

import math
import subprocess
import sys

import numpy as np
import pytest
from numba import njit
from scipy.integrate import solve_ivp

import piezoloop as pl
from piezoloop import _kernels as K
from piezoloop import solvers as S
from piezoloop.integrate import DORMAND_PRINCE, FIXED_SOLVERS

import reference as R
from driver_helpers import integrate_fixed, integrate_stiff

LAWS = ("corrected", "published", "open-loop")


def _loop(controller, disturbance="paper", set_number=1):
    sc = pl.make_scenario(set_number, controller, disturbance, u_amplitude=40.0, warn=False)
    return sc, sc.loop()


def _random_states(rng, n):
    return rng.normal(0.0, [50.0, 5.0, 50.0, 5.0, 50.0, 0.1], size=(n, 6))


def test_sincos_matches_math():
    """The libm ``sincos`` call gives the bits of ``sin`` and ``cos``."""
    @njit
    def both(xs, out):
        for i in range(xs.shape[0]):
            out[i, 0], out[i, 1] = K.sincos(xs[i])
    xs = np.concatenate([np.linspace(-20.0, 700.0, 20001),
                         np.random.default_rng(0).uniform(-1e4, 1e4, 20000)])
    out = np.empty((xs.size, 2))
    both(xs, out)
    np.testing.assert_array_equal(out[:, 0], [math.sin(x) for x in xs])
    np.testing.assert_array_equal(out[:, 1], [math.cos(x) for x in xs])
    assert K.sincos(0.5) == (math.sin(0.5), math.cos(0.5))


@pytest.mark.parametrize("controller", LAWS)
def test_assembler_on_the_record_is_closed_loop_rhs(controller, kernel, rng):
    sc, P = _loop(controller)
    dz, out, row = np.empty(6), np.empty(K.N_OUT), np.empty((1, 6))
    for z in _random_states(rng, 50):
        t = float(rng.uniform(0.0, 10.0))
        outs = kernel(K._rhs_row)(t, z, P, sc.law, row, 0)
        K.closed_loop_rhs(t, z, P, sc.law, dz, out)
        np.testing.assert_array_equal(row[0], dz)
        np.testing.assert_array_equal(np.array(outs), out[[K.O_Y_D, K.O_U, K.O_U_DOT, K.O_H_D]])
        kernel(K.closed_loop_rhs)(t, z, P, sc.law, dz, out)
        np.testing.assert_array_equal(row[0], dz)


@pytest.mark.parametrize("controller", LAWS)
def test_closed_loop_rhs_matches_reference(controller, rng):
    sc, P = _loop(controller)
    dz, out = np.empty(6), np.empty(K.N_OUT)
    for z in _random_states(rng, 30):
        t = float(rng.uniform(0.0, 10.0))
        K.closed_loop_rhs(t, z, P, sc.law, dz, out)
        dz_ref, out_ref = R.closed_loop_rhs(t, z, sc.plant, sc.model, sc.gains, sc.reference,
                                            sc.disturbance, controller, u_amplitude=40.0,
                                            u_frequency=sc.u_frequency)
        np.testing.assert_allclose(dz, dz_ref, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(out, out_ref, rtol=1e-10, atol=1e-9)


def _slow_fixed(z0, dt, n_steps, tab, P, law):
    """The pre-optimisation driver: rk_step + closed_loop_rhs, record every step."""
    n_stages = tab.b.shape[0]
    Kst, z_stage, z_new = np.empty((n_stages, 6)), np.empty(6), np.empty(6)
    out, dz = np.empty(K.N_OUT), np.empty(6)
    z = z0.copy()
    rows = []
    K.closed_loop_rhs(0.0, z, P, law, dz, out)
    rows.append(np.concatenate([z, out]))
    t = 0.0
    for step in range(1, n_steps + 1):
        K.closed_loop_rhs(t, z, P, law, Kst[0], out)
        K.rk_step(t, z, dt, tab.a, tab.b, tab.c, P, law, Kst, z_stage,
                  z_new, out)
        t = step * dt
        z[:] = z_new
        K.closed_loop_rhs(t, z, P, law, dz, out)
        rows.append(np.concatenate([z, out]))
    return np.array(rows)


@pytest.mark.parametrize("controller", LAWS)
@pytest.mark.parametrize("solver", ["ode5", "ode4", "ode1"])
def test_integrate_fixed_gives_the_bits_of_rk_step(controller, solver, kernel):
    sc, P = _loop(controller)
    tab = FIXED_SOLVERS[solver]
    n_steps, dt = 60, 1e-4
    z0 = sc.initial.to_state()
    rec_t, rec_z, rec_o = np.empty(n_steps + 1), np.empty((n_steps + 1, 6)), np.empty((n_steps + 1, 5))
    n, status, _ = integrate_fixed(kernel)(z0, 0.0, dt, n_steps, 1, *tab.stages, P,
                                             sc.law, 1e6, rec_t, rec_z, rec_o, np.empty(6), 0)
    assert n == n_steps + 1 and status == K.STATUS_OK
    slow = _slow_fixed(z0, dt, n_steps, tab, P, sc.law)
    np.testing.assert_array_equal(np.column_stack([rec_z, rec_o]), slow)


def test_integrate_fixed_decimated_record_is_a_subset(kernel):
    sc, P = _loop("corrected")
    tab = DORMAND_PRINCE
    z0 = sc.initial.to_state()
    full = [np.empty(41), np.empty((41, 6)), np.empty((41, 5))]
    dec = [np.empty(5), np.empty((5, 6)), np.empty((5, 5))]
    K.integrate_fixed(z0, 0.0, 1e-4, 40, 1, *tab.stages, P, sc.law, 1e6, *full, np.empty(6),
                      0)
    integrate_fixed(kernel)(z0, 0.0, 1e-4, 40, 10, *tab.stages, P, sc.law, 1e6, *dec,
                              np.empty(6), 0)
    for a, b in zip(full, dec):
        np.testing.assert_array_equal(a[::10], b)


def _stiff(kernel, sc, t_end, rtol, dt_record=1e-4, n_store=None):
    P = sc.loop()
    n_grid = int(math.floor(t_end / dt_record + 1e-9)) + 1
    n_store = n_grid if n_store is None else n_store
    rec = [np.empty(n_store), np.empty((n_store, 6)), np.empty((n_store, 5))]
    counters, scores, z_end = np.zeros(4), np.zeros(5), np.empty(6)
    n, status, t = integrate_stiff(kernel)(
        sc.initial.to_state(), 0.0, t_end, dt_record, n_grid, rtol, rtol, 1e-6, t_end, 10**7,
        P, sc.law, 1e6, 2.0, *rec, z_end, counters, scores)
    return n, status, rec, counters, scores


def test_integrate_stiff_compiled_equals_py_func():
    sc = pl.make_scenario(1, "corrected", "paper")
    a = _stiff(lambda f: f, sc, 0.02, 1e-7)
    b = _stiff(lambda f: f.py_func, sc, 0.02, 1e-7)
    assert a[0] == b[0] and a[1] == b[1] == K.STATUS_OK
    for x, y in zip(a[2], b[2]):
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(a[3], b[3])


@pytest.mark.parametrize("controller,set_number,disturbance", [
    ("corrected", 1, "paper"), ("published", 2, "paper"),
    pytest.param("corrected", 3, "none", marks=pytest.mark.slow)])
def test_stiff_driver_within_its_tolerance_of_radau(controller, set_number, disturbance):
    """``solver="stiff"`` (the generic ``solvers.rosenbrock`` on the loop's record; the exact
    Jacobian for the corrected law, differences for the published) against scipy's Radau at
    1e-12 on ``tests/reference.py``'s right-hand side over the first 20 ms (the initial
    transient of the inner loop): within its tolerance, and 100x closer at 1000x tighter."""
    sc = pl.make_scenario(set_number, controller, disturbance, warn=False)
    t = np.arange(21) * 1e-3
    ref = solve_ivp(lambda tt, z: R.closed_loop_rhs(tt, z, sc.plant, sc.model, sc.gains,
                                                    sc.reference, sc.disturbance,
                                                    controller)[0],
                    (0.0, t[-1]), sc.initial.to_state(), method="Radau", rtol=1e-12,
                    atol=1e-12, t_eval=t)
    assert ref.success
    err = {}
    for tol in (1e-7, 1e-10):
        r = pl.api.run(sc, t_end=t[-1], dt=1e-3, solver="stiff", rtol=tol, atol=tol)
        np.testing.assert_allclose(r.t, t, rtol=0, atol=1e-15)
        err[tol] = np.max(np.abs(r.states - ref.y.T))
    assert err[1e-7] < 5e-6 and err[1e-10] < 5e-9 and err[1e-10] < 1e-2 * err[1e-7]


def test_integrate_stiff_metrics_only_equal_recorded():
    sc = pl.make_scenario(1, "corrected")
    full = _stiff(lambda f: f, sc, 3.0, 1e-6)
    bare = _stiff(lambda f: f, sc, 3.0, 1e-6, n_store=0)
    np.testing.assert_array_equal(full[4], bare[4])
    t, rec_o = full[2][0], full[2][2]
    err = np.abs(rec_o[:, K.O_Y] - rec_o[:, K.O_Y_D])[t >= 2.0 - 1e-12]
    assert full[4][0] == err.max() and full[4][2] == err.size
    assert full[4][1] == pytest.approx(np.sum(err ** 2), rel=1e-12)
    assert full[4][3] == np.abs(rec_o[:, K.O_U]).max()
    assert full[4][4] == np.abs(rec_o[:, K.O_U_DOT]).max()


@pytest.fixture(scope="module")
def fine_reference():
    return {d: pl.simulate(set=1, controller="corrected", disturbance=d, t_end=10.0, dt=2e-5,
                           record_dt=1e-4) for d in ("none", "paper")}


# Rejected steps of a 10 s run, at most (a fraction of the accepted steps).
# Rodas4: 34-40 rejections in 700-4,600 steps. Rodas5P (``stiff``) rejects
# every other step for about 0.4 s around the two zero crossings of u_dot
# (t = 2.5 s and 7.5 s), where its stages straddle the kink of |u_dot|: 188
# in 532 steps at 1e-6, 194 in 935 at 1e-8 (docs/performance.md), and still
# no collapse of the step.
REJECTED_AT_MOST = {"rodas4": 0.1, "stiff": 0.4}


@pytest.mark.parametrize("solver", ["stiff", "rodas4"])
@pytest.mark.parametrize("disturbance", ["none", "paper"])
@pytest.mark.parametrize("tol", [1e-6, 1e-8])
def test_stiff_solver_within_1_nm_of_fine_ode5(fine_reference, disturbance, tol, solver):
    ref = fine_reference[disturbance]
    r = pl.simulate(set=1, controller="corrected", disturbance=disturbance, t_end=10.0,
                    solver=solver, rtol=tol, atol=tol)
    assert not r.diverged
    np.testing.assert_allclose(r.t, ref.t, rtol=0, atol=1e-12)
    assert np.max(np.abs(r.y - ref.y)) < 1e-3           # 1 nm, the bar
    assert np.max(np.abs(r.u - ref.u)) < 1e-3           # V
    for key in ("max_abs_u_V", "max_abs_udot_V_per_s"):
        assert r.metrics[key] == pytest.approx(ref.metrics[key], rel=1e-5)
    # the law's kinks cost rejections, not a collapse of the step
    assert r.stats["rejected"] < REJECTED_AT_MOST[solver] * r.stats["steps"]


def test_stiff_solver_and_ode5_agree_on_divergence():
    """The published law with default gains diverges on set 1 (docs): both see it."""
    a = pl.simulate(set=1, controller="published", t_end=2.0, solver="stiff")
    b = pl.simulate(set=1, controller="published", t_end=2.0)
    assert a.diverged and b.diverged
    assert a.divergence.time_s == pytest.approx(b.divergence.time_s, abs=0.01)


def test_lu_solve_inverts(kernel, rng):
    for _ in range(20):
        M = rng.normal(size=(6, 6)) + 3.0 * np.eye(6)
        b = rng.normal(size=6)
        LU, piv = M.copy(), np.empty(6, dtype=np.int64)
        assert kernel(S.lu_factor)(LU, piv)
        x = b.copy()
        kernel(S.lu_solve)(LU, piv, x)
        np.testing.assert_allclose(M @ x, b, rtol=1e-12, atol=1e-12)


def test_import_compiles_nothing():
    code = ("import numba.core.registry as r, piezoloop, piezoloop._kernels as K\n"
            "from numba.core.dispatcher import Dispatcher\n"
            "compiled = [n for n, f in vars(K).items() if isinstance(f, Dispatcher) and f.signatures]\n"
            "print(compiled)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("disturbance", ["none", "paper"])
@pytest.mark.parametrize("h_sat", [0.0, 3.0])
def test_exact_jacobian_matches_central_differences(disturbance, h_sat, kernel, rng):
    """``_jacobian_corrected`` (used by Rodas4) against central differences of f."""
    sc = pl.make_scenario(1, "corrected", disturbance, h_sat=h_sat)
    P = sc.loop()

    def f(t, z):
        row = np.empty((1, 6))
        K._rhs_row(t, z, P, K.LAW_CORRECTED, row, 0)
        return row[0].copy()

    for z in _random_states(rng, 40):
        t = float(rng.uniform(0.0, 10.0))
        J, f_t = np.empty((6, 6)), np.empty(6)
        kernel(K._jacobian_corrected)(t, z, P, J, f_t)
        J_c = np.empty((6, 6))
        for j in range(6):
            e = np.zeros(6)
            e[j] = 1e-5 * max(1.0, abs(z[j]))
            J_c[:, j] = (f(t, z + e) - f(t, z - e)) / (2.0 * e[j])
        f_t_c = (f(t + 1e-5, z) - f(t - 1e-5, z)) / 2e-5
        row_scale = 1e-6 + np.abs(J_c).max(axis=1, keepdims=True)
        assert np.max(np.abs(J - J_c) / row_scale) < 1e-6
        assert np.max(np.abs(f_t - f_t_c)) < 1e-6 * (1e-6 + np.abs(f_t_c).max())
        # the forward-difference Jacobian of the other laws agrees as well
        J_fd, f_t_fd = np.empty((6, 6)), np.empty(6)
        K._jacobian(t, z, f(t, z), P, K.LAW_CORRECTED, J_fd, f_t_fd, np.empty(6), np.empty((1, 6)))
        assert np.max(np.abs(J - J_fd) / row_scale) < 1e-5


def _rodas4_step(f, jac, t, y, h):
    """One Rodas4 step from ``_kernels``' coefficients, written with NumPy."""
    J, f_t = jac(t, y)
    W = np.eye(y.size) / (K.RODAS4_GAMMA * h) - J
    k = np.zeros((K.RODAS4_C.size, y.size))
    y_s = y
    for s in range(K.RODAS4_C.size):
        y_s = y + K.RODAS4_A[s, :s] @ k[:s]
        rhs = (f(t + K.RODAS4_C[s] * h, y_s) + (K.RODAS4_CC[s, :s] @ k[:s]) / h
               + h * K.RODAS4_D[s] * f_t)
        k[s] = np.linalg.solve(W, rhs)
    return y_s + k[-1], k[-1]


@pytest.mark.parametrize("embedded, order", [(False, 4), (True, K.RODAS4_ORDER_ERR)])
def test_rodas4_coefficients_have_their_order(embedded, order):
    """Slope of log(global error) against log(h) on a nonlinear, non-autonomous ODE."""
    def f(t, y):
        return np.array([-y[0] ** 2 + math.sin(t), -0.5 * y[1] + y[0] * y[1] + math.cos(2 * t)])

    def jac(t, y):
        return (np.array([[-2 * y[0], 0.0], [y[1], -0.5 + y[0]]]),
                np.array([math.cos(t), -2 * math.sin(2 * t)]))

    def run(h, t_end=2.0):
        y = np.array([1.0, 0.5])
        for i in range(int(round(t_end / h))):
            y, err = _rodas4_step(f, jac, i * h, y, h)
            if embedded:
                y = y - err
        return y

    ref = run(2.0 / 8192)
    hs = np.array([2.0 / 96, 2.0 / 192, 2.0 / 384]) if not embedded else np.array([0.1, 0.05, 0.025])
    errs = [np.max(np.abs(run(h) - ref)) for h in hs]
    slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert abs(slope - order) < 0.15
