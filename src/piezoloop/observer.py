"""High-gain observer of eqs. (2)-(4): S, its gain and the linear error dynamics.

Notation (Flores & Rakotondrabe 2021, Section III)::

    z = [x, h],  z_dot = Gamma z + g(z, u_dot) + delta,  y = C z          (2)
    Gamma = [[0, -B], [0, 0]],  C = [1, 0]
    theta S + Gamma^T S + S Gamma - C^T C = 0                             (3)
    z_hat_dot = Gamma z_hat + g(z_hat, u_dot) - S^-1 C^T (x_hat - y)      (4)

The compiled observer lives in ``_kernels.closed_loop_rhs`` and uses the gain
``S^-1 C^T = [2 theta, -theta^2 / B]`` computed here in closed form.
"""

import numpy as np


def gamma_matrix(B):
    """Gamma of eq. (2)."""
    return np.array([[0.0, -B], [0.0, 0.0]])


def lyapunov_S(theta, B):
    """Solution S of eq. (3) in closed form (the paper's proof of Prop. 1)."""
    return np.array([[1.0 / theta, B / theta ** 2], [B / theta ** 2, 2.0 * B ** 2 / theta ** 3]])


def observer_gain(theta, B):
    """S^-1 C^T = [2 theta, -theta^2 / B] (1/s, 1/s^2 · s)."""
    return np.array([2.0 * theta, -theta ** 2 / B])


def error_matrix(theta, A, B):
    """M with eps_dot = M eps when B_bw = G_bw = 0 and there is no disturbance.

    g contains ``A z_1``, so the error of (5) is linear with
    ``M = Gamma - S^-1 C^T C + [[A, 0], [0, 0]]``.
    """
    L = observer_gain(theta, B)
    return gamma_matrix(B) - np.outer(L, [1.0, 0.0]) + np.array([[A, 0.0], [0.0, 0.0]])


def error_rates(theta, A, B):
    """Eigenvalues of :func:`error_matrix`, slowest first (1/s)."""
    ev = np.linalg.eigvals(error_matrix(theta, A, B))
    return ev[np.argsort(-ev.real)]
