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


def corrected_law(t, y, x_hat, h_hat, u, xi, gains, ref, model, shift=(0.0, 0.0, 0.0)):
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
    x_d, x_d_dot, x_d_ddot = (a + b for a, b in zip(reference_signal(t, ref), shift))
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


# --- the sampled-data loop (docs/digital.md section 1-2, docs/baselines.md section 1) ----
# Written from the docs' equations, in plain Python + numpy/scipy; nothing of piezoloop's
# kernels or of its equation code. Per sample t_k = k Ts (docs/digital.md section 1):
#   (1) y_m = ADC(y(t_k) + n_k); (2) u_k = controller step(y_m, level over [t_{k-1}, t_k));
#   (3) u_k enters the delay line; the command issued `delay` samples ago goes through the
#       DAC (quantise to u_min + n q, codes 0 ... 2^bits - 1, clip) and the slew limit
#       (the staircase steps by at most slew Ts); (4) the plant advances over the sample:
#       h jumps along (1a) at t_k (the staircase step), then the linear part at constant v.

def converter(value, lo, hi, q):
    """A converter's output (docs/digital.md section 1, ``Sensor``/``Amplifier`` Notes).

    Codes n = 0 ... (hi - lo)/q - 1 of ``lo + n q`` (round to nearest, clipped), or a plain
    clip to [lo, hi] without quantisation (q = 0).
    """
    if q > 0.0:
        n = math.floor((value - lo) / q + 0.5)
        n = min(max(n, 0), round((hi - lo) / q) - 1)
        return lo + n * q
    return min(max(value, lo), hi)


def amplifier_level(u_cmd, level_prev, u_min, u_max, q, slew_step):
    """The staircase level over the next sample: DAC, clip, then at most ``slew_step``
    (= slew rate x Ts) from the last level (docs/digital.md section 1, step 3)."""
    level = converter(u_cmd, u_min, u_max, q)
    return min(max(level, level_prev - slew_step), level_prev + slew_step)


def bw_jump_closed_form(h0, du, p):
    """h after a monotone voltage move ``du`` from h0: docs/digital.md "Exact plant stepping".

    ``h(rho) = h_0 + (a - k h_0)(1 - exp(-k rho)) / k``, ``a = s A_bw``,
    ``k = B_bw + s sigma G_bw``; a zero crossing at ``rho_0 = -ln(-(a/k) / (h_0 - a/k)) / k``,
    after which the move continues from 0 in the region ``sgn(a)``.
    """
    if du == 0.0:
        return h0
    s = 1.0 if du > 0 else -1.0
    rho = abs(du)
    a = s * p.A_bw

    def region(h, rho, sigma):
        k = p.B_bw + s * sigma * p.G_bw
        if k == 0.0:
            return h + a * rho
        return h + (a - k * h) * (-math.expm1(-k * rho)) / k

    sigma = np.sign(h0) if h0 != 0.0 else np.sign(a)
    h1 = region(h0, rho, sigma)
    if h0 != 0.0 and np.sign(h1) != sigma:       # crossed zero inside the move
        k = p.B_bw + s * sigma * p.G_bw
        rho_0 = -h0 / a if k == 0.0 else -math.log(-(a / k) / (h0 - a / k)) / k
        h1 = region(0.0, rho - rho_0, np.sign(a))
    return h1


def bw_jump_ode(h0, du, p, rtol=1e-13, atol=1e-15):
    """The same move by integrating (1a) in u with ``solve_ivp`` (DOP853): along a monotone
    path ``dh/du = A_bw - B_bw sgn(du) h - G_bw |h|`` (eq. (1a) divided by u_dot); the kink
    of |h| at h = 0 is an event, so each piece is smooth."""
    if du == 0.0:
        return h0
    s = 1.0 if du > 0 else -1.0

    def rhs(rho, h):
        return [s * (p.A_bw - p.B_bw * s * h[0] - p.G_bw * abs(h[0]))]

    def zero(rho, h):
        return h[0]
    zero.terminal = True
    rho, h = 0.0, float(h0)
    while True:
        sol = solve_ivp(rhs, (rho, abs(du)), [h], method="DOP853", rtol=rtol, atol=atol,
                        events=zero if h != 0.0 else None)
        if sol.status == 1:                 # reached h = 0: continue from exactly 0
            rho, h = float(sol.t_events[0][0]), 0.0
            continue
        return float(sol.y[0, -1])


def stage_matrices(p, modes, creep):
    """(F, G, c): the linear stage of docs/digital.md section 1 as ``s' = F s + G v``,
    ``y = c s``, states [x, c_1 .. c_m, p_1, p_1', p_2, p_2', ...]:

        x' = A x + B v                                   (1b), delta_x = 0
        c_i' = (g_i v - c_i) / T_i                       creep branches
        p_j'' = w_j^2 (in_j - p_j) - 2 zeta_j w_j p_j'   in_1 = x + sum c_i, in_{j+1} = p_j
        y = p_last (x + sum c_i without modes)
    """
    n = 1 + len(creep) + 2 * len(modes)
    F, G = np.zeros((n, n)), np.zeros(n)
    F[0, 0], G[0] = -1.0 / p.tau, 1.0 / p.tau
    inp = np.zeros(n)
    inp[0] = 1.0
    for i, (g, T) in enumerate(creep):
        F[1 + i, 1 + i], G[1 + i] = -1.0 / T, g / T
        inp[1 + i] = 1.0
    for j, (f, zeta) in enumerate(modes):
        w = 2.0 * math.pi * f
        q = 1 + len(creep) + 2 * j
        F[q, q + 1] = 1.0
        F[q + 1] = w * w * inp
        F[q + 1, q] -= w * w
        F[q + 1, q + 1] -= 2.0 * zeta * w
        inp = np.zeros(n)
        inp[q] = 1.0
    return F, G, inp


def zoh_matrices(F, G, dt):
    """Exact ZOH of ``s' = F s + G u`` over ``dt``: ``expm([[F, G], [0, 0]] dt)`` (the
    input held; scipy.linalg.expm)."""
    from scipy.linalg import expm
    F = np.atleast_2d(F)
    G = np.asarray(G, dtype=float).reshape(F.shape[0], -1)
    n, m = G.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = F, G
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


class StageReference:
    """The sampled stage of docs/digital.md section 1 (Bouc-Wen set ``p``, no amplifier
    bandwidth, no disturbance: the realistic condition's blocks), stepped sample by sample.

    ``method="zoh"``: the closed-form jump of (1a) and the exact ZOH of the linear part;
    ``method="ivp"``: (1a) integrated in u and the linear part integrated in time, both by
    ``solve_ivp`` (DOP853, rtol 1e-13 in u, 1e-12 in t): the fine reference the ZOH form is
    checked against.
    The modes start at rest at the initial position, the creep branches at 0, the amplifier
    and the delay line at the initial voltage (``digital.plant_record``'s documented start).
    """

    def __init__(self, p, Ts, delay, amplifier, sensor, modes, creep, x0, h0, u0,
                 method="zoh"):
        self.p, self.Ts, self.delay, self.method = p, Ts, delay, method
        self.F, self.G, self.c = stage_matrices(p, modes, creep)
        self.Phi, self.Gam = zoh_matrices(self.F, self.G, Ts)
        self.s = np.zeros(self.F.shape[0])
        self.s[0] = x0
        for j in range(len(modes)):
            self.s[1 + len(creep) + 2 * j] = x0
        self.h, self.level = float(h0), float(u0)
        self.line = [float(u0)] * delay
        a = amplifier
        self.amp = (a.u_min, a.u_max, 0.0 if a.bits is None else (a.u_max - a.u_min) / 2 ** a.bits,
                    math.inf if a.slew_V_per_ms is None else 1e3 * a.slew_V_per_ms * Ts)
        lo, hi = sensor.range_um if sensor.range_um is not None else (-math.inf, math.inf)
        self.adc = (lo, hi, 0.0 if sensor.bits is None else (hi - lo) / 2 ** sensor.bits)

    def position(self):
        return float(self.c @ self.s)

    def measure(self, noise):
        return converter(self.position() + noise, *self.adc)

    def amplified(self, u_cmd):
        """The command through the delay line and the amplifier: the level (V) of this sample."""
        if self.delay:
            self.line.append(float(u_cmd))
            out = self.line.pop(0)
        else:
            out = u_cmd
        u_min, u_max, q, slew_step = self.amp
        return amplifier_level(out, self.level, u_min, u_max, q, slew_step)

    def apply(self, u_cmd):
        """Delay line, amplifier, then the plant over one sample; returns the level (V)."""
        level = self.amplified(u_cmd)
        if self.method == "zoh":
            self.h = bw_jump_closed_form(self.h, level - self.level, self.p)
        else:
            self.h = bw_jump_ode(self.h, level - self.level, self.p)
        self.level = level
        v = self.p.d_p * level - self.h
        if self.method == "zoh":
            self.s = self.Phi @ self.s + self.Gam[:, 0] * v
        else:
            sol = solve_ivp(lambda t, s: self.F @ s + self.G * v, (0.0, self.Ts), self.s,
                            method="DOP853", rtol=1e-12, atol=1e-13)
            self.s = sol.y[:, -1]
        return level


