"""Compiled kernels of the baseline controllers in the sampled-data loop.

One step function, :func:`baseline_step`, covers the four baselines of
``docs/baselines.md`` by the flags of its pack:

* ``pi``            PI on the measured position (anti-windup), ``u = c``;
* ``pi-notch``      the same, its output through a notch at the first mode;
* ``feedforward``   the inverse-multiplicative Bouc-Wen compensator, open loop;
* ``feedforward-pi`` the compensator with a PI (and notch) around the linearised plant.

Notation (Flores & Rakotondrabe 2021, eq. (1); Rakotondrabe 2011)::

    v = d_p u - h,  dh/du = A_bw - B_bw sgn(du) h - G_bw |h|    (1a)
    compensator:    u = (w + h_hat(u)) / d_p                     (Rakotondrabe 2011, eq. (9))
    PI:             c_k = K_p e_k + K_i xi_k,  xi_k = xi_{k-1} + Ts e_k,  e = y_d - y_m
    notch:          biquad (b_0, b_1, b_2; a_1, a_2), direct form II transposed

The compensator's equation is implicit in ``u`` (``h_hat`` depends on the
voltage it produces). In the sampled loop ``h_hat`` follows the staircase of
the compensator's own (modelled) output exactly (``bw_jump``), so the step
solves ``d_p u - bw_jump(h_hat, u - u_prev) = w`` for ``u`` (Newton on the
side of the move, which is known: ``v`` is increasing in ``u`` where the
branch slope ``dv/du`` is positive). With the true plant equal to the model,
``v = w`` at every sample: the plant left is the linear stage.

The sampled-data loop runs this step through the one driver of every controller kind,
``_sampled_kernels.sample_loop`` (entry ``simulate_baseline``): the same plant blocks, in
the same order, the same record columns (``R_X_HAT`` holds ``w``, ``R_H_HAT`` the
compensator's ``h_hat``, ``R_XI`` the PI integral, ``R_H_D`` the PI output ``c``).
Units: µm, V, s.

References
----------
M. Rakotondrabe, "Bouc-Wen modeling and inverse multiplicative structure to
compensate hysteresis nonlinearity in piezoelectric actuators", IEEE Trans.
Autom. Sci. Eng. 8(2), 428-431, 2011.
"""

import math

from numba import njit

from ._digital_kernels import (MODEL_SERIES_SHORT, NS_MAX, SIG_SINES, _F2, _F3, _F4, _F5,  # noqa: F401
                               bw_jump, dac_shape, model_jump, model_level, signal_eval,
                               sine_phase)
from ._kernels import INLINE, JIT, sgn

# --- baseline controller pack ----------------------------------------------------------
BP_USE_FF, BP_USE_PI, BP_USE_NOTCH, BP_ANTI_WINDUP = 0, 1, 2, 3   # flags (0/1)
BP_D_P, BP_A_BW, BP_B_BW, BP_G_BW, BP_TAU = 4, 5, 6, 7, 8        # the compensator's model
BP_KP, BP_KI = 9, 10          # V/µm and V/(µm s) (pi); µm/µm and 1/s (feedforward-pi)
BP_NB0, BP_NB1, BP_NB2, BP_NA1, BP_NA2 = 11, 12, 13, 14, 15       # notch biquad
BP_TS, BP_DELAY, BP_LEAD = 16, 17, 18    # Ts (s), delay (samples), 1: w = y_d + tau y_d_dot
BP_U_MIN, BP_U_MAX, BP_DAC_Q, BP_STEP_CLAMP = 19, 20, 21, 22      # amplifier model (V)
BP_Y_MIN, BP_Y_MAX = 23, 24  # a measurement outside [y_min, y_max] (µm) is a fault
BP_ROT, BP_ROT_C, BP_ROT_S = 25, 26, 27   # 1: one sine reference, its phase by a rotation of
#                                            (cos, sin)(w Ts) a sample (_digital_kernels (3r))
BP_ROT_PC, BP_ROT_PS = 28, 29   # with the feedforward: (cos, sin)(w delay Ts), its preview
BP_NS_ON, BP_NS = 30, 31     # (4q) 1: the command requantised with its DAC error fed back
#                              (_digital_kernels.dac_shape); NS_MAX slots: its taps c_1, c_2
BP_REF = BP_NS + NS_MAX      # the reference's signal pack follows
N_BP_FIXED = BP_REF

