"""numba kernels of the three-finger grasp (``piezoloop.hand``), and nothing else.

This module is separate from ``_kernels.py`` only to avoid merge conflicts
while that module is being refactored; it uses the same numba options
(``JIT``, ``INLINE``) and the same helpers (``sgn``, ``bouc_wen_rate``), and
should fold into the kernel package once the refactor lands.

Notation (``docs/hand.md``; units µm, V, s, mN). Finger ``i`` (i = 0, 1, 2)::

    h_i_dot = A_bw u_i_dot - B_bw |u_i_dot| h_i - G_bw u_i_dot |h_i|     (1a)
    x_i_dot = A x_i + B (d_p u_i - h_i)                                 (1b), free elongation
    y_i     = x_i - s_a F_i                                             (H1), measured tip
    q_i     = x_i - g_i + p . e_i                                       (H2), free overlap
    F_i     = max(0, (q_i - delta_i) / s_a),                            (H3), c_ob > 0
    delta_i_dot = (F_i - k_ob delta_i) / c_ob                           (H4)
    F_i     = max(0, k_ob q_i / (1 + k_ob s_a))                         (H3'), c_ob = 0

``delta_i`` is the object's indentation under finger ``i`` (Kelvin-Voigt
object, ``F = k_ob delta + c_ob delta_dot`` while in contact, in series with
the actuator compliance ``s_a``); ``e_i`` is the unit vector from the centre
to finger ``i`` and ``p`` the object's position (µm). The object, massless by
default (quasi-static, ``docs/hand.md`` 1.4), moves as::

    F_net = -sum_i F_i e_i                                              (H5)
    p_dot = dz(F_net) / c_s,  dz(F) = F max(0, 1 - F_c / |F|)           (H6), m = 0
    m v_dot = dz(F_net) - c_s v,  p_dot = v                             (H6'), m > 0

Per finger the controller is the corrected law of ``docs/corrected-law.md``
(eqs. (C1)-(C5), without the dither (C7)) on the measured ``y_i``, tracking
a reference generator ``(r, r_dot)`` whose input depends on the finger's
mode: approach at speed ``v_a``, then force regulation through the position
reference, then retraction (``docs/hand.md`` 3).

The parameters arrive as one :class:`Hand` record (its :class:`Finger` records and the
hand's blocks), passed by value and read by name; the state the kernels write stays in
arrays indexed by the slot constants ``S_*``, ``Z_*``, ``D_*``, ``O_*`` (``docs/hand.md``
section 11).
"""

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from . import _digital_kernels as DK
from ._jit import borrowed
from ._kernels import (INLINE, JIT, LawGains, LawModel, _observer, bouc_wen_rate,
                       bouc_wen_record, corrected_law, signal_eval)

# --- per-finger state slots (offset N_FS * i) --------------------------------
S_X, S_H, S_X_HAT, S_H_HAT, S_U, S_XI = 0, 1, 2, 3, 4, 5
S_R, S_R_DOT, S_ETA, S_X_M, S_H_M, S_DELTA = 6, 7, 8, 9, 10, 11
N_FS = 12
N_FINGERS = 3
# --- object state slots ------------------------------------------------------
Z_PX, Z_PY, Z_VX, Z_VY = 36, 37, 38, 39
Z_CX, Z_CY = 40, 41     # translation of the grip by the centring loop, µm
N_Z = 42

# --- estimators of the contact force (docs/hand.md 2) -------------------------
EST_STIFFNESS, EST_OBSERVER, EST_BOTH = 0, 1, 2

# --- finger modes and the discrete state dsc[i, :] ----------------------------
MODE_APPROACH, MODE_CONTACT, MODE_RETRACT = 0, 1, 2
D_MODE, D_G_HAT, D_T_DET, D_COUNT, D_LEVEL, D_TREND, D_JUMP = 0, 1, 2, 3, 4, 5, 6
D_X_FREE0, D_X_M0, D_GAMMA = 7, 8, 9
D_STAT, D_E = 10, 11            # the fit's statistic (innovation / its sigma) and innovation
N_PHI = 5                       # regressors of the free-motion deficit (deficit_regressors)
D_TH = 12                       # theta, N_PHI slots
D_P = D_TH + N_PHI              # P, N_PHI * N_PHI slots (row-major)
D_K_EST = D_P + N_PHI * N_PHI  # the grasp's stiffness estimate (mN/µm), 0 until frozen
D_K_F0, D_K_Y0, D_K_SET = D_K_EST + 1, D_K_EST + 2, D_K_EST + 3  # its first snapshot
D_XD_MAX = D_K_EST + 4          # largest |x_m_dot| of the approach so far (µm/s)
D_EXCESS = D_K_EST + 5          # the deficit's excess over the model-error envelope (sigmas)
D_CUSUM = D_K_EST + 6           # its one-sided cumulative sum (E3), sigmas
N_D = D_K_EST + 7
K_EST_AT = 1.0
"""Share of the force ramp after which the grasp's stiffness estimate is frozen
(docs/hand.md 3.3): at its end, where the set-point's own rate is zero and the
object's damping reads least (0.5 read k_ob x1/3 66 % high, 1.0 16 %)."""

# --- the deficit fit (docs/hand.md 3.2) ---------------------------------------------
U_SCALE, H_SCALE, XD_SCALE = 1e-2, 0.1, 1e-3
"""Regressor scales: u in 100 V, h_m in 10 µm, x_m_dot in µm per ms."""
FIT_PRIOR = (0.1, 25.0, 5.0, 5.0, 1.0)
"""Prior standard deviation of each coefficient of the fit, µm (a +-20 % model error
of Table I set 1 stays within one of these)."""
FIT_GATE = 3.0
"""A sample whose statistic exceeds this many sigma does not update the fit (it may
already carry the contact)."""
EXCESS_DRIFT, EXCESS_LIMIT = 2.0, 10.0
"""The cumulative sum of the deficit's excess over the model-error envelope (E3):
``S_k = max(0, S_{k-1} + excess_k - EXCESS_DRIFT)`` confirms a contact above
``EXCESS_LIMIT`` (sigmas; Page's CUSUM, docs/hand.md 3.2)."""

# --- recorded outputs, rec_o[k, i, :] per finger --------------------------------
O_Y, O_F, O_F_HAT, O_Y_D, O_U, O_RES, O_MODE, O_F_CMD, O_U_DOT = 0, 1, 2, 3, 4, 5, 6, 7, 8
O_STAT = 9            # the contact statistic of the deficit fit (sigmas)
O_EXCESS = 10         # the deficit's excess over the model-error envelope (sigmas)
O_CUSUM = 11          # its cumulative sum (E3), sigmas
N_O = 12

STATUS_OK, STATUS_NONFINITE, STATUS_BOUND = 0, 1, 2


# --- the parameters: records passed by value (docs/hand.md "The kernels' records") -------
# numba sees each record as a NamedTuple of floats and ints, read by name; the derived
# constants are formed once here, in Python, with the very expressions the kernels used to
# form at every call (the same bits). The state (S_, Z_, D_, O_ above) stays in arrays:
# it is what the kernels write.

def law_model(stage):
    """The :class:`LawModel` of a Bouc-Wen stage (``d_p, A_bw, B_bw, G_bw, tau``):
    ``A = -1/tau``, ``B = 1/tau`` (1/s) of (1b)."""
    return bouc_wen_record(stage.d_p, stage.A_bw, stage.B_bw, stage.G_bw, stage.tau, LawModel)


