"""Slow, obvious NumPy/Python versions of piezoloop's kernels, to test against.

Written from the paper's equations (Flores & Rakotondrabe, IEEE L-CSS 2021,
eqs. (1)-(8), (21)) and ``docs/corrected-law.md``, in the paper's matrix
notation, not from the kernels' code. Units: µm, V, s. Nothing here is fast;
everything here should be easy to check by eye against the paper.

Notation::

    z = [x, h]                    plant state, eq. (2)
    Gamma = [[0, -B], [0, 0]]     eq. (2)
    g(z, u, u_dot) = [A x + B d_p u, f(h, u_dot)]
    f(h, u_dot) = A_bw u_dot - B_bw |u_dot| h - G_bw u_dot |h|    eq. (1a)
    S = [[1/theta, B/theta^2], [B/theta^2, 2 B^2/theta^3]]        solution of (3)
    z_hat' = Gamma z_hat + g(z_hat) - S^-1 C^T (x_hat - y)        eq. (4)
"""

import math

import numpy as np
from scipy.integrate import solve_ivp

# Closed-loop state layout (the documented contract of the state vector).
X, H, X_HAT, H_HAT, U, XI = range(6)
C = np.array([[1.0, 0.0]])


# --- plant ------------------------------------------------------------------

def bouc_wen_f(h, u_dot, p):
    """f(h, u_dot) of eq. (1a), µm/s, for a PlantParams-like ``p``."""
    return p.A_bw * u_dot - p.B_bw * abs(u_dot) * h - p.G_bw * u_dot * abs(h)


def gamma_matrix(p):
    """Gamma of eq. (2)."""
    return np.array([[0.0, -1.0 / p.tau], [0.0, 0.0]])


def g_vector(zz, u, u_dot, p):
    """g(z, u_dot) of eq. (2): [A z_1 + B d_p u, f(z_2, u_dot)]."""
    A, B = -1.0 / p.tau, 1.0 / p.tau
    return np.array([A * zz[0] + B * p.d_p * u, bouc_wen_f(zz[1], u_dot, p)])


def plant_rates(zz, u, u_dot, delta, p):
    """(x', h') of eqs. (1a)-(1b) via the arrangement (2): Gamma z + g + delta."""
    return gamma_matrix(p) @ zz + g_vector(zz, u, u_dot, p) + np.asarray(delta, dtype=float)


# --- observer -----------------------------------------------------------------

def S_closed_form(theta, B):
    """The paper's solution of (3)."""
    return np.array([[1.0 / theta, B / theta**2], [B / theta**2, 2.0 * B**2 / theta**3]])


def observer_gain(theta, B):
    """S^-1 C^T, computed by a linear solve (not from its closed form)."""
    return np.linalg.solve(S_closed_form(theta, B), C.T).ravel()


def observer_rates(zz_hat, y, u, u_dot, theta, model):
    """z_hat' of eq. (4) with the model's parameters."""
    L = observer_gain(theta, 1.0 / model.tau)
    return (gamma_matrix(model) @ zz_hat + g_vector(zz_hat, u, u_dot, model)
            - L * (zz_hat[0] - y))


def linear_error_matrix(theta, tau):
    """M of eps' = M eps when B_bw = G_bw = 0 (g is then linear: g' = [[A, 0], [0, 0]])."""
    A, B = -1.0 / tau, 1.0 / tau
    L = observer_gain(theta, B)
    return np.array([[A, -B], [0.0, 0.0]]) - np.outer(L, C.ravel())


# --- reference and disturbance -------------------------------------------------

def reference_signal(t, ref):
    """x_d, x_d', x_d'' for x_d = offset + a sin(2 pi f t + phase)."""
    w = 2.0 * math.pi * ref.frequency
    ph = w * t + ref.phase
    return (ref.offset + ref.amplitude * math.sin(ph), ref.amplitude * w * math.cos(ph),
            -ref.amplitude * w * w * math.sin(ph))


def disturbance_signal(t, d):
    """(delta_x, delta_h) at time t."""
    return (d.x_offset + d.x_amplitude * math.sin(d.x_omega * t + d.x_phase),
            d.h_offset + d.h_amplitude * math.sin(d.h_omega * t + d.h_phase))


# --- control laws -----------------------------------------------------------------

def published_law(t, y, h_hat, u, gains, ref, model):
    """Virtual control (8) and law (21), exactly as printed: (u_dot, h_d)."""
    A, B = -1.0 / model.tau, 1.0 / model.tau
    x_d, x_d_dot, _ = reference_signal(t, ref)
    x_tilde = y - x_d
    h_d = ((A + gains.kappa_1) * x_tilde + A * x_d - x_d_dot + B * model.d_p * u) / B
    e_hat = h_hat - h_d
    u_dot = (-gains.k_1 * np.sign(e_hat) * math.sqrt(abs(e_hat)) - gains.k_2 * e_hat) / model.A_bw
    return u_dot, h_d


