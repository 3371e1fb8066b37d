"""Every numba-compiled function of piezoloop, and nothing else.

Notation (Flores & Rakotondrabe, IEEE L-CSS 2021; see ``docs/notation.md``)::

    h_dot = A_bw u_dot - B_bw |u_dot| h - G_bw u_dot |h| + delta_h(t)   (1a)
    x_dot = A x + B (d_p u - h) + delta_x(t)                            (1b)
    y     = x                                                           (1c)

with ``A = -1/tau`` and ``B = 1/tau``. Units: µm, V, s.

The closed loop is one autonomous-looking ODE in the state vector ``z``
(indices ``Z_*`` below): plant ``(x, h)``, observer ``(x_hat, h_hat)``, the
controller's integrator ``u`` (the laws set ``u_dot``, Remark 2) and the
integral ``xi`` of the tracking error used by the corrected law.

Parameter packs are flat float64 arrays; the ``P_*``, ``C_*``, ``D_*`` and
``R_*`` constants name their slots. Every kernel opens by unpacking its pack
into the paper's letters, then works in numbered steps tagged with equations.
Kernels write into storage they are given, so batch drivers can reuse it.

Numba options are set once, in ``JIT``. ``fastmath`` stays off: it would let
LLVM drop the NaN checks that divergence detection relies on.
"""

import math

import numpy as np
from numba import njit

JIT = dict(cache=True, nogil=True)

# --- state vector -----------------------------------------------------------
Z_X, Z_H, Z_X_HAT, Z_H_HAT, Z_U, Z_XI = 0, 1, 2, 3, 4, 5
N_STATE = 6

# --- plant pack: Bouc-Wen (1a) and dynamics (1b) ---------------------------
P_D_P, P_A_BW, P_B_BW, P_G_BW, P_TAU = 0, 1, 2, 3, 4
N_PLANT = 5

# --- controller pack: the controller's model of the plant, then its gains ---
C_D_P, C_A_BW, C_B_BW, C_G_BW, C_TAU = 0, 1, 2, 3, 4
C_K_1, C_K_2, C_KAPPA_1, C_THETA = 5, 6, 7, 8
C_KAPPA_I, C_LAMBDA, C_B_MIN, C_H_SAT = 9, 10, 11, 12
C_U_AMP, C_U_FREQ = 13, 14  # open-loop voltage sine
N_CTRL = 15

# --- disturbance pack: offset + amplitude * sin(omega t + phase) ------------
D_X_OFF, D_X_AMP, D_X_OMEGA, D_X_PHASE = 0, 1, 2, 3
D_H_OFF, D_H_AMP, D_H_OMEGA, D_H_PHASE = 4, 5, 6, 7
N_DIST = 8

# --- reference pack: x_d = offset + amplitude * sin(2 pi f t + phase) -------
R_AMP, R_FREQ, R_OFF, R_PHASE = 0, 1, 2, 3
N_REF = 4

# --- controller kinds ---------------------------------------------------------
LAW_OPEN_LOOP, LAW_PUBLISHED, LAW_CORRECTED = 0, 1, 2

# --- recorded outputs ---------------------------------------------------------
O_Y, O_Y_D, O_U, O_U_DOT, O_H_D = 0, 1, 2, 3, 4
N_OUT = 5

# --- integration status -------------------------------------------------------
STATUS_OK, STATUS_NONFINITE, STATUS_BOUND, STATUS_STEP_COLLAPSE = 0, 1, 2, 3
STATUS_MAX_STEPS = 4


@njit(**JIT)
def sgn(a):
    """Signum with sgn(0) = 0, as in eqs. (12) and (21)."""
    if a > 0.0:
        return 1.0
    if a < 0.0:
        return -1.0
    return 0.0


@njit(**JIT)
def bouc_wen_rate(h, u_dot, A_bw, B_bw, G_bw):
    """Right-hand side of (1a) without disturbance, in µm/s."""
    return A_bw * u_dot - B_bw * abs(u_dot) * h - G_bw * u_dot * abs(h)


@njit(**JIT)
def reference(t, ref, out):
    """x_d and its first two time derivatives (µm, µm/s, µm/s^2) into ``out``."""
    a = ref[R_AMP]
    w = 2.0 * math.pi * ref[R_FREQ]
    phi = w * t + ref[R_PHASE]
    out[0] = ref[R_OFF] + a * math.sin(phi)
    out[1] = a * w * math.cos(phi)
    out[2] = -a * w * w * math.sin(phi)


