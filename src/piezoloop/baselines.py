"""Baseline controllers for the sampled-data loop: PI, PI with notch, inverse feedforward.

The baselines the corrected law is compared with (``docs/baselines.md``),
each a ``controller`` kind of :func:`piezoloop.simulate` with ``sample_time
> 0`` and of :class:`piezoloop.Controller`:

``"pi"``
    PI on the measured position, ``u = K_p e + K_i int e``, ``e = y_d - y``,
    anti-windup by conditional integration.
``"pi-notch"``
    The same, its output through a notch at the stage's first mode.
``"feedforward"``
    The inverse-multiplicative Bouc-Wen compensator of Rakotondrabe (2011),
    ``u = (w + h_hat(u)) / d_p`` with ``w = y_d + tau y_d_dot``, open loop.
``"feedforward-pi"``
    That compensator with a PI (and the notch) around the plant it
    linearises: ``w = y_d + tau y_d_dot + PI(e)``.

Tuning rule (one knob, the crossover ``f_c``). The plant seen by the PI is
``P(s) = b / (tau s + 1)`` with ``b`` the branch slope ``dv/du`` (µm/V;
``b = 1`` behind the compensator). ``K_i / K_p = 1 / tau`` puts the PI's
zero on the stage pole, leaving ``L(s) = w_c / s``, ``w_c = 2 pi f_c``:

    K_p = w_c tau / b,   K_i = w_c / b.

``b`` is the geometric mean of the model's smallest and largest branch
slope on its 80 µm loop, so the crossover moves by the same factor either
way along the loop. :func:`design_crossover` picks ``f_c``: the largest
crossover whose loop (:func:`loop_analysis`: realistic modes, delay and ZOH)
keeps the peak sensitivity at or below :data:`MS_TARGET` at the highest
branch slope of the ±20 % corners, the corrected law's own figure.

Units: µm, V, s, Hz.

References
----------
M. Rakotondrabe, "Bouc-Wen modeling and inverse multiplicative structure to
compensate hysteresis nonlinearity in piezoelectric actuators", IEEE Trans.
Autom. Sci. Eng. 8(2), 428-431, 2011 (the compensator, eq. (9)).
K. J. Astrom, T. Hagglund, "Advanced PID Control", ISA, 2006 (pole-zero
cancellation, conditional integration, sensitivity-based tuning).
"""

import functools
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from . import _baseline_kernels as BK
from .digital import NOTCH_ZETA_POLE, as_measurement, notch  # noqa: F401  (notch: the baselines' and corrected-notch's)
from .params import (
    InitialConditions, PiezoloopError, PlantParams, _finite, plant_from_set, validate_plant,
)

KINDS = ("pi", "pi-notch", "feedforward", "feedforward-pi")
"""The baseline controller kinds."""

MS_TARGET = 1.35
"""Peak sensitivity allowed at the worst ±20 % corner slope (the corrected law's 1.33)."""
DESIGN_CONDITION = dict(sample_time=1e-4, delay_samples=1,
                        modes=((1000.0, 0.02), (3000.0, 0.02)), creep=((0.03, 10.0),))
"""The condition the default crossovers are designed for: ``digital.REALISTIC``'s
linear elements (10 kHz, one sample of delay, modes, creep)."""
DESIGN_AMPLITUDE_UM = 80.0
"""Amplitude of the loop whose branch slopes set ``b`` (the paper's reference)."""
CORNER_SPREAD = 0.2
DESIGNED_CROSSOVER_HZ = {
    ("pi", 1): 7.59, ("pi-notch", 1): 86.72, ("feedforward-pi", 1): 83.94,
    ("pi", 2): 2.87, ("pi-notch", 2): 32.81, ("feedforward-pi", 2): 21.61,
    ("pi", 3): 9.28, ("pi-notch", 3): 105.94, ("feedforward-pi", 3): 106.37,
}
""":func:`design_crossover` of the Table I sets (Hz), computed once (it takes minutes on
a loaded machine) by ``python -c "from piezoloop import baselines as B, TABLE_I;
print(B.design_crossover('pi', TABLE_I[1]))"``; :func:`tune` uses them for those sets."""


