"""Compiled kernels of the sampled-data (digital) loop: plant blocks and the digital law.

A separate module from ``_kernels.py`` only to avoid a merge conflict while
that module is refactored; it uses the same numba options (``JIT``,
``INLINE``) and helpers (``sgn``, ``bouc_wen_rate``) imported from there.

Notation (Flores & Rakotondrabe 2021; ``docs/digital.md``)::

    dh/du = A_bw - B_bw sgn(du) h - G_bw |h|            (1a) in the voltage domain
    x_dot = A x + B v + delta_x,  v = d_p u - h,        (1b), A = -1/tau, B = 1/tau

Sample k is at ``t_k = k Ts``. The applied voltage is a zero-order-hold
staircase (optionally lagged by a first-order amplifier bandwidth); across a
staircase jump ``h`` is advanced exactly by :func:`bw_jump`, between jumps
the linear part (stage (1b), creep branches, structural modes, sensor
filter) by its exact ZOH matrices. The true plant may instead be a
Prandtl-Ishlinskii hysteresis (``Plant.kind``, ``docs/models.md`` (P1)-(P2))::

    p_i <- max(u - r_i, min(u + r_i, p_i)),  v = sum_i w_i p_i     exact along a monotone u

moved along the same staircase (:func:`_plant_advance_pi`); the controllers
keep their Bouc-Wen model. Units: µm, V, s.

The plant's parameters are one record, :class:`Plant` (a NamedTuple passed by
value: the true model's constants, :class:`Amp`, :class:`Adc`, the disturbance
:class:`Sine` s, the ZOH matrices as array fields), built once by
``digital.plant_record``; its state is a flat float64 array, ``ps[PS_*]``, written
every sample. The controller's pack and state stay flat arrays, ``cp[CP_*]`` and
``cs[CS_*]``: ``Controller.step`` passes them from Python at every call, and a record
of ~80 floats costs microseconds to unbox where an array costs a fraction of one
(docs/digital.md). Two arrays per block, not one per parameter group: every array a
kernel passes costs a reference count per call (measured: a plant step with
six array arguments 60-110 ns, with two 20-30 ns).
"""

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from ._jit import LEAF, borrowed
from ._kernels import (INLINE, JIT, LawGains, LawModel, bouc_wen_rate,  # noqa: F401
                       corrected_law, plant_advance, published_law, sgn)

SIG_SINES, SIG_PPOLY = 0, 1  # signal pack layouts (docs/architecture.md, "Signals"; as signals.py)

# --- controller pack -----------------------------------------------------------------
CP_D_P, CP_A_BW, CP_B_BW, CP_G_BW, CP_A, CP_B = 0, 1, 2, 3, 4, 5        # the model
CP_KAPPA_1, CP_KAPPA_I, CP_LAMBDA_D, CP_THETA2_B, CP_B_MIN, CP_H_SAT = 6, 7, 8, 9, 10, 11
CP_TS, CP_DELAY = 12, 13
CP_U_MIN, CP_U_MAX, CP_SLEW, CP_DAC_Q = 14, 15, 16, 17      # amplifier model (V, V/s, V)
CP_PHI = 18          # 4 slots: observer ZOH transition, row-major 2 x 2
CP_GAM = 22          # 4 slots: observer ZOH input matrix for (u, y), row-major 2 x 2
CP_DITHER_AMP, CP_DITHER_W, CP_DITHER_LO, CP_DITHER_HI = 26, 27, 28, 29
CP_B_WARN, CP_B_WARN_INV, CP_STEP_CLAMP = 30, 31, 32
CP_OBS_COMMAND, CP_NO_FREEZE = 33, 34   # ablations: observer fed the command; xi never frozen
CP_LAW, CP_K_1, CP_K_2 = 35, 36, 37     # LAW_*; the published law's (21) gains
CP_Y_MIN, CP_Y_MAX = 38, 39             # a measurement outside [y_min, y_max] (µm) is a fault
CP_PREVIEW, CP_PRED_A, CP_PRED_B = 40, 41, 42   # 1: the law at t + delay Ts (predicted);
#                                                  the model (1b) over one sample, ZOH
CP_PREVIEW_T = 43    # preview of the reference (s) with CP_PREVIEW
CP_NOTCH = 44        # 1: the innovation y - x_hat through the notch (filtered Smith predictor)
CP_NB0, CP_NB1, CP_NB2, CP_NA1, CP_NA2 = 45, 46, 47, 48, 49    # its biquad (baselines.notch)
CP_MIDPOINT = 50     # 1: the command is the law's voltage at mid-sample, u + Ts u_dot / 2
CP_ROT, CP_ROT_C, CP_ROT_S = 51, 52, 53   # 1: the reference is one sine, its phase advanced
#                                            by a rotation (cos, sin of w Ts) a sample (3r)
CP_INV_TS = 54       # 1 / Ts (1/s): the command's rate without a division
CP_ROT_PC, CP_ROT_PS = 55, 56   # (3r) with CP_PREVIEW: cos, sin of w CP_PREVIEW_T
CP_IM_N, CP_IM_G = 57, 58   # (3i) internal model: lines in use (0: off); input gain 2 g Ts
CP_DOB_A, CP_DOB_IB, CP_DOB_XI = 59, 60, 61   # (1d) disturbance observer: its filter's
#                     1 - exp(-w_d Ts) (0: off), 1 / CP_PRED_B, and B / kappa_I (the law's
#                     v_d takes the estimate through its integral's slot)
CP_DAC_INV_Q, CP_DAC_N_MAX = 62, 63   # the controller's DAC model (model_level): 1 / dac_q
#                     and the top code (hi - lo)/q - 1 rounded (0, 0 without a DAC)
CP_FF = 64           # (3f) 1: the two-degree-of-freedom feedforward (``Gains.two_dof``)
CP_OBS_MID_Y = 65    # 1: the observer (1) holds (y_{k-1} + y_k) / 2 over the sample (1y)
CP_GOV = 66          # (3g) the feasible-reference governor: the fraction of the slew limit the
#                     law's reference may ask for (``Gains.ref_slew``; 0: off)
CP_SLEW_HOLD = 67    # (4h) 1: the disturbance observer and the internal model held after a
#                     slew-clamped sample (``Gains.slew_hold``)
CP_PR, CP_PR_T, CP_PR_EMIN = 68, 69, 70   # (3v) the pre-reversal: its amplitude as a
#                     fraction of the edge just ended (``Gains.pre_reverse``; 0: off), its
#                     duration (s), and the error (a fraction of the edge) below which it
#                     is not made
CP_NS_ON = 71        # (4q) 1: the command requantised to the DAC's codes, its error fed back
CP_NS = 72           # NS_MAX slots: the taps c_j of (4q), NTF(z) = 1 + c_1 z^-1 + c_2 z^-2
NS_MAX = 2
CP_IM = CP_NS + NS_MAX           # IM_MAX x 3 slots: each line's (cos, sin) of w Ts and w (rad/s)
IM_MAX = 8
"""Most lines of the internal model (3i): 2 state slots and 3 pack slots each."""
CP_REF = CP_IM + 3 * IM_MAX   # the reference's signal pack follows

# --- the law of the step (CP_LAW) ------------------------------------------------------
LAW_CORRECTED, LAW_PUBLISHED = 0, 1
N_CP_FIXED = CP_REF

# --- controller state ----------------------------------------------------------------
CS_X_HAT, CS_H_HAT, CS_U, CS_XI, CS_K = 0, 1, 2, 3, 4
CS_Y_PREV, CS_U_APPLIED, CS_U_NEXT, CS_SAT, CS_U_DOT = 5, 6, 7, 8, 9
CS_Y_D, CS_H_D = 10, 11
CS_FAULTS = 12       # samples not used: measurement not finite or out of range, or no finite law
CS_N1, CS_N2 = 13, 14    # the innovation notch's state (direct form II transposed)
CS_SIN, CS_COS, CS_ROT_K, CS_ROT_LEFT = 15, 16, 17, 18   # (3r): sin, cos of the reference's
#                     phase at sample CS_ROT_K, rotations left before the next exact sin, cos
CS_J_H0, CS_J_DU, CS_J_H1 = 19, 20, 21   # (2p): the preview's first jump, h0 and du -> h1,
#                     which is the next sample's observer jump (1) when the level is modelled
CS_DOB = 22          # (1d): the disturbance observer's estimate w_hat (µm of v)
CS_FF_H = 23         # (3f): the feedforward's model hysteresis h_f, along its own voltage (µm)
CS_GOV_R = 24        # (3g): the governor's reference r (µm) at the last sample's law time
CS_SLEWED = 25       # (4h): 1 when the last sample's slew clamp cut the law's rate
CS_PR_REST, CS_PR_MOVING, CS_PR_T0, CS_PR_AMP = 26, 27, 28, 29   # (3v): the reference's
#                     last level at rest (µm), 1 while it moves, the pre-reversal's start
#                     (s, the law's time) and its signed amplitude (µm; 0: none)
CS_PR_EMAX = 30      # (3v): the largest measured error of the move so far (µm)
CS_NS = 31           # (4q): NS_MAX slots, the requantised command's last two DAC errors, newest first
CS_IM = CS_NS + NS_MAX           # (3i): IM_MAX x 2 slots, each line's phasor (p, q), c = p
CS_BUF = CS_IM + 2 * IM_MAX   # delay_samples slots: commands not yet applied, oldest first
N_CS_FIXED = CS_BUF

# --- the plant record: true hysteresis, amplifier, sensor, disturbance, linear part --
class Amp(NamedTuple):
    """The amplifier the plant sees (``digital.Amplifier.pack``): limits ``u_min``,
    ``u_max`` (V), ``slew`` (V/s), DAC quantum ``dac_q`` (V), bandwidth ``wc`` (rad/s; 0:
    none)."""

    u_min: float
    u_max: float
    slew: float
    dac_q: float
    wc: float


