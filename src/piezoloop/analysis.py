"""Linearised analysis of the sampled-data loop of the digital corrected law.

The controller's discrete linearisation is taken by central differences of
the compiled step (``_digital_kernels.controller_step``) around an operating
point on a branch of the hysteresis, so the analysis analyses the code that
runs. The plant is the ZOH discretisation (python-control ``c2d``) of (1b)
with creep and structural modes, times the branch slope ``dv/du`` of the
true plant at that point, times ``z^-d`` for ``delay_samples`` of delay.
python-control supplies the frequency responses, margins and poles.

Loop convention: the controller is ``u = K(z) y`` (K carries its own sign);
the loop gain broken at the plant input is ``L(z) = -K(z) P(z) z^-d``, the
closed loop is stable iff every pole of ``feedback(P z^-d, K, +1)`` lies in
the unit disc (``spectral_radius < 1``), and the sensitivity is
``S = 1 / (1 + L)``, its peak ``1 / stability margin``. Units: µm, V, s.
"""

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from . import _digital_kernels as DK
from . import _sampled_kernels as SK
from .digital import (
    LawController, SampledPlant, _check_sampling, _creep, _digital_gains, _modes, linear_plant,
    notch_of,
)
from .params import PiezoloopError, plant_from_set, validate_plant

FD_REL = 1e-7
"""Relative step of the central differences of the controller step."""
STATE_SLOTS = (DK.CS_X_HAT, DK.CS_H_HAT, DK.CS_U, DK.CS_XI, DK.CS_Y_PREV, DK.CS_U_APPLIED,
               DK.CS_U_NEXT)
"""The controller's dynamic states (the notch's, where it acts, and the delay line's
slots follow)."""


@dataclass(frozen=True)
class LoopAnalysis:
    """Linearised sampled loop at one operating point.

    Attributes
    ----------
    L : control.StateSpace
        Loop gain ``-K P z^-d`` (discrete, dt = Ts).
    K, P : control.StateSpace
        Controller ``y -> u`` and plant ``u -> y`` including the delay.
    gain_margin, phase_margin_deg : float
        Classical margins of L (inf where L never crosses; NaN, with a warning, when the
        closed loop is unstable: they would describe no robustness), from
        :func:`loop_margins` (a dense evaluation of L).
    gain_margin_low : float
        The gain decrease a conditionally stable loop tolerates (0: any; NaN when
        not measured).
    phase_crossover_hz : float
        Where the gain margin is measured, Hz.
    crossover_hz : float
        Gain crossover ``|L| = 1`` (the lowest), Hz.
    peak_sensitivity : float
        ``max |1 / (1 + L)|`` on the unit circle (NaN for an unstable closed loop).
    spectral_radius : float
        Largest ``|pole|`` of the sampled closed loop: < 1 is stable.
    poles : ndarray
        Closed-loop poles (z-plane).
    branch_slope : float
        dv/du of the true plant at the operating point, µm/V.
    mode_gains : dict
        ``|L|`` at each structural mode's frequency (peak within ±5 %).
    min_damping : float
        Smallest damping ratio of the closed-loop poles above 100 Hz
        (``s = ln(z) / Ts``, ``zeta = -Re s / |s|``): how close a mode's loop
        is to a limit cycle (< 0: unstable). NaN when there is none.
    """

    L: object = field(repr=False)
    K: object = field(repr=False)
    P: object = field(repr=False)
    gain_margin: float
    phase_margin_deg: float
    crossover_hz: float
    peak_sensitivity: float
    spectral_radius: float
    poles: np.ndarray = field(repr=False)
    branch_slope: float
    mode_gains: dict
    min_damping: float = math.nan
    gain_margin_low: float = math.nan
    phase_crossover_hz: float = math.nan

    @property
    def stable(self):
        return bool(self.spectral_radius < 1.0)

    def summary(self):
        """One dict of the scalar figures (for tables and JSON)."""
        return {"gain_margin": self.gain_margin, "gain_margin_low": self.gain_margin_low,
                "phase_crossover_hz": self.phase_crossover_hz,
                "phase_margin_deg": self.phase_margin_deg,
                "crossover_hz": self.crossover_hz, "peak_sensitivity": self.peak_sensitivity,
                "spectral_radius": self.spectral_radius, "stable": self.stable,
                "branch_slope_um_per_V": self.branch_slope, "min_damping": self.min_damping,
                "mode_gains": dict(self.mode_gains)}