# ======================================================================================
# the model's branch slopes
# ======================================================================================

def _bw_path(model, u):
    """h along the voltage path ``u`` (V) from h = 0, by exact jumps (µm)."""
    u = np.ascontiguousarray(u, dtype=float)
    h = np.empty_like(u)
    BK.bw_path(u, model.A_bw, model.B_bw, model.G_bw, h)
    return h


def branch_slopes(model, amplitude_um=DESIGN_AMPLITUDE_UM, n=400, cycles=4):
    """(b_min, b_max, h_max): the branch slopes dv/du (µm/V) along the model's steady loop
    whose ``v = d_p u - h`` spans ±``amplitude_um``, and the largest |h| on it (µm).

    The loop is a voltage triangle 0 -> U -> (-U -> U) x ``cycles``, whose last
    cycle is the steady loop (from rest the first cycles are not symmetric: on
    set 2 the first cycle spans -77..92 µm, the fourth ±80.00 µm); ``U`` is found
    by bisection so that the last cycle's half span, (max v - min v) / 2, equals
    the amplitude, and the slopes and ``h_max`` are read on that cycle.
    """
    return _branch_slopes(validate_plant(model), float(amplitude_um), int(n), int(cycles))


@functools.lru_cache(maxsize=256)
def _branch_slopes(model, amplitude_um, n, cycles):
    # memoised (a pure function of its arguments, returning floats): every baseline run
    # tunes from the model (``tune`` -> ``design_slope``), and the 60 bisections of the
    # loop cost 20 ms a run, as much as a short run itself
    cycle = 4 * n - 2                      # samples of one cycle U -> -U -> U
    last = slice(n + (cycles - 1) * cycle, n + cycles * cycle)

    def legs(U):
        parts = [np.linspace(0.0, U, n)]
        for _ in range(cycles):
            parts += [np.linspace(U, -U, 2 * n)[1:], np.linspace(-U, U, 2 * n)[1:]]
        u = np.concatenate(parts)
        return u, _bw_path(model, u)

    lo, hi = 0.0, 10.0 * amplitude_um / max(model.d_p, 1e-6)
    for _ in range(60):
        U = 0.5 * (lo + hi)
        u, h = legs(U)
        v = (model.d_p * u - h)[last]
        if 0.5 * (np.max(v) - np.min(v)) > amplitude_um:
            hi = U
        else:
            lo = U
    u, h = legs(lo)
    prev = slice(last.start - cycle, last.start)
    span = [float(np.ptp(h[sl])) for sl in (prev, last)]
    if not np.isfinite(span[1]) or abs(span[1] - span[0]) > 1e-2 * max(span[1], 1e-12):
        raise PiezoloopError(f"the model has no steady ±{amplitude_um:g} µm loop (h spans "
                             f"{span[0]:.3g} then {span[1]:.3g} µm over its last two cycles: an "
                             f"unbounded Bouc-Wen set): its branch slope is undefined, no "
                             f"linear tuning (and no inverse compensator) exists")
    du = np.sign(np.diff(u))
    du = np.concatenate([[1.0], du])
    b = model.d_p - model.A_bw + model.B_bw * du * h + model.G_bw * np.abs(h)
    b = b[last]
    # along a leg b is piecewise linear in h with its kink at h = 0: its extremes are at
    # the samples or at h = 0, which the samples step over (by A_bw dU per sample)
    if np.min(h[last]) < 0.0 < np.max(h[last]):
        b = np.append(b, model.d_p - model.A_bw)
    return float(b.min()), float(b.max()), float(np.max(np.abs(h[last])))


def design_slope(model):
    """The slope ``b`` of the PI tuning rule: sqrt(b_min b_max) of the model's loop (µm/V)."""
    b_min, b_max, _ = branch_slopes(model)
    if b_min <= 0.01 * b_max:
        raise PiezoloopError(f"the model's branch slope falls to {b_min:.3g} µm/V on its loop "
                             f"(max {b_max:.3g}): no linear tuning (and no inverse "
                             f"compensator) exists")
    return math.sqrt(b_min * b_max)


