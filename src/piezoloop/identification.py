"""Parameter identification of the Hammerstein plant (1) from measured (t, u, y).

Notation (Flores & Rakotondrabe 2021, eq. (1); ``docs/identification.md``)::

    h_dot = A_bw u_dot - B_bw |u_dot| h - G_bw u_dot |h|,   h(0) = h0    (1a)
    x_dot = (-x + d_p u - h) / tau,                         x(0) = x0    (1b)
    y     = x + y_offset                                                 (1c)

Units: µm, V, s (``d_p``, ``A_bw`` in µm/V; ``B_bw``, ``G_bw`` in 1/V;
``tau`` in s; ``h0``, ``y_offset`` in µm).

Method: minimise the simulation error ``sum_k (y_k - y_model(t_k))^2``.

1. Global stage (:func:`scipy.optimize.differential_evolution`, seeded) on a
   uniformly resampled copy of the fit data, by variable projection. With
   ``h = A_bw g``, (1a) becomes ``g_dot = u_dot - B_bw |u_dot| g - G' u_dot
   |g|`` with ``G' = G_bw sign(A_bw)``: ``g`` depends on ``(B_bw, G')`` only.
   (1b) is linear, so ``y = y_offset + d_p L[u] - A_bw L[g] + x0 e^{-t/tau}``
   with ``L`` the first-order lag of (1b). For each candidate
   ``(B_bw, G', log tau[, g0])`` the compiled Bouc-Wen simulator
   (:func:`piezoloop._kernels.plant_response`) gives ``g``, an exact
   first-order-hold discretisation of ``L`` filters ``u`` and ``g``, and a
   linear least-squares solve gives ``d_p``, ``A_bw``, ``y_offset`` and
   ``x0``. The differential evolution searches 3 (or 4) dimensions, not 7.
2. Local stage (:func:`scipy.optimize.least_squares`, trust-region
   reflective, with bounds) on every fit sample with the full compiled
   simulator (RK4, ``substeps`` per sample interval) in the parameters
   ``log d_p, log A_bw, B_bw, G_bw, log tau[, y_offset][, h0]`` (the log
   only for parameters whose start value is positive). Its Jacobian gives the
   standard errors ``sqrt(diag(s^2 (J^T J)^-1))``, ``s^2 = SSE / (N - p)``,
   carried to the physical parameters by the chain rule.

References
----------
Flores, G. and Rakotondrabe, M., "Robust nonlinear control for a
piezoelectric actuator in a robotic hand using only position measurements",
IEEE Control Systems Letters 6, 2022.
"""

import math
import numbers
import time
import warnings
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from . import _kernels as K
from .params import PiezoloopError, PlantParams, boundedness_class, integer, real, to_pack

MIN_SAMPLES = 200
"""Fewer samples than this cannot identify seven parameters with any margin."""

REVERSAL_FRACTION = 0.01
"""An input reversal counts when it swings back by this fraction of the range."""

SUBSTEPS = 2
"""RK4 steps per sample interval in the local stage (enough at tau = 10 dt)."""

GLOBAL_SAMPLES = 3_000
"""Samples of the resampled record the global stage simulates. The global stage only has
to land in the local stage's basin, which refits every sample: 3 000 (300 Hz on the default
10 s record, 30 samples a period of its 10 Hz sine) reach the same optimum as 10 000 on
sets 1-3 x DE seeds 0-2 at a third of the cost per candidate (docs/identification.md,
"Speed")."""

GLOBAL_TOL = 0.05
"""Relative tolerance of the global stage (``differential_evolution``'s ``tol``): it stops
once the population's costs spread by less than 5 % of their mean. 1e-3 (before) spent
~40 % more generations refining what the local stage refines anyway."""

SHAPE_BOUND = 10.0
"""|B_bw|, |G_bw| <= SHAPE_BOUND / U with U the input half-range (V)."""

PENALTY = 1e30
"""Cost of a candidate whose simulation is not finite."""

LOCAL_FTOL = 1e-10
"""Relative cost change that ends the local stage. From the global stage's start the
first TRF step takes the cost to within 1e-10 of its optimum (Table I set 1, 10 nm noise);
at 1e-12 the stage spent 3-7 more Jacobians on steps of 1e-8 (in ln units), 1e-5 of a
standard error."""

NAMES = ("d_p", "A_bw", "B_bw", "G_bw", "tau")

POOR_FIT_R2 = 0.9
"""Below this R^2 on the fit part, :func:`identify` warns that eq. (1) explains little."""

BOUND_FRACTION = 0.01
"""A parameter within this fraction of its search range from a bound is reported."""

H0_GAIN = 0.5
"""With h0 fixed at 0, a fit with h0 free leaving less than this fraction of the
residual sum of squares means the record starts mid-loop (``--fit-h0``) ..."""

H0_RMS_FRACTION = 1e-5
"""... when the RMS it removes is also above this fraction of the range of y (1 nm
on 100 µm): on noise-free records freeing h0 halves a residual of 1e-6 of the range
(discretisation), a start 0.6 s into a record removes 6e-5 to 2e-2 of it."""

LAG_SAMPLES = 0.05
"""The input lagging the output by more than this many (resampled) samples means
the columns are swapped."""


class IdentificationWarning(UserWarning):
    """An identification that fits but is probably wrong (bound, h(0), columns)."""


