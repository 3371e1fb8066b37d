"""Sampled-data (digital) control: sensor, amplifier, stage extensions, the digital law.

The corrected law of ``docs/corrected-law.md`` run as a discrete-time
controller at ``sample_time`` Ts, with ``delay_samples`` of computation
delay, an ADC (:class:`Sensor`), a DAC and amplifier (:class:`Amplifier`),
structural modes and creep on the stage, and a :class:`LawController` that runs
the same compiled step (``controller_step_kernel``) in the user's own loop.
The design and the default digital gains are derived in ``docs/digital.md``.

This module holds the blocks of the sampled-data loop and imports none of the modules
above it (``analysis``, ``baselines``, ``sampled``, ``api``); the loop itself, every
controller kind through one driver, is :mod:`piezoloop.sampled`.

Plant (Flores & Rakotondrabe 2021, eq. (1)) with the extensions::

    dh/du = A_bw - B_bw sgn(du) h - G_bw |h|     (1a), exact across each ZOH jump
    x_dot = A x + B v + delta_x,  v = d_p u - h  (1b), exact ZOH between jumps
    c_i_dot = (g_i v - c_i) / T_i                creep: a first-order-sum branch
    w = x + sum_i c_i
    p_j_ddot = w_j^2 (in_j - p_j) - 2 zeta_j w_j p_j_dot,  in_1 = w, in_{j+1} = p_j
    y = p_last (the true position)              structural modes in series

Units: µm, V, s (``slew_V_per_ms`` in V/ms as named).

The continuous-time defaults (the paper's gains, :class:`~piezoloop.Gains`)
are unchanged; :data:`DIGITAL_GAINS` apply when ``sample_time > 0``.

References
----------
M. Rakotondrabe, C. Clevy, P. Lutz, "Complete open loop control of
hysteretic, creeped, and oscillating piezoelectric cantilevers", IEEE Trans.
Autom. Sci. Eng. 7(3), 2010 (creep as a linear operator beside the
hysteresis). D. Croft, G. Shed, S. Devasia, "Creep, hysteresis, and
vibration compensation for piezoactuators: atomic force microscopy
application", ASME J. Dyn. Syst. Meas. Control 123, 2001 (linear creep
model as a sum of first-order terms).
"""

import functools
import math
import numbers
from typing import NamedTuple
from dataclasses import dataclass
from collections.abc import Mapping
from itertools import product

import numpy as np

from . import _digital_kernels as DK
from . import _kernels as K
from . import models as M
from .laws.published_as_coded import printed_kappa_1
from .params import (
    DISTURBANCES, Disturbance, Gains, InitialConditions, PiezoloopError, PlantParams, Reference,
    _finite, check_law_divisors, integer, plant_from_set, real, to_pack, validate_gains,
    validate_plant,
)

DIGITAL_GAINS = Gains(kappa_1=1500.0, kappa_I=562500.0, lambda_=300.0, theta=300.0)
PREVIEW_GAINS = DIGITAL_GAINS
"""Default gains of ``corrected-preview`` (docs/digital.md section 8)."""
NOTCH_GAINS = Gains(kappa_1=3000.0, kappa_I=2250000.0, lambda_=350.0, theta=300.0)
"""Default gains of ``corrected-notch``: the largest crossover (56 Hz) with Ms <= 1.35 at
the nominal plant (1.21) and at the highest-slope ±20 % corner of set 1 (1.35), realistic
condition (the baselines' rule; docs/digital.md section 8, ``benchmarks/preview_design.py``)."""
NOTCH_GAINS_BY_SET = {
    1: Gains(kappa_1=2000.0, kappa_I=1000000.0, lambda_=600.0, theta=200.0,
             internal_model_rate=20.0, dob_hz=70.0, observer_mid_y=1.0, pre_reverse=0.15),
    2: Gains(kappa_1=2000.0, kappa_I=1000000.0, lambda_=80.0, theta=300.0,
             internal_model_rate=0.0, dob_hz=10.0, observer_mid_y=1.0, pre_reverse=0.15),
    3: Gains(kappa_1=3000.0, kappa_I=2250000.0, lambda_=600.0, theta=100.0,
             internal_model_rate=20.0, dob_hz=100.0, observer_mid_y=1.0, dac_shaping=1.0),
}
"""``corrected-notch`` gains of the benchmark for each Table I set (the baselines are tuned
per set too), with the internal model of the reference's lines (3i), by the baselines'
written rule (``tuning.notch_rule``, docs/baselines.md section 2): the largest crossover
with Ms <= 1.35 at the nominal slope and at the highest ±20 % corner slope ``r_hi`` of
``baselines.slope_ratios`` (the ratio of a corner's branch slope to the model's along the
model's loop, over the 32 corners: 1.55, 6.02, 1.22 for sets 1-3, the figure feedforward-pi
is tuned with), the realistic linear elements with creep, the internal model's lines at
5, 10, 15, 20 Hz and the 50 Hz line each checked, over a grid of the outer pole p
(kappa_1 = 2 p, kappa_I = p^2), lambda, theta and the internal model's rate g
(``python benchmarks/internal_model_design.py --set N [--scan]``; docs/digital.md
section 10): set 1 59.0 Hz, Ms 1.21 / 1.35; set 2 12.5 Hz, 1.05 / 1.35 (no internal model:
every rate g > 0 tried lowers the crossover, 9-10 Hz); set 3 77.0 Hz, 1.27 / 1.34.
Before issue 20 step 4 the rule checked one corner (d_p +20 %, A_bw -20 %, B_bw +20 %,
G_bw +20 %) at the operating point, slope ratio 1.30 / 1.49 / 1.22: set 1 had g = 4
(57.7 Hz), set 2 p 1500, lambda 300, theta 200, g 2 (49.3 Hz; Ms 3.49 at set 2's r_hi).
The kernel's step (2h) (the law's model at its own voltage, docs/digital.md section 13)
left every set's figures within 0.002 and the choice the same; a slope floor ``b_min`` above
set 2's smallest model slope, scanned too, lowers ``r_hi`` but not the crossover where
the loop is slowest (``crossover_low_hz``), and is not chosen. The disturbance observer's
bandwidth ``dob_hz`` (step (1d), docs/digital.md section 15) is the same rule's choice with
these gains (``tuning.dob_rule``: the largest crossover of the bandwidths on its grid that
pass): set 1 60 Hz (crossover 65.9 Hz, Ms 1.19 / 1.33), set 2 10 Hz (13.2 Hz, 1.04 / 1.26),
set 3 100 Hz (87.0 Hz, 1.27 / 1.34). With the observer in the loop the rule then chose the
whole design again, jointly (``tuning.notch_design`` on ``tuning.NOTCH_GRID``, a local
search from those; ``python benchmarks/dob_design.py --joint``; docs/digital.md section
15.1): set 2's, p 1000, lambda 80, theta 300, 10 Hz (21.2 Hz, Ms 1.06 / 1.35); sets 1 and
3's there (p 1500, lambda 500, theta 100, g 10, 60 Hz; p 1750, 500, 300, 10, 60 Hz) sat at
the grid's top in lambda and g, and on the extended grid (section 15.2) the rule chose
these, interior in every knob: set 1 p 1000, lambda 600, theta 200, g 20, 70 Hz (95.9 Hz,
1.30 / 1.34), set 3 p 1500, lambda 600, theta 100, g 20, 100 Hz (111.2 Hz, 1.27 / 1.35);
none passes without the observer. The kind's own default :data:`NOTCH_GAINS` keeps it off.
Every set holds the observer's measurement at the sample's mean (``observer_mid_y``, step
(1y), docs/digital.md section 16: it removes a half-sample lag of the observer's
discretisation, so it is on for all three alike): the rule passes it (set 1 95.9 Hz, Ms
1.29 / 1.33; set 2 21.2 Hz, 1.06 / 1.35; set 3 111.2 Hz, 1.27 / 1.35) and ``notch_design``
from these gains with it finds no faster neighbour on any set.
Sets 1 and 2 pre-reverse after a move the law did not follow (``pre_reverse`` 0.15, step
(3v), docs/digital.md section 19): the rule's figures are the same to the last digit with
it (``python benchmarks/slew_rule.py pre_reverse=0.15``), and of the rows it moves six
fall (the step rows lost on the ramp) and none rises. Set 3 requantises its command
with the DAC's error fed back (``dac_shaping``, step (4q), docs/digital.md section 18): there
one DAC code is 0.044 µm of position (d_p 10 µm/V) and its one-code steps ringing the 1 kHz
mode were 75-87 % of the slow rows' error; the rule's linear loop has no DAC and does not see
it (Ms the same), so the gains stay the rule's."""
"""Default gains of the digital law (``sample_time > 0``); derivation in docs/digital.md.

The continuous-time mode keeps the paper's gains (:class:`~piezoloop.Gains`)."""

SUBSTEPS = 10
"""Substeps per sample where the plant is not exactly ZOH (delta_h, amplifier bandwidth)."""

LIMIT_CYCLE_HZ = 200.0
"""Spectral lines of the error above this frequency count as oscillation."""
LIMIT_CYCLE_UM = 2e-3
"""Amplitude (µm) of such a line above which a run is reported as oscillating."""
LIMIT_CYCLE_MIN_SAMPLES = 16
"""Fewest samples in the metric window for :func:`limit_cycle` to measure anything;
below it the limit-cycle metrics (and ``oscillating``) are None."""

MIN_SAMPLES = 2
"""Fewest samples of a sampled-data run: the one at t = 0 and at least one after it."""
MAX_DELAY_SAMPLES = 10_000
"""Largest ``delay_samples``: the delay line is shifted every sample (in the controller
and in the plant), so its cost per sample grows with it; 1 s at 10 kHz is far beyond
any computation delay."""
FAST_DYNAMICS_FACTOR = 100.0
"""A mode (or sensor filter) above this many times the sampling frequency is refused:
its exact ZOH matrices lose the stage's DC gain in float64 (1e-8 relative at 100 fs,
7e-6 at 1e3 fs, 3 % at 1e15 Hz for Ts = 1e-4 s), and within one sample it passes the
signal unchanged, so leaving it out is the exact model."""