def slope_ratios(model, kind, spread=CORNER_SPREAD, b_min=0.0):
    """(r_lo, r_hi): range of the true loop gain over its design value on the ±spread corners.

    For ``pi``/``pi-notch`` the ratio is ``b_true / b`` over each corner's own
    loop; behind the compensator (``feedforward-pi``), and for the corrected laws, which
    divide by their model's slope too (``tuning.notch_rule``), it is
    ``b_true(h) / b_model(h)`` along the model's loop. ``b_min`` (µm/V): the corrected
    laws divide by ``max(b_model, b_min)`` (their gain ``b_min``, step (5) of
    ``_kernels.corrected_law``), so their ratio is ``b_true(h) / max(b_model(h), b_min)``;
    0 (the compensator, which divides by the model's slope itself) leaves it unclamped.
    """
    from .digital import corner_plants

    model = validate_plant(model)
    ratios = []
    if kind in ("pi", "pi-notch"):
        b = design_slope(model)
        for p in corner_plants(model, spread):
            b_min, b_max, _ = branch_slopes(p)
            ratios += [b_min / b, b_max / b]
    else:
        # the compensator divides by the model's slope: a loop on which it falls
        # (Table I set 4's, whose h runs away) has no inverse, and no ratio to design for
        design_slope(model)
        _, _, h_max = branch_slopes(model)
        h = np.linspace(-h_max, h_max, 41)
        for s in (-1.0, 1.0):
            bm = model.d_p - model.A_bw + s * model.B_bw * h + model.G_bw * np.abs(h)
            if not np.all(bm > 0.0):
                raise PiezoloopError(
                    f"the model's slope dv/du falls to {bm.min():.3g} µm/V within its loop's "
                    f"|h| <= {h_max:.3g} µm: the inverse compensator divides by it, so no "
                    f"{kind} tuning exists (give crossover_hz= to run one anyway)")
            for p in corner_plants(model, spread):
                bp = p.d_p - p.A_bw + s * p.B_bw * h + p.G_bw * np.abs(h)
                ratios += list(bp / np.maximum(bm, b_min))
    return float(min(ratios)), float(max(ratios))


# ======================================================================================
# notch and tuning
# ======================================================================================

@dataclass(frozen=True)
class Tuning:
    """A baseline's tuning (what :func:`tune` derived; written down in docs/baselines.md).

    Attributes
    ----------
    kind : str
    crossover_hz : float
        Designed crossover f_c, Hz (nan for ``feedforward``).
    slope : float
        Loop gain b the rule divides by, µm/V (1 behind the compensator).
    kp, ki : float
        PI gains: V/µm and V/(µm s) (``pi``), µm/µm and 1/s (behind the compensator).
    notch_hz, notch_zeta : float or None
        The notch's frequency (Hz) and zero damping (None: no notch).
    notch_coefficients : tuple
        (b0, b1, b2, a1, a2) at ``sample_time``.
    anti_windup : bool
    lead : bool
        Feedforward target ``y_d + tau y_d_dot`` (True) or ``y_d``.
    sample_time : float
    shaping_hz : float or None
        (4q) The DAC's noise shaping: the frequency (Hz) of the zeros of the DAC error's
        spectrum, the stage's first mode (the notch's); None: off (the default).
    """

    kind: str
    crossover_hz: float
    slope: float
    kp: float
    ki: float
    notch_hz: float | None
    notch_zeta: float | None
    notch_coefficients: tuple
    anti_windup: bool
    lead: bool
    sample_time: float
    shaping_hz: float | None = None
    # a sampled run's scenario holds the tuning where the corrected law's gains go;
    # sampled._wrap reads the dither (C7) from it: the baselines have none
    dither_V: ClassVar[float] = 0.0
    dither_hz: ClassVar[float] = 0.0
    b_warn: ClassVar[float] = 0.0

    def summary(self):
        return {"kind": self.kind, "crossover_hz": self.crossover_hz, "slope_um_per_V": self.slope,
                "kp": self.kp, "ki": self.ki, "notch_hz": self.notch_hz,
                "notch_zeta": self.notch_zeta, "anti_windup": self.anti_windup,
                "lead": self.lead, "dac_shaping_hz": self.shaping_hz}


