"""Kernels compiled vs ``.py_func`` vs the obvious versions in ``tests/reference.py``.

Every test takes the ``kernel`` fixture and so runs twice: once through the
numba dispatcher and once as the plain Python function behind it.
"""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import reference as ref_impl
from driver_helpers import _fixed_py, integrate_fixed
from piezoloop import _kernels as K
from piezoloop.integrate import CLASSIC_RK4, DORMAND_PRINCE, FIXED_SOLVERS
from piezoloop.params import TABLE_I, Disturbance, Gains, InitialConditions, PlantParams, Reference
from piezoloop.api import make_scenario

CONTROLLERS = ("open-loop", "published", "corrected")


def fl(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


plants = st.builds(PlantParams, d_p=fl(0.1, 10.0), A_bw=fl(0.05, 2.0), B_bw=fl(-0.05, 0.05),
                   G_bw=fl(-0.05, 0.05), tau=fl(1e-4, 0.5))
gains = st.builds(Gains, k_1=fl(0.0, 50.0), k_2=fl(0.0, 50.0), kappa_1=fl(1.0, 1000.0),
                  theta=fl(1.0, 500.0), kappa_I=fl(0.0, 1e5), lambda_=fl(1.0, 1e4),
                  b_min=fl(1e-3, 1.0), h_sat=st.sampled_from([0.0, 5.0, 200.0]),
                  dither_V=st.sampled_from([0.0, 0.05, 1.0]), dither_hz=fl(1.0, 1000.0),
                  b_warn=fl(0.0, 2.0),
                  # the sampled-data laws' internal model (docs/digital.md section 10)
                  # and corrected-notch's observer, held measurement, feedforward, DAC
                  # shaping, governor and slew hold (sections 15-19): no continuous law has
                  # them, and validate_gains refuses them there
                  internal_model_rate=st.just(0.0), internal_model_hz=st.just(0.0),
                  dob_hz=st.just(0.0), two_dof=st.just(0.0),
                  observer_mid_y=st.just(0.0), dac_shaping=st.just(0.0),
                  ref_slew=st.just(0.0), slew_hold=st.just(0.0), pre_reverse=st.just(0.0),
                  pre_reverse_ms=st.just(10.0))
references = st.builds(Reference, amplitude=fl(-100.0, 100.0), frequency=fl(0.0, 5.0),
                       offset=fl(-20.0, 20.0), phase=fl(-math.pi, math.pi))
disturbances = st.builds(Disturbance, *[fl(-50.0, 50.0)] * 8)
states = st.lists(fl(-150.0, 150.0), min_size=6, max_size=6).map(np.array)


def scenario_for(plant, model, controller, g, reference, dist, u_amplitude=10.0,
                 u_frequency=0.3):
    return make_scenario(None, controller, dist, params=plant, model=model, gains=g,
                         reference=reference, u_amplitude=u_amplitude,
                         u_frequency=u_frequency, warn=False)


def kernel_rhs(rhs, scen, t, z):
    P = scen.loop()
    dz = np.full(K.N_STATE, np.nan)
    out = np.full(K.N_OUT, np.nan)
    rhs(t, np.array(z, dtype=float), P, scen.law, dz, out)
    return dz, out


def reference_rhs(scen, t, z):
    return ref_impl.closed_loop_rhs(t, z, scen.plant, scen.model, scen.gains, scen.reference,
                                    scen.disturbance, scen.controller, scen.u_amplitude,
                                    scen.u_frequency)


def assert_close_scaled(actual, desired, rtol):
    """Equal to ``rtol`` relative to the largest magnitude involved (NaN == NaN)."""
    actual, desired = np.asarray(actual), np.asarray(desired)
    scale = 1.0 + np.nanmax(np.abs(desired))
    np.testing.assert_allclose(actual, desired, rtol=rtol, atol=rtol * scale, equal_nan=True)


# --- small kernels -----------------------------------------------------------------

@pytest.mark.parametrize("a, expected", [(2.5, 1.0), (-1e-300, -1.0), (0.0, 0.0), (-0.0, 0.0)])
def test_sgn_has_sgn_zero_equal_zero(kernel, a, expected):
    assert kernel(K.sgn)(a) == expected


@given(h=fl(-200.0, 200.0), u_dot=fl(-1e4, 1e4), p=plants)
def test_bouc_wen_rate_matches_eq_1a(kernel, h, u_dot, p):
    got = kernel(K.bouc_wen_rate)(h, u_dot, p.A_bw, p.B_bw, p.G_bw)
    want = ref_impl.bouc_wen_f(h, u_dot, p)
    assert got == pytest.approx(want, rel=1e-13, abs=1e-10)


# --- the closed-loop right-hand side --------------------------------------------------

@pytest.mark.parametrize("controller", CONTROLLERS)
@given(data=st.data())
def test_closed_loop_rhs_matches_reference_at_random_states(kernel, controller, data):
    plant = data.draw(plants, "plant")
    model = data.draw(st.one_of(st.just(plant), plants), "model")
    g = data.draw(gains, "gains")
    r = data.draw(references, "reference")
    d = data.draw(disturbances, "disturbance")
    t = data.draw(fl(0.0, 10.0), "t")
    z = data.draw(states, "z")
    scen = scenario_for(plant, model, controller, g, r, d)
    dz, out = kernel_rhs(kernel(K.closed_loop_rhs), scen, t, z)
    dz_ref, out_ref = reference_rhs(scen, t, z)
    assert_close_scaled(out, out_ref, 1e-9)
    assert_close_scaled(dz, dz_ref, 1e-9)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_compiled_and_py_func_rhs_agree_to_rounding(controller):
    """Compiled and pure-Python bodies do the same float operations."""
    seeded = np.random.default_rng(7)
    for _ in range(50):
        s = int(seeded.integers(1, 5))
        scen = scenario_for(TABLE_I[s], TABLE_I[s], controller, Gains(), Reference(),
                            Disturbance(30.0, 0, 0, 0, 0, 25.0, 1.0, 0))
        z = seeded.uniform(-100, 100, K.N_STATE)
        t = float(seeded.uniform(0, 10))
        a = kernel_rhs(K.closed_loop_rhs, scen, t, z)
        b = kernel_rhs(K.closed_loop_rhs.py_func, scen, t, z)
        for x, y in zip(a, b):
            np.testing.assert_allclose(x, y, rtol=1e-13, atol=1e-12, equal_nan=True)


@pytest.mark.parametrize("set_number", [1, 2, 3, 4])
def test_closed_loop_rhs_reference_on_table_i_paper_scenario(kernel, set_number):
    """The paper's scenario, sampled along a seeded set of states, both laws."""
    seeded = np.random.default_rng(100 + set_number)
    p = TABLE_I[set_number]
    for controller in ("published", "corrected"):
        scen = scenario_for(p, p, controller, Gains(), Reference(),
                            Disturbance(30.0, 0, 0, 0, 0, 25.0, 1.0, 0))
        for _ in range(20):
            z = seeded.normal(0.0, 40.0, K.N_STATE)
            t = float(seeded.uniform(0.0, 10.0))
            dz, out = kernel_rhs(kernel(K.closed_loop_rhs), scen, t, z)
            dz_ref, out_ref = reference_rhs(scen, t, z)
            assert_close_scaled(dz, dz_ref, 1e-9)
            assert_close_scaled(out, out_ref, 1e-9)


def test_controller_never_reads_the_hidden_h(kernel):
    """Output feedback: u_dot and h_d depend on y and controller states only."""
    for controller in ("published", "corrected"):
        scen = scenario_for(TABLE_I[1], TABLE_I[1], controller, Gains(), Reference(),
                            Disturbance())
        z = np.array([3.0, -2.0, 1.0, 0.5, 4.0, 0.1])
        z2 = z.copy()
        z2[K.Z_H] = 77.0
        _, out = kernel_rhs(kernel(K.closed_loop_rhs), scen, 0.3, z)
        _, out2 = kernel_rhs(kernel(K.closed_loop_rhs), scen, 0.3, z2)
        np.testing.assert_array_equal(out, out2)


# --- one Runge-Kutta step and the fixed-step driver --------------------------------------

@pytest.mark.parametrize("solver", sorted(FIXED_SOLVERS))
def test_rk_step_matches_textbook_step_on_reference_rhs(kernel, solver):
    tab = FIXED_SOLVERS[solver]
    scen = scenario_for(TABLE_I[1], TABLE_I[1], "corrected", Gains(), Reference(),
                        Disturbance(30.0, 0, 0, 0, 0, 25.0, 1.0, 0))
    P = scen.loop()
    z = np.array([3.0, -2.0, 0.5, 0.2, 1.0, 0.01])
    t, dt = 0.7, 1e-5
    n = tab.b.shape[0]
    Kst = np.zeros((max(n, 1), K.N_STATE))
    out = np.empty(K.N_OUT)
    K.closed_loop_rhs(t, z, P, scen.law, Kst[0], out)
    z_new = np.empty(K.N_STATE)
    kernel(K.rk_step)(t, z, dt, tab.a, tab.b, tab.c, P, scen.law, Kst,
                      np.empty(K.N_STATE), z_new, out)
    want = ref_impl.explicit_rk_step(lambda tt, zz: reference_rhs(scen, tt, zz)[0],
                                     t, z, dt, tab.a, tab.b, tab.c)
    np.testing.assert_allclose(z_new, want, rtol=1e-11, atol=1e-11)


def _fixed_run(integrate, scen, dt, n_steps, tab=DORMAND_PRINCE, every=1):
    P = scen.loop()
    n_rec = n_steps // every + 1
    rec_t, rec_z, rec_o = np.empty(n_rec), np.empty((n_rec, K.N_STATE)), np.empty((n_rec, K.N_OUT))
    z_end = np.empty(K.N_STATE)
    n, status, t_end = integrate(scen.initial.to_state(), 0.0, dt, n_steps, every, *tab.stages,
                                 P, scen.law, 1e6, rec_t, rec_z,
                                 rec_o, z_end, 0)
    return n, status, t_end, rec_t[:n], rec_z[:n], rec_o[:n], z_end


def test_integrate_fixed_matches_python_driver_on_reference_rhs(kernel):
    """ode5 for 40 steps of the paper's scenario equals a textbook loop on the reference rhs."""
    scen = scenario_for(TABLE_I[2], TABLE_I[2], "corrected", Gains(), Reference(),
                        Disturbance(30.0, 0, 0, 0, 0, 25.0, 1.0, 0))
    dt, n_steps = 1e-4, 40
    n, status, t_end, rec_t, rec_z, rec_o, z_end = _fixed_run(integrate_fixed(kernel), scen,
                                                              dt, n_steps, every=4)
    assert status == K.STATUS_OK and n == n_steps // 4 + 1
    assert t_end == pytest.approx(n_steps * dt, rel=1e-14)
    z = scen.initial.to_state()
    tab = DORMAND_PRINCE
    traj = [z]
    for k in range(n_steps):
        z = ref_impl.explicit_rk_step(lambda tt, zz: reference_rhs(scen, tt, zz)[0],
                                      k * dt, z, dt, tab.a, tab.b, tab.c)
        traj.append(z)
    traj = np.array(traj)
    np.testing.assert_allclose(rec_t, dt * np.arange(0, n_steps + 1, 4), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(rec_z, traj[::4], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(z_end, traj[-1], rtol=1e-9, atol=1e-9)
    # recorded outputs are the outputs at the recorded states
    for k in range(n):
        _, out = reference_rhs(scen, rec_t[k], rec_z[k])
        assert_close_scaled(rec_o[k], out, 1e-9)


def test_integrate_fixed_compiled_equals_py_func():
    scen = scenario_for(TABLE_I[1], TABLE_I[1], "corrected", Gains(), Reference(),
                        Disturbance())
    a = _fixed_run(K.integrate_fixed, scen, 1e-4, 300, every=3)
    b = _fixed_run(_fixed_py, scen, 1e-4, 300, every=3)
    assert a[:3] == b[:3]
    for x, y in zip(a[3:], b[3:]):
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12, equal_nan=True)


def _adaptive_run(integrate, scen, t_end, dt_rec, rtol=1e-9, atol=1e-9):
    from piezoloop.integrate import MAX_FACTOR, MIN_FACTOR, SAFETY
    P = scen.loop()
    tab = DORMAND_PRINCE
    n_rec = int(round(t_end / dt_rec)) + 1
    rec_t, rec_z, rec_o = np.empty(n_rec), np.empty((n_rec, K.N_STATE)), np.empty((n_rec, K.N_OUT))
    z_end = np.empty(K.N_STATE)
    counters = np.array([0.0, 0.0, SAFETY, MIN_FACTOR, MAX_FACTOR])
    n, status, t_reached = integrate(scen.initial.to_state(), 0.0, t_end, dt_rec,
                                     *tab.adaptive_stages, rtol, atol, 1e-6, t_end, 10**6, P, scen.law, 1e6, rec_t, rec_z, rec_o, z_end,
                                     counters)
    return n, status, t_reached, rec_t[:n], rec_z[:n], z_end, counters


def test_integrate_adaptive_dense_output_matches_solve_ivp(kernel):
    """Adaptive DP5(4) with dense output samples the true solution (scipy DOP853 reference)."""
    from scipy.integrate import solve_ivp
    scen = scenario_for(TABLE_I[3], TABLE_I[3], "corrected", Gains(), Reference(),
                        Disturbance(30.0, 0, 0, 0, 0, 25.0, 1.0, 0))
    t_end, dt_rec = 0.02, 1e-3
    n, status, t_reached, rec_t, rec_z, z_end, counters = _adaptive_run(
        kernel(K.integrate_adaptive), scen, t_end, dt_rec)
    assert status == K.STATUS_OK and n == 21
    assert t_reached == pytest.approx(t_end, rel=1e-12)
    assert counters[0] > 0 and counters[1] > counters[0]
    sol = solve_ivp(lambda tt, zz: reference_rhs(scen, tt, zz)[0], (0.0, t_end),
                    scen.initial.to_state(), method="DOP853", rtol=1e-12, atol=1e-12,
                    t_eval=rec_t, dense_output=False)
    np.testing.assert_allclose(rec_t, np.arange(21) * dt_rec, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rec_z, sol.y.T, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(z_end, sol.y[:, -1], rtol=1e-6, atol=1e-6)


def test_integrate_adaptive_compiled_equals_py_func():
    scen = scenario_for(TABLE_I[1], TABLE_I[1], "corrected", Gains(), Reference(),
                        Disturbance())
    a = _adaptive_run(K.integrate_adaptive, scen, 0.01, 1e-3)
    b = _adaptive_run(K.integrate_adaptive.py_func, scen, 0.01, 1e-3)
    assert a[:2] == b[:2]
    for x, y in zip(a[2:], b[2:]):
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)


# --- the open-loop plant response ---------------------------------------------------------

def _sum_of_sines(t, seed):
    g = np.random.default_rng(seed)
    amps, freqs, phases = g.uniform(5, 40, 3), g.uniform(0.5, 5.0, 3), g.uniform(0, 6.28, 3)
    return sum(a * np.sin(2 * np.pi * f * t + p) for a, f, p in zip(amps, freqs, phases))


@pytest.mark.parametrize("set_number", [1, 2, 3, 4])
def test_plant_response_matches_solve_ivp(kernel, set_number):
    p = TABLE_I[set_number]._replace(tau=2e-3)
    t = np.linspace(0.0, 0.4, 41)
    u = _sum_of_sines(t, seed=set_number)
    out_x, out_h = np.empty_like(t), np.empty_like(t)
    n = kernel(K.plant_response)(t, u, p.record(), 1.5, -0.5, 200, out_x, out_h)
    assert n == len(t)
    x_ref, h_ref = ref_impl.plant_response(t, u, p, 1.5, -0.5)
    # |h| has a kink where h changes sign, which costs RK4 its order on that
    # one substep: the agreement is 1e-7 of the signal, not 1e-12.
    np.testing.assert_allclose(out_h, h_ref, rtol=0, atol=2e-7 * np.max(np.abs(h_ref)))
    np.testing.assert_allclose(out_x, x_ref, rtol=0, atol=2e-7 * np.max(np.abs(x_ref)))


def test_plant_response_converges_at_fourth_order_in_substeps(kernel):
    # set 2 has G_bw = 0, so (1a) is smooth in h (no |h| kink) and RK4 keeps its order
    p = TABLE_I[2]._replace(tau=1e-2)
    t = np.linspace(0.0, 0.2, 11)
    u = _sum_of_sines(t, seed=11)
    x_ref, h_ref = ref_impl.plant_response(t, u, p, 0.0, 0.0, rtol=1e-13, atol=1e-13)
    errors = []
    subs = (8, 16, 32, 64)
    for m in subs:
        out_x, out_h = np.empty_like(t), np.empty_like(t)
        kernel(K.plant_response)(t, u, p.record(), 0.0, 0.0, m, out_x, out_h)
        errors.append(np.max(np.abs(out_x - x_ref)))
    slope = np.polyfit(np.log(1.0 / np.array(subs)), np.log(errors), 1)[0]
    assert abs(slope - 4.0) < 0.15, (slope, errors)


def test_plant_response_stops_at_non_finite_state(kernel):
    """B_bw + G_bw < 0: h grows like exp(0.1 u) on a ramp and overflows; the kernel stops."""
    p = PlantParams(d_p=1.0, A_bw=0.5, B_bw=-0.05, G_bw=-0.05)
    t = np.linspace(0.0, 1.0, 1001)
    u = 10000.0 * t
    out_x, out_h = np.full_like(t, np.nan), np.full_like(t, np.nan)
    with np.errstate(over="ignore", invalid="ignore"):  # py_func runs on NumPy scalars
        n = kernel(K.plant_response)(t, u, p.record(), 0.0, 0.0, 4, out_x, out_h)
    assert 1 < n < len(t)
    assert np.all(np.isfinite(out_x[:n])) and np.all(np.isfinite(out_h[:n]))
    assert abs(out_h[n - 1]) > 1e100


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "py_func"])
def test_integrate_fixed_refuses_a_record_too_short(compiled):
    T = DORMAND_PRINCE
    sc = make_scenario(1, "corrected", "none")
    P = sc.loop()
    f = K.integrate_fixed if compiled else _fixed_py
    n_steps = 10
    rec_t, rec_z, rec_o = np.empty(n_steps), np.empty((n_steps, K.N_STATE)), np.empty((n_steps, K.N_OUT))
    with pytest.raises(ValueError, match="record arrays"):
        f(sc.initial.to_state(), 0.0, 1e-4, n_steps, 1, *T.stages, P,
          K.LAW_CORRECTED, 1e6, rec_t, rec_z, rec_o, np.empty(K.N_STATE), 0)