controller_step_kernel = DK.controller_step
"""The compiled step ``u = controller_step_kernel(cs, cp, y, u_applied)``.

Call it from your own ``numba.njit`` loop with ``cs = ctrl.state`` and
``cp = ctrl.pack`` of a :class:`LawController`; ``u_applied = nan`` uses the
controller's amplifier model. The sampled-data simulation runs this function."""


def controller_step_cfunc():
    """The digital law's step as a C function (numba ``cfunc``), for C or ctypes loops.

    Returns
    -------
    numba.core.ccallback.CFunc
        ``double step(double *cs, int n_cs, double *cp, int n_cp, double y, double u_applied)``
        with ``cs``, ``cp`` the arrays ``LawController.state``, ``LawController.pack``
        (and their lengths); ``.address`` is the function pointer, ``.ctypes``
        a ctypes callable. It runs :data:`controller_step_kernel`'s code.

    Notes
    -----
    Compiled on each call of this function (a few seconds); keep the result.
    The lengths are checked before anything is read or written: arrays shorter
    than the controller needs (``n_cp < N_CP_FIXED + 1``, or ``n_cs`` below the
    fixed slots and the delay line of ``cp``) return NaN and change nothing, a
    wrong call to catch once at start-up. Every valid call returns a finite
    voltage (faults hold the last command, see :meth:`LawController.step`).
    """
    from numba import carray, cfunc, types

    sig = types.double(types.CPointer(types.double), types.intc, types.CPointer(types.double),
                       types.intc, types.double, types.double)
    n_cp_min, n_cs_fixed, delay_slot = DK.N_CP_FIXED + 1, DK.N_CS_FIXED, DK.CP_DELAY

    @cfunc(sig, nogil=True)
    def step(cs_ptr, n_cs, cp_ptr, n_cp, y, u_applied):
        if n_cp < n_cp_min or n_cs < n_cs_fixed:
            return math.nan
        cp = carray(cp_ptr, n_cp)
        if n_cs < n_cs_fixed + int(cp[delay_slot]):
            return math.nan
        return DK._controller_step(carray(cs_ptr, n_cs), cp, y, u_applied)

    return step


# ======================================================================================
# blocks
# ======================================================================================

def _optional_positive(owner, name, value):
    if value is None:
        return None
    value = _finite(f"{owner} {name}", value)
    if value <= 0.0:
        raise PiezoloopError(f"{owner} {name} must be > 0, got {value}")
    return value


def _bits(owner, bits):
    if bits is None:
        return None
    if isinstance(bits, bool) or int(bits) != bits or not 1 <= int(bits) <= 32:
        raise PiezoloopError(f"{owner} bits must be an integer 1-32, got {bits!r}")
    return int(bits)


@dataclass(frozen=True)
class Sensor:
    """Position sensor and ADC.

    Parameters
    ----------
    noise_um : float
        RMS of white Gaussian noise added per sample, µm.
    bits : int, optional
        ADC resolution over ``range_um``; None: no quantisation.
    range_um : (float, float), optional
        ADC range (lo, hi), µm: readings are clipped to it. Needed with ``bits``.
    bandwidth_hz : float, optional
        First-order anti-alias filter on the position before sampling, Hz.
    seed : int
        Seed of ``numpy.random.default_rng`` for the noise (an integer >= 0).

    Notes
    -----
    Reading ``y_m = lo + q round((y + n - lo) / q)`` clipped to the codes
    ``0 ... 2^bits - 1``, ``q = (hi - lo) / 2^bits``, ``n ~ N(0, noise_um^2)``.
    """

    noise_um: float = 0.0
    bits: int | None = None
    range_um: tuple | None = None
    bandwidth_hz: float | None = None
    seed: int = 0

    def __post_init__(self):
        noise = _finite("Sensor noise_um", self.noise_um)
        if noise < 0:
            raise PiezoloopError(f"Sensor noise_um must be >= 0, got {noise}")
        object.__setattr__(self, "noise_um", noise)
        object.__setattr__(self, "bits", _bits("Sensor", self.bits))
        if self.range_um is not None:
            r = self.range_um
            if isinstance(r, (str, bytes)) or not hasattr(r, "__len__") or len(r) != 2:
                raise PiezoloopError(f"Sensor range_um must be two numbers (lo, hi) in µm, "
                                     f"got {r!r}")
            lo, hi = (_finite("Sensor range_um", v) for v in r)
            if not lo < hi:
                raise PiezoloopError(f"Sensor range_um must be (lo, hi) with lo < hi, "
                                     f"got {self.range_um!r}")
            object.__setattr__(self, "range_um", (lo, hi))
        elif self.bits is not None:
            raise PiezoloopError("Sensor bits need range_um=(lo, hi)")
        object.__setattr__(self, "bandwidth_hz",
                           _optional_positive("Sensor", "bandwidth_hz", self.bandwidth_hz))
        # numpy.random.default_rng takes integers >= 0 only
        object.__setattr__(self, "seed", integer("Sensor seed", self.seed, minimum=0))

    @property
    def quantum_um(self):
        """ADC step, µm (0 without quantisation)."""
        if self.bits is None:
            return 0.0
        lo, hi = self.range_um
        return (hi - lo) / 2.0 ** self.bits

    def pack(self):
        lo, hi = self.range_um if self.range_um is not None else (-math.inf, math.inf)
        return np.array([lo, hi, self.quantum_um])

    def noise(self, n):
        """The noise sequence of ``n`` samples, µm (a function of the seed only)."""
        if self.noise_um == 0.0:
            return np.zeros(n)
        return _standard_normal(self.seed, int(n)) * self.noise_um

    def read(self, y, noise=0.0):
        """ADC reading of positions ``y`` (µm) with ``noise`` (µm), NumPy (for checks)."""
        lo, hi, q = self.pack()
        return np.vectorize(DK.quantise.py_func)(np.asarray(y, float) + noise, lo, hi, q)


@functools.lru_cache(maxsize=8)
def _standard_normal(seed, n):
    """The seeded standard normal sequence of :meth:`Sensor.noise`, read-only; memoised:
    the benchmark's 32 corners of a row draw the same 10^4-10^5 numbers (1 ms a run)."""
    z = np.random.default_rng(seed).standard_normal(n)
    z.setflags(write=False)
    return z


@dataclass(frozen=True)
class Amplifier:
    """DAC and voltage amplifier.

    Parameters
    ----------
    u_min, u_max : float
        Output limits, V (bipolar, e.g. -150/150, or unipolar, 0/150).
    slew_V_per_ms : float, optional
        Slew-rate limit, V/ms; None: unlimited.
    bits : int, optional
        DAC resolution over [u_min, u_max]; None: no quantisation.
    bandwidth_hz : float, optional
        First-order bandwidth, Hz; None: the output is the ZOH staircase.

    Notes
    -----
    Per sample the command is quantised to ``u_min + n q``, ``q = (u_max -
    u_min) / 2^bits`` (codes ``0 ... 2^bits - 1``) and clipped. Without a
    bandwidth the output is a staircase whose steps are at most
    ``slew Ts``; with one, the output follows ``u_a_dot = clip(w_c (level -
    u_a), -slew, slew)``, ``w_c = 2 pi bandwidth_hz`` (solved exactly).
    """

    u_min: float = -math.inf
    u_max: float = math.inf
    slew_V_per_ms: float | None = None
    bits: int | None = None
    bandwidth_hz: float | None = None

    def __post_init__(self):
        lo = real("Amplifier u_min", self.u_min, finite=False)
        hi = real("Amplifier u_max", self.u_max, finite=False)
        if not lo < hi:
            raise PiezoloopError(f"Amplifier needs u_min < u_max, got {self.u_min!r}, "
                                 f"{self.u_max!r}")
        object.__setattr__(self, "u_min", lo)
        object.__setattr__(self, "u_max", hi)
        object.__setattr__(self, "bits", _bits("Amplifier", self.bits))
        if self.bits is not None and not (math.isfinite(lo) and math.isfinite(hi)):
            raise PiezoloopError("Amplifier bits need finite u_min and u_max")
        object.__setattr__(self, "slew_V_per_ms",
                           _optional_positive("Amplifier", "slew_V_per_ms", self.slew_V_per_ms))
        object.__setattr__(self, "bandwidth_hz",
                           _optional_positive("Amplifier", "bandwidth_hz", self.bandwidth_hz))

    @property
    def quantum_V(self):
        """DAC step, V (0 without quantisation)."""
        return 0.0 if self.bits is None else (self.u_max - self.u_min) / 2.0 ** self.bits

    @property
    def slew_V_per_s(self):
        return math.inf if self.slew_V_per_ms is None else 1e3 * self.slew_V_per_ms

    def pack(self):
        wc = 0.0 if self.bandwidth_hz is None else 2.0 * math.pi * self.bandwidth_hz
        return np.array([self.u_min, self.u_max, self.slew_V_per_s, self.quantum_V, wc])


IDEAL_AMPLIFIER = Amplifier()
IDEAL_SENSOR = Sensor()


class Mode(NamedTuple):
    """A structural mode of the stage: natural frequency ``f_hz`` (Hz) and damping ratio
    ``zeta``; unit DC gain, in series with (1b). A ``(f_hz, zeta)`` pair is accepted
    wherever a Mode is."""

    f_hz: float
    zeta: float


class Creep(NamedTuple):
    """A creep term of the stage: ``gain`` (of the DC output, dimensionless) and
    ``time_constant_s`` (s) of a first-order lag in parallel with the direct path. A
    ``(gain, time_constant_s)`` pair is accepted wherever a Creep is."""

    gain: float
    time_constant_s: float


def _modes(modes):
    """The modes as :class:`Mode` records, validated (PiezoloopError naming the entry)."""
    out = []
    for m in modes or ():
        try:
            f, zeta = m
        except (TypeError, ValueError):
            raise PiezoloopError(f"modes entries must be (f_hz, zeta), got {m!r}") from None
        f = _finite("mode f_hz", f)
        zeta = _finite("mode zeta", zeta)
        if f <= 0 or zeta <= 0:
            raise PiezoloopError(f"modes need f_hz > 0 and zeta > 0, got {m!r}")
        out.append(Mode(f, zeta))
    return tuple(out)


