"""The high-gain observer of eqs. (2)-(4).

* S of the proof of Proposition 1 solves (3) exactly, and equals a numerical
  Lyapunov solution; the gain is S^-1 C^T = [2 theta, -theta^2/B].
* With B_bw = G_bw = 0 the error dynamics are exactly linear,
  eps' = M eps, M = [[A - 2 theta, -B], [theta^2/B, 0]] (g contains A x_hat,
  so A stays in M); the simulated error follows expm(M t) eps0 and decays at
  the rate of M's slowest eigenvalue, whatever the input.
* An observer started at the truth stays there, also for nonlinear Bouc-Wen sets.
* The paper's condition theta > 2 l_g fails for its own numbers, and its
  Lyapunov function is not decreasing, yet the observer converges.
"""

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given
from hypothesis import strategies as st

import reference as ref_impl
from piezoloop import _kernels as K
from piezoloop.params import TABLE_I, InitialConditions, PlantParams
from piezoloop.api import make_scenario, run

C = np.array([[1.0, 0.0]])
thetas = st.floats(1e-2, 1e4, allow_nan=False)
Bs = st.floats(1e-2, 1e5, allow_nan=False)


def gamma(B):
    return np.array([[0.0, -B], [0.0, 0.0]])


# --- S and the gain ---------------------------------------------------------------

@given(theta=thetas, B=Bs)
def test_closed_form_S_solves_eq_3(theta, B):
    S = ref_impl.S_closed_form(theta, B)
    G = gamma(B)
    terms = [theta * S, G.T @ S, S @ G, C.T @ C]
    residual = theta * S + G.T @ S + S @ G - C.T @ C
    scale = max(np.max(np.abs(t)) for t in terms)
    assert np.max(np.abs(residual)) <= 1e-12 * scale


@given(theta=st.floats(1e-1, 1e3), B=st.floats(1e-1, 1e4))
def test_closed_form_S_equals_numerical_lyapunov_solution(theta, B):
    # (3) as a Lyapunov equation: a S + S a^T = C^T C with a = (Gamma + theta/2 I)^T
    a = (gamma(B) + 0.5 * theta * np.eye(2)).T
    S_num = sla.solve_continuous_lyapunov(a, C.T @ C)
    S = ref_impl.S_closed_form(theta, B)
    np.testing.assert_allclose(S_num, S, rtol=1e-9, atol=0)
    # and through the general Sylvester solver: (theta/2 + Gamma^T) S + S (theta/2 + Gamma)
    S_syl = sla.solve_sylvester(a, a.T, C.T @ C)
    np.testing.assert_allclose(S_syl, S, rtol=1e-9, atol=0)


@given(theta=thetas, B=Bs)
def test_S_is_symmetric_positive_definite_for_positive_theta(theta, B):
    S = ref_impl.S_closed_form(theta, B)
    assert S[0, 1] == S[1, 0]
    # det S = B^2 / theta^4 > 0 and trace > 0 (robust form of positive definiteness)
    assert S[0, 0] > 0 and S[0, 0] * S[1, 1] - S[0, 1] ** 2 > 0


@given(theta=thetas, B=Bs)
def test_gain_is_2theta_and_minus_theta_squared_over_B(theta, B):
    L = ref_impl.observer_gain(theta, B)
    np.testing.assert_allclose(L, [2.0 * theta, -theta**2 / B], rtol=1e-10)