class HandGains(NamedTuple):
    """The corrected law's gains every finger runs (docs/corrected-law.md): ``kappa_1``
    (1/s), ``kappa_I`` (1/s^2), ``lambda_`` (1/s), ``b_min`` (µm/V); no dither, no h_hat
    saturation (:func:`finger_law_gains`)."""

    kappa_1: float
    kappa_I: float
    lambda_: float
    b_min: float

    @classmethod
    def make(cls, gains):
        """From a ``Gains`` (or any record with these fields)."""
        return cls(float(gains.kappa_1), float(gains.kappa_I), float(gains.lambda_),
                   float(gains.b_min))


class Finger(NamedTuple):
    """One finger: its true stage, the controller's model of it, its place on the hand.

    ``stage`` and ``model`` are :class:`LawModel` records (d_p µm/V, A_bw µm/V, B_bw 1/V,
    G_bw 1/V, A = -1/tau and B = 1/tau in 1/s): the true stage (1a)-(1b) and what the
    finger's observer, law and free-motion model believe. ``theta2_B = theta^2 / B``
    (µm/s^2 per µm) and ``two_theta`` (1/s): the observer's gains of (4) on that
    model; ``tau`` (s) the model's time constant ``-1/A`` of the envelope (E1); ``gap`` g_i
    (µm) of (H2); ``e_x, e_y`` the unit vector from the centre to the finger; ``v_a`` the
    approach speed (µm/s).
    """

    stage: LawModel
    model: LawModel
    theta2_B: float
    two_theta: float
    tau: float
    gap: float
    e_x: float
    e_y: float
    v_a: float

    @classmethod
    def make(cls, stage, model, theta, gap, angle_deg, v_a):
        """From two ``PlantParams`` (true, model), the observer's theta (1/s), the gap
        (µm), the direction (degrees from x) and the approach speed (µm/s)."""
        m = law_model(model)
        theta = float(theta)
        phi = math.radians(angle_deg)
        return cls(law_model(stage), m, theta * theta / m.B, 2.0 * theta, -1.0 / m.A,
                   float(gap), math.cos(phi), math.sin(phi), float(v_a))