def _creep(creep):
    """The creep terms as :class:`Creep` records, validated (PiezoloopError naming the entry)."""
    out = []
    for c in creep or ():
        try:
            g, T = c
        except (TypeError, ValueError):
            raise PiezoloopError(f"creep entries must be (gain, time_constant_s), "
                                 f"got {c!r}") from None
        g = _finite("creep gain", g)
        T = _finite("creep time_constant_s", T)
        if T <= 0:
            raise PiezoloopError(f"creep time_constant_s must be > 0, got {T}")
        out.append(Creep(g, T))
    return tuple(out)


def linear_plant(tau, modes=(), creep=(), sensor_bandwidth_hz=None):
    """The linear part of the stage as a python-control state-space system.

    Parameters
    ----------
    tau : float
        Time constant of (1b), s.
    modes : sequence of (f_hz, zeta)
        Unit-DC-gain second-order modes in series at the output.
    creep : sequence of (gain, time_constant_s)
        First-order creep branches in parallel with (1b), driven by v.
    sensor_bandwidth_hz : float, optional
        First-order sensor filter.

    Returns
    -------
    control.StateSpace
        Inputs (v µm, delta_x µm/s), outputs (true position, sensed position) µm;
        states [x, c_1 ... c_m, p_1, p_1_dot, ..., filter].

    Notes
    -----
    ``y(s) / v(s) = [B / (s - A) + sum_i g_i / (T_i s + 1)] prod_j w_j^2 / (s^2 + 2 zeta_j w_j s + w_j^2)``:
    after a step of v the creep branches add ``g_i (1 - exp(-t / T_i))`` of it
    (the first-order-sum creep model of Croft et al. 2001, a linear operator
    beside the hysteresis as in Rakotondrabe et al. 2010).
    """
    import control

    Am, Bm, C = _linear_matrices(float(tau), _hashable(modes), _hashable(creep),
                                 float(sensor_bandwidth_hz) if sensor_bandwidth_hz else None)
    return control.ss(Am.copy(), Bm.copy(), C.copy(), np.zeros((2, 2)))


def _hashable(pairs):
    return tuple(tuple(float(x) for x in p) for p in pairs)


@functools.lru_cache(maxsize=256)
def _linear_matrices(tau, modes, creep, sensor_bandwidth_hz):
    """(A, B, C) of :func:`linear_plant`, read-only; memoised: :func:`plant_record` needs
    only the matrices, and building a python-control system for every run cost 6 ms of
    each of the benchmark's runs (about as much as a short run's kernel)."""
    A_st, B_st = -1.0 / tau, 1.0 / tau
    n = 1 + len(creep) + 2 * len(modes) + (1 if sensor_bandwidth_hz else 0)
    Am = np.zeros((n, n))
    Bm = np.zeros((n, 2))
    Am[0, 0], Bm[0, 0], Bm[0, 1] = A_st, B_st, 1.0
    out = np.zeros(n)
    out[0] = 1.0
    for i, (g, T) in enumerate(creep):
        j = 1 + i
        Am[j, j] = -1.0 / T
        Bm[j, 0] = g / T
        out[j] = 1.0
    base = 1 + len(creep)
    for i, (f, zeta) in enumerate(modes):
        w = 2.0 * math.pi * f
        p = base + 2 * i
        Am[p, p + 1] = 1.0
        Am[p + 1, :] += w * w * out
        Am[p + 1, p] -= w * w
        Am[p + 1, p + 1] = -2.0 * zeta * w
        out = np.zeros(n)
        out[p] = 1.0
    C = np.vstack([out, out])
    if sensor_bandwidth_hz:
        wf = 2.0 * math.pi * sensor_bandwidth_hz
        Am[n - 1, :] += wf * out
        Am[n - 1, n - 1] -= wf
        C[1] = 0.0
        C[1, n - 1] = 1.0
    for M_ in (Am, Bm, C):
        M_.setflags(write=False)
    return Am, Bm, C


def zoh(sys, dt):
    """(Phi, Gam): ZOH discretisation of ``sys`` over ``dt`` (python-control ``c2d``).

    Memoised on the matrices' bytes and ``dt``: the result is a pure function
    of them, and ``expm`` of a small matrix costs milliseconds when the BLAS
    spins up its threads on a loaded machine (45 µs on one thread).
    """
    A, B = np.ascontiguousarray(sys.A, dtype=float), np.ascontiguousarray(sys.B, dtype=float)
    Phi, Gam = _zoh_cached(A.tobytes(), B.tobytes(), A.shape[0], B.shape[1], float(dt))
    return Phi.copy(), Gam.copy()


@functools.lru_cache(maxsize=256)
def _zoh_cached(a_bytes, b_bytes, n, m, dt):
    import control

    A = np.frombuffer(a_bytes).reshape(n, n)
    B = np.frombuffer(b_bytes).reshape(n, m)
    d = control.c2d(control.ss(A, B, np.eye(n), np.zeros((n, m))), dt, method="zoh")
    return np.ascontiguousarray(d.A), np.ascontiguousarray(d.B)


def _signal_pack(reference):
    if reference is None:
        reference = Reference()
    if hasattr(reference, "kernel_pack"):
        return np.asarray(reference.kernel_pack(), dtype=float)
    if isinstance(reference, Reference):
        for name, value in zip(reference._fields, reference):
            _finite(f"reference {name}", value)
        return np.array([DK.SIG_SINES, reference.offset, 1.0, reference.amplitude,
                         2.0 * math.pi * reference.frequency, reference.phase])
    raise PiezoloopError(f"reference must be a Reference or a signal, got {reference!r}")


INTERNAL_MODEL_MAX_HZ = 20.0
"""Highest line of the internal model (3i), Hz: half the lowest crossover of the
``corrected-notch`` tunings with the model (59 and 77 Hz, :data:`NOTCH_GAINS_BY_SET`; set 2's,
12.5 Hz, has none), where the law's
reference-to-position response keeps the phase under 90 degrees that the internal model's
convergence needs (docs/digital.md section 10; lines above it are left out)."""


PRE_REVERSE_MIN_ERROR = 0.05
"""(3v) The pre-reversal (``Gains.pre_reverse``) follows only a move whose largest measured
error exceeds this fraction of the move: after a move the law followed (the realistic
steps, 0.05 µm on 80 µm) an overshoot would be all cost (docs/digital.md section 19)."""


INTERNAL_MODEL_FUNDAMENTAL_MAX_HZ = 60.0
"""A one-sine or periodic reference's fundamental above :data:`INTERNAL_MODEL_MAX_HZ` is still
a line of the internal model up to this frequency, alone (its harmonics are not): one line
at 50 Hz keeps the rule's Ms (set 1, g = 4: 1.33 at the highest-slope corner) where the
harmonics of 10 Hz up to 60 Hz do not (1.36; docs/digital.md section 10)."""
INTERNAL_MODEL_MIN_HZ = 5.0
"""Lowest line of the internal model (3i), and the lowest fundamental whose harmonics it
takes, Hz. Below it the law's loop gain (above 10 at 5 Hz) already holds the model error
under the sensor noise, and closely spaced lines (a 0.1 Hz sine's harmonics 0.1 Hz apart,
within the resonances' width g) couple into slow modes of their own: with a 0.1 Hz sine's
harmonics 5.0-5.7 Hz the realistic max error grew from 7.5 to 8.6 nm at g = 10 1/s, with a
1 Hz sine's harmonics 1-8 Hz from 6.0 to 7.9 nm (docs/digital.md section 10)."""


INTERNAL_MODEL_LOW_ODD = 3
"""A fundamental below :data:`INTERNAL_MODEL_ODD_FROM_HZ` given as ``internal_model_hz``, or
a triangle's (a periodic piecewise polynomial's), gives its first three odd harmonics from
:data:`INTERNAL_MODEL_MIN_HZ` on (a 0.5 Hz triangle: 5.5, 6.5, 7.5 Hz); a sine's gives none.
(Until docs/digital.md section 18 this held from 1 Hz too: a 1 Hz triangle had 5, 7, 9 Hz.) The
triangle and the hysteresis loop are half-wave symmetric (their even harmonics vanish), so
the odd ones are the error's, 2 f0 apart. Three by the rule (``tuning.notch_rule``, set 1
with g = 5: Ms 1.340 at the highest corner slope; five lines, 5-13 Hz: 1.356, over):
the 1 Hz triangle on set 3's corners 0.209 -> 0.104 µm, set 1's 0.994 -> 0.631 µm
(docs/digital.md section 10)."""


INTERNAL_MODEL_ODD_FROM_HZ = 1.0
"""A triangle's (or a given) fundamental from this frequency up to
:data:`INTERNAL_MODEL_MIN_HZ` gives its first :data:`INTERNAL_MODEL_FUNDAMENTAL_ODD` odd
harmonics from the fundamental itself (a 1 Hz triangle: 1, 3, 5, 7 Hz), lines 2 f0 apart;
below it, :data:`INTERNAL_MODEL_LOW_ODD` from :data:`INTERNAL_MODEL_MIN_HZ` on. On a ±20 %
corner the 1 Hz triangle's error sits at its fundamental (set 3's worst corner: 0.130 of
its 0.143 µm), which lines from 5 Hz left to the loop gain (docs/digital.md section 18)."""
INTERNAL_MODEL_FUNDAMENTAL_ODD = 4
"""Odd harmonics of a fundamental in [:data:`INTERNAL_MODEL_ODD_FROM_HZ`,
:data:`INTERNAL_MODEL_MIN_HZ`): four by the rule (``tuning.notch_rule``, the 1 Hz line set:
1, 3, 5, 7 Hz pass on sets 1 and 3, Ms 1.331 / 1.346 at r_hi; five, to 9 Hz, fail on set 1,
1.398; docs/digital.md section 18)."""