class CorrectedLawReference:
    """The digital corrected law of docs/digital.md section 2, one sample per ``step``.

    (1) observer (4) driven by the applied level: ``h_hat`` jumps along (1a) across the
    staircase step at t_{k-1}, then the linear part of (4) (``gamma_matrix``, the linear
    part of ``g`` and ``-S^-1 C^T (x_hat - y)``) by its exact ZOH with the level and
    y_{k-1} held; (2) ``h_pred`` = (1a) jump across the commands still pending
    (``u - u_applied``) when there is a delay; (3) the corrected law (C3)-(C5)
    (:func:`corrected_law`) at t_k with ``lambda_d = (1 - exp(-lambda Ts)) / Ts``;
    (4) ``|u_dot| <= slew``, ``u += Ts u_dot`` clipped to the rails, ``xi += Ts x_tilde``
    unless u sits at a rail. The dither (C7) is left out (the caller checks that the
    library's run reports none: ``metrics["dither_s"] == 0``).

    ``law="published"`` / ``"published-as-coded"``: docs/digital.md section 2's port of the
    published law, the same (1), (2) and (4) around eq. (8) and (21) as printed
    (:func:`published_law`) or as coded (:func:`published_as_coded_law`); no integral.

    ``law="corrected-preview"`` / ``"corrected-notch"`` (docs/digital.md section 8): (2p) the
    law runs at ``t_k + d Ts`` on the model's prediction over the ``d`` commands still in
    the delay line (each through the amplifier model, the (1a) jump and the ZOH of (1b)):
    ``y_law = y + (x_pred - x_hat)``, ``x_hat_law = x_pred``, ``h_hat_law = h_pred``,
    ``xi += Ts (y_law - x_d(t_k + d Ts))``; (4m) the DAC gets ``u_k + Ts u_dot / 2``
    (clipped); ``corrected-notch`` also (1n) ``y_f = x_hat + N(y - x_hat)`` for the law and
    the observer, ``N`` the notch ``notch_ba`` (:func:`notch_tustin`), and (2h) ``h_hat_law``
    carried on by the (1a) jump from the last level (predicted or applied) to the law's ``u``,
    and (4s) ``xi`` held while the slew limit clips the law's rate; with ``gains.dob_hz``
    (docs/digital.md section 15) (1d) the disturbance observer
    ``w += (1 - exp(-2 pi f_d Ts)) ((y_f - a y_f,prev) / b_Ts - (d_p level - h_hat) - w)``,
    ``a, b_Ts`` the ZOH of (1b) over one sample and ``h_hat`` the observer's after the
    level's jump, and (3d) the law's ``v_d`` less ``w``, its ``v_d_dot`` less the
    increment's rate; with ``gains.observer_mid_y`` (section 16) (1y) the observer's ZOH
    holds ``(y_prev + y) / 2``, ``y`` the sample's raw measurement, instead of ``y_prev``;
    with ``gains.dac_shaping`` (section 18) (4q) the command is the DAC code nearest
    ``u_cmd + c_1 e_1 + c_2 e_2``, ``c_1 = -2 cos(w_m Ts)``, ``c_2 = 1`` (``w_m`` the notched
    mode, ``notch_hz``), ``e`` the code's last two rounding errors.
    """

    def __init__(self, model, gains, Ts, delay, amplifier, ref, x_hat0, h_hat0, u0,
                 law="corrected", notch_ba=None, im_lines=(), im_rate=0.0, notch_hz=None):
        import types
        self.m, self.Ts, self.delay, self.ref = model, Ts, delay, ref
        self.law, self.gains = law, gains
        self.preview = law in ("corrected-preview", "corrected-notch") and delay > 0
        self.midpoint = law in ("corrected-preview", "corrected-notch")
        self.notch_ba = notch_ba if law == "corrected-notch" else None
        self.zi = np.zeros(2)
        self.line = [float(u0)] * delay           # commands issued, not yet applied
        a = amplifier
        self.amp = (a.u_min, a.u_max, 0.0 if a.bits is None else (a.u_max - a.u_min) / 2 ** a.bits,
                    math.inf if a.slew_V_per_ms is None else 1e3 * a.slew_V_per_ms * Ts)
        self.pred = zoh_matrices(np.array([[-1.0 / model.tau]]), [1.0 / model.tau], Ts)
        lam_d = -math.expm1(-gains.lambda_ * Ts) / Ts
        self.g = types.SimpleNamespace(kappa_1=gains.kappa_1, kappa_I=gains.kappa_I,
                                       theta=gains.theta, lambda_=lam_d, b_min=gains.b_min,
                                       dither_V=0.0, b_warn=0.0, dither_hz=0.0)
        self.h_sat = gains.h_sat
        B = 1.0 / model.tau
        L = observer_gain(gains.theta, B)
        F = gamma_matrix(model) + np.array([[-1.0 / model.tau, 0.0], [0.0, 0.0]]) \
            - np.outer(L, C.ravel())
        G = np.column_stack([[B * model.d_p, 0.0], L])     # inputs (u, y)
        self.Phi, self.Gam = zoh_matrices(F, G, Ts)
        self.z = np.array([x_hat0, h_hat0], dtype=float)
        self.u = self.u_applied = float(u0)
        self.xi, self.k, self.y_prev = 0.0, 0, 0.0
        self.u_min, self.u_max = amplifier.u_min, amplifier.u_max
        self.slew = math.inf if amplifier.slew_V_per_ms is None else 1e3 * amplifier.slew_V_per_ms
        self.u_dot = 0.0
        # (3i) the internal model (docs/digital.md section 10): one phasor z_j a line
        self.im_w = [float(w) for w in im_lines]
        self.im_z = [0j] * len(self.im_w)
        self.im_rate = float(im_rate)
        self.sat = False
        # (1d) the disturbance observer: its filter's weight and estimate
        f_d = getattr(gains, "dob_hz", 0.0) if law == "corrected-notch" else 0.0
        self.dob = 1.0 - math.exp(-2.0 * math.pi * f_d * Ts) if f_d > 0 else 0.0
        self.w = 0.0
        # (1y) the observer holds the sample's mean measurement (docs/digital.md section 16)
        self.mid_y = law == "corrected-notch" and getattr(gains, "observer_mid_y", 0.0) != 0.0
        # (4q) the command requantised with its DAC error fed back, NTF zeros at the
        #      notched mode (docs/digital.md section 18): taps and the last two errors
        self.ns = None
        if (law == "corrected-notch" and getattr(gains, "dac_shaping", 0.0) != 0.0
                and self.amp[2] > 0.0):
            self.ns = (-2.0 * math.cos(2.0 * math.pi * notch_hz * Ts), 1.0)
        self.ns_e = [0.0, 0.0]

    def step(self, y, u_applied):
        m, Ts = self.m, self.Ts
        t = self.k * Ts
        y_raw = y
        v_lvl = 0.0
        if self.k > 0:                                         # (1)
            self.z[1] = bw_jump_closed_form(self.z[1], u_applied - self.u_applied, m)
            v_lvl = m.d_p * u_applied - self.z[1]
            self.u_applied = u_applied
            y_obs = 0.5 * (self.y_prev + y) if self.mid_y else self.y_prev   # (1y)
            self.z = self.Phi @ self.z + self.Gam @ np.array([u_applied, y_obs])
        if self.notch_ba is not None:                          # (1n)
            from scipy.signal import lfilter
            out, self.zi = lfilter(self.notch_ba[0], self.notch_ba[1], [y - self.z[0]],
                                   zi=self.zi)
            y = self.z[0] + float(out[0])
        w_dot = 0.0
        if self.dob and self.k > 0:                            # (1d)
            a, b_ts = self.pred[0][0, 0], self.pred[1][0, 0]
            w_new = self.w + self.dob * ((y - a * self.y_prev) / b_ts - v_lvl - self.w)
            w_dot, self.w = (w_new - self.w) / Ts, w_new
        self.y_prev = y
        h_pred, x_law, y_law, t_law = self.z[1], self.z[0], y, t
        if self.preview:                                       # (2p)
            x_p, h_p, lvl_prev = self.z[0], self.z[1], self.u_applied
            for c in self.line:
                lvl = amplifier_level(c, lvl_prev, *self.amp)
                h_p = bw_jump_closed_form(h_p, lvl - lvl_prev, m)
                x_p = self.pred[0][0, 0] * x_p + self.pred[1][0, 0] * (m.d_p * lvl - h_p)
                lvl_prev = lvl
            h_pred, x_law, y_law = h_p, x_p, y + (x_p - self.z[0])
            t_law = t + self.delay * Ts
            if self.notch_ba is not None:                      # (2h): h at the law's u
                h_pred = bw_jump_closed_form(h_p, self.u - lvl_prev, m)
        elif self.delay or self.notch_ba is not None:          # (2); (2h) without delay
            h_pred = bw_jump_closed_form(h_pred, self.u - self.u_applied, m)
        if self.h_sat > 0:
            h_pred = min(max(h_pred, -self.h_sat), self.h_sat)
        shift = (0.0, 0.0, 0.0)
        if self.im_w and self.im_rate > 0:                     # (3i)
            # c = sum p_j, c' = -sum w_j q_j, c'' = -sum w_j^2 p_j (before the update);
            # z_j <- exp(i w_j Ts) (z_j + 2 g Ts e), e = y_d(t_k) - y_k (the raw reading),
            # not advanced while the last command sat at a limit
            e = reference_signal(t, self.ref)[0] - y_raw
            gin = 0.0 if self.sat else 2.0 * self.im_rate * Ts * e
            shift = (sum(z.real for z in self.im_z),
                     -sum(w * z.imag for w, z in zip(self.im_w, self.im_z)),
                     -sum(w * w * z.real for w, z in zip(self.im_w, self.im_z)))
            self.im_z = [complex(math.cos(w * Ts), math.sin(w * Ts)) * (z + gin)
                         for w, z in zip(self.im_w, self.im_z)]
        xi_law = self.xi
        if self.dob:                                           # (3d): v_d - w, v_d_dot - w_dot
            xi_law = self.xi + self.w / (m.tau * self.g.kappa_I)
            shift = (shift[0], shift[1], shift[2] - w_dot / m.tau)
        if self.law.startswith("corrected"):                   # (3)
            u_dot, _ = corrected_law(t_law, y_law, x_law, h_pred, self.u, xi_law, self.g,
                                     self.ref, m, shift=shift)
        else:
            law = published_law if self.law == "published" else published_as_coded_law
            u_dot, _ = law(t, y, h_pred, self.u, self.gains, self.ref, m)
        u_law = u_dot
        u_dot = min(max(u_dot, -self.slew), self.slew)         # (4)
        u_new = min(max(self.u + Ts * u_dot, self.u_min), self.u_max)
        slewed = self.notch_ba is not None and u_dot != u_law   # (4s)
        if self.u_min < u_new < self.u_max and self.law.startswith("corrected") and not slewed:
            self.xi += Ts * (y_law - reference_signal(t_law, self.ref)[0] - shift[0])
        self.sat = not (self.u_min < u_new < self.u_max)
        u_cmd = u_new
        if self.midpoint:                                      # (4m)
            u_cmd = min(max(self.u + 0.5 * (u_new - self.u), self.u_min), self.u_max)
        if self.ns is not None:                                # (4q)
            v = u_cmd + self.ns[0] * self.ns_e[0] + self.ns[1] * self.ns_e[1]
            v = min(max(v, self.u_min), self.u_max)
            lvl = converter(v, self.u_min, self.u_max, self.amp[2])
            e = lvl - v if abs(lvl - v) <= 0.5 * self.amp[2] else 0.0
            self.ns_e = [e, self.ns_e[0]]
            u_cmd = lvl
        if self.delay:
            self.line = self.line[1:] + [u_cmd]
        self.u, self.u_dot, self.k = u_new, u_dot, self.k + 1
        return u_cmd


def internal_model_lines_of_sine(f_hz, f_min_hz=5.0, f_max_hz=20.0, f_alone_max_hz=60.0,
                                 most=8):
    """The internal model's lines (rad/s) for a one-sine reference of ``f_hz``, by the rule
    of docs/digital.md section 10: its harmonics within [5, 20] Hz, none for a fundamental
    below 5 Hz, a fundamental in (20, 60] Hz alone; at most 8."""
    if f_hz < f_min_hz * (1 - 1e-12):
        return ()
    if f_max_hz < f_hz <= f_alone_max_hz:
        return (2 * math.pi * f_hz,)
    return tuple(2 * math.pi * k * f_hz for k in range(1, most + 1)
                 if k * f_hz <= f_max_hz * (1 + 1e-12))