def _table_i():
    from .params import TABLE_I
    return TABLE_I


def _check_kind(kind):
    if kind not in KINDS:
        raise PiezoloopError(f"baseline kind must be one of {', '.join(KINDS)}, got {kind!r}")
    return kind


def tune(kind, model, crossover_hz=None, *, sample_time=DESIGN_CONDITION["sample_time"],
         modes=DESIGN_CONDITION["modes"], notch_hz=None, anti_windup=True, lead=True,
         dac_shaping=False):
    """A baseline's gains from the model: the tuning rule of the module docstring.

    Parameters
    ----------
    kind : {"pi", "pi-notch", "feedforward", "feedforward-pi"}
    model : PlantParams
        The controller's Bouc-Wen model (its ``tau`` too).
    crossover_hz : float, optional
        f_c, Hz; default :func:`design_crossover` (the realistic condition).
    sample_time : float
        Ts of the controller, s.
    modes : sequence of (f_hz, zeta)
        The stage's modes: the notch goes on the first (lowest) one.
    notch_hz : float, optional
        Notch frequency instead of the first mode's (its damping then 0.02).
    anti_windup : bool
    lead : bool
        Feedforward with the stage-lag inversion ``tau y_d_dot``.
    dac_shaping : bool
        (4q) The command requantised to the DAC's codes with its error fed back, zeros of
        the error's spectrum at the notched mode (``notch_hz`` or the first of ``modes``,
        for every kind): corrected-notch's output stage (``Gains.dac_shaping``,
        docs/digital.md section 18), off by default. It acts where the amplifier has a
        DAC (``Amplifier.quantum_V > 0``); the gains are the same either way.

    Returns
    -------
    Tuning
    """
    from .digital import _modes

    _check_kind(kind)
    model = validate_plant(model)
    Ts = _finite("sample_time", sample_time)
    modes = _modes(modes)
    use_pi = kind != "feedforward"
    use_notch = kind in ("pi-notch", "feedforward-pi")
    nf = nz = None
    coeffs = (1.0, 0.0, 0.0, 0.0, 0.0)
    first = _finite("notch_hz", notch_hz) if notch_hz is not None else (
        min(modes)[0] if modes else None)
    if use_notch:
        if notch_hz is not None:
            nf, nz = first, 0.02
        elif modes:
            nf, nz = min(modes)
        if nf is not None:
            coeffs = notch(nf, nz, Ts)
    shaping_hz = None
    if dac_shaping:
        # (4q) zeros at the mode the notch goes on (the same for the kinds without a notch)
        if first is None:
            raise PiezoloopError("dac_shaping needs the mode its zeros go on: give modes= "
                                 "(the first is used) or notch_hz=")
        shaping_hz = first
    if not use_pi:
        return Tuning(kind, math.nan, 1.0, 0.0, 0.0, None, None, coeffs, bool(anti_windup),
                      bool(lead), Ts, shaping_hz)
    b = 1.0 if kind == "feedforward-pi" else design_slope(model)
    if crossover_hz is None:
        table = {p: n for n, p in _table_i().items()}
        if model in table and (kind, table[model]) in DESIGNED_CROSSOVER_HZ:
            crossover_hz = DESIGNED_CROSSOVER_HZ[(kind, table[model])]
        else:
            crossover_hz = design_crossover(kind, model)
    f_c = _finite("crossover_hz", crossover_hz)
    if f_c <= 0:
        raise PiezoloopError(f"crossover_hz must be > 0, got {f_c}")
    w_c = 2.0 * math.pi * f_c
    return Tuning(kind, f_c, b, w_c * model.tau / b, w_c / b, nf, nz, coeffs,
                  bool(anti_windup), bool(lead), Ts, shaping_hz)


# ======================================================================================
# loop analysis of a baseline
# ======================================================================================

