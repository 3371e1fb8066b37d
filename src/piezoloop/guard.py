"""Run-time guards: options, memory, fixed-step stability, divergence kind, interrupts.

What keeps a run from being silently wrong, from exhausting memory, or from
ignoring Ctrl-C. :func:`piezoloop.run`, :func:`piezoloop.batch.run_long`
and :func:`piezoloop.batch.monte_carlo` call these before and around the
kernels of ``_kernels.py``; nothing here changes a number those compute.

* Tolerances: ``rtol`` and ``atol`` finite and > 0; ``rtol >= RTOL_MIN`` and
  ``atol >= ATOL_MIN`` (100 machine epsilons; below that an error-controlled
  step can never pass and the solver grinds or collapses).
* Memory: a record needs ``rows x RECORD_COLUMNS x 8`` bytes; a call that
  would need more than :func:`memory_limit` is refused before allocating.
* Fixed steps: the closed loop's eigenvalues, from a forward-difference
  Jacobian of ``closed_loop_rhs`` at the initial state and along the first
  ``STABILITY_PROBE_S`` seconds (states from ode5 at a fine step, the run's own
  compiled kernel), against the stability polynomial of the
  tableau (``ButcherTableau.step_limit``). A step clearly beyond the limit is
  refused; a fixed-step run that blows up anyway is re-checked with the
  L-stable ``stiff`` solver and reported as ``kind="solver"`` when that keeps
  the same loop bounded.
* Interrupts: fixed-step runs go to the kernel in chunks of at most
  ``FIXED_CHUNK_EVALUATIONS`` right-hand-side evaluations (bit for bit the
  one-call run), adaptive and stiff runs in a worker thread, so SIGINT and
  SIGTERM handlers run within a fraction of a second.

Units: µm, V, s.
"""

import math
import numbers
import os
import re
import threading
import warnings

import numpy as np

from . import _kernels as K
from .integrate import DORMAND_PRINCE, FIXED_SOLVERS
from .params import PiezoloopError, real

EPS = float(np.finfo(float).eps)
RTOL_MIN = 100 * EPS
"""Smallest accepted ``rtol`` (100 machine epsilons, 2.2e-14)."""
ATOL_MIN = 100 * EPS
"""Smallest accepted ``atol`` in µm or V (100 machine epsilons of 1 µm or 1 V):
the state's components are of order 1-100 and cross zero, where a smaller
absolute tolerance asks for more than float64 holds."""

GIB = 2.0 ** 30
MEMORY_LIMIT_ENV = "PIEZOLOOP_MEMORY_LIMIT"
"""Environment variable overriding :func:`memory_limit` (bytes, or ``"8GiB"``, ``"500MB"``)."""
MEMORY_FRACTION = 0.5
MEMORY_CAP = 4 * GIB
"""Default limit: ``min(MEMORY_CAP, MEMORY_FRACTION * available memory)``."""
RECORD_COLUMNS = 1 + K.N_STATE + K.N_OUT
"""float64 columns of a record: t, the state ``z`` and the law's outputs."""

STABILITY_PROBE_S = 0.05
"""Seconds of the run whose states the fixed-step stability check samples."""
STABILITY_PROBE_POINTS = 11
STABILITY_PROBE_STEP = 2e-5
"""Largest ode5 step (s) of the probe whose states the stability check linearises about
(2,500 steps over ``STABILITY_PROBE_S``, about 1 ms; stable for eigenvalues up to about
1.6e5 1/s, beyond which the stiff solver probes)."""
STABILITY_MARGIN = 1.1
"""A fixed step is refused when it exceeds the stability limit by this factor."""
JACOBIAN_REL_STEP = 1e-7

FIXED_CHUNK_EVALUATIONS = 2_000_000
"""Right-hand-side evaluations per fixed-step kernel call (about 0.1 s here)."""
JOIN_POLL_S = 0.05


class SolverFailureWarning(UserWarning):
    """A run stopped because the solver failed, not because the loop diverged."""


# --- options ----------------------------------------------------------------------------------