def notch_tustin(f_hz, zeta_zero, zeta_pole, Ts):
    """(b, a) of docs/baselines.md's notch ``(s^2 + 2 zeta_m w s + w^2) / (s^2 + 2 zeta_p w s
    + w^2)`` by Tustin prewarped at w: ``scipy.signal.bilinear`` at the rate ``fs`` for which
    ``2 fs tan(w Ts / 2) = w``."""
    from scipy.signal import bilinear
    w = 2.0 * math.pi * f_hz
    fs = w / (2.0 * math.tan(w * Ts / 2.0))
    return bilinear([1.0, 2.0 * zeta_zero * w, w * w], [1.0, 2.0 * zeta_pole * w, w * w], fs=fs)


class BaselineReference:
    """A baseline of docs/baselines.md section 1 (``pi``, ``pi-notch``, ``feedforward``,
    ``feedforward-pi``), one sample per ``step``.

    ``e = y_d(t_k) - y_m``; PI ``c = K_p e + K_i (xi + Ts e)``, its output through the notch
    (``scipy.signal.lfilter``) where the kind has one; ``pi``: ``u = c``; with the
    compensator (Rakotondrabe 2011) ``u`` solves ``d_p u - h_hat(u) = w``,
    ``w = y_d + tau y_d_dot`` at ``t_k + d Ts`` plus ``c``, with ``h_hat(u)`` the (1a) jump
    from the model's state across ``u - level`` (``scipy.optimize.brentq`` on the side of
    the move); u clipped to the rails; conditional integration (xi advances unless u sits
    at a rail and e pushes it further); the model's state follows the level the amplifier
    model (DAC, clip, slew) gives the command. With ``tuning.shaping_hz`` (4q) the command is
    the DAC code nearest ``u + c_1 e_1 + c_2 e_2`` (clipped), ``c_1 = -2 cos(w_m Ts)``,
    ``c_2 = 1``, ``e`` the code's last two rounding errors (0 where it exceeds q / 2), as
    :class:`CorrectedLawReference`'s.
    """

    def __init__(self, kind, tuning, model, Ts, delay, amplifier, ref, h_hat0, u0, notch_ba=None):
        self.kind, self.t_, self.m, self.Ts, self.delay, self.ref = kind, tuning, model, Ts, delay, ref
        self.use_pi = kind != "feedforward"
        self.use_ff = kind.startswith("feedforward")
        self.ba = notch_ba
        self.zi = np.zeros(2)
        self.xi, self.k = 0.0, 0
        self.h_ff, self.level, self.u = float(h_hat0), float(u0), float(u0)
        a = amplifier
        self.amp = (a.u_min, a.u_max, 0.0 if a.bits is None else (a.u_max - a.u_min) / 2 ** a.bits,
                    math.inf if a.slew_V_per_ms is None else 1e3 * a.slew_V_per_ms * Ts)
        self.u_dot = 0.0
        f_s = getattr(tuning, "shaping_hz", None)
        self.ns = ((-2.0 * math.cos(2.0 * math.pi * f_s * Ts), 1.0)
                   if f_s is not None and self.amp[2] > 0.0 else None)
        self.ns_e = [0.0, 0.0]

    def compensate(self, w):
        from scipy.optimize import brentq
        m = self.m
        r = w - (m.d_p * self.level - self.h_ff)
        if r == 0.0:
            return self.level
        g = lambda du: m.d_p * (self.level + du) - bw_jump_closed_form(self.h_ff, du, m) - w
        span = abs(r) / max(m.d_p - m.A_bw, 1e-3) + 1.0
        while g(math.copysign(span, r)) * r < 0:
            span *= 2.0
        du = brentq(g, 0.0, math.copysign(span, r), xtol=1e-15, rtol=4 * np.finfo(float).eps,
                    maxiter=200)
        return self.level + du

    def step(self, y, u_applied=None):
        from scipy.signal import lfilter
        Ts, m = self.Ts, self.m
        t = self.k * Ts
        y_d = reference_signal(t, self.ref)[0]
        e = y_d - y
        xi_new = self.xi + Ts * e
        c = 0.0
        if self.use_pi:
            c = self.t_.kp * e + self.t_.ki * xi_new
            if self.ba is not None:
                out, self.zi = lfilter(self.ba[0], self.ba[1], [c], zi=self.zi)
                c = float(out[0])
        if self.use_ff:
            r_p, r_p_dot, _ = reference_signal(t + self.delay * Ts, self.ref)
            w_ff = r_p + (m.tau * r_p_dot if self.t_.lead else 0.0)
            u = self.compensate(w_ff + c)
        else:
            u = c
        u_min, u_max, q, slew_step = self.amp
        sat = 1.0 if u >= u_max else (-1.0 if u <= u_min else 0.0)
        u = min(max(u, u_min), u_max)
        if self.use_pi and (not self.t_.anti_windup or sat == 0.0 or sat * e < 0.0):
            self.xi = xi_new
        if self.ns is not None:                                # (4q)
            v = min(max(u + self.ns[0] * self.ns_e[0] + self.ns[1] * self.ns_e[1], u_min), u_max)
            lvl = converter(v, u_min, u_max, q)
            self.ns_e = [lvl - v if abs(lvl - v) <= 0.5 * q else 0.0, self.ns_e[0]]
            u = lvl
        level = amplifier_level(u, self.level, u_min, u_max, q, slew_step)
        if self.use_ff:
            self.h_ff = bw_jump_closed_form(self.h_ff, level - self.level, m)
        self.level = level
        self.u_dot = (u - self.u) / Ts
        self.u, self.k = u, self.k + 1
        return u


def sampled_loop(stage, controller, noise, n):
    """The closed sampled-data loop (docs/digital.md section 1) over ``n`` samples:
    rows (t, y, y_m, u_cmd, level, u_dot) per sample, as the library's record."""
    rows = np.empty((n, 6))
    for k in range(n):
        y = stage.position()
        y_m = stage.measure(noise[k])
        u_cmd = controller.step(y_m, stage.level)
        level = stage.apply(u_cmd)
        rows[k] = (k * stage.Ts, y, y_m, u_cmd, level, controller.u_dot)
    return rows


def sensor_noise(sensor, n):
    """The sensor's noise sequence, µm: its documented seeded draw (``Sensor`` docstring,
    docs/digital.md section 1), ``numpy.random.default_rng(seed).standard_normal(n)`` times
    ``noise_um``."""
    if sensor.noise_um == 0.0:
        return np.zeros(n)
    return np.random.default_rng(sensor.seed).standard_normal(n) * sensor.noise_um


def limit_cycle_line(t, err, metrics_from=2.0, f_min=200.0, reference_hz=None):
    """(amplitude µm, frequency Hz) of the largest line of ``err`` above ``f_min``, as
    docs/digital.md section 6 defines it: Hann-windowed FFT (``numpy.hanning``) over the last
    2^n samples of ``t >= metrics_from``, the mean removed, scaled ``2 |X| / sum(w)`` so that
    a sine's amplitude is read back (no dither masked: the callers' runs have none above
    200 Hz). With ``reference_hz`` whose period is a whole number ``n`` of samples and at
    least two periods in the window: the last ``m`` whole periods instead, their periodic
    part removed by zeroing every ``m``-th bin of their rectangular DFT (the reference's
    harmonics and the mean) and transforming back: the same operation as the library's
    average period subtracted, by another path."""
    t = np.asarray(t)
    e = np.asarray(err)[t >= metrics_from - 1e-12]
    dt = t[1] - t[0]
    n = int(round(1.0 / (reference_hz * dt))) if reference_hz else 0
    if n >= 2 and abs(n * dt * reference_hz - 1.0) <= 1e-9 and e.size >= 2 * n:
        m = e.size // n
        X = np.fft.fft(e[e.size - m * n:])
        X[::m] = 0.0
        e = np.fft.ifft(X).real
    else:
        e = e[e.size - 2 ** int(math.log2(e.size)):]
    w = np.hanning(e.size)
    spec = 2.0 * np.abs(np.fft.rfft((e - e.mean()) * w)) / w.sum()
    f = np.fft.rfftfreq(e.size, dt)
    i = int(np.argmax(np.where(f >= f_min, spec, -1.0)))
    return float(spec[i]), float(f[i])


# --- the hand's approach and first contact (docs/hand.md sections 1 and 3.1) ---------------

def corrected_law_on(y, x_hat, h_hat, u, xi, x_d, x_d_dot, x_d_ddot, gains, model):
    """u_dot of the corrected law (C3)-(C5) of docs/corrected-law.md for a reference given by
    its value and two derivatives (the hand's generator), without dither or h_hat saturation
    (docs/hand.md section 3): the same equations as :func:`corrected_law`."""
    A, B = -1.0 / model.tau, 1.0 / model.tau
    x_tilde = y - x_d
    v_hat = model.d_p * u - h_hat
    y_dot_hat = A * y + B * v_hat
    v_d = (x_d_dot - A * y - gains.kappa_1 * x_tilde - gains.kappa_I * xi) / B       # (C3)
    v_d_dot = (x_d_ddot - A * y_dot_hat - gains.kappa_1 * (y_dot_hat - x_d_dot)
               - gains.kappa_I * x_tilde) / B
    r = v_d_dot + gains.theta ** 2 / B * (x_hat - y) - gains.lambda_ * (v_hat - v_d)  # (C4)
    b = model.d_p - model.A_bw + np.sign(r) * model.B_bw * h_hat + model.G_bw * abs(h_hat)
    return r / max(b, gains.b_min)                                                    # (C5)


HAND_ANGLES_DEG = (90.0, 210.0, 330.0)


def hand_approach_rhs(t, z, fingers, models, gains, gaps, k_ob, c_ob, s_a, c_s, v_a,
                      omega_v, noise):
    """dz/dt of the three-finger hand while every finger approaches (docs/hand.md 1.1-1.3,
    3.1), and the outputs (y_i, F_i). ``z`` = per finger [x, h, x_hat, h_hat, u, xi, r, r_dot,
    delta] (9 x 3), then the object's [p_x, p_y]. ``noise[i]``: the reading's noise, held.

        (1a)-(1b) each finger's stage (its free elongation x); (4) its observer on y
        q_i = x_i - g_i + p . e_i;  F_i = max(0, (q_i - delta_i) / s_a)        (H3)
        delta_i' = (F_i - k_ob delta_i) / c_ob                                (H4)
        y_i = x_i - s_a F_i + n_i                                             (H1)
        r'' = omega_v (v_a - r')                                              3.1
        the corrected law (C3)-(C5) on y_i tracking r_i
        p' = -sum_i F_i e_i / c_s   (the massless object, no friction)        (H6)
    """
    dz = np.zeros_like(z)
    fnet = np.zeros(2)
    ys, Fs = np.zeros(3), np.zeros(3)
    for i in range(3):
        o = 9 * i
        x, h, x_hat, h_hat, u, xi, r, r_dot, delta = z[o:o + 9]
        a = math.radians(HAND_ANGLES_DEG[i])
        e = np.array([math.cos(a), math.sin(a)])
        q = x - gaps[i] + z[27:29] @ e
        F = max(0.0, (q - delta) / s_a)
        y = x - s_a * F + noise[i]
        r_ddot = omega_v * (v_a - r_dot)
        u_dot = corrected_law_on(y, x_hat, h_hat, u, xi, r, r_dot, r_ddot, gains, models[i])
        dz[o:o + 2] = plant_rates(np.array([x, h]), u, u_dot, (0.0, 0.0), fingers[i])
        dz[o + 2:o + 4] = observer_rates(np.array([x_hat, h_hat]), y, u, u_dot, gains.theta,
                                         models[i])
        dz[o + 4], dz[o + 5], dz[o + 6], dz[o + 7] = u_dot, y - r, r_dot, r_ddot
        dz[o + 8] = (F - k_ob * delta) / c_ob
        fnet -= F * e
        ys[i], Fs[i] = y, F
    dz[27:29] = fnet / c_s
    return dz, ys, Fs