def controller_tf(tuning, model=None, slope_model=None):
    """The linear controller ``u = K(z) y`` of a baseline (python-control, dt = Ts).

    ``K = -(K_p + K_i Ts z / (z - 1)) N(z) / b_c`` with ``N`` the notch and
    ``b_c`` the compensator's slope ``dv/du`` of the model at the operating
    point (1 without compensator; ``slope_model``). ``test_baselines``
    checks that the compiled step's impulse response equals it.
    """
    import control

    Ts = tuning.sample_time
    z = control.tf([1.0, 0.0], [1.0], Ts)
    pi = tuning.kp + tuning.ki * Ts * z / (z - 1.0)
    b0, b1, b2, a1, a2 = tuning.notch_coefficients
    N = control.tf([b0, b1, b2], [1.0, a1, a2], Ts)
    K = -pi * N
    if tuning.kind == "feedforward-pi":
        K = K * (1.0 / (slope_model if slope_model is not None else 1.0))
    return control.ss(control.minreal(K, verbose=False))


def loop_analysis(tuning, model, *, slope_ratio=1.0, delay_samples=1,
                  modes=DESIGN_CONDITION["modes"], creep=DESIGN_CONDITION["creep"]):
    """Linearised sampled loop of a PI baseline: margins, crossover, peak sensitivity.

    Parameters
    ----------
    tuning : Tuning
    model : PlantParams
        The model the tuning came from (its ``tau`` and slope).
    slope_ratio : float
        True loop gain over the designed one (a branch slope away from ``b``,
        or a corner): the plant is ``slope_ratio * b`` times the linear stage.
    delay_samples : int
    modes, creep : sequences
        The true stage's linear elements (see ``digital.linear_plant``).

    Returns
    -------
    piezoloop.analysis.LoopAnalysis
        With ``branch_slope`` the plant's slope used (µm/V).

    Notes
    -----
    ``L = -K P z^-d``, ``P = c2d_zoh(b_true * stage)``; margins, crossover
    and peak sensitivity from the dense evaluation of ``analysis.loop``
    (:func:`piezoloop.analysis.loop_margins`, :func:`~piezoloop.analysis.peak_sensitivity`),
    the stability from the spectral radius of the closed loop's poles.
    """
    import control

    from .analysis import LoopAnalysis, loop_margins, peak_sensitivity
    from .digital import _creep, _modes, linear_plant

    if tuning.kind == "feedforward":
        raise PiezoloopError("the feedforward baseline is open loop: no loop to analyse")
    model = validate_plant(model)
    Ts = tuning.sample_time
    modes, creep = _modes(modes), _creep(creep)
    b_true = slope_ratio * tuning.slope
    K = controller_tf(tuning)
    sys = linear_plant(model.tau, modes, creep)
    Pc = control.ss(sys.A, sys.B[:, :1] * b_true, sys.C[1:, :], np.zeros((1, 1)))
    P = control.c2d(Pc, Ts, method="zoh")
    if delay_samples:
        P = P * control.ss(control.tf([1.0], [1.0] + [0.0] * int(delay_samples), Ts))
    L = -(K * P)
    cl = control.feedback(P, K, sign=1)
    poles = np.asarray(cl.poles())
    # the corrected law's loop analysis (``analysis.loop``): a dense evaluation of L
    margins = loop_margins(L, Ts, poles, factors=(K, P))
    gm, pm, f_cross = (margins[k] for k in ("gain_margin", "phase_margin_deg", "crossover_hz"))
    Ms = peak_sensitivity(L, Ts, poles, factors=(K, P))
    mode_gains = {}
    for f, _ in modes:
        ww = 2 * math.pi * np.linspace(0.95 * f, 1.05 * f, 201)
        ww = ww[ww < math.pi / Ts]
        if ww.size:
            mode_gains[f] = float(np.abs(np.asarray(L(np.exp(1j * ww * Ts))).ravel()).max())
    return LoopAnalysis(L=L, K=K, P=P, gain_margin=gm, phase_margin_deg=pm,
                        crossover_hz=f_cross, peak_sensitivity=Ms,
                        spectral_radius=float(np.max(np.abs(poles))), poles=poles,
                        branch_slope=float(b_true), mode_gains=mode_gains,
                        gain_margin_low=margins["gain_margin_low"],
                        phase_crossover_hz=margins["phase_crossover_hz"])