def operating_point(model, gains, sample_time, delay_samples, plant=None, t_op=0.5,
                    controller="corrected", notch=None):
    """Controller state and measurement at ``t_op`` of a loop on the rising branch.

    Runs the ideal sampled loop (no modes, no noise, no limits) of the paper's
    reference from the paper's initial conditions; at ``t_op = 0.5 s`` the
    reference rises at 48 µm/s and the transient has died out.

    Returns
    -------
    (cs, cp, y, h) : the controller state before the step at ``t_op``, its
    pack, the measurement there (µm) and the true plant's h (µm).

    Raises
    ------
    PiezoloopError
        The loop's state is not finite before ``t_op`` (no operating point to linearise
        about; the tuner counts such a loop as failing its bound).
    """
    plant = plant or model
    ctrl = LawController(controller, model=model, sample_time=sample_time,
                      delay_samples=delay_samples, gains=gains,
                      **({"notch_hz": notch[0], "notch_zeta": notch[1]} if notch else {}))
    n = int(round(t_op / sample_time))
    stage = SampledPlant(plant, sample_time, delay_samples, n_samples=n + 1)
    # the n samples ``stage.apply(ctrl.step(stage.measure(), stage.applied))`` by the
    # sampled loop's compiled driver, which calls the same functions in the same order
    # (the same bits, tests/test_digital.py; 5 µs a sample from Python, about 180 loops a
    # tuning: benchmarks/tune_speed.py)
    n_done, status = SK.simulate_law(n, ctrl.state, ctrl.pack, stage.ps, stage.pp,
                                     stage.noise, math.inf, DK.new_record(n))
    if n_done != n or status != DK.STATUS_OK:
        raise PiezoloopError(f"the loop of the operating point stopped at sample {n_done} of "
                             f"{n}: a non-finite state")
    return ctrl.state.copy(), ctrl.pack, stage.measure(), stage.h


def controller_linearisation(cs, cp, y, u_applied=math.nan):
    """(A, B, C, D) of the step ``(cs, y) -> (cs', u)`` by central differences.

    Only the dynamic slots (:data:`STATE_SLOTS` and the delay line) are states;
    ``u_applied`` is what the step is told about the last sample (NaN: its
    own model, as in a loop without a report).
    """
    notch = [DK.CS_N1, DK.CS_N2] if cp[DK.CP_NOTCH] != 0.0 else []
    im = list(range(DK.CS_IM, DK.CS_IM + 2 * int(cp[DK.CP_IM_N])))   # (3i)'s phasors
    dob = [DK.CS_DOB] if cp[DK.CP_DOB_A] != 0.0 else []                # (1d)'s estimate
    slots = (list(STATE_SLOTS) + notch + dob + im
             + list(range(DK.N_CS_FIXED, cs.shape[0])))
    n = len(slots)

    def f(c, yy):
        c = c.copy()
        u = DK.controller_step(c, cp, yy, u_applied)
        return c[slots], u

    A = np.empty((n, n))
    C = np.empty((1, n))
    for j, s in enumerate(slots):
        d = FD_REL * max(1.0, abs(cs[s]))
        cp_, cm_ = cs.copy(), cs.copy()
        cp_[s] += d
        cm_[s] -= d
        xp, up = f(cp_, y)
        xm, um = f(cm_, y)
        A[:, j] = (xp - xm) / (2 * d)
        C[0, j] = (up - um) / (2 * d)
    d = FD_REL * max(1.0, abs(y))
    xp, up = f(cs, y + d)
    xm, um = f(cs, y - d)
    B = ((xp - xm) / (2 * d))[:, None]
    D = np.array([[(up - um) / (2 * d)]])
    return A, B, C, D