# --- the hand's whole grasp (docs/hand.md 1-3.5, 4) --------------------------------------
# Written from docs/hand.md's equations in plain Python floats (numpy only for the fit's
# 5 x 5 covariance); nothing of piezoloop's kernels. The per-step sequence, the contract the
# library's fixed-step loop keeps (docs/hand.md 3.2 "checked every step"): at t_k = k dt
#   (a) the outputs with the modes of the previous step (y_k carries the noise n_k, held);
#   (b) the discrete decisions on those outputs: the detector (D1)-(D2), (E1)-(E3), Holt's
#       trend, the debounce, the switch (3.2-3.3), the release's mode changes (3.4) and the
#       grasp's stiffness snapshots (K1);
#   (c) the outputs again with the new modes (what is recorded), then one Dormand-Prince
#       step of the continuous part with every decision frozen over the step.

HAND_FIT_PRIOR = (0.1, 25.0, 5.0, 5.0, 1.0)     # µm, docs/hand.md 3.2
HAND_FIT_GATE = 3.0                              # z above it does not update theta
HAND_CUSUM_KAPPA, HAND_CUSUM_LIMIT = 2.0, 10.0    # (E3)
HAND_SIGMA_FLOOR = 2e-3                          # µm, 3.2
HAND_BAND = 0.02                                 # the settling band, section 4


def quintic(s):
    """The quintic 0 -> 1 ramp 10 s^3 - 15 s^4 + 6 s^5 on [0, 1], clipped (3.3)."""
    s = min(max(s, 0.0), 1.0)
    return s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)


def deficit_phi(x_m, h_m, u, model):
    """The regressors (D1): (1, u/100, h_m/10, (u/100)(h_m/10), 1e-3 x_m_dot), x_m_dot from
    the model's (1b)."""
    x_m_dot = (model.d_p * u - h_m - x_m) / model.tau
    return np.array([1.0, u / 100.0, h_m / 10.0, u / 100.0 * h_m / 10.0, 1e-3 * x_m_dot])


def deficit_envelope_e1(u, h_m, x_m_dot_max, model, s):
    """E of (E1): s d_p u + max(0, H(u; (1+s) A_bw, (1-s) beta) - h_m) + s tau max|x_m_dot|,
    H(u; A, beta) = A / beta (1 - exp(-beta u)), beta = B_bw + G_bw (the rising branch)."""
    A_hi, b_lo = (1.0 + s) * model.A_bw, (1.0 - s) * (model.B_bw + model.G_bw)
    H = A_hi / b_lo * (1.0 - math.exp(-b_lo * u))
    return s * model.d_p * u + max(0.0, H - h_m) + s * model.tau * x_m_dot_max


