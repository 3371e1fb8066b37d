"""Identification of the whole stage: hysteresis, (1b), structural modes, creep, offset.

Notation (``docs/identification.md``, "The whole stage"; ``digital.linear_plant``)::

    v      = d_p u - h,  h from (1a)                 Bouc-Wen
      or  v = d_p u - h,  h from (G1), n_bw = 1        generalized Bouc-Wen
      or  v = sum_i w_i p_i,  p_i = play_{r_i}(u)     Prandtl-Ishlinskii (P1)-(P2)
    Y(s)   = [1/(tau s + 1) + sum_i g_i/(T_i s + 1)] prod_j w_j^2/(s^2 + 2 zeta_j w_j s + w_j^2) V(s)
    y      = Y + y_offset

The hysteresis is a static-in-time (rate-independent) operator on ``u``; the
rest is linear in ``v``. So the whole stage is a Hammerstein model whose linear
block has ``1 + M + 2N`` states, and a cost evaluation is one compiled
hysteresis pass (``_stage_kernels.bouc_wen_samples`` for h, ``_stage_kernels.play_outputs``)
and one compiled pass of the linear block's exact first-order-hold
discretisation (``_stage_kernels.dlti_response``, exact for ``v`` linear
between samples).

Estimator, in four steps:

1. hysteresis and tau: :func:`piezoloop.identification.identify` on the slow
   part of the record (before the first small-signal chirp or held step),
   modes and creep ignored (their effect on a 10 Hz loop is under 1 %);
2. modes: the frequency response ``H = P_yu / P_uu`` (Welch) of the
   small-signal segment, divided by the lag of step 1; the ``N`` most
   prominent peaks of ``|H|`` give ``f_j``, their half-power widths ``zeta_j``;
3. creep: on the longest held step, ``y = a + sum_i b_i e^{-(t - t_0)/T_i}``
   (variable projection over ``log T_i``); ``g_i = -b_i / (a - y_before)``;
4. joint output-error fit (:func:`scipy.optimize.least_squares`, TRF) of
   every parameter on every fit sample; standard errors from its Jacobian,
   ``cov = s^2 (J^T J)^-1`` carried to physical units by the chain rule.

Units: µm, V, s; ``f_hz`` in Hz.
"""

import math
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from . import _stage_kernels as SK
from .params import PiezoloopError, PlantParams

HOLD_MIN_S = 0.5
"""A held step: u constant (to 1e-9 of its range) for at least this long, s."""

CREEP_SKIP_S = 0.05
"""The creep pre-fit skips this much of each hold (the modes ring out, the lag settles)."""

FAST_WINDOW_S = 0.05
"""Window of the small-signal segment detector, s."""

FAST_CROSSINGS = 6
"""A window whose u crosses its own mean this many times (with a dead band of a tenth
of its RMS) is small-signal excitation above ~60 Hz: the hysteresis segment has 1-2."""

MODE_PROMINENCE = 0.5
"""A resonance is a peak of ln|H| with at least this prominence (a factor 1.65)."""

MODE_COHERENCE = 0.8
"""... at a frequency where the input explains at least this fraction of the output's power."""

MIN_MODE_SEGMENT_S = 0.2
"""A mode segment shorter than this cannot resolve modes of damping 0.01 at 1 kHz
(half-power width 20 Hz against the Welch resolution)."""

CLIP_RUN = 20
"""This many consecutive samples at the extreme value of y mean a clipped sensor."""

START_SAMPLES = 40_000
"""Samples of the slow part given to the hysteresis start (step 1)."""

PI_OPERATORS = 10
"""Play operators of the Prandtl-Ishlinskii fit (thresholds r_i = i u_max / n)."""

HYSTERESIS_KINDS = ("bouc-wen", "generalized-bouc-wen", "prandtl-ishlinskii")
"""Classes the stage fit implements."""

GBW_FIELDS = ("d_p", "A_bw", "B_bw", "G_bw", "beta_2", "beta_3", "beta_4", "beta_5", "beta_6")
"""Fitted fields of the generalized Bouc-Wen model (n_bw is held at 1, the published m)."""

HOLDS = ("linear", "zoh")
"""How ``u`` moves between samples: ``"linear"`` (first-order hold, the project's convention
for recorded inputs and the test simulator's), ``"zoh"`` (a staircase: the level ``u[k]`` held
over ``[t_k, t_{k+1})``, ``y[k]`` read at ``t_k`` before it acts, as a DAC without
interpolation plays and as ``instruments.SimulatedInstrument`` records)."""

JOINT_TR_SOLVER = "lsmr"
"""Trust-region subproblem solver of the joint fit (``least_squares``'s ``tr_solver``):
LSMR, not ``"exact"`` (an SVD of the N x p Jacobian at every step; see ``_joint_fit``)."""

