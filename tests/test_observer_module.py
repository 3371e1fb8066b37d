"""observer.py: S of eq. (3), the gain and the linear error matrix."""

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

from piezoloop.observer import error_matrix, error_rates, gamma_matrix, lyapunov_S, observer_gain


@pytest.mark.parametrize("theta,B", [(100.0, 1000.0), (3.0, 0.5), (1e3, 1e4)])
def test_S_solves_eq3_and_matches_a_numerical_solution(theta, B):
    S = lyapunov_S(theta, B)
    G = gamma_matrix(B)
    C = np.array([[1.0, 0.0]])
    residual = theta * S + G.T @ S + S @ G - C.T @ C
    assert np.max(np.abs(residual)) <= 1e-12 * np.max(np.abs(S))
    # (3) is a Lyapunov equation in (Gamma + theta/2 I)^T
    S_num = solve_continuous_lyapunov((G + 0.5 * theta * np.eye(2)).T, C.T @ C)
    np.testing.assert_allclose(S, S_num, rtol=1e-10)
    np.testing.assert_allclose(np.linalg.solve(S, C.T).ravel(), observer_gain(theta, B), rtol=1e-12)
    assert np.all(np.linalg.eigvalsh(S) > 0)


def test_paper_error_rates_violate_the_proof_condition_but_are_stable():
    theta, A, B = 100.0, -1000.0, 1000.0
    rates = error_rates(theta, A, B)
    np.testing.assert_allclose(rates.real, [-8.4, -1191.6], atol=0.05)
    # without the A term the error would be a double pole at -theta
    M0 = error_matrix(theta, 0.0, B)
    np.testing.assert_allclose(np.linalg.eigvals(M0), [-theta, -theta], rtol=1e-6)