@njit(**JIT)
def disturbance(t, dist):
    """(delta_x, delta_h) at time t (µm/s each: they enter (1b) and (1a))."""
    delta_x = dist[D_X_OFF] + dist[D_X_AMP] * math.sin(dist[D_X_OMEGA] * t + dist[D_X_PHASE])
    delta_h = dist[D_H_OFF] + dist[D_H_AMP] * math.sin(dist[D_H_OMEGA] * t + dist[D_H_PHASE])
    return delta_x, delta_h


@njit(**JIT)
def control_law(t, z, ctrl, ref, law, out):
    """Controller output ``u_dot`` (V/s) and the desired ``h_d`` (µm).

    Writes ``out[O_Y], out[O_Y_D], out[O_U], out[O_U_DOT], out[O_H_D]``. Uses only the
    measurement ``y = z[Z_X]`` (1c) and the controller's own states
    (observer estimates, ``u``, ``xi``): never the plant's hidden ``h``.
    """
    # (0) unpack: the controller's model of the plant and its gains
    d_p = ctrl[C_D_P]
    A_bw = ctrl[C_A_BW]
    B_bw = ctrl[C_B_BW]
    G_bw = ctrl[C_G_BW]
    tau = ctrl[C_TAU]
    A = -1.0 / tau
    B = 1.0 / tau
    k_1 = ctrl[C_K_1]
    k_2 = ctrl[C_K_2]
    kappa_1 = ctrl[C_KAPPA_1]
    theta = ctrl[C_THETA]
    kappa_I = ctrl[C_KAPPA_I]
    lambda_ = ctrl[C_LAMBDA]
    b_min = ctrl[C_B_MIN]
    h_sat = ctrl[C_H_SAT]

    y = z[Z_X]
    x_hat = z[Z_X_HAT]
    h_hat = z[Z_H_HAT]
    u = z[Z_U]
    xi = z[Z_XI]
    # Remark 1: saturating the estimate the law sees limits observer peaking.
    if h_sat > 0.0:
        h_hat = min(max(h_hat, -h_sat), h_sat)

    # (1) reference x_d, x_d_dot, x_d_ddot (y_d = x_d since C = 1)
    x_d = ref[R_OFF] + ref[R_AMP] * math.sin(2.0 * math.pi * ref[R_FREQ] * t + ref[R_PHASE])
    w = 2.0 * math.pi * ref[R_FREQ]
    phi = w * t + ref[R_PHASE]
    x_d_dot = ref[R_AMP] * w * math.cos(phi)
    x_d_ddot = -ref[R_AMP] * w * w * math.sin(phi)
    x_tilde = y - x_d
    out[O_Y] = y
    out[O_U] = u

    if law == LAW_OPEN_LOOP:
        # (2o) open loop: u = U sin(2 pi f t), so u_dot is known in closed form
        w_u = 2.0 * math.pi * ctrl[C_U_FREQ]
        out[O_Y_D] = x_d
        out[O_U] = ctrl[C_U_AMP] * math.sin(w_u * t)
        out[O_U_DOT] = ctrl[C_U_AMP] * w_u * math.cos(w_u * t)
        out[O_H_D] = math.nan
        return

    if law == LAW_PUBLISHED:
        # (2p) eq. (8): virtual control, with x_tilde from the measurement (Remark 3)
        h_d = ((A + kappa_1) * x_tilde + A * x_d - x_d_dot + B * d_p * u) / B
        # (3p) eq. (21): the output-feedback law on e_hat = h_hat - h_d
        e_hat = h_hat - h_d
        u_dot = (-k_1 * sgn(e_hat) * math.sqrt(abs(e_hat)) - k_2 * e_hat) / A_bw
        out[O_Y_D] = x_d
        out[O_U_DOT] = u_dot
        out[O_H_D] = h_d
        return

    # Corrected law (docs/corrected-law.md), in the observer's coordinates.
    # (2c) lumped input estimate v_hat = d_p u - h_hat; with the printed
    #      observer it absorbs a constant delta_x (B v_hat -> B v + delta_x).
    v_hat = d_p * u - h_hat
    y_dot_hat = A * y + B * v_hat
    # (3c) outer loop: B v_d = x_d_dot - A y - kappa_1 x_tilde - kappa_I xi
    v_d = (x_d_dot - A * y - kappa_1 * x_tilde - kappa_I * xi) / B
    v_d_dot = (x_d_ddot - A * y_dot_hat - kappa_1 * (y_dot_hat - x_d_dot) - kappa_I * x_tilde) / B
    e_v = v_hat - v_d
    # (4c) desired rate of v_hat: the observer's own correction (eq. (4),
    #      second row) is known to the controller and is cancelled exactly
    r = v_d_dot + (theta * theta / B) * (x_hat - y) - lambda_ * e_v
    # (5c) true input gain dv/du = d_p - A_bw + B_bw sgn(u_dot) h + G_bw |h|;
    #      sgn(u_dot) = sgn(r) whenever the gain is positive
    b_hat = d_p - A_bw + sgn(r) * B_bw * h_hat + G_bw * abs(h_hat)
    u_dot = r / max(b_hat, b_min)
    out[O_Y_D] = x_d
    out[O_U_DOT] = u_dot
    out[O_H_D] = d_p * u - v_d