def branch_slope(plant, h, direction=1.0):
    """``dv/du = d_p - A_bw + B_bw sgn(du) h + G_bw |h|`` of the plant at h (µm/V)."""
    return (plant.d_p - plant.A_bw + math.copysign(1.0, direction) * plant.B_bw * h
            + plant.G_bw * abs(h))


MS_GRID_POINTS = 5_000
"""Log-spaced points of the unit circle on which :func:`peak_sensitivity` looks first."""


def _unit_circle_grid(sample_time, poles=(), f_min_hz=1e-6):
    """Angular frequencies (rad/s) of the dense searches: a log grid to Nyquist and a fine
    linear grid about every lightly damped closed-loop pole (z-plane ``poles``)."""
    Ts = float(sample_time)
    w_n = math.pi / Ts
    grids = [np.geomspace(2 * math.pi * f_min_hz, w_n, MS_GRID_POINTS)]
    for z in np.asarray(poles, dtype=complex).ravel():
        if z == 0:
            continue
        s = np.log(z) / Ts
        w = abs(s.imag)
        if 0 < w < w_n:
            zeta = -s.real / abs(s)
            half = min(0.5, max(10.0 * abs(zeta), 1e-3)) * w
            grids.append(np.linspace(max(w - half, 1e-12), min(w + half, w_n), 401))
    return np.unique(np.concatenate(grids))


def _frequency_response(L, sample_time, factors=None):
    """``w -> L(e^{j w Ts})`` by batched complex solves.

    With ``factors = (K, P)`` (``L = -K P``, both SISO) each factor is evaluated in its
    own coordinates and the responses multiplied: the same function, two solves of 8 and
    7 states instead of one of 15 on the realistic loop (2-3x faster), and as accurate
    (against a 50-digit evaluation of ``L``'s own realisation on nine loops, at most
    1.9e-11 relative against the single solve's 2.4e-11, docs/identification.md; a Schur
    or Hessenberg form of ``L``'s matrix, O(n^2) a point, lost up to 45 % at 1e-6 Hz and
    2e-8 at the peak: the transformation mixes the badly scaled integrator and creep states).
    """
    Ts = float(sample_time)
    if factors is not None:
        k_resp, p_resp = (_frequency_response(f, Ts) for f in factors)
        return lambda ww: -(k_resp(ww) * p_resp(ww))
    A, B, C, D = (np.asarray(m, dtype=float) for m in (L.A, L.B, L.C, L.D))
    eye = np.eye(A.shape[0])

    def response(ww):
        # L(z) = C (zI - A)^-1 B + D by one batched solve (python-control's __call__
        # solves point by point: 1.9 s for the 24 000 points here, against 0.05 s)
        z = np.exp(1j * np.atleast_1d(np.asarray(ww, dtype=float)) * Ts)
        X = np.linalg.solve(z[:, None, None] * eye - A, np.broadcast_to(B, (z.size,) + B.shape))
        return (C @ X)[:, 0, 0] + D[0, 0]
    return response