@pytest.mark.parametrize("theta, tau", [(100.0, 1e-3), (37.0, 0.02), (2500.0, 1e-4)])
def test_kernel_uses_the_gain_S_inv_C_T(kernel, theta, tau):
    """d(z_hat')/dx is the gain, read off the kernel (open loop: u_dot does not see y)."""
    p = TABLE_I[1]._replace(tau=tau)
    scen = make_scenario(None, "open-loop", params=p, theta=theta, u_amplitude=3.0, warn=False)
    P = scen.loop()
    z = np.array([3.0, -2.0, 1.0, 0.5, 0.0, 0.0])
    rhs = kernel(K.closed_loop_rhs)
    dz0, dz1, out = np.empty(6), np.empty(6), np.empty(K.N_OUT)
    rhs(0.4, z, P, scen.law, dz0, out)
    z1 = z.copy()
    z1[K.Z_X] += 1.0
    rhs(0.4, z1, P, scen.law, dz1, out)
    L = dz1[[K.Z_X_HAT, K.Z_H_HAT]] - dz0[[K.Z_X_HAT, K.Z_H_HAT]]
    np.testing.assert_allclose(L, ref_impl.observer_gain(theta, 1.0 / tau), rtol=1e-9)


# --- exactly linear error dynamics -------------------------------------------------------

def linear_run(theta, tau, controller, t_end, dt=1e-4, eps0=(1.5, -2.5), **kw):
    p = PlantParams(d_p=1.0773, A_bw=0.40648, B_bw=0.0, G_bw=0.0, tau=tau)
    init = InitialConditions(x=3.0, h=-2.0, x_hat=3.0 + eps0[0], h_hat=-2.0 + eps0[1])
    scen = make_scenario(None, controller, params=p, theta=theta, initial=init,
                         u_amplitude=50.0, u_frequency=0.5, warn=False, **kw)
    r = run(scen, t_end=t_end, dt=dt)
    assert not r.diverged
    return r, np.array(eps0), ref_impl.linear_error_matrix(theta, tau)


def test_error_matrix_for_the_papers_numbers():
    M = ref_impl.linear_error_matrix(100.0, 1e-3)
    np.testing.assert_allclose(M, [[-1000.0 - 200.0, -1000.0], [10.0, 0.0]])
    eig = np.sort(np.linalg.eigvals(M).real)
    # lambda^2 + (2 theta - A) lambda + theta^2 = 0
    np.testing.assert_allclose(eig, [-600.0 - np.sqrt(350000.0), -600.0 + np.sqrt(350000.0)])
    np.testing.assert_allclose(eig, [-1191.6, -8.392], rtol=1e-3)


@pytest.mark.parametrize("controller", ["open-loop", "corrected"])
@pytest.mark.parametrize("theta, tau", [(100.0, 1e-3), (40.0, 0.05)])
def test_linear_error_follows_expm(controller, theta, tau):
    r, eps0, M = linear_run(theta, tau, controller, t_end=0.5)
    eps = np.column_stack([r.x_hat - r.x, r.h_hat - r.h])
    idx = np.linspace(0, len(r.t) - 1, 51).astype(int)
    want = np.array([sla.expm(M * r.t[k]) @ eps0 for k in idx])
    np.testing.assert_allclose(eps[idx], want, rtol=0, atol=1e-8 * np.max(np.abs(eps0)))


@pytest.mark.parametrize("theta, tau", [(100.0, 1e-3), (40.0, 0.05), (300.0, 1e-3)])
def test_linear_error_decays_at_the_slowest_eigenvalue(theta, tau):
    eig = np.linalg.eigvals(ref_impl.linear_error_matrix(theta, tau))
    slowest = np.max(eig.real)
    t_end = round(min(12.0 / abs(slowest), 3.0), 3)
    r, eps0, M = linear_run(theta, tau, "open-loop", t_end=t_end)
    norm = np.hypot(r.x_hat - r.x, r.h_hat - r.h)
    # after the fast mode has died out, log|eps| is a straight line of slope `slowest`
    fast = np.min(eig.real)
    window = (r.t > 10.0 / abs(fast) + 0.1 * t_end) & (r.t < 0.9 * t_end)
    assert window.sum() > 100
    if np.iscomplexobj(eig) and np.any(eig.imag != 0):
        pytest.fail("chosen gains give complex eigenvalues: pick real ones for a clean fit")
    slope = np.polyfit(r.t[window], np.log(norm[window]), 1)[0]
    assert slope == pytest.approx(slowest, rel=1e-3)