class Adc(NamedTuple):
    """The sensor's converter (``digital.Sensor.pack``): range ``lo``, ``hi`` and quantum
    ``q`` (µm)."""

    lo: float
    hi: float
    q: float


class Sine(NamedTuple):
    """One disturbance input ``offset + amplitude sin(omega t + phase)`` (µm/s, rad/s,
    rad): ``delta_x`` or ``delta_h`` of ``params.Disturbance``."""

    offset: float
    amplitude: float
    omega: float
    phase: float


class Plant(NamedTuple):
    """The sampled plant's parameters, passed by value (``digital.plant_record``).

    ``d_p, A_bw, B_bw, G_bw`` of (1a)-(1b) (a Prandtl-Ishlinskii plant: the controller
    model's ``d_p``; a model without them: 0); the amplifier ``amp`` and converter ``adc``;
    ``Ts`` (s), ``n_sub`` substeps a sample, ``dts = Ts / n_sub`` (s), ``n`` linear states,
    ``delay`` samples; ``delta_x``, ``delta_h`` the disturbance; ``kind`` the model's
    kernel code (``models.KERNEL_KIND``), ``n_op`` its plays (Prandtl-Ishlinskii, else 0).
    ``mat`` holds the arrays, one after the other: the ZOH matrices of a substep ``Phi``
    (n x n, row-major, at 0), ``Gam`` (n x 2, inputs v and delta_x, at ``o_gam``), the
    output rows ``c_pos`` (true position, at ``o_pos``) and ``c_sens`` (sensed, at
    ``o_sens``), the model's own part at ``o_own`` (its ``sampled_part``: a
    Prandtl-Ishlinskii plant's thresholds r (n_op, V) then weights w (n_op, µm/V); the
    generalized Bouc-Wen's ``GP_*``; Dahl's ``DP_*``). One array, not five: with five
    array fields the sampled loop ran 1.18-1.42x slower (each array a record carries is
    reference counted where a kernel reads it; ``benchmarks/digital.py --kernels``,
    docs/digital.md section 12). The plant's state stays an array ``ps[PS_*]`` (it is
    written every sample).
    """

    d_p: float
    A_bw: float
    B_bw: float
    G_bw: float
    amp: Amp
    adc: Adc
    Ts: float
    n_sub: int
    dts: float
    n: int
    delay: int
    delta_x: Sine
    delta_h: Sine
    kind: int
    n_op: int
    mat: np.ndarray
    o_gam: int
    o_pos: int
    o_sens: int
    o_own: int


# --- the true plant's hysteresis (Plant.kind; the codes of _kernels.KIND_*) ---------------
PLANT_BOUC_WEN, PLANT_PRANDTL_ISHLINSKII = 0, 2

# --- plant state -------------------------------------------------------------------------
PS_H, PS_U_A, PS_LEVEL, PS_K = 0, 1, 2, 3   # h (µm), amplifier output, staircase level (V)
PS_S = 4             # linear state (n), then work storage (n), then the delay line, then
                     # the model's own states (a Prandtl-Ishlinskii plant's plays p, n_op, V)
N_PS_FIXED = PS_S

# --- driver records (rows of rec: one quantity over the samples a row) ----------------
R_Y, R_Y_MEAS, R_Y_D, R_U_CMD, R_U, R_U_DOT, R_H, R_X, R_X_HAT, R_H_HAT, R_XI, R_H_D = range(12)
N_REC = 12


def new_record(n):
    """An empty record of ``n`` samples for the sampled drivers, ``(N_REC, n)``: each
    quantity contiguous, so the Result's columns and the metrics read contiguous arrays
    (strided columns of an ``(n, N_REC)`` record made ``sampled._wrap`` 2x slower)."""
    return np.empty((N_REC, n))


STATUS_OK, STATUS_NONFINITE, STATUS_BOUND = 0, 1, 2

ROT_EXACT_EVERY = 32.0
"""(3r): a single-sine reference's sin and cos are libm's at every 32nd sample (and after
any sample that was not the previous one plus one), a rotation by (cos, sin)(w Ts) from the
last sample's in between. Each rotation adds at most about 3 ulps of 1 to each of the pair
(four products and two sums of terms of magnitude <= 1, plus the rounding of the two
constants), so the 31 rotations (32 with the preview's) stay within 32 * 3 * 2^-53 = 1.1e-14
of the exact values; libm's own values of the rounded argument ``w t + phase`` differ from
those by 2 ulps of the argument: ``tests/test_digital.py::
test_the_rotated_reference_stays_within_its_bound_of_libm``.
The rotation replaces a sin and a cos a sample (about 20 ns of the exported C's step of
about 85, docs/deploy.md)."""


# ======================================================================================
# plant blocks
# ======================================================================================

@njit(**LEAF)
def bw_jump(h, du, A_bw, B_bw, G_bw):
    """Bouc-Wen state after the voltage moves monotonically by ``du`` (V): eq. (1a) exactly.

    Parameters
    ----------
    h : float
        Hysteresis state before the move, µm.
    du : float
        Voltage change, V (any sign; the path is monotone).
    A_bw, B_bw, G_bw : float
        Bouc-Wen parameters (µm/V, 1/V, 1/V).

    Returns
    -------
    float
        h after the move, µm.

    Notes
    -----
    (1a) is rate independent: with ``rho = |du|``, ``s = sgn(du)`` and
    ``sigma = sgn(h)``, ``dh/drho = s A_bw - (B_bw + s sigma G_bw) h``, linear in
    ``h`` inside a region of constant ``sigma``. So

        h(rho) = h_0 + (a - k h_0) (1 - exp(-k rho)) / k,   a = s A_bw,  k = B_bw + s sigma G_bw

    (``h_0 + a rho`` for ``k = 0``). When ``h`` reaches 0 inside the move,
    at ``rho_0`` with ``exp(-k rho_0) = -(a/k) / (h_0 - a/k)`` (``-h_0/a`` for
    ``k = 0``), the rest of the move continues from 0 in the region
    ``sigma = sgn(a)``; from 0 the flow moves away from 0, so it crosses at
    most once.
    """
    if du == 0.0:
        return h
    s = 1.0 if du > 0.0 else -1.0
    rho = abs(du)
    a = s * A_bw
    # (1) region of the start; at h = 0 the flow decides (dh/drho = a there)
    sigma = sgn(h)
    if sigma == 0.0:
        sigma = sgn(a)
    k = B_bw + s * sigma * G_bw
    h_end = _bw_segment(h, a, k, rho)
    # (2) inside one region the solution is monotone: h reached 0 iff its sign changed
    if h == 0.0 or h_end * sigma > 0.0:
        return h_end
    if k == 0.0:
        rho_0 = -h / a
    else:
        h_eq = a / k
        rho_0 = -math.log(-h_eq / (h - h_eq)) / k
    # (3) cross zero, then continue in the region of sgn(a)
    rho = max(rho - rho_0, 0.0)
    sigma = sgn(a)
    return _bw_segment(0.0, a, B_bw + s * sigma * G_bw, rho)


@njit(**INLINE)
def _bw_segment(h, a, k, rho):
    """h after a length ``rho`` of dh/drho = a - k h: h + (a - k h)(1 - e^(-k rho))/k.

    Written with ``expm1``, which keeps every digit for small ``k rho``.
    """
    x = k * rho
    if x == 0.0:
        return h + a * rho
    return h + (a - k * h) * (-math.expm1(-x)) / k


MODEL_SERIES_SHORT = 2.0 ** -10
"""|k rho| up to which :func:`model_jump` sums (1 - e^(-x))/x to x^4 (see there)."""
MODEL_SERIES_MAX = 2.0 ** -5
"""|k rho| up to which :func:`model_jump` sums (1 - e^(-x))/x to x^7 (see there)."""
_F2, _F3, _F4, _F5 = 1.0 / 2.0, 1.0 / 6.0, 1.0 / 24.0, 1.0 / 120.0
_F6, _F7, _F8 = 1.0 / 720.0, 1.0 / 5040.0, 1.0 / 40320.0


@njit(**LEAF)
def model_jump(h, du, A_bw, B_bw, G_bw):
    """:func:`bw_jump` for the controllers' own model: the same move (1a), cheaper.

    Parameters and result as :func:`bw_jump`. The controllers' steps (the observer (1),
    the prediction (2), the preview (2p); the feedforward's compensator) take it; the
    plant keeps :func:`bw_jump`.

    Notes
    -----
    A move inside one region (no crossing of h = 0) is ``h + (a - k h) rho g(x)`` with
    ``x = k rho`` and ``g(x) = (1 - e^(-x))/x = sum_j (-x)^j / (j + 1)!``, summed here to
    j = 4 for ``|x| <= 2^-10`` (Estrin's grouping), to j = 7 for ``|x| <= 2^-5``
    (Horner's). A sample's move is on the short path: ``k <= B_bw + |G_bw|`` is 0.017/V
    for set 1 (0.038/V at most in Table I) and ``rho`` is 0.009 V at the 99th percentile
    of the realistic run. Written by hand because libm has no (1 - e^(-x))/x: ``expm1``
    and the division by ``k`` cost about 40 instructions and a call (around which every
    live value is spilled), the short path 9, with 5 dependent operations (u, so x, comes
    from the last sample's command: the jump is on the step's loop-carried chain).
    Its error: the tail is at most ``|x|^(n+1) / (n+2)! / (1 - |x|/(n+3))``, 1.3e-18 for
    n = 4 and 2.5e-18 for n = 7 (0.03 ulp of g, which is >= 0.98); the rounding at most
    1.1 ulp of g by Estrin's grouping (1 - x/2 and the last sum 0.5 ulp each, the rest
    scaled by x^2), 0.6 ulp by Horner's; libm's ``expm1`` is within 1 ulp and the
    division adds 0.5: the move's increment is within about 3 ulps either way
    (``tests/test_digital.py::test_model_jump_is_bw_jump_within_rounding``). ``x = 0``
    (``k = 0``) gives ``g = 1`` and ``h + a rho``, bw_jump's bits. A crossing of h = 0,
    h = 0 itself, a longer move and a NaN go to :func:`bw_jump` (its bits).
    """
    if du == 0.0:
        return h
    sigma = sgn(h)
    if sigma != 0.0:
        s = 1.0 if du > 0.0 else -1.0
        rho = abs(du)
        k = B_bw + s * sigma * G_bw
        x = k * rho
        ax = abs(x)
        if ax <= MODEL_SERIES_MAX:
            if ax <= MODEL_SERIES_SHORT:
                # Estrin's grouping: 5 dependent operations where Horner's has 8
                x2 = x * x
                g = (1.0 - x * _F2) + x2 * ((_F3 - x * _F4) + x2 * _F5)
            else:
                g = _F5 - x * (_F6 - x * (_F7 - x * _F8))
                g = 1.0 - x * (_F2 - x * (_F3 - x * (_F4 - x * g)))
            h_end = h + (s * A_bw - k * h) * (rho * g)
            if h_end * sigma > 0.0:
                return h_end
    return bw_jump(h, du, A_bw, B_bw, G_bw)


