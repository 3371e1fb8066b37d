"""Identification experiments: a voltage that excites every parameter of eq. (1).

Notation (Flores & Rakotondrabe 2021, eq. (1); ``docs/identification.md``)::

    h_dot = A_bw u_dot - B_bw |u_dot| h - G_bw u_dot |h|     (1a)
    x_dot = (-x + d_p u - h) / tau                          (1b)

The signal is a sum of ``n_freq`` sines at log-spaced frequencies from
``f_min`` to ``f_max`` (Hz) under one exponentially decaying envelope from
``u_max`` to ``u_min`` (V):

    u(t) = E(t) sum_j sin(2 pi f_j t) / S,   E(t) = u_max (u_min/u_max)^(t/T)

with ``S`` the peak of the sum over the record, so ``max |u| <= u_max``. Why
this shape: the slowest sine draws the major loop (d_p, A_bw and the
saturation B_bw + G_bw), the faster ones put minor loops with reversals at
many levels of ``h`` on it (B_bw against G_bw), the fastest one makes the lag
of (1b) visible (tau: its phase shift is 2 pi f_max tau), and the decay
sweeps every loop size from ``u_max`` down to ``u_min``. All sines start at
phase zero, so ``u(0) = 0``: the record starts from rest, ``x = h = 0``.
"""

import math
from collections.abc import Mapping

import numpy as np

from . import _kernels as K
from .params import PiezoloopError, PlantParams, integer, real, validate_plant

DEFAULTS = dict(duration=10.0, rate=10_000.0, u_max=100.0, u_min=25.0, f_min=0.1,
                f_max=10.0, n_freq=5)
"""Default experiment: 10 s at 10 kHz, 100 V decaying to 25 V, 0.1 to 10 Hz."""

SIM_SUBSTEPS = 4
"""RK4 substeps per sample interval when simulating the response (eq. (1))."""


def excitation(duration=DEFAULTS["duration"], rate=DEFAULTS["rate"], u_max=DEFAULTS["u_max"],
               u_min=DEFAULTS["u_min"], f_min=DEFAULTS["f_min"], f_max=DEFAULTS["f_max"],
               n_freq=DEFAULTS["n_freq"]):
    """Identification voltage: decaying multi-sine across ``f_min`` to ``f_max``.

    Parameters
    ----------
    duration : float
        Record length T, s.
    rate : float
        Sample rate, Hz.
    u_max, u_min : float
        Peak voltage at the start and at the end of the decay, V
        (``0 < u_min <= u_max``).
    f_min, f_max : float
        Lowest and highest sine frequency, Hz (``0 < f_min <= f_max < rate / 20``).
    n_freq : int
        Number of sines (``>= 1``; ``f_min`` alone when 1).

    Returns
    -------
    t : ndarray
        Sample times, s, from 0 in steps of ``1/rate``.
    u : ndarray
        Voltage, V.

    Raises
    ------
    PiezoloopError
        An option out of range.

    Notes
    -----
    ``u(t) = E(t) sum_j sin(2 pi f_j t) / S`` with ``E(t) = u_max
    (u_min/u_max)^(t/T)`` and ``f_j`` log-spaced; see the module docstring.
    """
    duration, rate, u_max, u_min, f_min, f_max = (
        real(name, value, minimum=0.0, strict=True)
        for name, value in (("duration", duration), ("rate", rate), ("u_max", u_max),
                            ("u_min", u_min), ("f_min", f_min), ("f_max", f_max)))
    if u_min > u_max:
        raise PiezoloopError(f"u_min ({u_min} V) must not exceed u_max ({u_max} V)")
    if f_min > f_max:
        raise PiezoloopError(f"f_min ({f_min} Hz) must not exceed f_max ({f_max} Hz)")
    if f_max * 20.0 > rate:
        raise PiezoloopError(f"rate {rate} Hz is too low for f_max = {f_max} Hz "
                             "(need at least 20 samples per period)")
    n_freq = integer("n_freq", n_freq, minimum=1)
    n = int(round(duration * rate)) + 1
    if n < 100 or n > 50_000_000:
        raise PiezoloopError(f"duration * rate gives {n} samples; need 100 to 5e7")
    t = np.arange(n) / rate
    freqs = np.geomspace(f_min, f_max, n_freq) if n_freq > 1 else np.array([f_min])
    s = np.zeros(n)
    for f in freqs:
        s += np.sin(2.0 * math.pi * f * t)
    peak = float(np.max(np.abs(s)))
    envelope = u_max * (u_min / u_max) ** (t / t[-1])
    u = envelope * s / peak
    return t, u