@njit(**JIT)
def closed_loop_rhs(t, z, plant, ctrl, dist, ref, law, dz, out):
    """Time derivative of the closed-loop state ``z`` into ``dz``.

    ``out`` (length ``N_OUT``) receives the outputs of ``control_law``.
    """
    # (0) unpack the plant (1a)-(1b)
    d_p = plant[P_D_P]
    A_bw = plant[P_A_BW]
    B_bw = plant[P_B_BW]
    G_bw = plant[P_G_BW]
    tau = plant[P_TAU]
    A = -1.0 / tau
    B = 1.0 / tau

    # (1) the controller sets u_dot from y and its own states
    control_law(t, z, ctrl, ref, law, out)
    u_dot = out[O_U_DOT]
    u = out[O_U]
    delta_x, delta_h = disturbance(t, dist)

    # (2) plant: eq. (1a) hysteresis, eq. (1b) linear dynamics
    x = z[Z_X]
    h = z[Z_H]
    dz[Z_H] = bouc_wen_rate(h, u_dot, A_bw, B_bw, G_bw) + delta_h
    dz[Z_X] = A * x + B * (d_p * u - h) + delta_x

    # (3) observer, eq. (4) with g of eq. (2) and gain S^-1 C^T = [2 theta, -theta^2/B]
    #     (S from eq. (3) in closed form); it uses the controller's model.
    m_d_p = ctrl[C_D_P]
    m_B = 1.0 / ctrl[C_TAU]
    m_A = -m_B
    theta = ctrl[C_THETA]
    x_hat = z[Z_X_HAT]
    h_hat = z[Z_H_HAT]
    innovation = x_hat - x
    dz[Z_X_HAT] = m_A * x_hat + m_B * (m_d_p * u - h_hat) - 2.0 * theta * innovation
    dz[Z_H_HAT] = (
        bouc_wen_rate(h_hat, u_dot, ctrl[C_A_BW], ctrl[C_B_BW], ctrl[C_G_BW])
        + (theta * theta / m_B) * innovation
    )

    # (4) controller states: u is the integral of u_dot (Remark 2), xi of x_tilde
    dz[Z_U] = u_dot if law != LAW_OPEN_LOOP else 0.0
    dz[Z_XI] = (x - out[O_Y_D]) if law == LAW_CORRECTED else 0.0


@njit(**JIT)
def _check(z, bound):
    """STATUS_OK, or why the state ``z`` is no longer a valid solution."""
    for i in range(z.shape[0]):
        if not math.isfinite(z[i]):
            return STATUS_NONFINITE
    for i in range(z.shape[0]):
        if abs(z[i]) > bound:
            return STATUS_BOUND
    return STATUS_OK


@njit(**JIT)
def rk_step(t, z, dt, a, b, c, plant, ctrl, dist, ref, law, K, z_stage, z_new, out):
    """One explicit Runge-Kutta step (scipy's ``rk_step`` in tableau notation).

    ``K[0]`` must hold f(t, z) on entry (first-same-as-last reuse); on exit
    ``K[s]`` holds every stage and ``z_new`` the propagated state.
    """
    n_stages = b.shape[0]
    n = z.shape[0]
    for s in range(1, n_stages):
        for i in range(n):
            acc = 0.0
            for j in range(s):
                acc += a[s, j] * K[j, i]
            z_stage[i] = z[i] + dt * acc
        closed_loop_rhs(t + c[s] * dt, z_stage, plant, ctrl, dist, ref, law, K[s], out)
    for i in range(n):
        acc = 0.0
        for j in range(n_stages):
            acc += b[j] * K[j, i]
        z_new[i] = z[i] + dt * acc


@njit(**JIT)
def _record(k, t, z, plant, ctrl, dist, ref, law, rec_t, rec_z, rec_o, dz, out):
    closed_loop_rhs(t, z, plant, ctrl, dist, ref, law, dz, out)
    rec_t[k] = t
    for i in range(z.shape[0]):
        rec_z[k, i] = z[i]
    for i in range(out.shape[0]):
        rec_o[k, i] = out[i]