def grid_margins(L, sample_time, f_min_hz=1e-3, n=20000):
    """(gain margin, phase margin deg, crossover Hz, peak sensitivity) of a discrete loop
    ``L`` from its response on ``n`` log-spaced points of the unit circle.

    Used instead of ``control.stability_margins``, which a slow creep pole
    nearly cancelled in ``L`` can mislead (it reports Ms = 69 for the
    corrected law's realistic loop whose sampled response peaks at 1.20).
    The crossover is the lowest downward crossing of ``|L| = 1``; the gain
    margin ``1 / |L|`` at the phase crossings of -180 deg (inf if none).
    """
    Ts = float(sample_time)
    w = 2.0 * math.pi * np.logspace(math.log10(f_min_hz), math.log10(0.5 / Ts), n)
    Lj = np.asarray(L(np.exp(1j * w * Ts))).ravel()
    mag = np.abs(Lj)
    Ms = float(np.max(np.abs(1.0 / (1.0 + Lj))))
    down = np.nonzero((mag[:-1] >= 1.0) & (mag[1:] < 1.0))[0]
    f_cross = float(w[down[0]] / (2 * math.pi)) if down.size else math.nan
    ang = np.angle(Lj, deg=True)
    pm = float(np.min(180.0 - np.abs(ang[down]))) if down.size else math.inf
    im = Lj.imag
    pc = np.nonzero((np.sign(im[:-1]) != np.sign(im[1:])) & (Lj.real[:-1] < 0.0))[0]
    gm = float(np.min(1.0 / mag[pc])) if pc.size else math.inf
    return gm, pm, f_cross, Ms


@functools.lru_cache(maxsize=64)
def _design_crossover(kind, model, ms_target, lo_hz, hi_hz):
    r_lo, r_hi = slope_ratios(model, kind)

    def ok(f):
        t = tune(kind, model, f)
        # a lower slope only lowers L = r w_c / s (and a negative one no linear
        # controller can stabilise): the nominal and the highest slope decide
        for r in (1.0, max(r_hi, 1.0)):
            a = loop_analysis(t, model, slope_ratio=r)
            if not (a.stable and a.peak_sensitivity <= ms_target):
                return False
        return True

    if not ok(lo_hz):
        return lo_hz
    lo, hi = math.log(lo_hz), math.log(hi_hz)
    for _ in range(18):
        mid = 0.5 * (lo + hi)
        if ok(math.exp(mid)):
            lo = mid
        else:
            hi = mid
    return float(round(math.exp(lo), 2))


def design_crossover(kind, model, ms_target=MS_TARGET, lo_hz=1.0, hi_hz=1000.0):
    """The tuning rule's crossover f_c (Hz): the largest with peak sensitivity <= ``ms_target``
    and a stable loop at the lowest, the nominal and the highest corner slope
    (:func:`slope_ratios`), in the realistic condition (:data:`DESIGN_CONDITION`).

    Bisection in log f_c over [lo_hz, hi_hz] (the sensitivity peak grows with
    f_c: the modes and the delay). Memoised.
    """
    _check_kind(kind)
    if kind == "feedforward":
        return math.nan
    return _design_crossover(kind, validate_plant(model), float(ms_target), float(lo_hz),
                             float(hi_hz))


# ======================================================================================
# packs, simulation, controller object
# ======================================================================================