def published_as_coded_law(t, y, h_hat, u, gains, ref, model):
    """The same law as its authors coded it, ``(A - kappa_1) x_tilde`` in (8): (u_dot, h_d).

    Chart ``hd`` of PiezoMPC2_17.slx (github.com/gfloresc/MPC_Gen_Bouc-Wen):
    ``hd = (1/B)*( (A - kappa)*xtes + A*xd - xd_dot + B*dp*u )``.
    """
    A, B = -1.0 / model.tau, 1.0 / model.tau
    x_d, x_d_dot, _ = reference_signal(t, ref)
    x_tilde = y - x_d
    h_d = ((A - gains.kappa_1) * x_tilde + A * x_d - x_d_dot + B * model.d_p * u) / B
    e_hat = h_hat - h_d
    u_dot = (-gains.k_1 * np.sign(e_hat) * math.sqrt(abs(e_hat)) - gains.k_2 * e_hat) / model.A_bw
    return u_dot, h_d


def corrected_law(t, y, x_hat, h_hat, u, xi, gains, ref, model):
    """The corrected law of docs/corrected-law.md: (u_dot, h_d).

    Outer loop on the lumped input v = d_p u - h: ask for
    B v_d = x_d' - A y - kappa_1 x_tilde - kappa_I xi (PI tracking of x_d);
    inner loop: choose u_dot so that the observer's own estimate
    v_hat = d_p u - h_hat obeys v_hat' = v_d' - lambda (v_hat - v_d).
    v_hat' follows from eq. (4), second row, and is affine in u_dot with
    slope b = d_p - A_bw + B_bw sgn(u_dot) h_hat + G_bw |h_hat| (floored at b_min).
    v_d' uses y' estimated as A y + B v_hat.
    """
    A, B = -1.0 / model.tau, 1.0 / model.tau
    x_d, x_d_dot, x_d_ddot = reference_signal(t, ref)
    x_tilde = y - x_d
    v_hat = model.d_p * u - h_hat
    y_dot_hat = A * y + B * v_hat
    v_d = (x_d_dot - A * y - gains.kappa_1 * x_tilde - gains.kappa_I * xi) / B
    v_d_dot = (x_d_ddot - A * y_dot_hat - gains.kappa_1 * (y_dot_hat - x_d_dot)
               - gains.kappa_I * x_tilde) / B
    # v_hat' = d_p u_dot - h_hat', h_hat' = f(h_hat, u_dot) - L_2 (x_hat - y)
    L_2 = observer_gain(gains.theta, B)[1]
    wanted = v_d_dot - gains.lambda_ * (v_hat - v_d)
    r = wanted - L_2 * (x_hat - y)          # = b(u_dot) * u_dot
    b = (model.d_p - model.A_bw + np.sign(r) * model.B_bw * h_hat
         + model.G_bw * abs(h_hat))
    u_dot = r / max(b, gains.b_min)
    # dither (C7): one dither cycle of amplitude du moves h by -2 B_bw h du,
    # so it is applied when that pumps h toward zero fast enough and the
    # smaller of the two branch slopes has dropped below b_warn
    slopes = [model.d_p - model.A_bw + sign * model.B_bw * h_hat + model.G_bw * abs(h_hat)
              for sign in (1.0, -1.0)]
    if (gains.dither_V > 0 and gains.b_warn > 0 and model.B_bw > 0
            and abs(2 * model.B_bw * h_hat) > 0.5 and min(slopes) < gains.b_warn):
        weight = min(1.0, (gains.b_warn - min(slopes)) / gains.b_warn)
        # the rate of the voltage wave (32 p^2 (1-p)^2 - 1) dither_V, p = frac(f_d t)
        p = (gains.dither_hz * t) % 1.0
        u_dot += weight * gains.dither_V * gains.dither_hz * 64 * p * (1 - p) * (1 - 2 * p)
    return u_dot, model.d_p * u - v_d