AUTO_TOLERANCE = 0.02
"""``"auto"``: a class with more parameters is chosen only when its held-out RMSE is below
(1 - AUTO_TOLERANCE) times that of every class with fewer (Bouc-Wen is nested in the
generalized model, whose extra betas then fit the noise: a held-out gain of 0.0-0.1 %)."""


def linear_block(tau, modes, creep):
    """(A, B, C) of the stage's linear part, input v (µm), output the position (µm).

    The same block as the sampled plant (:func:`piezoloop.digital.linear_plant`).
    """
    from .digital import linear_plant

    sys = linear_plant(tau, modes, creep)
    return (np.asarray(sys.A, float), np.asarray(sys.B, float)[:, :1],
            np.asarray(sys.C, float)[:1, :])


def discretise(tau, modes, creep, dt, hold="linear"):
    """(Phi, Gam, C, D) of the exact discrete form of :func:`linear_block` for ``v`` linear
    between samples (``hold="linear"``: first-order hold) or held (``"zoh"``: D = 0, the
    output at ``t_k`` does not see the level that starts there)."""
    from scipy.signal import cont2discrete

    A, B, C = linear_block(tau, modes, creep)
    method = {"linear": "foh", "zoh": "zoh"}[hold]
    Phi, Gam, Cd, Dd, _ = cont2discrete((A, B, C, np.zeros((1, 1))), dt, method=method)
    # expm leaves rounding dust (1e-20) where the block's structure has zeros; cleared, the
    # recursion skips them (``dlti_response``)
    Phi[np.abs(Phi) < 1e-15 * np.max(np.abs(Phi))] = 0.0
    return (np.ascontiguousarray(Phi), np.ascontiguousarray(Gam[:, 0]),
            np.ascontiguousarray(Cd[0]), float(Dd[0, 0]))


def linear_response(v, dt, tau, modes=(), creep=(), hold="linear"):
    """Output (µm) of the linear block driven by ``v`` (µm, linear between samples or held,
    :data:`HOLDS`), from rest."""
    Phi, Gam, C, D = discretise(tau, modes, creep, dt, hold)
    out = np.full(v.size, np.nan)
    SK.dlti_response(Phi, Gam, C, D, np.ascontiguousarray(v, dtype=float), out)
    return out


def bouc_wen_input(t, u, d_p, A_bw, B_bw, G_bw):
    """v = d_p u - h (µm), h of (1a) exact at the samples (``_stage_kernels.bouc_wen_samples``)."""
    h = SK.bouc_wen_samples(u, A_bw, B_bw, G_bw, np.empty_like(u))
    return d_p * u - h


def generalized_bouc_wen_input(t, u, d_p, A_bw, B_bw, G_bw, beta_2, beta_3, beta_4, beta_5,
                               beta_6):
    """v = d_p u - h (µm), h of (G1) with n_bw = 1, exact at the samples
    (``_stage_kernels.generalized_bouc_wen_samples``)."""
    h = SK.generalized_bouc_wen_samples(u, A_bw, B_bw, G_bw, beta_2, beta_3, beta_4, beta_5,
                                        beta_6, np.empty_like(u))
    return d_p * u - h


def pi_thresholds(u, n=PI_OPERATORS):
    """Thresholds r_i = i max|u| / n, i = 0..n-1 (V)."""
    return np.arange(n) * float(np.max(np.abs(u))) / n


def play_matrix(u, r):
    """(N, n) play outputs p_i(u) (V), compiled."""
    out = np.empty((u.size, r.size))
    return SK.play_outputs(np.ascontiguousarray(u, dtype=float), np.ascontiguousarray(r), out)


def stage_output(t, u, hysteresis, tau, modes=(), creep=(), y_offset=0.0, hold="linear"):
    """Position (µm) of the stage at ``t`` (s, uniform), ``u`` (V) linear between samples
    (``hold="linear"``) or held from each sample to the next (``"zoh"``).

    The hysteresis is rate independent, so its samples are the same under either hold
    (a held level jumps at ``t_k``, where (1a) is solved exactly across the jump); only
    the linear block sees the difference.

    ``hysteresis``: a :class:`~piezoloop.params.PlantParams`, a
    :class:`~piezoloop.models.GeneralizedBoucWen` with ``n_bw = 1`` (their tau is
    ignored: ``tau`` is) or a :class:`~piezoloop.models.PrandtlIshlinskii`.
    """
    from .models import GeneralizedBoucWen

    t = np.ascontiguousarray(t, dtype=float)
    u = np.ascontiguousarray(u, dtype=float)
    if isinstance(hysteresis, PlantParams):
        v = bouc_wen_input(t, u, hysteresis.d_p, hysteresis.A_bw, hysteresis.B_bw,
                           hysteresis.G_bw)
    elif isinstance(hysteresis, GeneralizedBoucWen):
        if hysteresis.n_bw != 1.0:
            raise PiezoloopError("the stage simulator of the fit takes the generalized "
                                 f"Bouc-Wen model with n_bw = 1 only, got {hysteresis.n_bw}")
        v = generalized_bouc_wen_input(t, u, *(getattr(hysteresis, n) for n in GBW_FIELDS))
    else:
        v = play_matrix(u, np.asarray(hysteresis.thresholds, float)) @ np.asarray(
            hysteresis.weights, float)
    return linear_response(v, t[1] - t[0], tau, modes, creep, hold) + y_offset