def peak_sensitivity(L, sample_time, poles=(), f_min_hz=1e-6, *, factors=None):
    """``max |1 / (1 + L(e^{j w Ts}))|`` over ``0 < w < pi / Ts``, to 1e-9 relative.

    A log-spaced grid from ``f_min_hz`` to the Nyquist frequency, a fine linear
    grid about every lightly damped closed-loop pole (``poles``, z-plane), then
    a bounded scalar search about the largest value. Used in place of
    ``control.stability_margins``' own grid, which a slow creep pole nearly
    cancelled in ``L`` misleads (Ms 184 for a loop peaking at 1.18 at
    Ts = 50 µs; ``tests/test_stage_tuning.py``). ``factors = (K, P)`` with ``L = -K P``
    evaluates ``L`` factor by factor (faster; the loops of :func:`loop` pass theirs).
    """
    from scipy.optimize import minimize_scalar

    w = _unit_circle_grid(sample_time, poles, f_min_hz)
    response = _frequency_response(L, sample_time, factors)

    def mag(ww):
        return np.abs(1.0 / (1.0 + response(ww)))

    m = mag(w)
    k = int(np.argmax(m))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, w.size - 1)]
    if hi > lo:
        res = minimize_scalar(lambda x: -mag(x)[0], bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-9 * hi})
        return float(max(m[k], -res.fun))
    return float(m[k])


def loop_margins(L, sample_time, poles=(), f_min_hz=1e-6, *, factors=None):
    """Gain and phase margins of the discrete loop ``L`` from a dense evaluation.

    Returns ``dict(gain_margin, gain_margin_low, phase_margin_deg, crossover_hz,
    phase_crossover_hz)``:

    - the phase crossings (``Im L = 0`` with ``Re L < 0``, and the Nyquist
      frequency when ``L`` is negative there) on the grid of :func:`peak_sensitivity`,
      each refined by ``brentq`` on ``Im L``; ``gain_margin`` is ``1 / |L|`` at the
      crossing with the largest ``|L| < 1`` (the gain increase that first puts
      ``-1`` on the Nyquist curve; inf if none), ``gain_margin_low`` the
      ``1 / |L|`` at the one with the smallest ``|L| > 1`` (the gain decrease of a
      conditionally stable loop; 0 if none), ``phase_crossover_hz`` the
      frequency of the first;
    - the gain crossings ``|L| = 1``, refined by ``brentq``; ``phase_margin_deg``
      the smallest ``180 - |arg L|`` over them, ``crossover_hz`` the lowest.

    Used in place of ``control.stability_margins``, whose crossings of a
    high-order discrete ``L`` (creep's slow pole nearly cancelled) include spurious
    ones: it reported a gain margin of 0.29 for the tuned set-1 loop whose closed
    loop stays stable from 0.001 to 22 times the gain (``tests/test_stage_tuning.py``).
    ``factors``: as :func:`peak_sensitivity`.
    """
    from scipy.optimize import brentq

    Ts = float(sample_time)
    w_n = math.pi / Ts
    w = _unit_circle_grid(Ts, poles, f_min_hz)
    response = _frequency_response(L, Ts, factors)
    Lw = response(w)

    def im(x):
        return float(response(x)[0].imag)

    def gain_minus_one(x):
        return float(abs(response(x)[0]) - 1.0)

    phase = []
    for k in np.nonzero(np.sign(Lw.imag[:-1]) != np.sign(Lw.imag[1:]))[0]:
        x = brentq(im, w[k], w[k + 1], xtol=1e-12 * w[k + 1]) if Lw.imag[k] != 0 else w[k]
        Lx = response(x)[0]
        if Lx.real < 0.0:
            phase.append((x, abs(Lx)))
    L_n = response(w_n)[0]
    if L_n.real < 0.0 and abs(L_n.imag) <= 1e-9 * abs(L_n):
        phase.append((w_n, abs(L_n)))
    inside = [(x, g) for x, g in phase if g < 1.0]
    outside = [g for _, g in phase if g > 1.0]
    if inside:
        x_pc, g_pc = max(inside, key=lambda p: p[1])
        gm, f_pc = 1.0 / g_pc, x_pc / (2 * math.pi)
    else:
        gm, f_pc = math.inf, math.nan
    gm_low = 1.0 / min(outside) if outside else 0.0
    mag = np.abs(Lw) - 1.0
    cross = []
    for k in np.nonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0]:
        x = brentq(gain_minus_one, w[k], w[k + 1], xtol=1e-12 * w[k + 1]) if mag[k] else w[k]
        cross.append((x, float(np.degrees(abs(np.angle(response(x)[0]))))))
    pm = min(180.0 - a for _, a in cross) if cross else math.inf
    f_c = min(x for x, _ in cross) / (2 * math.pi) if cross else math.nan
    return {"gain_margin": float(gm), "gain_margin_low": float(gm_low),
            "phase_margin_deg": float(pm), "crossover_hz": float(f_c),
            "phase_crossover_hz": float(f_pc)}