def simulate_response(t, u, plant, noise_um=0.0, seed=None, h0=0.0, x0=0.0,
                      substeps=SIM_SUBSTEPS):
    """Output ``y`` (µm) of the plant (1a)-(1c) driven by ``u``, plus sensor noise.

    Parameters
    ----------
    t, u : ndarray
        Sample times (s) and voltages (V); ``u`` is linear between samples.
    plant : PlantParams
    noise_um : float
        RMS of white Gaussian sensor noise added to ``y``, µm.
    seed : int, optional
        Seed of the noise generator (required when ``noise_um > 0``).
    h0, x0 : float
        Initial hysteresis state and position, µm.
    substeps : int
        RK4 steps per sample interval.

    Returns
    -------
    ndarray
        ``y = x + noise``, µm.

    Raises
    ------
    PiezoloopError
        Noise without a seed, or the plant diverged.
    """
    if not isinstance(plant, (PlantParams, Mapping)):
        plant = PlantParams(*plant)
    plant = validate_plant(plant)
    noise_um = real("noise_um", noise_um, minimum=0.0)
    h0, x0 = real("h0", h0), real("x0", x0)
    substeps = integer("substeps", substeps, minimum=1)
    if noise_um > 0 and seed is None:
        raise PiezoloopError("sensor noise needs an explicit seed (--seed)")
    t = np.ascontiguousarray(t, dtype=float)
    u = np.ascontiguousarray(u, dtype=float)
    x = np.empty_like(t)
    h = np.empty_like(t)
    n = K.plant_response(t, u, plant.record(), float(x0), float(h0), int(substeps), x, h)
    if n < t.size:
        raise PiezoloopError(f"the plant diverged at t = {t[n]:.6g} s: its Bouc-Wen set is "
                             "outside the bounded class for this input")
    if noise_um > 0:
        x = x + np.random.default_rng(seed).normal(0.0, noise_um, size=x.size)
    return x


STAGE_DEFAULTS = dict(rate=20_000.0, hysteresis_s=10.0, mode_s=2.0, mode_amplitude=2.0,
                      mode_level=50.0, mode_f_min=50.0, mode_f_max=None, creep_s=10.0,
                      creep_level=80.0)
"""Default stage experiment: 10 s of hysteresis, a 2 s chirp of 2 V about 50 V up to
0.9 times the Nyquist frequency, and 10 s of held steps (80 V, then 0 V), at 20 kHz."""

SEGMENT_INFORMS = {
    "hysteresis": "d_p, A_bw, B_bw, G_bw (major and minor loops), tau (phase at f_max)",
    "modes": "mode frequencies and damping (resonant peaks of the small-signal response)",
    "creep": "creep gains and time constants (slow drift after each held step), y_offset",
}
"""Which parameters each segment of :func:`stage_excitation` informs."""

_TRANSITION_S = 0.2
"""Half-cosine ramp between segments, s (slow against every mode, fast against creep)."""

_STEP_S = 1e-3
"""Rise time of a creep step, s (fast against creep, slower than a few samples)."""


SLEW_MARGIN = 0.8
"""With ``slew_V_per_ms``, the chirp and the steps use at most this fraction of the slew
rate (the chirp's taper and its amplitude's own change add to the sine's slope)."""