def closed_loop_rhs(t, z, plant, model, gains, ref, dist, controller,
                    u_amplitude=0.0, u_frequency=0.1):
    """dz/dt of the closed loop and the outputs (y, y_d, u, u_dot, h_d).

    ``controller`` is "open-loop", "published", "published-as-coded" or "corrected". The controller
    sees only y = x and its own states; h_hat is saturated at ``gains.h_sat``
    where the law reads it (Remark 1), not inside the observer.
    """
    z = np.asarray(z, dtype=float)
    y = z[X]
    x_d = reference_signal(t, ref)[0]
    h_seen = z[H_HAT]
    if gains.h_sat > 0.0:
        h_seen = float(np.clip(h_seen, -gains.h_sat, gains.h_sat))
    if controller == "open-loop":
        w = 2.0 * math.pi * u_frequency
        u, u_dot, h_d = u_amplitude * math.sin(w * t), u_amplitude * w * math.cos(w * t), math.nan
    elif controller == "published":
        u = z[U]
        u_dot, h_d = published_law(t, y, h_seen, u, gains, ref, model)
    elif controller == "published-as-coded":
        u = z[U]
        u_dot, h_d = published_as_coded_law(t, y, h_seen, u, gains, ref, model)
    elif controller == "corrected":
        u = z[U]
        u_dot, h_d = corrected_law(t, y, z[X_HAT], h_seen, u, z[XI], gains, ref, model)
    else:
        raise ValueError(controller)
    dz = np.zeros(6)
    dz[[X, H]] = plant_rates(z[[X, H]], u, u_dot, disturbance_signal(t, dist), plant)
    dz[[X_HAT, H_HAT]] = observer_rates(z[[X_HAT, H_HAT]], y, u, u_dot, gains.theta, model)
    dz[U] = 0.0 if controller == "open-loop" else u_dot
    dz[XI] = (y - x_d) if controller == "corrected" else 0.0
    return dz, np.array([y, x_d, u, u_dot, h_d])


# --- integrators and exact solutions -------------------------------------------------

def explicit_rk_step(f, t, z, dt, a, b, c):
    """One explicit Runge-Kutta step of z' = f(t, z), textbook form."""
    k = []
    for s in range(len(b)):
        zs = z + dt * sum((a[s][j] * k[j] for j in range(s)), np.zeros_like(z))
        k.append(np.asarray(f(t + c[s] * dt, zs), dtype=float))
    return z + dt * sum(b[s] * k[s] for s in range(len(b)))


def lti_first_order_sine(t, x0, tau, gain, U, freq, offset=0.0):
    """Exact x(t) of x' = (-x + gain U sin(w t) + offset)/tau, x(0) = x0.

    With B_bw = G_bw = 0, (1a) integrates to h = h0 + A_bw (u - u(0)) and
    (1b) becomes this with gain = d_p - A_bw and offset = -h0 + A_bw u(0).
    """
    t = np.asarray(t, dtype=float)
    a, w = 1.0 / tau, 2.0 * math.pi * freq
    k = gain * U
    x_p = offset + a * k * (a * np.sin(w * t) - w * np.cos(w * t)) / (a * a + w * w)
    x_p0 = offset - a * k * w / (a * a + w * w)
    return x_p + (x0 - x_p0) * np.exp(-a * t)


def plant_response(t, u, p, x0, h0, rtol=1e-11, atol=1e-11):
    """Open-loop (x, h) for piecewise-linear sampled u, with scipy's solve_ivp.

    Integrated interval by interval (u_dot is constant on each one, so the
    right-hand side is smooth there).
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    xs, hs = [x0], [h0]
    state = np.array([x0, h0], dtype=float)
    for k in range(len(t) - 1):
        u_dot = (u[k + 1] - u[k]) / (t[k + 1] - t[k])

        def rhs(tt, s, k=k, u_dot=u_dot):
            uu = u[k] + u_dot * (tt - t[k])
            return plant_rates(s, uu, u_dot, (0.0, 0.0), p)

        sol = solve_ivp(rhs, (t[k], t[k + 1]), state, method="DOP853", rtol=rtol, atol=atol)
        state = sol.y[:, -1]
        xs.append(state[0])
        hs.append(state[1])
    return np.array(xs), np.array(hs)


# --- other hysteresis models (docs/models.md) ------------------------------------

def generalized_bouc_wen_f(h, u, u_dot, g):
    """h' of (G1): u_dot (A_bw - |h|^n psi), psi of Song & Der Kiureghian with gamma kept."""
    psi = (g.B_bw * np.sign(u_dot * h) + g.G_bw + g.beta_2 * np.sign(u * u_dot)
           + g.beta_3 * np.sign(u * h) + g.beta_4 * np.sign(u_dot) + g.beta_5 * np.sign(h)
           + g.beta_6 * np.sign(u))
    return u_dot * (g.A_bw - abs(h) ** g.n_bw * psi)


def play_rate(p, u, u_dot, r):
    """p' of one play operator (P1): u_dot while dragged, else 0."""
    if u_dot > 0 and u - p >= r:
        return u_dot
    if u_dot < 0 and u - p <= -r:
        return u_dot
    return 0.0


