"""An independent simulator of a whole piezo stage, written from the equations.

Nothing here imports piezoloop's plant code: it is the reference the stage
identification is tested against (issue 19). The stage:

    h_dot   = A_bw u_dot - B_bw |u_dot| h - G_bw u_dot |h|     paper eq. (1a)  (Bouc-Wen)
      or  h_dot = u_dot (A_bw - |h| psi),                         (G1), generalized, n = 1
          psi = B_bw sgn(u_dot h) + G_bw + b_2 sgn(u u_dot) + b_3 sgn(u h)
                + b_4 sgn(u_dot) + b_5 sgn(h) + b_6 sgn(u)
    v       = d_p u - h                                         paper eq. (1b)'s input
      or  v = sum_i w_i p_i,  p_i = play_{r_i}(u)               (Prandtl-Ishlinskii)
    x_dot   = (-x + v) / tau                                    eq. (1b)
    c_i_dot = (g_i v - c_i) / T_i                               creep, first-order terms
    w       = x + sum_i c_i
    q_j_ddot = w_j^2 (in_j - q_j) - 2 zeta_j w_j q_j_dot        modes in series,
               in_1 = w, in_{j+1} = q_j                         unit DC gain each
    y       = q_last + y_offset + noise, then a 16-bit ADC (clipped to its range)

The input is linear between samples (a DAC's 16-bit codes, recorded as played), or with
``hold="zoh"`` a staircase: the level ``u[k]`` over ``[t_k, t_{k+1})``, reached by a jump at
``t_k`` (the hysteresis integrated in ``u`` across it), ``y[k]`` read at ``t_k`` before the
jump acts on the linear part (a DAC without interpolation, sampled on its own clock edge).
Integration: the hysteresis first, on a grid of ``2 S`` points per sample
interval (RK4 in ``u`` for both Bouc-Wen forms, which are rate independent; the exact play
for PI), then classical RK4 in time with ``S`` steps per sample on the linear
part, ``v`` read at the grid's nodes and midpoints. Units: µm, V, s.
"""

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _psi(u, s, h, B_bw, G_bw, b):
    su = 1.0 if u > 0 else (-1.0 if u < 0 else 0.0)
    sh = 1.0 if h > 0 else (-1.0 if h < 0 else 0.0)
    return (B_bw * s * sh + G_bw + b[0] * su * s + b[1] * su * sh + b[2] * s + b[3] * sh
            + b[4] * su)


@njit(cache=True)
def _generalized_fine(u, S, A_bw, B_bw, G_bw, b):
    """(G1) with n = 1 as dh/du = A_bw - |h| psi(u, sgn(du), h): RK4 in u, 2 S steps a sample."""
    n = u.shape[0]
    m = 2 * S
    h_out = np.empty((n - 1) * m + 1)
    h = 0.0
    h_out[0] = 0.0
    for k in range(n - 1):
        du = (u[k + 1] - u[k]) / m
        s = 1.0 if du > 0 else (-1.0 if du < 0 else 0.0)
        for i in range(m):
            ua = u[k] + i * du
            k1 = du * (A_bw - abs(h) * _psi(ua, s, h, B_bw, G_bw, b))
            h2 = h + 0.5 * k1
            k2 = du * (A_bw - abs(h2) * _psi(ua + 0.5 * du, s, h2, B_bw, G_bw, b))
            h3 = h + 0.5 * k2
            k3 = du * (A_bw - abs(h3) * _psi(ua + 0.5 * du, s, h3, B_bw, G_bw, b))
            h4 = h + k3
            k4 = du * (A_bw - abs(h4) * _psi(ua + du, s, h4, B_bw, G_bw, b))
            h = h + (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
            h_out[k * m + i + 1] = h
    return h_out


def _bouc_wen_fine(u, S, A_bw, B_bw, G_bw):
    """(1a), dh = du (A_bw - B_bw sgn(du) h - G_bw |h|): (G1) with every beta 0."""
    return _generalized_fine(u, S, A_bw, B_bw, G_bw, np.zeros(5))


@njit(cache=True)
def _linear_rhs(z, vv, tau, g, T, w, zeta, d):
    """The rates of :func:`_linear_rk4`'s state into ``d``."""
    M = g.shape[0]
    d[0] = (-z[0] + vv) / tau
    ww = z[0]
    for i in range(M):
        d[1 + i] = (g[i] * vv - z[1 + i]) / T[i]
        ww += z[1 + i]
    inp = ww
    for j in range(w.shape[0]):
        p = 1 + M + 2 * j
        d[p] = z[p + 1]
        d[p + 1] = w[j] * w[j] * (inp - z[p]) - 2.0 * zeta[j] * w[j] * z[p + 1]
        inp = z[p]


@njit(cache=True)
def _linear_rk4(v, dt, S, tau, g, T, f, zeta, held):
    """RK4 of the state [x, c_1..c_M, q_1, qd_1, ..., q_N, qd_N] driven by v (fine grid);
    ``held``: v holds one value per sample interval, v[k] over [t_k, t_{k+1})."""
    M = g.shape[0]
    N = f.shape[0]
    n = 1 + M + 2 * N
    h = dt / S
    n_out = v.shape[0] if held else (v.shape[0] - 1) // (2 * S) + 1
    out = np.empty(n_out)
    z = np.zeros(n)
    out[0] = 0.0
    w = 2.0 * math.pi * f
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    zt = np.empty(n)
    # one stage at a time, written out (a closure called four times is typed four times)
    idx = 0
    for k in range(n_out - 1):
        for s in range(S):
            if held:
                va = vm = vb = v[k]
            else:
                va, vm, vb = v[idx], v[idx + 1], v[idx + 2]
            _linear_rhs(z, va, tau, g, T, w, zeta, k1)
            for i in range(n):
                zt[i] = z[i] + 0.5 * h * k1[i]
            _linear_rhs(zt, vm, tau, g, T, w, zeta, k2)
            for i in range(n):
                zt[i] = z[i] + 0.5 * h * k2[i]
            _linear_rhs(zt, vm, tau, g, T, w, zeta, k3)
            for i in range(n):
                zt[i] = z[i] + h * k3[i]
            _linear_rhs(zt, vb, tau, g, T, w, zeta, k4)
            for i in range(n):
                z[i] = z[i] + h * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) / 6.0
            idx += 2
        out[k + 1] = z[1 + M + 2 * (N - 1)] if N > 0 else _w(z, M)
    return out