def _check_data(t, u, y, what="data"):
    """Validated float arrays (t, u, y); PiezoloopError on unusable data."""
    try:
        t, u, y = (np.ascontiguousarray(a, dtype=float) for a in (t, u, y))
    except (TypeError, ValueError) as exc:
        raise PiezoloopError(f"{what}: t, u, y must be numeric arrays ({exc})") from None
    if t.ndim != 1 or u.shape != t.shape or y.shape != t.shape:
        raise PiezoloopError(f"{what}: t, u, y must be 1-D and of equal length, got shapes "
                             f"{t.shape}, {u.shape}, {y.shape}")
    for name, a in (("t", t), ("u", u), ("y", y)):
        bad = ~np.isfinite(a)
        if bad.any():
            raise PiezoloopError(f"{what}: {name} has {int(bad.sum())} non-finite value(s), "
                                 f"first at sample {int(np.argmax(bad))}")
    if t.size < MIN_SAMPLES:
        raise PiezoloopError(f"{what}: too few samples ({t.size}); need at least {MIN_SAMPLES}")
    dt = np.diff(t)
    if not np.all(dt > 0):
        k = int(np.argmax(~(dt > 0)))
        raise PiezoloopError(f"{what}: time is not strictly increasing (t[{k + 1}] = "
                             f"{t[k + 1]:.9g} s after t[{k}] = {t[k]:.9g} s)")
    if count_reversals(u, stop_at=1) == 0:
        raise PiezoloopError(f"{what}: the input u never reverses, so it draws no hysteresis "
                             "loop and there is nothing to identify")
    return t, u, y


def count_reversals(u, fraction=REVERSAL_FRACTION, stop_at=None):
    """Number of reversals of ``u`` that swing back by ``fraction`` of its range (counting
    stops at ``stop_at``: the checks of a record only ask whether there is one, and the
    full pass over 100 000 samples in Python cost 45 ms of a 1 s fit)."""
    u = np.asarray(u, dtype=float)
    span = float(np.max(u) - np.min(u))
    if span <= 0.0:
        return 0
    thr = fraction * span
    u0 = float(u[0])
    n, direction, extreme = 0, 0, u0
    # in blocks: a list of Python floats for a whole 1e7-sample record would take 300 MB
    for lo in range(0, u.size, 1 << 16):
        for v in u[lo:lo + (1 << 16)].tolist():
            if direction == 0:
                if abs(v - u0) > thr:
                    direction, extreme = (1 if v > u0 else -1), v
            elif direction * (v - extreme) > 0:
                extreme = v
            elif direction * (extreme - v) > thr:
                n, direction, extreme = n + 1, -direction, v
                if n == stop_at:
                    return n
    return n


def fit_metrics(y, y_model):
    """RMSE (µm), range-normalised RMSE and R^2 of ``y_model`` against ``y``.

    Notes
    -----
    ``rmse = sqrt(mean((y - y_model)^2))``, ``nrmse = rmse / (max y - min y)``,
    ``r2 = 1 - sum((y - y_model)^2) / sum((y - mean y)^2)``.
    """
    r = y - y_model
    rmse = float(np.sqrt(np.mean(r ** 2)))
    span = float(np.max(y) - np.min(y))
    sst = float(np.sum((y - np.mean(y)) ** 2))
    return {"rmse_um": rmse, "nrmse": rmse / span if span > 0 else None,
            "r2": 1.0 - float(np.sum(r ** 2)) / sst if sst > 0 else None,
            "n_samples": int(y.size)}


def simulate_model(t, u, params, h0=0.0, y_offset=0.0, x0=None, substeps=SUBSTEPS):
    """Model output ``y`` (µm) of eq. (1) at the sample times ``t`` (s), ``u`` in V.

    ``x0`` defaults to 0 (a record from rest). Returns an array with NaN from
    the first non-finite sample on.
    """
    t = np.ascontiguousarray(t, dtype=float)
    u = np.ascontiguousarray(u, dtype=float)
    x = np.empty_like(t)
    h = np.empty_like(t)
    x0 = 0.0 if x0 is None else float(x0)
    params = to_pack("params", params, PlantParams) if isinstance(params, (PlantParams, Mapping)) \
        else PlantParams(*params)
    n = K.plant_response(t, u, params.record(), x0, float(h0), int(substeps), x, h)
    x[n:] = np.nan
    return x + y_offset


@dataclass(frozen=True)
class IdentificationResult:
    """Identified parameters of eq. (1), their uncertainty and the quality of the fit.

    Attributes
    ----------
    params : PlantParams
        ``d_p`` (µm/V), ``A_bw`` (µm/V), ``B_bw``, ``G_bw`` (1/V), ``tau`` (s).
    h0 : float
        Initial hysteresis state, µm (0 unless fitted).
    y_offset : float
        Sensor offset, µm (0 unless fitted).
    standard_errors : dict
        One standard error per fitted quantity, in its unit.
    metrics : dict
        ``rmse_um``, ``nrmse``, ``r2``, ``n_samples`` on the fit part.
    validation_metrics : dict or None
        The same on the held-out part or the validation record.
    boundedness : dict
        :func:`piezoloop.params.boundedness_class` of ``params``.
    stats : dict
        Cost evaluations and wall time of each stage, s.
    warnings : tuple of str
        What :func:`identify` warned about (also issued as
        :class:`IdentificationWarning`): a parameter at a search bound, a
        record that seems to start with h(0) != 0, swapped columns, a poor fit.
    """

    params: PlantParams
    h0: float
    y_offset: float
    standard_errors: dict
    metrics: dict
    validation_metrics: dict | None
    boundedness: dict
    stats: dict
    t: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    y_model: np.ndarray = field(repr=False)
    n_fit: int = field(repr=False)
    validation_record: tuple | None = field(default=None, repr=False)
    warnings: tuple = ()

    def to_toml_dict(self):
        """The parameter file ``simulate --params`` and ``reproduce --params`` read.

        Top level: ``d_p, A_bw, B_bw, G_bw, tau``, and ``h0``, ``y_offset``
        where they were fitted (a value fixed at 0 is an assumption, not a
        result, and ``simulate --params`` would take it as the initial h),
        ``warnings`` (list of str); tables ``[standard_errors]``, ``[fit]``,
        ``[validation]``, ``[boundedness]``.
        """
        d = {k: float(v) for k, v in self.params._asdict().items()}
        for k in ("h0", "y_offset"):
            if k in self.standard_errors:
                d[k] = float(getattr(self, k))
        d["warnings"] = list(self.warnings)
        d["standard_errors"] = {k: float(v) for k, v in self.standard_errors.items()}
        d["fit"] = {k: v for k, v in self.metrics.items() if v is not None}
        if self.validation_metrics is not None:
            d["validation"] = {k: v for k, v in self.validation_metrics.items() if v is not None}
        d["boundedness"] = {k: v for k, v in self.boundedness.items() if v is not None}
        return d

    def to_json_dict(self):
        """Everything of :meth:`to_toml_dict` plus the run statistics; inf/NaN as None."""
        d = self.to_toml_dict()
        d["fit"] = self.metrics
        d["validation"] = self.validation_metrics
        d["boundedness"] = self.boundedness
        d["stats"] = self.stats
        return _json_safe(d)