@njit(**INLINE)
def quantise(value, lo, hi, q):
    """Clip ``value`` to [lo, hi]; with ``q > 0`` round to the grid lo + n q (n < 2^bits).

    The codes are n = 0 ... (hi - lo)/q - 1 (a ``bits``-bit converter over
    [lo, hi] has q = (hi - lo) / 2^bits), so the top level is hi - q.
    The value is clipped before it is rounded: numba's ``math.floor`` returns an int64,
    which wraps to -2^63 beyond 2^63 codes (a command of 1e19 V read as the bottom rail).
    """
    if q > 0.0:
        v = min(max(value, lo), hi)
        n_max = math.floor((hi - lo) / q + 0.5) - 1.0
        n = math.floor((v - lo) / q + 0.5)
        n = min(max(n, 0.0), n_max)
        return lo + n * q
    return min(max(value, lo), hi)


@njit(**INLINE)
def slew_limit(level, level_prev, slew_step):
    """The amplifier's slew (2) of :func:`amp_level`: ``level`` moved at most ``slew_step``
    (V) from ``level_prev``."""
    d = level - level_prev
    if d > slew_step:
        return level_prev + slew_step
    if d < -slew_step:
        return level_prev - slew_step
    return level


@njit(**INLINE)
def amp_level(u_cmd, level_prev, u_min, u_max, dac_q, slew_step):
    """Staircase level the amplifier holds for one sample, V.

    (1) DAC: quantise and clip the command to [u_min, u_max]; (2) slew: the
    step from the previous level is at most ``slew_step`` = slew rate * Ts
    (the staircase's average rate equals the amplifier's slew limit).
    """
    return slew_limit(quantise(u_cmd, u_min, u_max, dac_q), level_prev, slew_step)


def dac_model_constants(lo, hi, q):
    """The controller's DAC model's constants ``(1 / q, n_max)`` for ``CP_DAC_INV_Q``,
    ``CP_DAC_N_MAX`` (:func:`model_level`): n_max as :func:`quantise` computes it at every
    call, the same bits; ``(0, 0)`` without a DAC (``q <= 0``)."""
    if q > 0.0:
        return 1.0 / q, math.floor((hi - lo) / q + 0.5) - 1.0
    return 0.0, 0.0


@njit(**INLINE)
def model_level(u_cmd, level_prev, u_min, u_max, dac_q, inv_q, n_max, slew_step):
    """The controller's model of :func:`amp_level` (its prediction (2p) and the modelled
    next level (5)), V: the DAC's code by a product with ``inv_q = 1 / dac_q`` instead of
    the division, ``n_max`` from the pack (:func:`dac_model_constants`).

    The preview's level is on the step's loop-carried chain (the last command -> this
    level -> the preview's jump -> the law -> the command): the product takes the
    division's latency off it (the exported C's corrected-preview step 58 -> 55 ns,
    docs/deploy.md). The product differs from the quotient by an ulp at most, so the code
    differs from the plant's (:func:`amp_level`) only for a command within about 1e-16
    relative of a code's midpoint; the model is then one DAC step off for that sample.
    """
    level = min(max(u_cmd, u_min), u_max)
    if dac_q > 0.0:
        n = math.floor((level - u_min) * inv_q + 0.5)
        n = min(max(n, 0.0), n_max)
        level = u_min + n * dac_q
    return slew_limit(level, level_prev, slew_step)


def dac_shaping_taps(f_hz, Ts):
    """The taps ``(c_1, c_2)`` of :func:`dac_shape` for zeros of the DAC error's spectrum at
    ``f_hz`` (Hz) sampled at ``Ts`` (s): ``NTF(z) = 1 + c_1 z^-1 + c_2 z^-2 = (1 - e^(j w Ts)
    z^-1) (1 - e^(-j w Ts) z^-1)``, ``c_1 = -2 cos(w Ts)``, ``c_2 = 1`` (step (4q),
    docs/digital.md section 18; the baselines' option too, docs/baselines.md)."""
    return -2.0 * math.cos(2.0 * math.pi * f_hz * Ts), 1.0


@njit(**INLINE)
def dac_shape(u, c_1, c_2, e_1, e_2, u_min, u_max, dac_q, inv_q, n_max):
    """(4q) The command ``u`` (V) requantised to the DAC's codes with its quantisation error
    fed back (error feedback, a noise-shaping quantiser): returns ``(level, e)``, the code's
    level (V) and this sample's error ``e = level - v`` for the caller's error line (``e_1``,
    ``e_2``: the last two, newest first).

    ``v = u + c_1 e_1 + c_2 e_2`` clipped to the limits, its nearest code by the DAC model's
    product with ``inv_q`` (:func:`model_level`'s expressions, ``n_max`` from
    :func:`dac_model_constants`), so the levels are ``u + NTF(z) e`` with ``NTF = 1 + c_1
    z^-1 + c_2 z^-2`` (:func:`dac_shaping_taps`: zeros at the notched mode, so the DAC's
    one-code steps do not ring it). ``|e| <= q / 2`` whatever u does (the levels stay
    within 2 q of u); at a rail (the clip or the top code) the error is not fed back (0).
    One leaf for every step that has a DAC (the digital law's ``_controller_step``, the
    baselines' ``_baseline_step``), so both exports carry the same C.
    """
    v_q = u + c_1 * e_1 + c_2 * e_2
    v_q = min(max(v_q, u_min), u_max)
    n_q = math.floor((v_q - u_min) * inv_q + 0.5)
    n_q = min(max(n_q, 0.0), n_max)
    lvl_q = u_min + n_q * dac_q
    e_q = lvl_q - v_q
    if abs(e_q) > 0.5 * dac_q:
        e_q = 0.0
    return lvl_q, e_q


@njit(**LEAF)
def amp_lag(u_a, level, dt, wc, slew):
    """First-order amplifier output after ``dt`` (s), rate clamped to ``slew`` (V/s), exactly.

    ``u_a_dot = clip(wc (level - u_a), -slew, slew)``: a ramp at the slew rate
    while ``|level - u_a| > slew / wc``, then the exponential approach.
    """
    d = level - u_a
    if d == 0.0:
        return u_a
    s = 1.0 if d > 0.0 else -1.0
    dist = abs(d)
    knee = slew / wc
    if dist > knee:
        t_ramp = (dist - knee) / slew
        if dt <= t_ramp:
            return u_a + s * slew * dt
        dt -= t_ramp
        dist = knee
    return level - s * dist * math.exp(-wc * dt)


@njit(**INLINE)
def _dh_integral(d, t0, t1):
    """Integral over [t0, t1] of delta_h = offset + amplitude sin(omega t + phase), µm.

    ``d`` is the :class:`Sine` ``delta_h``; closed form."""
    acc = d.offset * (t1 - t0)
    a = d.amplitude
    if a != 0.0:
        w = d.omega
        ph = d.phase
        if w == 0.0:
            acc += a * math.sin(ph) * (t1 - t0)
        else:
            acc -= a / w * (math.cos(w * t1 + ph) - math.cos(w * t0 + ph))
    return acc


@njit(**INLINE)
def delta_x_at(d, t):
    """delta_x(t) of the :class:`Sine` ``d`` (``params.Disturbance``), µm/s."""
    return d.offset + d.amplitude * math.sin(d.omega * t + d.phase)


@njit(**INLINE)
def _bw_level_jump(h, u0, u1, pp):
    """(1a) exactly across the monotone voltage move ``u0 -> u1`` (:func:`bw_jump` with the
    record's Bouc-Wen parameters): the ``jump`` of :func:`advance_along` for the Bouc-Wen
    plant."""
    return bw_jump(h, u1 - u0, pp.A_bw, pp.B_bw, pp.G_bw)


@njit(**INLINE)
def _plant_advance(ps, pp, level, t0):
    """Advance the Bouc-Wen plant state ``ps`` over one sample [t0, t0 + Ts) under ``level``
    (V): :func:`advance_along` with (1a)'s exact jump."""
    advance_along(_bw_level_jump, ps, pp, level, t0)