@njit(**JIT)
def integrate_fixed(z0, t0, dt, n_steps, record_every, a, b, c,
                    plant, ctrl, dist, ref, law, bound, rec_t, rec_z, rec_o, z_end):
    """Fixed-step explicit RK (ode5 with the Dormand-Prince tableau).

    Records ``z`` and the outputs at step 0 and every ``record_every`` steps
    into ``rec_*`` (preallocated, ``n_steps // record_every + 1`` rows).

    Returns
    -------
    n_rec : int
        Rows of ``rec_*`` written.
    status : int
        ``STATUS_OK`` or why integration stopped.
    t_end : float
        Time reached (the failing step's end time on divergence); ``z_end``
        holds the state there.
    """
    n = z0.shape[0]
    n_stages = b.shape[0]
    K = np.empty((n_stages, n))
    z = z0.copy()
    z_stage = np.empty(n)
    z_new = np.empty(n)
    out = np.empty(N_OUT)
    t = t0
    _record(0, t, z, plant, ctrl, dist, ref, law, rec_t, rec_z, rec_o, K[0], out)
    n_rec = 1
    status = _check(z, bound)
    for step in range(1, n_steps + 1):
        if status != STATUS_OK:
            break
        closed_loop_rhs(t, z, plant, ctrl, dist, ref, law, K[0], out)
        rk_step(t, z, dt, a, b, c, plant, ctrl, dist, ref, law, K, z_stage, z_new, out)
        t = t0 + step * dt
        for i in range(n):
            z[i] = z_new[i]
        status = _check(z, bound)
        if status == STATUS_OK and step % record_every == 0:
            _record(n_rec, t, z, plant, ctrl, dist, ref, law, rec_t, rec_z, rec_o, K[1], out)
            n_rec += 1
    for i in range(n):
        z_end[i] = z[i]
    return n_rec, status, t


@njit(**JIT)
def _error_norm(err, z, z_new, rtol, atol):
    acc = 0.0
    n = z.shape[0]
    for i in range(n):
        scale = atol + rtol * max(abs(z[i]), abs(z_new[i]))
        acc += (err[i] / scale) ** 2
    return math.sqrt(acc / n)


@njit(**JIT)
def integrate_adaptive(z0, t0, t_end, dt_record, a, b, c, e, P, rtol, atol,
                       dt_first, dt_max, max_steps, plant, ctrl, dist, ref, law,
                       bound, rec_t, rec_z, rec_o, z_end, counters):
    """Error-controlled Dormand-Prince 5(4) with dense output on a fixed grid.

    Step control is scipy's RK45 (``SAFETY``, ``MIN_FACTOR``, ``MAX_FACTOR``
    from ``integrate.py`` arrive through ``counters[2:5]``); the 4th-order
    continuous extension ``P`` of Dormand & Prince samples the solution at
    ``t0 + k dt_record`` without shortening steps.

    ``counters`` on exit: [accepted steps, rhs evaluations, ...].
    Returns ``(n_rec, status, t_reached)`` like ``integrate_fixed``.
    """
    safety = counters[2]
    min_factor = counters[3]
    max_factor = counters[4]
    n = z0.shape[0]
    n_stages = b.shape[0]
    order_err = 4.0  # error estimator order: step factor err^(-1/(order_err+1))
    K = np.empty((n_stages + 1, n))
    z = z0.copy()
    z_stage = np.empty(n)
    z_new = np.empty(n)
    err = np.empty(n)
    out = np.empty(N_OUT)
    dz = np.empty(n)
    n_rec_max = rec_t.shape[0]
    t = t0
    _record(0, t, z, plant, ctrl, dist, ref, law, rec_t, rec_z, rec_o, dz, out)
    n_rec = 1
    n_eval = 1
    n_accept = 0
    status = _check(z, bound)
    closed_loop_rhs(t, z, plant, ctrl, dist, ref, law, K[0], out)
    n_eval += 1
    dt = dt_first
    while status == STATUS_OK and t < t_end:
        if n_accept >= max_steps:
            status = STATUS_MAX_STEPS
            break
        dt = min(dt, dt_max, t_end - t)
        if dt < 1e-14 * max(1.0, abs(t)):
            status = STATUS_STEP_COLLAPSE
            break
        # (1) one Dormand-Prince step; stage 7 is f(t + dt, z_new) (FSAL)
        rk_step(t, z, dt, a, b, c, plant, ctrl, dist, ref, law, K, z_stage, z_new, out)
        closed_loop_rhs(t + dt, z_new, plant, ctrl, dist, ref, law, K[n_stages], out)
        n_eval += n_stages
        # (2) embedded error estimate, weights e over all n_stages + 1 stages
        for i in range(n):
            acc = 0.0
            for j in range(n_stages + 1):
                acc += e[j] * K[j, i]
            err[i] = dt * acc
        err_norm = _error_norm(err, z, z_new, rtol, atol)
        if not math.isfinite(err_norm):
            err_norm = 1e10
        if err_norm > 1.0:
            dt *= max(min_factor, safety * err_norm ** (-1.0 / (order_err + 1.0)))
            continue
        # (3) accepted: sample the dense output on the recording grid
        t_new = t + dt
        while n_rec < n_rec_max:
            t_k = t0 + n_rec * dt_record
            if t_k > t_new + 1e-12 * dt_record:
                break
            sigma = (t_k - t) / dt
            for i in range(n):
                q = 0.0
                s_pow = sigma
                for m in range(P.shape[1]):
                    acc = 0.0
                    for j in range(n_stages + 1):
                        acc += K[j, i] * P[j, m]
                    q += acc * s_pow
                    s_pow *= sigma
                z_stage[i] = z[i] + dt * q
            _record(n_rec, t_k, z_stage, plant, ctrl, dist, ref, law, rec_t, rec_z, rec_o, dz, out)
            n_eval += 1
            n_rec += 1
        t = t_new
        for i in range(n):
            z[i] = z_new[i]
            K[0, i] = K[n_stages, i]
        n_accept += 1
        status = _check(z, bound)
        if err_norm == 0.0:
            factor = max_factor
        else:
            factor = min(max_factor, safety * err_norm ** (-1.0 / (order_err + 1.0)))
        dt *= factor
    for i in range(n):
        z_end[i] = z[i]
    counters[0] = n_accept
    counters[1] = n_eval
    return n_rec, status, t