def _json_safe(obj):
    """Non-finite floats (a standard error of an unidentifiable parameter) as None."""
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _foh_lag(v, a, b0, b1):
    """First-order lag of (1b), exact for ``v`` linear between uniform samples.

    ``x[k+1] = a x[k] + b0 v[k+1] + b1 v[k]``; the start transient it leaves
    is ``b0 v[0] a^k``, which the free-response column absorbs. (The NumPy form
    of the lag inside ``_stage_kernels.projection_columns``; the tests compare them.)
    """
    from scipy.signal import lfilter  # deferred: scipy.signal costs ~0.4 s at import
    return lfilter((b0, b1), (1.0, -a), v)


class _Projection:
    """Variable-projection cost of the global stage (picklable, thread-safe)."""

    def __init__(self, t, u, y, fit_offset, fit_h0, bounded=False):
        self.t, self.u, self.y = t, u, y
        self.dt = t[1] - t[0]
        self.fit_offset = fit_offset
        self.fit_h0 = fit_h0
        # bounded: z[:2] = (B_bw + G_bw, B_bw - G_bw) and A_bw > 0 required
        self.bounded = bounded
        from . import _stage_kernels  # deferred: its kernels load with the first fit
        self._columns = _stage_kernels.projection_columns
        self._solve = _stage_kernels.projection_solve
        self.scale = float(np.sum((y - np.mean(y)) ** 2)) + 1.0

    def columns(self, z):
        B_bw, G_prime, log_tau = z[0], z[1], z[2]
        if self.bounded:
            B_bw, G_prime = 0.5 * (z[0] + z[1]), 0.5 * (z[0] - z[1])
        g0 = z[3] if self.fit_h0 else 0.0
        # (1b) exact first-order hold of the lag 1 / (tau s + 1)
        tau = math.exp(log_tau)
        r = self.dt / tau
        a = math.exp(-r)
        b0 = 1.0 - (1.0 - a) / r
        b1 = (1.0 - a) / r - a
        X = np.empty((self.t.size, 4 if self.fit_offset else 3))
        # free response x0 e^{-t/tau}: below 1e-300 after 700 tau, left at zero
        n_free = min(self.t.size, int(700.0 / r) + 1)
        # (1a) for g = h / A_bw and the lag of u and g, one compiled pass
        if not self._columns(self.u, B_bw, G_prime, g0, a, b0, b1, n_free, X):
            return None
        return X

    def solve(self, z):
        X = self.columns(z)
        if X is None:
            return None, None
        c = np.empty(X.shape[1])
        sse = self._solve(X, self.y, c)
        if not math.isfinite(sse):
            return None, None
        return c, float(sse)

    def __call__(self, z):
        coef, sse = self.solve(z)
        if sse is None or (self.bounded and not coef[1] > 0.0):
            return PENALTY
        return sse / self.scale


class _Simulation:
    """Residuals of the local stage in internal parameters."""

    def __init__(self, t, u, y, spec, fixed, substeps):
        self.t, self.u, self.y = t, u, y
        self.spec = spec          # list of (name, is_log)
        self.fixed = fixed        # dict of values not fitted
        self.substeps = substeps
        self.nfev = 0
        # a uniform record runs on the exact-h, first-order-hold pass (about 5 times
        # cheaper than RK4, within 4e-5 µm of it on Table I); a non-uniform one on RK4
        dt = np.diff(t)
        self.dt = float(dt[0])
        self.uniform = bool(np.allclose(dt, self.dt, rtol=1e-9, atol=0.0))
        if self.uniform:
            from . import _stage_kernels
            self._response = _stage_kernels.bouc_wen_lag_response
            self.u = np.ascontiguousarray(u, dtype=float)

    def physical(self, theta):
        vals = dict(self.fixed)
        for (name, is_log), v in zip(self.spec, theta):
            vals[name] = math.exp(v) if is_log else float(v)
        if "S_bw" in vals:
            S_bw, D_bw = vals.pop("S_bw"), vals.pop("D_bw")
            vals["B_bw"], vals["G_bw"] = 0.5 * (S_bw + D_bw), 0.5 * (S_bw - D_bw)
        return vals

    def __call__(self, theta):
        self.nfev += 1
        v = self.physical(theta)
        plant = PlantParams(*(v[k] for k in NAMES))
        x0 = self.y[0] - v["y_offset"]
        if self.uniform:
            y_m = np.empty(self.t.size)
            n = self._response(self.u, plant.d_p, plant.A_bw, plant.B_bw, plant.G_bw,
                               plant.tau / self.dt, x0, v["h0"], y_m)
            y_m[n:] = np.nan
            y_m += v["y_offset"]
        else:
            y_m = simulate_model(self.t, self.u, plant, v["h0"], v["y_offset"], x0,
                                 self.substeps)
        r = y_m - self.y
        bad = ~np.isfinite(r)
        if bad.any():
            r[bad] = 1e6
        return r