# --- baseline controller state ---------------------------------------------------------
BS_K, BS_XI, BS_H_FF, BS_LEVEL, BS_N1, BS_N2 = 0, 1, 2, 3, 4, 5
BS_Y_D, BS_W, BS_C, BS_U, BS_U_DOT, BS_SAT = 6, 7, 8, 9, 10, 11
BS_FAULTS = 12               # samples not used (see _baseline_step)
BS_SIN, BS_COS, BS_ROT_K, BS_ROT_LEFT = 13, 14, 15, 16   # the rotation (1r), as CS_SIN ...
BS_NS = 17                   # (4q): NS_MAX slots, the last two DAC errors, newest first
N_BS = BS_NS + NS_MAX

NEWTON_ITERATIONS = 30
NEWTON_TOL_UM = 1e-12
NEWTON_STOP_DU = 2.0 ** -20
"""Largest Newton step (V) after which :func:`compensate` stops on the bound of its residual
instead of evaluating it (for the sets of Table I h then moves by less than 1e-5 µm over it)."""


@njit(**INLINE)
def directed_jump(h, du, s, A_bw, B_bw, G_bw):
    """:func:`model_jump` of ``h`` by ``du`` (V) where the move's direction ``s`` (+-1) is
    known beforehand, with the series summed in ``du``: within rounding of model_jump (a
    few ulps of the move), its bits off the short path.

    Notes
    -----
    For ``du s >= 0`` in one region (``sigma = sgn(h) != 0``, no crossing of h = 0) and
    ``|x| <= 2^-10`` (``x = kappa du``, ``kappa = s k``, ``k = B_bw + s sigma G_bw``) the
    move is ``h + D du phi(x)`` with ``D = A_bw - kappa h`` and ``phi(x) = (1 - e^(-x))/x``
    to x^4 as model_jump sums it (the tail below 1.3e-18 of the move), here as ``h + du (b_1
    + b_2 du + du^2 (b_3 + b_4 du + b_5 du^2))`` with ``b_1 = D``, ``b_2 = -D kappa / 2``,
    ``b_3 = D kappa^2 / 6``, ``b_4 = -D kappa^3 / 24``, ``b_5 = D kappa^4 / 120``; ``du = 0``
    gives h. Everything else (the other direction, h = 0, a longer move, a crossing, a NaN)
    is model_jump's. Why: in the feedforward's step the direction is the compensator's,
    decided before the move is known, so the move's own tests (``du == 0``, its sign),
    which the PI's noise made unpredictable (0.5 mispredicted branches a sample on the
    realistic run of feedforward-pi, callgrind's branch simulation), leave the chain; and
    the b's depend on ``h`` and ``s`` only, known early, so the move across the new level
    (the end of the loop-carried chain: the command -> its level -> this jump -> the next
    sample's compensator) takes four dependent operations after ``du`` where the series in
    ``x`` took six, and the guess's residual (the same ``h``, the same ``s``) shares them
    (the exported C's feedforward-PI step, docs/deploy.md).
    """
    sigma = sgn(h)
    kappa = s * (B_bw + s * sigma * G_bw)
    if sigma != 0.0 and du * s >= 0.0 and abs(kappa * du) <= MODEL_SERIES_SHORT:
        b_1 = A_bw - kappa * h
        dk = b_1 * kappa
        dk2 = dk * kappa
        dk3 = dk2 * kappa
        b_2 = -_F2 * dk
        b_3 = _F3 * dk2
        b_4 = -_F4 * dk3
        b_5 = _F5 * (dk3 * kappa)
        du2 = du * du
        h_end = h + du * ((b_1 + b_2 * du) + du2 * ((b_3 + b_4 * du) + b_5 * du2))
        if h_end * sigma > 0.0:
            return h_end
    return model_jump(h, du, A_bw, B_bw, G_bw)