@njit(**INLINE)
def finger_law_gains(g, f):
    """The :class:`LawGains` of finger ``f``'s corrected law: the hand's gains ``g``
    (:class:`HandGains`), the finger's ``theta2_B``, and zeros for the dither, the h_hat
    saturation and the other laws' gains (so LLVM drops those branches)."""
    return LawGains(g.kappa_1, 0.0, 0.0, 0.0, g.kappa_I, g.lambda_, f.theta2_B, g.b_min,
                    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class HandObject(NamedTuple):
    """The object and the contact, eqs. (H3)-(H6'): stiffness ``k_ob`` (mN/µm), damping
    ``c_ob`` (mN s/µm; 0: the elastic contact (H3')), the true actuator compliance ``s_a``
    (µm/mN), ``one_k_s_a = 1 + k_ob s_a`` of (H3'), mass (mN s^2/µm; 0: quasi-static),
    support damping ``c_s`` (mN s/µm), friction ``F_c`` (mN)."""

    k_ob: float
    c_ob: float
    s_a: float
    one_k_s_a: float
    mass: float
    c_s: float
    F_c: float

    @classmethod
    def make(cls, k_ob, c_ob, s_a, mass, c_s, F_c):
        k_ob, s_a = float(k_ob), float(s_a)
        return cls(k_ob, float(c_ob), s_a, 1.0 + k_ob * s_a, float(mass), float(c_s),
                   float(F_c))


class Estimator(NamedTuple):
    """The force estimate from position (docs/hand.md 2): ``kind`` (``EST_*``), ``fit``
    (1: the free elongation corrected by the deficit fit), the assumed stiffness ``k_hat``
    (mN/µm) and compliance ``s_a_hat`` (µm/mN), ``k_s_a_hat = s_a_hat k_hat``, ``cal_min``
    (µm; the shortest approach that calibrates the free-motion gain, inf: none), ``adapt``
    (1: the force loop's gain from the felt stiffness), ``norm`` (1: by the grasp's
    stiffness estimate (K1))."""

    kind: int
    fit: int
    k_hat: float
    s_a_hat: float
    k_s_a_hat: float
    cal_min: float
    adapt: int
    norm: int

    @classmethod
    def make(cls, kind, fit, k_hat, s_a_hat, cal_min, adapt, norm):
        k_hat, s_a_hat = float(k_hat), float(s_a_hat)
        return cls(int(kind), int(fit), k_hat, s_a_hat, s_a_hat * k_hat, float(cal_min),
                   int(adapt), int(norm))


class ForceLoop(NamedTuple):
    """The reference generator and the force loop (docs/hand.md 3): touch force
    ``F_touch`` (mN), ramp ``T_ramp`` and release ``T_release`` (s), ``T_end = T_release +
    T_ramp`` (s, the release's end), the generator's bandwidths ``omega_v``, ``omega_f``
    (1/s; ``w_f2 = omega_f^2``, ``two_w_f = 2 omega_f``), the force integrator's ``K_F``
    (1/s), ``share`` (1: regulate the grasp's mean estimate, 3.6), the centring loop's
    ``omega_c`` (1/s; ``c_gain = (2/3) omega_c``) and its force floor ``F_min_c`` (mN;
    ``F_min_sum = 3 F_min_c``)."""

    F_touch: float
    T_ramp: float
    T_release: float
    T_end: float
    omega_v: float
    w_f2: float
    two_w_f: float
    K_F: float
    share: int
    c_gain: float
    omega_c: float
    F_min_sum: float

    @classmethod
    def make(cls, F_touch, T_ramp, T_release, omega_v, omega_f, K_F, share, omega_c,
             F_min_c):
        T_ramp, T_release, w_f = float(T_ramp), float(T_release), float(omega_f)
        omega_c, F_min_c = float(omega_c), float(F_min_c)
        return cls(float(F_touch), T_ramp, T_release, T_release + T_ramp, float(omega_v),
                   w_f * w_f, 2.0 * w_f, float(K_F), int(share), 2.0 / 3.0 * omega_c,
                   omega_c, 3.0 * F_min_c)


class Detection(NamedTuple):
    """The contact detector (docs/hand.md 3.2): the residual's threshold ``thresh`` (µm),
    ``n_debounce`` samples in a row, Holt's gains ``holt_a``, ``holt_b``, the fit's noise
    ``sigma`` (µm; ``sigma2 = sigma^2``) and threshold ``z_thresh`` (sigmas), the stated
    relative model error ``spread`` of (E1)."""

    thresh: float
    n_debounce: int
    holt_a: float
    holt_b: float
    sigma: float
    sigma2: float
    z_thresh: float
    spread: float

    @classmethod
    def make(cls, thresh, n_debounce, holt_a, holt_b, sigma, z_thresh, spread):
        sigma = float(sigma)
        return cls(float(thresh), int(n_debounce), float(holt_a), float(holt_b), sigma,
                   sigma * sigma, float(z_thresh), float(spread))


class Sampling(NamedTuple):
    """The continuous hand's sampled controller (``grasp(sampled=True)``): ``sampled``
    (1: y_k and u_dot_k held over each step), ``delay`` (samples, 0 or 1), the converter's
    step ``q_y`` (µm; 0: none)."""

    sampled: int
    delay: int
    q_y: float


class Tracking(NamedTuple):
    """Position tracking without contact logic (``grasp(reference=...)``): ``track`` (1:
    on), the sine ``x_d = off + amp sin(w t + phase)`` (µm, rad/s, rad), ``a_w = amp w``,
    ``a_w2 = -amp w^2``."""

    track: int
    amp: float
    w: float
    off: float
    phase: float
    a_w: float
    a_w2: float

    @classmethod
    def make(cls, reference=None):
        if reference is None:
            return cls(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        amp, w = float(reference.amplitude), 2.0 * math.pi * float(reference.frequency)
        return cls(1, amp, w, float(reference.offset), float(reference.phase), amp * w,
                   -amp * w * w)


class Hand(NamedTuple):
    """The whole hand's parameters: three :class:`Finger` records, the law's gains and the
    hand's blocks; ``push_ex, push_ey`` the direction of the push on the object."""

    fingers: tuple
    gains: HandGains
    obj: HandObject
    est: Estimator
    force: ForceLoop
    det: Detection
    samp: Sampling
    track: Tracking
    push_ex: float
    push_ey: float


@njit(**INLINE)
def smoothstep(s):
    """Quintic 0 -> 1 on s in [0, 1] (C2), clipped outside."""
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


@njit(**INLINE)
def smoothstep_rate(s):
    """d smoothstep / ds."""
    if s <= 0.0 or s >= 1.0:
        return 0.0
    return 30.0 * s * s * (1.0 - s) * (1.0 - s)


@njit(**INLINE)
def force_command(t, t_all, fl, fsig):
    """(F_cmd, F_cmd_dot, F_ff), mN and mN/s: F_touch until all fingers touch, a quintic
    ramp to the set-point F_d(t) (the signal ``fsig``) over ``T_ramp``, and the release
    ramp to 0 from ``T_release``. ``F_ff`` is the part of the rate that the profile's
    own rate gives (the force loop's feedforward; 0 for a constant set-point). ``fl`` is
    the :class:`ForceLoop`."""
    F_d, F_d_dot, _ = signal_eval(fsig, t)
    F_t = fl.F_touch
    T = fl.T_ramp
    s_up = (t - t_all) / T
    up = smoothstep(s_up) if t >= t_all else 0.0
    up_dot = smoothstep_rate(s_up) / T if t >= t_all else 0.0
    s_dn = (t - fl.T_release) / T
    down = smoothstep(s_dn)
    down_dot = smoothstep_rate(s_dn) / T
    level = F_t + (F_d - F_t) * up
    F_ff = F_d_dot * up * (1.0 - down)
    return (level * (1.0 - down), (F_d - F_t) * up_dot * (1.0 - down) - level * down_dot + F_ff,
            F_ff)


@njit(**INLINE)
def contact_force(x, g, pe, delta, ob):
    """(F, delta_dot): eqs. (H2)-(H4), or (H3') without object damping, on the
    :class:`HandObject` ``ob``. F >= 0."""
    k = ob.k_ob
    c = ob.c_ob
    q = x - g + pe
    if c > 0.0:
        F = max(0.0, (q - delta) / ob.s_a)
        return F, (F - k * delta) / c
    return max(0.0, k * q / ob.one_k_s_a), 0.0


@njit(**INLINE)
def deficit_regressors(x_m, h_m, u, m):
    """The directions a model error moves the free-motion deficit ``x_m - x`` along a
    monotone approach (docs/hand.md 3.2): 1, u, h_m, u h_m and x_m_dot, scaled; ``m`` the
    finger's model (:class:`LawModel`)."""
    u_s = U_SCALE * u
    h_s = H_SCALE * h_m
    x_m_dot = m.A * x_m + m.B * (m.d_p * u - h_m)
    return (1.0, u_s, h_s, u_s * h_s, XD_SCALE * x_m_dot)


@njit(**INLINE)
def deficit_fit(x_m, h_m, u, i, m, dsc):
    """The fitted deficit ``phi . theta`` of finger ``i`` (µm), ``m`` its model."""
    phi = deficit_regressors(x_m, h_m, u, m)
    acc = 0.0
    for j in range(N_PHI):
        acc += phi[j] * dsc[i, D_TH + j]
    return acc


@njit(**INLINE)
def force_estimate(y, x_m, dsc, i, est, h_m, u, m):
    """Finger ``i``'s contact force from position only (docs/hand.md 2), mN.

    ``y`` the measured tip (µm), ``x_m``, ``h_m`` the free-motion model's elongation
    and hysteresis (µm), ``u`` its voltage (V); ``est`` the :class:`Estimator`, ``m``
    the finger's model."""
    if est.fit != 0:
        # the free elongation is the model's less the deficit fitted on the approach
        x_free = x_m - deficit_fit(x_m, h_m, u, i, m, dsc)
        return (x_free - y) / est.s_a_hat
    if est.kind == EST_OBSERVER:
        # free elongation predicted by the model, its gain calibrated on the
        # free approach (x_free = x_free0 + gamma (x_m - x_m0))
        x_free = dsc[i, D_X_FREE0] + dsc[i, D_GAMMA] * (x_m - dsc[i, D_X_M0])
        return (x_free - y) / est.s_a_hat
    return est.k_hat * (y - dsc[i, D_G_HAT])


@njit(**INLINE)
def centring_rate(all_in, out, dsc, hand):
    """(c_x_dot, c_y_dot), µm/s: the grip's translation against the object's
    displacement estimated from the fingers' positions (docs/hand.md 3.5)."""
    # with m_i = y_i - g_hat_i = F_i / k - p.e_i and sum_i e_i = 0, sum m / sum F
    # estimates 1 / k_ob and p_hat = (2/3) sum_i (F_hat_i / k_est - m_i) e_i
    cx_dot = 0.0
    cy_dot = 0.0
    fl = hand.force
    if all_in and fl.omega_c > 0.0:
        sum_m = 0.0
        sum_F = 0.0
        for i in range(N_FINGERS):
            sum_m += out[i, O_Y] - dsc[i, D_G_HAT]
            sum_F += out[i, O_F_HAT]
        if sum_F > fl.F_min_sum and sum_m > 0.0:
            inv_k = sum_m / sum_F
            for i in range(N_FINGERS):
                f = hand.fingers[i]
                s_i = out[i, O_F_HAT] * inv_k - (out[i, O_Y] - dsc[i, D_G_HAT])
                cx_dot += s_i * f.e_x
                cy_dot += s_i * f.e_y
            cx_dot *= fl.c_gain
            cy_dot *= fl.c_gain
    return cx_dot, cy_dot


@njit(**INLINE)
def regulated_force(all_in, out, fl):
    """The grasp's mean force estimate (mN) once all fingers hold, with ``fl.share``
    (:class:`ForceLoop`); NaN otherwise (each finger then regulates its own estimate)."""
    if fl.share == 0 or not all_in:
        return math.nan
    acc = 0.0
    for i in range(N_FINGERS):
        acc += out[i, O_F_HAT]
    return acc / N_FINGERS


@njit(**INLINE)
def grasp_reference(i, mode, r, r_dot, z, y, F_hat, F_reg, F_cmd, F_ff, f, hand, dsc):
    """(r_ddot, eta_dot) of finger ``i`` (its record ``f``)'s reference generator
    (docs/hand.md 3).

    ``F_reg`` (mN) is the force the press integrates against: the finger's own
    estimate ``F_hat``, or the grasp's mean estimate (``ForceLoop.share``, docs/hand.md 3.6).

    ``F_ff`` (mN/s), the set-point profile's own rate, is fed forward through the
    assumed stiffness into the press ``eta`` and the filter's rate (0: the loop of
    a constant set-point)."""
    o = N_FS * i
    fl = hand.force
    est = hand.est
    if mode == MODE_APPROACH:
        # velocity servo toward the approach speed v_a
        return fl.omega_v * (f.v_a - r_dot), 0.0
    if mode == MODE_CONTACT:
        # y_T = g_hat + eta: eta integrates the force error (F_d / k_hat
        # at equilibrium for a known stiffness)
        y_T = (dsc[i, D_G_HAT] + z[o + S_ETA]
               + z[Z_CX] * f.e_x + z[Z_CY] * f.e_y)
        # the object's stiffness as the finger feels it, where the
        # estimate is informative; the assumed k_hat elsewhere
        k_use = est.k_hat
        if dsc[i, D_K_EST] > 0.0:
            # the grasp's own stiffness, frozen during the ramp (3.3): the loop's
            # rate K_F k_ob / k_use is then K_F whatever the object
            k_use = dsc[i, D_K_EST]
        press = y - dsc[i, D_G_HAT]
        if (est.adapt != 0 and est.kind == EST_OBSERVER
                and press > 1.0 and F_hat > 0.2):
            k_use = min(max(F_hat / press, 0.2 * k_use), 5.0 * k_use)
        eta_dot = fl.K_F * (F_cmd - F_reg) / k_use
        if F_ff != 0.0:
            # through k_hat: the frozen k_est reads the object's damping too (3.3)
            y_T_dot = F_ff / est.k_hat
            eta_dot += y_T_dot
            return fl.w_f2 * (y_T - r) - fl.two_w_f * (r_dot - y_T_dot), eta_dot
    else:
        y_T = 0.0
        eta_dot = 0.0
    return fl.w_f2 * (y_T - r) - fl.two_w_f * r_dot, eta_dot


@njit(**JIT)
def hand_rhs(t, z, hand, dsc, t_all, y_noise, hold, use_hold, dz, out, fsig, psig):
    """Time derivative of the hand's state ``z`` (length ``N_Z``) into ``dz``.

    ``dsc`` holds each finger's mode and contact estimate (constant over a
    step), ``y_noise[i]`` the sensor noise held over the step (µm). With
    ``use_hold`` the controller sees the sample ``hold[i, 0]`` (µm) and the
    stage the held rate ``hold[i, 1]`` (V/s, so ``u`` ramps between samples):
    the sampled-data loop. ``out`` (3, ``N_O``) receives each finger's outputs.
    ``fsig`` is the set-point's signal pack (mN), ``psig`` the push on the object (mN,
    along ``hand.push_ex``, ``hand.push_ey``). ``hand`` is the :class:`Hand` record.
    """
    px = z[Z_PX]
    py = z[Z_PY]
    fx = 0.0
    fy = 0.0
    ob = hand.obj
    trk = hand.track
    q_y = hand.samp.q_y
    F_cmd, _, F_ff = force_command(t, t_all, hand.force, fsig)
    all_in = t_all < math.inf and t < hand.force.T_end
    for i in range(N_FINGERS):
        o = N_FS * i
        f = hand.fingers[i]
        x = z[o + S_X]
        ex = f.e_x
        ey = f.e_y
        # (1) contact, eqs. (H2)-(H4): the force compresses only
        F, delta_dot = contact_force(x, f.gap, px * ex + py * ey, z[o + S_DELTA], ob)
        dz[o + S_DELTA] = delta_dot
        fx -= F * ex
        fy -= F * ey
        # (2) the sensor sees the tip, eq. (H1), plus noise
        y = x - ob.s_a * F + y_noise[i]
        if q_y > 0.0:
            y = q_y * math.floor(y / q_y + 0.5)   # the converter's step
        if use_hold:
            y = hold[i, 0]
        # (3) force estimate from position only (docs/hand.md 2)
        F_hat = force_estimate(y, z[o + S_X_M], dsc, i, hand.est, z[o + S_H_M], z[o + S_U],
                               f.model)
        if dsc[i, D_MODE] != MODE_CONTACT:
            F_hat = 0.0
            all_in = False
        out[i, O_Y] = y
        out[i, O_F] = F
        out[i, O_F_HAT] = F_hat
    # (3h) the grip translates by c (c_dot = omega_c p_hat) to bring the object back
    cx_dot, cy_dot = centring_rate(all_in, out, dsc, hand)
    dz[Z_CX] = cx_dot
    dz[Z_CY] = cy_dot
    F_mean = regulated_force(all_in, out, hand.force)
    for i in range(N_FINGERS):
        o = N_FS * i
        f = hand.fingers[i]
        x = z[o + S_X]
        h = z[o + S_H]
        x_hat = z[o + S_X_HAT]
        h_hat = z[o + S_H_HAT]
        u = z[o + S_U]
        xi = z[o + S_XI]
        r = z[o + S_R]
        r_dot = z[o + S_R_DOT]
        mode = dsc[i, D_MODE]
        y = out[i, O_Y]
        F_hat = out[i, O_F_HAT]
        # (4) reference generator: the position reference the law tracks
        if trk.track != 0:
            phi = trk.w * t + trk.phase
            s_phi = math.sin(phi)
            x_d = trk.off + trk.amp * s_phi
            x_d_dot = trk.a_w * math.cos(phi)
            x_d_ddot = trk.a_w2 * s_phi
            eta_dot = 0.0
        else:
            F_reg = F_hat if math.isnan(F_mean) else F_mean
            r_ddot, eta_dot = grasp_reference(i, mode, r, r_dot, z, y, F_hat, F_reg, F_cmd,
                                              F_ff, f, hand, dsc)
            x_d = r
            x_d_dot = r_dot
            x_d_ddot = r_ddot
        # (5) the corrected law (C1)-(C5), the continuous loop's unit, in the finger's
        #     model, on the measured y (no dither, no h_hat saturation)
        m = f.model
        st = f.stage
        x_tilde = y - x_d
        innovation = x_hat - y
        u_dot, _, _ = corrected_law(t, y, x_hat, h_hat, u, xi, x_d, x_d_dot, x_d_ddot, 0.0, m,
                                    finger_law_gains(hand.gains, f))
        if use_hold:
            u_dot = hold[i, 1]
        # (6) true stage (1a)-(1b): the free elongation x
        dz[o + S_H] = bouc_wen_rate(h, u_dot, st.A_bw, st.B_bw, st.G_bw)
        dz[o + S_X] = st.A * x + st.B * (st.d_p * u - h)
        # (7) observer (4), the continuous loop's unit, on the measured y (it sees the
        #     contact as a disturbance)
        dz[o + S_X_HAT], dz[o + S_H_HAT], _, _ = _observer(x_hat, h_hat, y, u, u_dot, m,
                                                           f.two_theta, f.theta2_B)
        # (8) free-motion model (1a)-(1b), open loop from the start (rest)
        h_m = z[o + S_H_M]
        dz[o + S_H_M] = bouc_wen_rate(h_m, u_dot, m.A_bw, m.B_bw, m.G_bw)
        dz[o + S_X_M] = m.A * z[o + S_X_M] + m.B * (m.d_p * u - h_m)
        # (9) controller states and the object's indentation
        dz[o + S_U] = u_dot
        dz[o + S_XI] = x_tilde
        dz[o + S_R] = r_dot if trk.track == 0 else 0.0
        dz[o + S_R_DOT] = x_d_ddot if trk.track == 0 else 0.0
        dz[o + S_ETA] = eta_dot
        out[i, O_Y_D] = x_d
        out[i, O_U] = u
        out[i, O_RES] = innovation
        out[i, O_MODE] = mode
        out[i, O_F_CMD] = F_cmd if mode == MODE_CONTACT else 0.0
        out[i, O_U_DOT] = u_dot
        out[i, O_STAT] = dsc[i, D_STAT]
        out[i, O_EXCESS] = dsc[i, D_EXCESS]
        out[i, O_CUSUM] = dsc[i, D_CUSUM]
    # (10) object, eq. (H5)-(H6), with the push
    P = signal_eval(psig, t)[0]
    object_rate(fx + P * hand.push_ex, fy + P * hand.push_ey, z, ob, dz)


@njit(**INLINE)
def object_rate(fx, fy, z, ob, dz):
    """Object rates into ``dz[Z_PX:Z_VY + 1]``, eqs. (H5)-(H6'): it yields to the net
    force ``(fx, fy)`` (mN) beyond the friction F_c (``ob`` the :class:`HandObject`)."""
    f_abs = math.sqrt(fx * fx + fy * fy)
    scale = max(0.0, 1.0 - ob.F_c / f_abs) if f_abs > 0.0 else 0.0
    if ob.mass > 0.0:
        dz[Z_PX] = z[Z_VX]
        dz[Z_PY] = z[Z_VY]
        dz[Z_VX] = (scale * fx - ob.c_s * z[Z_VX]) / ob.mass
        dz[Z_VY] = (scale * fy - ob.c_s * z[Z_VY]) / ob.mass
    else:
        dz[Z_PX] = scale * fx / ob.c_s
        dz[Z_PY] = scale * fy / ob.c_s
        dz[Z_VX] = 0.0
        dz[Z_VY] = 0.0


@njit(**INLINE)
def fit_update(d, x_m, h_m, u, i, m, det, dsc):
    """One recursive least-squares step of the deficit fit of finger ``i``; returns the
    statistic ``e / sqrt(sigma^2 + phi P phi^T)`` of the innovation ``e`` (sigmas).

    ``d = x_m - y`` (µm): the free-motion model's elongation less the measured tip.
    Under free motion with a model error in the span of the regressors and white
    sensor noise ``sigma``, the statistic is standard normal; the contact adds
    ``s_a F`` outside that span. A sample above ``FIT_GATE`` does not update the fit.
    ``m`` is the finger's model, ``det`` the :class:`Detection`.
    """
    phi = deficit_regressors(x_m, h_m, u, m)
    e = d
    for j in range(N_PHI):
        e -= phi[j] * dsc[i, D_TH + j]
    # P phi (P symmetric), and S = sigma^2 + phi P phi
    Pphi0 = 0.0
    Pphi1 = 0.0
    Pphi2 = 0.0
    Pphi3 = 0.0
    Pphi4 = 0.0
    for k in range(N_PHI):
        Pphi0 += dsc[i, D_P + k] * phi[k]
        Pphi1 += dsc[i, D_P + N_PHI + k] * phi[k]
        Pphi2 += dsc[i, D_P + 2 * N_PHI + k] * phi[k]
        Pphi3 += dsc[i, D_P + 3 * N_PHI + k] * phi[k]
        Pphi4 += dsc[i, D_P + 4 * N_PHI + k] * phi[k]
    Pphi = (Pphi0, Pphi1, Pphi2, Pphi3, Pphi4)
    S = det.sigma2
    for j in range(N_PHI):
        S += phi[j] * Pphi[j]
    stat = e / math.sqrt(S)
    dsc[i, D_STAT] = stat
    dsc[i, D_E] = e
    if stat < FIT_GATE:
        for j in range(N_PHI):
            dsc[i, D_TH + j] += Pphi[j] * e / S
            for k in range(N_PHI):
                dsc[i, D_P + N_PHI * j + k] -= Pphi[j] * Pphi[k] / S
    return stat


@njit(**INLINE)
def deficit_envelope(u, h_m, x_m_dot_max, f, s):
    """The largest free-motion deficit ``x_m - x`` (µm) that a true stage within
    ``model * [1 - s, 1 + s]`` (every one of d_p, A_bw, B_bw, G_bw, tau; ``s`` =
    ``Detection.spread``; ``f`` the :class:`Finger`, its ``model`` and ``tau``) can show
    at the model's voltage ``u`` (V) and hysteresis ``h_m`` (µm)
    on a monotone approach from rest, eq. (E1) of docs/hand.md 3.2::

        E = s d_p u + H(u; (1 + s) A_bw, (1 - s) beta) - h_m + s tau max |x_m_dot|

    with ``H(u; A, beta) = A / beta (1 - exp(-beta u))`` the rising branch of (1a),
    ``beta = B_bw + G_bw``. The branch term is clipped at 0 (conservative where the
    approach was not monotone)."""
    m = f.model
    u_p = max(u, 0.0)
    A_hi = (1.0 + s) * m.A_bw
    b_lo = (1.0 - s) * (m.B_bw + m.G_bw)
    H_hi = A_hi * u_p if abs(b_lo) * u_p < 1e-9 else A_hi / b_lo * -math.expm1(-b_lo * u_p)
    return s * m.d_p * u_p + max(0.0, H_hi - h_m) + s * f.tau * x_m_dot_max


@njit(**JIT)
def _events(t, z, hand, dsc, t_all, y_noise, out_res):
    """Mode switches at a step boundary (10 kHz at the default step); returns t_all.

    Contact, for ``Detection.n_debounce`` samples in a row (docs/hand.md 3.2): the
    trend-removed residual ``x_hat - y`` (the observer's free-motion
    prediction minus the measurement) above ``Detection.thresh`` and the deficit
    fit's statistic (D2) above ``Detection.z_thresh``; or the cumulative sum (E3) of
    the deficit's excess over the model-error envelope (E1) above
    ``EXCESS_LIMIT``, which a finger pressing from rest passes. The contact point ``g_hat`` is the
    measured position then, less the compression the residual already shows
    (estimator ``both``/``observer``). Bumpless: ``r, r_dot`` continue.
    """
    det = hand.det
    est = hand.est
    fl = hand.force
    tracking = hand.track.track != 0
    all_touch = True
    for i in range(N_FINGERS):
        o = N_FS * i
        f = hand.fingers[i]
        m = f.model
        mode = dsc[i, D_MODE]
        if mode == MODE_APPROACH and not tracking:
            # the free-motion deficit x_m - y against its fit on the model-error
            # directions (recursive least squares, prior FIT_PRIOR): a model error is
            # in their span, a contact (s_a F, growing with the indentation) is not
            y_k = z[o + S_X_HAT] - out_res[i]
            d = z[o + S_X_M] - y_k
            stat = fit_update(d, z[o + S_X_M], z[o + S_H_M], z[o + S_U], i, m, det, dsc)
            # the deficit beyond what any model error within the stated spread explains at
            # the current motion (E1): a contact, whatever the fit absorbed (a finger
            # already pressing at rest shows no jump and no misfit, docs/hand.md 3.2)
            x_m_dot = m.A * z[o + S_X_M] + m.B * (m.d_p * z[o + S_U] - z[o + S_H_M])
            dsc[i, D_XD_MAX] = max(dsc[i, D_XD_MAX], abs(x_m_dot))
            excess = (d - deficit_envelope(z[o + S_U], z[o + S_H_M], dsc[i, D_XD_MAX], f,
                                           det.spread)) / det.sigma
            dsc[i, D_EXCESS] = excess
            cusum = max(0.0, dsc[i, D_CUSUM] + excess - EXCESS_DRIFT)
            dsc[i, D_CUSUM] = cusum
            # the residual's own free-motion trend (model error makes it drift
            # with the position) is predicted one sample ahead and removed
            pred = dsc[i, D_LEVEL] + dsc[i, D_TREND]
            jump = out_res[i] - pred
            dsc[i, D_LEVEL] = pred + det.holt_a * jump
            dsc[i, D_TREND] += det.holt_b * jump
            res = jump
            by_fit = res > det.thresh and stat > det.z_thresh
            if by_fit or cusum > EXCESS_LIMIT:
                dsc[i, D_COUNT] += 1.0
            else:
                dsc[i, D_COUNT] = 0.0
            if dsc[i, D_COUNT] >= det.n_debounce:
                if not by_fit:
                    # confirmed by the envelope alone: the trend removal has absorbed the
                    # compression, the deficit against the model is s_a F (and model error)
                    res = d
                    dsc[i, D_E] = d
                dsc[i, D_MODE] = MODE_CONTACT
                dsc[i, D_T_DET] = t
                dsc[i, D_JUMP] = res
                # the measured position at detection (out_res = x_hat - y)
                y = z[o + S_X_HAT] - out_res[i]
                if est.kind == EST_STIFFNESS:
                    dsc[i, D_G_HAT] = y
                elif est.fit != 0:
                    # less the compression the fit's innovation shows (s_a F = e)
                    dsc[i, D_G_HAT] = y - dsc[i, D_E] / est.k_s_a_hat
                else:
                    # less the compression the jump already shows (s_a F = jump)
                    dsc[i, D_G_HAT] = y - res / est.k_s_a_hat
                # bumpless: eta starts where the reference is
                z[o + S_ETA] = z[o + S_R] - dsc[i, D_G_HAT]
                # free-motion model from here: the free elongation now is
                # y + s_a F = y + jump; its gain against the model's is what
                # the free approach showed (model error in d_p, A_bw, ...)
                x_free0 = y + res
                dsc[i, D_X_FREE0] = x_free0
                dsc[i, D_X_M0] = z[o + S_X_M]
                gamma = 1.0
                if abs(z[o + S_X_M]) > est.cal_min:
                    gamma = min(max(x_free0 / z[o + S_X_M], 0.5), 2.0)
                dsc[i, D_GAMMA] = gamma
        if dsc[i, D_MODE] == MODE_APPROACH:
            all_touch = False
        if dsc[i, D_MODE] == MODE_CONTACT and t >= fl.T_end:
            dsc[i, D_MODE] = MODE_RETRACT
        if dsc[i, D_MODE] == MODE_APPROACH and t >= fl.T_release:
            dsc[i, D_MODE] = MODE_RETRACT
    if est.norm != 0 and t_all < math.inf and dsc[0, D_K_EST] == 0.0:
        if dsc[0, D_K_SET] == 0.0:
            stiffness_snapshot(z, hand, dsc, out_res, D_K_F0, D_K_Y0)
            dsc[0, D_K_SET] = 1.0
        elif t >= t_all + K_EST_AT * fl.T_ramp:
            freeze_stiffness(z, hand, dsc, out_res)
    if all_touch and t_all == math.inf and not tracking:
        return t
    return t_all


@njit(**INLINE)
def stiffness_snapshot(z, hand, dsc, out_res, slot_F, slot_y):
    """``sum_i F_hat_i`` (mN) and ``sum_i y_i`` (µm) of the three fingers into
    ``dsc[0, slot_F]``, ``dsc[0, slot_y]``."""
    sum_y = 0.0
    sum_F = 0.0
    for i in range(N_FINGERS):
        o = N_FS * i
        y = z[o + S_X_HAT] - out_res[i]
        sum_y += y
        sum_F += force_estimate(y, z[o + S_X_M], dsc, i, hand.est, z[o + S_H_M], z[o + S_U],
                                hand.fingers[i].model)
    dsc[0, slot_F] = sum_F
    dsc[0, slot_y] = sum_y


@njit(**INLINE)
def freeze_stiffness(z, hand, dsc, out_res):
    """The grasp's contact stiffness between the snapshot taken when all fingers
    touched and now, ``k_est = Delta sum_i F_hat_i / Delta sum_i y_i`` (mN/µm;
    the object's displacement cancels, ``sum_i e_i = 0``, docs/hand.md 3.5, and so
    do the contact points' errors, which a ratio of totals would divide by the
    press), clipped to ``[k_hat / 5, k_hat]``, into every finger's ``D_K_EST``.

    Only a softer object than assumed changes the gain: a stiffer one already runs
    the loop faster than ``K_F`` and meets its targets, and a viscous object reads
    stiffer during the ramp than it is at the hold (its damping carries part of the
    force), so an upward estimate would slow the loop exactly where it must not."""
    F0 = dsc[0, D_K_F0]
    y0 = dsc[0, D_K_Y0]
    stiffness_snapshot(z, hand, dsc, out_res, D_K_F0, D_K_Y0)
    dF = dsc[0, D_K_F0] - F0
    dy = dsc[0, D_K_Y0] - y0
    k = hand.est.k_hat
    k_est = k
    if dy > 0.0 and dF > 0.0:
        k_est = min(max(dF / dy, 0.2 * k), k)
    for i in range(N_FINGERS):
        dsc[i, D_K_EST] = k_est


@njit(**JIT)
def integrate_hand(z0, dt, n_steps, record_every, a, b, c, hand, dsc, noise, bound,
                   rec_t, rec_z, rec_o, z_end, info, fsig, psig):
    """Fixed-step Runge-Kutta (tableau ``a, b, c``) of :func:`hand_rhs` with events.

    ``noise[k, i]`` is finger ``i``'s sensor noise over step ``k`` (µm; one
    row per step plus one). Writes every ``record_every`` steps into
    ``rec_t``, ``rec_z`` and ``rec_o`` (rows, 3, ``N_O``); ``info`` receives
    ``[t_all]``. ``hand`` is the :class:`Hand` record. Returns (rows written, status,
    time reached).
    """
    s = b.shape[0]
    K = np.zeros((s, N_Z))
    z = z0.copy()
    zs = np.empty(N_Z)
    out = np.zeros((N_FINGERS, N_O))
    res = np.zeros(N_FINGERS)
    hold = np.zeros((N_FINGERS, 2))
    u_dot_prev = np.zeros(N_FINGERS)
    sampled = hand.samp.sampled != 0
    delayed = hand.samp.delay != 0
    # use_hold is a runtime bool at every call of hand_rhs (the caller from Python passes one
    # too): the literals False and True would each be a signature of their own
    # (Literal[bool](False), Literal[bool](True), bool), three compilations of one physics
    no_hold = hand.samp.sampled < 0     # False, but computed: not a literal
    t_all = math.inf
    n_rec = 0
    t = 0.0
    status = STATUS_OK
    for k in range(n_steps + 1):
        t = k * dt
        y_noise = noise[k]
        # outputs at the step's start, then the events they trigger
        hand_rhs(t, z, hand, dsc, t_all, y_noise, hold, no_hold, K[0], out, fsig, psig)
        for i in range(N_FINGERS):
            res[i] = out[i, O_RES]
        t_all = _events(t, z, hand, dsc, t_all, y_noise, res)
        hand_rhs(t, z, hand, dsc, t_all, y_noise, hold, no_hold, K[0], out, fsig, psig)
        if sampled:
            # the sample y_k and the rate the law computes from it, held over the
            # step (after a one-sample computation delay if asked)
            for i in range(N_FINGERS):
                hold[i, 0] = out[i, O_Y]
                if delayed:
                    hold[i, 1] = u_dot_prev[i]
                    u_dot_prev[i] = out[i, O_U_DOT]
                else:
                    hold[i, 1] = out[i, O_U_DOT]
            hand_rhs(t, z, hand, dsc, t_all, y_noise, hold, sampled, K[0], out, fsig, psig)
        if k % record_every == 0:
            rec_t[n_rec] = t
            rec_z[n_rec] = z
            rec_o[n_rec] = out
            n_rec += 1
        if k == n_steps:
            break
        for st in range(1, s):
            for j in range(N_Z):
                acc = 0.0
                for m in range(st):
                    acc += a[st, m] * K[m, j]
                zs[j] = z[j] + dt * acc
            hand_rhs(t + c[st] * dt, zs, hand, dsc, t_all, y_noise, hold, sampled, K[st],
                     out, fsig, psig)
        bad = False
        for j in range(N_Z):
            acc = 0.0
            for m in range(s):
                acc += b[m] * K[m, j]
            z[j] += dt * acc
            if not math.isfinite(z[j]):
                bad = True
                status = STATUS_NONFINITE
            elif abs(z[j]) > bound:
                bad = True
                status = STATUS_BOUND
        if bad:
            t = (k + 1) * dt
            break
    z_end[:] = z
    info[0] = t_all
    return n_rec, status, t


# ======================================================================================
# the grasp on the sampled-data (digital) loop of ``piezoloop.digital``
# ======================================================================================

REF_LEN = 9
"""Length of the reference's signal pack in each controller pack (one quadratic piece)."""
ANCHOR_BACK, ANCHOR_WINDOW = 5, 10
"""Digital loop: the free-motion gain is fitted on the ANCHOR_WINDOW samples that end
ANCHOR_BACK samples before the detection (before the contact began)."""
OBJ_SLOTS = (S_DELTA, N_FS + S_DELTA, 2 * N_FS + S_DELTA, Z_PX, Z_PY, Z_VX, Z_VY)


@njit(**INLINE)
def _object_rhs(xs, z, hand, dz, P):
    """Rates of the indentations and the object (eqs. (H2)-(H6')) with the fingers'
    free elongations ``xs`` (µm) and the push ``P`` (mN) given; ``dz`` receives them in
    the ``OBJ_SLOTS``."""
    fx = 0.0
    fy = 0.0
    for i in range(N_FINGERS):
        o = N_FS * i
        f = hand.fingers[i]
        ex = f.e_x
        ey = f.e_y
        F, delta_dot = contact_force(xs[i], f.gap, z[Z_PX] * ex + z[Z_PY] * ey,
                                     z[o + S_DELTA], hand.obj)
        dz[o + S_DELTA] = delta_dot
        fx -= F * ex
        fy -= F * ey
    object_rate(fx + P * hand.push_ex, fy + P * hand.push_ey, z, hand.obj, dz)


@njit(**JIT)
def _finger_apply(ps, pp, u_cmd):
    """``_digital_kernels._plant_apply`` behind a call: that one is ``LEAF`` (LLVM pastes
    it, with every registered model's advance, into its caller), which the sampled loop's
    drivers want and the hand's sample, three fingers and an object's RK4, does not: the
    same bits and run time (0.112 against 0.111-0.117 s for the realistic grasp), and LLVM
    optimises the advance once instead of again inside :func:`integrate_hand_digital`."""
    return DK._plant_apply(ps, pp, u_cmd)


@njit(**JIT)
def integrate_hand_digital(z, n_samples, n_obj, hand, dsc, ps, pp, cs, cp, fm, noise,
                           bound, rec_t, rec_z, rec_o, info, fsig, psig):
    """The grasp on the sampled-data loop of ``piezoloop.digital``, one row per sample.

    Parameters
    ----------
    z : ndarray (N_Z,)
        Hand state (the continuous layout; updated in place): the object, the
        indentations, and per finger mirrors of the plant and controller states
        (``S_X`` the free elongation after creep and modes, ``S_H``, ``S_X_HAT``,
        ``S_H_HAT``, ``S_U`` the applied level, ``S_XI``) beside the hand's own
        controller states (``S_R``, ``S_R_DOT``, ``S_ETA``, ``S_X_M``, ``S_H_M``).
    n_samples : int
        Samples t_k = k Ts, k = 0 ... n_samples - 1.
    n_obj : int
        RK4 substeps of the object per sample.
    hand : Hand
        The hand's record (as :func:`integrate_hand`).
    dsc : ndarray
        The discrete state (as :func:`integrate_hand`).
    ps : ndarray (3, .)
        Each finger's plant state (``_digital_kernels.PS_*``).
    pp : tuple of 3 Plant
        Each finger's plant record (``_digital_kernels.Plant``, one type for the three).
    cs, cp : ndarray (3, .)
        Each finger's controller state and pack (``CS_*``, ``CP_*``); the pack's
        reference is one quadratic piece (``REF_LEN`` slots) rewritten every sample.
    fm : ndarray (3, n_m * n_m + 2 n_m)
        Each finger's free-motion model, linear part: ZOH ``Phi`` (row-major),
        ``Gam`` (the column of v), output row (``piezoloop.digital.linear_plant``
        of the model's tau and the creep the controller knows), n_m states.
    noise : ndarray (n_samples, 3)
        Sensor noise, µm.
    bound : float
        |z| beyond it stops the run.
    rec_t, rec_z, rec_o : ndarray
        Records (n_samples rows).
    info : ndarray (1,)
        Receives ``[t_all]``.

    Returns
    -------
    (rows written, status)

    Notes
    -----
    Per sample, per finger: (1) the free elongation ``x`` of the digital plant
    (stage, creep, modes; ``_digital_kernels._plant_output``) and the contact,
    eqs. (H1)-(H4): the ADC reads ``y = x - s_a F`` plus noise
    (``_digital_kernels.quantise``); (2) the force estimate, the centring rate
    and the reference generator on that sample; (3) the reference's value,
    rate and acceleration become the law's reference for this sample, and the
    digital corrected law (``_digital_kernels._controller_step``, observer
    driven by the applied voltage) returns the command; (4) the observer's
    residual ``x_hat - y`` drives the contact events (:func:`_events`; they act
    from the next sample); (5) the command enters the plant's delay line,
    DAC, slew and limits and the plant advances over the sample
    (``_digital_kernels._plant_apply``); the free-motion model follows the
    applied level, (1a) exactly across its jump (``bw_jump``), (1b) and the
    known creep by their ZOH; at a detection its gain is refitted on the
    samples before the contact began, ``x_free = gamma x_m`` with
    ``gamma = mean(y) / mean(x_m)`` over them (the residual's jump at
    detection, which the continuous loop uses, is already partly absorbed by
    the faster digital observer); (6) the reference generator and the force and centring integrators
    advance (exact for the quadratic the law saw); (7) the object and the
    indentations, RK4 with the free elongations linear over the sample.
    """
    Ts = pp[0].Ts
    o_ref = DK.CP_REF
    # views without reference counts (``_jit.borrowed``): no locked count update around
    # the fingers' steps and plant advances at every sample
    z, dsc, ps, cs, cp = borrowed(z), borrowed(dsc), borrowed(ps), borrowed(cs), borrowed(cp)
    fm, noise = borrowed(fm), borrowed(noise)
    rec_t, rec_z, rec_o = borrowed(rec_t), borrowed(rec_z), borrowed(rec_o)
    out = np.zeros((N_FINGERS, N_O))
    res = np.zeros(N_FINGERS)
    x0 = np.zeros(N_FINGERS)
    x1 = np.zeros(N_FINGERS)
    xs = np.zeros(N_FINGERS)
    r_ddot = np.zeros(N_FINGERS)
    eta_dot = np.zeros(N_FINGERS)
    K = np.zeros((4, N_Z))
    zs = z.copy()
    n_m = int(round(math.sqrt(fm.shape[1] + 1.0))) - 1   # n^2 + 2n = fm columns
    xm = np.zeros((N_FINGERS, n_m))
    tmp = np.zeros(n_m)
    n_ring = ANCHOR_BACK + ANCHOR_WINDOW
    y_ring = np.zeros((N_FINGERS, n_ring))
    xm_ring = np.zeros((N_FINGERS, n_ring))
    lvl = np.zeros(N_FINGERS)
    lvl_prev = np.zeros(N_FINGERS)
    t_all = math.inf
    status = STATUS_OK
    n_done = 0
    for k in range(n_samples):
        t = k * Ts
        F_cmd, _, F_ff = force_command(t, t_all, hand.force, fsig)
        all_in = t_all < math.inf and t < hand.force.T_end
        # (1) contact and the sensor
        for i in range(N_FINGERS):
            o = N_FS * i
            f = hand.fingers[i]
            # the level applied over [t_{k-1}, t_k), which the free-motion model (x_m, h_m)
            # has followed: the regressors of the deficit fit (calibrate="fit") at t_k
            z[o + S_U] = ps[i, DK.PS_LEVEL]
            x = DK._plant_output(ps[i], pp[i], 0)
            x_s = DK._plant_output(ps[i], pp[i], 1)
            x0[i] = x
            z[o + S_X] = x
            ex = f.e_x
            ey = f.e_y
            F = contact_force(x, f.gap, z[Z_PX] * ex + z[Z_PY] * ey, z[o + S_DELTA],
                              hand.obj)[0]
            adc = pp[i].adc
            y = DK.quantise(x_s - hand.obj.s_a * F + noise[k, i], adc.lo, adc.hi, adc.q)
            # (2) force estimate from position only
            F_hat = force_estimate(y, z[o + S_X_M], dsc, i, hand.est, z[o + S_H_M], z[o + S_U],
                                   f.model)
            if dsc[i, D_MODE] != MODE_CONTACT:
                F_hat = 0.0
                all_in = False
            out[i, O_Y] = y
            out[i, O_F] = F
            out[i, O_F_HAT] = F_hat
        cx_dot, cy_dot = centring_rate(all_in, out, dsc, hand)
        F_mean = regulated_force(all_in, out, hand.force)
        for i in range(N_FINGERS):
            o = N_FS * i
            mode = dsc[i, D_MODE]
            r = z[o + S_R]
            r_dot = z[o + S_R_DOT]
            F_reg = out[i, O_F_HAT] if math.isnan(F_mean) else F_mean
            r_ddot[i], eta_dot[i] = grasp_reference(i, mode, r, r_dot, z, out[i, O_Y],
                                                    out[i, O_F_HAT], F_reg, F_cmd, F_ff,
                                                    hand.fingers[i], hand, dsc)
            # (3) the law's reference over this sample: r + r_dot tau + r_ddot tau^2 / 2
            c = cp[i]
            c[o_ref + 4] = cs[i, DK.CS_K] * c[DK.CP_TS]
            c[o_ref + 5] = c[o_ref + 4] + Ts
            c[o_ref + 6] = 0.5 * r_ddot[i]
            c[o_ref + 7] = r_dot
            c[o_ref + 8] = r
            level_prev = ps[i, DK.PS_LEVEL]
            u_cmd = DK._controller_step(cs[i], c, out[i, O_Y], level_prev)
            z[o + S_X_HAT] = cs[i, DK.CS_X_HAT]
            z[o + S_H_HAT] = cs[i, DK.CS_H_HAT]
            z[o + S_XI] = cs[i, DK.CS_XI]
            z[o + S_H] = ps[i, DK.PS_H]
            z[o + S_U] = level_prev
            res[i] = cs[i, DK.CS_X_HAT] - out[i, O_Y]
            out[i, O_Y_D] = r
            out[i, O_U] = level_prev
            out[i, O_RES] = res[i]
            out[i, O_MODE] = mode
            out[i, O_F_CMD] = F_cmd if mode == MODE_CONTACT else 0.0
            out[i, O_U_DOT] = cs[i, DK.CS_U_DOT]
            out[i, O_STAT] = dsc[i, D_STAT]
            out[i, O_EXCESS] = dsc[i, D_EXCESS]
            out[i, O_CUSUM] = dsc[i, D_CUSUM]
            # (5) delay line, amplifier, plant over [t_k, t_{k+1})
            level = _finger_apply(ps[i], pp[i], u_cmd)
            x1[i] = DK._plant_output(ps[i], pp[i], 0)
            lvl_prev[i] = level_prev
            lvl[i] = level
            # the sample and the free-motion model at t_k, for the anchor
            y_ring[i, k % n_ring] = out[i, O_Y]
            xm_ring[i, k % n_ring] = z[o + S_X_M]
        rec_t[k] = t
        rec_z[k] = z
        rec_o[k] = out
        n_done = k + 1
        # (4) contact events on this sample's residual (effective from the next one)
        modes_before = dsc[:, D_MODE].copy()
        t_all = _events(t, z, hand, dsc, t_all, noise[k], res)
        for i in range(N_FINGERS):
            o = N_FS * i
            if (modes_before[i] == MODE_APPROACH and dsc[i, D_MODE] == MODE_CONTACT
                    and k >= n_ring - 1):
                # refit the free-motion gain on samples before the contact began
                sy = 0.0
                sx = 0.0
                for j in range(ANCHOR_WINDOW):
                    q = (k - ANCHOR_BACK - j) % n_ring
                    sy += y_ring[i, q]
                    sx += xm_ring[i, q]
                gamma = 1.0
                if abs(sx) > hand.est.cal_min * ANCHOR_WINDOW:
                    gamma = min(max(sy / sx, 0.5), 2.0)
                dsc[i, D_GAMMA] = gamma
                dsc[i, D_X_FREE0] = 0.0
                dsc[i, D_X_M0] = 0.0
            # free-motion model (1a)-(1b) + known creep in the finger's model, open
            # loop from rest, driven by the applied level
            md = hand.fingers[i].model
            h_m = DK.bw_jump(z[o + S_H_M], lvl[i] - lvl_prev[i], md.A_bw, md.B_bw, md.G_bw)
            z[o + S_H_M] = h_m
            v_m = md.d_p * lvl[i] - h_m
            acc_out = 0.0
            for a in range(n_m):
                acc = fm[i, n_m * n_m + a] * v_m
                for b in range(n_m):
                    acc += fm[i, n_m * a + b] * xm[i, b]
                tmp[a] = acc
            for a in range(n_m):
                xm[i, a] = tmp[a]
                acc_out += fm[i, n_m * n_m + n_m + a] * tmp[a]
            z[o + S_X_M] = acc_out
        # (6) reference generator, force integrator, centring
        for i in range(N_FINGERS):
            o = N_FS * i
            z[o + S_R] += Ts * z[o + S_R_DOT] + 0.5 * Ts * Ts * r_ddot[i]
            z[o + S_R_DOT] += Ts * r_ddot[i]
            z[o + S_ETA] += Ts * eta_dot[i]
        z[Z_CX] += Ts * cx_dot
        z[Z_CY] += Ts * cy_dot
        # (7) object and indentations: RK4, free elongations linear over the sample
        h_o = Ts / n_obj
        for j in range(n_obj):
            for st in range(4):
                cst = 0.0 if st == 0 else (0.5 if st < 3 else 1.0)
                P = signal_eval(psig, t + (j + cst) * h_o)[0]
                for m in OBJ_SLOTS:
                    zs[m] = z[m] + (0.0 if st == 0 else cst * h_o * K[st - 1, m])
                frac = (j + cst) / n_obj
                for i in range(N_FINGERS):
                    xs[i] = x0[i] + frac * (x1[i] - x0[i])
                _object_rhs(xs, zs, hand, K[st], P)
            for m in OBJ_SLOTS:
                z[m] += h_o / 6.0 * (K[0, m] + 2.0 * K[1, m] + 2.0 * K[2, m] + K[3, m])
        for j in range(N_Z):
            if not math.isfinite(z[j]):
                status = STATUS_NONFINITE
            elif abs(z[j]) > bound:
                status = STATUS_BOUND
        if status != STATUS_OK:
            break
    info[0] = t_all
    return n_done, status


# Last step of the import: drop this module's cached kernels if its sources changed.
from . import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