def _threaded_jacobian(fun, pool):
    """Forward-difference Jacobian with the columns computed on ``pool`` (the compiled
    passes release the GIL); also the whole-stage fit's (:mod:`piezoloop.stage_identification`)."""
    eps = math.sqrt(np.finfo(float).eps)

    def jac(theta, *args):
        f0 = fun(theta)
        steps = eps * np.maximum(1.0, np.abs(theta))

        def column(j):
            th = np.array(theta, dtype=float)
            th[j] += steps[j]
            return (fun(th) - f0) / steps[j]
        return np.column_stack(list(pool.map(column, range(theta.size))))
    return jac


def one_blas_thread(func):
    """Run ``func`` with the BLAS/LAPACK library on one thread (``threadpoolctl``).

    The fits call LAPACK on tiny matrices (``expm`` of the stage's 6 x 6 linear block
    in every cost evaluation, the 4 x 4 solves) and on tall thin ones (the TRF step's
    SVD of the N x p Jacobian, ``J^T J``), from the Jacobian's own worker threads. On
    this 2-core machine shared with other work, OpenBLAS's second thread turned a
    0.16 ms ``expm`` into 2-12 ms, and one ``J^T J`` of the stage fit took 19 s at
    load 8 (docs/identification.md, "Speed"). One thread per call is what the fits
    want: their parallelism is their own (the Jacobian's columns).
    """
    import functools

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1, user_api="blas"):
            return func(*args, **kwargs)
    return wrapper


