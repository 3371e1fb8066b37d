"""The alternatives a user would write, to time piezoloop against.

Plain Python, no numba: the closed loop of ``piezoloop._kernels`` (plant (1),
observer (4), corrected law of ``docs/corrected-law.md``) as a right-hand
side ``f(t, z)`` for ``scipy.integrate.solve_ivp``, and a pure-Python
fixed-step Dormand-Prince loop (Simulink's ode5). ``check_against_kernels``
compares the right-hand side with ``closed_loop_rhs`` so a baseline cannot
silently time a different model. Units: µm, V, s.
"""

import math

import numpy as np
from scipy.integrate import solve_ivp

from piezoloop import _kernels as K
from piezoloop.integrate import DORMAND_PRINCE


def model_constants(scenario):
    """The scenario's parameters as one tuple of floats for the Python right-hand side:
    plant and model (d_p, A_bw, B_bw, G_bw, tau), the gains k_1, k_2, kappa_1, theta,
    kappa_I, lambda, b_min, h_sat, the disturbance (8) and the reference (amplitude,
    frequency, offset, phase): what the loop record is built from."""
    if scenario.controller != "corrected":
        raise ValueError("the baselines implement the corrected law only")
    if scenario.loop().gains.dither_lo < math.inf:
        # the baseline leaves out the dither (C7); it never acts for sets 1, 3, 4
        raise ValueError("the baselines do not implement the dither, which may act here")
    from piezoloop.laws import LAWS
    g = LAWS[scenario.controller].params(scenario.law_gains)
    r = scenario.reference
    return tuple(float(v) for v in (*scenario.plant, *scenario.model, *g[:8],
                                    *scenario.disturbance, r.amplitude, r.frequency, r.offset,
                                    r.phase))


def python_law(t, y, x_hat, h_hat, u, xi, p):
    """Corrected law on floats: (x_d, u_dot, h_d)."""
    (_, _, _, _, _, m_d_p, m_A_bw, m_B_bw, m_G_bw, m_tau, _, _, kappa_1, theta, kappa_I,
     lambda_, b_min, h_sat) = p[:18]
    amp, freq, off, phase = p[26:30]
    A, B = -1.0 / m_tau, 1.0 / m_tau
    if h_sat > 0.0:
        h_hat = min(max(h_hat, -h_sat), h_sat)
    w = 2.0 * math.pi * freq
    s, c = math.sin(w * t + phase), math.cos(w * t + phase)
    x_d, x_d_dot, x_d_ddot = off + amp * s, amp * w * c, -amp * w * w * s
    x_tilde = y - x_d
    v_hat = m_d_p * u - h_hat
    y_dot_hat = A * y + B * v_hat
    v_d = (x_d_dot - A * y - kappa_1 * x_tilde - kappa_I * xi) / B
    v_d_dot = (x_d_ddot - A * y_dot_hat - kappa_1 * (y_dot_hat - x_d_dot) - kappa_I * x_tilde) / B
    r = v_d_dot + (theta * theta / B) * (x_hat - y) - lambda_ * (v_hat - v_d)
    sgn_r = 1.0 if r > 0.0 else (-1.0 if r < 0.0 else 0.0)
    b_hat = m_d_p - m_A_bw + sgn_r * m_B_bw * h_hat + m_G_bw * abs(h_hat)
    return x_d, r / max(b_hat, b_min), m_d_p * u - v_d


def python_rhs(t, z, p):
    """Closed-loop right-hand side on floats, as a solve_ivp user writes it."""
    x, h, x_hat, h_hat, u, xi = z
    d_p, A_bw, B_bw, G_bw, tau = p[:5]
    m_d_p, m_A_bw, m_B_bw, m_G_bw, m_tau = p[5:10]
    theta = p[13]
    dxo, dxa, dxw, dxp, dho, dha, dhw, dhp = p[18:26]
    x_d, u_dot, _ = python_law(t, x, x_hat, h_hat, u, xi, p)
    delta_x = dxo + dxa * math.sin(dxw * t + dxp)
    delta_h = dho + dha * math.sin(dhw * t + dhp)
    inno = x_hat - x
    return [
        -x / tau + (d_p * u - h) / tau + delta_x,
        A_bw * u_dot - B_bw * abs(u_dot) * h - G_bw * u_dot * abs(h) + delta_h,
        -x_hat / m_tau + (m_d_p * u - h_hat) / m_tau - 2.0 * theta * inno,
        m_A_bw * u_dot - m_B_bw * abs(u_dot) * h_hat - m_G_bw * u_dot * abs(h_hat)
        + theta * theta * m_tau * inno,
        u_dot,
        x - x_d,
    ]


def check_against_kernels(scenario, n_points=200, seed=0):
    """Largest relative difference between ``python_rhs`` and ``closed_loop_rhs``."""
    p = model_constants(scenario)
    P = scenario.loop()
    rng = np.random.default_rng(seed)
    dz, out = np.empty(K.N_STATE), np.empty(K.N_OUT)
    worst = 0.0
    for _ in range(n_points):
        z = rng.normal(0.0, [50.0, 5.0, 50.0, 5.0, 50.0, 0.1])
        t = rng.uniform(0.0, 10.0)
        K.closed_loop_rhs(t, z, P, scenario.law, dz, out)
        mine = np.array(python_rhs(t, z, p))
        worst = max(worst, float(np.max(np.abs(mine - dz) / (1.0 + np.abs(dz)))))
    return worst