@njit(cache=True)
def _w(z, M):
    ww = z[0]
    for i in range(M):
        ww += z[1 + i]
    return ww


def _play_fine(u_fine, r):
    p = np.zeros(r.size)
    out = np.empty((u_fine.size, r.size))
    for k, uk in enumerate(u_fine):
        p = np.maximum(uk - r, np.minimum(uk + r, p))
        out[k] = p
    return out


def quantize(x, bits, lo, hi):
    """An ideal converter of ``bits`` over [lo, hi]: rounded to its codes, clipped to the range."""
    lsb = (hi - lo) / (2 ** bits - 1)
    return lo + np.clip(np.round((x - lo) / lsb), 0, 2 ** bits - 1) * lsb


def stage_response(t, u, *, hysteresis, tau, modes=(), creep=(), y_offset=0.0, noise_um=0.0,
                   seed=None, adc_bits=16, adc_range=(-100.0, 100.0), substeps=16,
                   hold="linear"):
    """Position record y (µm) of the stage above at the uniform times ``t`` (s).

    ``hysteresis``: ``("bouc-wen", d_p, A_bw, B_bw, G_bw)``,
    ``("generalized-bouc-wen", d_p, A_bw, B_bw, G_bw, beta_2, ..., beta_6)`` or
    ``("prandtl-ishlinskii", thresholds, weights)``; ``modes`` (f_hz, zeta)
    pairs; ``creep`` (gain, time_constant_s) pairs. ``adc_bits=None`` skips
    the converter. The noise is Gaussian, ``noise_um`` RMS, from ``seed``. ``hold``:
    ``"linear"`` or ``"zoh"`` (see the module docstring).
    """
    t = np.asarray(t, float)
    u = np.asarray(u, float)
    dt = t[1] - t[0]
    S = substeps
    m = 2 * S
    u_fine = np.interp(np.linspace(t[0], t[-1], (t.size - 1) * m + 1), t, u)
    if hysteresis[0] == "bouc-wen":
        _, d_p, A_bw, B_bw, G_bw = hysteresis
        h = _bouc_wen_fine(u, S, A_bw, B_bw, G_bw)
        v = d_p * u_fine - h
    elif hysteresis[0] == "generalized-bouc-wen":
        _, d_p, A_bw, B_bw, G_bw, *betas = hysteresis
        h = _generalized_fine(u, S, A_bw, B_bw, G_bw, np.array(betas, float))
        v = d_p * u_fine - h
    else:
        _, r, wts = hysteresis
        v = _play_fine(u_fine, np.asarray(r, float)) @ np.asarray(wts, float)
    g = np.array([c[0] for c in creep], float)
    T = np.array([c[1] for c in creep], float)
    f = np.array([md[0] for md in modes], float)
    z = np.array([md[1] for md in modes], float)
    held = hold == "zoh"
    if held:
        # the level of interval k is v at its start node, after the jump to u[k]
        v = np.ascontiguousarray(v[::m])
    y = _linear_rk4(v, dt, S, tau, g, T, f, z, held) + y_offset
    if noise_um:
        y = y + np.random.default_rng(seed).normal(0.0, noise_um, y.size)
    if adc_bits:
        y = quantize(y, adc_bits, *adc_range)
    return y