@one_blas_thread
def identify(t, u, y, *, seed=0, validate=0.2, validation_data=None, fit_h0=False,
             fit_offset=True, bounded=False, substeps=SUBSTEPS, global_samples=GLOBAL_SAMPLES,
             popsize=10, maxiter=200, tol=GLOBAL_TOL, workers=2, diagnose=True, callback=None,
             hysteresis="bouc-wen", modes=0, creep=0, hold="linear"):
    """Identify d_p, A_bw, B_bw, G_bw, tau (and optionally h0, y_offset) from data.

    With ``modes=N``, ``creep=M`` or another ``hysteresis`` class, the whole
    stage is identified instead (:func:`piezoloop.stage_identification.identify_stage`)
    and the result is a :class:`~piezoloop.stage_identification.StageIdentification`.

    Parameters
    ----------
    hysteresis : {"bouc-wen", "prandtl-ishlinskii", "generalized-bouc-wen", "auto"}
        The hysteresis class; ``"auto"`` fits every implemented class and
        keeps the one with the lowest held-out RMSE (``result.candidates``).
        The generalized Bouc-Wen class is (G1) with ``n_bw = 1`` (its betas
        fitted from the Bouc-Wen start); ``"auto"`` prefers the class with fewer
        parameters unless a larger one's held-out RMSE is lower by
        ``stage_identification.AUTO_TOLERANCE`` (2 %).
    modes : int
        Structural modes to identify (``Mode(f_hz, zeta)``); they need a
        small-signal segment in the record (``piezoloop excite --stage``).
    creep : int
        Creep terms to identify (``Creep(gain, time_constant_s)``); they need
        a held step in the record.
    hold : {"linear", "zoh"}
        How ``u`` moved between samples: ``"linear"`` (the default) or ``"zoh"``,
        a staircase whose level ``u[k]`` is held over ``[t_k, t_{k+1})`` with
        ``y[k]`` read at ``t_k`` before it acts (a DAC without interpolation; the
        records of ``piezoloop excite --instrument simulated``). ``"zoh"`` runs
        the stage fit (:func:`~piezoloop.stage_identification.identify_stage`),
        whose linear block is then discretised by zero-order hold.
    t : array_like
        Sample times, s, strictly increasing.
    u : array_like
        Input voltage, V; it must reverse at least once.
    y : array_like
        Measured position, µm.
    seed : int
        Seed of the global stage (differential evolution).
    validate : float
        Fraction of the record, at its end, held out of the fit and used for
        the validation metrics (``0 <= validate < 0.9``; 0 disables it).
        Ignored when ``validation_data`` is given.
    validation_data : tuple of array_like, optional
        A second record ``(t, u, y)`` (s, V, µm) for validation; it is
        simulated from ``h = 0`` and ``x = y[0] - y_offset``.
    fit_h0 : bool
        Fit the initial hysteresis state h0 (µm); otherwise ``h0 = 0``.
    fit_offset : bool
        Fit the sensor offset y_offset (µm); otherwise 0.
    bounded : bool
        Constrain the fit to the bounded Bouc-Wen class, ``A_bw > 0``,
        ``B_bw + G_bw > 0``, ``B_bw - G_bw >= 0`` (fitted as ``S = B_bw +
        G_bw`` and ``D = B_bw - G_bw`` with bounds); for a stage known to be
        bounded whose fit lands just outside (Table I set 1 has ``D = 0``).
    substeps : int
        RK4 steps per sample interval in the local stage.
    global_samples : int
        Samples of the uniformly resampled record of the global stage.
    popsize, maxiter, tol : int, int, float
        Of :func:`scipy.optimize.differential_evolution`.
    workers : int
        Threads computing the Jacobian columns of the local stage (the
        compiled simulator releases the GIL). The global stage runs on one
        thread with immediate updating: its evaluations spend half their time
        in NumPy/SciPy calls that hold the GIL, and a threaded (deferred)
        population needed a third more evaluations for the same optimum.
    diagnose : bool
        Check a fit that may be good and wrong (a parameter at a search
        bound, a record starting mid-loop, swapped columns; see Notes):
        each finding is an :class:`IdentificationWarning` and a line of
        ``result.warnings``. Costs a fraction of a second, a second fit when
        the columns look swapped.
    callback : callable, optional
        ``callback(stage, fraction)`` with ``stage`` in ``{"global", "local"}``
        and ``fraction`` in [0, 1], for a progress display.

    Returns
    -------
    IdentificationResult

    Raises
    ------
    PiezoloopError
        Unusable data (non-finite values, time not strictly increasing, too
        few samples, an input that never reverses) or options out of range.
    TypeError
        An unknown keyword.

    Notes
    -----
    Model: (1a) ``h_dot = A_bw u_dot - B_bw |u_dot| h - G_bw u_dot |h|``, (1b)
    ``x_dot = (-x + d_p u - h)/tau``, ``y = x + y_offset`` with ``x(0) =
    y[0] - y_offset`` and ``h(0) = h0``; ``u`` linear between samples. The two
    stages are described in the module docstring. ``A_bw`` and ``d_p`` are
    assumed positive only when the global stage finds them so (the loop of a
    piezo stage runs counter-clockwise); ``B_bw`` and ``G_bw`` may take
    either sign.
    """
    t, u, y = _check_data(t, u, y)
    validate = real("validate", validate, minimum=0.0)
    if not validate < 0.9:
        raise PiezoloopError(f"validate must be a fraction in [0, 0.9), got {validate!r}")
    modes = integer("modes", modes, minimum=0, maximum=10)
    creep = integer("creep", creep, minimum=0, maximum=5)
    if hold not in ("linear", "zoh"):
        raise PiezoloopError(f"hold must be 'linear' or 'zoh', got {hold!r}")
    if modes or creep or hysteresis != "bouc-wen" or hold != "linear":
        if validation_data is not None or fit_h0 or bounded or not fit_offset:
            raise PiezoloopError("the stage fit (modes, creep or another hysteresis class) "
                                 "takes neither validation_data, fit_h0, bounded nor "
                                 "fit_offset=False yet")
        from .stage_identification import identify_stage
        return identify_stage(t, u, y, hysteresis=hysteresis, modes=modes, creep=creep,
                              seed=seed, validate=validate, hold=hold, workers=integer(
                                  "workers", workers, minimum=1))
    substeps = integer("substeps", substeps, minimum=1, maximum=1000)
    global_samples = integer("global_samples", global_samples, minimum=100)
    workers = integer("workers", workers, minimum=1)
    popsize = integer("popsize", popsize, minimum=1)
    maxiter = integer("maxiter", maxiter, minimum=1)
    tol = real("tol", tol, minimum=0.0)
    if not isinstance(seed, (numbers.Integral, np.random.SeedSequence, np.random.Generator)) \
            or isinstance(seed, bool):
        raise PiezoloopError(f"seed must be an integer, got {seed!r}")
    for name, flag in (("fit_h0", fit_h0), ("fit_offset", fit_offset), ("bounded", bounded),
                       ("diagnose", diagnose)):
        if not isinstance(flag, (bool, np.bool_)):
            raise PiezoloopError(f"{name} must be True or False, got {flag!r}")
    if validation_data is not None:
        tv, uv, yv = _check_data(*validation_data, what="validation data")
        n_fit = t.size
    else:
        n_fit = t.size - int(math.floor(validate * t.size))
        if n_fit < MIN_SAMPLES:
            raise PiezoloopError(f"validate = {validate} leaves {n_fit} samples to fit; "
                                 f"need {MIN_SAMPLES}")
    tf, uf, yf = t[:n_fit], u[:n_fit], y[:n_fit]
    if count_reversals(uf, stop_at=1) == 0:
        raise PiezoloopError("the fit part of the record (before the held-out part) has no "
                             "input reversal; lower --validate")
    report = callback or (lambda stage, fraction: None)
    stats = {}
    pool = ThreadPoolExecutor(max_workers=workers) if workers > 1 else None
    try:
        # (1) global stage: variable projection on a uniform resampled record
        wall = time.perf_counter()
        m = min(n_fit, global_samples)
        tg = np.linspace(tf[0], tf[-1], m)
        ug = np.interp(tg, tf, uf)
        yg = np.interp(tg, tf, yf)
        proj = _Projection(tg, ug, yg, fit_offset, fit_h0, bounded)
        u_half = 0.5 * float(np.max(uf) - np.min(uf))
        b = SHAPE_BOUND / u_half
        dt_min = float(np.min(np.diff(tf)))
        tau_lo = max(0.5 * dt_min, 1e-9)
        tau_hi = max(0.1 * (tf[-1] - tf[0]), 10 * tau_lo)
        if bounded:
            bounds = [(1e-9 * b, 2.0 * b), (0.0, 2.0 * b)]
        else:
            bounds = [(-b, b), (-b, b)]
        bounds.append((math.log(tau_lo), math.log(tau_hi)))
        if fit_h0:
            bounds.append((-u_half, u_half))
        gen = [0]

        def de_callback(*args, **kwargs):
            gen[0] += 1
            report("global", min(1.0, gen[0] / maxiter))

        from scipy.optimize import differential_evolution  # deferred, like lfilter
        de = differential_evolution(
            proj, bounds, seed=seed, popsize=popsize, maxiter=maxiter, tol=tol, polish=False,
            init="sobol", updating="immediate", workers=1, callback=de_callback)
        coef, _ = proj.solve(de.x)
        if coef is None or de.fun >= PENALTY:
            raise PiezoloopError("no finite model found: the data do not look like eq. (1)"
                                 + (" with a bounded Bouc-Wen set" if bounded else ""))
        d_p, A_bw = float(coef[0]), float(coef[1])
        y_offset = float(coef[3]) if fit_offset else 0.0
        if bounded:
            B_bw, G_bw = 0.5 * (de.x[0] + de.x[1]), 0.5 * (de.x[0] - de.x[1])
        else:
            B_bw = float(de.x[0])
            G_bw = float(de.x[1]) * (1.0 if A_bw >= 0 else -1.0)
        tau = math.exp(de.x[2])
        h0 = float(de.x[3]) * A_bw if fit_h0 else 0.0
        stats["global"] = {"nfev": int(de.nfev), "generations": int(de.nit),
                           "wall_s": time.perf_counter() - wall, "samples": m}
        report("global", 1.0)

        # (2) local stage: full simulator on every fit sample
        wall = time.perf_counter()
        start = {"d_p": d_p, "A_bw": A_bw, "B_bw": B_bw, "G_bw": G_bw, "tau": tau,
                 "y_offset": y_offset, "h0": h0, "S_bw": B_bw + G_bw, "D_bw": B_bw - G_bw}
        fitted = list(NAMES) + (["y_offset"] if fit_offset else []) + (["h0"] if fit_h0 else [])
        internal = [{"B_bw": "S_bw", "G_bw": "D_bw"}.get(k, k) if bounded else k
                    for k in fitted]
        spec = [(k, k in ("d_p", "A_bw", "tau") and start[k] > 0) for k in internal]
        fixed = {k: v for k, v in start.items()
                 if k not in fitted and k not in ("S_bw", "D_bw")}
        sim = _Simulation(tf, uf, yf, spec, fixed, substeps)
        theta0 = np.array([math.log(start[k]) if lg else start[k] for k, lg in spec])
        lo = np.full(theta0.size, -np.inf)
        hi = np.full(theta0.size, np.inf)
        for i, (k, lg) in enumerate(spec):
            if k in ("B_bw", "G_bw"):
                lo[i], hi[i] = -b, b
            elif k in ("S_bw", "D_bw"):
                lo[i], hi[i] = (1e-9 * b if k == "S_bw" else 0.0), 2.0 * b
            elif k == "tau":
                lo[i], hi[i] = math.log(tau_lo), math.log(tau_hi)
        theta0 = np.clip(theta0, lo, hi)
        it = [0]

        def counted(theta):
            it[0] += 1
            report("local", min(0.99, it[0] / 30))
            return sim(theta)

        jac = _threaded_jacobian(sim, pool) if pool else "2-point"
        from scipy.optimize import least_squares
        ls = least_squares(counted, theta0, jac=jac, bounds=(lo, hi), method="trf",
                           x_scale="jac", xtol=1e-12, ftol=LOCAL_FTOL, gtol=1e-12,
                           max_nfev=100)
        vals = sim.physical(ls.x)
        stats["local"] = {"nfev": int(sim.nfev), "njev": int(ls.njev or 0),
                          "wall_s": time.perf_counter() - wall, "status": int(ls.status)}
        report("local", 1.0)
    finally:
        if pool is not None:
            pool.shutdown()

    # (3) standard errors from the Jacobian at the optimum, chain rule to physical units
    J = ls.jac
    dof = max(n_fit - J.shape[1], 1)
    s2 = 2.0 * ls.cost / dof
    # d(physical)/d(internal): exp and (S, D) -> (B, G) are smooth, so central
    # differences of the map itself are exact to ~1e-10
    T = np.empty((len(fitted), ls.x.size))
    for j in range(ls.x.size):
        step = 1e-6 * max(1.0, abs(ls.x[j]))
        hi_x, lo_x = ls.x.copy(), ls.x.copy()
        hi_x[j] += step
        lo_x[j] -= step
        v_hi, v_lo = sim.physical(hi_x), sim.physical(lo_x)
        T[:, j] = [(v_hi[k] - v_lo[k]) / (2.0 * step) for k in fitted]
    try:
        cov = T @ (s2 * np.linalg.inv(J.T @ J)) @ T.T
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        se = np.full(len(fitted), np.inf)
    standard_errors = {k: float(s) for k, s in zip(fitted, se)}

    params = PlantParams(*(vals[k] for k in NAMES))
    y_model = simulate_model(t, u, params, vals["h0"], vals["y_offset"],
                             y[0] - vals["y_offset"], substeps)
    metrics = fit_metrics(yf, y_model[:n_fit])
    validation_record = None
    if validation_data is not None:
        yv_model = simulate_model(tv, uv, params, 0.0, vals["y_offset"],
                                  yv[0] - vals["y_offset"], substeps)
        validation_metrics = fit_metrics(yv, yv_model)
        validation_record = (tv, uv, yv, yv_model)
    elif n_fit < t.size:
        validation_metrics = fit_metrics(y[n_fit:], y_model[n_fit:])
    else:
        validation_metrics = None
    for mset in (metrics, validation_metrics):
        if mset is not None and not math.isfinite(mset["rmse_um"]):
            raise PiezoloopError("the identified model diverges on the data; the record may "
                                 "not follow eq. (1)")
    found = []
    if metrics["r2"] is None or metrics["r2"] < POOR_FIT_R2:
        r2 = "undefined (y is constant)" if metrics["r2"] is None else f"{metrics['r2']:.3g}"
        found.append(f"the identified model explains little of y (R^2 = {r2} on the fit "
                     "part): check the columns, their units (s, V, µm) and the sensor")
    # (4) diagnostics of a fit that may be good and wrong
    wall = time.perf_counter()
    if diagnose:
        # swapped columns first: they explain the other findings
        with np.errstate(all="ignore"):     # trial fits may overflow; they then do not count
            found += _swap_warnings(
                tf, uf, yf, tg, ug, yg, metrics["r2"],
                dict(seed=seed, fit_offset=fit_offset, substeps=substeps,
                     global_samples=global_samples, popsize=popsize,
                     maxiter=min(maxiter, 60), tol=tol, workers=workers))
        found += _bound_warnings(spec, ls.x, lo, hi, bounded, vals, b, tau_lo, tau_hi)
        with np.errstate(all="ignore"):
            if not fit_h0:
                found += _h0_warnings(proj, vals, fit_offset, bounded, u_half)
    stats["diagnostics_wall_s"] = time.perf_counter() - wall
    for text in found:
        warnings.warn(text, IdentificationWarning, stacklevel=2)
    stats["wall_s"] = stats["global"]["wall_s"] + stats["local"]["wall_s"]
    return IdentificationResult(
        params=params, h0=vals["h0"], y_offset=vals["y_offset"],
        standard_errors=standard_errors, metrics=metrics,
        validation_metrics=validation_metrics, boundedness=boundedness_class(params),
        stats=stats, t=t, u=u, y=y, y_model=y_model, n_fit=n_fit,
        validation_record=validation_record, warnings=tuple(found))