def lsoda_run(scenario, t_end=10.0, rtol=1e-6, atol=1e-6, record_dt=1e-4, metrics_from=2.0):
    """``solve_ivp(method="LSODA")`` on ``python_rhs``, recorded like ``simulate``.

    Returns the metrics (max and rms |y - y_d| over t >= metrics_from, max
    |u|, max |u_dot|), the recorded ``t`` and ``y`` and the evaluation count.
    The law's outputs on the recording grid come from ``python_law`` per point.
    """
    p = model_constants(scenario)
    n_rec = int(math.floor(t_end / record_dt + 1e-9)) + 1
    t_eval = np.arange(n_rec) * record_dt
    sol = solve_ivp(python_rhs, (0.0, t_end), scenario.initial.to_state(), method="LSODA",
                    t_eval=t_eval, rtol=rtol, atol=atol, args=(p,))
    y = sol.y[K.Z_X]
    x_d, u_dot = _outputs(sol.t, sol.y, p)
    mask = sol.t >= metrics_from - 1e-12
    err = y[mask] - x_d[mask]
    metrics = {"max_abs_error_um": float(np.max(np.abs(err))),
               "rms_error_um": float(np.sqrt(np.mean(err ** 2))),
               "max_abs_u_V": float(np.max(np.abs(sol.y[K.Z_U]))),
               "max_abs_udot_V_per_s": float(np.max(np.abs(u_dot)))}
    return {"metrics": metrics, "t": sol.t, "y": y, "nfev": int(sol.nfev), "status": sol.status}


def _outputs(t, Z, p):
    """x_d and u_dot on the recording grid, vectorised like a NumPy user would."""
    (_, _, _, _, _, m_d_p, m_A_bw, m_B_bw, m_G_bw, m_tau, _, _, kappa_1, theta, kappa_I,
     lambda_, b_min, h_sat) = p[:18]
    amp, freq, off, phase = p[26:30]
    y, x_hat, h_hat, u, xi = Z[K.Z_X], Z[K.Z_X_HAT], Z[K.Z_H_HAT], Z[K.Z_U], Z[K.Z_XI]
    if h_sat > 0.0:
        h_hat = np.clip(h_hat, -h_sat, h_sat)
    A, B = -1.0 / m_tau, 1.0 / m_tau
    w = 2.0 * math.pi * freq
    s, c = np.sin(w * t + phase), np.cos(w * t + phase)
    x_d, x_d_dot, x_d_ddot = off + amp * s, amp * w * c, -amp * w * w * s
    x_tilde = y - x_d
    v_hat = m_d_p * u - h_hat
    y_dot_hat = A * y + B * v_hat
    v_d = (x_d_dot - A * y - kappa_1 * x_tilde - kappa_I * xi) / B
    v_d_dot = (x_d_ddot - A * y_dot_hat - kappa_1 * (y_dot_hat - x_d_dot) - kappa_I * x_tilde) / B
    r = v_d_dot + (theta * theta / B) * (x_hat - y) - lambda_ * (v_hat - v_d)
    b_hat = m_d_p - m_A_bw + np.sign(r) * m_B_bw * h_hat + m_G_bw * np.abs(h_hat)
    return x_d, r / np.maximum(b_hat, b_min)


def python_ode5(scenario, t_end, dt=1e-4):
    """Pure-Python fixed-step Dormand-Prince (ode5), recording every step.

    Returns (t, states, outputs) lists like ``integrate_fixed`` records them.
    """
    p = model_constants(scenario)
    a = DORMAND_PRINCE.a.tolist()
    b = DORMAND_PRINCE.b.tolist()
    c = DORMAND_PRINCE.c.tolist()
    n_stages = len(b)
    z = scenario.initial.to_state().tolist()
    n_steps = int(round(t_end / dt))
    rec_t, rec_z, rec_o = [0.0], [z], [python_law(0.0, z[0], z[2], z[3], z[4], z[5], p)]
    t = 0.0
    for step in range(1, n_steps + 1):
        k = [python_rhs(t, z, p)]
        for s in range(1, n_stages):
            zs = [z[i] + dt * sum(a[s][j] * k[j][i] for j in range(s)) for i in range(6)]
            k.append(python_rhs(t + c[s] * dt, zs, p))
        z = [z[i] + dt * sum(b[j] * k[j][i] for j in range(n_stages)) for i in range(6)]
        t = step * dt
        rec_t.append(t)
        rec_z.append(z)
        rec_o.append(python_law(t, z[0], z[2], z[3], z[4], z[5], p))
    return rec_t, rec_z, rec_o


def python_ode5_numpy(scenario, t_end, dt=1e-4):
    """The textbook pure-Python ode5 loop: NumPy stage arrays, ``f`` returning an array.

    This is the loop of the issue's 14.6 s figure (a ``solve_ivp``-style
    right-hand side stepped by hand); :func:`python_ode5` is a leaner one on
    lists. Records every step.
    """
    p = model_constants(scenario)
    a, b, c = DORMAND_PRINCE.a, DORMAND_PRINCE.b, DORMAND_PRINCE.c
    n_stages = b.shape[0]

    def f(t, z):
        return np.array(python_rhs(t, z, p))

    z = scenario.initial.to_state()
    n_steps = int(round(t_end / dt))
    k = np.empty((n_stages, z.size))
    rec_t, rec_z, rec_o = [0.0], [z.copy()], [python_law(0.0, z[0], z[2], z[3], z[4], z[5], p)]
    t = 0.0
    for step in range(1, n_steps + 1):
        k[0] = f(t, z)
        for s in range(1, n_stages):
            k[s] = f(t + c[s] * dt, z + dt * (a[s, :s] @ k[:s]))
        z = z + dt * (b @ k)
        t = step * dt
        rec_t.append(t)
        rec_z.append(z.copy())
        rec_o.append(python_law(t, z[0], z[2], z[3], z[4], z[5], p))
    return rec_t, rec_z, rec_o