def internal_model_lines(ref, f0_hz=0.0, f_max_hz=None, f_min_hz=None):
    """The internal model's lines (rad/s, at most ``_digital_kernels.IM_MAX``) for the
    signal pack ``ref``: the harmonics ``k f0`` of ``f0_hz`` if given; else a one-sine
    reference's harmonics, a multi-sine's own lines, a periodic piecewise polynomial's
    (a triangle's) harmonics of its period; none for the others (steps). Lines outside
    ``[f_min_hz, f_max_hz]`` are left out, and a sine's fundamental below ``f_min_hz`` gives
    none (its harmonics would be closer than ``f_min_hz``); a given or a triangle's
    fundamental below ``f_min_hz`` gives its first :data:`INTERNAL_MODEL_FUNDAMENTAL_ODD` odd
    harmonics from itself if at least :data:`INTERNAL_MODEL_ODD_FROM_HZ`, else its first
    :data:`INTERNAL_MODEL_LOW_ODD` from ``f_min_hz`` on; a fundamental above
    ``f_max_hz`` and up to :data:`INTERNAL_MODEL_FUNDAMENTAL_MAX_HZ` is the one line. Defaults:
    :data:`INTERNAL_MODEL_MAX_HZ`, :data:`INTERNAL_MODEL_MIN_HZ`."""
    f_max_hz = INTERNAL_MODEL_MAX_HZ if f_max_hz is None else f_max_hz
    f_min_hz = INTERNAL_MODEL_MIN_HZ if f_min_hz is None else f_min_hz
    w_max = 2.0 * math.pi * f_max_hz
    w_min = 2.0 * math.pi * f_min_hz * (1.0 - 1e-12)
    low_odd = f0_hz > 0.0
    if f0_hz <= 0.0:
        if ref[0] == DK.SIG_SINES and int(ref[2]) > 1:
            lines = sorted(abs(float(ref[4 + 3 * i])) for i in range(int(ref[2])))
            return tuple(w for w in lines if w_min <= w <= w_max)[:DK.IM_MAX]
        if ref[0] == DK.SIG_SINES and int(ref[2]) == 1:
            f0_hz = abs(float(ref[4])) / (2.0 * math.pi)
        elif ref[0] == DK.SIG_PPOLY and ref[1] > 0.0:
            f0_hz = 1.0 / float(ref[1])
            low_odd = True
        else:
            return ()
    w0 = 2.0 * math.pi * f0_hz
    if not w0 >= w_min:
        if not (low_odd and w0 > 0.0):
            return ()
        if f0_hz >= INTERNAL_MODEL_ODD_FROM_HZ * (1.0 - 1e-12):
            odd = [k * w0 for k in range(1, 2 * INTERNAL_MODEL_FUNDAMENTAL_ODD, 2)]
        else:
            odd = [k * w0 for k in range(1, 10_000, 2)
                   if k * w0 >= w_min][:INTERNAL_MODEL_LOW_ODD]
        return tuple(w for w in odd if w <= w_max)
    if w_max < w0 <= 2.0 * math.pi * INTERNAL_MODEL_FUNDAMENTAL_MAX_HZ:
        return (w0,)
    return tuple(k * w0 for k in range(1, DK.IM_MAX + 1) if k * w0 <= w_max)


def _dither_band(model, g):
    """The band lo < |h_hat| < hi where the dither (C7) may act: the continuous loop's
    :func:`_kernels._dither_band` (one home), on the digital gains' amplitude."""
    return K._dither_band(model, g.dither_V, g.b_warn)


def observer_zoh(model, theta, Ts):
    """ZOH matrices (Phi, Gam) of the linear part of observer (4) with (u, y) held.

    ``[x_hat, h_hat]_dot = F [x_hat, h_hat] + G [u, y]`` with
    ``F = [[A - 2 theta, -B], [theta^2/B, 0]]``, ``G = [[B d_p, 2 theta], [0, -theta^2/B]]``.
    """
    import control

    A, B = model.A, model.B
    F = np.array([[A - 2.0 * theta, -B], [theta * theta / B, 0.0]])
    G = np.array([[B * model.d_p, 2.0 * theta], [0.0, -theta * theta / B]])
    return zoh(control.ss(F, G, np.eye(2), np.zeros((2, 2))), Ts)


BASELINE_KINDS = ("pi", "pi-notch", "feedforward", "feedforward-pi")
"""Digital controller kinds besides "corrected", in ``piezoloop.baselines``
(``simulate(sample_time=..., controller=kind)``, ``Controller(kind)``)."""

LAW_KINDS = ("corrected", "published", "published-as-coded", "corrected-preview",
             "corrected-notch")
"""The digital laws of :func:`controller_step_kernel` (``CP_LAW``): the corrected law, the
published one as printed (eq. (8), (21)), which diverges (docs/corrected-law.md), and the
published one as its authors coded it (``(A - kappa_1)`` in (8)), which runs the printed
law's step with ``-kappa_1`` (:mod:`piezoloop.laws.published_as_coded`)."""
PRINTED_LAW_KINDS = ("published", "published-as-coded")
"""The kinds that run the printed law's step (3p) of ``controller_step``."""
SAMPLED_ONLY_LAW_KINDS = ("corrected-preview", "corrected-notch")
"""Digital laws with no continuous-time form (docs/digital.md section 8):
``corrected-preview`` runs the corrected law at ``t + delay Ts`` on the state the model
predicts (step (2p) of ``controller_step``, a Smith predictor); ``corrected-notch`` also
passes the innovation ``y - x_hat`` through a notch at the first mode (step (1n), a
filtered Smith predictor)."""

LAW_OPTIONS = ("observer_input", "freeze_integral", "clamp_slew")
"""Switches of the digital law, for studies of what each safeguard buys (docs/digital.md)."""


NOTCH_ZETA_POLE = 0.5
"""Damping of the notch's poles: the notch's width (its zeros take the mode's damping)."""


def notch(f_hz, zeta_zero, sample_time, zeta_pole=NOTCH_ZETA_POLE):
    """Discrete notch ``(b0, b1, b2, a1, a2)`` at ``f_hz``.

    Parameters
    ----------
    f_hz : float
        Centre frequency, Hz (the mode's).
    zeta_zero : float
        Damping of the zeros: the mode's damping, so that the zeros cancel it.
    sample_time : float
        Ts, s.
    zeta_pole : float
        Damping of the poles (the width).

    Notes
    -----
    ``N(s) = (s^2 + 2 zeta_zero w s + w^2) / (s^2 + 2 zeta_pole w s + w^2)``,
    unit gain at DC and at high frequency, ``zeta_zero / zeta_pole`` at ``w``;
    discretised by the bilinear transform prewarped at ``w`` (python-control
    ``c2d(method="tustin", prewarp_frequency=w)``), so that the discrete
    notch sits exactly at ``f_hz``.
    """
    _finite("notch f_hz", f_hz)
    if not 0.0 < f_hz < 0.5 / sample_time:
        raise PiezoloopError(f"notch f_hz must be in (0, Nyquist = {0.5 / sample_time:g}) Hz, "
                             f"got {f_hz}")
    return _notch_cached(float(f_hz), float(zeta_zero), float(sample_time), float(zeta_pole))


@functools.lru_cache(maxsize=64)
def _notch_cached(f_hz, zeta_zero, sample_time, zeta_pole):
    # memoised: a pure function of four floats, returning floats; python-control's Tustin
    # transform costs 3 ms, and every baseline and corrected-notch run asks for it
    import control

    w = 2.0 * math.pi * f_hz
    N = control.tf([1.0, 2.0 * zeta_zero * w, w * w], [1.0, 2.0 * zeta_pole * w, w * w])
    Nd = control.c2d(N, sample_time, method="tustin", prewarp_frequency=w)
    num = np.atleast_1d(np.squeeze(Nd.num[0][0]))
    den = np.atleast_1d(np.squeeze(Nd.den[0][0]))
    num, den = num / den[0], den / den[0]
    return (float(num[0]), float(num[1]), float(num[2]), float(den[1]), float(den[2]))


_notch = notch   # controller_pack's argument ``notch`` (the mode) shadows the function


def notch_of(kind, modes=(), notch_hz=None, notch_zeta=0.02):
    """The (f_hz, zeta) the ``corrected-notch`` law notches: ``notch_hz`` (with
    ``notch_zeta``) if given, else the first of ``modes``; None for the other kinds."""
    if kind != "corrected-notch":
        if notch_hz is not None:
            raise PiezoloopError(f"notch_hz is an option of the corrected-notch law, not of "
                                 f"{kind!r}")
        return None
    if notch_hz is not None:
        return (real("notch_hz", notch_hz), real("notch_zeta", notch_zeta))
    modes = _modes(modes)
    return (modes[0][0], modes[0][1]) if modes else None