class HandGraspReference:
    """The continuous grasp of docs/hand.md, every mode it documents:

        stages (1a)-(1b), observers (4), contact (H1), (H3)-(H4)
        the object (H5)-(H6): F_net = -sum_i F_i e_i + P e_P, dz(F) = F max(0, 1 - F_c / |F|);
          massless p' = dz(F_net) / c_s, or with a mass m v' = dz(F_net) - c_s v, p' = v
        the free-motion model copy (1a)-(1b) open loop from rest (section 2)
        approach generator 3.1; detector 3.2: (D1)-(D2) by recursive least squares from the
          prior, gate FIT_GATE; Holt's level and trend with gains (1 - rho^2, (1 - rho)^2),
          the double pole rho = exp(-dt / tau_b) of its error recursion; (E1)-(E3); debounce
        the switch 3.2-3.3 (jump = the deficit d at an (E3)-only detection, and so is the
          fit's innovation e then): the contact point g_hat = y (estimator ``stiffness``),
          y - e / (s_a_hat k_hat) (``calibrate="fit"``), y - jump / (s_a_hat k_hat)
          otherwise; x_free0 = y + jump, gamma = x_free0 / x_m where |x_m| > 1 µm with
          ``calibrate=True`` (clipped to [0.5, 2]), 1 otherwise; eta = r - g_hat (bumpless)
        force estimate section 2 (estimator ``observer``): F_hat = (x_free - y) / s_a_hat with
          x_free = x_free0 + gamma (x_m - x_m0), or with ``calibrate="fit"`` the model less
          the deficit fitted on the approach, x_free = x_m - phi(x_m, h_m, u) . theta;
          ``stiffness`` and ``both``: F_hat = k_hat (y - g_hat)
        force loop 3.3 and section 9: y_T = g_hat + eta + c . e_i,
          eta' = K_F (F_cmd - F_reg) / k_use + F_ff / k_hat,
          r'' = omega_f^2 (y_T - r) - 2 omega_f (r' - F_ff / k_hat); F_reg the finger's own
          F_hat, or the mean of the three while all hold (``force_regulation="grasp"``);
          k_use = k_hat, then k_est of (K1); with ``adapt_stiffness`` (estimator
          ``observer``) the stiffness the finger feels, F_hat / (y - g_hat), clipped to
          [k_use / 5, 5 k_use], where y - g_hat > 1 µm and F_hat > 0.2 mN
        the set-point 3.3-3.4, section 9: F_cmd = (F_touch + (F_d(t) - F_touch) up)(1 - down)
          with the quintic ramps ``up`` from t_all and ``down`` from release_s, its profile's
          own rate F_ff = F_d'(t) up (1 - down)
        centring 3.5: c' = omega_c (2/3) sum_i (F_hat_i m / F - m_i) e_i (m = sum m_i,
          F = sum F_hat_i, while all hold and F > 3 x 0.2 min F_d)
        release 3.4: F_cmd to 0, then retraction to 0 through the filter
        the corrected law (C3)-(C5) on y_i tracking (r, r', r'')
        ``sampled=True`` (3.6): the controller on y_k held over the step (quantised by
          adc_step_um), the stage on the law's rate u_dot_k held (one sample late with
          delay_samples = 1).
        the elastic contact, ``object_damping = 0`` (1.2): F_i = max(0, k_ob q_i /
          (1 + k_ob s_a)) (H3'), no indentation state
        tracking, ``grasp(reference=...)`` (its docstring): every finger's law tracks the
          sine x_d = offset + a sin(2 pi f t + phase) (``reference_signal``) instead of the
          generator; no detection, no grasp (the modes stay 0, the release's switch to 2
          changes nothing), the contact and the object still act
    ``settings`` and ``gains``: those of the ``HandResult`` to compare with; ``profile``:
    t -> (F_d, F_d') in mN, mN/s, the reference's own form of a signal ``force_mN`` (default
    the constant ``settings["force_mN"]``); ``push``: t -> P in mN along ``push_dir_deg``
    (default none); ``track``: the tracked sine (amplitude, frequency, offset, phase, as
    ``pl.Reference``), none for a grasp.
    """

    def __init__(self, settings, gains, profile=None, push=None, push_dir_deg=0.0,
                 track=None):
        s = settings
        ns = lambda d: type("P", (), dict(d))    # noqa: E731
        self.fingers = [ns(f) for f in s["fingers"]]
        self.models = [ns(f) for f in s["models"]]
        self.g = gains
        self.gaps = list(s["gaps_um"])
        self.k_ob, self.c_ob = s["object_stiffness_mN_per_um"], s["object_damping"]
        self.s_a = s["actuator_compliance_um_per_mN"]
        self.s_a_hat = s["assumed_compliance_um_per_mN"]
        self.k_hat, self.c_s = s["assumed_stiffness_mN_per_um"], s["support_damping"]
        self.mass, self.F_c = s["object_mass"], s["friction_mN"]
        self.v_a = list(s["approach_speed_um_per_s"])
        self.F_d, self.F_touch = s["force_mN"], s["touch_force_mN"]
        self.ramp, self.release = s["ramp_s"], s["release_s"]
        self.K_F, self.omega_c = s["force_gain"], s["centering_gain"]
        self.omega_v, self.omega_f = 300.0, 600.0
        self.dt, self.thresh, self.debounce = s["dt"], s["threshold_um"], s["debounce"]
        self.sigma = max(s["noise_um"], HAND_SIGMA_FLOOR)
        self.z_thresh, self.spread = s["detection_sigmas"], s["model_spread"]
        rho = math.exp(-self.dt / s["baseline_s"])
        self.holt = (1.0 - rho * rho, (1.0 - rho) ** 2)
        self.normalise = s["normalise_force_gain"]
        self.e = [(math.cos(math.radians(a)), math.sin(math.radians(a)))
                  for a in HAND_ANGLES_DEG]
        # the modes: estimator and calibration (section 2), regulation, set-point and push
        self.estimator = s["estimator"]
        assert self.estimator in ("observer", "stiffness", "both")
        self.fit = s["calibrate"] == "fit" and self.estimator == "observer"
        self.cal_min = 1.0 if s["calibrate"] is True else math.inf    # µm of approach
        self.adapt = s["adapt_stiffness"] and self.estimator == "observer"
        self.share = s["force_regulation"] == "grasp"
        assert (profile is not None) == bool(s["force_profile"])
        assert push is not None or s["push_mN"] == 0.0
        F_d = self.F_d
        self.profile = profile if profile is not None else (lambda t: (F_d, 0.0))
        self.push = push if push is not None else (lambda t: 0.0)
        a = math.radians(push_dir_deg)
        self.push_e = (math.cos(a), math.sin(a))
        # the centring loop's floor 3 x 0.2 F_d (3.5): with a profile, its smallest set-point
        self.F_min = s.get("force_min_mN", F_d)
        # 3.6: the controller on the sample y_k held over the step, the stage on the law's
        # rate held over the step (one sample late with delay_samples = 1), y_k quantised
        self.sampled, self.delay = s["sampled"], s["delay_samples"]
        self.q_y = s["adc_step_um"]
        self.hold = None
        self.d = [dict(mode=0, g_hat=0.0, t_det=math.nan, count=0, level=0.0, trend=0.0,
                       x_free0=0.0, x_m0=0.0, gamma=1.0, theta=np.zeros(5),
                       P=np.diag(np.square(HAND_FIT_PRIOR)), xd_max=0.0, cusum=0.0,
                       stat=0.0, e=0.0, by_fit=None) for _ in range(3)]
        self.t_all = math.inf
        self.k_est = 0.0
        self.snap = None
        self.felt = False       # adapt_stiffness has set the loop's gain
        self.track = track

    # z per finger [x, h, x_hat, h_hat, u, xi, r, r_dot, eta, x_m, h_m, delta], then
    # the object [p_x, p_y], the grip's translation [c_x, c_y], the object's velocity
    # [v_x, v_y] (with a mass)
    N = 42
    OBJECT = [11, 23, 35, 36, 37, 40, 41]     # [delta_0..2, p_x, p_y, v_x, v_y] in z

    def force_command(self, t):
        """(F_cmd, F_ff) of 3.3-3.4 and section 9, mN and mN/s."""
        F_d, F_d_dot = self.profile(t)
        up = quintic((t - self.t_all) / self.ramp) if t >= self.t_all else 0.0
        down = quintic((t - self.release) / self.ramp)
        return ((self.F_touch + (F_d - self.F_touch) * up) * (1.0 - down),
                F_d_dot * up * (1.0 - down))

    def contact(self, i, x, z):
        """F_i of (H3) for the free elongation ``x`` and the object in ``z``, mN."""
        o = 12 * i
        q = x - self.gaps[i] + z[36] * self.e[i][0] + z[37] * self.e[i][1]         # q_i
        return self.contact_law(q, z[o + 11])

    def contact_law(self, q, delta):
        """F of (H3) for the free overlap ``q`` and the indentation ``delta``, or of (H3')
        (the series springs) without object damping, mN."""
        if self.c_ob == 0.0:
            return max(0.0, self.k_ob * q / (1.0 + self.k_ob * self.s_a))          # (H3')
        return max(0.0, (q - delta) / self.s_a)                                     # (H3)

    def outputs(self, t, z, noise):
        """(y, F, F_hat, F_cmd) of docs/hand.md (H1), (H3) and section 2 at the current modes."""
        ys, Fs, Fh = [0.0] * 3, [0.0] * 3, [0.0] * 3
        for i in range(3):
            Fs[i] = self.contact(i, z[12 * i], z)                                  # (H3)
            ys[i] = z[12 * i] - self.s_a * Fs[i] + noise[i]                        # (H1)
            if self.q_y > 0.0:
                ys[i] = self.q_y * math.floor(ys[i] / self.q_y + 0.5)               # ADC, 3.6
            if self.hold is not None:
                ys[i] = self.hold[0][i]
            Fh[i] = self.estimate(i, ys[i], z)
        return ys, Fs, Fh, self.force_command(t)[0]

    def estimate(self, i, y, z):
        """F_hat of section 2 for finger ``i`` in contact (0 otherwise), mN; ``z`` holds its
        free-motion model (x_m, h_m) and voltage u."""
        d, o = self.d[i], 12 * i
        if d["mode"] != 1:
            return 0.0
        if self.estimator != "observer":
            return self.k_hat * (y - d["g_hat"])
        x_m = z[o + 9]
        if self.fit:
            x_free = x_m - deficit_phi(x_m, z[o + 10], z[o + 4], self.models[i]) @ d["theta"]
        else:
            x_free = d["x_free0"] + d["gamma"] * (x_m - d["x_m0"])
        return (x_free - y) / self.s_a_hat

    def all_in(self, t):
        return (self.t_all < math.inf and t < self.release + self.ramp
                and all(d["mode"] == 1 for d in self.d))

    def centring(self, ys, Fh, all_in):
        """(c_x', c_y') of 3.5, µm/s."""
        c_dot = [0.0, 0.0]
        if all_in and self.omega_c > 0.0:
            m = [ys[i] - self.d[i]["g_hat"] for i in range(3)]
            sum_m, sum_F = sum(m), sum(Fh)
            if sum_F > 3.0 * 0.2 * self.F_min and sum_m > 0.0:
                for i in range(3):
                    w = Fh[i] * sum_m / sum_F - m[i]
                    c_dot[0] += 2.0 / 3.0 * self.omega_c * w * self.e[i][0]
                    c_dot[1] += 2.0 / 3.0 * self.omega_c * w * self.e[i][1]
        return c_dot

    def generator(self, i, r, r_dot, eta, grip, y, F_hat, F_reg, F_cmd, F_ff):
        """(r'', eta') of finger ``i``'s reference generator (3.1, 3.3-3.4, section 9)."""
        d = self.d[i]
        if d["mode"] == 0:                                                          # 3.1
            return self.omega_v * (self.v_a[i] - r_dot), 0.0
        ff, eta_dot = 0.0, 0.0
        if d["mode"] == 1:                                                          # 3.3, 9
            y_T = d["g_hat"] + eta + grip[0] * self.e[i][0] + grip[1] * self.e[i][1]
            k_use = self.k_est if self.k_est > 0.0 else self.k_hat
            press = y - d["g_hat"]
            if self.adapt and press > 1.0 and F_hat > 0.2:                          # felt
                k_use = min(max(F_hat / press, 0.2 * k_use), 5.0 * k_use)
                self.felt = True
            ff = F_ff / self.k_hat
            eta_dot = self.K_F * (F_cmd - F_reg) / k_use + ff
        else:                                                                       # 3.4
            y_T = 0.0
        return self.omega_f ** 2 * (y_T - r) - 2.0 * self.omega_f * (r_dot - ff), eta_dot

    def object_rates(self, xs, w, t):
        """d/dt of ``w`` = [delta_0..2, p_x, p_y, v_x, v_y]: (H4) and (H5)-(H6), the free
        elongations ``xs`` given."""
        dw = np.zeros(7)
        P = self.push(t)
        fnet = [P * self.push_e[0], P * self.push_e[1]]                             # (H5)
        for i in range(3):
            q = xs[i] - self.gaps[i] + w[3] * self.e[i][0] + w[4] * self.e[i][1]
            F = self.contact_law(q, w[i])                                           # (H3)
            dw[i] = (F - self.k_ob * w[i]) / self.c_ob if self.c_ob > 0.0 else 0.0  # (H4)
            fnet[0] -= F * self.e[i][0]
            fnet[1] -= F * self.e[i][1]
        size = math.hypot(fnet[0], fnet[1])
        if self.F_c > 0.0:                                        # dz(F): sticks below F_c
            slide = max(0.0, 1.0 - self.F_c / size) if size > 0.0 else 0.0
            fnet = [slide * fnet[0], slide * fnet[1]]
        if self.mass > 0.0:                                                         # (H6)
            dw[3], dw[4] = w[5], w[6]
            dw[5] = (fnet[0] - self.c_s * w[5]) / self.mass
            dw[6] = (fnet[1] - self.c_s * w[6]) / self.mass
        else:
            dw[3], dw[4] = fnet[0] / self.c_s, fnet[1] / self.c_s
        return dw

    def rhs(self, t, z, noise):
        """dz/dt of the grasp with every discrete decision frozen."""
        ys, Fs, Fh, F_cmd = self.outputs(t, z, noise)
        F_ff = self.force_command(t)[1]
        dz = np.zeros(self.N)
        all_in = self.all_in(t)
        dz[38], dz[39] = self.centring(ys, Fh, all_in)                              # 3.5
        F_mean = sum(Fh) / 3.0
        self.u_dot_law = [0.0] * 3
        for i in range(3):
            o = 12 * i
            x, h, x_hat, h_hat, u, xi, r, r_dot, eta, x_m, h_m, delta = z[o:o + 12]
            y = ys[i]
            F_reg = F_mean if (self.share and all_in) else Fh[i]
            if self.track is None:
                r_ddot, eta_dot = self.generator(i, r, r_dot, eta, z[38:40], y, Fh[i], F_reg,
                                                 F_cmd, F_ff)
                x_d = (r, r_dot, r_ddot)
            else:                                    # tracking: the sine, r and eta rest
                x_d, r_dot, r_ddot, eta_dot = reference_signal(t, self.track), 0.0, 0.0, 0.0
            mdl, fg = self.models[i], self.fingers[i]
            u_dot = corrected_law_on(y, x_hat, h_hat, u, xi, *x_d, self.g, mdl)
            self.u_dot_law[i] = u_dot
            if self.hold is not None:
                u_dot = self.hold[1][i]
            dz[o + 1] = bouc_wen_f(h, u_dot, fg)                                    # (1a)
            dz[o] = (fg.d_p * u - h - x) / fg.tau                                   # (1b)
            inn = x_hat - y                                                          # (4)
            B = 1.0 / mdl.tau
            dz[o + 2] = (mdl.d_p * u - h_hat - x_hat) / mdl.tau - 2.0 * self.g.theta * inn
            dz[o + 3] = bouc_wen_f(h_hat, u_dot, mdl) + self.g.theta ** 2 / B * inn
            dz[o + 4], dz[o + 5], dz[o + 6], dz[o + 7], dz[o + 8] = (u_dot, y - x_d[0], r_dot,
                                                                     r_ddot, eta_dot)
            dz[o + 10] = bouc_wen_f(h_m, u_dot, mdl)                                # model copy
            dz[o + 9] = (mdl.d_p * u - h_m - x_m) / mdl.tau
        dz[self.OBJECT] = self.object_rates([z[0], z[12], z[24]], z[self.OBJECT], t)
        return dz

    def decide(self, t, z, noise, ys=None):
        """Step (b): the detector and switch (3.2-3.3), the release (3.4), (K1), on the
        readings ``ys`` (default: those of ``z``)."""
        if ys is None:
            ys = self.outputs(t, z, noise)[0]
        for i in range(3):
            o, d, mdl = 12 * i, self.d[i], self.models[i]
            x_hat, u, x_m, h_m = z[o + 2], z[o + 4], z[o + 9], z[o + 10]
            y = ys[i]
            if d["mode"] == 0 and self.track is None:
                dd = x_m - y                                                        # deficit
                phi = deficit_phi(x_m, h_m, u, mdl)
                e = dd - phi @ d["theta"]
                Pphi = d["P"] @ phi
                S = self.sigma ** 2 + phi @ Pphi
                stat = e / math.sqrt(S)                                             # (D2)
                d["stat"], d["e"] = stat, e
                if stat < HAND_FIT_GATE:                                            # Kalman / RLS
                    d["theta"] = d["theta"] + Pphi * e / S
                    d["P"] = d["P"] - np.outer(Pphi, Pphi) / S
                d["xd_max"] = max(d["xd_max"], abs((mdl.d_p * u - h_m - x_m) / mdl.tau))
                c = (dd - deficit_envelope_e1(u, h_m, d["xd_max"], mdl, self.spread)) \
                    / self.sigma                                                    # (E2)
                d["cusum"] = max(0.0, d["cusum"] + c - HAND_CUSUM_KAPPA)              # (E3)
                pred = d["level"] + d["trend"]                                      # Holt
                jump = (x_hat - y) - pred
                d["level"] = pred + self.holt[0] * jump
                d["trend"] += self.holt[1] * jump
                by_fit = jump > self.thresh and stat > self.z_thresh
                d["count"] = d["count"] + 1 if by_fit or d["cusum"] > HAND_CUSUM_LIMIT else 0
                if d["count"] >= self.debounce:
                    if not by_fit:
                        jump = d["e"] = dd
                    d["mode"], d["t_det"], d["by_fit"] = 1, t, bool(by_fit)
                    if self.estimator == "stiffness":
                        d["g_hat"] = y
                    else:
                        d["g_hat"] = y - (d["e"] if self.fit else jump) / (self.s_a_hat
                                                                           * self.k_hat)
                    z[o + 8] = z[o + 6] - d["g_hat"]                                 # bumpless
                    d["x_free0"], d["x_m0"] = y + jump, x_m
                    d["gamma"] = (min(max(d["x_free0"] / x_m, 0.5), 2.0)
                                  if abs(x_m) > self.cal_min else 1.0)
            if d["mode"] == 1 and t >= self.release + self.ramp:
                d["mode"] = 2
            if d["mode"] == 0 and t >= self.release:
                d["mode"] = 2
        if self.normalise and self.t_all < math.inf and self.k_est == 0.0:          # (K1)
            now = (sum(self.estimate(i, ys[i], z) for i in range(3)), sum(ys))
            if self.snap is None:
                self.snap = now
            elif t >= self.t_all + self.ramp:
                dF, dy = now[0] - self.snap[0], now[1] - self.snap[1]
                self.k_est = (min(max(dF / dy, 0.2 * self.k_hat), self.k_hat)
                              if dy > 0.0 and dF > 0.0 else self.k_hat)
        if (self.t_all == math.inf and self.track is None
                and all(d["mode"] != 0 for d in self.d)):
            self.t_all = t

    def run(self, noise, n_steps, tableau, substeps=1):
        """The grasp over ``n_steps`` steps (``noise[k]``: the readings' noise over step k,
        held; ``tableau``: the Runge-Kutta ``a, b, c``): the records per step, as
        ``HandResult`` names them, and the grip's translation ``grip``. ``substeps > 1``
        integrates the continuous part over each step in that many Runge-Kutta steps
        (the fine-step reference: the decisions stay per step, at the same rate)."""
        a, b, c = tableau
        z = np.zeros(self.N)
        u_dot_prev = [0.0] * 3
        rec = dict(t=[], y=[], force=[], force_hat=[], force_cmd=[], object_xy=[], mode=[],
                   grip=[], u=[])
        for k in range(n_steps + 1):
            t = k * self.dt
            self.hold = None
            self.decide(t, z, noise[k])
            ys, Fs, Fh, F_cmd = self.outputs(t, z, noise[k])
            if self.sampled:
                self.rhs(t, z, noise[k])                  # the law's rate on the sample
                rate = list(self.u_dot_law)
                if self.delay:
                    rate, u_dot_prev = u_dot_prev, rate
                self.hold = (ys, rate)
            rec["t"].append(t)
            rec["y"].append(ys)
            rec["force"].append(Fs)
            rec["force_hat"].append(Fh)
            rec["force_cmd"].append([F_cmd if d["mode"] == 1 else 0.0 for d in self.d])
            rec["object_xy"].append(z[36:38].copy())
            rec["grip"].append(z[38:40].copy())
            rec["mode"].append([d["mode"] for d in self.d])
            rec["u"].append(z[[4, 16, 28]].copy())
            h = self.dt / substeps
            for j in range(substeps if k < n_steps else 0):
                z = explicit_rk_step(lambda tt, zz: self.rhs(tt, zz, noise[k]), t + j * h, z,
                                     h, a, b, c)
        return {key: np.array(v) for key, v in rec.items()}