def positive_real(name, value):
    """``float(value)``, refusing anything but a finite real number > 0."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise PiezoloopError(f"{name} must be a finite number > 0, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise PiezoloopError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def check_bound(bound):
    """The divergence bound as a float: a number > 0, ``inf`` for none (NaN refused).

    The same check for every loop (``api.run``, the sampled-data loop, the
    baselines): a bound <= 0 would report a healthy run as diverged at t = 0.
    """
    if isinstance(bound, (bool, np.bool_)) or not isinstance(bound, numbers.Real) \
            or not bound > 0:    # False for NaN too
        raise PiezoloopError(f"bound must be a number > 0 (inf: no bound), got {bound!r}")
    return float(bound)


def check_metrics_from(metrics_from):
    """The start of the metric window (s) as a finite float (``params.real``)."""
    return real("metrics_from", metrics_from)


def check_tolerance(name, value):
    """One validated tolerance (``name`` is "rtol" or "atol"); see :func:`check_tolerances`."""
    v = positive_real(name, value)
    if name == "rtol" and v < RTOL_MIN:
        raise PiezoloopError(f"rtol = {v:g} is below what float64 can deliver; "
                             f"use rtol >= {RTOL_MIN:.3g} (100 machine epsilons)")
    if name == "atol" and v < ATOL_MIN:
        raise PiezoloopError(f"atol = {v:g} is below what float64 can deliver on states of "
                             f"order 1 µm or 1 V; use atol >= {ATOL_MIN:.3g}")
    return v


def check_tolerances(rtol, atol):
    """Validated ``(rtol, atol)`` of an error-controlled solver.

    Raises
    ------
    PiezoloopError
        Unless both are finite and > 0 with ``rtol >= RTOL_MIN`` and
        ``atol >= ATOL_MIN``: a step can never meet a tolerance float64 cannot
        resolve, so the solver would grind (``rtol = 1e-20`` never returns) or
        collapse (``atol = 1e-30``: 40 s, then "step size collapsed").
    """
    return check_tolerance("rtol", rtol), check_tolerance("atol", atol)


def check_record_interval(name, interval, t_end):
    """Refuse a recording interval longer than the horizon (one sample, no metrics)."""
    if interval > t_end * (1 + 1e-12):
        raise PiezoloopError(f"{name} = {interval:g} s exceeds t_end = {t_end:g} s: only the "
                             "initial state would be recorded; use a recording interval "
                             "<= t_end")


# --- memory -----------------------------------------------------------------------------------

_UNITS = {"": 1, "k": 1e3, "m": 1e6, "g": 1e9, "t": 1e12,
          "ki": 2 ** 10, "mi": 2 ** 20, "gi": 2 ** 30, "ti": 2 ** 40}


def parse_bytes(value, name=MEMORY_LIMIT_ENV):
    """Bytes from a number or a string such as ``"8GiB"``, ``"500MB"``, ``"2e9"``."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return positive_real(name, value)
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([kKmMgGtT]?[iI]?)[bB]?\s*",
                     str(value))
    if m is None or m.group(2).lower() not in _UNITS:
        raise PiezoloopError(f"{name} must be a size in bytes such as 8GiB or 500MB, "
                             f"got {value!r}")
    return positive_real(name, float(m.group(1)) * _UNITS[m.group(2).lower()])