def controller_pack(model, gains, sample_time, delay_samples, amplifier, reference,
                    observer_input="applied", freeze_integral=True, clamp_slew=True,
                    law="corrected", measurement_range_um=None, notch=None):
    """The controller pack ``cp`` (``_digital_kernels.CP_*`` slots, then the reference).

    Parameters
    ----------
    model : PlantParams
    gains : Gains
    sample_time : float
        Ts, s.
    delay_samples : int
    amplifier : Amplifier or None
        The controller's model of the amplifier (None: ideal).
    reference : Reference or signal or None
    observer_input : {"applied", "command"}
        Drive the observer with the voltage applied (DAC-quantised, clipped,
        slew-limited; the default) or with the law's delayed command.
    freeze_integral : bool
        Freeze ``xi`` while ``u`` sits at an amplifier limit.
    clamp_slew : bool
        Clamp ``u_dot`` to the amplifier's slew rate.
    law : {"corrected", "published", "published-as-coded"}
        The law of the step: the corrected law, or the published eq. (8), (21)
        as printed (its gains ``k_1``, ``k_2``, ``kappa_1``; the observer the same),
        or as coded (the same step with ``-kappa_1`` in the pack).
    measurement_range_um : (float, float) or None
        Measurements outside ``[lo, hi]`` (µm), and every NaN or inf, are faults:
        the step holds its command (see ``_digital_kernels._controller_step``).
        None: :data:`MEASUREMENT_BOUND_UM` either side.
    notch : (f_hz, zeta) or None
        ``corrected-notch``: the mode the innovation's notch cancels
        (:func:`notch`, the baselines' discretisation).
    """
    if law not in LAW_KINDS:
        raise PiezoloopError(f"law must be one of {', '.join(LAW_KINDS)}, got {law!r}")
    if observer_input not in ("applied", "command"):
        raise PiezoloopError(f"observer_input must be 'applied' or 'command', "
                             f"got {observer_input!r}")
    Ts = float(sample_time)
    g = gains
    amp = amplifier or IDEAL_AMPLIFIER
    cp = np.zeros(DK.N_CP_FIXED)
    cp[DK.CP_D_P], cp[DK.CP_A_BW] = model.d_p, model.A_bw
    cp[DK.CP_B_BW], cp[DK.CP_G_BW] = model.B_bw, model.G_bw
    cp[DK.CP_A], cp[DK.CP_B] = model.A, model.B
    kappa_1 = printed_kappa_1(g.kappa_1) if law == "published-as-coded" else g.kappa_1
    cp[DK.CP_KAPPA_1], cp[DK.CP_KAPPA_I] = kappa_1, g.kappa_I
    cp[DK.CP_LAMBDA_D] = -math.expm1(-g.lambda_ * Ts) / Ts
    cp[DK.CP_THETA2_B] = g.theta * g.theta / model.B
    cp[DK.CP_B_MIN], cp[DK.CP_H_SAT] = g.b_min, g.h_sat
    cp[DK.CP_TS], cp[DK.CP_DELAY] = Ts, delay_samples
    cp[DK.CP_U_MIN], cp[DK.CP_U_MAX] = amp.u_min, amp.u_max
    cp[DK.CP_SLEW] = amp.slew_V_per_s if clamp_slew else math.inf
    cp[DK.CP_DAC_Q] = amp.quantum_V
    cp[DK.CP_DAC_INV_Q], cp[DK.CP_DAC_N_MAX] = DK.dac_model_constants(amp.u_min, amp.u_max,
                                                                      amp.quantum_V)
    cp[DK.CP_OBS_COMMAND] = float(observer_input == "command")
    cp[DK.CP_NO_FREEZE] = float(not freeze_integral)
    cp[DK.CP_STEP_CLAMP] = amp.slew_V_per_s * Ts
    Phi, Gam = observer_zoh(model, g.theta, Ts)
    cp[DK.CP_PHI:DK.CP_PHI + 4] = Phi.ravel()
    cp[DK.CP_GAM:DK.CP_GAM + 4] = Gam.ravel()
    cp[DK.CP_DITHER_AMP] = g.dither_V * g.dither_hz
    cp[DK.CP_DITHER_W] = g.dither_hz
    cp[DK.CP_DITHER_LO], cp[DK.CP_DITHER_HI] = _dither_band(model, g)
    cp[DK.CP_B_WARN] = g.b_warn
    cp[DK.CP_B_WARN_INV] = 1.0 / g.b_warn if g.b_warn > 0.0 else 0.0
    cp[DK.CP_LAW] = DK.LAW_PUBLISHED if law in PRINTED_LAW_KINDS else DK.LAW_CORRECTED
    cp[DK.CP_K_1], cp[DK.CP_K_2] = g.k_1, g.k_2
    cp[DK.CP_Y_MIN], cp[DK.CP_Y_MAX] = check_measurement_range(measurement_range_um)
    cp[DK.CP_PREVIEW] = float(law in SAMPLED_ONLY_LAW_KINDS)
    a = math.exp(model.A * Ts)
    cp[DK.CP_PRED_A], cp[DK.CP_PRED_B] = a, math.expm1(model.A * Ts) / model.A * model.B
    cp[DK.CP_PREVIEW_T] = delay_samples * Ts
    cp[DK.CP_MIDPOINT] = float(law in SAMPLED_ONLY_LAW_KINDS)
    cp[DK.CP_INV_TS] = 1.0 / Ts
    if law == "corrected-notch":
        if notch is None:
            raise PiezoloopError("the corrected-notch law needs the mode to notch: give "
                                 "modes=[(f_hz, zeta), ...] (the first is notched) or "
                                 "notch_hz=")
        cp[DK.CP_NOTCH] = 1.0
        cp[DK.CP_NB0:DK.CP_NA2 + 1] = _notch(notch[0], notch[1], Ts)
        # (1y) the observer's measurement held at the sample's mean (section 16)
        cp[DK.CP_OBS_MID_Y] = g.observer_mid_y
        if g.dac_shaping != 0.0 and amp.quantum_V > 0.0:
            # (4q) the DAC's error fed back through NTF(z) = 1 - 2 cos(w_m Ts) z^-1 + z^-2,
            #      zeros at the notched mode (section 18)
            cp[DK.CP_NS_ON] = 1.0
            cp[DK.CP_NS], cp[DK.CP_NS + 1] = DK.dac_shaping_taps(notch[0], Ts)
    if g.dob_hz > 0.0:
        # (1d) the disturbance observer: its first-order filter at w_d, the model's
        #      one-sample inverse 1 / b_Ts, and B / kappa_I (v_d - w through xi's slot)
        cp[DK.CP_DOB_A] = -math.expm1(-2.0 * math.pi * g.dob_hz * Ts)
        cp[DK.CP_DOB_IB] = 1.0 / cp[DK.CP_PRED_B]
        cp[DK.CP_DOB_XI] = model.B / g.kappa_I
    cp[DK.CP_FF] = float(g.two_dof != 0.0)      # (3f) the two-degree-of-freedom feedforward
    cp[DK.CP_GOV] = g.ref_slew                  # (3g) the feasible-reference governor
    cp[DK.CP_SLEW_HOLD] = g.slew_hold           # (4h) the hold after the slew clamp
    cp[DK.CP_PR] = g.pre_reverse                # (3v) the pre-reversal
    cp[DK.CP_PR_T] = 1e-3 * g.pre_reverse_ms
    cp[DK.CP_PR_EMIN] = PRE_REVERSE_MIN_ERROR
    ref = _signal_pack(reference)
    if g.internal_model_rate > 0.0:
        # (3i) the internal model of the reference's lines: z <- e^(i w Ts) (z + 2 g Ts e)
        lines = internal_model_lines(ref, g.internal_model_hz)
        cp[DK.CP_IM_N] = len(lines)
        cp[DK.CP_IM_G] = 2.0 * g.internal_model_rate * Ts
        for j, w in enumerate(lines):
            o = DK.CP_IM + 3 * j
            cp[o], cp[o + 1], cp[o + 2] = math.cos(w * Ts), math.sin(w * Ts), w
    if ref[0] == DK.SIG_SINES and ref[2] == 1.0:
        # (3r) one sine: its phase advanced by a rotation of w Ts a sample
        cp[DK.CP_ROT] = 1.0
        cp[DK.CP_ROT_C], cp[DK.CP_ROT_S] = math.cos(ref[4] * Ts), math.sin(ref[4] * Ts)
        t_p = cp[DK.CP_PREVIEW_T]
        cp[DK.CP_ROT_PC], cp[DK.CP_ROT_PS] = math.cos(ref[4] * t_p), math.sin(ref[4] * t_p)
    return np.concatenate([cp, ref])


MEASUREMENT_BOUND_UM = 1e6
"""Default ``measurement_range_um`` of a controller: ``(-1e6, 1e6)`` µm, the divergence
bound of the simulations. A finite but absurd sample (a glitching ADC's 1e300) beyond it
is a fault; within it, only the range you give (the sensor's) tells a glitch from a move."""


def check_measurement_range(measurement_range_um):
    """``(lo, hi)`` (µm) of the measurements a controller uses; None: +-MEASUREMENT_BOUND_UM.

    Raises
    ------
    PiezoloopError
        Not two numbers, NaN, or ``lo >= hi``.
    """
    if measurement_range_um is None:
        return -MEASUREMENT_BOUND_UM, MEASUREMENT_BOUND_UM
    try:
        lo, hi = (float(v) for v in measurement_range_um)
    except (TypeError, ValueError):
        raise PiezoloopError(f"measurement_range_um must be two numbers (lo, hi) in µm, "
                             f"got {measurement_range_um!r}") from None
    if not lo < hi:   # False for NaN too
        raise PiezoloopError(f"measurement_range_um must have lo < hi, got ({lo}, {hi})")
    return lo, hi


def as_measurement(name, value):
    """``value`` as a float for a controller step; PiezoloopError naming ``name`` otherwise.

    NaN and inf pass: the step treats them as faults. A string, a complex number or
    an array is refused here, before numba would try (and fail) to compile for it.
    """
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return float(value)
    raise PiezoloopError(f"{name} must be a real number, got {value!r}")


def controller_state(delay_samples, initial=None):
    """Initial controller state: observer and voltage from ``initial``, empty delay line."""
    ic = initial or InitialConditions()
    cs = np.zeros(DK.N_CS_FIXED + delay_samples)
    cs[DK.CS_X_HAT], cs[DK.CS_H_HAT], cs[DK.CS_U] = ic.x_hat, ic.h_hat, ic.u
    cs[DK.CS_FF_H] = ic.h_hat      # (3f): the feedforward's model starts where the observer does
    cs[DK.CS_U_APPLIED] = cs[DK.CS_U_NEXT] = ic.u
    cs[DK.CS_BUF:] = ic.u
    return cs


def _digital_gains(gains, gain_options, law="corrected"):
    """Validated gains: ``gains`` (Gains, a mapping of its fields, or None) over
    :data:`DIGITAL_GAINS`, then ``gain_options``; a mapping's absent fields keep
    the digital defaults, not the continuous ones. The published law's defaults
    are the paper's gains (``Gains()``): the digital ones are the corrected law's design."""
    base = (DIGITAL_GAINS if law == "corrected" else PREVIEW_GAINS
            if law == "corrected-preview" else NOTCH_GAINS if law == "corrected-notch"
            else Gains())
    if gains is None:
        gains = base
    elif isinstance(gains, Mapping):
        gains = to_pack("gains", {**base._asdict(), **gains}, Gains)
    else:
        gains = to_pack("gains", gains, Gains)
    return validate_gains(gains._replace(**gain_options), law)