# ----------------------------------------------------------------------------- record checks

def holds(u, dt, min_s=HOLD_MIN_S):
    """[(k0, k1)] sample ranges (k1 exclusive) where u is constant for >= ``min_s``."""
    span = float(np.max(u) - np.min(u)) or 1.0
    still = np.abs(np.diff(u)) <= 1e-9 * span
    out = []
    k, n = 0, still.size
    need = int(round(min_s / dt))
    while k < n:
        if still[k]:
            j = k
            while j < n and still[j]:
                j += 1
            if j - k >= need:
                out.append((k, j + 1))
            k = j
        else:
            k += 1
    return out


def fast_segment(u, dt):
    """(k0, k1) of the small-signal segment (u crossing its mean often), or None."""
    w = max(8, int(round(FAST_WINDOW_S / dt)))
    m = u.size // w
    if m == 0:
        return None
    blocks = u[:m * w].reshape(m, w)
    d = blocks - blocks.mean(axis=1, keepdims=True)
    band = 0.1 * np.sqrt(np.mean(d ** 2, axis=1, keepdims=True))
    state = np.where(d > band, 1, np.where(d < -band, -1, 0))
    fast = []
    for row in state:
        s = row[row != 0]
        fast.append(int(np.count_nonzero(np.diff(s))) >= FAST_CROSSINGS if s.size else False)
    fast = np.array(fast)
    if not fast.any():
        return None
    i0 = int(np.argmax(fast))
    i1 = i0
    while i1 < m and fast[i1]:
        i1 += 1
    return i0 * w, i1 * w


def clipped(y):
    """(value, run) of the longest run of consecutive samples at max(y) or min(y)."""
    best = (None, 0)
    for v in (float(np.max(y)), float(np.min(y))):
        at = np.concatenate([[False], y == v, [False]]).astype(np.int8)
        edges = np.flatnonzero(np.diff(at))
        runs = edges[1::2] - edges[::2]
        if runs.size and runs.max() > best[1]:
            best = (v, int(runs.max()))
    return best


def check_stage_record(t, u, y, modes, creep):
    """Segments of the record, or PiezoloopError naming what is missing.

    Returns ``dict(dt, holds, fast, slow_end)``: the hold ranges, the
    small-signal range (or None) and the end of the slow (hysteresis) part.
    """
    dt = float(t[1] - t[0])
    if not np.allclose(np.diff(t), dt, rtol=1e-6, atol=0.0):
        raise PiezoloopError("the stage fit (modes or creep) needs uniformly sampled data: "
                             "the sample intervals of t differ by more than 1e-6")
    value, run = clipped(y)
    if run >= CLIP_RUN:
        raise PiezoloopError(f"y is clipped: {run} consecutive samples at {value:.6g} µm (the "
                             "sensor's range); the fit would take the clipping for the stage. "
                             "Record with a smaller voltage or a wider sensor range")
    hs = holds(u, dt)
    fast = fast_segment(u, dt)
    nyquist = 0.5 / dt
    if modes:
        if fast is None:
            raise PiezoloopError(
                f"modes={modes} needs a small-signal segment (a chirp or multi-sine up to the "
                f"Nyquist frequency {nyquist:g} Hz about an operating voltage): the record has "
                "none; record one with piezoloop excite --stage (--mode-seconds)")
        length = (fast[1] - fast[0]) * dt
        if length < MIN_MODE_SEGMENT_S:
            raise PiezoloopError(
                f"the small-signal segment lasts {length:.3g} s: too short for modes={modes} "
                f"(need at least {MIN_MODE_SEGMENT_S} s to resolve the resonances)")
    if creep:
        if not hs:
            raise PiezoloopError(
                f"creep={creep} needs a creep segment (a step of u held constant for at least "
                f"{HOLD_MIN_S} s, better several creep time constants): the record has no hold; "
                "record one with piezoloop excite --stage (--creep-seconds)")
    starts = [k0 for k0, _ in hs] + ([fast[0]] if fast else [])
    slow_end = min(starts) if starts else t.size
    if slow_end < 200:
        raise PiezoloopError("the record has no hysteresis segment before its first hold or "
                             "small-signal segment (need a large decaying input first)")
    return dict(dt=dt, holds=hs, fast=fast, slow_end=slow_end)