def usable_cores():
    """The cores this process may run on (its CPU affinity; ``os.cpu_count()`` off Linux):
    the default size of every thread pool of the package."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def memory_limit(limit=None):
    """Bytes one call may allocate for its record or table, and where that figure comes from.

    Parameters
    ----------
    limit : float or str, optional
        Explicit limit (bytes, or ``"8GiB"``); else the environment variable
        ``PIEZOLOOP_MEMORY_LIMIT``; else ``min(4 GiB, half the available
        memory)`` (``psutil.virtual_memory().available``).

    Returns
    -------
    (float, str)
    """
    if limit is not None:
        return parse_bytes(limit, "memory_limit"), "memory_limit"
    env = os.environ.get(MEMORY_LIMIT_ENV)
    if env:
        return parse_bytes(env), f"{MEMORY_LIMIT_ENV}={env}"
    import psutil
    available = psutil.virtual_memory().available
    return (min(MEMORY_CAP, MEMORY_FRACTION * available),
            f"the default: half the available memory, at most {MEMORY_CAP / GIB:g} GiB; "
            f"set memory_limit= or {MEMORY_LIMIT_ENV} to change it")


def check_memory(n_bytes, what, way_out, limit=None):
    """Refuse, before allocating, a call needing more than :func:`memory_limit` bytes."""
    lim, source = memory_limit(limit)
    if n_bytes > lim:
        raise PiezoloopError(f"{what} needs {n_bytes / GIB:.3g} GiB, above the memory limit "
                             f"of {lim / GIB:.3g} GiB ({source}); {way_out}")


def record_bytes(rows):
    """Bytes of a record of ``rows`` rows (t, state, outputs; float64)."""
    return float(rows) * RECORD_COLUMNS * 8


def check_record_memory(rows, dt_record, limit=None, suggest_run_long=True):
    """Refuse a record of ``rows`` rows at interval ``dt_record`` s that exceeds the limit."""
    lim, _ = memory_limit(limit)
    n_bytes = record_bytes(rows)
    if n_bytes <= lim:
        return
    way_out = f"record less often (record_dt >= {math.ceil(n_bytes / lim) * dt_record:.3g} s fits)"
    if suggest_run_long:
        way_out += " or use piezoloop.batch.run_long, which keeps only a decimated record"
    check_memory(n_bytes, f"a record of {rows:,} rows x {RECORD_COLUMNS} columns x 8 bytes",
                 way_out, limit)


# --- fixed-step stability ---------------------------------------------------------------------

def closed_loop_jacobian(t, z, P, law):
    """Forward-difference Jacobian (1/s) of ``closed_loop_rhs`` at ``(t, z)``.

    One-sided like the stiff kernel's, so a kink of the law (``|u_dot|``,
    ``sgn``) gives one branch's slope rather than a mean of two.
    """
    n = z.shape[0]
    f0, f, out = np.empty(n), np.empty(n), np.empty(K.N_OUT)
    K.closed_loop_rhs(t, z, P, law, f0, out)
    J = np.empty((n, n))
    for j in range(n):
        h = JACOBIAN_REL_STEP * max(1.0, abs(z[j]))
        zp = z.copy()
        zp[j] += h
        K.closed_loop_rhs(t, zp, P, law, f, out)
        # a degenerate plant (tau = 1e-300) gives f = inf: J holds NaN then,
        # which the stability check reads as "no limit known", without a warning
        with np.errstate(invalid="ignore", over="ignore"):
            J[:, j] = (f - f0) / h
    return J


def probe_states(scenario, t_end, bound, stiff=False):
    """``(t, z, P, dt)``: ``STABILITY_PROBE_POINTS`` states over ``STABILITY_PROBE_S`` s.

    From ode5 at a step ``dt`` of at most ``STABILITY_PROBE_STEP``, whatever the step
    being checked: the run's own compiled kernel, so the check compiles nothing more
    (the stiff probe it used before cost a cold start about 150 s). With ``stiff``
    (``dt`` is then NaN), from the L-stable ``stiff`` kernel, for the loops too fast
    for that step (:func:`fixed_step_limit` decides). Stops early where the loop
    diverges.
    """
    P = scenario.model_loop()
    t_p = min(t_end, STABILITY_PROBE_S)
    n = STABILITY_PROBE_POINTS
    rec_t, rec_z, rec_o = np.empty(n), np.empty((n, K.N_STATE)), np.empty((n, K.N_OUT))
    z0, z_end = scenario.initial.to_state(), np.empty(K.N_STATE)
    if stiff:
        dt = math.nan
        n_done, _, _ = K.integrate_stiff(
            z0, 0.0, t_p, t_p / (n - 1), n, 1e-6, 1e-6, 1e-6, t_p, 100_000, P,
            scenario.law, float(bound), 0.0, rec_t, rec_z, rec_o, z_end, np.zeros(4),
            np.zeros(5))
    else:
        every = max(1, int(math.ceil(t_p / (n - 1) / STABILITY_PROBE_STEP)))
        dt = t_p / ((n - 1) * every)
        n_done, status, _ = K.integrate_fixed(
            z0, 0.0, dt, (n - 1) * every, every, *DORMAND_PRINCE.stages, P,
            scenario.law, float(bound), rec_t, rec_z, rec_o, z_end, 0)
        if status != K.STATUS_OK:
            dt = math.inf   # the probe's own step failed, or the loop diverges: ask stiff
    return rec_t[:max(n_done, 1)], rec_z[:max(n_done, 1)], P, dt


def _probe_eigenvalues(scenario, t_end, bound, stiff):
    """Eigenvalues (1/s) of the loop linearised at each probed state (rows); the probe's step."""
    ts, zs, P, dt = probe_states(scenario, t_end, bound, stiff)
    jacobians = [closed_loop_jacobian(t, z, P, scenario.law) for t, z in zip(ts, zs)]
    # a parameter at the edge of float64 (tau = 1e-300) gives an infinite slope:
    # no eigenvalue to judge the step by there, and the run reports what follows
    jacobians = [J for J in jacobians if np.isfinite(J).all()]
    eig = np.array([np.linalg.eigvals(J) for J in jacobians]) if jacobians else None
    return eig, dt