def check_delay_samples(delay_samples):
    """``delay_samples`` as an int in ``0 ... MAX_DELAY_SAMPLES``; PiezoloopError otherwise
    (before the delay line, 16 bytes a sample of delay, is allocated)."""
    d = integer("delay_samples", delay_samples, minimum=0)
    if d > MAX_DELAY_SAMPLES:
        raise PiezoloopError(f"delay_samples = {d:,} is above the limit of "
                             f"{MAX_DELAY_SAMPLES:,}: the delay line ({16.0 * d / 2 ** 30:.3g} "
                             f"GiB here) is shifted every sample; a computation delay is a "
                             f"few samples")
    return d


def _check_sampling(sample_time, delay_samples):
    Ts = _finite("sample_time", sample_time)
    if Ts <= 0.0:
        raise PiezoloopError(f"sample_time must be > 0, got {Ts}")
    return Ts, check_delay_samples(delay_samples)


def check_sampled_run(t_end, sample_time, bound=1e6, metrics_from=2.0):
    """``(t_end, samples, bound, metrics_from)`` of a sampled-data run, checked before
    anything is allocated.

    Parameters
    ----------
    t_end : float
        Horizon, s: a whole number (>= 1) of samples.
    sample_time : float
        Ts, s (already checked, :func:`_check_sampling`).
    bound, metrics_from : float
        As :func:`piezoloop.sampled.simulate_sampled`; the continuous loop's checks
        (``guard.check_bound``, ``guard.check_metrics_from``).

    Raises
    ------
    PiezoloopError
        A horizon of fewer than :data:`MIN_SAMPLES` samples (nothing measured after
        t = 0) or not a whole number of samples, naming both; a bound <= 0 or NaN; a
        metric window start that is no finite number; a record above the memory
        limit (``guard.check_memory``).
    """
    from . import guard

    t_end = guard.positive_real("t_end", t_end)
    Ts = sample_time
    steps = t_end / Ts
    if steps > 5e8:
        raise PiezoloopError(f"t_end / sample_time = {steps:.3g} samples is too many "
                             f"(limit 5e8)")
    k = round(steps)
    if k + 1 < MIN_SAMPLES:
        raise PiezoloopError(f"t_end = {t_end:g} s holds fewer than {MIN_SAMPLES} samples of "
                             f"sample_time = {Ts:g} s: nothing would be measured after t = 0; "
                             f"use t_end >= sample_time, a whole number of samples")
    if abs(k * Ts - t_end) > 1e-9 * t_end:
        raise PiezoloopError(f"t_end = {t_end:g} s is not a whole number of samples of "
                             f"sample_time = {Ts:g} s ({steps:.6g}); use t_end = "
                             f"{k * Ts:.12g} s or change sample_time")
    n = k + 1
    guard.check_memory(n * (DK.N_REC + 2) * 8.0,
                       f"a sampled-data record of {n:,} samples x {DK.N_REC + 2} columns "
                       f"x 8 bytes", "shorten t_end or sample less often")
    return t_end, n, guard.check_bound(bound), guard.check_metrics_from(metrics_from)


def check_fast_dynamics(modes, sensor, sample_time):
    """Refuse modes (and a sensor filter) above :data:`FAST_DYNAMICS_FACTOR` x 1/Ts."""
    f_max = FAST_DYNAMICS_FACTOR / sample_time
    for f, _ in modes:
        if f > f_max:
            raise PiezoloopError(
                f"a mode at f_hz = {f:g} Hz is above {FAST_DYNAMICS_FACTOR:g} x the sampling "
                f"frequency ({f_max:g} Hz for sample_time = {sample_time:g} s): its ZOH "
                "matrices would lose the stage's DC gain in float64, and within one sample "
                "it passes the signal unchanged; leave it out")
    if sensor is not None and sensor.bandwidth_hz is not None and sensor.bandwidth_hz > f_max:
        raise PiezoloopError(
            f"Sensor bandwidth_hz = {sensor.bandwidth_hz:g} Hz is above "
            f"{FAST_DYNAMICS_FACTOR:g} x the sampling frequency ({f_max:g} Hz): within one "
            "sample it filters nothing; leave bandwidth_hz out")


# ======================================================================================
# the controller object
# ======================================================================================

class LawController:
    """A digital law (corrected, published, preview, notch) as an object for real loops.

    ``pl.Controller(kind, ...)`` (:func:`piezoloop.sampled.Controller`) returns one for
    the kinds of :data:`LAW_KINDS`; both it and
    :class:`piezoloop.baselines.BaselineController` follow the protocol
    :class:`piezoloop.sampled.SampledController`.

    Parameters
    ----------
    kind : {"corrected", "published", "published-as-coded", "corrected-preview", "corrected-notch"}
        The law (``"published"``: eq. (8), (21) as printed, which diverges;
        ``"published-as-coded"``: with ``(A - kappa_1)`` in (8); their gains
        default to the paper's).
    model : PlantParams
        The controller's and observer's plant model (default: Table I set 1).
    sample_time : float
        Ts, s.
    reference : Reference or signal, optional
        ``y_d`` (µm); default the paper's 80 sin(0.2 pi t).
    amplifier : Amplifier, optional
        The controller's model of the DAC and amplifier (limits, slew, DAC):
        the law clamps its rate to the slew limit, clips its voltage to the
        limits and freezes its integral there, and predicts what is applied.
    delay_samples : int
        Samples between a command and its application (0, 1, ...).
    initial : InitialConditions, optional
        Observer ``x_hat``, ``h_hat`` (µm) and voltage ``u`` (V) at reset.
    gains : Gains, optional
        Defaults to :data:`DIGITAL_GAINS` (the published laws: ``Gains()``).
    observer_input, freeze_integral, clamp_slew
        The law's safeguards (see :func:`controller_pack`); keep the defaults
        except to study what each one buys.
    measurement_range_um : (float, float), optional
        Measurements outside it (µm), and NaN or inf, are faults: the step returns
        the last command and counts the sample in :attr:`faults` (the sensor's
        range is the natural choice). Default: +-:data:`MEASUREMENT_BOUND_UM`.
    notch_hz, notch_zeta : float, optional
        ``corrected-notch`` only (required there): the mode its innovation notch
        cancels, Hz and damping (default damping 0.02).
    **gain_options
        Any :class:`~piezoloop.Gains` field, overriding ``gains``.

    Notes
    -----
    ``u = ctrl.step(y)`` takes the position measured at t_k (µm) and returns
    the command for the DAC (V), applied ``delay_samples`` later.
    ``ctrl.step(y, u_applied=v)`` tells the observer the voltage the hardware
    applied over the last sample instead of the controller's model of it.
    ``ctrl.state`` and ``ctrl.pack`` are the arrays that :attr:`kernel`
    (:data:`controller_step_kernel`) takes in compiled loops.
    """

    family = "digital"
    """What ``export_c`` translates: the laws' step ``_controller_step``."""
    kernel = staticmethod(DK.controller_step)
    """The compiled step ``u = kernel(state, pack, y, u_applied)``."""

    def __init__(self, kind="corrected", *, model=None, sample_time=1e-4, reference=None,
                 amplifier=None, delay_samples=1, initial=None, gains=None,
                 observer_input="applied", freeze_integral=True, clamp_slew=True,
                 measurement_range_um=None, notch_hz=None, notch_zeta=0.02, **gain_options):
        if kind not in LAW_KINDS:
            raise PiezoloopError(f"the digital controller kind must be one of "
                                 f"{', '.join(LAW_KINDS + BASELINE_KINDS)}, got {kind!r}")
        unknown = sorted(k for k in gain_options if k not in Gains._fields)
        if unknown:
            raise TypeError(f"unknown option(s): {', '.join(unknown)}")
        self.kind = kind
        self.model = validate_plant(model or plant_from_set(1))
        self.sample_time, self.delay_samples = _check_sampling(sample_time, delay_samples)
        self.gains = _digital_gains(gains, gain_options, kind)
        if kind in PRINTED_LAW_KINDS:
            check_law_divisors(self.model, kind)
        if amplifier is not None and not isinstance(amplifier, Amplifier):
            raise PiezoloopError(f"amplifier must be an Amplifier, got {amplifier!r}")
        self.amplifier = amplifier
        self.initial = initial or InitialConditions()
        self.pack = controller_pack(self.model, self.gains, self.sample_time,
                                    self.delay_samples, amplifier, reference,
                                    observer_input, bool(freeze_integral), bool(clamp_slew),
                                    kind, measurement_range_um,
                                    notch_of(kind, (), notch_hz, notch_zeta))
        self.state = controller_state(self.delay_samples, self.initial)
        self.step = fast_step(self.state, self.pack, DK.controller_step)
        self.step.__doc__ = LawController.step.__doc__

    def reset(self):
        """Back to the initial state (observer, voltage, integral, sample counter)."""
        self.state[:] = controller_state(self.delay_samples, self.initial)

    def step(self, y, u_applied=math.nan):
        """Voltage command (V) from the position ``y`` measured now (µm).

        ``u_applied``: the voltage the hardware applied over the last sample
        (V), if it reports it; NaN: the controller's own amplifier model.
        A ``y`` that is NaN, inf or outside ``measurement_range_um`` is a fault:
        the last command is returned again and :attr:`faults` counts it; the
        next valid ``y`` resumes the law. The command is always finite.
        (Each object's ``step`` is the closure :func:`fast_step` makes, which does this.)
        """
        return DK.controller_step(self.state, self.pack, as_measurement("y", y),
                                  as_measurement("u_applied", u_applied))

    def steps(self, y, u_applied=None):
        """:meth:`step` over a sequence of measurements (µm) in one compiled call; returns
        the commands (V). ``u_applied``: the levels reported per sample (V), or None."""
        return run_steps(DK.controller_steps, self.state, self.pack, y, u_applied)

    @property
    def faults(self):
        """Samples since the last reset whose measurement (or law) was not used."""
        return int(self.state[DK.CS_FAULTS])

    @property
    def time(self):
        """Time of the next sample, s."""
        return self.state[DK.CS_K] * self.sample_time

    @property
    def estimate(self):
        """Observer estimate ``(x_hat, h_hat)`` at the last sample, µm."""
        return self.state[DK.CS_X_HAT], self.state[DK.CS_H_HAT]