@njit(**INLINE)
def compensate(w, h_ff, u_prev, d_p, A_bw, B_bw, G_bw):
    """Voltage ``u`` (V) with ``d_p u - bw_jump(h_ff, u - u_prev) = w`` (µm): the inverse
    multiplicative compensator, exactly in the sampled loop.

    Parameters
    ----------
    w : float
        Desired lumped input v, µm.
    h_ff : float
        Model hysteresis state after the voltage ``u_prev``, µm.
    u_prev : float
        The voltage the model is at, V.
    d_p, A_bw, B_bw, G_bw : float
        The Bouc-Wen model.

    Notes
    -----
    ``g(du) = d_p (u_prev + du) - h(du) - w`` with ``h(du) = bw_jump(h_ff, du)`` is
    increasing where the branch slope ``g' = dv/du = d_p - A_bw + B_bw sgn(du) h + G_bw |h|``
    is > 0, so the move has the sign ``s`` of ``w - v_prev``; on that side ``g`` is smooth
    (``g'`` is continuous across h = 0) and Newton's iteration with ``g'`` at the iterate
    converges. Where the slope is not positive (set 4 at ``h = 0``) the iteration is capped
    and the last iterate returned.

    (1) First guess: the move's Taylor polynomial to third order inverted. Inside one
    region (1a) moves h by ``h(du) = h_ff + D (1 - e^(-kappa du)) / kappa`` with ``D =
    A_bw - s k h_ff`` (the slope dh/du at du = 0) and ``kappa = s k`` (``k = B_bw + s
    sgn(h_ff) G_bw``, the region's rate), so ``r = S du + a_2 du^2 + a_3 du^3 + ...`` with
    ``S = d_p - D = g'(0)``, ``a_2 = D kappa / 2``, ``a_3 = -D kappa^2 / 6``; the series
    reverted: ``du = t - c_2 t^2 + c_3 t^3``, ``t = r / S``, ``c_2 = a_2 / S``, ``c_3 = (2
    a_2^2 - S a_3) / S^2 = kappa^2 D (3 D + S) / (6 S^2)``. Its residual is fourth order in
    the move: within the tolerance at once on all but 0 (feedforward) and 1
    (feedforward-pi) of the 100 001 samples of the realistic run of set 1, where the
    second-order guess (without ``c_3``) left 3 177 and 16 659 to a Newton step (the PI's
    noise makes larger moves; docs/deploy.md). It is summed as ``i (r - i^2 (P - Q
    i^2))``, ``i = 1 / S``, ``P = c_2 S r^2``, ``Q = c_3 S^2 r^3``: P and Q do not wait for
    the division, which is on the feedforward step's loop-carried chain.
    (2) The guess's residual, from the move (1a) of ``h_ff`` by ``du``, whose direction
    is known: :func:`directed_jump` (within rounding of model_jump).
    (3) Newton's steps until ``|g| <= NEWTON_TOL_UM max(1, |w|)``, or until a step ``d``
    whose residual is bounded below that: ``|g(du - d)| <= max|g''| d^2 / 2`` (Taylor; ``g'``
    is Lipschitz across h = 0 too) with ``|g''| = |k| |dh/du| <= K (|A_bw| + K (|h| + 1))``,
    ``K = |B_bw| + |G_bw|``, for ``|d| <= NEWTON_STOP_DU`` (h stays within 1 µm of the
    iterate's); the stop takes half the tolerance, the rounding of ``u_prev + du`` the
    rest.
    """
    v_prev = d_p * u_prev - h_ff
    r = w - v_prev
    if r == 0.0:
        return u_prev
    s = 1.0 if r > 0.0 else -1.0
    tol = NEWTON_TOL_UM * max(1.0, abs(w))
    # (1) the first guess, third order in the move
    sigma = sgn(h_ff)
    if sigma == 0.0:
        sigma = sgn(s * A_bw)
    k = B_bw + s * sigma * G_bw
    dh_0 = A_bw - s * k * h_ff
    slope_0 = d_p - dh_0
    du = 0.0
    if slope_0 > 1e-9:
        # du = t - c_2 t^2 + c_3 t^3 with t = r i, i = 1 / S: i (r - i^2 (P - Q i^2)),
        # P = c_2 S r^2, Q = c_3 S^2 r^3 formed before the division ends (they do not need
        # i): three dependent operations after it fewer (it is on the step's chain)
        kappa = s * k
        r2 = r * r
        p_2 = (0.5 * kappa * dh_0) * r2
        q_3 = ((kappa * kappa) * dh_0 * (3.0 * dh_0 + slope_0) * (1.0 / 6.0)) * (r2 * r)
        inv_0 = 1.0 / slope_0
        i2 = inv_0 * inv_0
        du = inv_0 * (r - i2 * (p_2 - q_3 * i2))
        if not du * s > 0.0:          # (a NaN, or the other side: from 0 as before)
            du = 0.0
    # (2) the move to the guess, whose direction is s
    h = directed_jump(h_ff, du, s, A_bw, B_bw, G_bw)
    # (3) Newton's steps, stopped on the residual or on its bound
    for _ in range(NEWTON_ITERATIONS):
        g = d_p * (u_prev + du) - h - w
        if abs(g) <= tol:
            break
        slope = d_p - A_bw + s * B_bw * h + G_bw * abs(h)
        if slope <= 1e-9:
            slope = 1e-9
        d = g / slope
        du_new = du - d
        if du_new * s < 0.0:          # stay on the side of the move
            du_new = 0.5 * du
        elif abs(d) <= NEWTON_STOP_DU and slope > 1e-9:
            K = abs(B_bw) + abs(G_bw)
            curv = K * (abs(A_bw) + K * (abs(h) + 1.0))
            if curv * (d * d) <= tol:
                return u_prev + du_new
        du = du_new
        h = model_jump(h_ff, du, A_bw, B_bw, G_bw)
    return u_prev + du