def sines(t, offset, terms):
    """(v, v', v'') of offset + sum a sin(w t + phi) for terms [(a, w, phi), ...]."""
    t = np.asarray(t, dtype=float)
    v, d1, d2 = offset + 0.0 * t, 0.0 * t, 0.0 * t
    for a, w, phi in terms:
        v = v + a * np.sin(w * t + phi)
        d1 = d1 + a * w * np.cos(w * t + phi)
        d2 = d2 - a * w * w * np.sin(w * t + phi)
    return v, d1, d2


# --- the Dahl stage (Flores & Rakotondrabe 2023, docs/models.md "Dahl") --------------------
# From the authors' Simulink charts (gfloresc/Dahl_control, Simulations/params.m and
# DhalObserverController.slx, chart_53 "System" and chart_191 "pert"), F = 0:
#   x1' = x2
#   x2' = -(k_p/m_p) x1 - (c_p/m_p) x2 + (d_p/m_p) u + Delta,  Delta = -(gamma/m_p) sgn(x2) z
#   z'  = -alpha x2 - beta |x2| z
# sgn(x2) makes x2' jump where x2 = 0; with gamma z > 0 there the two one-sided
# accelerations point at each other and the stage sticks (x2 = 0, a Filippov sliding
# mode) until the drive overcomes gamma z: solved here with events, mode by mode.

def dahl_one_sided(x1, z, u, p):
    """(A+, A-): x2' at x2 = 0+ and at x2 = 0- (µm/s^2)."""
    a = (-p.k_p * x1 + p.d_p * u) / p.m_p
    return a - p.gamma / p.m_p * z, a + p.gamma / p.m_p * z


def dahl_f(x1, x2, z, u, s, p):
    """(x1', x2', z') with sgn(x2) = s fixed (s = 0: stuck, nothing moves)."""
    if s == 0:
        return 0.0, 0.0, 0.0
    x2_dot = (-p.k_p * x1 - p.c_p * x2 + p.d_p * u - p.gamma * s * z) / p.m_p
    return x2, x2_dot, -p.alpha * x2 - p.beta * abs(x2) * z


def dahl_filippov(t_eval, w0, p, loop, rtol=1e-11, atol=1e-12):
    """The Dahl stage's trajectory with its stick phases, by scipy's DOP853 between events.

    ``w = [x1, x2, z, *rest]``; ``loop(t, w) -> (u, d_rest)`` gives the voltage (V) and the
    rates of any further states (a controller: empty for an open loop). Returns the states
    at ``t_eval`` (rows). Modes: s = +1 / -1 (x2 > 0 / < 0, event x2 = 0) and s = 0 (stuck:
    events A+ = 0 upward, A- = 0 downward).
    """
    t_eval = np.asarray(t_eval, dtype=float)
    w = np.asarray(w0, dtype=float).copy()
    t = float(t_eval[0])

    def new_mode(t, w, came_from):
        u = loop(t, w)[0]
        a_up, a_down = dahl_one_sided(w[0], w[2], u, p)
        if a_up > 0.0 and came_from != 1:
            return 1
        if a_down < 0.0 and came_from != -1:
            return -1
        if a_up > 0.0:
            return 1
        if a_down < 0.0:
            return -1
        return 0

    s = int(np.sign(w[1])) if w[1] != 0.0 else new_mode(t, w, 0)
    out = np.empty((t_eval.size, w.size))
    filled = 0
    while filled < t_eval.size:
        def rhs(tt, ww, s=s):
            u, d_rest = loop(tt, ww)
            return np.concatenate([dahl_f(ww[0], ww[1], ww[2], u, s, p), d_rest])

        if s != 0:
            def crossing(tt, ww):
                return ww[1]
            crossing.terminal, crossing.direction = True, -s
            events = [crossing]
        else:
            def up(tt, ww):
                return dahl_one_sided(ww[0], ww[2], loop(tt, ww)[0], p)[0]

            def down(tt, ww):
                return dahl_one_sided(ww[0], ww[2], loop(tt, ww)[0], p)[1]
            up.terminal, up.direction = True, 1
            down.terminal, down.direction = True, -1
            events = [up, down]
        todo = t_eval[filled:]
        sol = solve_ivp(rhs, (t, float(t_eval[-1])), w, method="DOP853", rtol=rtol, atol=atol,
                        events=events, dense_output=True)
        t_stop = float(sol.t[-1])
        take = todo[todo <= t_stop] if sol.status == 1 else todo
        out[filled:filled + take.size] = sol.sol(take).T if take.size else out[:0]
        filled += take.size
        if sol.status != 1:
            break
        t, w = t_stop, sol.y[:, -1].copy()
        w[1] = 0.0
        if s != 0:
            s = new_mode(t, w, s)   # crossed from side s: on to the other side, or stuck
        else:
            s = 1 if sol.t_events[0].size else -1
    return out