def fast_step(state, pack, kernel):
    """``step(y, u_applied=nan)`` of a controller: a closure over its two arrays.

    The closure saves the attribute look-ups of a method call (about 0.4 µs of a
    0.5-1.2 µs call); it shadows the class's ``step``, which documents it and behaves the
    same. Exact floats go straight to the kernel; anything else is checked first
    (:func:`as_measurement`), so that a string is one error, not a compilation for its
    type. From the first call on it calls the kernel's compiled function for these
    argument types directly (:func:`_entry_point`), without the dispatcher's typing of
    its four arguments: 0.36 against 0.52 µs a call (``benchmarks/controller_step.py``).
    """
    def first(state, pack, y, u_applied):
        nonlocal call
        call = _entry_point(kernel, state, pack, y, u_applied)
        return call(state, pack, y, u_applied)

    call = first

    def step(y, u_applied=math.nan):
        if type(y) is not float or type(u_applied) is not float:
            y, u_applied = as_measurement("y", y), as_measurement("u_applied", u_applied)
        return call(state, pack, y, u_applied)

    return step


def _entry_point(kernel, *args):
    """The compiled function behind the dispatcher ``kernel`` for the types of ``args``
    (numba's ``overloads[signature].entry_point``), or ``kernel`` itself where numba
    offers none.

    Written by hand because numba has no public call that skips the dispatcher's typing
    of the arguments, a third of a call from Python (0.16 of 0.52 µs, measured there);
    the types are those of the controller's own arrays and of floats, fixed for its life,
    so the dispatcher's choice would be this one at every call.
    """
    import numba

    try:
        sig = tuple(numba.typeof(a) for a in args)
        kernel.compile(sig)
        return kernel.overloads[sig].entry_point
    except (AttributeError, KeyError, TypeError):    # another numba: the dispatcher
        return kernel


def run_steps(kernel_steps, state, pack, y, u_applied=None):
    """The commands (V) of ``kernel_steps(state, pack, y, u_applied, out)`` over the
    measurements ``y`` (µm, 1-D); ``u_applied`` the same length, or None (NaN: the
    controller's amplifier model). PiezoloopError for anything not such an array."""
    try:
        y = np.ascontiguousarray(y, dtype=float)
        ua = (np.full(y.shape, math.nan) if u_applied is None
              else np.ascontiguousarray(u_applied, dtype=float))
    except (TypeError, ValueError):
        raise PiezoloopError("steps takes arrays of real numbers (y in µm, u_applied in V)") \
            from None
    if y.ndim != 1 or ua.shape != y.shape:
        raise PiezoloopError(f"steps takes 1-D y and u_applied of one length, got shapes "
                             f"{y.shape} and {ua.shape}")
    out = np.empty_like(y)
    kernel_steps(state, pack, y, ua, out)
    return out


# ======================================================================================
# the plant as an object (for hand-closed loops and examples)
# ======================================================================================

class SampledPlant:
    """The stage, amplifier and sensor between samples, for loops closed by hand.

    Parameters
    ----------
    params : PlantParams or PrandtlIshlinskii
        The true plant (1a)-(1b), or (P1)-(P2) with (1b).
    sample_time : float
        Ts, s.
    delay_samples : int
        Commands take effect this many samples after :meth:`apply`.
    amplifier, sensor : Amplifier, Sensor, optional
    modes, creep : sequences, optional
        See :func:`linear_plant`.
    disturbance : Disturbance, optional
    initial : InitialConditions, optional
    n_samples : int
        Length of the noise sequence drawn from the sensor's seed.
    substeps : int, optional
    model : PlantParams, optional
        The controller's model: its ``d_p`` defines :attr:`h` of a
        Prandtl-Ishlinskii plant (``d_p u - v``; default Table I set 1).

    Notes
    -----
    One sample: ``y = plant.measure()`` then ``plant.apply(u)`` (advances to
    the next sample). These call the kernels the sampled-data simulation
    calls, in the same order, so ``plant.apply(ctrl.step(plant.measure()))``
    in a loop reproduces :func:`piezoloop.sampled.simulate_sampled` bit for bit.
    """

    def __init__(self, params, sample_time, delay_samples=1, amplifier=None, sensor=None,
                 modes=(), creep=(), disturbance=None, initial=None, n_samples=100_000,
                 substeps=None, model=None):
        self.params, _, model, dist, _ = _sampled_blocks(
            None, params, model, disturbance or Disturbance(), sensor, amplifier)
        self.sample_time, self.delay = _check_sampling(sample_time, delay_samples)
        sensor = sensor or IDEAL_SENSOR
        self.pp, self.ps = plant_record(self.params, self.sample_time, self.delay,
                                      amplifier or IDEAL_AMPLIFIER, sensor, _modes(modes),
                                      _creep(creep), dist, initial or InitialConditions(),
                                      substeps, model=model)
        # the record's scalars as one array: the compiled entries' cheap argument (the
        # record itself costs about 5 µs to unbox a call, _digital_kernels.plant_apply)
        self._v = DK.plant_scalars(self.pp)
        self.noise = sensor.noise(n_samples)

    @property
    def k(self):
        """Samples applied so far."""
        return int(self.ps[DK.PS_K])

    @property
    def h(self):
        """Bouc-Wen state now, µm (a Prandtl-Ishlinskii plant: ``d_p u - v``)."""
        return float(self.ps[DK.PS_H])

    @property
    def plays(self):
        """A Prandtl-Ishlinskii plant's play outputs p_i now, V (empty for Bouc-Wen)."""
        return self.ps[DK.PS_S + 2 * self.pp.n + self.delay:].copy()

    @property
    def applied(self):
        """Level applied over the last sample, V."""
        return float(self.ps[DK.PS_LEVEL])

    @property
    def position(self):
        """True position now, µm."""
        return DK.plant_position(self.ps, self._v, self.pp.mat)

    def measure(self):
        """ADC reading at the current sample, µm."""
        return DK.plant_measure(self.ps, self._v, self.pp.mat, self.noise[self.k])

    def apply(self, u_cmd):
        """Send a command (V) and advance the stage by one sample; returns the level applied."""
        return DK.plant_apply(self.ps, self._v, self.pp.mat, u_cmd)


def plant_record(params, Ts, delay, amplifier, sensor, modes, creep, dist, initial,
                 substeps=None, *, model=None):
    """(pp, ps): the plant's record (``_digital_kernels.Plant``) and its initial state
    (``_digital_kernels.PS_*``).

    Parameters
    ----------
    params : PlantParams or PrandtlIshlinskii
        The true plant (validated, :func:`true_plant`).
    Ts : float
        Sample time, s.
    delay : int
        Samples of delay (the plant state holds the delay line).
    amplifier : Amplifier
    sensor : Sensor
    modes, creep : tuple
        Validated (see :func:`linear_plant`).
    dist : Disturbance
    initial : InitialConditions
    substeps : int, optional
        Substeps per sample (default 1 where ZOH is exact, else :data:`SUBSTEPS`).
    model : PlantParams, optional
        The controller's model. A Prandtl-Ishlinskii plant has no ``h``; its
        state records ``d_p u - v`` with the model's ``d_p`` (default Table I
        set 1), the quantity the observer's ``h_hat`` estimates.

    Notes
    -----
    The modes and the sensor filter start at rest at the initial position, the
    creep branches at zero, the amplifier at the initial voltage. A
    Prandtl-Ishlinskii plant's plays start at 0 (the demagnetised state, as in
    the continuous path), moved onto the initial voltage (``|u - p_i| <= r_i``);
    ``initial.h`` does not apply to it. The record's one array is a new, writable,
    C-contiguous float64 array (one numba type for every plant: one compiled loop).
    """
    kind = M.KERNEL_KIND[params.kind]
    check_fast_dynamics(modes, sensor, Ts)
    # a model that is its own stage (no (1b), no tau) writes the stage state itself; its
    # sampled_part refuses a linear part beyond that state
    A, B, C = _linear_matrices(float(getattr(params, "tau", 1.0)), _hashable(modes),
                               _hashable(creep),
                               float(sensor.bandwidth_hz) if sensor.bandwidth_hz else None)
    dist_pack = np.asarray(dist.to_array(), dtype=float)
    exact = (amplifier.bandwidth_hz is None and dist_pack[4] == 0.0 and dist_pack[5] == 0.0
             and dist_pack[1] == 0.0 and getattr(params, "zoh_exact", True))
    n_sub = int(substeps) if substeps is not None else (1 if exact else SUBSTEPS)
    if n_sub < 1:
        raise PiezoloopError(f"substeps must be >= 1, got {substeps!r}")
    Phi, Gam = _zoh_cached(A.tobytes(), B.tobytes(), A.shape[0], B.shape[1], float(Ts / n_sub))
    n = A.shape[0]
    # the model's own part: its fields of the record, its array, h(0), its states
    fields, own, h0, ps_extra = params.sampled_part(initial, model or plant_from_set(1), n)
    own_fields = dict(d_p=0.0, A_bw=0.0, B_bw=0.0, G_bw=0.0, n_op=0)
    if set(fields) - set(own_fields):
        raise ValueError(f"sampled_part: unknown fields {sorted(set(fields) - set(own_fields))}")
    own_fields.update(fields)
    Ts = float(Ts)
    vec = lambda a: np.asarray(a, dtype=np.float64)   # noqa: E731
    pp = DK.Plant(
        d_p=float(own_fields["d_p"]), A_bw=float(own_fields["A_bw"]),
        B_bw=float(own_fields["B_bw"]), G_bw=float(own_fields["G_bw"]),
        amp=DK.Amp(*(float(a) for a in amplifier.pack())),
        adc=DK.Adc(*(float(a) for a in sensor.pack())),
        Ts=Ts, n_sub=n_sub, dts=Ts / n_sub, n=int(n), delay=int(delay),
        delta_x=DK.Sine(*(float(a) for a in dist_pack[:4])),
        delta_h=DK.Sine(*(float(a) for a in dist_pack[4:8])),
        kind=int(kind), n_op=int(own_fields["n_op"]),
        mat=np.concatenate([vec(Phi).ravel(), vec(Gam).ravel(), vec(C[0]), vec(C[1]),
                            vec(own).ravel()]),
        o_gam=int(n * n), o_pos=int(n * n + 2 * n), o_sens=int(n * n + 3 * n),
        o_own=int(n * (n + 4)))
    ps = np.zeros(DK.N_PS_FIXED + 2 * n + delay + len(ps_extra))
    ps[DK.PS_H], ps[DK.PS_U_A], ps[DK.PS_LEVEL] = h0, initial.u, initial.u
    ps[DK.PS_S + 2 * n + delay:] = ps_extra
    s = ps[DK.PS_S:DK.PS_S + n]
    s[0] = initial.x
    base = 1 + len(creep)
    for i in range(len(modes)):
        s[base + 2 * i] = initial.x
    if sensor.bandwidth_hz:
        s[n - 1] = initial.x
    ps[DK.PS_S + 2 * n:DK.PS_S + 2 * n + delay] = initial.u
    return pp, ps