def _linearised(model, gains, sample_time, delay_samples, modes, creep, plant,
                sensor_bandwidth_hz, t_op, controller="corrected", notch_hz=None,
                slope_ratio=1.0):
    """The linearised sampled loop of :func:`loop`: (..., K, P, L, closed-loop poles, b)."""
    import control

    model = validate_plant(model or plant_from_set(1))
    plant = validate_plant(plant or model)
    if controller not in ("corrected", "corrected-preview", "corrected-notch"):
        raise PiezoloopError(f"analysis.loop linearises the corrected laws (corrected, "
                             f"corrected-preview, corrected-notch), got {controller!r}")
    gains = _digital_gains(gains, {}, controller)
    Ts, d = _check_sampling(sample_time, delay_samples)
    modes, creep = _modes(modes), _creep(creep)
    notch = notch_of(controller, modes, notch_hz)
    if controller == "corrected-notch" and notch is None:
        raise PiezoloopError("the corrected-notch law needs modes (the first is notched) or "
                             "notch_hz")
    cs, cp, y, h = operating_point(model, gains, Ts, d, plant, t_op, controller, notch)
    Ak, Bk, Ck, Dk = controller_linearisation(cs, cp, y)
    K = control.ss(Ak, Bk, Ck, Dk, Ts)
    slope_ratio = float(slope_ratio)
    if not (math.isfinite(slope_ratio) and slope_ratio > 0.0):
        raise PiezoloopError(f"slope_ratio must be a finite number > 0, got {slope_ratio}")
    b = slope_ratio * branch_slope(plant, h, 1.0)
    sys = linear_plant(plant.tau, modes, creep, sensor_bandwidth_hz)
    Pc = control.ss(sys.A, sys.B[:, :1] * b, sys.C[1:, :], np.zeros((1, 1)))
    P = control.c2d(Pc, Ts, method="zoh")
    if d:
        P = P * control.ss(control.tf([1.0], [1.0] + [0.0] * d, Ts))
    L = -(K * P)
    cl = control.feedback(P, K, sign=1)
    poles = np.asarray(cl.poles())
    return model, plant, gains, Ts, d, modes, creep, K, P, L, poles, b


def loop_peak_sensitivity(model=None, gains=None, sample_time=1e-4, delay_samples=1, modes=(),
                          *, creep=(), plant=None, sensor_bandwidth_hz=None, t_op=0.5,
                          controller="corrected", notch_hz=None, slope_ratio=1.0):
    """(stable, Ms) of the loop of :func:`loop` without its margins (the tuner's inner call).

    Same arguments as :func:`loop`; Ms is NaN for an unstable closed loop.
    """
    *_, K, P, L, poles, b = _linearised(model, gains, sample_time, delay_samples, modes,
                                        creep, plant, sensor_bandwidth_hz, t_op, controller,
                                        notch_hz, slope_ratio)
    if not float(np.max(np.abs(poles))) < 1.0:
        return False, math.nan
    return True, peak_sensitivity(L, sample_time, poles, factors=(K, P))