class HandDigitalLawReference(CorrectedLawReference):
    """:class:`CorrectedLawReference` (law "corrected") with the hand's reference generator
    handed in per sample (docs/hand.md 6.1 (3): the piece ``r + r' tau + r'' tau^2 / 2``,
    read at the sample, tau = 0): the same steps (1), (2), (4), the law (C3)-(C5) by
    :func:`corrected_law_on`."""

    def step_on(self, y, u_applied, r, r_dot, r_ddot):
        m, Ts = self.m, self.Ts
        if self.k > 0:                                         # (1)
            self.z[1] = bw_jump_closed_form(self.z[1], u_applied - self.u_applied, m)
            self.u_applied = u_applied
            self.z = self.Phi @ self.z + self.Gam @ np.array([u_applied, self.y_prev])
        self.y_prev = y
        h_pred = self.z[1]
        if self.delay:                                         # (2)
            h_pred = bw_jump_closed_form(h_pred, self.u - self.u_applied, m)
        if self.h_sat > 0:
            h_pred = min(max(h_pred, -self.h_sat), self.h_sat)
        # the dither (C7) is not modelled: its condition |2 B_bw h_hat| > 0.5 must not hold
        self.dither_could_act = self.dither_could_act or abs(2.0 * m.B_bw * h_pred) > 0.5
        u_dot = corrected_law_on(y, self.z[0], h_pred, self.u, self.xi, r, r_dot, r_ddot,
                                 self.g, m)                    # (3)
        u_dot = min(max(u_dot, -self.slew), self.slew)         # (4)
        u_new = min(max(self.u + Ts * u_dot, self.u_min), self.u_max)
        if self.u_min < u_new < self.u_max:
            self.xi += Ts * (y - r)
        if self.delay:
            self.line = self.line[1:] + [u_new]
        self.u, self.u_dot, self.k = u_new, u_dot, self.k + 1
        return u_new

    dither_could_act = False