def controller_pack(tuning, model, delay_samples, amplifier, reference,
                    measurement_range_um=None):
    """The baseline pack ``cp`` (``_baseline_kernels.BP_*`` slots, then the reference).

    ``measurement_range_um`` as :func:`piezoloop.digital.controller_pack`.
    """
    from ._digital_kernels import dac_shaping_taps
    from .digital import IDEAL_AMPLIFIER, _signal_pack, check_measurement_range

    amp = amplifier or IDEAL_AMPLIFIER
    cp = np.zeros(BK.N_BP_FIXED)
    cp[BK.BP_USE_FF] = float(tuning.kind in ("feedforward", "feedforward-pi"))
    cp[BK.BP_USE_PI] = float(tuning.kind != "feedforward")
    cp[BK.BP_USE_NOTCH] = float(tuning.notch_hz is not None)
    cp[BK.BP_ANTI_WINDUP] = float(tuning.anti_windup)
    cp[BK.BP_D_P:BK.BP_TAU + 1] = [model.d_p, model.A_bw, model.B_bw, model.G_bw, model.tau]
    cp[BK.BP_KP], cp[BK.BP_KI] = tuning.kp, tuning.ki
    cp[BK.BP_NB0:BK.BP_NA2 + 1] = tuning.notch_coefficients
    cp[BK.BP_TS], cp[BK.BP_DELAY] = tuning.sample_time, delay_samples
    cp[BK.BP_LEAD] = float(tuning.lead)
    cp[BK.BP_U_MIN], cp[BK.BP_U_MAX] = amp.u_min, amp.u_max
    cp[BK.BP_DAC_Q] = amp.quantum_V
    cp[BK.BP_STEP_CLAMP] = amp.slew_V_per_s * tuning.sample_time
    cp[BK.BP_Y_MIN], cp[BK.BP_Y_MAX] = check_measurement_range(measurement_range_um)
    if tuning.shaping_hz is not None and amp.quantum_V > 0.0:
        # (4q) the DAC's error fed back, zeros at the notched mode (corrected-notch's taps)
        cp[BK.BP_NS_ON] = 1.0
        cp[BK.BP_NS], cp[BK.BP_NS + 1] = dac_shaping_taps(tuning.shaping_hz,
                                                          tuning.sample_time)
    ref = _signal_pack(reference)
    if ref[0] == BK.SIG_SINES and ref[2] == 1.0:
        # (1r) one sine: its phase advanced by a rotation of w Ts a sample
        Ts, t_p = tuning.sample_time, delay_samples * tuning.sample_time
        cp[BK.BP_ROT] = 1.0
        cp[BK.BP_ROT_C], cp[BK.BP_ROT_S] = math.cos(ref[4] * Ts), math.sin(ref[4] * Ts)
        cp[BK.BP_ROT_PC], cp[BK.BP_ROT_PS] = math.cos(ref[4] * t_p), math.sin(ref[4] * t_p)
    return np.concatenate([cp, ref])


def controller_state(initial=None):
    """Initial baseline state: the compensator's model at ``h_hat``, the voltage at ``u``."""
    ic = initial or InitialConditions()
    cs = np.zeros(BK.N_BS)
    cs[BK.BS_H_FF] = ic.h_hat
    cs[BK.BS_LEVEL] = cs[BK.BS_U] = ic.u
    return cs


def _tuning_for(kind, model, sample_time, modes, tuning, crossover_hz, notch_hz, anti_windup,
                lead, dac_shaping=False):
    if tuning is not None:
        if not isinstance(tuning, Tuning) or tuning.kind != kind:
            raise PiezoloopError(f"tuning must be a Tuning of kind {kind!r}, got {tuning!r}")
        if tuning.sample_time != sample_time:
            raise PiezoloopError(f"tuning was made for sample_time {tuning.sample_time}, "
                                 f"the loop runs at {sample_time}")
        if dac_shaping and tuning.shaping_hz is None:
            raise PiezoloopError("dac_shaping is on but the tuning given was made without "
                                 "it: pass tune(..., dac_shaping=True), or leave one out")
        return tuning
    return tune(kind, model, crossover_hz, sample_time=sample_time, modes=modes,
                notch_hz=notch_hz, anti_windup=anti_windup, lead=lead,
                dac_shaping=dac_shaping)