STEP_LIMIT_CACHE_SIZE = 256
"""Loops whose :func:`fixed_step_limit` is kept (:data:`_STEP_LIMITS`)."""
_STEP_LIMITS = {}
_STEP_LIMITS_LOCK = threading.Lock()


def _floats(record):
    """The floats of a nested record (``_kernels.Loop``), depth first."""
    out = []
    for v in record:
        if isinstance(v, tuple):
            out.extend(_floats(v))
        else:
            out.append(v)
    return out


def _step_limit_key(scenario, solver, t_end, bound):
    """Everything :func:`fixed_step_limit` reads, as a hashable key.

    The probe integrates ``scenario.model_loop()`` with ``scenario.law`` from
    ``scenario.initial`` over ``min(t_end, STABILITY_PROBE_S)`` within ``bound``, and
    linearises ``closed_loop_rhs`` on the same record: the limit is a function of these
    numbers (their bytes: 0.0 and -0.0 differ) and of the module's probe constants,
    nothing else.
    """
    record = np.array(_floats(scenario.model_loop()), dtype=float).tobytes()
    z0 = np.ascontiguousarray(scenario.initial.to_state(), dtype=float).tobytes()
    return (solver, int(scenario.law), record, z0, float(min(t_end, STABILITY_PROBE_S)),
            float(bound), STABILITY_PROBE_S, STABILITY_PROBE_POINTS, STABILITY_PROBE_STEP,
            JACOBIAN_REL_STEP)


def fixed_step_limit(scenario, solver, t_end=math.inf, bound=1e6):
    """Stability limit of a fixed-step ``solver`` on this loop, s, and the eigenvalue setting it.

    The answer is kept per loop (:func:`_step_limit_key`: the loop record, the law, the initial
    state, the probed horizon and the bound, at most ``STEP_LIMIT_CACHE_SIZE`` loops), so
    the repeated runs of one loop (a study, a benchmark, ``dt`` changed) probe it once:
    the probe, eleven Jacobians and their eigenvalues cost about 3.6 ms of a 10 s ode5
    ``pl.simulate`` (docs/performance.md). Same function of the same numbers, so the
    same answer (``tests/test_reliability_run.py``).

    Each probed state gives the largest step under which no decaying mode of
    the linearised loop grows (``ButcherTableau.step_limit``); the limit is
    the median over the probe, so that an instant where the law's kinks make
    the Jacobian meaningless (set 4 at t = 0) neither refuses nor excuses a step.
    The states come from ode5 at a fine step; where that step is not within half
    ode5's own limit at every probed state (or the probe left the bound), they
    come from the stiff solver instead, so no probe is judged by states its own
    instability made.

    Returns
    -------
    (float, complex)
        ``(inf, nan)`` when no mode decays.
    """
    key = _step_limit_key(scenario, solver, t_end, bound)
    hit = _STEP_LIMITS.get(key)
    if hit is None:
        hit = _fixed_step_limit(scenario, solver, t_end, bound)
        with _STEP_LIMITS_LOCK:
            if len(_STEP_LIMITS) >= STEP_LIMIT_CACHE_SIZE:
                _STEP_LIMITS.pop(next(iter(_STEP_LIMITS)))   # the oldest loop
            _STEP_LIMITS[key] = hit
    return hit