@njit(**JIT)
def bw_path(u, A_bw, B_bw, G_bw, out):
    """h (µm) along the voltage samples ``u`` (V) from h = 0, u = 0 by exact jumps into ``out``."""
    h = 0.0
    up = 0.0
    for i in range(u.shape[0]):
        h = bw_jump(h, u[i] - up, A_bw, B_bw, G_bw)
        up = u[i]
        out[i] = h


@njit(**JIT)
def baseline_step(cs, cp, y, u_applied):
    """One sample of a baseline controller (see :func:`_baseline_step`); returns V."""
    return _baseline_step(cs, cp, y, u_applied)


@njit(**JIT)
def _baseline_step(cs, cp, y, u_applied):
    """One sample of a baseline controller; returns the voltage command (V).

    Parameters
    ----------
    cs : ndarray
        Controller state (``BS_*`` slots), updated in place; sample ``k = cs[BS_K]``.
    cp : ndarray
        Controller pack (``BP_*`` slots, then the reference's signal pack).
    y : float
        Measured position at t_k, µm.
    u_applied : float
        Unused (the baselines need no report of the applied voltage); kept
        for the same signature as the corrected law's step.

    Notes
    -----
    (1) Reference ``y_d(t_k)``; the feedforward's target is previewed by the
    delay, ``w_ff = y_d(t_k + d Ts) [+ tau y_d_dot(t_k + d Ts)]`` (the
    command acts ``d`` samples later; the lead term inverts the stage's
    first-order lag of (1b)).
    (2) PI: ``e = y_d - y``, ``c = K_p e + K_i (xi + Ts e)``; with the notch
    ``c`` passes the biquad.
    (3) ``pi``: ``u = c``. With the compensator: ``w = w_ff + c`` and
    ``u = compensate(w)`` (Rakotondrabe 2011), whose model state then
    follows the modelled amplifier level of ``u`` exactly.
    (4) Anti-windup by conditional integration: the integral advances
    unless ``u`` sits at an amplifier limit and the error pushes it further.
    (4q) With ``cp[BP_NS_ON]`` (``tune(..., dac_shaping=True)``): the command requantised
    to the DAC's codes with its error fed back, zeros of the error's spectrum at the
    stage's first mode: the digital law's output stage, the same leaf
    (``_digital_kernels.dac_shape``; docs/digital.md section 18, docs/baselines.md).

    Faults, as :func:`piezoloop._digital_kernels._controller_step`: a measurement
    that is not finite or outside ``[BP_Y_MIN, BP_Y_MAX]``, or a command that is not
    finite, holds the last command; the integral, the notch and the compensator's
    model stay; ``cs[BS_FAULTS]`` counts the sample.
    """
    # (0) unpack
    Ts = cp[BP_TS]
    k = cs[BS_K]
    t = k * Ts
    use_ff = cp[BP_USE_FF] != 0.0
    use_pi = cp[BP_USE_PI] != 0.0
    d_p = cp[BP_D_P]
    u_min = cp[BP_U_MIN]
    u_max = cp[BP_U_MAX]
    # (1) reference and the feedforward's target
    sn = 0.0
    cn = 0.0
    a = 0.0
    w_r = 0.0
    if cp[BP_ROT] != 0.0:
        # (1r) one sine: sin and cos of its phase by a rotation from the last sample's
        #      (libm's every ROT_EXACT_EVERY samples; _digital_kernels (3r)), the
        #      feedforward's preview one rotation more; signal_eval's expressions
        w_r = cp[BP_REF + 4]
        sn, cn, cs[BS_ROT_LEFT] = sine_phase(k, t, cs[BS_ROT_K], cs[BS_ROT_LEFT], cs[BS_SIN],
                                             cs[BS_COS], cp[BP_ROT_C], cp[BP_ROT_S], w_r,
                                             cp[BP_REF + 5])
        cs[BS_SIN] = sn
        cs[BS_COS] = cn
        cs[BS_ROT_K] = k
        a = cp[BP_REF + 3]
        y_d = cp[BP_REF + 1] + a * sn
        y_d_dot = 0.0 + a * w_r * cn
    else:
        y_d, y_d_dot, _ = signal_eval(cp, BP_REF, t)
    w_ff = 0.0
    if use_ff:
        if cp[BP_ROT] != 0.0:
            sn_p = sn * cp[BP_ROT_PC] + cn * cp[BP_ROT_PS]
            cn_p = cn * cp[BP_ROT_PC] - sn * cp[BP_ROT_PS]
            r_p = cp[BP_REF + 1] + a * sn_p
            r_p_dot = 0.0 + a * w_r * cn_p
        else:
            tp = t + cp[BP_DELAY] * Ts
            r_p, r_p_dot, _ = signal_eval(cp, BP_REF, tp)
        w_ff = r_p + cp[BP_LEAD] * cp[BP_TAU] * r_p_dot
    # (1f) a fault (a measurement not finite or out of range, no finite reference) is
    #      not used: the last command is held, the integral and the notch stay
    fault = not (y >= cp[BP_Y_MIN] and y <= cp[BP_Y_MAX] and math.isfinite(w_ff)
                 and math.isfinite(y_d))
    u, w, c, sat = cs[BS_U], cs[BS_W], cs[BS_C], cs[BS_SAT]
    # the controller's DAC model's constants (model_level: the code by a product with 1 / q,
    # as the digital law's; the division was on the feedforward's loop-carried chain),
    # formed here (the baselines' pack has no slot for them; folded in the export, where
    # the amplifier model is compiled in: codegen.BASELINE_STRUCTURE)
    q = cp[BP_DAC_Q]
    inv_q = 0.0
    n_max = 0.0
    if q > 0.0:
        inv_q = 1.0 / q
        n_max = math.floor((u_max - u_min) / q + 0.5) - 1.0
    s_ff = 1.0
    if not fault:
        # (2) PI (and notch)
        c = 0.0
        e = y_d - y
        xi_new = cs[BS_XI]
        n1, n2 = cs[BS_N1], cs[BS_N2]
        if use_pi:
            xi_new = cs[BS_XI] + Ts * e
            c = cp[BP_KP] * e + cp[BP_KI] * xi_new
            if cp[BP_USE_NOTCH] != 0.0:
                out = cp[BP_NB0] * c + n1
                n1 = cp[BP_NB1] * c - cp[BP_NA1] * out + n2
                n2 = cp[BP_NB2] * c - cp[BP_NA2] * out
                c = out
        # (3) the command
        if use_ff:
            w = w_ff + c
            # the direction of the compensator's move (its s), for the model's jump below
            s_ff = 1.0 if w - (d_p * cs[BS_LEVEL] - cs[BS_H_FF]) > 0.0 else -1.0
            u_new = compensate(w, cs[BS_H_FF], cs[BS_LEVEL], d_p, cp[BP_A_BW], cp[BP_B_BW],
                               cp[BP_G_BW])
        else:
            w = c
            u_new = c
        fault = not math.isfinite(u_new)
        if not fault:
            u = u_new
            sat = 0.0
            if u >= u_max:
                u = u_max
                sat = 1.0
            elif u <= u_min:
                u = u_min
                sat = -1.0
            cs[BS_N1], cs[BS_N2] = n1, n2
            # (4) conditional integration: no integration into a limit
            if use_pi:
                if cp[BP_ANTI_WINDUP] == 0.0 or sat == 0.0 or sat * e < 0.0:
                    cs[BS_XI] = xi_new
            # (4q) the DAC's noise shaping: the command is the code dac_shape picks (a held
            #      command on a fault is already one: its errors stay)
            if cp[BP_NS_ON] != 0.0:
                u, e_q = dac_shape(u, cp[BP_NS], cp[BP_NS + 1], cs[BS_NS], cs[BS_NS + 1],
                                   u_min, u_max, q, inv_q, n_max)
                cs[BS_NS + 1] = cs[BS_NS]
                cs[BS_NS] = e_q
    if fault:
        w, c = cs[BS_W], cs[BS_C]
        cs[BS_FAULTS] += 1.0
    # the compensator's model follows the level its command will produce: the controller's
    # DAC model (the constants above)
    level = model_level(u, cs[BS_LEVEL], u_min, u_max, q, inv_q, n_max, cp[BP_STEP_CLAMP])
    if use_ff:
        cs[BS_H_FF] = directed_jump(cs[BS_H_FF], level - cs[BS_LEVEL], s_ff, cp[BP_A_BW],
                                    cp[BP_B_BW], cp[BP_G_BW])
    cs[BS_LEVEL] = level
    cs[BS_U_DOT] = (u - cs[BS_U]) / Ts
    cs[BS_U] = u
    cs[BS_SAT] = sat
    cs[BS_Y_D] = y_d
    cs[BS_W] = w
    cs[BS_C] = c
    cs[BS_K] = k + 1.0
    return u


__all__ = ["baseline_step", "compensate", "directed_jump"]


# Last step of the import: drop this module's cached kernels if its sources changed.
from . import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