@njit(**INLINE)
def advance_along(jump, ps, pp, level, t0):
    """Advance a plant whose hysteresis is a state ``h`` moved by the voltage alone
    (``h' = f(h, u, u_dot) u_dot`` plus ``delta_h``) over one sample [t0, t0 + Ts) under
    ``level`` (V). ``pp`` is the :class:`Plant` record; ``jump(h, u0, u1, pp)`` is ``h``
    after the monotone move ``u0 -> u1`` (Bouc-Wen: :func:`_bw_level_jump`; the
    generalized Bouc-Wen block passes its own).

    Notes
    -----
    Without amplifier bandwidth (``pp.amp.wc == 0``) the output jumps to
    ``level`` at t0 and (1a) is advanced exactly by :func:`bw_jump`; then on
    each substep ``v = d_p u - h`` is constant except for ``delta_h`` (whose
    integral is exact, and whose midpoint value enters ``v``), so with no
    ``delta_h`` and constant ``delta_x`` one substep is the exact solution.
    With a bandwidth the output follows :func:`amp_lag` (monotone within the
    sample), ``h`` jumps exactly along it, and ``v`` at the substep midpoint
    drives the linear part (second order in the substep). The linear part
    (stage, creep, modes, sensor filter) is advanced by its ZOH matrices
    ``Phi``, ``Gam`` of the substep, for the inputs (v, delta_x).
    """
    # (0) unpack
    d_p = pp.d_p
    wc = pp.amp.wc
    slew = pp.amp.slew
    n_sub = pp.n_sub
    n = pp.n
    dts = pp.dts
    mat = pp.mat
    o_gam = pp.o_gam
    o_tmp = PS_S + n
    dxs = pp.delta_x
    dx = dxs.offset
    x_sine = dxs.amplitude != 0.0
    h_dist = pp.delta_h.offset != 0.0 or pp.delta_h.amplitude != 0.0
    h = ps[PS_H]
    u_a = ps[PS_U_A]
    # (1) ZOH amplifier: the staircase jump, (1a) exactly across it
    if wc == 0.0:
        h = jump(h, u_a, level, pp)
        u_a = level
    u_m = u_a
    for j in range(n_sub):
        ta = t0 + j * dts
        h_m = h
        # (2) with a bandwidth: the output along the substep, h exactly along it
        if wc != 0.0:
            u_m = amp_lag(u_a, level, 0.5 * dts, wc, slew)
            u_e = amp_lag(u_a, level, dts, wc, slew)
            if h_dist:
                # (3s) delta_h too: each half-substep is a Strang splitting, a quarter of
                #      delta_h's exact integral, the jump along the output, another
                #      quarter; a jump then the whole integral (a Lie splitting) was first
                #      order in the substep (tests/test_amplifier_reference.py)
                q = 0.25 * dts
                h += _dh_integral(pp.delta_h, ta, ta + q)
                h_m = jump(h, u_a, u_m, pp) + _dh_integral(pp.delta_h, ta + q, ta + 2.0 * q)
                h = jump(h_m + _dh_integral(pp.delta_h, ta + 2.0 * q, ta + 3.0 * q),
                         u_m, u_e, pp) + _dh_integral(pp.delta_h, ta + 3.0 * q, ta + dts)
            else:
                h_m = jump(h, u_a, u_m, pp)
                h = jump(h_m, u_m, u_e, pp)
            u_a = u_e
        elif h_dist:
            # (3) delta_h alone between jumps: its integral is exact, its midpoint value
            #     enters v
            h_m += _dh_integral(pp.delta_h, ta, ta + 0.5 * dts)
            h += _dh_integral(pp.delta_h, ta, ta + dts)
        if x_sine:
            dx = delta_x_at(dxs, ta + 0.5 * dts)
        v = d_p * u_m - h_m
        # (4) (1b) + creep + modes + sensor filter: exact ZOH of the substep
        #     (:func:`_linear_substep` written out: calling the inlined helper here
        #     made this loop 20-60 % slower, measured with benchmarks/digital.py --kernels)
        for i in range(n):
            acc = mat[o_gam + 2 * i] * v + mat[o_gam + 2 * i + 1] * dx
            for m in range(n):
                acc += mat[n * i + m] * ps[PS_S + m]
            ps[o_tmp + i] = acc
        for i in range(n):
            ps[PS_S + i] = ps[o_tmp + i]
    ps[PS_H] = h
    ps[PS_U_A] = u_a


@njit(**INLINE)
def _linear_substep(ps, pp, v, dx, n):
    """The linear part (stage (1b), creep, modes, sensor filter) over one substep with
    the inputs (v µm, delta_x µm/s) held: ``s <- Phi s + Gam (v, delta_x)``.

    The same arithmetic as step (4) of :func:`advance_along` (which writes it out
    for speed); ``test_pi_plant_with_one_play_at_zero_threshold_is_the_linear_bouc_wen_plant``
    holds the two to the same trajectory."""
    mat = pp.mat
    o_gam = pp.o_gam
    o_tmp = PS_S + n
    for i in range(n):
        acc = mat[o_gam + 2 * i] * v + mat[o_gam + 2 * i + 1] * dx
        for m in range(n):
            acc += mat[n * i + m] * ps[PS_S + m]
        ps[o_tmp + i] = acc
    for i in range(n):
        ps[PS_S + i] = ps[o_tmp + i]


@njit(**INLINE)
def _plays(ps, o_p, mat, o_r, n_op, u):
    """Every play operator moved to the voltage ``u`` (V) along a monotone path; returns
    ``v = sum_i w_i p_i`` (µm), (P1)-(P2) exactly (``mat[o_r:]``: the thresholds, then the
    weights).

    ``p_i <- max(u - r_i, min(u + r_i, p_i))`` is the play's output after any
    monotone move to ``u`` (``models.play_exact``): a play only depends on the
    end point of a monotone segment, not on its speed."""
    v = 0.0
    for i in range(n_op):
        r = mat[o_r + i]
        p = max(u - r, min(u + r, ps[o_p + i]))
        ps[o_p + i] = p
        v += mat[o_r + n_op + i] * p
    return v


@njit(**INLINE)
def _plant_advance_pi(ps, pp, level, t0):
    """:func:`_plant_advance` for a Prandtl-Ishlinskii true plant (P1)-(P2).

    Notes
    -----
    The same staircase and substeps as the Bouc-Wen plant: the plays are
    moved exactly to the staircase level at t0 (no amplifier bandwidth), or
    to the lag's output at each substep's midpoint and end (monotone within
    the sample); ``v = sum_i w_i p_i`` at the midpoint drives the linear
    part's ZOH matrices. ``delta_h`` does not exist for this plant (refused
    by the wrappers). ``ps[PS_H]`` reports ``d_p u - v`` with the ``d_p`` of
    the record (the controller model's): the quantity its observer's ``h_hat``
    estimates, as the continuous path's ``Result.h``.
    """
    # (0) unpack
    d_p = pp.d_p
    wc = pp.amp.wc
    slew = pp.amp.slew
    n_sub = pp.n_sub
    n = pp.n
    n_op = pp.n_op
    dts = pp.dts
    mat = pp.mat
    o_r = pp.o_own
    o_p = PS_S + 2 * n + pp.delay
    dxs = pp.delta_x
    dx = dxs.offset
    x_sine = dxs.amplitude != 0.0
    u_a = ps[PS_U_A]
    # (1) ZOH amplifier: the staircase jump, (P1) exactly across it
    v_m = 0.0
    v_e = 0.0
    if wc == 0.0:
        v_m = _plays(ps, o_p, mat, o_r, n_op, level)
        v_e = v_m
        u_a = level
    for j in range(n_sub):
        ta = t0 + j * dts
        # (2) with a bandwidth: the output along the substep, the plays exactly along it
        if wc != 0.0:
            u_m = amp_lag(u_a, level, 0.5 * dts, wc, slew)
            u_e = amp_lag(u_a, level, dts, wc, slew)
            v_m = _plays(ps, o_p, mat, o_r, n_op, u_m)
            v_e = _plays(ps, o_p, mat, o_r, n_op, u_e)
            u_a = u_e
        if x_sine:
            dx = delta_x_at(dxs, ta + 0.5 * dts)
        # (3) (1b) + creep + modes + sensor filter: exact ZOH of the substep
        _linear_substep(ps, pp, v_m, dx, n)
    ps[PS_H] = d_p * u_a - v_e
    ps[PS_U_A] = u_a


_PLANT_STEP = LEAF
"""``_plant_apply``'s options (``LEAF``): LLVM's ``alwaysinline``, as ``ASSEMBLER`` but with
the Python error model. A call of it passes the :class:`Plant` record as about 40 machine words where
the flat pack was one array (docs/digital.md section 12)."""


@njit(**_PLANT_STEP)
def _plant_apply(ps, pp, u_cmd):
    """Command ``u_cmd`` (V) into the delay line; the delayed one through the amplifier
    (:func:`amp_level`); then the plant over the sample. Returns the level applied."""
    delay = pp.delay
    o_buf = PS_S + 2 * pp.n
    out = u_cmd
    if delay > 0:
        out = ps[o_buf]
        for i in range(delay - 1):
            ps[o_buf + i] = ps[o_buf + i + 1]
        ps[o_buf + delay - 1] = u_cmd
    ts = pp.Ts
    amp = pp.amp
    level = amp_level(out, ps[PS_LEVEL], amp.u_min, amp.u_max, amp.dac_q, amp.slew * ts)
    ps[PS_LEVEL] = level
    # the model's registered advance (models/*.py): the kind is a constant of the run,
    # so the generated chain of kind tests is a branch the predictor always gets right
    plant_advance(pp.kind, ps, pp, level, ps[PS_K] * ts)
    ps[PS_K] += 1.0
    return level


@njit(**INLINE)
def _plant_output(ps, pp, row):
    """Row 0: the true position c_pos s; row 1: the sensed position c_sens s (µm)."""
    mat = pp.mat
    o = pp.o_pos if row == 0 else pp.o_sens
    acc = 0.0
    for i in range(pp.n):
        acc += mat[o + i] * ps[PS_S + i]
    return acc


@njit(**INLINE)
def _plant_measure(ps, pp, noise):
    """ADC reading (µm) of the sensed position plus ``noise`` (µm): clip and quantise."""
    return quantise(_plant_output(ps, pp, 1) + noise, pp.adc.lo, pp.adc.hi, pp.adc.q)


# --- the Python-facing entries ----------------------------------------------------------
# numba unboxes a Plant record at every call from Python: about 5 µs (its ~30 fields and
# sub-records are typed and read one by one) where an array costs about 0.5 µs, ten times
# the per-sample cost of the old flat pack for ``digital.SampledPlant``
# (benchmarks/sampled_plant_calls.py). So the Python-facing entries take the record's
# scalars as one float64 array (:func:`plant_scalars`, in the order of the record's fields)
# and its array, and form the record in compiled code (:func:`_plant_of`, generated from
# the fields: no slot is written by hand). Compiled callers pass the record itself.