def test_papers_observer_converges_although_its_proof_condition_fails():
    """theta = 100 < 2 l_g (l_g >= |A| = 1000), and W = eps' S eps can grow; eps -> 0 anyway."""
    theta, tau = 100.0, 1e-3
    A = -1.0 / tau
    l_g_lower_bound = abs(A)  # g contains A z_1
    assert not theta > 2.0 * l_g_lower_bound
    M = ref_impl.linear_error_matrix(theta, tau)
    S = ref_impl.S_closed_form(theta, 1.0 / tau)
    # W' = eps' (M^T S + S M) eps has directions of growth: max W'/W > 0
    rates = sla.eigh(M.T @ S + S @ M, S, eigvals_only=True)
    assert rates.max() > 0.0
    # ... yet the error converges, at -8.39 /s, far slower than the theta-rate the paper suggests
    assert np.max(np.linalg.eigvals(M).real) == pytest.approx(-8.392, rel=1e-3)
    r, eps0, _ = linear_run(theta, tau, "open-loop", t_end=2.0)
    norm = np.hypot(r.x_hat - r.x, r.h_hat - r.h)
    assert norm[-1] < 1e-6 * np.linalg.norm(eps0)
    assert norm[-1] == pytest.approx(np.linalg.norm(sla.expm(M * 2.0) @ eps0), rel=1e-6)


# --- started at the truth, it stays there ---------------------------------------------------

@pytest.mark.parametrize("set_number", [1, 2, 3, 4])
@pytest.mark.parametrize("controller", ["corrected", "open-loop"])
def test_observer_started_at_truth_stays_there(set_number, controller, no_class_warning):
    init = InitialConditions(x=3.0, h=-2.0, x_hat=3.0, h_hat=-2.0)
    r = run(make_scenario(set_number, controller, initial=init, u_amplitude=60.0),
            t_end=3.0, dt=1e-4)
    assert not r.diverged
    scale = 1.0 + np.max(np.abs(r.x)) + np.max(np.abs(r.h))
    assert np.max(np.abs(r.x_hat - r.x)) <= 1e-12 * scale
    assert np.max(np.abs(r.h_hat - r.h)) <= 1e-12 * scale


@pytest.mark.parametrize("set_number", [1, 2, 3, 4])
def test_observer_converges_in_the_papers_nonlinear_closed_loop(set_number, no_class_warning):
    r = run(make_scenario(set_number, "corrected"), t_end=3.0, dt=1e-4)
    late = r.t >= 2.0
    assert np.max(np.abs(r.x_hat - r.x)[late]) < 1e-6
    assert np.max(np.abs(r.h_hat - r.h)[late]) < 1e-6
    # it did start away from the truth: x(0) = 3, h(0) = -2, observer at 0
    assert abs(r.x_hat[0] - r.x[0]) == 3.0 and abs(r.h_hat[0] - r.h[0]) == 2.0


def test_observer_error_is_independent_of_the_input_in_the_linear_case():
    """Same eps0, different voltages: identical error trajectories (separation)."""
    r1, _, _ = linear_run(100.0, 1e-3, "open-loop", t_end=0.3)
    p = PlantParams(d_p=1.0773, A_bw=0.40648, B_bw=0.0, G_bw=0.0, tau=1e-3)
    init = InitialConditions(x=-7.0, h=4.0, x_hat=-7.0 + 1.5, h_hat=4.0 - 2.5)
    scen = make_scenario(None, "open-loop", params=p, initial=init, u_amplitude=-5.0,
                         u_frequency=3.0, warn=False)
    r2 = run(scen, t_end=0.3, dt=1e-4)
    np.testing.assert_allclose(r1.x_hat - r1.x, r2.x_hat - r2.x, atol=1e-9)
    np.testing.assert_allclose(r1.h_hat - r1.h, r2.h_hat - r2.h, atol=1e-9)