class HandDigitalReference(HandGraspReference):
    """The grasp on the realistic digital condition (docs/hand.md 6.1), per sample t_k, with
    the modes of :class:`HandGraspReference` (its set-point, estimate, generator, centring
    and object, the same methods):

        (1) each finger's free elongation x_k from :class:`StageReference` (ZOH of (1b) with
            creep and modes, the (1a) jump, delay line, DAC, slew; with the amplifier's
            bandwidth :class:`LaggedStageReference`, the lag integrated in time), the
            contact (H3) on it, the ADC reading y_k = Q(x_k - s_a F + n_k)
        (2) the force estimate (the free-motion model and the level applied until t_k),
            the centring rate and the generator's (r'', eta') on y_k
        (3) the digital corrected law on y_k (:class:`HandDigitalLawReference`), the
            observer driven by the applied level; its residual x_hat - y_k
        (4) the decisions of 3.2-3.4 and (K1) on that residual (acting from t_{k+1}); at a
            detection the free-motion gain is refitted, gamma = sum y / sum x_m over the 10
            samples ending 5 before it (clipped to [0.5, 2]; with ``calibrate=True`` and
            |sum x_m| > 10 µm, 1 otherwise), x_free = gamma x_m
        (5) the command through the stage over the sample; the free-motion model follows the
            applied level: the (1a) jump, the ZOH of (1b) and the known creep
        (6) r, r', eta and the grip advance exactly for the r'' held over the sample
        (7) the indentations (H4) and the object (H5)-(H6) by RK4 in ``n_obj`` substeps,
            each finger's x linear between x_k and x_{k+1}, the push at each stage's time.
    """

    def __init__(self, settings, profile=None, push=None, push_dir_deg=0.0, n_obj=2):
        import types
        s = settings
        sens, amp = types.SimpleNamespace(**s["sensor"]), types.SimpleNamespace(**s["amplifier"])
        sens.range_um = tuple(sens.range_um) if sens.range_um is not None else None
        gains = types.SimpleNamespace(**s["gains"])
        super().__init__(s, gains, profile, push, push_dir_deg)
        lo, hi = sens.range_um if sens.range_um is not None else (0.0, math.inf)
        q = ((hi - lo) / 2 ** sens.bits
             if sens.bits is not None and sens.range_um is not None else 0.0)
        self.sigma = max(math.sqrt(sens.noise_um ** 2 + q * q / 12.0), HAND_SIGMA_FLOOR)
        self.n_obj = n_obj
        modes = [tuple(m) for m in s["modes"]]
        creep = [tuple(c) for c in s["creep"]]
        Ts, delay = s["sample_time"], s["delay_samples"]
        self.Ts = Ts
        Stage = StageReference if amp.bandwidth_hz is None else LaggedStageReference
        self.stages = [Stage(f, Ts, delay, amp, sens, modes, creep, 0.0, 0.0, 0.0)
                       for f in self.fingers]
        self.laws = [HandDigitalLawReference(m, gains, Ts, delay, amp, None, 0.0, 0.0, 0.0)
                     for m in self.models]
        self.free = []
        for m in self.models:
            F, G, c = stage_matrices(m, (), creep if s["model_creep"] else ())
            Phi, Gam = zoh_matrices(F, G, Ts)
            self.free.append((Phi, Gam[:, 0], c, np.zeros(F.shape[0])))

    def run_digital(self, noise, n):
        Ts = self.Ts
        z = np.zeros(self.N)          # the continuous layout, as the decisions read it
        rec = dict(t=[], y=[], force=[], force_hat=[], force_cmd=[], object_xy=[], mode=[])
        ring_y, ring_xm = [], []
        for k in range(n):
            t = k * Ts
            F_cmd, F_ff = self.force_command(t)
            x0, ys, Fs, Fh = [0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 3
            for i in range(3):                                                   # (1)
                x0[i] = self.stages[i].position()
                z[12 * i + 4] = self.stages[i].level          # applied over [t_{k-1}, t_k)
                Fs[i] = self.contact(i, x0[i], z)
                ys[i] = converter(x0[i] - self.s_a * Fs[i] + noise[k, i], *self.stages[i].adc)
                Fh[i] = self.estimate(i, ys[i], z)                               # (2)
            all_in = self.all_in(t)
            c_dot = self.centring(ys, Fh, all_in)                                # 3.5
            F_mean = sum(Fh) / 3.0
            r_ddot, eta_dot, levels, x1 = [0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0] * 3
            lvl_prev = [st.level for st in self.stages]
            u_cmds = [0.0] * 3
            for i in range(3):
                o = 12 * i
                r, r_dot = z[o + 6], z[o + 7]
                F_reg = F_mean if (self.share and all_in) else Fh[i]
                r_ddot[i], eta_dot[i] = self.generator(i, r, r_dot, z[o + 8], z[38:40], ys[i],
                                                       Fh[i], F_reg, F_cmd, F_ff)
                law = self.laws[i]                                               # (3)
                u_cmds[i] = law.step_on(ys[i], lvl_prev[i], r, r_dot, r_ddot[i])
                z[o + 2], z[o + 3] = law.z[0], law.z[1]
            rec["t"].append(t)
            rec["y"].append(ys)
            rec["force"].append(Fs)
            rec["force_hat"].append(Fh)
            rec["force_cmd"].append([F_cmd if d["mode"] == 1 else 0.0 for d in self.d])
            rec["object_xy"].append(z[36:38].copy())
            rec["mode"].append([d["mode"] for d in self.d])
            for i in range(3):
                levels[i] = self.stages[i].apply(u_cmds[i])                     # (5)
                x1[i] = self.stages[i].position()
            ring_y.append(ys)
            ring_xm.append([z[12 * i + 9] for i in range(3)])
            before = [d["mode"] for d in self.d]
            self.decide(t, z, None, ys=ys)                                       # (4)
            for i in range(3):
                o, d = 12 * i, self.d[i]
                if before[i] == 0 and d["mode"] == 1 and k >= 14:
                    sy = sum(ring_y[k - 5 - j][i] for j in range(10))
                    sx = sum(ring_xm[k - 5 - j][i] for j in range(10))
                    d["gamma"] = (min(max(sy / sx, 0.5), 2.0) if abs(sx) > 10.0 * self.cal_min
                                  else 1.0)
                    d["x_free0"], d["x_m0"] = 0.0, 0.0
                mdl = self.models[i]                                             # (5) model
                z[o + 10] = bw_jump_closed_form(z[o + 10], levels[i] - lvl_prev[i], mdl)
                Phi, gam, c, xm = self.free[i]
                xm[:] = Phi @ xm + gam * (mdl.d_p * levels[i] - z[o + 10])
                z[o + 9] = float(c @ xm)
                z[o + 6] += Ts * z[o + 7] + 0.5 * Ts * Ts * r_ddot[i]            # (6)
                z[o + 7] += Ts * r_ddot[i]
                z[o + 8] += Ts * eta_dot[i]
            z[38] += Ts * c_dot[0]
            z[39] += Ts * c_dot[1]
            w = z[self.OBJECT]                                                   # (7)
            h = Ts / self.n_obj
            for j in range(self.n_obj):
                xs = lambda f: [x0[i] + f * (x1[i] - x0[i]) for i in range(3)]  # noqa: E731
                ta = t + j * h
                k1 = self.object_rates(xs(j / self.n_obj), w, ta)
                k2 = self.object_rates(xs((j + 0.5) / self.n_obj), w + 0.5 * h * k1,
                                       ta + 0.5 * h)
                k3 = self.object_rates(xs((j + 0.5) / self.n_obj), w + 0.5 * h * k2,
                                       ta + 0.5 * h)
                k4 = self.object_rates(xs((j + 1.0) / self.n_obj), w + h * k3, ta + h)
                w = w + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            z[self.OBJECT] = w
        return {key: np.array(v) for key, v in rec.items()}


def grasp_metrics_reference(t, force, obj, t_det, t_all, F_d, ramp, release, window):
    """docs/hand.md section 4's metrics from the records: contact (first F > 0), detection
    delay, peak, force error (largest |F - F_d| / F_d from t_all + ramp + window to the
    release), settling (from t_all, the start of the ramp, to the last sample outside the
    2 % band before the release), object displacement (largest |p| until the release
    ramp ends)."""
    out = dict(contact_time_s=[], detection_delay_s=[], peak_force_mN=[],
               force_error_pct=[], settling_time_s=[])
    hold = (t >= t_all + ramp + window - 1e-12) & (t <= release + 1e-12)
    band = (t >= t_all - 1e-12) & (t <= release + 1e-12)
    for i in range(3):
        c = t[np.nonzero(force[:, i] > 0.0)[0][0]]
        out["contact_time_s"].append(c)
        out["detection_delay_s"].append(t_det[i] - c)
        out["peak_force_mN"].append(force[:, i].max())
        err = np.abs(force[:, i] - F_d) / F_d
        out["force_error_pct"].append(100.0 * err[hold].max())
        outside = t[band & (err > HAND_BAND)]
        out["settling_time_s"].append((outside[-1] if outside.size else t_all) - t_all)
    grasped = t <= release + ramp + 1e-12
    out["object_displacement_um"] = float(np.hypot(obj[grasped, 0], obj[grasped, 1]).max())
    out["contact_detected_s"] = list(t_det)
    out["grasp_start_s"] = t_all
    return out


# --- the hand's calibration (docs/hand.md section 10, hand.calibrate's Notes) --------------

def excitation_reference(duration, rate, u_max, u_min, f_min, f_max, n_freq):
    """(t, u) of piezoloop.excite's identification voltage, from its formula:
    u(t) = E(t) sum_j sin(2 pi f_j t) / S, E(t) = u_max (u_min / u_max)^(t / T), the f_j
    log-spaced from f_min to f_max, S the peak of the sum over the samples t_k = k / rate."""
    n = int(round(duration * rate)) + 1
    t = np.arange(n) / rate
    freqs = [f_min * (f_max / f_min) ** (j / (n_freq - 1)) for j in range(n_freq)] \
        if n_freq > 1 else [f_min]
    total = sum(np.sin(2.0 * math.pi * f * t) for f in freqs)
    return t, u_max * (u_min / u_max) ** (t / t[-1]) * total / np.abs(total).max()


def plants_response(t, u, plants, h0s=None, x0s=None, rtol=1e-12, atol=1e-12):
    """x (n_plants, n) of (1a)-(1b) from (x0, h0) (default rest) for the voltage ``u`` linear
    between the samples ``t``, every plant in one ``solve_ivp`` (DOP853): u_dot is constant
    on each interval, so each interval is integrated on its own (the kinks at the samples
    are the intervals' ends), in blocks of intervals with the state carried over."""
    m = len(plants)
    state = np.zeros(2 * m)
    if h0s is not None:
        state[1::2] = h0s
    if x0s is not None:
        state[0::2] = x0s
    out = np.empty((m, t.size))
    out[:, 0] = state[0::2]

    def rhs(tt, w, k, slope):
        dw = np.empty_like(w)
        uu = u[k] + slope * (tt - t[k])
        for j, p in enumerate(plants):
            x, h = w[2 * j], w[2 * j + 1]
            dw[2 * j] = (p.d_p * uu - h - x) / p.tau                              # (1b)
            dw[2 * j + 1] = bouc_wen_f(h, slope, p)                               # (1a)
        return dw

    for k in range(t.size - 1):
        slope = (u[k + 1] - u[k]) / (t[k + 1] - t[k])
        sol = solve_ivp(rhs, (t[k], t[k + 1]), state, method="DOP853", rtol=rtol, atol=atol,
                        args=(k, slope))
        state = sol.y[:, -1]
        out[:, k + 1] = state[0::2]
    return out


def spring_press_compliance(x, x_m, s_a, k_r, g_r, noise):
    """hand.calibrate's step (2) (docs/hand.md 10): the tip y = x - s_a F + n against a
    spring, F = max(0, k_r (x - g_r) / (1 + k_r s_a)) (H3'); the spring's force from the
    reading F_r = k_r (y - g_r); over the pressing samples (F_r > 0.2 max F_r) the least
    squares s_a_hat = sum (x_m - y) F_r / sum F_r^2 of (H1). Returns (s_a_hat, y)."""
    F = np.maximum(0.0, k_r * (x - g_r) / (1.0 + k_r * s_a))
    y = x - s_a * F + noise
    F_r = k_r * (y - g_r)
    use = F_r > 0.2 * F_r.max()
    return float(np.sum((x_m[use] - y[use]) * F_r[use]) / np.sum(F_r[use] ** 2)), y


# --- the generalized Bouc-Wen plant sampled (docs/models.md, "Generalized Bouc-Wen") ------

def gbw_jump_ode(h0, u0, u1, g, rtol=1e-13, atol=1e-15):
    """h after the voltage moves monotonically from ``u0`` to ``u1`` (V): (G1) integrated
    in u with ``solve_ivp`` (DOP853), ``dh/du = h_dot / u_dot`` of
    :func:`generalized_bouc_wen_f` at ``u_dot = sgn(u1 - u0)``. psi jumps where u or h
    passes 0: u = 0 is a break of the span, h = 0 an event, so each piece is smooth."""
    if u1 == u0:
        return h0
    s = 1.0 if u1 > u0 else -1.0

    def rhs(u, h):
        return [generalized_bouc_wen_f(h[0], u, s, g) / s]

    def zero(u, h):
        return h[0]
    zero.terminal = True
    ends = [0.0, u1] if (u0 < 0.0 < u1 or u1 < 0.0 < u0) else [u1]
    u, h = float(u0), float(h0)
    for end in ends:
        while True:
            sol = solve_ivp(rhs, (u, end), [h], method="DOP853", rtol=rtol, atol=atol,
                            events=zero if h != 0.0 else None)
            if sol.status == 1:             # reached h = 0: continue from exactly 0
                u, h = float(sol.t_events[0][0]), 0.0
                continue
            u, h = end, float(sol.y[0, -1])
            break
    return h


def gbw_staircase_ode(levels, Ts, u_init, g, x0, h0, ramp=1e-10, rtol=1e-12, atol=1e-13):
    """x and h of (G1)-(1b) in time at the end of each sample of the staircase ``levels``
    (V, held for ``Ts`` s, from ``u_init``): each step is a linear ramp of ``ramp`` s
    (u_dot = du / ramp), integrated in time with ``solve_ivp`` (h = 0 an event), then the
    level held (h constant, x relaxes). A ramp in place of the jump moves x by about
    ``ramp / (2 tau)`` of the step of v: 1e-7 of it at the defaults."""
    def rhs_ramp(t, w, ua, ud):
        u = ua + ud * t
        return [generalized_bouc_wen_f(w[0], u, ud, g), (g.d_p * u - w[0] - w[1]) / g.tau]

    def zero(t, w, ua, ud):
        return w[0]
    zero.terminal = True

    def rhs_hold(t, w, u):
        return [0.0, (g.d_p * u - w[0] - w[1]) / g.tau]

    h, x, u_prev = float(h0), float(x0), float(u_init)
    xs, hs = [], []
    for level in levels:
        ud = (level - u_prev) / ramp
        t = 0.0
        # psi jumps where u passes 0: a break of the ramp
        t_u0 = -u_prev / ud if ud != 0.0 and u_prev * level < 0.0 else None
        for end in ([t_u0, ramp] if t_u0 is not None else [ramp]):
            while ud != 0.0 and t < end:
                sol = solve_ivp(rhs_ramp, (t, end), [h, x], method="DOP853", rtol=rtol,
                                atol=atol, args=(u_prev, ud),
                                events=zero if h != 0.0 else None)
                if sol.status == 1:
                    t, h, x = float(sol.t_events[0][0]), 0.0, float(sol.y_events[0][0][1])
                    continue
                t, h, x = end, float(sol.y[0, -1]), float(sol.y[1, -1])
        sol = solve_ivp(rhs_hold, (ramp if ud != 0.0 else 0.0, Ts), [h, x], method="DOP853",
                        rtol=rtol, atol=atol, args=(level,))
        x = float(sol.y[1, -1])
        xs.append(x)
        hs.append(h)
        u_prev = level
    return np.array(xs), np.array(hs)


def gbw_lagged_staircase_ode(levels, Ts, u_init, g, wc, slew, x0, h0, rtol=1e-11,
                             atol=1e-12):
    """x and h of (G1)-(1b) at the end of each sample when the staircase ``levels`` drives a
    first-order amplifier ``u_a' = clip(wc (level - u_a), -slew, slew)`` (rad/s, V/s):
    ``[u_a, h, x]`` in time with ``solve_ivp``, h = 0 and u_a = 0 events (psi jumps there)."""
    def rhs(t, w, level):
        ud = min(max(wc * (level - w[0]), -slew), slew)
        return [ud, generalized_bouc_wen_f(w[1], w[0], ud, g), (g.d_p * w[0] - w[1] - w[2]) / g.tau]

    def h_zero(t, w, level):
        return w[1]
    h_zero.terminal = True

    def u_zero(t, w, level):
        return w[0]
    u_zero.terminal = True

    w = np.array([u_init, h0, x0], dtype=float)
    xs, hs = [], []
    for level in levels:
        t = 0.0
        while t < Ts:
            events = [e for e, v in ((h_zero, w[1]), (u_zero, w[0])) if v != 0.0]
            sol = solve_ivp(rhs, (t, Ts), w, method="DOP853", rtol=rtol, atol=atol,
                            args=(level,), events=events or None)
            if sol.status == 1:
                for e, te, ye in zip(events, sol.t_events, sol.y_events):
                    if te.size:
                        t, w = float(te[0]), ye[0].copy()
                        w[1 if e is h_zero else 0] = 0.0
                        break
                continue
            t, w = Ts, sol.y[:, -1].copy()
        xs.append(w[2])
        hs.append(w[1])
    return np.array(xs), np.array(hs)


# --- the amplifier's bandwidth in the sampled loop (docs/digital.md section 1, step 3) -----
# Written from docs/digital.md section 1 and the ``Amplifier`` Notes: the command through
# the delay line, the DAC and the slew-limited staircase as without a bandwidth; with
# ``bandwidth_hz`` the output u_a is the first-order lag of that staircase, its rate clamped:
#   u_a' = clip(w_c (level - u_a), -slew, slew),  w_c = 2 pi bandwidth_hz
# and the stage (1a) + the linear part of section 1 is driven by u_a:
#   h' = f(h, u_a')  (eq. (1a)),   s' = F s + G (d_p u_a - h)   (:func:`stage_matrices`)
# all in time by solve_ivp, nothing in closed form.

def amplifier_lag_rate(u_a, level, wc, slew):
    """u_a' of the amplifier's first-order lag, its rate clamped to ``slew`` (V/s)."""
    return min(max(wc * (level - u_a), -slew), slew)


class LaggedStageReference(StageReference):
    """:class:`StageReference` with the amplifier's bandwidth: over each sample
    ``[u_a, h, s]`` of ``u_a' = clip(w_c (level - u_a), -slew, slew)``, (1a) with
    ``u_dot = u_a'`` and the linear stage on ``v = d_p u_a - h``, integrated by
    ``solve_ivp`` (DOP853, ``rtol``) in time. Two kinks are events at which the
    integration restarts, so each piece is smooth: ``h = 0`` (``|h|`` in (1a)) and the
    knee ``|level - u_a| = slew / w_c`` (the clamp). ``level`` is the staircase
    (DAC, clip, slew steps) as without a bandwidth; the amplifier starts at the initial
    voltage. :meth:`apply` returns that level (what the controller's model is told).

    ``disturbance`` (a ``Disturbance``-like, offset + sine per part): ``delta_h(t)`` added to
    (1a) and ``delta_x(t)`` to (1b) in the same integration. Without a bandwidth
    (``bandwidth_hz`` None) the output is the staircase: (1a) across its step by
    :func:`bw_jump_ode`, then the sample integrated with ``u_a`` held (the reference of the
    disturbances' substep path, docs/digital.md section 1)."""

    def __init__(self, p, Ts, delay, amplifier, sensor, modes, creep, x0, h0, u0,
                 rtol=1e-12, atol=1e-13, disturbance=None):
        super().__init__(p, Ts, delay, amplifier, sensor, modes, creep, x0, h0, u0)
        bw = amplifier.bandwidth_hz
        self.wc = math.inf if bw is None else 2.0 * math.pi * bw
        self.slew = (math.inf if amplifier.slew_V_per_ms is None
                     else 1e3 * amplifier.slew_V_per_ms)
        self.u_a = float(u0)
        self.rtol, self.atol = rtol, atol
        self.dist, self.k = disturbance, 0

    def rates(self, t, w, level):
        ud = 0.0 if self.wc == math.inf else amplifier_lag_rate(w[0], level, self.wc, self.slew)
        v = self.p.d_p * w[0] - w[1]
        dw = np.concatenate([[ud, bouc_wen_f(w[1], ud, self.p)], self.F @ w[2:] + self.G * v])
        if self.dist is not None:                       # delta_x into (1b), delta_h into (1a)
            d_x, d_h = disturbance_signal(self.k * self.Ts + t, self.dist)
            dw[1] += d_h
            dw[2] += d_x
        return dw

    def apply(self, u_cmd):
        level = self.amplified(u_cmd)
        if self.wc == math.inf:          # no bandwidth: the staircase, (1a) across its step
            self.h = bw_jump_ode(self.h, level - self.u_a, self.p)
            self.u_a = level
        self.level = level
        knee = self.slew / self.wc

        def h_zero(t, w, lv):
            return w[1]
        h_zero.terminal = True

        def at_knee(t, w, lv):
            return abs(lv - w[0]) - knee
        at_knee.terminal = True

        w = np.concatenate([[self.u_a, self.h], self.s])
        t = 0.0
        # within a sample |level - u_a| only falls and h crosses 0 at most once, so each
        # event is watched until it has fired once
        watch_h = w[1] != 0.0
        watch_knee = math.isfinite(knee) and abs(level - w[0]) > knee
        while t < self.Ts:
            events = [e for e, on in ((h_zero, watch_h), (at_knee, watch_knee)) if on]
            sol = solve_ivp(self.rates, (t, self.Ts), w, method="DOP853", rtol=self.rtol,
                            atol=self.atol, args=(level,), events=events or None)
            if sol.status == 1:
                for e, te, ye in zip(events, sol.t_events, sol.y_events):
                    if te.size:
                        t, w = float(te[0]), ye[0].copy()
                        if e is h_zero:
                            w[1], watch_h = 0.0, False
                        else:                      # exactly on the knee
                            w[0] = level - math.copysign(knee, level - w[0])
                            watch_knee = False
                        break
                continue
            t, w = self.Ts, sol.y[:, -1].copy()
        self.u_a, self.h, self.s = float(w[0]), float(w[1]), w[2:].copy()
        self.k += 1
        return level


# --- the hand's set-point profiles and pushes (docs/hand.md 3.3, 9) ----------------------
# The reference's own forms of the signals given to the library as force_mN and push_mN
# (HandGraspReference's ``profile`` and ``push``).

def quintic_rate(s):
    """d/ds of :func:`quintic` (0 outside [0, 1])."""
    if s <= 0.0 or s >= 1.0:
        return 0.0
    return 30.0 * s * s * (1.0 - s) ** 2


def quintic_steps(times, levels, rise_time, initial=0.0):
    """(v(t), v'(t)) of a staircase of quintic ramps, the ``signals.Steps`` of its docstring:
    ``initial`` before ``times[0]``, from ``times[i]`` a ramp ``L_prev + (L_i - L_prev)
    s((t - times[i]) / rise_time)`` with ``s`` the quintic of :func:`quintic`."""
    def value(t):
        v, dv, prev = initial, 0.0, initial
        for t_i, L in zip(times, levels):
            if t >= t_i:
                s = (t - t_i) / rise_time
                v = prev + (L - prev) * quintic(s)
                dv = (L - prev) * quintic_rate(s) / rise_time
            prev = L
        return v, dv
    return value


# The modes are the grasp references' own (HandGraspReference, HandDigitalReference); the
# names the mode tests and benchmarks/reference_gaps.py know them by:
HandModesReference = HandGraspReference
HandDigitalModesReference = HandDigitalReference


def push_metrics_reference(t, force, force_cmd, push_xy, t_all, ramp, release, window,
                           profile=False, F_d=None):
    """docs/hand.md section 9's scores from the records: the share (P1) each finger must
    carry, ``F_req_i = F_ref + (2/3) P . e_i``; ``push_force_error_pct`` (per finger, the
    largest ``|F_i - F_req_i| / F_req_i`` over the hold while the push acts and for
    ``window`` after), ``push_required_change_pct`` (the largest ``(2/3) |P . e_i| /
    F_ref`` there), ``squeeze_force_error_pct`` (the mean of the three forces against the
    mean set-point over the whole hold) and ``force_error_pct`` (each finger against its
    set-point over the hold outside the push's window). ``F_ref`` is the set-point given
    (``F_d``), or with ``profile`` the recorded command. ``push_xy``: (n, 2), mN."""
    e = np.array([[math.cos(math.radians(a)), math.sin(math.radians(a))]
                  for a in HAND_ANGLES_DEG])
    P_e = push_xy @ e.T
    hold = (t >= t_all + ramp + window - 1e-12) & (t <= release + 1e-12)
    acting = np.hypot(push_xy[:, 0], push_xy[:, 1]) > 1e-12
    pushed = np.zeros(t.size, dtype=bool)
    for k in np.nonzero(acting)[0]:
        pushed |= (t >= t[k]) & (t <= t[k] + window + 1e-12)
    F_ref = force_cmd if profile else np.full(force.shape, F_d)
    out = dict(force_error_pct=[], push_force_error_pct=[])
    need = 0.0
    F_ref = np.where(F_ref > 0.0, F_ref, np.nan)        # a profile's command: 0 off contact
    for i in range(3):
        err = np.abs(force[:, i] - F_ref[:, i]) / F_ref[:, i]
        out["force_error_pct"].append(100.0 * err[hold & ~pushed].max())
        if (hold & pushed).any():
            req = F_ref[:, i] + 2.0 / 3.0 * P_e[:, i]
            out["push_force_error_pct"].append(
                100.0 * (np.abs(force[:, i] - req) / req)[hold & pushed].max())
            need = max(need, 100.0 * np.abs(2.0 / 3.0 * P_e[:, i] / F_ref[:, i])[hold & pushed].max())
    out["push_required_change_pct"] = need if (hold & pushed).any() else None
    mean_ref = F_ref[hold].mean(axis=1)
    out["squeeze_force_error_pct"] = 100.0 * np.max(np.abs(force[hold].mean(axis=1) - mean_ref)
                                                    / mean_ref)
    return out
