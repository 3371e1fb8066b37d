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

The loop's parameters are one record, :class:`Loop`: a NamedTuple of NamedTuples
of floats (the true plant, the controller's model, the laws' gains, the observer's
gain, the sine reference and the disturbance sines), built once in Python by
:func:`loop_record` with every derived constant (``A = -1/tau``, ``theta^2 / B``,
``2 pi f``) formed there under the name the equations use. numba passes it by value
and reads its fields by name: no slot constants, nothing reference-counted in the
stage loop. Every kernel opens by unpacking the record into the paper's letters,
then works in numbered steps tagged with equations. Kernels write into storage
they are given, so batch drivers can reuse it.

Numba options are set once, in ``JIT`` (``_jit.py``, re-exported here); ``INLINE``
adds numba-level inlining for the small scalar leaves and the per-stage glue,
``ASSEMBLER`` LLVM-level inlining for the laws and the assemblers (typed once).
``fastmath`` stays off: it would let LLVM drop the NaN checks that
divergence detection relies on.

The drivers take the record ``P`` and call the one assembler ``_rhs_row``;
``closed_loop_rhs`` and ``control_law`` are the same equations behind one call each.
"""

import math
import warnings
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.core.errors import NumbaIRAssumptionWarning
from numba.core import cgutils
from numba.extending import intrinsic, overload
from llvmlite import ir

from .integrate import RODAS4 as _RODAS4, RODAS5 as _RODAS5, RODAS5P as _RODAS5P
from . import solvers
from .solvers import check as _check

# The options (JIT, INLINE, ASSEMBLER: the two ways to inline) and sgn live in _jit.py,
# and (1a) in the Bouc-Wen block's kernel module, which _kernels cannot import from
# models/ (an import circle; docs/architecture.md, "A block, its record, its functions").
# Both are re-exported here for the modules that take them from _kernels.
from ._jit import ASSEMBLER, INLINE, JIT, sgn  # noqa: F401
from ._bouc_wen_kernels import bouc_wen_partials, bouc_wen_rate  # noqa: F401

# numba's SSA pass warns ("variable ... is not in scope") about the locals of
# the fast/general dispatch overloads below, which are inlined at the IR level;
# the results are checked bit for bit (tests/test_section_v_bits.py).
warnings.filterwarnings("ignore", message=r"variable '_\w+_overload__locals",
                        category=NumbaIRAssumptionWarning)


def sincos(x):
    """(sin x, cos x). Compiled code makes one call of the C library's ``sincos``
    (the same bits as ``sin`` and ``cos``, ``tests/test_fast_paths.py``)."""
    return math.sin(x), math.cos(x)


@intrinsic
def _sincos_libm(typingctx, x):
    sig = types.UniTuple(types.float64, 2)(types.float64)

    def codegen(context, builder, signature, args):
        dbl = ir.DoubleType()
        fnty = ir.FunctionType(ir.VoidType(), [dbl, dbl.as_pointer(), dbl.as_pointer()])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "sincos")
        p_s = cgutils.alloca_once(builder, dbl)
        p_c = cgutils.alloca_once(builder, dbl)
        builder.call(fn, [args[0], p_s, p_c])
        return context.make_tuple(builder, signature.return_type,
                                  [builder.load(p_s), builder.load(p_c)])
    return sig, codegen


@overload(sincos)
def _sincos_overload(x):
    if isinstance(x, types.Float):
        return lambda x: _sincos_libm(x)


# --- state vector -----------------------------------------------------------
Z_X, Z_H, Z_X_HAT, Z_H_HAT, Z_U, Z_XI = 0, 1, 2, 3, 4, 5
N_STATE = 6

# --- controller kinds ---------------------------------------------------------
LAW_OPEN_LOOP, LAW_PUBLISHED, LAW_CORRECTED = 0, 1, 2

# --- recorded outputs ---------------------------------------------------------
O_Y, O_Y_D, O_U, O_U_DOT, O_H_D = 0, 1, 2, 3, 4
N_OUT = 5

# --- integration status -------------------------------------------------------
# the generic drivers' codes (solvers.py), the same in every loop
from .solvers import (DBL_MAX, STATUS_BOUND, STATUS_MAX_STEPS,  # noqa: E402
                      STATUS_NONFINITE, STATUS_OK, STATUS_STEP_COLLAPSE)


DITHER_ASYMMETRY = 0.5
"""|b(+) - b(-)| (µm/V) below which minor loops move h too little to dither."""


def _dither_band(m, dither_amp, b_warn):
    """The band lo < |h_hat| < hi where the dither of eq. (C7) may act (Python, once per run).

    Its conditions are B_bw > 0, |2 B_bw h_hat| > ``DITHER_ASYMMETRY`` and
    b_low < b_warn with b_low = min(b(+), b(-)) = (d_p - A_bw) + (G_bw - B_bw)|h_hat|,
    affine in |h_hat|: so they reduce to a band, found once per run, and the
    law pays one comparison per evaluation where the dither never acts.
    ``m`` is the controller's model (:class:`LawModel`).
    """
    never = (math.inf, math.inf)
    B_bw = m.B_bw
    if dither_amp == 0.0 or b_warn <= 0.0 or B_bw <= 0.0:
        return never
    lo = DITHER_ASYMMETRY / (2.0 * B_bw)
    hi = math.inf
    c0 = m.d_p - m.A_bw
    c1 = m.G_bw - B_bw
    if c1 < 0.0:
        lo = max(lo, (b_warn - c0) / c1)
    elif c1 > 0.0:
        hi = (b_warn - c0) / c1
    elif c0 >= b_warn:
        return never
    return lo, hi


@njit(**INLINE)
def dither_weight_partials(h_hat, m, g):
    """Weight in [0, 1] of the dither of eq. (C7) (docs/corrected-law.md 3.5), and dw/dh_hat.

    ``m, g`` are the controller's model and gains (:class:`LawModel`, :class:`LawGains`);
    see :func:`_dither_weight_partials` (the same on scalars).
    """
    return _dither_weight_partials(h_hat, g.dither_lo, g.dither_hi, m.d_p - m.A_bw,
                                   m.G_bw - m.B_bw, g.b_warn, g.b_warn_inv)


@njit(**INLINE)
def _dither_weight_partials(h_hat, lo, hi, c0, c1, b_warn, b_warn_inv):
    """Weight in [0, 1] of the dither of eq. (C7), and dw/dh_hat (1/µm).

    ``lo, hi`` is the band of :func:`_dither_band`, ``c0 + c1 |h_hat|`` the
    smaller branch slope (µm/V), ``b_warn`` (µm/V) and its inverse.

    A minor loop of amplitude du changes h by -2 B_bw h du (the G_bw terms
    cancel between the branches), so dithering pumps h toward zero when
    B_bw > 0. The weight ramps from 0 to 1 as the smaller branch slope
    min(b(+), b(-)) falls from ``b_warn`` to 0, inside the band of
    :func:`_dither_band`, and is 0 outside it. It does not depend on the sign
    of u_dot, so it cannot chatter with it. Written without branches: a
    branch on h_hat here cost the stage loop about 40 % (measured on ode5).
    The derivative (1/µm) is one-sided at the ramp's corners and 0 outside
    the band.
    """
    a = abs(h_hat)
    inside = 1.0 if (a > lo) & (a < hi) else 0.0
    b_low = c0 + c1 * a
    ramp_raw = (b_warn - b_low) * b_warn_inv
    ramp = min(1.0, max(0.0, ramp_raw))
    on_ramp = 1.0 if (ramp_raw > 0.0) & (ramp_raw < 1.0) else 0.0
    d_ramp = -c1 * sgn(h_hat) * b_warn_inv * on_ramp
    return inside * ramp, inside * d_ramp


@njit(**INLINE)
def dither_weight(h_hat, m, g):
    """Weight in [0, 1] of the dither of eq. (C7) (:func:`dither_weight_partials`)."""
    return dither_weight_partials(h_hat, m, g)[0]


@njit(**INLINE)
def dither_wave_partials(cycles):
    """Rate waveform of the dither, 64 p (1 - p) (1 - 2 p) at phase p = frac(cycles),
    and its derivative 64 (1 - 6 p + 6 p^2) with respect to ``cycles``.

    The voltage it integrates to, (32 p^2 (1 - p)^2 - 1) / f_d, swings between
    -1 and +1 like a cosine, with a continuous rate and acceleration. A
    polynomial rather than ``math.cos``: a libm call in the stage loop costs
    more than this arithmetic.
    """
    p = cycles - math.floor(cycles)
    return 64.0 * p * (1.0 - p) * (1.0 - 2.0 * p), 64.0 * (1.0 - 6.0 * p + 6.0 * p * p)


@njit(**INLINE)
def dither_wave(cycles):
    """Rate waveform of the dither (:func:`dither_wave_partials`)."""
    return dither_wave_partials(cycles)[0]


# --- the laws: one unit each, composed by one assembler (_rhs_row) --------
# A law unit is a pure function of the controller's inputs (y, its own states,
# the reference) and the loop's records; it returns u_dot (V/s) and h_d (µm).
# Its Python side (gain type, validation, TOML keys, how it fills the pack) is
# piezoloop/laws/<name>.py; the ids below are the kernels' ``law`` argument.

@njit(**INLINE)
def _h_seen(h_hat, h_sat):
    """h_hat as the laws see it, saturated at ``h_sat`` (Remark 1), and d h_seen / d h_hat.

    Saturating the estimate the law sees limits observer peaking; 0 disables it.
    Helpers with branches take scalars, not the pack: an array passed into
    a branchy inlined helper costs reference counts in the stage loop.
    """
    if h_sat > 0.0:
        return min(max(h_hat, -h_sat), h_sat), (0.0 if abs(h_hat) >= h_sat else 1.0)
    return h_hat, 1.0


# The units take the controller's model and their gains as two records
# (NamedTuples of floats: numba passes them by value, as tuples, and reads their
# fields by name), fields of the continuous loop's record (:class:`Loop`, built once
# per run by ``loop_record``), and formed by the sampled loop and the hand from theirs.
# An array passed into a unit inside the law's branch cost reference counts at every
# evaluation (ode5 about 1.7x slower). One unit serves every loop: the continuous
# loop, the sampled-data step (_digital_kernels) and the hand (_hand_kernels).

class LawModel(NamedTuple):
    """The controller's model of the plant, as the laws and the observer read it.

    d_p (µm/V), A_bw (µm/V), B_bw (1/V), G_bw (1/V) of (1a)-(1b); A = -1/tau and
    B = 1/tau (1/s) of (1b).
    """

    d_p: float
    A_bw: float
    B_bw: float
    G_bw: float
    A: float
    B: float


class LawGains(NamedTuple):
    """Every law's gains, derived constants formed once (units as in ``docs/notation.md``).

    kappa_1 (1/s), k_1 (µm^0.5/s), k_2 (1/s), h_sat (µm, 0: off), kappa_I (1/s^2),
    lambda_ (1/s; the sampled loop passes its pole-matched lambda_d), theta2_B =
    theta^2 / B (µm/s^2 per µm), b_min (µm/V), the dither (C7): its band dither_lo,
    dither_hi (µm; lo >= hi: off), dither_amp = U_d f_d (V/s), dither_w = f_d (Hz),
    b_warn (µm/V) and b_warn_inv = 1/b_warn; the open loop's voltage sine: u_amp (V),
    u_w (rad/s), u_aw = u_amp u_w (V/s).
    """

    kappa_1: float
    k_1: float
    k_2: float
    h_sat: float
    kappa_I: float
    lambda_: float
    theta2_B: float
    b_min: float
    dither_lo: float
    dither_hi: float
    dither_amp: float
    dither_w: float
    b_warn: float
    b_warn_inv: float
    u_amp: float
    u_w: float
    u_aw: float


class BoucWenPlant(NamedTuple):
    """The true plant (1a)-(1b) of the continuous loop's fast path.

    d_p (µm/V), A_bw (µm/V), B_bw (1/V), G_bw (1/V); A = -1/tau and B = 1/tau (1/s).
    """

    d_p: float
    A_bw: float
    B_bw: float
    G_bw: float
    A: float
    B: float


class SineReference(NamedTuple):
    """x_d = off + amp sin(w t + phase) (µm), with w = 2 pi f (rad/s), aw = amp w
    (µm/s) and naww = -amp w^2 (µm/s^2), the factors of its derivatives."""

    off: float
    amp: float
    w: float
    phase: float
    aw: float
    naww: float


class DisturbanceSines(NamedTuple):
    """delta_x and delta_h (µm/s), each off + amp sin(omega t + phase) (omega in rad/s)."""

    x_off: float
    x_amp: float
    x_omega: float
    x_phase: float
    h_off: float
    h_amp: float
    h_omega: float
    h_phase: float


class Loop(NamedTuple):
    """The continuous loop's record: every parameter the drivers read, formed once.

    plant (:class:`BoucWenPlant`, the true plant, or :class:`GeneralPlant`, any model of
    ``models.KINDS``), model (:class:`LawModel`, the
    controller's and observer's), gains (:class:`LawGains`), the observer's gain
    S^-1 C^T = [two_theta, -theta2_B] of eq. (3) (two_theta = 2 theta in 1/s,
    theta2_B = theta^2 / B), ref (:class:`SineReference`, or :class:`SignalReference`) and
    dist (:class:`DisturbanceSines`, or :class:`SignalDisturbances`). Built by
    :func:`loop_record` (``api.Scenario.loop``); the field types choose the blocks the
    assembler ``_rhs_row`` calls, at compile time.
    """

    plant: BoucWenPlant
    model: LawModel
    gains: LawGains
    two_theta: float
    theta2_B: float
    ref: SineReference
    dist: DisturbanceSines


class LawParams(NamedTuple):
    """A law's parameters as its user gives them (``laws/*.py``, ``Law.params``); the
    ones a law does not use stay 0. k_1 (µm^0.5/s), k_2, kappa_1 (1/s), theta (1/s),
    kappa_I (1/s^2), lambda_ (1/s), b_min (µm/V), h_sat (µm), the open loop's
    voltage sine u_amp (V) and u_freq (Hz), the dither (C7) dither_amp (V) and
    dither_freq (Hz), b_warn (µm/V)."""

    k_1: float = 0.0
    k_2: float = 0.0
    kappa_1: float = 0.0
    theta: float = 0.0
    kappa_I: float = 0.0
    lambda_: float = 0.0
    b_min: float = 0.0
    h_sat: float = 0.0
    u_amp: float = 0.0
    u_freq: float = 0.0
    dither_amp: float = 0.0
    dither_freq: float = 0.0
    b_warn: float = 0.0


def bouc_wen_record(d_p, A_bw, B_bw, G_bw, tau, cls=BoucWenPlant):
    """(1a)-(1b) as a record ``cls`` (:class:`BoucWenPlant` or :class:`LawModel`), with
    ``A = -1/tau`` and ``B = 1/tau`` (1/s) formed here once."""
    tau = float(tau)
    return cls(float(d_p), float(A_bw), float(B_bw), float(G_bw), -1.0 / tau, 1.0 / tau)


def loop_record(plant, model, p, dist, ref):
    """The continuous loop's :class:`Loop`, every derived constant formed once.

    Parameters
    ----------
    plant, model : PlantParams
        The true plant and the controller's model: ``d_p, A_bw, B_bw, G_bw, tau``.
    p : LawParams
        The law's parameters (``Law.params``).
    dist : sequence of 8 floats
        ``params.Disturbance`` (DisturbanceSines order, µm/s and rad/s).
    ref : params.Reference
        ``amplitude`` (µm), ``frequency`` (Hz), ``offset`` (µm), ``phase`` (rad).

    Notes
    -----
    Plain Python arithmetic is IEEE double like numba's (no ``fastmath``), so
    ``A = -1/tau``, ``theta^2 / B``, ``2 pi f``, ``a w`` and ``-a w^2`` here are the
    bits the kernels used to form themselves at every run's start.
    """
    pl = bouc_wen_record(plant.d_p, plant.A_bw, plant.B_bw, plant.G_bw, plant.tau)
    m = bouc_wen_record(model.d_p, model.A_bw, model.B_bw, model.G_bw, model.tau, LawModel)
    p = LawParams(*map(float, p))
    # (1) observer gain S^-1 C^T = [2 theta, -theta^2/B] of eq. (3)
    theta = p.theta
    theta2_B = theta * theta / m.B
    # (2) the open loop's voltage u = U sin(w_u t), and the dither (C7): U_d f_d
    w_u = 2.0 * math.pi * p.u_freq
    dither_amp = p.dither_amp * p.dither_freq
    lo, hi = _dither_band(m, dither_amp, p.b_warn)
    b_warn_inv = 1.0 / p.b_warn if p.b_warn > 0.0 else 0.0
    g = LawGains(p.kappa_1, p.k_1, p.k_2, p.h_sat, p.kappa_I, p.lambda_, theta2_B, p.b_min,
                 lo, hi, dither_amp, p.dither_freq, p.b_warn, b_warn_inv, p.u_amp, w_u,
                 p.u_amp * w_u)
    # (3) reference x_d = off + a sin(w t + phase) and its derivatives' factors
    amp = float(ref.amplitude)
    w = 2.0 * math.pi * float(ref.frequency)
    r = SineReference(float(ref.offset), amp, w, float(ref.phase), amp * w, -amp * w * w)
    return Loop(pl, m, g, 2.0 * theta, theta2_B, r, DisturbanceSines(*map(float, dist)))


@njit(**INLINE)
def _with_plant(P, row):
    """``P`` with the true plant of ``row`` = [d_p, A_bw, B_bw, G_bw, tau] (``monte_carlo``'s
    draws), ``A = -1/tau`` and ``B = 1/tau`` formed as :func:`bouc_wen_record` does."""
    tau = row[4]
    return Loop(BoucWenPlant(row[0], row[1], row[2], row[3], -1.0 / tau, 1.0 / tau), P.model,
                P.gains, P.two_theta, P.theta2_B, P.ref, P.dist)


@njit(**ASSEMBLER)
def open_loop_law(t, g):
    """Open loop: the voltage u = U sin(w_u t) (V) and its rate u_dot (V/s), in closed form.

    ``g`` is the loop's :class:`LawGains`. The fast path's voltage sine (``u_amp, u_w,
    u_aw``); with a :class:`SignalReference` the voltage pack is evaluated instead (``_voltage``).
    """
    w_u = g.u_w
    return g.u_amp * math.sin(w_u * t), g.u_aw * math.cos(w_u * t)


@njit(**ASSEMBLER)
def published_law(y, h_hat, u, x_d, x_d_dot, m, g):
    """The published law, eqs. (8), (12), (21): (u_dot, h_d) in V/s and µm.

    ``y`` (µm) is the measurement, ``h_hat`` the observer's estimate (µm),
    ``u`` the controller's integrator (V), ``x_d, x_d_dot`` the reference (µm, µm/s);
    ``m`` the model (:class:`LawModel`), ``g`` the gains (:class:`LawGains`).
    """
    # (0) unpack: the controller's model of the plant and its gains
    d_p, A_bw, _, _, A, B = m
    kappa_1, k_1, k_2, h_sat = g.kappa_1, g.k_1, g.k_2, g.h_sat
    h_hat = _h_seen(h_hat, h_sat)[0]
    x_tilde = y - x_d
    # (1) eq. (8): virtual control, with x_tilde from the measurement (Remark 3)
    h_d = ((A + kappa_1) * x_tilde + A * x_d - x_d_dot + B * d_p * u) / B
    # (2) eq. (21): the output-feedback law on e_hat = h_hat - h_d
    e_hat = h_hat - h_d
    u_dot = (-k_1 * sgn(e_hat) * math.sqrt(abs(e_hat)) - k_2 * e_hat) / A_bw
    return u_dot, h_d


@njit(**ASSEMBLER)
def corrected_law(t, y, x_hat, h_hat, u, xi, x_d, x_d_dot, x_d_ddot, x_d_dddot, m, g):
    """The corrected law (docs/corrected-law.md), with its exact gradient.

    Parameters
    ----------
    t : float
        Time, s (the dither's phase).
    y, x_hat, h_hat : float
        Measurement and observer estimates, µm.
    u, xi : float
        The controller's states: voltage (V) and integral of the tracking error (µm s).
    x_d, x_d_dot, x_d_ddot, x_d_dddot : float
        Reference and its first three derivatives (µm, µm/s, ...); ``x_d_dddot``
        enters only the gradient.
    m, g : LawModel, LawGains
        The controller's model and the gains (``P.model``, ``P.gains`` of the
        continuous loop's :class:`Loop`; the sampled-data step and the hand form their own).

    Returns
    -------
    u_dot : float
        V/s.
    h_d : float
        d_p u - v_d, µm.
    grad : tuple of 6 floats
        d u_dot / d (y, x_hat, h_hat, u, xi, t).

    Notes
    -----
    Forward mode in lockstep: each value line is followed by the partials of
    that intermediate (``<name>_<variable>``), so the law and its Jacobian
    are one source. The value lines are the law's floating-point expressions
    exactly (the bits of Section V); where only ``u_dot`` and ``h_d`` are
    used, the partials are dead pure-float arithmetic and LLVM removes them
    after inlining (ode5 does not slow down, docs/performance.md). ``sgn(r)``,
    ``sgn(h_hat)``, the active branch of ``max(b_hat, b_min)``, of the
    ``h_sat`` clip and of the dither's ramp are held at their values
    (one-sided derivatives at a kink).
    """
    # (0) unpack: the controller's model of the plant and its gains
    d_p, A_bw, B_bw, G_bw, A, B = m
    kappa_1, h_sat, kappa_I, lambda_, theta2_B, b_min = (g.kappa_1, g.h_sat, g.kappa_I,
                                                         g.lambda_, g.theta2_B, g.b_min)
    dither_lo, dither_hi, dither_amp, dither_w, b_warn, b_warn_inv = (
        g.dither_lo, g.dither_hi, g.dither_amp, g.dither_w, g.b_warn, g.b_warn_inv)
    # (1) Remark 1: the estimate the law sees
    h_hat, hs_h = _h_seen(h_hat, h_sat)
    x_tilde = y - x_d
    xt_y, xt_t = 1.0, -x_d_dot
    # (2) lumped input estimate v_hat = d_p u - h_hat; with the printed
    #     observer it absorbs a constant delta_x (B v_hat -> B v + delta_x)
    v_hat = d_p * u - h_hat
    vh_h, vh_u = -hs_h, d_p
    y_dot_hat = A * y + B * v_hat
    ydh_y, ydh_h, ydh_u = A, B * vh_h, B * vh_u
    # (3) outer loop: B v_d = x_d_dot - A y - kappa_1 x_tilde - kappa_I xi
    v_d = (x_d_dot - A * y - kappa_1 * x_tilde - kappa_I * xi) / B
    vd_y, vd_xi = (-A - kappa_1 * xt_y) / B, -kappa_I / B
    vd_t = (x_d_ddot - kappa_1 * xt_t) / B
    v_d_dot = (x_d_ddot - A * y_dot_hat - kappa_1 * (y_dot_hat - x_d_dot) - kappa_I * x_tilde) / B
    Ak = A + kappa_1
    vdd_y = (-Ak * ydh_y - kappa_I * xt_y) / B
    vdd_h, vdd_u = -Ak * ydh_h / B, -Ak * ydh_u / B
    vdd_t = (x_d_dddot + kappa_1 * x_d_ddot - kappa_I * xt_t) / B
    e_v = v_hat - v_d
    ev_y, ev_h, ev_u, ev_xi, ev_t = -vd_y, vh_h, vh_u, -vd_xi, -vd_t
    # (4) desired rate of v_hat: the observer's own correction (eq. (4),
    #     second row) is known to the controller and is cancelled exactly
    r = v_d_dot + theta2_B * (x_hat - y) - lambda_ * e_v
    r_y = vdd_y - theta2_B - lambda_ * ev_y
    r_xh = theta2_B
    r_h = vdd_h - lambda_ * ev_h
    r_u = vdd_u - lambda_ * ev_u
    r_xi = -lambda_ * ev_xi
    r_t = vdd_t - lambda_ * ev_t
    # (5) true input gain dv/du = d_p - A_bw + B_bw sgn(u_dot) h + G_bw |h|;
    #     sgn(u_dot) = sgn(r) whenever the gain is positive
    sgn_r = sgn(r)
    b_hat = d_p - A_bw + sgn_r * B_bw * h_hat + G_bw * abs(h_hat)
    b = max(b_hat, b_min)
    b_h = (sgn_r * B_bw + G_bw * sgn(h_hat)) * hs_h if b_hat > b_min else 0.0
    u_dot = r / b
    ud_y, ud_xh, ud_u, ud_xi, ud_t = r_y / b, r_xh / b, r_u / b, r_xi / b, r_t / b
    ud_h = r_h / b - u_dot * b_h / b
    # (6) eq. (C7): where a branch's slope is nearly lost, a small dither in u
    #     pumps h_hat (and h) back through minor loops; its band is found once
    #     per run (_dither_band), and an empty band skips it (a run constant)
    if dither_lo < dither_hi:
        w, w_h = _dither_weight_partials(h_hat, dither_lo, dither_hi, d_p - A_bw, G_bw - B_bw,
                                         b_warn, b_warn_inv)
        wave, wave_c = dither_wave_partials(dither_w * t)
        u_dot += w * dither_amp * wave
        ud_h += w_h * hs_h * dither_amp * wave
        ud_t += w * dither_amp * wave_c * dither_w
    return u_dot, d_p * u - v_d, (ud_y, ud_xh, ud_h, ud_u, ud_xi, ud_t)


@njit(**INLINE)
def _reference(t, s_phi, c_phi, r):
    """The fast path's sine reference ``r`` (:class:`SineReference`): x_d and three
    derivatives (µm, µm/s, ...).

    ``s_phi, c_phi`` are sin and cos of the phase ``w t + phase``.
    """
    return r.off + r.amp * s_phi, r.aw * c_phi, r.naww * s_phi, r.naww * r.w * c_phi


@njit(**ASSEMBLER)
def _law(t, y, x_hat, h_hat, u, xi, s_phi, c_phi, P, law):
    """The controller of ``control_law`` on scalars: (y_d, u, u_dot, h_d).

    ``s_phi, c_phi`` are sin and cos of the reference phase ``w t + phase`` of a
    :class:`SineReference` (``_ref_phase``; drivers on a uniform grid can supply them by
    rotation instead of calls); a reference given as signal packs ignores them.
    """
    # (1) reference x_d, x_d_dot, x_d_ddot (y_d = x_d since C = 1)
    x_d, x_d_dot, x_d_ddot, _ = _ref_eval(P.ref, t, s_phi, c_phi)
    if law == LAW_OPEN_LOOP:
        u_ol, u_dot = _voltage(P, t)
        return x_d, u_ol, u_dot, math.nan
    return _law_xd(t, y, x_hat, h_hat, u, xi, x_d, x_d_dot, x_d_ddot, P, law)


@njit(**ASSEMBLER)
def _law_xd(t, y, x_hat, h_hat, u, xi, x_d, x_d_dot, x_d_ddot, P, law):
    """The closed-loop law ``law`` on a given reference: (y_d, u, u_dot, h_d).

    ``x_d, x_d_dot, x_d_ddot`` (µm, µm/s, µm/s^2) from any reference signal.
    """
    m = P.model
    g = P.gains
    if law == LAW_PUBLISHED:
        u_dot, h_d = published_law(y, h_hat, u, x_d, x_d_dot, m, g)
        return x_d, u, u_dot, h_d
    u_dot, h_d, _ = corrected_law(t, y, x_hat, h_hat, u, xi, x_d, x_d_dot, x_d_ddot, 0.0, m, g)
    return x_d, u, u_dot, h_d


@njit(**INLINE)
def _offset_sine(t, offset, amplitude, omega, phase):
    """offset + amplitude sin(omega t + phase) (µm/s) and its time derivative.

    An absent sine is not evaluated (its term is exactly 0).
    """
    if amplitude != 0.0:
        phi = omega * t + phase
        return offset + amplitude * math.sin(phi), amplitude * omega * math.cos(phi)
    return offset, 0.0


@njit(**INLINE)
def _disturbances(t, d):
    """(delta_x, delta_h) of the sines ``d`` (:class:`DisturbanceSines`), µm/s, and their
    time derivatives."""
    delta_x, ddx_t = _offset_sine(t, d.x_off, d.x_amp, d.x_omega, d.x_phase)
    delta_h, ddh_t = _offset_sine(t, d.h_off, d.h_amp, d.h_omega, d.h_phase)
    return delta_x, delta_h, ddx_t, ddh_t


@njit(**ASSEMBLER)
def _observer(x_hat, h_hat, y, u, u_dot, m, two_theta, theta2_B):
    """Observer eq. (4), g of eq. (2), gain S^-1 C^T = [2 theta, -theta^2/B] (S of eq. (3)
    in closed form), on the controller's model: (x_hat_dot, h_hat_dot) in µm/s.

    ``m`` is the model (:class:`LawModel`). Also returns d h_hat_dot / d h_hat
    and d h_hat_dot / d u_dot (1/s, µm/V); the first row and the innovation
    term are linear (``_jacobian_corrected``).
    """
    d_p, A_bw, B_bw, G_bw, A, B = m
    innovation = x_hat - y
    x_hat_dot = A * x_hat + B * (d_p * u - h_hat) - two_theta * innovation
    g, g_h, g_ud = bouc_wen_partials(h_hat, u_dot, A_bw, B_bw, G_bw)
    return x_hat_dot, g + theta2_B * innovation, g_h, g_ud


# --- the general path's blocks: any plant model, any reference and disturbance signal --
# One assembler (``_rhs_row`` below) serves both: the blocks it calls are chosen by
# numba's typing from the record's field types (``@overload`` on the type), so the
# paper's configuration -- a ``BoucWenPlant``, a ``SineReference`` and
# ``DisturbanceSines`` -- is one specialisation whose machine code holds nothing of
# the other, and any model of ``models.KINDS`` (``GeneralPlant``) with signal packs
# (``SignalReference``, ``SignalDisturbances``; SIG_* layouts) the other.
KIND_BOUC_WEN, KIND_GENERALIZED_BOUC_WEN, KIND_PRANDTL_ISHLINSKII = 0, 1, 2
# plant packs: every kind starts with the linear stage (1b), A = -1/tau, B = 1/tau
PK_A, PK_B = 0, 1
PK_D_P, PK_A_BW, PK_B_BW, PK_G_BW = 2, 3, 4, 5                # Bouc-Wen (1a)
PK_BETA_2, PK_BETA_3, PK_BETA_4, PK_BETA_5, PK_BETA_6, PK_N_BW = 6, 7, 8, 9, 10, 11  # (G1)
PK_N_OP = 2  # Prandtl-Ishlinskii: [A, B, n, r_1..r_n (V), w_1..w_n (µm/V)]
L_X, L_M0, L_M1, L_X_HAT, L_H_HAT, L_U, L_XI = 0, 1, 2, 3, 4, 5, 6

# signal packs (docs/architecture.md, "Signals"): sums of sines, or a scipy PPoly
SIG_SINES, SIG_PPOLY = 0, 1


@njit(**INLINE)
def _ppoly_horner(pack, i, dx, n, k):
    """Value, first and second derivative of piece ``i`` of a SIG_PPOLY pack at ``dx``."""
    off = 5 + n  # c[m, i] sits at off + m n + i
    v = pack[off + i]
    d1 = 0.0
    d2 = 0.0
    for m in range(1, k + 1):
        d2 = d2 * dx + 2.0 * d1
        d1 = d1 * dx + v
        v = v * dx + pack[off + m * n + i]
    return v, d1, d2


@njit(**ASSEMBLER)
def signal_eval(pack, t):
    """(v, v_dot, v_ddot) of a signal pack at time ``t`` (s); layouts: docs/architecture.md.

    SIG_SINES: ``v = offset + sum a_i sin(w_i t + phi_i)``. SIG_PPOLY: scipy's
    PPoly convention, wrapped by ``period`` when it is > 0, otherwise the end
    values held (derivatives 0) outside ``[x_0, x_n]`` (at the ends themselves
    the end pieces' derivatives, as ``signals.evaluate_pack``).
    """
    if pack[0] == SIG_SINES:
        v = pack[1]
        v_dot = 0.0
        v_ddot = 0.0
        for i in range(int(pack[2])):
            a = pack[3 + 3 * i]
            w = pack[4 + 3 * i]
            s, c = sincos(w * t + pack[5 + 3 * i])
            v += a * s
            v_dot += a * w * c
            v_ddot -= a * w * w * s
        return v, v_dot, v_ddot
    period = pack[1]
    n = int(pack[2])
    k = int(pack[3])
    x_0 = pack[4]
    x_n = pack[4 + n]
    tt = t
    if period > 0.0:
        tt = x_0 + (t - x_0) % period
    elif t < x_0:
        return _ppoly_horner(pack, 0, 0.0, n, k)[0], 0.0, 0.0
    elif t > x_n:
        return _ppoly_horner(pack, n - 1, x_n - pack[4 + n - 1], n, k)[0], 0.0, 0.0
    # the piece i with x_i <= tt < x_{i+1}, by bisection
    lo = 0
    hi = n
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if pack[4 + mid] <= tt:
            lo = mid
        else:
            hi = mid
    return _ppoly_horner(pack, lo, tt - pack[4 + lo], n, k)


# --- plant blocks: one registry, the dispatch generated from it (issue 16) -----------
# A plant model registers its compiled functions once, in its own module:
#   rate(z, u, u_dot, delta_x, delta_h, pk, lay, dz) -> v   the plant block's rates into dz
#       (x and the model's slots lay[L_M0]:lay[L_M1]), the lumped input v returned (µm);
#       ``pk`` is the model's ``kernel_pack()``
#   advance(ps, pp, level, t0)    the sampled plant over one sample under the held voltage
#       ``level`` (``_digital_kernels`` layout), or None when the model has no sampled plant.
# The kernel code of a model is its position in ``models.KINDS``. ``_plant_rates`` (and
# ``_digital_kernels._plant_apply``) call a chain ``if kind == 0: rate_0(...) elif ...``
# that is generated, at numba's typing time, from that registry: no kernel names a model,
# every model shares one compiled driver (kind stays a runtime switch, as before), and the
# chain is compiled into the caller's cache. The numba-cache marker below puts
# ``models/__init__.py`` (and so every model module it imports) into this module's
# import closure: an edit of a model recompiles the drivers that hold its equations.
# numba-cache-closure: models/__init__.py


class PlantBlock(NamedTuple):
    """A plant model's compiled functions (see the comment above)."""

    rate: object
    advance: object = None


PLANT_BLOCKS = {}
"""Model class -> :class:`PlantBlock`, filled by :func:`register_plant` in each model module."""


def register_plant(cls, rate, advance=None):
    """Make ``rate`` (and ``advance``) the compiled plant functions of model class ``cls``.

    Registering a class twice is refused: one home per equation. Returns ``cls``.
    """
    if cls in PLANT_BLOCKS:
        raise ValueError(f"register_plant: {cls.__name__} is already registered")
    PLANT_BLOCKS[cls] = PlantBlock(rate, advance)
    return cls


def plant_entries(what):
    """``((kernel kind, function), ...)`` of every registered model that has ``what``
    (``"rate"`` or ``"advance"``), in the kind order of ``models.KINDS``."""
    from . import models   # its import registers every model's block

    out = []
    for code, cls in enumerate(models.KINDS.values()):
        fn = getattr(PLANT_BLOCKS[cls], what) if cls in PLANT_BLOCKS else None
        if fn is not None:
            out.append((code, fn))
    return tuple(out)


# numba needs the chain as code; a loop over a tuple of functions cannot be typed with a
# runtime index. The rate chain is generated as one flat function; the advance chain is
# built by recursion, each link a closure over (code, fn, next).
_CHAIN = dict(ASSEMBLER, cache=False)   # compiled into (and cached with) the caller


def _rate_chain(entries):
    """One flat ``if kind == c0: ... elif ...`` over the registered rates.

    Its source is generated (numba cannot index a tuple of functions at run time). A
    recursion of one closure per link, as ``_advance_chain`` is, gives the same bits, but
    with four models the Prandtl-Ishlinskii plant ran 1.16x slower on it than on this
    flat chain (docs/models.md, "Run-time cost to the other models").
    """
    args = "z, u, u_dot, delta_x, delta_h, pk, lay, dz"
    ns = {f"fn{i}": fn for i, (_, fn) in enumerate(entries)}
    lines = [f"def chain(kind, {args}):"]
    for i, (code, _) in enumerate(entries[:-1]):
        lines.append(f"    {'if' if i == 0 else 'elif'} kind == {code}:")
        lines.append(f"        return fn{i}({args})")
    # the last one unchecked: kinds are checked in Python (models.validate)
    lines.append(f"    return fn{len(entries) - 1}({args})")
    exec("\n".join(lines), ns)
    return ns["chain"]


def plant_rate(kind, z, u, u_dot, delta_x, delta_h, pk, lay, dz):
    """The registered rate of model ``kind`` (compiled code only; see :func:`_plant_rates`)."""
    raise NotImplementedError("plant_rate runs only in compiled code")


@overload(plant_rate, jit_options=_CHAIN)
def _plant_rate_overload(kind, z, u, u_dot, delta_x, delta_h, pk, lay, dz):
    return _rate_chain(plant_entries("rate"))


def _advance_chain(entries):
    code, fn = entries[0]
    if len(entries) == 1:
        def last(kind, ps, pp, level, t0):
            fn(ps, pp, level, t0)
        return last
    rest = njit(**_CHAIN)(_advance_chain(entries[1:]))

    def link(kind, ps, pp, level, t0):
        if kind == code:
            fn(ps, pp, level, t0)
        else:
            rest(kind, ps, pp, level, t0)
    return link


def plant_advance(kind, ps, pp, level, t0):
    """The registered sampled-plant advance of model ``kind`` (compiled code only)."""
    raise NotImplementedError("plant_advance runs only in compiled code")


@overload(plant_advance, jit_options=_CHAIN)
def _plant_advance_overload(kind, ps, pp, level, t0):
    return _advance_chain(plant_entries("advance"))


@njit(**INLINE)
def stage_1b(x, v, delta_x, pk):
    """x_dot of (1b), ``A x + B v + delta_x`` (µm/s), with ``A, B`` of the pack (PK_A, PK_B)."""
    return pk[PK_A] * x + pk[PK_B] * v + delta_x


@njit(**ASSEMBLER)
def _plant_rates(z, u, u_dot, delta_x, delta_h, kind, pk, lay, dz):
    """The plant block of model ``kind`` (its rates into ``dz``); returns the lumped input v (µm).

    ``kind`` is the model's kernel code (``models.KERNEL_KIND``), ``pk`` its
    ``kernel_pack()``; the model's own registered ``rate`` does the work
    (``models/*.py``; ``docs/models.md``).
    """
    return plant_rate(kind, z, u, u_dot, delta_x, delta_h, pk, lay, dz)


class GeneralPlant(NamedTuple):
    """A plant model of ``models.KINDS`` on the general path, through its registered rate.

    kind (its kernel code, ``models.KERNEL_KIND``), pk (its ``kernel_pack()``), lay (the
    int64 state layout [x, first model state, end of plant block, x_hat, h_hat, u, xi],
    ``api.Layout.kernel_array()``).
    """

    kind: int
    pk: object
    lay: object


class SignalReference(NamedTuple):
    """The reference x_d (µm) and the open loop's voltage u (V) as signal packs (SIG_*)."""

    ref: object
    volt: object


class SignalDisturbances(NamedTuple):
    """delta_x and delta_h (µm/s) as signal packs (SIG_*)."""

    d_x: object
    d_h: object


def _is(ty, cls):
    """Whether the numba type ``ty`` is the NamedTuple class ``cls``."""
    return getattr(ty, "instance_class", None) is cls


def _field(P, name):
    """The numba type of field ``name`` of the record type ``P``."""
    return P.types[P.fields.index(name)]


def _is_fast(P):
    """True for the paper's configuration (a compile-time constant in numba)."""
    return isinstance(P.plant, BoucWenPlant) and isinstance(P.ref, SineReference)


@overload(_is_fast, inline="always")
def _is_fast_overload(P):
    fast = _is(_field(P, "plant"), BoucWenPlant) and _is(_field(P, "ref"), SineReference)
    return lambda P: fast


def _state_index(plant):
    """Indices of (x, x_hat, h_hat, u, xi) in the state vector.

    The Python body is what ``.py_func`` and ``NUMBA_DISABLE_JIT`` run; compiled code takes
    the overload below, which decides on the type once (so do the other dispatchers).
    """
    if isinstance(plant, BoucWenPlant):
        return Z_X, Z_X_HAT, Z_H_HAT, Z_U, Z_XI
    lay = plant.lay
    return lay[L_X], lay[L_X_HAT], lay[L_H_HAT], lay[L_U], lay[L_XI]


@overload(_state_index, jit_options=_CHAIN)
def _state_index_overload(plant):
    if _is(plant, BoucWenPlant):
        return lambda plant: (Z_X, Z_X_HAT, Z_H_HAT, Z_U, Z_XI)
    return lambda plant: (plant.lay[L_X], plant.lay[L_X_HAT], plant.lay[L_H_HAT],
                          plant.lay[L_U], plant.lay[L_XI])


def _ref_phase(ref, t):
    """(sin, cos) of a sine reference's phase ``w t + phase``; (0, 1) for signal packs."""
    if isinstance(ref, SineReference):
        return sincos(ref.w * t + ref.phase)
    return 0.0, 1.0


@overload(_ref_phase, jit_options=_CHAIN)
def _ref_phase_overload(ref, t):
    if _is(ref, SineReference):
        return lambda ref, t: sincos(ref.w * t + ref.phase)
    return lambda ref, t: (0.0, 1.0)


def _ref_w(ref):
    """A sine reference's ``w`` (rad/s; the grid's phase rotation), 0 for signal packs."""
    return ref.w if isinstance(ref, SineReference) else 0.0


@overload(_ref_w, jit_options=_CHAIN)
def _ref_w_overload(ref):
    if _is(ref, SineReference):
        return lambda ref: ref.w
    return lambda ref: 0.0


def _ref_eval(ref, t, s_phi, c_phi):
    """x_d and three derivatives (µm, µm/s, ...): :func:`_reference` on a sine's phase, or
    ``signal_eval`` of the pack (its third derivative 0: only the fast path's exact
    Jacobian reads it)."""
    if isinstance(ref, SineReference):
        return _reference(t, s_phi, c_phi, ref)
    x_d, x_d_dot, x_d_ddot = signal_eval(ref.ref, t)
    return x_d, x_d_dot, x_d_ddot, 0.0


@overload(_ref_eval, jit_options=_CHAIN)
def _ref_eval_overload(ref, t, s_phi, c_phi):
    if _is(ref, SineReference):
        return lambda ref, t, s_phi, c_phi: _reference(t, s_phi, c_phi, ref)

    def packs(ref, t, s_phi, c_phi):
        x_d, x_d_dot, x_d_ddot = signal_eval(ref.ref, t)
        return x_d, x_d_dot, x_d_ddot, 0.0
    return packs


def _voltage(P, t):
    """The open loop's (u, u_dot) in V, V/s: the gains' sine, or the voltage pack."""
    if isinstance(P.ref, SineReference):
        return open_loop_law(t, P.gains)
    u, u_dot, _ = signal_eval(P.ref.volt, t)
    return u, u_dot


@overload(_voltage, jit_options=_CHAIN)
def _voltage_overload(P, t):
    if _is(_field(P, "ref"), SineReference):
        return lambda P, t: open_loop_law(t, P.gains)

    def packs(P, t):
        u, u_dot, _ = signal_eval(P.ref.volt, t)
        return u, u_dot
    return packs


def _dist_eval(dist, t):
    """(delta_x, delta_h) in µm/s: the sines, or the packs."""
    if isinstance(dist, DisturbanceSines):
        return (_offset_sine(t, dist.x_off, dist.x_amp, dist.x_omega, dist.x_phase)[0],
                _offset_sine(t, dist.h_off, dist.h_amp, dist.h_omega, dist.h_phase)[0])
    return signal_eval(dist.d_x, t)[0], signal_eval(dist.d_h, t)[0]


@overload(_dist_eval, jit_options=_CHAIN)
def _dist_eval_overload(dist, t):
    if _is(dist, DisturbanceSines):
        def sines(dist, t):
            delta_x, _ = _offset_sine(t, dist.x_off, dist.x_amp, dist.x_omega, dist.x_phase)
            delta_h, _ = _offset_sine(t, dist.h_off, dist.h_amp, dist.h_omega, dist.h_phase)
            return delta_x, delta_h
        return sines
    return lambda dist, t: (signal_eval(dist.d_x, t)[0], signal_eval(dist.d_h, t)[0])


def _plant_block(plant, z, u, u_dot, delta_x, delta_h, K, s):
    """The plant's rates into ``K[s]``: (1a)-(1b), or the registered model's rate."""
    if isinstance(plant, BoucWenPlant):
        d_p, A_bw, B_bw, G_bw, A, B = plant
        h = z[Z_H]
        K[s, Z_H] = bouc_wen_rate(h, u_dot, A_bw, B_bw, G_bw) + delta_h
        K[s, Z_X] = A * z[Z_X] + B * (d_p * u - h) + delta_x
    else:
        _plant_rates(z, u, u_dot, delta_x, delta_h, plant.kind, plant.pk, plant.lay, K[s])


@overload(_plant_block, jit_options=_CHAIN)
def _plant_block_overload(plant, z, u, u_dot, delta_x, delta_h, K, s):
    if _is(plant, BoucWenPlant):
        def bouc_wen(plant, z, u, u_dot, delta_x, delta_h, K, s):
            d_p, A_bw, B_bw, G_bw, A, B = plant
            x = z[Z_X]   # both loads before the stores (z and K may alias)
            h = z[Z_H]
            # eq. (1a) hysteresis, eq. (1b) linear dynamics
            h_dot = bouc_wen_rate(h, u_dot, A_bw, B_bw, G_bw) + delta_h
            x_dot = A * x + B * (d_p * u - h) + delta_x
            K[s, Z_X] = x_dot
            K[s, Z_H] = h_dot
        return bouc_wen

    def registered(plant, z, u, u_dot, delta_x, delta_h, K, s):
        _plant_rates(z, u, u_dot, delta_x, delta_h, plant.kind, plant.pk, plant.lay, K[s])
    return registered


def _exact_jacobian(t, z, P, J, f_t):
    """``_jacobian_corrected`` for the paper's configuration (compiled code only; the other
    specialisation is never called: the drivers test ``_is_fast`` first)."""
    _jacobian_corrected(t, z, P, J, f_t)


@overload(_exact_jacobian, jit_options=_CHAIN)
def _exact_jacobian_overload(t, z, P, J, f_t):
    if _is(_field(P, "plant"), BoucWenPlant) and _is(_field(P, "ref"), SineReference):
        return lambda t, z, P, J, f_t: _jacobian_corrected(t, z, P, J, f_t)
    return lambda t, z, P, J, f_t: None


@njit(**ASSEMBLER)
def _rhs_row(t, z, P, law, K, s):
    """The assembler: f(t, z) of the closed loop into ``K[s]``; returns (y_d, u, u_dot, h_d).

    Plant, observer and law on the loop's record ``P`` (:class:`Loop`, by value), the
    blocks chosen by the record's field types (see above); ``z`` in the plant's layout
    (``Z_*`` for a :class:`BoucWenPlant`: ``x, h, x_hat, h_hat`` in µm, ``u`` in V, ``xi``
    in µm s). Inlined by LLVM into the drivers (``ASSEMBLER``).
    """
    i_x, i_xh, i_hh, i_u, i_xi = _state_index(P.plant)
    y = z[i_x]
    x_hat = z[i_xh]
    h_hat = z[i_hh]
    s_phi, c_phi = _ref_phase(P.ref, t)
    # (1) the controller sets u_dot from y and its own states
    y_d, u, u_dot, h_d = _law(t, y, x_hat, h_hat, z[i_u], z[i_xi], s_phi, c_phi, P, law)
    delta_x, delta_h = _dist_eval(P.dist, t)
    # (2) plant: its hysteresis model and (1b)
    _plant_block(P.plant, z, u, u_dot, delta_x, delta_h, K, s)
    # (3) observer, eq. (4), on the controller's Bouc-Wen model
    K[s, i_xh], K[s, i_hh], _, _ = _observer(x_hat, h_hat, y, u, u_dot, P.model, P.two_theta,
                                             P.theta2_B)
    # (4) controller states: u is the integral of u_dot (Remark 2), xi of x_tilde
    K[s, i_u] = u_dot if law != LAW_OPEN_LOOP else 0.0
    K[s, i_xi] = (y - y_d) if law == LAW_CORRECTED else 0.0
    return y_d, u, u_dot, h_d


@njit(**ASSEMBLER)
def _outputs(t, z, s_phi, c_phi, P, law):
    """(y, y_d, u, u_dot, h_d) of the law at a state (the plant's rates not evaluated)."""
    i_x, i_xh, i_hh, i_u, i_xi = _state_index(P.plant)
    y_d, u, u_dot, h_d = _law(t, z[i_x], z[i_xh], z[i_hh], z[i_u], z[i_xi], s_phi, c_phi, P, law)
    return z[i_x], y_d, u, u_dot, h_d


@njit(**JIT)
def control_law(t, z, P, law, out):
    """Controller output ``u_dot`` (V/s) and the desired ``h_d`` (µm).

    Writes ``out[O_Y], out[O_Y_D], out[O_U], out[O_U_DOT], out[O_H_D]``. Uses only the
    measurement ``y`` (1c) and the controller's own states (observer estimates, ``u``,
    ``xi``) and record fields (``P.model``, ``P.gains``, ``P.ref``): never the plant's
    hidden ``h``. The equations are in ``_law``.
    """
    s_phi, c_phi = _ref_phase(P.ref, t)
    y, y_d, u, u_dot, h_d = _outputs(t, z, s_phi, c_phi, P, law)
    out[O_Y] = y
    out[O_Y_D] = y_d
    out[O_U] = u
    out[O_U_DOT] = u_dot
    out[O_H_D] = h_d


@njit(**JIT)
def closed_loop_rhs(t, z, P, law, dz, out):
    """Time derivative of the closed-loop state ``z`` into ``dz``.

    ``P`` is the loop's record (:class:`Loop`); ``out`` (length ``N_OUT``) receives
    the outputs of ``control_law``. The equations are in the assembler ``_rhs_row``,
    which the drivers call directly.
    """
    y_d, u, u_dot, h_d = _rhs_row(t, z, P, law, dz.reshape((1, dz.shape[0])),
                                  np.int64(0))
    out[O_Y] = z[_state_index(P.plant)[0]]
    out[O_Y_D] = y_d
    out[O_U] = u
    out[O_U_DOT] = u_dot
    out[O_H_D] = h_d


@njit(**JIT)
def rk_step(t, z, dt, a, b, c, P, law, K, z_stage, z_new, out):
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
        closed_loop_rhs(t + c[s] * dt, z_stage, P, law, K[s], out)
    for i in range(n):
        acc = 0.0
        for j in range(n_stages):
            acc += b[j] * K[j, i]
        z_new[i] = z[i] + dt * acc


@njit(**ASSEMBLER)
def _store(k, t, z, y_d, u, u_dot, h_d, rec_t, rec_z, rec_o):
    """Row ``k`` of the record: time, state and the law's outputs."""
    rec_t[k] = t
    for i in range(z.shape[0]):
        rec_z[k, i] = z[i]
    rec_o[k, O_Y] = z[Z_X]
    rec_o[k, O_Y_D] = y_d
    rec_o[k, O_U] = u
    rec_o[k, O_U_DOT] = u_dot
    rec_o[k, O_H_D] = h_d


@njit(**INLINE)
def _loop_rhs(P, t, z, law, K, s):
    """The continuous loop's right-hand side for ``solvers``: the assembler into ``K[s]``."""
    _rhs_row(t, z, P, law, K, s)


@njit(**INLINE)
def _loop_outputs(P, t, z, law, K, out):
    """The recorded outputs (``O_*``) at a record time, from the assembler's values at
    ``(t, z)``; its rates stay in ``K[0]``, the next step's first stage (True)."""
    y_d, u, u_dot, h_d = _rhs_row(t, z, P, law, K, np.int64(0))
    out[O_Y] = z[Z_X]
    out[O_Y_D] = y_d
    out[O_U] = u
    out[O_U_DOT] = u_dot
    out[O_H_D] = h_d
    return True


# The loop's record is a system of the generic drivers: registered below, with the stiff
# driver's hooks (solvers.register(Loop, ...), after _loop_dense).


@njit(**JIT)
def integrate_fixed(z0, t0, dt, n_steps, record_every, a, b, c,
                    P, law, bound, rec_t, rec_z, rec_o, z_end, step0):
    """Fixed-step explicit RK of the continuous loop: ``solvers.fixed`` on the record ``P``.

    The cached wrapper of the generic driver (see ``solvers``, "Why the wrapper lives in
    the block's module"); ``P`` is the loop's record (:class:`Loop`), ``law`` its
    ``LAW_*`` code. ``a, b, c`` is the tableau (``ButcherTableau.stages``: tuples for
    ode5, arrays for the low-order controls). Records ``z`` and the outputs (``O_*``) at
    step ``step0`` and every ``record_every`` steps into ``rec_*`` (preallocated,
    ``n_steps // record_every + 1`` rows); step ``k`` ends at ``t0 + (step0 + k) dt``
    (``guard.integrate_fixed_chunked`` continues a run bit for bit).

    Returns ``(n_rec, status, t_end)``: rows written, ``STATUS_OK`` or why integration
    stopped, the time reached (the failing step's end time on divergence); ``z_end``
    holds the state there.
    """
    return solvers.fixed(P, z0, t0, dt, n_steps, record_every, law, a, b, c, bound,
                         rec_t, rec_z, rec_o, z_end, step0)


@njit(**JIT)
def integrate_adaptive(z0, t0, t_end, dt_record, a, b, c, e, P_dense, rtol, atol,
                       dt_first, dt_max, max_steps, P, law,
                       bound, rec_t, rec_z, rec_o, z_end, counters):
    """Error-controlled Dormand-Prince 5(4) with dense output on a fixed grid.

    The cached wrapper of the generic ``solvers.adaptive`` on the loop's record ``P``
    (:class:`Loop`; ``law`` its ``LAW_*`` code). ``a, b, c, e, P_dense`` is the tableau as
    tuples (``ButcherTableau.adaptive_stages``, ``P_dense`` its ``P``); step control is
    scipy's RK45 (``SAFETY``, ``MIN_FACTOR``, ``MAX_FACTOR`` from ``integrate.py`` arrive
    through ``counters[2:5]``); the 4th-order continuous extension of Dormand & Prince
    samples the solution at ``t0 + k dt_record`` without shortening steps, the law's
    outputs (``O_*``) recorded there.

    ``counters`` on exit: [accepted steps, rhs evaluations, ...].
    Returns ``(n_rec, status, t_reached)`` like ``integrate_fixed``.
    """
    return solvers.adaptive(P, z0, t0, t_end, dt_record, law, a, b, c, e, P_dense, rtol, atol,
                            dt_first, dt_max, max_steps, bound, rec_t, rec_z, rec_o, z_end,
                            counters)


@njit(**JIT)
def plant_response(t, u, plant, x0, h0, substeps, out_x, out_h):
    """Open-loop plant (1a)-(1b) driven by sampled voltages ``u`` at times ``t``.

    Between samples ``u`` is linear, so ``u_dot`` is constant on each
    interval; each interval is split into ``substeps`` classical RK4 steps.
    No disturbance. Writes ``x`` (= y) and ``h`` at every sample time.

    ``plant`` is the record :class:`BoucWenPlant` (``PlantParams.record()``,
    ``bouc_wen_record``).

    Returns the number of samples written (less than ``len(t)`` when the
    state became non-finite, which the caller reports as divergence).
    """
    # (0) unpack the plant (1a)-(1b)
    d_p, A_bw, B_bw, G_bw, A, B = plant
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


# --- Rosenbrock methods: Rodas5P, Rodas5 (order 5(4)) and Rodas4 (order 4(3)) -
# The driver is the generic ``solvers.rosenbrock`` (the method's equations, its step
# control and the one finite-difference Jacobian are there); this module registers
# the loop's exact Jacobian and its grid hook (record and score: the metrics of the
# core contract) for ``Loop`` and compiles the one cached kernel below,
# ``integrate_rosenbrock``, which takes the tableau (integrate.RosenbrockTableau, its
# read-only arrays) as data.
RODAS4_GAMMA = _RODAS4.gamma
RODAS4_A = _RODAS4.a
RODAS4_CC = _RODAS4.C
RODAS4_C = _RODAS4.c
RODAS4_D = _RODAS4.d
RODAS4_H = _RODAS4.H                    # (0, 6): cubic Hermite dense output
RODAS4_ORDER_ERR = float(_RODAS4.order_embedded)  # step factor err^(-1/(3 + 1))
RODAS5_GAMMA = _RODAS5.gamma
RODAS5_A = _RODAS5.a
RODAS5_CC = _RODAS5.C
RODAS5_C = _RODAS5.c
RODAS5_D = _RODAS5.d
RODAS5_H = _RODAS5.H                    # (3, 8): the method's own dense output
RODAS5_ORDER_ERR = float(_RODAS5.order_embedded)
RODAS5P_GAMMA = _RODAS5P.gamma
RODAS5P_A = _RODAS5P.a
RODAS5P_CC = _RODAS5P.C
RODAS5P_C = _RODAS5P.c
RODAS5P_D = _RODAS5P.d
RODAS5P_H = _RODAS5P.H
RODAS5P_ORDER_ERR = float(_RODAS5P.order_embedded)
STIFF_EXACT_JACOBIAN = True  # corrected law: _jacobian_corrected instead of 7 evaluations
FD_REL = solvers.FD_REL


@njit(**JIT)
def _jacobian(t, z, f0, P, law, J, f_t, z_pert, row):
    """Forward-difference df/dz (into ``J``) and df/dt (into ``f_t``) of the loop: the
    generic ``solvers.fd_jacobian`` on the record ``P``, for callers from Python."""
    solvers.fd_jacobian(P, t, z, f0, law, J, f_t, z_pert, row)


@njit(**ASSEMBLER)
def _jacobian_corrected(t, z, P, J, f_t):
    """Exact df/dz and df/dt of ``_rhs_row`` (the paper's configuration) under the corrected law.

    Assembled from the partials that the units return with their values:
    ``corrected_law`` (d u_dot / d(y, x_hat, h_hat, u, xi, t), the dither
    (C7) included), ``bouc_wen_partials`` for the plant (1a) and the
    observer (4), ``_disturbances`` for d delta / dt; the rows of (1b), of
    the observer's first row and of xi are linear. No second copy of the law.
    Kinks are held at their side (see ``corrected_law``).
    ``tests/test_fast_paths.py`` and ``tests/test_laws.py`` check it against
    differences of f.
    """
    x = z[Z_X]
    h = z[Z_H]
    x_hat = z[Z_X_HAT]
    h_hat = z[Z_H_HAT]
    m = P.model
    s_phi, c_phi = sincos(P.ref.w * t + P.ref.phase)
    x_d, x_d_dot, x_d_ddot, x_d_dddot = _reference(t, s_phi, c_phi, P.ref)
    # (1) the law and its gradient
    u_dot, _, g = corrected_law(t, x, x_hat, h_hat, z[Z_U], z[Z_XI], x_d, x_d_dot, x_d_ddot,
                                x_d_dddot, m, P.gains)
    ud = (g[0], 0.0, g[1], g[2], g[3], g[4])   # d u_dot / dz in Z_* order (h unseen)
    ud_t = g[5]
    # (2) the hysteresis rates' partials: plant (1a) and the observer's model (4)
    pl = P.plant
    _, p_h, p_ud = bouc_wen_partials(h, u_dot, pl.A_bw, pl.B_bw, pl.G_bw)
    _, _, m_h, m_ud = _observer(x_hat, h_hat, x, z[Z_U], u_dot, m, P.two_theta, P.theta2_B)
    _, _, ddx_t, ddh_t = _disturbances(t, P.dist)
    # (3) rows: u_dot enters h (1a), h_hat (4) and u (Remark 2) through the chain rule
    for j in range(N_STATE):
        J[Z_X, j] = 0.0
        J[Z_H, j] = p_ud * ud[j]
        J[Z_X_HAT, j] = 0.0
        J[Z_H_HAT, j] = m_ud * ud[j]
        J[Z_U, j] = ud[j]
        J[Z_XI, j] = 0.0
    J[Z_H, Z_H] += p_h
    J[Z_H_HAT, Z_H_HAT] += m_h
    # (1b), eq. (4) first row and the innovation term, xi_dot = x - x_d: linear
    J[Z_X, Z_X] = pl.A
    J[Z_X, Z_H] = -pl.B
    J[Z_X, Z_U] = pl.B * pl.d_p
    J[Z_X_HAT, Z_X] = P.two_theta
    J[Z_X_HAT, Z_X_HAT] = m.A - P.two_theta
    J[Z_X_HAT, Z_H_HAT] = -m.B
    J[Z_X_HAT, Z_U] = m.B * m.d_p
    J[Z_H_HAT, Z_X] += -P.theta2_B
    J[Z_H_HAT, Z_X_HAT] += P.theta2_B
    J[Z_XI, Z_X] = 1.0
    # (4) df/dt: the law (reference, dither) and the disturbance sines
    f_t[Z_X] = ddx_t
    f_t[Z_H] = p_ud * ud_t + ddh_t
    f_t[Z_X_HAT] = 0.0
    f_t[Z_H_HAT] = m_ud * ud_t
    f_t[Z_U] = ud_t
    f_t[Z_XI] = -x_d_dot


@njit(**INLINE)
def _loop_jacobian(P, t, z, f0, law, J, f_t, z_pert, row):
    """The loop's Jacobian for ``solvers.rosenbrock``: exact (``_jacobian_corrected``) for
    the corrected law on the paper's configuration, else ``solvers.fd_jacobian``; returns
    the right-hand side evaluations spent."""
    # the exact Jacobian leaves out the dither (C7): where it may act, fall back to
    # differences (h_hat as the law sees it, Remark 1)
    h_seen = z[_state_index(P.plant)[2]]
    h_sat = P.gains.h_sat
    if h_sat > 0.0:
        h_seen = min(max(h_seen, -h_sat), h_sat)
    # the general path (any plant, any signal) always takes differences
    if (_is_fast(P) and law == LAW_CORRECTED and STIFF_EXACT_JACOBIAN
            and dither_weight(h_seen, P.model, P.gains) == 0.0):
        _exact_jacobian(t, z, P, J, f_t)
        return np.int64(0)
    solvers.fd_jacobian(P, t, z, f0, law, J, f_t, z_pert, row)
    return np.int64(z.shape[0] + 1)


GRID_RATE_MARGIN = 2.0
"""Metrics-only grids (``monte_carlo``) evaluate the law at a point only where twice the
dense output's rate of ``u`` reaches the largest ``|u_dot|`` scored so far
(``_sample_step``)."""


@njit(**JIT)
def _sample_step(n_done, n_grid, t, t_new, dt, z, z_new, Dk, t0, dt_record, rot_c, rot_s,
                 P, law, metrics_from, rec_t, rec_z, rec_o, z_k, err_max, err_sq, err_count,
                 u_max, u_dot_max):
    """Grid points ``t0 + k dt_record`` in (t, t_new]: interpolate, record, score.

    The state at a point comes from the step's dense output ``Dk``
    (``solvers.dense_state``: the method's own, or the cubic Hermite
    polynomial in the same form, ``solvers.hermite_dense``). The reference
    phase costs one ``sincos`` per step; the points after the first rotate it
    by ``w dt_record``. Returns the updated point count and metric
    accumulators (see ``integrate_stiff``).

    Metrics only (no record, a closed-loop law, the fast path: ``monte_carlo``), the
    law, which is most of a point's cost, is evaluated only where it can raise
    ``max |u_dot|``: ``u_dot`` is the rate of the state ``u`` (Remark 2), and where
    ``GRID_RATE_MARGIN`` times the dense output's rate of ``u`` stays below the largest
    ``|u_dot|`` so far, the point's ``|u_dot|`` is below it too (the rate of an accepted
    step's interpolant is within a small fraction of that maximum). ``y``, ``y_d`` and
    ``u`` come from the same expressions either way, so the metrics keep their bits
    (``tests/test_batch.py``: the table against ``simulate``'s recorded runs).
    """
    first = True
    s_phi = 0.0
    c_phi = 1.0
    inv_dt = 1.0 / dt
    skim = rec_t.shape[0] == 0 and law != LAW_OPEN_LOOP and _is_fast(P)
    i_x, _, _, i_u, _ = _state_index(P.plant)
    while n_done < n_grid:
        t_k = t0 + n_done * dt_record
        if t_k > t_new + 1e-12 * dt_record:
            break
        if first:
            s_phi, c_phi = _ref_phase(P.ref, t_k)
            first = False
        else:
            s_phi, c_phi = s_phi * rot_c + c_phi * rot_s, c_phi * rot_c - s_phi * rot_s
        theta = (t_k - t) * inv_dt
        if skim and GRID_RATE_MARGIN * abs(solvers.dense_rate(
                theta, z[i_u], z_new[i_u], Dk[0, i_u], Dk[1, i_u], Dk[2, i_u],
                inv_dt)) < u_dot_max:
            # (1'-2') y = x and u from the dense output, y_d = x_d: no law needed
            th1 = 1.0 - theta
            y = solvers.dense_value(theta, th1, z[i_x], z_new[i_x], Dk[0, i_x], Dk[1, i_x],
                             Dk[2, i_x])
            u = solvers.dense_value(theta, th1, z[i_u], z_new[i_u], Dk[0, i_u], Dk[1, i_u],
                             Dk[2, i_u])
            y_d = _ref_eval(P.ref, t_k, s_phi, c_phi)[0]
            u_dot = 0.0
        else:
            # (1) the state there, from the step's dense output
            solvers.dense_state(theta, z, z_new, Dk, z_k)
            # (2) the law's outputs
            y, y_d, u, u_dot, h_d = _outputs(t_k, z_k, s_phi, c_phi, P, law)
            if n_done < rec_t.shape[0]:
                _store(n_done, t_k, z_k, y_d, u, u_dot, h_d, rec_t, rec_z, rec_o)
        # (3) the metrics of the core contract
        if t_k >= metrics_from - 1e-12:
            err = abs(y - y_d)
            err_max = max(err_max, err)
            err_sq += err * err
            err_count += 1
        u_max = max(u_max, abs(u))
        u_dot_max = max(u_dot_max, abs(u_dot))
        n_done += 1
    return n_done, err_max, err_sq, err_count, u_max, u_dot_max


@njit(**INLINE)
def _loop_dense(P, law, sink, acc, n_done, n_grid, t, t_new, dt, z, z_new, Dk, t0, dt_record,
                out, z_k):
    """The loop's grid hook for ``solvers.rosenbrock``: record and score the grid points of
    a step (``_sample_step``); ``sink = (rot_c, rot_s, metrics_from, rec_t, rec_z, rec_o)``,
    ``acc`` the metrics' accumulators ``(err_max, err_sq, err_count, u_max, u_dot_max)``."""
    rot_c, rot_s, metrics_from, rec_t, rec_z, rec_o = sink
    err_max, err_sq, err_count, u_max, u_dot_max = acc
    n_done, err_max, err_sq, err_count, u_max, u_dot_max = _sample_step(
        n_done, n_grid, t, t_new, dt, z, z_new, Dk, t0, dt_record, rot_c, rot_s, P, law,
        metrics_from, rec_t, rec_z, rec_o, z_k, err_max, err_sq, err_count, u_max, u_dot_max)
    return n_done, (err_max, err_sq, err_count, u_max, u_dot_max)


# The loop's record is a system of the generic drivers: args = the law code, no update
# (no discrete memory), so f(t, z) of a record doubles as the next step's first stage;
# the stages in this loop's own summation order (solvers.fixed, Notes: Section V's bits);
# for solvers.rosenbrock its exact Jacobian and its grid hook (record and score).
solvers.register(Loop, _loop_rhs, outputs_impl=_loop_outputs, rows=True,
                 scale_after_sum=True, jacobian_impl=_loop_jacobian, dense_impl=_loop_dense)


RODAS5P_TAB = (RODAS5P_GAMMA, RODAS5P_A, RODAS5P_CC, RODAS5P_C, RODAS5P_D, RODAS5P_H,
               RODAS5P_ORDER_ERR)
RODAS5_TAB = (RODAS5_GAMMA, RODAS5_A, RODAS5_CC, RODAS5_C, RODAS5_D, RODAS5_H, RODAS5_ORDER_ERR)
RODAS4_TAB = (RODAS4_GAMMA, RODAS4_A, RODAS4_CC, RODAS4_C, RODAS4_D, RODAS4_H, RODAS4_ORDER_ERR)
"""The three methods as ``integrate_rosenbrock`` takes them (``solvers.rosenbrock_tableau``'s
form; the tableaux' arrays are read-only, the type numba gives them frozen as globals too, so
Python callers and compiled ones share one specialisation)."""


@njit(**JIT)
def integrate_rosenbrock(tab, z0, t0, t_end, dt_record, n_grid, rtol, atol, dt_first, dt_max,
                         max_steps, P, law, bound, metrics_from, rec_t, rec_z, rec_o, z_end,
                         counters, metrics):
    """Error-controlled Rosenbrock integration of the loop with on-the-fly metrics, any tableau.

    The one cached kernel of the stiff solvers: ``solvers.rosenbrock`` (inlined here at the
    numba IR level) on the loop's record ``P``, with its exact Jacobian and its grid hook
    (record and score: the metrics stay out of the solver). ``tab`` is ``RODAS5P_TAB``,
    ``RODAS5_TAB`` or ``RODAS4_TAB``: one type, so one compilation per loop type serves the
    three methods (``integrate_rodas5p``, ``integrate_rodas5``, ``integrate_rodas4`` bind
    it). See ``integrate_rodas4`` for the other arguments and the returns.
    """
    w_r = _ref_w(P.ref)
    sink = (math.cos(w_r * dt_record), math.sin(w_r * dt_record), metrics_from, rec_t, rec_z,
            rec_o)
    # metrics of the core contract, on the fly: max |y - y_d| and the sum of
    # (y - y_d)^2 with its count over t >= metrics_from, max |u|, max |u_dot|
    acc = (0.0, 0.0, np.int64(0), 0.0, 0.0)
    n_done, status, t, acc = solvers.rosenbrock(
        P, z0, t0, t_end, dt_record, n_grid, law, tab, rtol, atol, dt_first, dt_max,
        max_steps, bound, np.empty(0), sink, acc, z_end, counters)
    metrics[0] = acc[0]
    metrics[1] = acc[1]
    metrics[2] = acc[2]
    metrics[3] = acc[3]
    metrics[4] = acc[4]
    return n_done, status, t


# The three methods bind the one kernel in Python (a compiled wrapper per method would link
# the kernel's library and have LLVM optimise all of it once more: 2.3-2.9 s a method and a
# loop type, measured in docs/performance.md, "The generic drivers' compile cost").

def integrate_rodas5p(z0, t0, t_end, dt_record, n_grid, rtol, atol, dt_first, dt_max,
                      max_steps, P, law, bound, metrics_from,
                      rec_t, rec_z, rec_o, z_end, counters, metrics):
    """Error-controlled Rodas5P (order 5(4), L-stable) with on-the-fly metrics.

    ``solver="stiff"`` (``integrate_stiff`` is this kernel). Eight stages per
    step, seven new evaluations plus f at the new point (the next step's
    first stage); the grid is sampled from the method's dense output of
    order 4. ``integrate_rosenbrock`` on ``RODAS5P_TAB``; see ``integrate_rodas4`` for the
    arguments and returns.
    """
    return integrate_rosenbrock(
        RODAS5P_TAB, z0, t0, t_end, dt_record, n_grid, rtol, atol, dt_first, dt_max, max_steps,
        P, law, bound, metrics_from, rec_t, rec_z, rec_o, z_end, counters, metrics)


def integrate_rodas5(z0, t0, t_end, dt_record, n_grid, rtol, atol, dt_first, dt_max,
                     max_steps, P, law, bound, metrics_from,
                     rec_t, rec_z, rec_o, z_end, counters, metrics):
    """Error-controlled Rodas5 (order 5(4), L-stable) with on-the-fly metrics.

    ``solver="rodas5"``: Di Marzo's coefficients, whose error estimate misses
    the paper loop's initial transient (``integrate.RODAS5P``). As
    ``integrate_rodas5p`` otherwise (``RODAS5_TAB``).
    """
    return integrate_rosenbrock(
        RODAS5_TAB, z0, t0, t_end, dt_record, n_grid, rtol, atol, dt_first, dt_max, max_steps,
        P, law, bound, metrics_from, rec_t, rec_z, rec_o, z_end, counters, metrics)


def integrate_rodas4(z0, t0, t_end, dt_record, n_grid, rtol, atol, dt_first, dt_max,
                     max_steps, P, law, bound, metrics_from,
                     rec_t, rec_z, rec_o, z_end, counters, metrics):
    """Error-controlled Rodas4 (linearly implicit, L-stable) with on-the-fly metrics.

    ``solver="rodas4"``. Samples ``n_grid`` points ``t0 + k dt_record`` by
    cubic Hermite interpolation between accepted steps. Each point is
    recorded into ``rec_*`` when they have room (pass zero-row arrays for
    metrics only) and scored into ``metrics`` (``[0, 0, 0, 0, 0]`` on entry;
    on exit max |y - y_d| and the sum of squares and count of y - y_d over
    t >= ``metrics_from``, max |u|, max |u_dot|).

    ``counters`` on exit: [accepted steps, rhs evaluations, rejected steps,
    Jacobians]. Returns ``(n_points, status, t_reached)``.

    Notes
    -----
    The closed loop is stiff (inner loop ``lambda_`` = 5000 1/s, plant pole
    ``-1/tau``, an observer pole near -1200 1/s against a 0.1 Hz
    reference), so explicit steps are limited by stability, not accuracy.
    Rosenbrock stages need one LU of the 6 x 6 matrix
    ``W = I/(gamma h) - J`` per step and no Newton iterations. ``J`` is
    exact for the corrected law (``_jacobian_corrected``) and a forward
    difference otherwise (``solvers.fd_jacobian``, 7 evaluations). The law's kinks
    (``|u_dot|``, ``sgn``) are continuous in ``f``: the error control
    shortens the few steps that straddle them.
    """
    return integrate_rosenbrock(
        RODAS4_TAB, z0, t0, t_end, dt_record, n_grid, rtol, atol, dt_first, dt_max, max_steps,
        P, law, bound, metrics_from, rec_t, rec_z, rec_o, z_end, counters, metrics)


integrate_stiff = integrate_rodas5p
"""The kernel of ``solver="stiff"`` (Rodas5P: a fifth of Rodas4's steps at
rtol = atol = 1e-8, more accurate, docs/performance.md); the others stay
available by name. Compiled code calls ``integrate_rosenbrock`` on ``RODAS5P_TAB``
(``integrate_stiff_rows``)."""
STIFF_KERNELS = {"rodas5p": integrate_rodas5p, "rodas5": integrate_rodas5,
                 "rodas4": integrate_rodas4}


@njit(**JIT)
def integrate_stiff_rows(plants, P, law, z0, t_end, dt_record, n_grid, rtol,
                         atol, dt_first, dt_max, max_steps, bound, metrics_from, scores,
                         status, t_stop, counters):
    """``integrate_stiff`` for every row of ``plants`` (n, 5), metrics only.

    Row ``k`` = [d_p, A_bw, B_bw, G_bw, tau] is the true plant of run ``k``; the record
    ``P`` (:class:`Loop`) gives the rest, its plant replaced per row inside the kernel
    (``_with_plant``: ``A = -1/tau``, ``B = 1/tau`` formed as ``loop_record`` does).

    Row ``k`` writes ``scores[k]`` (see ``integrate_stiff``), ``status[k]``,
    ``t_stop[k]`` and ``counters[k]``. Rows are independent, so any split of
    the rows between threads gives the same numbers; the GIL is released.
    """
    rec_t = np.empty(0)
    rec_z = np.empty((0, N_STATE))
    rec_o = np.empty((0, N_OUT))
    z_end = np.empty(N_STATE)
    for k in range(plants.shape[0]):
        for i in range(scores.shape[1]):
            scores[k, i] = 0.0
        n_pts, st, t_reached = integrate_rosenbrock(
            RODAS5P_TAB, z0, 0.0, t_end, dt_record, n_grid, rtol, atol, dt_first, dt_max, max_steps,
            _with_plant(P, plants[k]), law, bound, metrics_from, rec_t, rec_z, rec_o,
            z_end, counters[k], scores[k])
        status[k] = st
        t_stop[k] = t_reached


# Last step of the import: drop this module's cached kernels if its sources changed.
from . import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