_UNITS = {"d_p": "µm/V", "A_bw": "µm/V", "B_bw": "1/V", "G_bw": "1/V", "tau": "s",
          "S_bw": "1/V", "D_bw": "1/V"}


def _bound_warnings(spec, x, lo, hi, bounded, vals, b, tau_lo, tau_hi):
    """A parameter at (within BOUND_FRACTION of) a bound of its search range.

    The bounds of the bounded class (``S_bw > 0``, ``D_bw >= 0`` under
    ``bounded``) are constraints the user asked for, not search ranges.
    """
    out = []
    for i, (name, _) in enumerate(spec):
        if not (math.isfinite(lo[i]) and math.isfinite(hi[i])):
            continue
        frac = (x[i] - lo[i]) / (hi[i] - lo[i])
        side = "lower" if frac <= BOUND_FRACTION else "upper" if frac >= 1 - BOUND_FRACTION else None
        if side is None or (bounded and side == "lower" and name in ("S_bw", "D_bw")):
            continue
        if name == "tau":
            value, rng = vals["tau"], f"[{tau_lo:.3g}, {tau_hi:.3g}] s (half a sample " \
                                      "interval to a tenth of the record)"
        elif name in ("S_bw", "D_bw"):
            value = vals["B_bw"] + (1 if name == "S_bw" else -1) * vals["G_bw"]
            rng = f"[0, {2 * b:.3g}] 1/V (20 / the input half-range)"
        else:
            value, rng = vals[name], f"[{-b:.3g}, {b:.3g}] 1/V (+-10 / the input half-range)"
        label = {"S_bw": "B_bw + G_bw", "D_bw": "B_bw - G_bw"}.get(name, name)
        out.append(f"{label} = {value:.4g} {_UNITS[name]} ends at the {side} bound of its "
                   f"search range {rng}: the optimum may lie outside it; check the units "
                   "(s, V, µm) and that the columns are t, u (input), y (position)")
    return out