def loop(model=None, gains=None, sample_time=1e-4, delay_samples=1, modes=(), *, creep=(),
         plant=None, sensor_bandwidth_hz=None, t_op=0.5, controller="corrected",
         notch_hz=None, slope_ratio=1.0):
    """Linearised sampled-data loop of the digital corrected law.

    Parameters
    ----------
    model : PlantParams
        The controller's model (default Table I set 1).
    gains : Gains or dict, optional
        Default :data:`~piezoloop.digital.DIGITAL_GAINS`; a dict overrides fields.
    sample_time : float
        Ts, s.
    delay_samples : int
        Samples of delay between command and application.
    modes : sequence of (f_hz, zeta)
        Structural modes of the true stage.
    creep : sequence of (gain, time_constant_s)
    plant : PlantParams, optional
        The true plant (default: the model), e.g. a ±20 % corner.
    sensor_bandwidth_hz : float, optional
    t_op : float
        Time of the operating point on the rising branch, s.
    controller : {"corrected", "corrected-preview", "corrected-notch"}
        The digital law linearised.
    notch_hz : float, optional
        ``corrected-notch``: the notch's frequency (default the first mode's, with
        its damping).
    slope_ratio : float
        The true branch slope over the plant's at the operating point (> 0): the plant is
        ``slope_ratio * dv/du`` times the linear stage, as
        :func:`piezoloop.baselines.loop_analysis` scales the baselines' loops. The tuning
        rule (docs/baselines.md section 2) checks every law at the highest ratio of a
        ±20 % corner's slope to the model's along the model's loop
        (``baselines.slope_ratios``); ``branch_slope`` reports the scaled slope.

    Returns
    -------
    LoopAnalysis

    Notes
    -----
    The DAC, ADC, noise and limits are not linear elements and are left out;
    the slew clamp and saturation are inactive at the operating point.
    """
    model, plant, gains, Ts, d, modes, creep, K, P, L, poles, b = _linearised(
        model, gains, sample_time, delay_samples, modes, creep, plant, sensor_bandwidth_hz, t_op,
        controller, notch_hz, slope_ratio)
    # margins and Ms from a dense evaluation of L on the unit circle (``loop_margins``,
    # ``peak_sensitivity``), not python-control's crossings and grid, which the slow creep
    # pole misleads
    margins = loop_margins(L, Ts, poles, factors=(K, P))
    gm, pm, f_c = margins["gain_margin"], margins["phase_margin_deg"], margins["crossover_hz"]
    s_poles = np.log(poles.astype(complex)) / Ts
    fast = s_poles[np.abs(s_poles.imag) > 2 * math.pi * 100.0]
    min_damping = float(np.min(-fast.real / np.abs(fast))) if fast.size else math.nan
    mode_gains = {}
    for f, _ in modes:
        w = 2 * math.pi * np.linspace(0.95 * f, 1.05 * f, 201)
        w = w[w < math.pi / Ts]
        if w.size:
            mag = np.abs(L(np.exp(1j * w * Ts)).ravel())
            mode_gains[f] = float(mag.max())
    rho = float(np.max(np.abs(poles)))
    gm_low = margins["gain_margin_low"]
    if not rho < 1.0:
        # margins and Ms of an unstable closed loop describe no robustness: they are
        # reported as not measured (NaN), not as the figures of a healthy loop
        warnings.warn(f"the linearised sampled loop is unstable (spectral radius {rho:.4g} "
                      f">= 1): gain margin, phase margin and peak sensitivity are NaN",
                      UserWarning, stacklevel=2)
        gm = gm_low = pm = ms = math.nan
    else:
        ms = peak_sensitivity(L, Ts, poles, factors=(K, P))
    return LoopAnalysis(L=L, K=K, P=P, gain_margin=gm, phase_margin_deg=pm,
                        crossover_hz=f_c, peak_sensitivity=ms, spectral_radius=rho,
                        poles=poles, branch_slope=float(b), mode_gains=mode_gains,
                        min_damping=min_damping, gain_margin_low=gm_low,
                        phase_crossover_hz=margins["phase_crossover_hz"])


__all__ = ["LoopAnalysis", "branch_slope", "controller_linearisation", "loop",
           "loop_margins", "loop_peak_sensitivity", "operating_point", "peak_sensitivity"]