def _scalar_fields(cls, prefix=""):
    """``(path, type)`` of every scalar field of the record class ``cls``, depth first."""
    out = []
    for name in cls._fields:
        t = cls.__annotations__[name]
        if isinstance(t, type) and issubclass(t, tuple) and hasattr(t, "_fields"):
            out += _scalar_fields(t, prefix + name + ".")
        elif t is not np.ndarray:
            out.append((prefix + name, t))
    return out


PLANT_SCALARS = tuple(_scalar_fields(Plant))
"""The :class:`Plant` record's scalar fields (dotted paths, type), in the order of
:func:`plant_scalars`."""


def plant_scalars(pp):
    """The scalar fields of the :class:`Plant` record ``pp`` as one float64 array (the
    order of :data:`PLANT_SCALARS`; the integers are exact in float64)."""
    out = np.empty(len(PLANT_SCALARS))
    for i, (path, _) in enumerate(PLANT_SCALARS):
        v = pp
        for name in path.split("."):
            v = getattr(v, name)
        out[i] = v
    return out


def _record_source(cls, counter, names):
    """The expression that forms a ``cls`` record from ``v`` (scalars) and ``mat``."""
    names[cls.__name__] = cls
    args = []
    for name in cls._fields:
        t = cls.__annotations__[name]
        if isinstance(t, type) and issubclass(t, tuple) and hasattr(t, "_fields"):
            args.append(_record_source(t, counter, names))
        elif t is np.ndarray:
            args.append("mat")
        else:
            args.append(f"int(v[{counter[0]}])" if t is int else f"v[{counter[0]}]")
            counter[0] += 1
    return f"{cls.__name__}({', '.join(args)})"


def _make_plant_of():
    names = {}
    src = f"def _plant_of(v, mat):\n    return {_record_source(Plant, [0], names)}\n"
    exec(src, names)   # numba cannot loop over a record's fields: the source is generated
    fn = names["_plant_of"]
    fn.__doc__ = ("The :class:`Plant` record of the scalars ``v`` (:func:`plant_scalars`) "
                  "and its array ``mat``.")
    return njit(**dict(INLINE, cache=False))(fn)   # no source file to cache against


_plant_of = _make_plant_of()


def _make_plant_borrowed():
    fields = ", ".join(f"borrowed(pp.{f})" if Plant.__annotations__[f] is np.ndarray
                       else f"pp.{f}" for f in Plant._fields)
    names = {"Plant": Plant, "borrowed": borrowed}
    exec(f"def plant_borrowed(pp):\n    return Plant({fields})\n", names)
    fn = names["plant_borrowed"]
    fn.__doc__ = ("The :class:`Plant` record ``pp`` with its array as a view without a "
                  "reference count (``_jit.borrowed``), for a driver's loop.")
    return njit(**dict(INLINE, cache=False))(fn)   # generated: no source file to cache against


plant_borrowed = _make_plant_borrowed()


@njit(**JIT)
def plant_apply(ps, v, mat, u_cmd):
    """:func:`_plant_apply` as a separately compiled entry point (Python callers; ``v``
    the record's :func:`plant_scalars`, ``mat`` its array)."""
    return _plant_apply(ps, _plant_of(v, mat), u_cmd)


@njit(**JIT)
def plant_measure(ps, v, mat, noise):
    """:func:`_plant_measure` as a separately compiled entry point (as :func:`plant_apply`)."""
    return _plant_measure(ps, _plant_of(v, mat), noise)


@njit(**JIT)
def plant_position(ps, v, mat):
    """True position now, µm (as :func:`plant_apply`)."""
    return _plant_output(ps, _plant_of(v, mat), 0)


# ======================================================================================
# reference
# ======================================================================================

@njit(**LEAF)
def signal_eval(pack, o, t):
    """(v, v_dot, v_ddot) at t of the signal pack at ``pack[o]`` (docs/architecture.md)."""
    layout = pack[o]
    if layout == SIG_SINES:
        v = pack[o + 1]
        v1 = 0.0
        v2 = 0.0
        n = int(pack[o + 2])
        for i in range(n):
            a = pack[o + 3 + 3 * i]
            w = pack[o + 4 + 3 * i]
            ph = pack[o + 5 + 3 * i]
            sn = math.sin(w * t + ph)
            cs = math.cos(w * t + ph)
            v += a * sn
            v1 += a * w * cs
            v2 -= a * w * w * sn
        return v, v1, v2
    # SIG_PPOLY
    period = pack[o + 1]
    n = int(pack[o + 2])
    k = int(pack[o + 3])
    x0 = pack[o + 4]
    xn = pack[o + 4 + n]
    inside = True
    if period > 0.0:
        tt = x0 + (t - x0) - math.floor((t - x0) / period) * period
    else:
        tt = min(max(t, x0), xn)
        inside = x0 <= t <= xn
    # interval i with x_i <= tt < x_{i+1} (the last one closed)
    lo = 0
    hi = n - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if pack[o + 4 + mid] <= tt:
            lo = mid
        else:
            hi = mid - 1
    i = lo
    tau = tt - pack[o + 4 + i]
    c0 = o + 4 + n + 1
    v = 0.0
    v1 = 0.0
    v2 = 0.0
    for m in range(k + 1):
        v2 = v2 * tau + 2.0 * v1
        v1 = v1 * tau + v
        v = v * tau + pack[c0 + m * n + i]
    if not inside:
        return v, 0.0, 0.0
    return v, v1, v2


@njit(**INLINE)
def sine_phase(k, t, rot_k, rot_left, sn_0, cn_0, rot_c, rot_s, w, phase):
    """(sin, cos) of a sine's phase ``w t + phase`` at sample k, and the rotations left.

    A rotation by (``rot_c``, ``rot_s``) = (cos, sin)(w Ts) of the last sample's pair
    (``sn_0``, ``cn_0``, of sample ``rot_k``) while ``rot_left > 0`` and k follows rot_k;
    otherwise libm's values, with ROT_EXACT_EVERY - 1 rotations to come (the drift bound
    of :data:`ROT_EXACT_EVERY`).
    """
    if k == rot_k + 1.0 and rot_left > 0.0:
        return sn_0 * rot_c + cn_0 * rot_s, cn_0 * rot_c - sn_0 * rot_s, rot_left - 1.0
    return math.sin(w * t + phase), math.cos(w * t + phase), ROT_EXACT_EVERY - 1.0


# ======================================================================================
# the digital corrected law
# ======================================================================================

@njit(**INLINE)
def two_dof_rate(u_dot, h_law, h_f, du_last, x_r_dot, x_r_ddot, m, b_min, h_sat):
    """(3f) The law's rate with the reference's share inverted on the feedforward's own
    model path: ``(u_dot', h_f')`` (V/s, µm); docs/digital.md section 17.

    Parameters
    ----------
    u_dot : float
        The corrected law's rate ``r / b`` (V/s), ``b`` its slope at ``h_law``.
    h_law : float
        The hysteresis the law saw (``h_pred``, µm; clipped at ``h_sat`` as the law clips it).
    h_f : float
        The compensator's model hysteresis (µm) at the law's last voltage.
    du_last : float
        The law's last move of its voltage ``u`` (V): ``h_f`` follows it first.
    x_r_dot, x_r_ddot : float
        The reference's first two derivatives at the law's time (previewed), µm/s, µm/s^2.
    m : LawModel
        The controller's model.
    b_min, h_sat : float
        The law's slope floor (µm/V) and its clip of h (µm, 0: none).

    Notes
    -----
    (1) The reference's inverse through the linear part (1b), ``v_ff = (x_d_dot - A x_d)
    / B``, is the feedforward share of the law's ``v_d`` (``B v_d = x_d_dot - A y - ...``);
    its rate ``v_ff_dot = (x_d_ddot - A x_d_dot) / B`` is the share of ``v_d_dot`` at zero
    tracking error. (2) The law inverts all of ``r`` on its slope ``b`` at the observer's
    ``h``, branch ``sgn(r) = sgn(u_dot)`` (``b > 0``). The two-degree-of-freedom form
    inverts ``v_ff_dot`` on ``b_f``, the model's slope at ``h_f`` in the direction of
    ``v_ff_dot``, and only the residual ``r - v_ff_dot`` on ``b``:
    ``u_dot' = u_dot + v_ff_dot (1 / b_f - 1 / b)``. (3) ``h_f`` follows the model (1a)
    along the law's own voltage ``u`` (its moves ``Ts u_dot`` after the clamps, as the
    feedforward-pi's compensator state follows its command), with no measurement in it:
    the observer's ``h_hat`` also carries the lumped model error it has absorbed, which
    moves the law's slope. Where the model is the plant, ``h_f = h_law`` once the
    observer has converged, ``b_f = b`` and the rate is the law's. The slope is written
    out here because ``corrected_law`` (kept as it is) does not return it.
    """
    d_p, A_bw, B_bw, G_bw, A, B = m
    if du_last != 0.0:
        h_f = model_jump(h_f, du_last, A_bw, B_bw, G_bw)
    v_ff_dot = (x_r_ddot - A * x_r_dot) / B
    if v_ff_dot == 0.0:
        return u_dot, h_f
    b_f = max(d_p - A_bw + sgn(v_ff_dot) * B_bw * h_f + G_bw * abs(h_f), b_min)
    h_s = h_law
    if h_sat > 0.0:
        h_s = min(max(h_law, -h_sat), h_sat)
    b = max(d_p - A_bw + sgn(u_dot) * B_bw * h_s + G_bw * abs(h_s), b_min)
    return u_dot + v_ff_dot * (1.0 / b_f - 1.0 / b), h_f