def _h0_warnings(proj, vals, fit_offset, bounded, u_half):
    """With h0 fixed at 0: does freeing h0 explain the record much better?

    Refits the global stage's variable projection (same resampled record)
    with ``g0 = h0 / A_bw`` free, from the fitted shape parameters and the
    best ``g0`` of a grid, and compares the residual sums of squares: a
    warning needs both a large relative gain (:data:`H0_GAIN`) and an
    absolute one (:data:`H0_RMS_FRACTION`), so that a noise-free record
    from rest, whose tiny residual any extra parameter shrinks, passes.
    """
    from scipy.optimize import least_squares

    free = _Projection(proj.t, proj.u, proj.y, fit_offset, True, bounded)
    if bounded:
        z = [vals["B_bw"] + vals["G_bw"], vals["B_bw"] - vals["G_bw"]]
    else:
        z = [vals["B_bw"], vals["G_bw"] * (1.0 if vals["A_bw"] >= 0 else -1.0)]
    z = np.array(z + [math.log(vals["tau"]), 0.0])
    _, sse_fixed = free.solve(z)
    if sse_fixed is None or sse_fixed <= 0.0:
        return []
    grid = np.linspace(-u_half, u_half, 41)
    costs = []
    for g0 in grid:
        _, sse = free.solve(np.concatenate([z[:3], [g0]]))
        costs.append(np.inf if sse is None else sse)
    z[3] = grid[int(np.argmin(costs))]

    def residual(zz):
        X = free.columns(zz)
        if X is None:
            return np.full(free.y.size, 1e6)
        coef, *_ = np.linalg.lstsq(X, free.y, rcond=None)
        return free.y - X @ coef

    try:
        fit = least_squares(residual, z, method="lm", max_nfev=200, x_scale="jac")
        z_free = fit.x
    except (ValueError, np.linalg.LinAlgError):
        z_free = z
    coef, sse_free = free.solve(z_free)
    if sse_free is None or min(costs) < sse_free:
        sse_free, z_free = min(costs), z
        coef, _ = free.solve(z_free)
    ratio = sse_free / sse_fixed
    removed_rms = math.sqrt(max(sse_fixed - sse_free, 0.0) / free.y.size)
    span = float(np.max(free.y) - np.min(free.y))
    if not (ratio < H0_GAIN and removed_rms > H0_RMS_FRACTION * span) or coef is None:
        return []
    h0 = float(z_free[3] * coef[1])
    return [f"the record seems to start mid-loop (h(0) != 0): a fit with h0 free leaves "
            f"{100 * ratio:.2g} % of the residual of h0 = 0 (h0 about {h0:.3g} µm), so the "
            "parameters fitted with h0 = 0 are biased; rerun with --fit-h0 (fit_h0=True)"]