class BaselineController:
    """A baseline as an object for real loops (what ``pl.Controller(kind)`` returns for
    the kinds of :data:`KINDS`; the protocol :class:`piezoloop.sampled.SampledController`).

    Parameters
    ----------
    kind : {"pi", "pi-notch", "feedforward", "feedforward-pi"}
    model : PlantParams
        The Bouc-Wen model (default Table I set 1); the tuning rule's source.
    sample_time : float
        Ts, s.
    reference : Reference or signal, optional
    amplifier : Amplifier, optional
        Limits (anti-windup), DAC and slew the compensator's model follows.
    delay_samples : int
        Samples between command and application (the feedforward previews by it).
    initial : InitialConditions, optional
        ``h_hat`` (µm) and ``u`` (V) at reset.
    tuning : Tuning, optional
        Default :func:`tune` with ``crossover_hz``, ``modes``, ``notch_hz``,
        ``anti_windup``, ``lead``.
    crossover_hz, modes, notch_hz, anti_windup, lead, dac_shaping
        See :func:`tune`; ``modes`` defaults to the realistic condition's.
    measurement_range_um : (float, float), optional
        As :class:`piezoloop.Controller`: a measurement outside it, NaN or inf,
        holds the last command and counts in :attr:`faults`.

    Notes
    -----
    ``u = ctrl.step(y)`` as :class:`piezoloop.digital.LawController`; ``ctrl.state`` and
    ``ctrl.pack`` are what :attr:`kernel` (``_baseline_kernels.baseline_step``) takes.
    """

    family = "baseline"
    """What ``export_c`` translates: the baselines' step ``_baseline_step``."""
    kernel = staticmethod(BK.baseline_step)
    """The compiled step ``u = kernel(state, pack, y, u_applied)``."""

    def __init__(self, kind="pi", *, model=None, sample_time=1e-4, reference=None,
                 amplifier=None, delay_samples=1, initial=None, tuning=None, crossover_hz=None,
                 modes=DESIGN_CONDITION["modes"], notch_hz=None, anti_windup=True, lead=True,
                 measurement_range_um=None, dac_shaping=False):
        from .digital import Amplifier, _check_sampling, fast_step

        self.kind = _check_kind(kind)
        self.model = validate_plant(model or plant_from_set(1))
        self.sample_time, self.delay_samples = _check_sampling(sample_time, delay_samples)
        if amplifier is not None and not isinstance(amplifier, Amplifier):
            raise PiezoloopError(f"amplifier must be an Amplifier, got {amplifier!r}")
        self.tuning = _tuning_for(kind, self.model, self.sample_time, modes, tuning,
                                  crossover_hz, notch_hz, anti_windup, lead, dac_shaping)
        self.amplifier = amplifier
        self.initial = initial or InitialConditions()
        self.pack = controller_pack(self.tuning, self.model, self.delay_samples, amplifier,
                                    reference, measurement_range_um)
        self.state = controller_state(self.initial)
        self.step = fast_step(self.state, self.pack, BK.baseline_step)
        self.step.__doc__ = BaselineController.step.__doc__

    def reset(self):
        """Back to the initial state."""
        self.state[:] = controller_state(self.initial)

    def step(self, y, u_applied=math.nan):
        """Voltage command (V) from the position ``y`` measured now (µm).

        A ``y`` that is NaN, inf or outside ``measurement_range_um`` holds the last
        command (counted in :attr:`faults`); the command is always finite. (Each
        object's ``step`` is the closure ``digital.fast_step`` makes, which does this.)
        """
        return BK.baseline_step(self.state, self.pack, as_measurement("y", y),
                                as_measurement("u_applied", u_applied))

    def steps(self, y, u_applied=None):
        """:meth:`step` over a sequence of measurements (µm) in one compiled call; returns
        the commands (V). ``u_applied`` is unused by the baselines (accepted per sample)."""
        from . import _sampled_kernels as SK
        from .digital import run_steps

        return run_steps(SK.baseline_steps, self.state, self.pack, y, u_applied)

    @property
    def faults(self):
        """Samples since the last reset whose measurement (or command) was not used."""
        return int(self.state[BK.BS_FAULTS])

    @property
    def time(self):
        """Time of the next sample, s."""
        return self.state[BK.BS_K] * self.sample_time


__all__ = ["BaselineController", "DESIGN_CONDITION", "KINDS", "MS_TARGET", "Tuning",
           "branch_slopes", "controller_tf", "design_crossover", "design_slope",
           "loop_analysis", "notch", "slope_ratios", "tune",
           "PlantParams"]