@njit(**JIT)
def plant_response(t, u, plant, x0, h0, substeps, out_x, out_h):
    """Open-loop plant (1a)-(1b) driven by sampled voltages ``u`` at times ``t``.

    Between samples ``u`` is linear, so ``u_dot`` is constant on each
    interval; each interval is split into ``substeps`` classical RK4 steps.
    No disturbance. Writes ``x`` (= y) and ``h`` at every sample time.

    Returns the number of samples written (less than ``len(t)`` when the
    state became non-finite, which the caller reports as divergence).
    """
    # (0) unpack the plant (1a)-(1b)
    d_p = plant[P_D_P]
    A_bw = plant[P_A_BW]
    B_bw = plant[P_B_BW]
    G_bw = plant[P_G_BW]
    tau = plant[P_TAU]
    A = -1.0 / tau
    B = 1.0 / tau
    x = x0
    h = h0
    out_x[0] = x
    out_h[0] = h
    n = t.shape[0]
    for k in range(n - 1):
        dt_k = t[k + 1] - t[k]
        u_dot = (u[k + 1] - u[k]) / dt_k
        dt = dt_k / substeps
        for s in range(substeps):
            # (1) RK4 on (x, h) with u linear in time; (1a) has no t-dependence
            #     besides u_dot, which is constant here
            t_loc = s * dt
            u_a = u[k] + u_dot * t_loc
            u_m = u_a + 0.5 * dt * u_dot
            u_b = u_a + dt * u_dot
            k1h = bouc_wen_rate(h, u_dot, A_bw, B_bw, G_bw)
            k1x = A * x + B * (d_p * u_a - h)
            h2 = h + 0.5 * dt * k1h
            x2 = x + 0.5 * dt * k1x
            k2h = bouc_wen_rate(h2, u_dot, A_bw, B_bw, G_bw)
            k2x = A * x2 + B * (d_p * u_m - h2)
            h3 = h + 0.5 * dt * k2h
            x3 = x + 0.5 * dt * k2x
            k3h = bouc_wen_rate(h3, u_dot, A_bw, B_bw, G_bw)
            k3x = A * x3 + B * (d_p * u_m - h3)
            h4 = h + dt * k3h
            x4 = x + dt * k3x
            k4h = bouc_wen_rate(h4, u_dot, A_bw, B_bw, G_bw)
            k4x = A * x4 + B * (d_p * u_b - h4)
            h += dt * (k1h + 2.0 * k2h + 2.0 * k3h + k4h) / 6.0
            x += dt * (k1x + 2.0 * k2x + 2.0 * k3x + k4x) / 6.0
        if not (math.isfinite(x) and math.isfinite(h)):
            return k + 1
        out_x[k + 1] = x
        out_h[k + 1] = h
    return n