@njit(**JIT)
def feasible_reference(r_prev, x_d, x_d_dot, x_d_ddot, h, rate_v, Ts, m, b_min, h_sat):
    """(3g) The governor's reference ``(r, r_dot, r_ddot)`` (µm, µm/s, µm/s^2): the law's
    reference moved at most as fast as the model says the amplifier can move the stage;
    docs/digital.md section 19.

    Parameters
    ----------
    r_prev : float
        The governor's reference at the last sample (µm).
    x_d, x_d_dot, x_d_ddot : float
        The reference and its derivatives at the law's time (previewed), µm, µm/s, µm/s^2.
    h : float
        The hysteresis the law sees (``h_pred``, µm; clipped at ``h_sat`` as the law clips it).
    rate_v : float
        The voltage rate the reference may ask for (V/s): ``Gains.ref_slew`` times the slew
        limit.
    Ts : float
        Sample time (s).
    m, b_min, h_sat
        The controller's model, the law's slope floor and its clip of h, as
        :func:`two_dof_rate`'s.

    Notes
    -----
    (1) The model's slope in the direction ``s = sgn(x_d - r_prev)`` the reference moves,
    ``b = max(d_p - A_bw + s B_bw h + G_bw |h|, b_min)`` (the law's (C5)), turns the voltage
    rate into the stage's: ``v_max = rate_v b``. (2) A rate limiter: where the reference is
    within one sample's ``v_max Ts`` of ``r_prev`` it is passed as it is (its rate clipped at
    ``v_max``); otherwise ``r = r_prev + s v_max Ts``, ``r_dot = s v_max``, ``r_ddot = 0``,
    until it has caught up. Where the limit never binds the law sees the reference itself.
    The measured error stays against the reference, not against ``r``.
    """
    d_p, A_bw, B_bw, G_bw = m.d_p, m.A_bw, m.B_bw, m.G_bw
    h_s = h
    if h_sat > 0.0:
        h_s = min(max(h, -h_sat), h_sat)
    dr = x_d - r_prev
    s = sgn(dr)
    b = max(d_p - A_bw + s * B_bw * h_s + G_bw * abs(h_s), b_min)
    v_max = rate_v * b
    if abs(dr) <= v_max * Ts:
        if abs(x_d_dot) <= v_max:
            return x_d, x_d_dot, x_d_ddot
        return x_d, sgn(x_d_dot) * v_max, 0.0
    return r_prev + s * (v_max * Ts), s * v_max, 0.0


@njit(**JIT)
def controller_step(cs, cp, y, u_applied):
    """One sample of the digital law (see :func:`_controller_step`); returns V."""
    return _controller_step(cs, cp, y, u_applied)


@njit(**INLINE)
def observer_measurement(y_prev, y, mid, y_min, y_max):
    """The measurement the observer (4) holds over [t_{k-1}, t_k), step (1y), µm.

    ``mid`` 0: ``y_{k-1}``, the ZOH of (4) as derived (section 2). ``mid`` 1
    (``Gains.observer_mid_y``, ``corrected-notch``): ``(y_{k-1} + y_k) / 2``, the
    trapezoid of a measurement that moves over the sample. Holding ``y_{k-1}`` lags the
    measurement by half a sample inside the observer; its correction (gains ``2 theta``
    and ``theta^2 / B``) turns that lag into an error of ``h_hat`` that grows with theta
    (docs/digital.md section 16: 0.0052 µm rms on set 2's ideal 10 Hz sine at theta 300
    with an exact model, 9.5e-6 with the mean). ``y_k`` here is the sample's raw
    measurement (a fault, outside [y_min, y_max] or NaN, keeps ``y_{k-1}``).
    """
    if mid != 0.0 and y >= y_min and y <= y_max:
        return 0.5 * (y_prev + y)
    return y_prev


# The sample's two steps, _controller_step and _plant_apply, are ordinary compiled functions
# (JIT), not IR-inlined: every driver (``_sampled_kernels.sample_loop``'s entries, the hand's,
# the entry points) calls the one compiled copy. Inlined, each driver typed them again: the cold
# compile of the sampled loop, a baseline, the digital hand and the two entry points took
# 86 s against 23 s now, for about 5 % more per sample (a call with its arrays' reference
# counts, once per sample rather than once per stage).