SWAP_GAIN = 0.5
"""The swapped assignment must leave less than this fraction of the given one's
normalised residual to confirm a lag that says the columns are swapped."""


def input_lag(u, y):
    """Delay of ``y`` behind ``u`` in samples (uniform sampling), to a fraction of one.

    The peak of ``|c(k)|``, ``c`` the cross-correlation of ``u`` and ``y``
    (means removed), over ``|k| <= n/20``, refined by a parabola through it
    and its neighbours; positive when ``y`` follows ``u``. Insensitive to the
    sign and the units of either signal. NaN when the peak is at the edge.
    """
    du, dy = u - np.mean(u), y - np.mean(y)
    n = du.size
    size = 1 << int(math.ceil(math.log2(2 * n)))
    c = np.fft.irfft(np.conj(np.fft.rfft(du, size)) * np.fft.rfft(dy, size), size)
    max_lag = max(2, n // 20)
    lags = np.concatenate([np.arange(-max_lag, 0), np.arange(0, max_lag + 1)])
    vals = np.abs(np.concatenate([c[-max_lag:], c[:max_lag + 1]]))
    k = int(np.argmax(vals))
    if k == 0 or k == vals.size - 1:
        return math.nan
    a, b0, cc = vals[k - 1], vals[k], vals[k + 1]
    denom = a - 2 * b0 + cc
    return float(lags[k] + (0.5 * (a - cc) / denom if denom != 0 else 0.0))


def _swap_warnings(tf, uf, yf, tg, ug, yg, r2_given, options):
    """Are u and y swapped? The input lags the output, and eq. (1) fits better swapped.

    The position y of eq. (1) lags the voltage u: (1b) is a first-order lag
    and a counter-clockwise hysteresis loop (h lags u) adds phase lag, so
    :func:`input_lag` of the (resampled) fit part is positive on a genuine
    record. A negative one beyond :data:`LAG_SAMPLES` is confirmed by
    identifying the fit part swapped (y as the input; at most 60
    generations, no diagnostics): its ``1 - R^2`` must be below
    :data:`SWAP_GAIN` times the given one's. A stage whose hysteresis leads
    (a Bouc-Wen set outside the bounded class can) thus does not warn, as
    the swapped model fits it worse.
    """
    delay = input_lag(ug, yg)
    if not delay < -LAG_SAMPLES or r2_given is None:
        return []
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            swapped = identify(tf, yf, uf, validate=0.0, diagnose=False, **options)
    except PiezoloopError:
        return []
    r2_swapped = swapped.metrics["r2"]
    if r2_swapped is None or not (1.0 - r2_swapped) < SWAP_GAIN * (1.0 - r2_given):
        return []
    return [f"the input column lags the output column by {-delay * (tg[1] - tg[0]):.3g} s and "
            f"eq. (1) fits the columns swapped better (R^2 {r2_swapped:.6f} against "
            f"{r2_given:.6f}): u and y look swapped; check the columns "
            "(--columns t=...,u=<voltage, V>,y=<position, µm>)"]


def figures(result):
    """Measured against modelled: (u, y) loops, time series, residuals.

    Parameters
    ----------
    result : IdentificationResult

    Returns
    -------
    list of matplotlib.figure.Figure
        Loops (y in µm against u in V), the time series of y (µm) against t
        (s), and the residuals y - y_model (µm); the held-out part in its own
        colour.
    """
    from matplotlib.figure import Figure

    t, u, y, y_m, n = result.t, result.u, result.y, result.y_model, result.n_fit
    parts = [("fit", slice(0, n), "C0")]
    if n < t.size:
        parts.append(("held out", slice(n, t.size), "C2"))
    records = [(t, u, y, y_m, parts)]
    if result.validation_record is not None:
        tv, uv, yv, yv_m = result.validation_record
        records.append((tv, uv, yv, yv_m, [("validation file", slice(0, tv.size), "C2")]))

    loops = Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = loops.add_subplot()
    for tt, uu, yy, mm, pp in records:
        for label, sl, colour in pp:
            ax.plot(uu[sl], yy[sl], ".", ms=1, color=colour, alpha=0.4, label=f"measured ({label})")
            ax.plot(uu[sl], mm[sl], "-", lw=0.6, color="k", alpha=0.6)
    ax.plot([], [], "-", color="k", label="model")
    ax.set(xlabel="u (V)", ylabel="y (µm)", title="hysteresis loops: measured and model")
    ax.legend(markerscale=8)

    series = Figure(figsize=(8.0, 4.8), layout="constrained")
    ax = series.add_subplot()
    for tt, uu, yy, mm, pp in records[:1]:
        for label, sl, colour in pp:
            ax.plot(tt[sl], yy[sl], "-", lw=0.8, color=colour, label=f"measured ({label})")
        ax.plot(tt, mm, "--", lw=0.6, color="k", label="model")
    ax.set(xlabel="t (s)", ylabel="y (µm)", title="position: measured and model")
    ax.legend()

    resid = Figure(figsize=(8.0, 4.8), layout="constrained")
    ax = resid.add_subplot()
    for tt, uu, yy, mm, pp in records:
        for label, sl, colour in pp:
            ax.plot(tt[sl], yy[sl] - mm[sl], "-", lw=0.5, color=colour, label=label)
    ax.set(xlabel="t (s)", ylabel="y - y_model (µm)", title="residuals")
    ax.legend()
    return [loops, series, resid]