def _ramp(u_from, u_to, n):
    s = 0.5 - 0.5 * np.cos(np.linspace(0.0, math.pi, n + 1)[1:])
    return u_from + (u_to - u_from) * s


def stage_excitation(rate=STAGE_DEFAULTS["rate"], hysteresis_s=STAGE_DEFAULTS["hysteresis_s"],
                     mode_s=STAGE_DEFAULTS["mode_s"],
                     mode_amplitude=STAGE_DEFAULTS["mode_amplitude"],
                     mode_level=STAGE_DEFAULTS["mode_level"],
                     mode_f_min=STAGE_DEFAULTS["mode_f_min"], mode_f_max=None,
                     creep_s=STAGE_DEFAULTS["creep_s"], creep_level=STAGE_DEFAULTS["creep_level"],
                     u_max=DEFAULTS["u_max"], u_min=DEFAULTS["u_min"], f_min=DEFAULTS["f_min"],
                     f_max=DEFAULTS["f_max"], n_freq=DEFAULTS["n_freq"], slew_V_per_ms=None):
    """Identification voltage of the whole stage: hysteresis, mode and creep segments.

    Parameters
    ----------
    rate : float
        Sample rate, Hz.
    hysteresis_s : float
        Length of the decaying multi-sine (:func:`excitation`, with ``u_max``,
        ``u_min``, ``f_min``, ``f_max``, ``n_freq``), s.
    mode_s : float
        Length of the small-signal chirp, s (0: no mode segment).
    mode_amplitude, mode_level : float
        Its amplitude about the operating voltage ``mode_level``, V.
    mode_f_min, mode_f_max : float
        Its frequency range, Hz (``mode_f_max`` defaults to 0.9 times the
        Nyquist frequency ``rate / 2``).
    creep_s : float
        Total length of the held steps, s (0: no creep segment): half at
        ``creep_level`` (V), half at 0 V, each reached by a 1 ms half-cosine step.
    slew_V_per_ms : float, optional
        The amplifier's slew-rate limit, V/ms: the chirp's amplitude is lowered where
        its frequency asks for more (``a <= SLEW_MARGIN slew / (2 pi f)``), the steps
        are lengthened to ``pi |du| / (2 SLEW_MARGIN slew)``, and a voltage still
        faster than the limit (the multi-sine, a transition) is a PiezoloopError: a
        record of the commanded voltage is then what the piezo got. None: no limit.

    Returns
    -------
    t, u : ndarray
        Sample times (s) and voltages (V), from rest (``u[0] = 0``).
    segments : list of dict
        ``name``, ``start_s``, ``end_s``, ``informs`` (:data:`SEGMENT_INFORMS`).

    Notes
    -----
    Between segments ``u`` moves on a 0.2 s half-cosine. The chirp is
    ``mode_level + mode_amplitude sin(phi(t))`` with a logarithmic sweep
    ``phi_dot = 2 pi f_min (f_max/f_min)^(t/T)`` under a 5 % cosine taper at
    both ends; it crosses every resonance below ``mode_f_max`` slowly enough
    to ring it up, at an amplitude small enough that the hysteresis stays
    near one branch slope.
    """
    rate = real("rate", rate, minimum=0.0, strict=True)
    hysteresis_s, mode_s, creep_s = (real(n, v, minimum=0.0) for n, v in (
        ("hysteresis_s", hysteresis_s), ("mode_s", mode_s), ("creep_s", creep_s)))
    mode_amplitude = real("mode_amplitude", mode_amplitude, minimum=0.0, strict=True)
    mode_level = real("mode_level", mode_level)
    creep_level = real("creep_level", creep_level)
    mode_f_min = real("mode_f_min", mode_f_min, minimum=0.0, strict=True)
    nyquist = 0.5 * rate
    mode_f_max = 0.9 * nyquist if mode_f_max is None else real("mode_f_max", mode_f_max,
                                                                minimum=0.0, strict=True)
    if mode_s > 0 and not mode_f_min < mode_f_max <= nyquist:
        raise PiezoloopError(f"the mode chirp needs mode_f_min < mode_f_max <= the Nyquist "
                             f"frequency {nyquist:g} Hz, got {mode_f_min:g} and {mode_f_max:g} Hz")
    if hysteresis_s <= 0:
        raise PiezoloopError("hysteresis_s must be > 0: every stage fit starts from the "
                             "hysteresis segment")
    dt = 1.0 / rate
    slew = None if slew_V_per_ms is None else 1e3 * real("slew_V_per_ms", slew_V_per_ms,
                                                             minimum=0.0, strict=True)
    _, u = excitation(duration=hysteresis_s, rate=rate, u_max=u_max, u_min=u_min,
                      f_min=f_min, f_max=f_max, n_freq=n_freq)
    parts = [u]
    segments = [dict(name="hysteresis", start_s=0.0, end_s=(u.size - 1) * dt,
                     informs=SEGMENT_INFORMS["hysteresis"])]
    n_ramp = max(1, int(round(_TRANSITION_S * rate)))
    last = float(u[-1])
    count = u.size
    if mode_s > 0:
        parts.append(_ramp(last, mode_level, n_ramp))
        count += n_ramp
        n = int(round(mode_s * rate))
        tt = np.arange(1, n + 1) * dt
        k = math.log(mode_f_max / mode_f_min) / mode_s
        phase = 2.0 * math.pi * mode_f_min * (np.exp(k * tt) - 1.0) / k
        taper = np.ones(n)
        m = max(1, int(0.05 * n))
        taper[:m] = 0.5 - 0.5 * np.cos(np.linspace(0.0, math.pi, m))
        taper[-m:] = taper[:m][::-1]
        amplitude = np.full(n, mode_amplitude)
        if slew is not None:
            # the instantaneous frequency f_min e^{k t} asks 2 pi f a of the slew rate
            f_inst = mode_f_min * np.exp(k * tt)
            amplitude = np.minimum(amplitude, SLEW_MARGIN * slew / (2.0 * math.pi * f_inst))
        chirp = mode_level + amplitude * taper * np.sin(phase)
        segments.append(dict(name="modes", start_s=count * dt, end_s=(count + n - 1) * dt,
                             informs=SEGMENT_INFORMS["modes"]))
        parts.append(chirp)
        count += n
        last = float(chirp[-1])
    if creep_s > 0:
        n = int(round(0.5 * creep_s * rate))
        # each step a 1 ms half-cosine, not one sample: within a sample the model takes
        # v = d_p u - h as linear, and h bends across a jump of the whole range
        m = max(1, min(int(round(_STEP_S * rate)), n // 2))
        if slew is not None:
            # a half-cosine over T rises at most pi |du| / (2 T)
            rise = math.pi * max(abs(creep_level - last), abs(creep_level)) / (
                2.0 * SLEW_MARGIN * slew)
            m = max(m, min(int(math.ceil(rise * rate)), n // 2))
        parts += [_ramp(last, creep_level, m), np.full(n - m, creep_level),
                  _ramp(creep_level, 0.0, m), np.zeros(n - m)]
        segments.append(dict(name="creep", start_s=count * dt, end_s=(count + 2 * n - 1) * dt,
                             informs=SEGMENT_INFORMS["creep"]))
        count += 2 * n
    u = np.concatenate(parts)
    t = np.arange(u.size) * dt
    if slew is not None:
        rate_of = np.abs(np.diff(u)) / dt
        k = int(np.argmax(rate_of))
        if rate_of[k] > slew * (1.0 + 1e-9):
            where = next((g["name"] for g in segments
                          if g["start_s"] - dt <= t[k] <= g["end_s"]), "a transition")
            raise PiezoloopError(
                f"the {where} segment moves at {1e-3 * rate_of[k]:.4g} V/ms at t = {t[k]:.4g} s, "
                f"faster than the amplifier's slew limit {slew_V_per_ms:g} V/ms: lower its "
                "voltage (u_max) or its frequencies (f_max)")
    return t, u, segments