@njit(**JIT)
def _controller_step(cs, cp, y, u_applied):
    """One sample of the digital corrected law; returns the voltage command (V).

    Parameters
    ----------
    cs : ndarray
        Controller state (``CS_*`` slots, then ``delay`` buffered commands),
        updated in place. Sample index ``k = cs[CS_K]``, time ``t_k = k Ts``.
    cp : ndarray
        Controller pack (``CP_*`` slots, then the reference's signal pack).
    y : float
        Measured position at t_k, µm.
    u_applied : float
        Voltage applied over [t_{k-1}, t_k), V, as the hardware reports it;
        NaN: the controller's own amplifier model (DAC, clip, slew) of its
        delayed commands.

    Returns
    -------
    float
        Command u_k (V) for the DAC; it is applied ``delay`` samples later.

    Notes
    -----
    (1) Observer (4), driven by the applied voltage: across the staircase jump
    at t_{k-1}, ``h_hat`` follows eq. (1a) exactly (:func:`model_jump`); over
    [t_{k-1}, t_k) the linear part of (4) is the exact ZOH discretisation
    with ``u`` and ``y_{k-1}`` held (``Phi``, ``Gam`` of the pack).
    (2) Pending voltage: commands issued but not yet applied move ``h``
    before the next command acts; ``h_pred = model_jump(h_hat, u - u_applied)``
    (skipped without delay, and with the preview (2p), which replaces it). (2h)
    ``corrected-notch`` (``cp[CP_NOTCH]``) takes ``h_pred`` at its voltage ``u``, not at
    the last level, without delay and after the preview too. The
    preview's first jump (from ``h_hat`` across the modelled next level) is kept in
    ``CS_J_*``: when the next sample's observer (1) makes that same jump (the level
    applied is the modelled one) it takes the kept result, the same bits, no second
    ``expm1``; the model's Bouc-Wen parameters are taken as constant between samples.
    (3) The corrected law (C3)-(C5) at t_k with ``v_hat = d_p u - h_pred``;
    the inner-loop rate ``lambda`` is pole-matched,
    ``lambda_d = (1 - exp(-lambda Ts)) / Ts``, so that
    ``e_v[k+1] = exp(-lambda Ts) e_v[k]`` for the Euler step of ``u``.
    (3p) With ``cp[CP_LAW] == LAW_PUBLISHED`` the published law as printed
    instead: ``h_d`` of eq. (8) with the measured ``y`` and
    ``u_dot = (-k_1 sgn(e) sqrt|e| - k_2 e) / A_bw``, ``e = h_pred - h_d``
    (eq. (21)); no integral, no dither.
    (3r) A one-sine reference (``cp[CP_ROT]``): sin and cos of its phase by one rotation
    a sample from the last sample's (:func:`sine_phase`), libm's every
    :data:`ROT_EXACT_EVERY` samples; with the preview, one constant rotation more to
    t + delay Ts. No libm call on the other samples (the exported C's step: about 20 ns
    less, docs/deploy.md "Cost of a step").
    (3i) With ``cp[CP_IM_N] > 0`` (``Gains.internal_model_rate``): the internal model of
    the reference's lines, one resonator per line on the measured error, its output added
    to the reference the law tracks (docs/digital.md section 10).
    (1d) With ``cp[CP_DOB_A] != 0`` (``Gains.dob_hz``, ``corrected-notch``): a disturbance
    observer of the lumped mismatch ``w`` in ``y_dot = A y + B (v_hat + w)``, low-passed at
    its bandwidth; (3d) the law's ``v_d`` takes ``- w_hat`` (docs/digital.md section 15).
    (3f) With ``cp[CP_FF] != 0`` (``Gains.two_dof``, ``corrected-notch``): the reference's
    share of the law's rate inverted on the feedforward's own model path ``h_f``, the
    residual on the law's slope (:func:`two_dof_rate`, docs/digital.md section 17).
    (4q) With ``cp[CP_NS_ON]`` (``Gains.dac_shaping``, ``corrected-notch``): the command
    requantised to the DAC's codes with its error fed back, zeros of the error's spectrum
    at the notched mode (docs/digital.md section 18).
    (4) Slew clamp ``|u_dot| <= slew``; forward-Euler integrator
    ``u += Ts u_dot`` (Remark 2), clipped to [u_min, u_max]; the integral
    ``xi += Ts x_tilde`` is frozen while ``u`` sits at a limit; (4s) with ``corrected-notch``
    also while the slew clamp cuts the law's rate (conditional integration).

    Faults (docs/reliability.md, "The controller never sends NaN"): a measurement
    that is not finite or lies outside ``[CP_Y_MIN, CP_Y_MAX]`` is not used. The
    observer advances on its own prediction (no innovation from it), the integral
    stays, and the command is the last one, held; so does a sample whose law gives
    no finite rate (a reference beyond float64). Each counts in ``cs[CS_FAULTS]``.
    The next valid sample resumes the law from there. The command returned is
    always finite and within [u_min, u_max] when the state it starts from is.
    """
    # (0) unpack the model, gains and amplifier model
    d_p = cp[CP_D_P]
    A_bw = cp[CP_A_BW]
    B_bw = cp[CP_B_BW]
    G_bw = cp[CP_G_BW]
    A = cp[CP_A]
    B = cp[CP_B]
    kappa_1 = cp[CP_KAPPA_1]
    kappa_I = cp[CP_KAPPA_I]
    Ts = cp[CP_TS]
    delay = int(cp[CP_DELAY])
    k = cs[CS_K]
    t = k * Ts
    x_hat = cs[CS_X_HAT]
    h_hat = cs[CS_H_HAT]
    v_lvl = 0.0
    # (1) observer over [t_{k-1}, t_k), driven by the voltage actually applied
    if k > 0.0:
        u_lvl = u_applied if math.isfinite(u_applied) else cs[CS_U_NEXT]
        if cp[CP_OBS_COMMAND] != 0.0:
            u_lvl = cs[CS_U_NEXT]
        du_lvl = u_lvl - cs[CS_U_APPLIED]
        if h_hat == cs[CS_J_H0] and du_lvl == cs[CS_J_DU]:
            # the jump the last sample's preview (2p) made from this state: its result
            h_hat = cs[CS_J_H1]
        else:
            h_hat = model_jump(h_hat, du_lvl, A_bw, B_bw, G_bw)
        # the model's input over the sample, v = d_p u - h after the jump (1d)
        v_lvl = d_p * u_lvl - h_hat
        cs[CS_U_APPLIED] = u_lvl
        y_prev = observer_measurement(cs[CS_Y_PREV], y, cp[CP_OBS_MID_Y], cp[CP_Y_MIN],
                                      cp[CP_Y_MAX])
        x_new = cp[CP_PHI] * x_hat + cp[CP_PHI + 1] * h_hat + cp[CP_GAM] * u_lvl + cp[CP_GAM + 1] * y_prev
        h_new = (cp[CP_PHI + 2] * x_hat + cp[CP_PHI + 3] * h_hat + cp[CP_GAM + 2] * u_lvl
                 + cp[CP_GAM + 3] * y_prev)
        x_hat = x_new
        h_hat = h_new
    cs[CS_X_HAT] = x_hat
    cs[CS_H_HAT] = h_hat
    # (1f) a fault (NaN, inf, out of range: the comparisons are False for NaN) is not
    #      used: over the next sample the observer sees its own estimate, no innovation
    valid = y >= cp[CP_Y_MIN] and y <= cp[CP_Y_MAX]
    y_meas = y
    # (1n) ``corrected-notch``: the law and the observer see y_f = x_hat + N(y - x_hat);
    #      the innovation carries the unmodelled mode (the model has none), the notch
    #      takes it out; the slow model error passes (docs/digital.md section 8)
    if cp[CP_NOTCH] != 0.0 and valid:
        inn = y - x_hat
        out_n = cp[CP_NB0] * inn + cs[CS_N1]
        cs[CS_N1] = cp[CP_NB1] * inn - cp[CP_NA1] * out_n + cs[CS_N2]
        cs[CS_N2] = cp[CP_NB2] * inn - cp[CP_NA2] * out_n
        y = x_hat + out_n
    # (1d) disturbance observer (``Gains.dob_hz``, docs/digital.md section 15): the lumped
    #      mismatch w (µm of v) in y_{k} = a y_{k-1} + b_Ts (v_{k-1} + w), the ZOH of
    #      y_dot = A y + B (v_hat + w), read from the measurement by the model's inverse
    #      and low-passed at w_d (a first-order Q filter: the discrete DOB of Kempf and
    #      Kobayashi 1999); the law's v_d subtracts it, and v_d_dot its rate (3d).
    #      Held on a fault
    w_dot = 0.0
    w_hat = cs[CS_DOB]
    if cp[CP_DOB_A] != 0.0 and valid and k > 0.0 and not (cp[CP_SLEW_HOLD] != 0.0
                                                           and cs[CS_SLEWED] != 0.0):
        # (4h) ``Gains.slew_hold``: not after a slew-clamped sample (the law could not act
        #      on it; docs/digital.md section 19)
        w_raw = (y - cp[CP_PRED_A] * cs[CS_Y_PREV]) * cp[CP_DOB_IB] - v_lvl
        w_new = w_hat + cp[CP_DOB_A] * (w_raw - w_hat)
        w_dot = (w_new - w_hat) * cp[CP_INV_TS]
        w_hat = w_new
        cs[CS_DOB] = w_hat
    cs[CS_Y_PREV] = y if valid else x_hat
    # (2) the hysteresis after the commands still in the pipeline
    u = cs[CS_U]
    h_pred = h_hat
    preview = cp[CP_PREVIEW] != 0.0 and delay > 0
    pending = delay > 0 and not preview
    if delay == 0 and cp[CP_NOTCH] != 0.0:
        # without delay, ``corrected-notch`` too: (2h) below, from the level applied
        pending = True
    if pending:
        h_pred = model_jump(h_hat, u - cs[CS_U_APPLIED], A_bw, B_bw, G_bw)
    # (2p) preview (``corrected-preview``, docs/digital.md section 8): the command issued
    #      now acts at t_{k+d}; the law runs at that time on the state the model (1b)
    #      predicts under the pending levels (a Smith predictor: the measured y plus the
    #      model's increment), against the reference there
    t_law = t
    y_law = y
    x_law = x_hat
    lvl_0 = 0.0
    if preview:
        x_p = x_hat
        h_p = h_hat
        lvl_prev = cs[CS_U_APPLIED]
        x_a = x_hat
        x_b = 0.0
        for i in range(delay):
            lvl = model_level(cs[CS_BUF + i], lvl_prev, cp[CP_U_MIN], cp[CP_U_MAX], cp[CP_DAC_Q],
                              cp[CP_DAC_INV_Q], cp[CP_DAC_N_MAX], cp[CP_STEP_CLAMP])
            h_0 = h_p
            h_p = model_jump(h_0, lvl - lvl_prev, A_bw, B_bw, G_bw)
            if i == 0:
                # the jump the next sample's observer (1) makes if the level is as modelled
                cs[CS_J_H0] = h_0
                cs[CS_J_DU] = lvl - lvl_prev
                cs[CS_J_H1] = h_p
                lvl_0 = lvl
            x_a = cp[CP_PRED_A] * x_p
            x_b = cp[CP_PRED_B] * (d_p * lvl - h_p)
            x_p = x_a + x_b
            lvl_prev = lvl
        h_pred = h_p
        if cp[CP_NOTCH] != 0.0:
            # (2h) ``corrected-notch``: the law's v_hat = d_p u - h_pred is the model's input
            #      at the law's voltage u, not at the last level: with the mid-sample hold
            #      (4m) that level is u - Ts u_dot / 2, and without this jump v_hat is off
            #      by (d_p - b) Ts u_dot / 2, a bias that steps at every reversal where the
            #      slope b jumps (set 2: 0.12 -> 1.28 µm/V; docs/digital.md section 13)
            h_pred = model_jump(h_p, u - lvl_prev, A_bw, B_bw, G_bw)
        # the measured y plus the model's increment x_p - x_hat, summed as
        # ((y - x_hat) + x_a) + x_b: the last level's term x_b (after its jump, on the
        # step's loop-carried chain) enters by one addition, not three (the exported C's
        # corrected-preview step 1.6 ns less, docs/deploy.md); within an ulp of y + (x_p - x_hat)
        y_law = ((y - x_hat) + x_a) + x_b
        x_law = x_p
        t_law = t + cp[CP_PREVIEW_T]
    # (3) reference and the law: the continuous loop's units, on the model and gains of
    #     the pack (the inner rate pole-matched, lambda_d), with v_hat = d_p u - h_pred;
    #     the units saturate h_pred at h_sat (Remark 1) and add the dither (C7)
    if cp[CP_ROT] != 0.0:
        # (3r) one sine, v = offset + a sin(w t + phase): sin and cos of its phase at t_k
        #      by a rotation from the last sample's, libm's every ROT_EXACT_EVERY samples
        #      (the drift bound there); at t_law = t_k + preview one rotation more; the
        #      same expressions as signal_eval's
        w = cp[CP_REF + 4]
        sn, cn, cs[CS_ROT_LEFT] = sine_phase(k, t, cs[CS_ROT_K], cs[CS_ROT_LEFT], cs[CS_SIN],
                                             cs[CS_COS], cp[CP_ROT_C], cp[CP_ROT_S], w,
                                             cp[CP_REF + 5])
        cs[CS_SIN] = sn
        cs[CS_COS] = cn
        cs[CS_ROT_K] = k
        a = cp[CP_REF + 3]
        y_d_now = cp[CP_REF + 1] + a * sn
        if t_law != t:
            sn_0 = sn
            sn = sn_0 * cp[CP_ROT_PC] + cn * cp[CP_ROT_PS]
            cn = cn * cp[CP_ROT_PC] - sn_0 * cp[CP_ROT_PS]
        x_d = cp[CP_REF + 1] + a * sn
        x_d_dot = 0.0 + a * w * cn
        x_d_ddot = 0.0 - a * w * w * sn
    else:
        x_d, x_d_dot, x_d_ddot = signal_eval(cp, CP_REF, t_law)
        y_d_now = x_d
        if t_law != t:
            y_d_now, _, _ = signal_eval(cp, CP_REF, t)
    # (3g) ``Gains.ref_slew`` (docs/digital.md section 19): the law's reference moved no
    #      faster than the model says the amplifier's slew lets the stage move; the
    #      measured error (CS_Y_D, the internal model's) stays against the reference
    if cp[CP_GOV] != 0.0:
        if k == 0.0:
            cs[CS_GOV_R] = x_d
        m_g = LawModel(d_p, A_bw, B_bw, G_bw, A, B)
        x_d, x_d_dot, x_d_ddot = feasible_reference(
            cs[CS_GOV_R], x_d, x_d_dot, x_d_ddot, h_pred, cp[CP_GOV] * cp[CP_SLEW], Ts, m_g,
            cp[CP_B_MIN], cp[CP_H_SAT])
        cs[CS_GOV_R] = x_d
    # (3v) ``Gains.pre_reverse`` (docs/digital.md section 19): where the reference comes to
    #      rest after a move D, the law's reference overshoots by A = sgn(D) min(a |D|, E)
    #      along a raised cosine of CP_PR_T and returns, so that the stage reaches the
    #      level back along the reversal's inner branch, at a smaller |u| for the next
    #      edge; E the largest measured error |y_d - y| of the move: the overshoot costs
    #      no more error than the move has already made
    if cp[CP_PR] != 0.0:
        if k == 0.0:
            cs[CS_PR_REST] = x_d
        if x_d_dot != 0.0:
            if cs[CS_PR_MOVING] == 0.0:
                cs[CS_PR_MOVING] = 1.0
                cs[CS_PR_EMAX] = 0.0
            if valid:
                cs[CS_PR_EMAX] = max(cs[CS_PR_EMAX], abs(y_d_now - y_meas))
        else:
            if cs[CS_PR_MOVING] != 0.0:
                d_move = x_d - cs[CS_PR_REST]
                cs[CS_PR_AMP] = 0.0
                if cs[CS_PR_EMAX] > cp[CP_PR_EMIN] * abs(d_move):
                    # not after a move the law followed (E under CP_PR_EMIN of it)
                    cs[CS_PR_AMP] = sgn(d_move) * min(cp[CP_PR] * abs(d_move),
                                                      cs[CS_PR_EMAX])
                cs[CS_PR_T0] = t_law
                cs[CS_PR_MOVING] = 0.0
            cs[CS_PR_REST] = x_d
        tau_b = t_law - cs[CS_PR_T0]
        if cs[CS_PR_AMP] != 0.0 and tau_b < cp[CP_PR_T]:
            w_b = 2.0 * math.pi / cp[CP_PR_T]
            half = 0.5 * cs[CS_PR_AMP]
            x_d += half * (1.0 - math.cos(w_b * tau_b))
            x_d_dot += half * w_b * math.sin(w_b * tau_b)
            x_d_ddot += half * w_b * w_b * math.cos(w_b * tau_b)
    x_r_dot = x_d_dot
    x_r_ddot = x_d_ddot
    # (3i) internal model of the reference's lines (``internal_model_rate``, docs/digital.md
    #      section 10): each line's phasor z = p + i q, z <- e^(i w Ts) (z + 2 g Ts e) with
    #      e = y_d(t_k) - y_k, the measured tracking error (before the notch (1n): the
    #      resonators' poles are then poles of the controller from y, zeros of the loop's
    #      sensitivity); the law tracks x_d + sum p (its rates -w q, -w^2 p), so that e
    #      loses its component at every line (the LTI form of adaptive feedforward
    #      cancellation: c = 2 g s / (s^2 + w^2) e). Not advanced on a fault or while the
    #      last command sat at a limit (anti-windup)
    n_im = int(cp[CP_IM_N])
    if n_im > 0:
        e_im = y_d_now - y_meas
        gin = cp[CP_IM_G] * e_im
        if not (valid and cs[CS_SAT] == 0.0 and math.isfinite(gin)):
            gin = 0.0
        if cp[CP_SLEW_HOLD] != 0.0 and cs[CS_SLEWED] != 0.0:
            gin = 0.0       # (4h) held after a slew-clamped sample
        c_0 = 0.0
        c_1 = 0.0
        c_2 = 0.0
        for j in range(n_im):
            w_j = cp[CP_IM + 3 * j + 2]
            p_j = cs[CS_IM + 2 * j]
            q_j = cs[CS_IM + 2 * j + 1]
            c_0 += p_j
            c_1 -= w_j * q_j
            c_2 -= w_j * w_j * p_j
            p_j += gin
            cs[CS_IM + 2 * j] = cp[CP_IM + 3 * j] * p_j - cp[CP_IM + 3 * j + 1] * q_j
            cs[CS_IM + 2 * j + 1] = cp[CP_IM + 3 * j + 1] * p_j + cp[CP_IM + 3 * j] * q_j
        x_d += c_0
        x_d_dot += c_1
        x_d_ddot += c_2
    xi = cs[CS_XI]
    x_tilde = y_law - x_d
    # (3d) the disturbance observer's estimate in the law: v_d - w_hat through the
    #      integral's slot (B v_d = ... - kappa_I xi), v_d_dot - w_dot through the
    #      reference's second derivative (B v_d_dot = x_d_ddot - ...); xi itself is not moved
    xi_law = xi
    if cp[CP_DOB_A] != 0.0:
        xi_law = xi + cp[CP_DOB_XI] * w_hat
        x_d_ddot -= B * w_dot
    m = LawModel(d_p, A_bw, B_bw, G_bw, A, B)
    g = LawGains(kappa_1, cp[CP_K_1], cp[CP_K_2], cp[CP_H_SAT], kappa_I, cp[CP_LAMBDA_D],
                 cp[CP_THETA2_B], cp[CP_B_MIN], cp[CP_DITHER_LO], cp[CP_DITHER_HI],
                 cp[CP_DITHER_AMP], cp[CP_DITHER_W], cp[CP_B_WARN], cp[CP_B_WARN_INV],
                 0.0, 0.0, 0.0)
    if cp[CP_LAW] == LAW_PUBLISHED:
        # (3p) the published law as printed: eq. (8) with the measured y (Remark 3),
        #      eq. (21) on e_hat = h_pred - h_d (docs/corrected-law.md section 1)
        u_dot, h_d = published_law(y, h_pred, u, x_d, x_d_dot, m, g)
    else:
        # (3c) the corrected law (docs/corrected-law.md, (C2)-(C5), (C7))
        u_dot, h_d, _ = corrected_law(t_law, y_law, x_law, h_pred, u, xi_law, x_d, x_d_dot,
                                      x_d_ddot, 0.0, m, g)
        if cp[CP_FF] != 0.0:
            # (3f) ``Gains.two_dof`` (docs/digital.md section 17): the reference's share of
            #      the rate inverted on the feedforward's own model path, the residual on the
            #      law's slope
            u_dot, cs[CS_FF_H] = two_dof_rate(u_dot, h_pred, cs[CS_FF_H], Ts * cs[CS_U_DOT],
                                              x_r_dot, x_r_ddot, m, cp[CP_B_MIN],
                                              cp[CP_H_SAT])
    # (4) slew clamp, Euler step of u (Remark 2), saturation and integral freeze;
    #     a fault holds the last command (u_dot = 0) and the integral
    valid = valid and math.isfinite(u_dot) and math.isfinite(x_tilde)
    if not valid:
        u_dot = 0.0
        cs[CS_FAULTS] += 1.0
    slew = cp[CP_SLEW]
    u_dot_law = u_dot
    u_dot = min(max(u_dot, -slew), slew)
    u_new = u + Ts * u_dot
    sat = 0.0
    if u_new >= cp[CP_U_MAX]:
        u_new = cp[CP_U_MAX]
        sat = 1.0
    elif u_new <= cp[CP_U_MIN]:
        u_new = cp[CP_U_MIN]
        sat = 1.0
    # (4s) ``corrected-notch``: the integral is frozen at the slew limit too (conditional
    #      integration, as the PI baselines' at the rails; docs/digital.md section 14)
    hold = sat
    if cp[CP_NOTCH] != 0.0 and u_dot != u_dot_law:
        hold = 1.0
    if cp[CP_SLEW_HOLD] != 0.0:
        cs[CS_SLEWED] = 1.0 if u_dot != u_dot_law else 0.0
    if valid and (hold == 0.0 or cp[CP_NO_FREEZE] != 0.0) and cp[CP_LAW] != LAW_PUBLISHED:
        cs[CS_XI] = xi + Ts * x_tilde
    cs[CS_SAT] = sat
    cs[CS_U] = u_new
    cs[CS_U_DOT] = (u_new - u) * cp[CP_INV_TS]
    if cp[CP_MIDPOINT] != 0.0:
        # (4m) the held level that equals the law's voltage on average over the sample,
        #      u + Ts u_dot / 2; off the limits from u_dot itself (one product and one sum
        #      after the rate, on the step's loop-carried chain: the exported C's preview
        #      step 2.9 ns less, docs/deploy.md), at a limit half the clipped step
        if sat == 0.0:
            u_mid = u + (0.5 * Ts) * u_dot
        else:
            u_mid = u + 0.5 * (u_new - u)
        u_new = min(max(u_mid, cp[CP_U_MIN]), cp[CP_U_MAX])
    # (4q) ``Gains.dac_shaping`` (docs/digital.md section 18): the command requantised to
    #      the DAC's codes with its error fed back, zeros at the notched mode (dac_shape)
    if cp[CP_NS_ON] != 0.0:
        u_new, e_q = dac_shape(u_new, cp[CP_NS], cp[CP_NS + 1], cs[CS_NS], cs[CS_NS + 1],
                               cp[CP_U_MIN], cp[CP_U_MAX], cp[CP_DAC_Q], cp[CP_DAC_INV_Q],
                               cp[CP_DAC_N_MAX])
        cs[CS_NS + 1] = cs[CS_NS]
        cs[CS_NS] = e_q
    cs[CS_Y_D] = y_d_now
    cs[CS_H_D] = h_d
    # (5) the command enters the delay line; the model of what will be applied
    #     over [t_k, t_{k+1}): the command issued `delay` samples ago, through
    #     the DAC and the slew limit
    if delay > 0:
        out = cs[CS_BUF]
        for i in range(delay - 1):
            cs[CS_BUF + i] = cs[CS_BUF + i + 1]
        cs[CS_BUF + delay - 1] = u_new
    else:
        out = u_new
    if cp[CP_OBS_COMMAND] != 0.0:
        cs[CS_U_NEXT] = out
    elif preview:
        # the preview's first level (2p): the same model_level of the same command (the
        # oldest in the line) from the same level, already computed
        cs[CS_U_NEXT] = lvl_0
    else:
        cs[CS_U_NEXT] = model_level(out, cs[CS_U_APPLIED], cp[CP_U_MIN], cp[CP_U_MAX],
                                    cp[CP_DAC_Q], cp[CP_DAC_INV_Q], cp[CP_DAC_N_MAX],
                                    cp[CP_STEP_CLAMP])
    cs[CS_K] = k + 1.0
    return u_new


@njit(**JIT)
def controller_steps(cs, cp, y, u_applied, out):
    """:func:`controller_step` over arrays ``y``, ``u_applied`` into ``out`` (benchmarks)."""
    cs, cp = borrowed(cs), borrowed(cp)   # no count updates around each step's call
    for i in range(y.shape[0]):
        out[i] = _controller_step(cs, cp, y[i], u_applied[i])


# Last step of the import: drop this module's cached kernels if its sources changed.
from . import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