def _fixed_step_limit(scenario, solver, t_end, bound):
    """:func:`fixed_step_limit` computed (no cache)."""
    tab = FIXED_SOLVERS[solver]
    eig, dt = _probe_eigenvalues(scenario, t_end, bound, stiff=False)
    limits = None
    if eig is not None and math.isfinite(dt):
        probe_limits = DORMAND_PRINCE.step_limit(eig)
        if probe_limits.min() >= 2.0 * dt:
            # ode5 is the probe's own method: its limits are the answer, not computed twice
            limits = probe_limits if tab is DORMAND_PRINCE else None
        else:
            dt = math.inf
    if not math.isfinite(dt):
        eig, _ = _probe_eigenvalues(scenario, t_end, bound, stiff=True)
    if eig is None:
        return math.inf, complex("nan")
    if limits is None:
        limits = tab.step_limit(eig)
    per_point = limits.min(axis=1)
    k = int(np.argsort(per_point, kind="stable")[len(per_point) // 2])
    if not math.isfinite(per_point[k]):
        return math.inf, complex("nan")
    return float(per_point[k]), complex(eig[k][np.argmin(limits[k])])


def _nice_step(limit):
    """A round step a little below ``limit``: 1, 2 or 5 times a power of ten."""
    x = 0.9 * limit
    p = 10.0 ** math.floor(math.log10(x))
    return max(m for m in (1.0, 2.0, 5.0) if m * p <= x) * p


def step_limit_text(solver, dt, limit, lam):
    boundary = FIXED_SOLVERS[solver].real_stability_boundary
    return (f"step dt = {dt:g} s exceeds the stability limit of {solver} for this loop, about "
            f"{limit:.3g} s (closed-loop eigenvalue {lam.real:.4g}{lam.imag:+.4g}j 1/s: "
            f"dt |lambda| = {dt * abs(lam):.3g}, while {solver} is stable up to "
            f"{boundary:.3g} on the negative real axis); use dt <= {_nice_step(limit):g} s "
            "or solver='stiff'")


def check_fixed_step(scenario, solver, dt, t_end, bound=1e6):
    """Refuse a fixed step clearly beyond the method's stability limit; return the limit (s).

    Raises
    ------
    PiezoloopError
        When ``dt > STABILITY_MARGIN * limit``: the run would blow up (or
        ring) from the solver, and its divergence would read as the law's.
    """
    limit, lam = fixed_step_limit(scenario, solver, t_end, bound)
    if dt > STABILITY_MARGIN * limit:
        raise PiezoloopError(step_limit_text(solver, dt, limit, lam))
    return limit


def classify_divergence(scenario, status, t_stop, t_end, solver, dt, bound, reason):
    """``(kind, reason)`` of a run that stopped with ``status``: kind "loop" or "solver".

    A step collapse or an exhausted step budget is the solver's. A fixed-step
    run that left the bound is the loop's only if the L-stable, error
    controlled ``stiff`` solver diverges too, within ``2 t_stop + 1`` s
    (the published law: ode5 at 0.58 s, stiff at 0.59 s); if that keeps the
    loop bounded, the step was the cause.
    """
    if status in (K.STATUS_STEP_COLLAPSE, K.STATUS_MAX_STEPS):
        return "solver", f"solver failure: {reason} at t = {t_stop:.6g} s"
    if solver not in FIXED_SOLVERS:
        return "loop", reason
    t_ref = min(t_end, 2.0 * t_stop + 1.0)
    _, ref_status, _ = call_interruptibly(
        K.integrate_stiff, scenario.initial.to_state(), 0.0, t_ref, t_ref, 2, 1e-6, 1e-6, 1e-6,
        t_ref, 10_000_000, scenario.model_loop(), scenario.law, float(bound), 0.0,
        np.empty(0), np.empty((0, K.N_STATE)), np.empty((0, K.N_OUT)), np.empty(K.N_STATE),
        np.zeros(4), np.zeros(5))
    if ref_status != K.STATUS_OK:
        return "loop", reason
    limit, lam = fixed_step_limit(scenario, solver, t_end, bound)
    why = (step_limit_text(solver, dt, limit, lam) if dt > limit else
           f"step dt = {dt:g} s is too large for this loop; use a smaller dt or solver='stiff'")
    return "solver", (f"solver instability: {solver} left the bound at t = {t_stop:.6g} s "
                      f"({reason}) while the stiff solver keeps the same loop bounded to "
                      f"t = {t_ref:g} s; {why}")


def warn_solver_failure(reason, stacklevel=3):
    warnings.warn(reason, SolverFailureWarning, stacklevel=stacklevel)


# --- interruptible drivers --------------------------------------------------------------------

def call_interruptibly(kernel, *args):
    """``kernel(*args)`` in a worker thread while the main thread waits for signals.

    The kernels release the GIL (``nogil=True``), so a KeyboardInterrupt (or
    whatever a SIGTERM handler raises) reaches the caller within
    ``JOIN_POLL_S``. The worker is a daemon thread: it cannot be stopped
    and finishes its kernel call in the background, but it does not hold up
    the interpreter's exit. Called off the main thread, runs in place.
    """
    if threading.current_thread() is not threading.main_thread():
        return kernel(*args)
    box = {}

    def work():
        try:
            box["out"] = kernel(*args)
        except BaseException as exc:  # re-raised in the caller
            box["exc"] = exc

    worker = threading.Thread(target=work, name="piezoloop-kernel", daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(JOIN_POLL_S)
    if "exc" in box:
        raise box["exc"]
    return box["out"]


def integrate_fixed_chunked(z0, t0, dt, n_steps, every, a, b, c, P, law,
                            bound, rec_t, rec_z, rec_o, z_end, chunk_steps=None, on_chunk=None,
                            **kernel_kw):
    """``K.integrate_fixed`` in calls of at most ``chunk_steps`` steps, same arguments and bits.

    Between calls Python runs its signal handlers, so Ctrl-C stops a long run
    within one chunk. Each call continues the global step count
    (``step0``), so the time grid ``t0 + k dt`` and every recorded bit equal
    the one-call run (``tests/test_reliability_run.py``). Calls that start
    on a recording step write straight into ``rec_*`` (their first row
    rewrites the last row of the previous call with the same bits); calls
    between two recording steps keep only their end row, when it is one.

    Parameters
    ----------
    chunk_steps : int, optional
        Steps per call; default ``FIXED_CHUNK_EVALUATIONS // stages``.
    on_chunk : callable, optional
        Called with the number of steps done after each call.
    **kernel_kw
        Further keyword arguments of ``K.integrate_fixed``, passed to every call.

    Returns
    -------
    (n_rec, status, t_end, n_calls)
        As ``K.integrate_fixed``, plus the number of kernel calls.
    """
    if chunk_steps is None:
        chunk_steps = max(1, FIXED_CHUNK_EVALUATIONS // len(b))
    chunk_steps = max(1, int(chunk_steps))
    if n_steps <= chunk_steps:
        # step0 always passed (an int): an omitted one would compile the driver once more
        n, status, t = K.integrate_fixed(z0, t0, dt, n_steps, every, a, b, c, P, law, bound,
                                         rec_t, rec_z, rec_o, z_end, 0, **kernel_kw)
        if on_chunk is not None:
            on_chunk(n_steps)
        return n, status, t, 1
    z = np.array(z0, dtype=float)
    s_t, s_z, s_o = np.empty(2), np.empty((2, len(z0))), np.empty((2, K.N_OUT))
    done, n_rec, calls = 0, 1, 0
    status, t = K.STATUS_OK, t0
    while done < n_steps and status == K.STATUS_OK:
        left = n_steps - done
        row = done // every
        if done % every == 0 and left >= every and chunk_steps >= every:
            # (a) whole recording intervals, straight into the record from row `row`
            m = min(chunk_steps // every, left // every) * every
            n, status, t = K.integrate_fixed(
                z, t0, dt, m, every, a, b, c, P, law, bound,
                rec_t[row:], rec_z[row:], rec_o[row:], z_end, step0=done, **kernel_kw)
            n_rec = row + n
        else:
            # (b) part of one interval: record only the call's ends, keep the end if recorded
            m = min(chunk_steps, (row + 1) * every - done, left)
            n, status, t = K.integrate_fixed(
                z, t0, dt, m, m, a, b, c, P, law, bound,
                s_t, s_z, s_o, z_end, step0=done, **kernel_kw)
            if done == 0:
                rec_t[0], rec_z[0], rec_o[0] = s_t[0], s_z[0], s_o[0]
            if n == 2 and (done + m) % every == 0:
                rec_t[row + 1], rec_z[row + 1], rec_o[row + 1] = s_t[1], s_z[1], s_o[1]
                n_rec = row + 2
        calls += 1
        done += m
        z[:] = z_end
        if on_chunk is not None:
            on_chunk(done)
    return n_rec, status, t, calls