# ----------------------------------------------------------------------------- start values

def mode_start(t, u, y, seg, tau, n_modes):
    """[(f_hz, zeta)] from the peaks of the small-signal frequency response."""
    from scipy.signal import csd, find_peaks, welch

    k0, k1 = seg["fast"]
    dt = seg["dt"]
    uu = u[k0:k1] - np.mean(u[k0:k1])
    yy = y[k0:k1] - np.mean(y[k0:k1])
    nper = int(min(uu.size // 4, 2 ** round(math.log2(0.1 / dt))))
    f, Puu = welch(uu, fs=1.0 / dt, nperseg=nper)
    _, Pyu = csd(uu, yy, fs=1.0 / dt, nperseg=nper)
    _, Pyy = welch(yy, fs=1.0 / dt, nperseg=nper)
    ok = (Puu > 1e-6 * Puu.max()) & (f > 0)
    f, H = f[ok], Pyu[ok] / Puu[ok]
    coherence = np.abs(Pyu[ok]) ** 2 / (Puu[ok] * Pyy[ok])
    mag = np.abs(H) * np.abs(1.0 + 2j * math.pi * f * tau)
    logm = np.log(mag)
    peaks, prop = find_peaks(logm, prominence=MODE_PROMINENCE)
    # a peak where the noise dominates the response (coherence under MODE_COHERENCE) is
    # the noise's, not a resonance
    keep = coherence[peaks] >= MODE_COHERENCE
    peaks, prop = peaks[keep], {"prominences": prop["prominences"][keep]}
    nyquist = 0.5 / dt
    if peaks.size < n_modes:
        where = ", ".join(f"{f[p]:.4g} Hz" for p in peaks) or "none"
        raise PiezoloopError(
            f"modes={n_modes}: the small-signal response shows {peaks.size} resonance(s) below "
            f"the Nyquist frequency {nyquist:g} Hz ({where}); a mode at or above the Nyquist "
            "frequency cannot be identified at this sample rate: record at more than twice "
            "the mode's frequency, or ask for fewer modes")
    order = np.argsort(prop["prominences"])[::-1][:n_modes]
    out = []
    for p in sorted(peaks[order]):
        # half-power width about the peak: 2 zeta f
        half = logm[p] - 0.5 * math.log(2.0)
        lo = p
        while lo > 0 and logm[lo] > half:
            lo -= 1
        hi = p
        while hi < f.size - 1 and logm[hi] > half:
            hi += 1
        zeta = max((f[hi] - f[lo]) / (2.0 * f[p]), 0.005)
        out.append((float(f[p]), float(min(zeta, 0.2))))
    return out


def creep_start(t, y, seg, n_creep):
    """[(gain, time_constant_s)] from the longest hold: sum of exponentials."""
    from scipy.optimize import least_squares

    dt = seg["dt"]
    k0, k1 = max(seg["holds"], key=lambda h: h[1] - h[0])
    skip = int(round(CREEP_SKIP_S / dt))
    y_before = float(y[max(k0 - 1, 0)])
    tt = (np.arange(k0 + skip, k1) - k0) * dt
    yy = y[k0 + skip:k1]
    # decimate: the drift is slow, the fit needs no 20 kHz
    step = max(1, tt.size // 5000)
    tt, yy = tt[::step], yy[::step]
    length = tt[-1]

    def cols(logT):
        return np.column_stack([np.ones_like(tt)] + [np.exp(-tt / math.exp(l)) for l in logT])

    def resid(logT):
        X = cols(logT)
        c, *_ = np.linalg.lstsq(X, yy, rcond=None)
        return X @ c - yy

    best = None
    for T1 in np.geomspace(0.02 * length, 2.0 * length, 12):
        z0 = np.log(T1 * np.geomspace(1.0, 10.0 ** (n_creep - 1), n_creep))
        r = resid(z0)
        if best is None or r @ r < best[1]:
            best = (z0, r @ r)
    fit = least_squares(resid, best[0], method="lm", x_scale=1.0)
    c, *_ = np.linalg.lstsq(cols(fit.x), yy, rcond=None)
    a = c[0]
    jump = a - y_before
    if jump == 0:
        jump = 1.0
    return [(float(-b / jump), float(math.exp(l))) for b, l in zip(c[1:], fit.x)]


# ----------------------------------------------------------------------------- the joint fit

class _StageModel:
    """Internal parameters <-> physical ones, and the residuals of the joint fit."""

    def __init__(self, t, u, y, mask, kind, n_modes, n_creep, thresholds=None, hold="linear"):
        self.t, self.u, self.y, self.mask = t, u, y, mask
        self.hold = hold
        self.y_fit = y[mask]
        self.dt = float(t[1] - t[0])
        self.kind, self.N, self.M = kind, n_modes, n_creep
        self.r = thresholds
        if kind == "prandtl-ishlinskii":
            self.P = play_matrix(u, thresholds)
            self.names = [f"w_{i + 1}" for i in range(thresholds.size)]
        elif kind == "generalized-bouc-wen":
            self.names = list(GBW_FIELDS)
        else:
            self.names = ["d_p", "A_bw", "B_bw", "G_bw"]
        self.names += ["tau"]
        for j in range(n_modes):
            self.names += [f"mode_{j + 1}_f_hz", f"mode_{j + 1}_zeta"]
        for i in range(n_creep):
            self.names += [f"creep_{i + 1}_gain", f"creep_{i + 1}_time_constant_s"]
        self.names += ["y_offset"]
        logs = {"d_p", "A_bw", "tau"}
        self.is_log = [n in logs or n.endswith(("_f_hz", "_zeta", "_time_constant_s"))
                       for n in self.names]
        self.nfev = 0
        self._v_cache = {}

    def to_internal(self, phys):
        return np.array([math.log(phys[n]) if lg else phys[n]
                         for n, lg in zip(self.names, self.is_log)])

    def physical(self, theta):
        return {n: (math.exp(v) if lg else float(v))
                for n, lg, v in zip(self.names, self.is_log, theta)}

    def parts(self, p):
        modes = [(p[f"mode_{j + 1}_f_hz"], p[f"mode_{j + 1}_zeta"]) for j in range(self.N)]
        creep = [(p[f"creep_{i + 1}_gain"], p[f"creep_{i + 1}_time_constant_s"])
                 for i in range(self.M)]
        if self.kind == "prandtl-ishlinskii":
            from .models import PrandtlIshlinskii
            hyst = PrandtlIshlinskii(tuple(float(r) for r in self.r),
                                     tuple(p[f"w_{i + 1}"] for i in range(self.r.size)),
                                     p["tau"])
        elif self.kind == "generalized-bouc-wen":
            from .models import GeneralizedBoucWen
            hyst = GeneralizedBoucWen(**{n: p[n] for n in GBW_FIELDS}, n_bw=1.0, tau=p["tau"])
        else:
            hyst = PlantParams(p["d_p"], p["A_bw"], p["B_bw"], p["G_bw"], p["tau"])
        return hyst, modes, creep

    def output(self, theta):
        p = self.physical(theta)
        hyst, modes, creep = self.parts(p)
        if self.kind == "prandtl-ishlinskii":
            key = tuple(hyst.weights)
        elif self.kind == "generalized-bouc-wen":
            key = tuple(hyst[:len(GBW_FIELDS)])
        else:
            key = tuple(hyst[:4])
        v = self._v_cache.get(key)
        if v is None:
            # the Jacobian's columns of tau, modes, creep and offset reuse the same v
            if self.kind == "prandtl-ishlinskii":
                v = self.P @ np.asarray(hyst.weights)
            elif self.kind == "generalized-bouc-wen":
                v = generalized_bouc_wen_input(self.t, self.u, *key)
            else:
                v = bouc_wen_input(self.t, self.u, *key)
            if len(self._v_cache) > 8:
                self._v_cache.clear()
            self._v_cache[key] = v
        try:
            return (linear_response(v, self.dt, p["tau"], modes, creep, self.hold)
                    + p["y_offset"])
        except (ValueError, np.linalg.LinAlgError, OverflowError):
            return np.full(self.t.size, np.nan)

    def __call__(self, theta):
        self.nfev += 1
        r = self.output(theta)[self.mask] - self.y_fit
        bad = ~np.isfinite(r)
        if bad.any():
            r[bad] = 1e6
        return r


def _standard_errors(model, ls):
    J = ls.jac
    dof = max(J.shape[0] - J.shape[1], 1)
    s2 = 2.0 * ls.cost / dof
    try:
        cov = s2 * np.linalg.inv(J.T @ J)
        se_int = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        se_int = np.full(J.shape[1], np.inf)
    phys = model.physical(ls.x)
    return {n: float(phys[n] * s if lg else s)
            for n, lg, s in zip(model.names, model.is_log, se_int)}


def _joint_fit(model, start, workers, max_nfev=60):
    from scipy.optimize import least_squares

    from .identification import _threaded_jacobian

    theta0 = model.to_internal(start)
    pool = ThreadPoolExecutor(max_workers=workers) if workers > 1 else None
    try:
        jac = _threaded_jacobian(model, pool) if pool else "2-point"
        # the trust-region subproblem by LSMR, not by the SVD of the N x p Jacobian
        # ("exact"): on the 444 001 x 13 Jacobian of the default record one SVD cost 0.17 s
        # at load 6, nine of them 1.5 s of a 7.5 s fit; LSMR reached the same optimum
        # (worst parameter error 0.6566 % against 0.6568 %, fit RMSE equal to 1e-12 µm,
        # 84 evaluations against 85) in 6.0-6.4 s (docs/identification.md, "Speed")
        ls = least_squares(model, theta0, jac=jac, method="trf", x_scale="jac",
                           tr_solver=JOINT_TR_SOLVER, xtol=1e-8, ftol=1e-8, gtol=1e-8,
                           max_nfev=max_nfev)
    finally:
        if pool is not None:
            pool.shutdown()
    return ls


@dataclass(frozen=True)
class StageIdentification:
    """The identified stage: hysteresis, tau, modes, creep, offset, with standard errors.

    Attributes
    ----------
    params : PlantParams, GeneralizedBoucWen or PrandtlIshlinskii
        The hysteresis model and tau (s).
    hysteresis : str
        Its class, ``"bouc-wen"``, ``"generalized-bouc-wen"`` (n_bw = 1) or
        ``"prandtl-ishlinskii"``.
    modes : tuple of Mode
        ``Mode(f_hz, zeta)``, ascending frequency.
    creep : tuple of Creep
        ``Creep(gain, time_constant_s)``.
    y_offset : float
        Sensor offset, µm.
    standard_errors : dict
        One per fitted quantity (``d_p``, ..., ``tau``, ``mode_1_f_hz``,
        ``mode_1_zeta``, ``creep_1_gain``, ``creep_1_time_constant_s``,
        ``y_offset``), in its unit.
    metrics, validation_metrics : dict
        ``rmse_um``, ``nrmse``, ``r2``, ``n_samples`` on the fitted samples and
        on the held-out block (the end of the hysteresis segment).
    candidates : tuple of dict
        With ``hysteresis="auto"``: each class's held-out figures.
    stats : dict
        Wall time (s) and evaluations of each step.
    hold : str
        How the fit took ``u`` between samples (:data:`HOLDS`).
    """

    params: object
    hysteresis: str
    modes: tuple
    creep: tuple
    y_offset: float
    standard_errors: dict
    metrics: dict
    validation_metrics: dict | None
    stats: dict
    candidates: tuple = ()
    warnings: tuple = ()
    y_model: np.ndarray = field(default=None, repr=False)
    hold: str = "linear"

    def stage(self):
        """``dict(params=..., modes=..., creep=...)``: keywords of :func:`piezoloop.simulate`."""
        return {"params": self.params, "modes": self.modes, "creep": self.creep}

    def to_toml_dict(self):
        """The stage file: ``[plant]`` (kind and fields), ``[stage]`` (modes, creep) and
        ``[identification]`` (hysteresis class, ``y_offset``, warnings, standard errors,
        fit and held-out figures, the class table of ``"auto"``).

        ``[plant]`` and ``[stage]`` are a scenario file's tables (the file is one:
        ``piezoloop simulate --scenario stage.toml --sample-time ...`` runs the
        identified stage) and what ``piezoloop tune`` reads.
        """
        if isinstance(self.params, PlantParams):
            plant = {"kind": "bouc-wen", **{k: float(v) for k, v in self.params._asdict().items()}}
        elif self.hysteresis == "generalized-bouc-wen":
            plant = {"kind": self.hysteresis,
                     **{k: float(v) for k, v in self.params._asdict().items()}}
        else:
            plant = {"kind": "prandtl-ishlinskii",
                     "thresholds": [float(r) for r in self.params.thresholds],
                     "weights": [float(w) for w in self.params.weights],
                     "tau": float(self.params.tau)}
        d = {"plant": plant}
        stage = {}
        if self.modes:
            stage["modes"] = [[float(m.f_hz), float(m.zeta)] for m in self.modes]
        if self.creep:
            stage["creep"] = [[float(c.gain), float(c.time_constant_s)] for c in self.creep]
        if stage:
            d["stage"] = stage
        ident = {"hysteresis": self.hysteresis, "y_offset": float(self.y_offset),
                 "warnings": list(self.warnings),
                 "standard_errors": {k: float(v) for k, v in self.standard_errors.items()
                                     if math.isfinite(v)},
                 "fit": {k: v for k, v in self.metrics.items() if v is not None}}
        if self.validation_metrics is not None:
            ident["validation"] = {k: v for k, v in self.validation_metrics.items()
                                   if v is not None}
        if self.candidates:
            ident["candidates"] = [dict(c) for c in self.candidates]
        d["identification"] = ident
        return d


def identify_stage(t, u, y, *, hysteresis="bouc-wen", modes=0, creep=0, seed=0, validate=0.2,
                   workers=2, max_nfev=60, pi_operators=PI_OPERATORS, hold="linear",
                   _start=None):
    """The whole stage from one record; see the module docstring and :func:`identify`.

    ``t, u, y`` are validated arrays (s, V, µm); ``validate`` is the fraction
    of the hysteresis segment, at its end, left out of the fit (held out).
    The generalized Bouc-Wen class fits ``d_p, A_bw, B_bw, G_bw, beta_2..beta_6``
    with ``n_bw = 1``, from the Bouc-Wen start with the betas at 0. ``_start``
    (internal, ``"auto"``): the steps (1)-(3) of an earlier class on the same record.
    ``hold`` (:data:`HOLDS`): how ``u`` moved between samples; ``"zoh"`` for a record of
    held levels (a DAC without interpolation, ``instruments.SimulatedInstrument``), where
    the linear block is discretised by zero-order hold and step 1's five-parameter start,
    which takes ``u`` linear, is corrected for the half sample by which a held level lags
    the line through the samples (``tau0 = tau_fit - dt / 2``).
    """
    from .digital import Creep, Mode
    from .identification import IdentificationWarning, fit_metrics, identify

    if hold not in HOLDS:
        raise PiezoloopError(f"hold must be one of {', '.join(HOLDS)}; got {hold!r}")
    if hysteresis not in HYSTERESIS_KINDS + ("auto",):
        raise PiezoloopError(f"hysteresis must be one of bouc-wen, prandtl-ishlinskii, "
                             f"generalized-bouc-wen, auto; got {hysteresis!r}")
    seg = check_stage_record(t, u, y, modes, creep)
    if hysteresis == "auto":
        return _auto(t, u, y, seg, modes, creep, seed, validate, workers, max_nfev,
                     pi_operators, hold)
    stats = {}
    dt = seg["dt"]
    slow_end = seg["slow_end"]
    n_hold = int(math.floor(validate * slow_end))
    mask = np.ones(t.size, bool)
    mask[slow_end - n_hold:slow_end] = False

    if _start is None or _start == "keep":
        # (1) hysteresis and tau on the slow part, thinned to at most START_SAMPLES (a
        #     start: step 4 refits everything on every sample)
        wall = time.perf_counter()
        step = max(1, (slow_end - n_hold) // START_SAMPLES)
        ks = slice(0, slow_end - n_hold, step)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IdentificationWarning)
            first = identify(t[ks], u[ks], y[ks], seed=seed, validate=0.0, diagnose=False,
                             workers=workers)
        stats["hysteresis_start_s"] = time.perf_counter() - wall
        tau0 = first.params.tau
        if hold == "zoh":
            # a held level is, to first order, the line through the samples delayed by
            # dt / 2, and 1/(tau s + 1) e^{-s dt/2} ~ 1/((tau + dt/2) s + 1): the linear
            # fit's tau holds that half sample
            import dataclasses

            tau0 = max(tau0 - 0.5 * dt, 0.5 * tau0)
            first = dataclasses.replace(first, params=first.params._replace(tau=tau0))

        # (2) modes, (3) creep
        wall = time.perf_counter()
        mode0 = mode_start(t, u, y, seg, tau0, modes) if modes else []
        creep0 = creep_start(t, y, seg, creep) if creep else []
        stats["linear_start_s"] = time.perf_counter() - wall
    else:
        first, mode0, creep0 = _start
        tau0 = first.params.tau
        stats["hysteresis_start_s"] = stats["linear_start_s"] = 0.0

    start = {"tau": tau0, "y_offset": first.y_offset}
    for j, (f, z) in enumerate(mode0):
        start[f"mode_{j + 1}_f_hz"], start[f"mode_{j + 1}_zeta"] = f, z
    for i, (g, T) in enumerate(creep0):
        start[f"creep_{i + 1}_gain"], start[f"creep_{i + 1}_time_constant_s"] = g, T
    r = None
    if hysteresis == "prandtl-ishlinskii":
        r = pi_thresholds(u, pi_operators)
        model = _StageModel(t, u, y, mask, hysteresis, modes, creep, r, hold)
        # weights by linear least squares with the start's linear block
        lin = [linear_response(model.P[:, i], dt, tau0, mode0, creep0, hold)
               for i in range(r.size)]
        X = np.column_stack(lin + [np.ones(t.size)])[mask]
        c, *_ = np.linalg.lstsq(X, y[mask], rcond=None)
        for i in range(r.size):
            start[f"w_{i + 1}"] = float(c[i])
        start["y_offset"] = float(c[-1])
    else:
        model = _StageModel(t, u, y, mask, hysteresis, modes, creep, hold=hold)
        p = first.params
        start.update(d_p=p.d_p, A_bw=p.A_bw, B_bw=p.B_bw, G_bw=p.G_bw)
        if hysteresis == "generalized-bouc-wen":
            # (1a) is (G1) with the betas at 0: the Bouc-Wen start is a member of the class
            start.update({n: 0.0 for n in GBW_FIELDS[4:]})
        for k in ("d_p", "A_bw"):
            if start[k] <= 0:
                model.is_log[model.names.index(k)] = False

    # (4) joint output-error fit
    wall = time.perf_counter()
    ls = _joint_fit(model, start, workers, max_nfev)
    stats["joint_s"] = time.perf_counter() - wall
    stats["joint_nfev"] = int(model.nfev)
    phys = model.physical(ls.x)
    se = _standard_errors(model, ls)
    hyst, mds, crp = model.parts(phys)
    order = np.argsort([m[0] for m in mds]) if mds else []
    mds = tuple(Mode(*mds[i]) for i in order)
    crp = tuple(Creep(*c) for c in crp)
    y_model = model.output(ls.x)
    metrics = fit_metrics(y[mask], y_model[mask])
    validation = fit_metrics(y[~mask], y_model[~mask]) if n_hold > 0 else None
    stats["wall_s"] = sum(v for k, v in stats.items() if k.endswith("_s"))
    found = []
    if ls.status == 0:
        found.append(f"the joint fit stopped at its limit of {max_nfev} evaluations before "
                     "converging: the parameters may not be the optimum (check the start: "
                     "the resonances found, the hold, the hysteresis segment)")
    for j, m in enumerate(mds):
        if not m.f_hz < 0.45 / dt:
            raise PiezoloopError(
                f"modes={modes}: mode {j + 1} of the fit ends at {m.f_hz:.4g} Hz, beyond 0.9 "
                f"times the Nyquist frequency {0.5 / dt:g} Hz: a mode there cannot be "
                "identified at this sample rate; record at more than twice the mode's "
                "frequency, or ask for fewer modes")
    for text in found:
        warnings.warn(text, IdentificationWarning, stacklevel=3)
    result = StageIdentification(
        params=hyst, hysteresis=hysteresis, modes=mds, creep=crp, y_offset=phys["y_offset"],
        standard_errors=se, metrics=metrics, validation_metrics=validation, stats=stats,
        warnings=tuple(found), y_model=y_model, hold=hold)
    if _start == "keep":
        return result, (first, mode0, creep0)
    return result


def _auto(t, u, y, seg, modes, creep, seed, validate, workers, max_nfev, pi_operators,
          hold="linear"):
    """Fit every implemented class (one shared start); choose by held-out RMSE.

    The rule: order the classes by their number of fitted parameters; keep the
    first, and move to a larger class only when its held-out RMSE is below
    ``(1 - AUTO_TOLERANCE)`` times that of the class kept so far.
    """
    import dataclasses

    if not validate > 0:
        raise PiezoloopError("hysteresis='auto' chooses on held-out data: validate must be > 0")
    kw = dict(modes=modes, creep=creep, seed=seed, validate=validate, workers=workers,
              max_nfev=max_nfev, pi_operators=pi_operators, hold=hold)
    first, start = identify_stage(t, u, y, hysteresis=HYSTERESIS_KINDS[0], _start="keep", **kw)
    fits = [first] + [identify_stage(t, u, y, hysteresis=kind, _start=start, **kw)
                      for kind in HYSTERESIS_KINDS[1:]]
    table = tuple({"hysteresis": f.hysteresis, "fit_rmse_um": f.metrics["rmse_um"],
                   "validation_rmse_um": f.validation_metrics["rmse_um"],
                   "validation_nrmse": f.validation_metrics["nrmse"],
                   "validation_r2": f.validation_metrics["r2"],
                   "parameters": len(f.standard_errors)} for f in fits)
    order = sorted(range(len(fits)), key=lambda i: (table[i]["parameters"], i))
    best = order[0]
    for i in order[1:]:
        if (table[i]["validation_rmse_um"]
                < (1.0 - AUTO_TOLERANCE) * table[best]["validation_rmse_um"]):
            best = i
    chosen = fits[best]
    # the first fit's wall includes the shared start (steps 1-3); the others' do not
    stats = dict(chosen.stats, auto_wall_s=sum(f.stats["wall_s"] for f in fits))
    return dataclasses.replace(chosen, candidates=table, stats=stats)