# ======================================================================================
# simulation
# ======================================================================================

@functools.lru_cache(maxsize=8)
def _hann(n):
    """numpy's Hann window of ``n`` points (read-only) and its sum, kept per length: at the
    65 536 points of a 10 s run at 10 kHz it costs about 1 ms, a twentieth of the run."""
    w = np.hanning(n)
    w.flags.writeable = False
    return w, float(w.sum())


def limit_cycle(t, err, metrics_from=2.0, f_min=LIMIT_CYCLE_HZ, exclude_hz=None,
                reference_hz=None):
    """(amplitude µm, frequency Hz) of the largest spectral line of ``err`` above ``f_min``.

    Hann-windowed FFT over ``t >= metrics_from``; the amplitude of a pure sine
    is recovered to within the window's scalloping loss (at most 15 %).
    ``exclude_hz``: a commanded line (the dither) whose harmonics, ±2 %, are
    not counted. ``reference_hz``: the fundamental of a periodic reference
    (:func:`piezoloop.signals.fundamental_hz`), whose harmonics are the
    tracking error's own lines, not a limit cycle. Where its period is a whole
    number of samples and the window holds at least two periods, the window's
    last whole periods are taken and their average period subtracted from each
    (synchronous averaging): what repeats with the reference, every harmonic
    however dense, is removed exactly, and a line at a fraction ``x`` of the way
    between two harmonics keeps at least ``|sin(pi x)|`` of its amplitude (two
    periods; nearly all of it with more). Otherwise the bins within 3 bins of
    each harmonic are not counted where the harmonics are at least 8 bins apart
    (a slower reference's harmonics are too dense to mask). Before the averaging,
    a 10 Hz triangle over 80 % of the stroke (a 0.5 s window: harmonics 4 bins
    apart, unmasked) was flagged at its 21st harmonic, 8-28 nm, for every
    controller, the open-loop feedforward too (issue 20,
    ``tests/test_digital.py``). ``(None, None)`` when nothing can be
    measured: fewer than :data:`LIMIT_CYCLE_MIN_SAMPLES` samples in the window, or
    no frequency above ``f_min`` below the Nyquist frequency.
    """
    mask = t >= metrics_from - 1e-12
    e = err[mask]
    if e.size < LIMIT_CYCLE_MIN_SAMPLES:
        return None, None
    dt = t[1] - t[0]
    n_per = round(1.0 / (reference_hz * dt)) if reference_hz else 0
    averaged = (n_per >= 2 and abs(n_per * dt * reference_hz - 1.0) <= 1e-9
                and e.size >= 2 * n_per)
    if averaged:
        periods = e[e.size - (e.size // n_per) * n_per:].reshape(-1, n_per)
        e = (periods - periods.mean(axis=0)).ravel()
    else:
        e = e[e.size - 2 ** int(math.log2(e.size)):]   # a power of two: a fast FFT
    from scipy import fft as sfft   # numpy's pocketfft, the same bits, 0.7x its time here
    w, w_sum = _hann(e.size)
    spec = sfft.rfft((e - e.mean()) * w)
    f = np.fft.rfftfreq(e.size, dt)
    band = f >= f_min
    if exclude_hz:
        harmonic = np.round(f / exclude_hz)
        band &= ~((harmonic >= 1) & (np.abs(f - harmonic * exclude_hz) <= 0.02 * f))
    df = f[1] - f[0] if f.size > 1 else math.inf
    if reference_hz and not averaged and reference_hz >= 8.0 * df:
        harmonic = np.round(f / reference_hz)
        band &= ~((harmonic >= 1) & (np.abs(f - harmonic * reference_hz) <= 3.0 * df))
    if not band.any():
        return None, None
    # the largest |X| of the band, its first bin: found on |X|^2 (a complex abs is a hypot,
    # 2.5x the time), then |X| (the same bits as before) on the bins within rounding of it
    spec, f = spec[band], f[band]
    power = spec.real * spec.real + spec.imag * spec.imag
    top = power.max()
    near = (np.flatnonzero(power >= top * (1.0 - 1e-12)) if math.isfinite(top)
            else np.arange(power.size))   # a NaN or inf bin: np.argmax's choice, as before
    amp = np.abs(spec[near]) * 2.0 / w_sum
    i = int(np.argmax(amp))
    return float(amp[i]), float(f[near[i]])


SAMPLED_PLANT_KINDS = {cls: M.KERNEL_KIND[cls.kind] for cls in M.KINDS.values()
                       if K.PLANT_BLOCKS[cls].advance is not None}
"""True plant models the sampled-data loop steps (``Plant.kind`` codes): those whose module
registered a sampled ``advance`` (``_kernels.register_plant``)."""


def true_plant(params):
    """A validated true plant of the sampled-data loop: a BoucWen set (PlantParams, or a
    mapping of its fields) or a model of :data:`SAMPLED_PLANT_KINDS`."""
    if M.is_model(params) and type(params) is not PlantParams:
        if type(params) not in SAMPLED_PLANT_KINDS:
            names = ("BoucWen" if c is PlantParams else c.__name__ for c in SAMPLED_PLANT_KINDS)
            raise PiezoloopError(f"the sampled-data loop steps a {type(params).__name__} plant "
                                 f"not yet; use one of {', '.join(names)}")
        return M.validate(params)
    return validate_plant(params)


def warn_if_unbounded(plant, stacklevel=3):
    """:func:`piezoloop.models.warn_if_unbounded` for any true plant model."""
    return M.warn_if_unbounded(plant, stacklevel=stacklevel + 1)


def _sampled_blocks(set, params, model, disturbance, sensor, amplifier):
    """(plant, set number, model, disturbance pack, its name) of a sampled-data run.

    Shared by the digital law and the baselines: ``params`` (or Table I
    ``set``) is the true plant, ``model`` the controller's (default: the
    plant); ``sensor`` and ``amplifier`` must be blocks of their classes or None.
    """
    from .params import set_number as _set_number, validate_finite_pack

    if params is None:
        plant, set_no = plant_from_set(set), _set_number(set)
    else:
        plant, set_no = params, None
    plant = true_plant(plant)
    if model is None:
        model = plant if type(plant) is PlantParams else plant_from_set(set or 1)
    elif type(model) is not PlantParams and M.is_model(model):
        raise PiezoloopError(f"model (the controller's) must be a BoucWen set, "
                             f"got {type(model).__name__}")
    model = validate_plant(model)
    if isinstance(disturbance, Disturbance):
        dist, name = disturbance, "custom"
    elif disturbance in DISTURBANCES:
        dist, name = DISTURBANCES[disturbance], disturbance
    else:
        raise PiezoloopError(f"disturbance must be one of {', '.join(DISTURBANCES)}, "
                             f"got {disturbance!r}")
    validate_finite_pack(dist, "disturbance")
    # delta_h enters a plant whose state is the hysteresis h of (1a)/(G1) (its advance
    # adds delta_h's integral to h); the others (PI's plays, Dahl's z) are refused
    if (tuple(plant.state_names) != ("h",)
            and (dist.h_offset != 0.0 or dist.h_amplitude != 0.0)):
        raise PiezoloopError(f"a {plant.kind} plant has no h: delta_h (the disturbance's "
                             f"h part) must be 0")
    for label, obj, cls in (("sensor", sensor, Sensor), ("amplifier", amplifier, Amplifier)):
        if obj is not None and not isinstance(obj, cls):
            raise PiezoloopError(f"{label} must be a {cls.__name__}, got {obj!r}")
    return plant, set_no, model, dist, name


REALISTIC = dict(sample_time=1e-4, delay_samples=1,
                 sensor=Sensor(noise_um=0.01, bits=16, range_um=(-100.0, 100.0), seed=0),
                 amplifier=Amplifier(u_min=-150.0, u_max=150.0, slew_V_per_ms=10.0, bits=16),
                 modes=((1000.0, 0.02), (3000.0, 0.02)), creep=((0.03, 10.0),))
"""The issue's realistic condition: 10 kHz, one sample of delay, 10 nm RMS noise,
16-bit ADC over ±100 µm, 16-bit DAC over ±150 V, ±150 V, 10 V/ms, modes at 1 and
3 kHz (zeta 0.02), creep (0.03, 10 s)."""

CORNER_FIELDS = ("d_p", "A_bw", "B_bw", "G_bw", "tau")


def corner_plants(nominal, spread=0.2, fields=CORNER_FIELDS):
    """The 2^len(fields) plants with each field at nominal * (1 +- spread)."""
    out = []
    for signs in product((-1.0, 1.0), repeat=len(fields)):
        p = nominal._replace(**{f: getattr(nominal, f) * (1.0 + s * spread)
                                for f, s in zip(fields, signs)})
        out.append(p)
    return out