def test_a_zero_divisor_in_a_law_gives_a_non_finite_rate_not_an_exception():
    """The laws compile with numba's error_model="numpy" (``ASSEMBLER``): where the input
    gain b = max(b_hat, b_min) is 0 (b_min = 0, which ``make_scenario`` refuses, and
    b_hat = d_p - A_bw = 0), u_dot = r / b is infinite, as in NumPy, and the drivers'
    ``_check`` reports the state as divergence; the pure-Python law raises."""
    m = K.LawModel(1.0, 1.0, 0.0, 0.0, -1.0, 1.0)        # d_p = A_bw, B_bw = G_bw = 0
    g = K.LawGains(kappa_1=10.0, k_1=0.0, k_2=0.0, h_sat=0.0, kappa_I=0.0, lambda_=100.0,
                   theta2_B=0.0, b_min=0.0, dither_lo=0.0, dither_hi=0.0, dither_amp=0.0,
                   dither_w=0.0, b_warn=0.0, b_warn_inv=0.0, u_amp=0.0, u_w=0.0, u_aw=0.0)
    args = (0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, m, g)
    u_dot, h_d, _ = K.corrected_law(*args)
    assert math.isinf(u_dot) and math.isfinite(h_d)
    with pytest.raises(ZeroDivisionError):
        K.corrected_law.py_func(*args)


def test_a_borrowed_view_is_the_array_itself_in_compiled_code_and_in_python():
    """``_jit.borrowed`` (the sampled driver's views without reference counts): writes
    through the view reach the array, reads see its values, the shapes are the same; in
    Python (a kernel's ``py_func``) it returns the array."""
    from numba import njit
    from piezoloop._jit import borrowed

    @njit(cache=False)
    def through_view(a, b):
        v = borrowed(a)
        w = borrowed(b)
        for i in range(v.shape[0]):
            v[i] = 2.0 * v[i] + w[i, 1]
        return v.shape[0], w.shape[0], w.shape[1], w[2, 0]

    a = np.arange(5.0)
    b = np.arange(15.0).reshape(5, 3)
    assert through_view(a, b) == (5, 5, 3, 6.0)
    np.testing.assert_array_equal(a, 2.0 * np.arange(5.0) + b[:, 1])
    assert borrowed(a) is a
