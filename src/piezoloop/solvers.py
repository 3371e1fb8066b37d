"""Generic compiled solvers: one driver per method for every system that is a record (issue 16).

A *system* is a ``typing.NamedTuple`` of its parameters (a record passed by value, its
fields read by name: no slot constants). A block registers its equations once, for its
record class, with :func:`register`::

    class Decay(NamedTuple):
        rate: float

    @njit(**JIT)
    def _decay_rhs(s, t, z, mem, dz):      # dz = f(t, z); mem: the discrete memory
        dz[0] = -s.rate * z[0]

    @njit(**JIT)
    def _decay_update(s, t, z, mem, out):  # after each accepted step (and at t0)
        out[0] = z[0]                      # the recorded outputs

    register(Decay, _decay_rhs, _decay_update)

    @njit(cache=True)                      # in the block's own module (see below)
    def simulate_decay(s, z0, dt, n_steps, every, mem, n_out, a, b, c):
        return rk_fixed(s, z0, 0.0, dt, n_steps, every, mem, n_out, a, b, c)

The drivers (:func:`fixed`, any explicit tableau of ``integrate.FIXED_SOLVERS``, the
``ode5`` of Simulink among them, and :func:`rk_fixed`, its allocating front; :func:`dopri`,
Dormand-Prince 5(4) with step control; :func:`rosenbrock`, the stiff driver, for any
Rosenbrock tableau given as data, with :func:`rosenbrock_grid`, its allocating front) call
:func:`rhs`, :func:`update` and :func:`outputs` (the stiff driver also :func:`jacobian`
and :func:`dense`, its two hooks: a record's exact Jacobian or :func:`fd_jacobian`, and what
a grid point of the dense output is worth to it), whose implementation numba picks at compile time from the record's class
(an ``@overload`` per class), so a driver compiled for one system holds that system's
equations and nothing else, and no call goes through a function pointer. The overloads
carry LLVM's ``alwaysinline`` (``_jit.ASSEMBLER``): the registered functions are pasted
into the stage loop, with no call and no reference count around their array arguments.
Every driver (:func:`fixed`, :func:`rk_fixed`, :func:`rosenbrock`, :func:`rosenbrock_grid`,
:func:`adaptive`) is pasted into its cached wrapper at the numba IR level
(``inline="always"``): a driver compiled apart is linked into each wrapper, whose
finalisation has LLVM optimise the whole linked loop once more (measured: docs/performance.md,
"The generic fixed-step driver" and "The generic drivers' compile cost"). So one wrapper
should serve every tableau of a method family: ``_kernels.integrate_rosenbrock`` takes the
Rosenbrock tableau as data (:func:`rosenbrock_tableau`), one compilation per record type for
Rodas5P, Rodas5 and Rodas4.

``args`` is what the registered functions take besides the record and pass through the
driver untouched: the letters' discrete memory (an array ``update`` writes and ``rhs``
reads), the continuous loop's law code (``_kernels``).

``update`` is the *discrete* part of a loop, run once per accepted (major) step, as
Simulink runs its Memory and Derivative blocks: it may write the array ``args``, which
``rhs`` reads during the next step (a held previous-step value, a sampled input), and
it writes the recorded outputs ``out`` (any algebraic signal: a command, an estimate).
``outputs`` completes ``out`` at the recorded times only; a system whose outputs come
with its right-hand side (the continuous loop's assembler returns the law's values)
evaluates ``f(t, z)`` into ``K[0]`` there and returns True, and :func:`fixed` takes that
row as the next step's first stage (first-same-as-last, valid because such a system
registers no ``update`` that could change ``args``).

**Why the wrapper lives in the block's module.** numba cannot cache a function that
receives another compiled function as an argument ("dynamic globals"), and a driver
cached here would be keyed by the record type only: edited equations in the block's
module would load the old machine code. So the drivers are not cached themselves; the
block's module compiles a two-line cached wrapper, whose cache holds the driver and the
equations together, and whose import closure (``_numba_cache``) includes both files.
No library offers this (scipy's ``solve_ivp`` calls Python per stage, 30-100x slower
on these loops, and has no discrete-memory hook; ``numbakit-ode`` is unmaintained).

Status codes are those of the continuous kernels: ``STATUS_OK`` (0),
``STATUS_NONFINITE`` (1, a non-finite state: the run stops and the rows after it are
not written), ``STATUS_BOUND`` (2, a state beyond ``bound``), ``STATUS_STEP_COLLAPSE``
(3, :func:`dopri` only), ``STATUS_MAX_STEPS`` (4).
"""

import math

import numpy as np
from numba import njit, types
from numba.extending import overload

from ._jit import ASSEMBLER, INLINE, JIT
from .integrate import DORMAND_PRINCE

STATUS_OK, STATUS_NONFINITE, STATUS_BOUND, STATUS_STEP_COLLAPSE, STATUS_MAX_STEPS = \
    0, 1, 2, 3, 4
DBL_MAX = float(np.finfo(np.float64).max)

_DRIVER = dict(cache=False, nogil=True)   # compiled into each block's cached wrapper
_DRIVER_INLINE = dict(_DRIVER, inline="always")
_GLUE = dict(ASSEMBLER, cache=False)      # the per-record overloads: pasted by LLVM
_HELPER = dict(JIT, cache=False)          # compiled into (and cached with) the wrappers
_LEAF = dict(INLINE, cache=False)

ODE5 = (np.ascontiguousarray(DORMAND_PRINCE.a), np.ascontiguousarray(DORMAND_PRINCE.b),
        np.ascontiguousarray(DORMAND_PRINCE.c))
"""``(a, b, c)`` of ``ode5`` (Dormand-Prince's fifth-order solution at fixed step)."""

_DP_A = np.ascontiguousarray(DORMAND_PRINCE.a)
_DP_B = np.ascontiguousarray(DORMAND_PRINCE.b)
_DP_C = np.ascontiguousarray(DORMAND_PRINCE.c)
_DP_E = np.ascontiguousarray(DORMAND_PRINCE.e)


# The Python bodies below are what a driver's ``.py_func`` (and ``NUMBA_DISABLE_JIT``)
# runs: they call the registered (compiled) functions; compiled drivers take the
# overloads of :func:`register` instead.

def rhs(system, t, z, args, K, s):
    """Write ``K[s] = f(t, z)`` of ``system`` (implemented per record class by
    :func:`register`)."""
    rhs_impl, _, _, rows = _REGISTERED[type(system)][:4]
    if rows:
        rhs_impl(system, t, z, args, K, s)
    else:
        rhs_impl(system, t, z, args, K[s])


def update(system, t, z, args, out):
    """Discrete step after each accepted step: update ``args``, write the outputs ``out``."""
    update_impl = _REGISTERED[type(system)][1]
    if update_impl is not None:
        update_impl(system, t, z, args, out)


def outputs(system, t, z, args, K, out):
    """At a recorded time: complete ``out``; True if it left ``f(t, z)`` in ``K[0]``."""
    outputs_impl = _REGISTERED[type(system)][2]
    return False if outputs_impl is None else outputs_impl(system, t, z, args, K, out)


def jacobian(system, t, z, f0, args, J, f_t, z_pert, row):
    """``J = df/dz`` and ``f_t = df/dt`` at ``(t, z)`` (``f0 = f(t, z)``); returns the
    right-hand side evaluations it spent. The record's own Jacobian where registered
    (``register(..., jacobian_impl=...)``), else :func:`fd_jacobian`."""
    jac_impl = _REGISTERED[type(system)][5]
    if jac_impl is None:
        fd_jacobian(system, t, z, f0, args, J, f_t, z_pert, row)
        return z.shape[0] + 1
    # the hook's Python body (a compiled hook called from Python would compile apart)
    return getattr(jac_impl, "py_func", jac_impl)(system, t, z, f0, args, J, f_t, z_pert, row)


def dense(system, args, sink, acc, n_done, n_grid, t, t_new, dt, z, z_new, Dk, t0, dt_record,
          out, z_k):
    """The grid points ``t0 + k dt_record`` in ``(t, t_new]`` of an accepted step of
    :func:`rosenbrock`, from its dense output ``Dk``: the record's own hook where registered
    (``register(..., dense_impl=...)``, the continuous loop's: record and score), else
    :func:`record_dense` (``sink = (rec_t, rec_z, rec_o)``). Returns ``(n_done, acc)``."""
    dense_impl = _REGISTERED[type(system)][6]
    if dense_impl is None:
        return record_dense(sink, acc, n_done, n_grid, t, dt, z, z_new, Dk, t0, dt_record,
                            t_new, out, z_k)
    return getattr(dense_impl, "py_func", dense_impl)(
        system, args, sink, acc, n_done, n_grid, t, t_new, dt, z, z_new, Dk, t0, dt_record, out,
        z_k)


def scales_after_sum(system):
    """Whether :func:`fixed` forms a stage as ``z + dt (sum a K)`` for ``system``
    (``register(..., scale_after_sum=True)``) rather than ``z + sum (dt a) K``."""
    return _REGISTERED[type(system)][4]


_REGISTERED = {}


def _is_record(system, cls):
    return isinstance(system, types.BaseNamedTuple) and system.instance_class is cls


def register(cls, rhs_impl, update_impl=None, *, outputs_impl=None, rows=False,
             scale_after_sum=False, jacobian_impl=None, dense_impl=None):
    """Make compiled functions the equations of records of class ``cls``.

    Parameters
    ----------
    cls : NamedTuple class
        The system's record.
    rhs_impl : compiled function
        ``rhs_impl(s, t, z, args, dz)`` writing ``dz = f(t, z)``; with ``rows=True``,
        ``rhs_impl(s, t, z, args, K, i)`` writing row ``i`` of ``K`` (no array view
        formed per stage, which the continuous loop's ode5 pays for in reference counts).
    update_impl : compiled function, optional
        ``update_impl(s, t, z, args, out)``, after each accepted step and at ``t0``.
    outputs_impl : compiled function, optional
        ``outputs_impl(s, t, z, args, K, out) -> bool`` at the recorded times (see the
        module's notes); without it ``out`` holds what ``update`` wrote.
    scale_after_sum : bool
        The order of :func:`fixed`'s stage sums for this record (see its Notes).
    jacobian_impl : compiled function, optional
        ``jacobian_impl(s, t, z, f0, args, J, f_t, z_pert, row) -> int`` for
        :func:`rosenbrock`: ``J = df/dz``, ``f_t = df/dt`` at ``(t, z)``, returning the
        right-hand side evaluations spent (an exact Jacobian: 0; it may fall back to
        :func:`fd_jacobian`, ``n + 1``). Without it, :func:`fd_jacobian`.
    dense_impl : compiled function, optional
        ``dense_impl(s, args, sink, acc, n_done, n_grid, t, t_new, dt, z, z_new, Dk, t0,
        dt_record, out, z_k) -> (n_done, acc)``: what :func:`rosenbrock` does with the grid
        points of an accepted step (see :func:`dense`). Without it, :func:`record_dense`.

    Registering a class twice is refused: one home per equation.
    """
    if cls in _REGISTERED:
        raise ValueError(f"solvers.register: {cls.__name__} is already registered")
    _REGISTERED[cls] = (rhs_impl, update_impl, outputs_impl, rows, bool(scale_after_sum),
                        jacobian_impl, dense_impl)

    @overload(rhs, jit_options=_GLUE)
    def _rhs(system, t, z, args, K, s):
        if not _is_record(system, cls):
            return None
        if rows:
            return lambda system, t, z, args, K, s: rhs_impl(system, t, z, args, K, s)
        return lambda system, t, z, args, K, s: rhs_impl(system, t, z, args, K[s])

    @overload(update, jit_options=_GLUE)
    def _update(system, t, z, args, out):
        if not _is_record(system, cls):
            return None
        if update_impl is None:
            return lambda system, t, z, args, out: None
        return lambda system, t, z, args, out: update_impl(system, t, z, args, out)

    @overload(outputs, jit_options=_GLUE)
    def _outputs(system, t, z, args, K, out):
        if not _is_record(system, cls):
            return None
        if outputs_impl is None:
            return lambda system, t, z, args, K, out: False
        return lambda system, t, z, args, K, out: outputs_impl(system, t, z, args, K, out)

    @overload(jacobian, jit_options=_GLUE)
    def _jacobian(system, t, z, f0, args, J, f_t, z_pert, row):
        if not _is_record(system, cls):
            return None
        if jacobian_impl is None:
            def fd(system, t, z, f0, args, J, f_t, z_pert, row):
                fd_jacobian(system, t, z, f0, args, J, f_t, z_pert, row)
                return z.shape[0] + 1
            return fd
        return lambda system, t, z, f0, args, J, f_t, z_pert, row: jacobian_impl(
            system, t, z, f0, args, J, f_t, z_pert, row)

    @overload(dense, jit_options=_GLUE)
    def _dense(system, args, sink, acc, n_done, n_grid, t, t_new, dt, z, z_new, Dk, t0,
               dt_record, out, z_k):
        if not _is_record(system, cls):
            return None
        if dense_impl is None:
            return (lambda system, args, sink, acc, n_done, n_grid, t, t_new, dt, z, z_new,
                    Dk, t0, dt_record, out, z_k: record_dense(
                        sink, acc, n_done, n_grid, t, dt, z, z_new, Dk, t0, dt_record, t_new,
                        out, z_k))
        return (lambda system, args, sink, acc, n_done, n_grid, t, t_new, dt, z, z_new, Dk,
                t0, dt_record, out, z_k: dense_impl(
                    system, args, sink, acc, n_done, n_grid, t, t_new, dt, z, z_new, Dk, t0,
                    dt_record, out, z_k))

    @overload(scales_after_sum, inline="always")
    def _scales_after_sum(system):
        if not _is_record(system, cls):
            return None
        flag = bool(scale_after_sum)
        return lambda system: flag

    return cls


@njit(**ASSEMBLER)
def check(z, bound):
    """STATUS_OK, or why the state ``z`` is no longer a valid solution.

    One branch-free pass while all is well (``|z_i| <= min(bound, DBL_MAX)``
    is False for NaN and inf too, whatever ``bound``); the kind of failure is
    found only after one: the two-pass check cost ode5 about 8 %.
    """
    lim = min(bound, DBL_MAX)
    ok = True
    for i in range(z.shape[0]):
        ok &= abs(z[i]) <= lim
    if ok:
        return STATUS_OK
    for i in range(z.shape[0]):
        if not math.isfinite(z[i]):
            return STATUS_NONFINITE
    return STATUS_BOUND


def tableau_entry(a, s, j):
    """``a[s, j]`` of a tableau given as an array or as a tuple of tuples."""
    return a[s][j]


@overload(tableau_entry, inline="always")
def _tableau_entry_overload(a, s, j):
    if isinstance(a, types.Array):
        return lambda a, s, j: a[s, j]
    return lambda a, s, j: a[s][j]


@njit(**ASSEMBLER)
def stage_state(after_sum, a, s, z, K, dt, z_stage):
    """Stage ``s``'s state ``z_stage = z + dt sum_j a[s, j] K[j]`` of an explicit tableau,
    summed in the record's order (``after_sum``, the record's :func:`scales_after_sum`:
    ``z + dt (sum a K)`` or ``z + sum dt a K``), for :func:`fixed` and :func:`adaptive`
    alike. ``after_sum`` is a constant of the record class, which LLVM folds once it has
    pasted this into the stage loop (``ASSEMBLER``), so the drivers' code is what it was
    written out in each. The flag, not the record, is the argument: numba compiles this
    once per flag and tableau type instead of once per record class (11 compilations,
    8.4 s, in a cold test run)."""
    n = z.size
    if after_sum:
        for i in range(n):
            acc = 0.0
            for j in range(s):
                acc += tableau_entry(a, s, j) * K[j, i]
            z_stage[i] = z[i] + dt * acc
    else:
        for i in range(n):
            acc = z[i]
            for j in range(s):
                acc += dt * tableau_entry(a, s, j) * K[j, i]
            z_stage[i] = acc


@njit(**ASSEMBLER)
def step_state(b, n_stages, z, K, dt, z_out):
    """The step's state ``z_out = z + dt (sum_j b[j] K[j])`` over the tableau's first
    ``n_stages`` rows (``z_out`` may be ``z``: element by element), for :func:`fixed` and
    :func:`adaptive`; pasted by LLVM (``ASSEMBLER``)."""
    for i in range(z.size):
        acc = 0.0
        for j in range(n_stages):
            acc += b[j] * K[j, i]
        z_out[i] = z[i] + dt * acc


@njit(**_DRIVER)
def _finite(z):
    for v in z:
        if not np.isfinite(v):
            return False
    return True


@njit(**_DRIVER)
def _put(A, r, v):
    """``A[r, :] = v`` as an explicit loop, since numba's row assignment
    compiles its shape checks and their error messages into every driver (seconds cold)."""
    for m in range(v.size):
        A[r, m] = v[m]


@njit(**_DRIVER_INLINE)
def fixed(system, z0, t0, dt, n_steps, every, args, a, b, c, bound, rec_t, rec_z, rec_o,
          z_end, step0):
    """Explicit Runge-Kutta at fixed step ``dt`` on the tableau ``(a, b, c)``.

    Parameters
    ----------
    system : registered record
        The equations (:func:`register`); ``args`` passed through to them.
    z0 : (n,) array
        State at step ``step0``.
    t0, dt : float
        Step ``k`` ends at ``t0 + (step0 + k) dt``: a run continued from step ``step0``
        of another (``z0`` its state there, same ``t0``) lies on the same time grid, bit
        for bit (``guard.integrate_fixed_chunked``). ``step0`` has no default: an omitted
        argument is a numba type of its own (``omitted(default=0)``), one compilation more.
    n_steps, every : int
        Steps to take; record at ``step0`` and after every ``every``-th step.
    a, b, c : tuples or arrays
        The tableau (``ButcherTableau.stages``: tuples, whose stage loops unroll, for
        ode5 in the continuous loop; C-contiguous arrays otherwise).
    bound : float
        ``|z_i|`` beyond it stops the run (``STATUS_BOUND``); ``inf``: only non-finite.
    rec_t, rec_z, rec_o : arrays of ``n_steps // every + 1`` rows
        Time, state and outputs (``out``, ``rec_o.shape[1]`` of them) at each record.
    z_end : (n,) array
        Receives the state reached (the failing one on a stop).

    Returns
    -------
    (n_rec, status, t) : rows written, ``STATUS_OK`` or why the run stopped (``check``),
    the time reached.

    Notes
    -----
    Stage ``s`` is ``z_m + sum_j (dt a_sj) K_jm``, summed from ``z_m`` in the order of
    ``j`` (the letters' order), or ``z_m + dt sum_j a_sj K_jm`` for a record registered
    with ``scale_after_sum=True`` (the continuous loop's); the step is
    ``z_m + dt sum_i b_i K_im`` for both. Both orders are kept, as a constant of each
    record class, because a result of each hangs on its rounding: Section V's corrected
    loop on set 2 with the paper's disturbances moves by 3.1e-3 µm in the letters' order
    (the issue allows 1e-9), and the finite-time letter's F5 run (a relay) leaves its
    figure in the continuous loop's (docs/architecture.md, "Records and the generic
    solvers"). ``dt a_sj`` is loop invariant: LLVM forms it once per step. The stage
    loop is written out here: a helper taking ``K``, ``z`` and ``z_stage`` counted three
    references a step (six atomic operations), even inlined.
    """
    # numba does not check bounds: a record too short would write past it
    n_need = n_steps // every + 1
    if (every < 1 or rec_t.shape[0] < n_need or rec_z.shape[0] < n_need
            or rec_o.shape[0] < n_need):
        raise ValueError("solvers.fixed: record arrays need n_steps // every + 1 rows")
    n = z0.shape[0]
    n_stages = len(b)
    K = np.empty((n_stages, n))
    z = z0.copy()
    z_stage = np.empty(n)
    out = np.zeros(rec_o.shape[1])
    t = t0 + step0 * dt
    # (1) the discrete part and the outputs at the start: the first record
    update(system, t, z, args, out)
    have_f = outputs(system, t, z, args, K, out)
    rec_t[0] = t
    _put(rec_z, np.int64(0), z)
    _put(rec_o, np.int64(0), out)
    n_rec = np.int64(1)   # not the literal 1: one signature per physics
    status = check(z, bound)
    for step in range(1, n_steps + 1):
        if status != STATUS_OK:
            break
        # (2) one step of the tableau; K[0] = f(t, z) unless the record left it there
        if not have_f:
            rhs(system, t, z, args, K, np.int64(0))
        for s in range(1, len(a)):
            stage_state(scales_after_sum(system), a, s, z, K, dt, z_stage)
            rhs(system, t + c[s] * dt, z_stage, args, K, s)
        step_state(b, n_stages, z, K, dt, z)
        t = t0 + (step0 + step) * dt
        have_f = False
        status = check(z, bound)
        if status != STATUS_OK:
            break
        # (3) the major step's discrete part, then the record
        update(system, t, z, args, out)
        if step % every == 0:
            have_f = outputs(system, t, z, args, K, out)
            rec_t[n_rec] = t
            _put(rec_z, n_rec, z)
            _put(rec_o, n_rec, out)
            n_rec += 1
    for i in range(n):
        z_end[i] = z[i]
    return n_rec, status, t


@njit(**_DRIVER_INLINE)
def rk_fixed(system, z0, t0, dt, n_steps, every, args, n_out, a, b, c):
    """:func:`fixed` into new arrays, stopping only on a non-finite state.

    Returns ``(t, Z, Y, status)``: ``Z`` of shape (rows, n), ``Y`` (rows, n_out), rows
    ``n_steps // every + 1``; after a non-finite state the remaining rows are NaN and
    ``status`` is ``STATUS_NONFINITE``.
    """
    rows = n_steps // every + 1
    T = np.full(rows, np.nan)
    Z = np.full((rows, z0.size), np.nan)
    Y = np.full((rows, n_out), np.nan)
    z_end = np.empty(z0.size)
    _, status, _ = fixed(system, z0, t0, dt, n_steps, every, args, a, b, c, np.inf, T, Z, Y,
                         z_end, np.int64(0))
    return T, Z, Y, status


@njit(**_DRIVER)
def dopri(system, z0, t_out, mem, n_out, rtol, atol, h_max, max_steps):
    """Dormand-Prince 5(4) with step control, stepping exactly onto every time of ``t_out``.

    Breakpoints (a step input's jump) belong in ``t_out``: no step crosses one. The error
    norm is the RMS of ``err / (atol + rtol max(|z|, |z_new|))`` (Hairer, Norsett and
    Wanner's; MATLAB's ode45 takes the largest of the same ratios, a little stricter). ``h_max`` <= 0 means no limit. Returns
    ``(Z, Y, n_accepted, n_rejected, status)`` at the times ``t_out``.
    """
    n = z0.size
    rows = t_out.size
    Z = np.full((rows, n), np.nan)
    Y = np.full((rows, n_out), np.nan)
    out = np.zeros(n_out)
    z = z0.copy()
    k = np.zeros((7, n))
    zs = np.empty(n)
    z_new = np.empty(n)
    t = t_out[0]
    update(system, t, z, mem, out)
    _put(Z, 0, z)
    _put(Y, 0, out)
    span = t_out[rows - 1] - t
    h = min(1e-3 * max(span, 1e-12), h_max) if h_max > 0 else 1e-3 * max(span, 1e-12)
    accepted = 0
    rejected = 0
    status = STATUS_OK
    rhs(system, t, z, mem, k, np.int64(0))
    for r in range(1, rows):
        target = t_out[r]
        while t < target:
            if accepted + rejected >= max_steps:
                return Z, Y, accepted, rejected, STATUS_MAX_STEPS
            last = t + h >= target - 1e-12 * max(1.0, abs(target))
            step = target - t if last else h
            for i in range(1, 7):
                for m in range(n):
                    acc = z[m]
                    for j in range(i):
                        if _DP_A_FULL[i, j] != 0.0:
                            acc += step * _DP_A_FULL[i, j] * k[j, m]
                    zs[m] = acc
                if i < 6:
                    rhs(system, t + _DP_C[i] * step, zs, mem, k, i)
                else:
                    for m in range(n):
                        z_new[m] = zs[m]
                    rhs(system, t + step, z_new, mem, k, np.int64(6))
            err = 0.0
            for m in range(n):
                e = 0.0
                for i in range(7):
                    e += _DP_E[i] * k[i, m]
                sc = atol + rtol * max(abs(z[m]), abs(z_new[m]))
                err += (step * e / sc) ** 2
            err = np.sqrt(err / n)
            if not np.isfinite(err):
                err = 1e10
            if err <= 1.0:
                t = target if last else t + step
                for m in range(n):
                    z[m] = z_new[m]
                accepted += 1
                if not _finite(z):
                    return Z, Y, accepted, rejected, STATUS_NONFINITE
                update(system, t, z, mem, out)
                rhs(system, t, z, mem, k, np.int64(0))   # update may have changed mem: no FSAL reuse
                factor = 0.9 * err ** -0.2 if err > 0 else 5.0
                if not last or step >= h:
                    h = step * min(5.0, max(0.2, factor))
            else:
                rejected += 1
                h = step * max(0.2, 0.9 * err ** -0.2)
            if h_max > 0 and h > h_max:
                h = h_max
            if h < 1e-14 * max(1.0, abs(t)):
                return Z, Y, accepted, rejected, STATUS_STEP_COLLAPSE
        _put(Z, r, z)
        _put(Y, r, out)
    return Z, Y, accepted, rejected, status


# the full 7x7 Dormand-Prince matrix (the seventh row is b: the FSAL stage at z_new)
_DP_A_FULL = np.zeros((7, 7))
_DP_A_FULL[:6, :6] = _DP_A
_DP_A_FULL[6, :6] = _DP_B


# --- Rosenbrock methods: Rodas5P, Rodas5 (order 5(4)) and Rodas4 (order 4(3)) -
# Hairer & Wanner, Solving ODEs II, 2nd ed., Sect. IV.7, in the form with
# W = I/(gamma h) - J:  W k_i = f(t + c_i h, z + sum_j a_ij k_j)
#   + sum_j (c_ij / h) k_j + h d_i f_t,   z_new = z + sum_j a_sj k_j + k_s,
# where k_s (the last correction) is the error estimate of the embedded
# solution. The last stages sit at t + h (stiffly accurate). The tableaux and
# their checks are in integrate.py (RosenbrockTableau); rosenbrock() takes one as
# data, the tuple rosenbrock_tableau() makes.
#
# Step-size control (Hairer & Wanner IV.8, eq. (8.21), and their code RODAS):
# the elementary factor SAFETY * err^(-1/(p_err + 1)) clipped to [MIN_FACTOR,
# MAX_FACTOR]; with STIFF_CONTROLLER = 1 (the default), from the second
# accepted step on, Gustafsson's predictive controller (Gustafsson 1994)
# SAFETY * (h / h_old) * (err_old / err^2)^(1/(p_err + 1)) when smaller;
# STIFF_CONTROLLER = 2 is the PI controller SAFETY * err^(-ALPHA/(p_err + 1))
# * err_old^(BETA/(p_err + 1)) (Hairer & Wanner I.II.4, eq. (4.13)) and 0 the
# elementary one alone. err_old is floored at STIFF_ERR_FLOOR; after a
# rejection the next step does not grow. Measured (docs/performance.md):
# Rodas4 at 1e-8, 41 -> 34 rejections; Rodas5P unchanged.
STIFF_SAFETY, STIFF_MIN_FACTOR, STIFF_MAX_FACTOR = 0.9, 0.2, 6.0
STIFF_CONTROLLER = 1
STIFF_PI_ALPHA, STIFF_PI_BETA = 0.7, 0.4
STIFF_ERR_FLOOR = 1e-2
FD_REL = 1.4901161193847656e-08  # sqrt(machine epsilon): finite-difference step


def rosenbrock_tableau(tab):
    """``(gamma, a, C, c, d, H, order_embedded)`` of an ``integrate.RosenbrockTableau``:
    the method as :func:`rosenbrock` takes it (one type for every tableau, so one
    compilation of the driver serves Rodas5P, Rodas5 and Rodas4)."""
    return (float(tab.gamma), np.ascontiguousarray(tab.a), np.ascontiguousarray(tab.C),
            np.ascontiguousarray(tab.c), np.ascontiguousarray(tab.d),
            np.ascontiguousarray(tab.H), float(tab.order_embedded))


# The LU pair is written out (partial pivoting, in place) rather than taken from
# numpy.linalg: numba's ``np.linalg.solve`` allocates and calls LAPACK through a copy
# per call, on a 6 x 6 system solved eight times a step; scipy's ``lu_factor`` is not
# callable from compiled code.
@njit(**_HELPER)
def lu_factor(M, piv):
    """In-place LU factorisation with partial pivoting (M = P L U); False if singular."""
    n = M.shape[0]
    for k in range(n):
        p = k
        big = abs(M[k, k])
        for i in range(k + 1, n):
            if abs(M[i, k]) > big:
                big = abs(M[i, k])
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                tmp = M[k, j]
                M[k, j] = M[p, j]
                M[p, j] = tmp
        if M[k, k] == 0.0:
            return False
        inv = 1.0 / M[k, k]
        for i in range(k + 1, n):
            M[i, k] *= inv
            m = M[i, k]
            if m != 0.0:
                for j in range(k + 1, n):
                    M[i, j] -= m * M[k, j]
    return True


@njit(**_HELPER)
def lu_solve(M, piv, x):
    """Solve M x = b in place (``x`` holds b on entry) with :func:`lu_factor`'s output."""
    n = M.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = x[k]
            x[k] = x[p]
            x[p] = tmp
    for i in range(1, n):
        acc = x[i]
        for j in range(i):
            acc -= M[i, j] * x[j]
        x[i] = acc
    for i in range(n - 1, -1, -1):
        acc = x[i]
        for j in range(i + 1, n):
            acc -= M[i, j] * x[j]
        x[i] = acc / M[i, i]


@njit(**_HELPER)
def fd_jacobian(system, t, z, f0, args, J, f_t, z_pert, row):
    """Forward-difference Jacobian df/dz (into ``J``) and df/dt (into ``f_t``) of the
    registered ``rhs``; ``f0 = f(t, z)``, ``z_pert`` (n,) and ``row`` (1, n) scratch.

    The one finite-difference Jacobian of the package: ``n + 1`` evaluations, the step
    ``FD_REL max(1, |z_j|)`` as taken in floating point.
    """
    n = z.shape[0]
    for j in range(n):
        z_pert[j] = z[j]
    for j in range(n):
        delta = FD_REL * max(1.0, abs(z[j]))
        z_pert[j] = z[j] + delta
        delta = z_pert[j] - z[j]  # the step actually taken, in floating point
        rhs(system, t, z_pert, args, row, np.int64(0))
        for i in range(n):
            J[i, j] = (row[0, i] - f0[i]) / delta
        z_pert[j] = z[j]
    t_pert = t + FD_REL * max(1.0, abs(t))
    delta_t = t_pert - t
    rhs(system, t_pert, z, args, row, np.int64(0))
    for i in range(n):
        f_t[i] = (row[0, i] - f0[i]) / delta_t


@njit(**_HELPER)
def hermite_dense(dt, z, z_new, f0, f1, Dk):
    """The cubic Hermite interpolant of a step, in the form of :func:`dense_state`.

    ``D_1 = h f0 - (z_new - z)``, ``D_2 = 2 (z_new - z) - h (f0 + f1)``,
    ``D_3 = 0``: third order from the end values and slopes, which every step
    has already computed (no extra evaluations).
    """
    for i in range(z.shape[0]):
        dz = z_new[i] - z[i]
        Dk[0, i] = dt * f0[i] - dz
        Dk[1, i] = 2.0 * dz - dt * (f0[i] + f1[i])
        Dk[2, i] = 0.0


@njit(**_LEAF)
def dense_value(theta, th1, z_i, z_new_i, d_1, d_2, d_3):
    """One component of the dense output (:func:`dense_state`); ``th1 = 1 - theta``."""
    return th1 * z_i + theta * (z_new_i + th1 * (d_1 + theta * (d_2 + theta * d_3)))


@njit(**_LEAF)
def dense_rate(theta, z_i, z_new_i, d_1, d_2, d_3, inv_dt):
    """d/dt of one component of the dense output, from its polynomial.

    With ``g = D_1 + theta D_2 + theta^2 D_3``, ``z(theta) = (1 - theta) z + theta z_new
    + theta (1 - theta) g``, so ``dz/dt = (z_new - z + (1 - 2 theta) g + theta (1 - theta)
    (D_2 + 2 theta D_3)) / dt``: an approximation of the rate (one order below the
    interpolant's).
    """
    g = d_1 + theta * (d_2 + theta * d_3)
    return (z_new_i - z_i + (1.0 - 2.0 * theta) * g
            + theta * (1.0 - theta) * (d_2 + 2.0 * theta * d_3)) * inv_dt


@njit(**_GLUE)
def dense_state(theta, z, z_new, Dk, z_k):
    """The step's dense output at ``t + theta dt`` into ``z_k`` (Rodas5: order 4).

    ``z(theta) = (1 - theta) z + theta (z_new + (1 - theta) (D_1 + theta (D_2
    + theta D_3)))`` with ``D_l = sum_j H[l, j] k_j`` in ``Dk`` (see
    ``integrate.RosenbrockTableau``). Inlined into the grid loop by LLVM (``ASSEMBLER``):
    called there once a point, a call of its own cost ``monte_carlo`` about 1 ms a run.
    """
    th1 = 1.0 - theta
    for i in range(z.shape[0]):
        z_k[i] = dense_value(theta, th1, z[i], z_new[i], Dk[0, i], Dk[1, i], Dk[2, i])


@njit(**_HELPER)
def record_dense(sink, acc, n_done, n_grid, t, dt, z, z_new, Dk, t0, dt_record, t_new, out,
                 z_k):
    """The default grid hook of :func:`rosenbrock`: the dense state at each grid point
    in ``(t, t_new]`` into ``sink = (rec_t, rec_z, rec_o)``, with the outputs ``out`` of
    the step's end (what ``update`` wrote there); ``acc`` passed through."""
    rec_t, rec_z, rec_o = sink
    inv_dt = 1.0 / dt
    while n_done < n_grid:
        t_k = t0 + n_done * dt_record
        if t_k > t_new + 1e-12 * dt_record:
            break
        dense_state((t_k - t) * inv_dt, z, z_new, Dk, z_k)
        rec_t[n_done] = t_k
        _put(rec_z, n_done, z_k)
        _put(rec_o, n_done, out)
        n_done += 1
    return n_done, acc


@njit(**_LEAF)
def next_step(dt, dt_max, t, t_end, n_accept, max_steps):
    """The step an error-controlled driver tries next, clipped to ``dt_max`` and the end,
    and ``STATUS_OK``, or why there is none (``STATUS_MAX_STEPS`` after ``max_steps``
    accepted steps, ``STATUS_STEP_COLLAPSE`` below ``1e-14 max(1, |t|)``)."""
    if n_accept >= max_steps:
        return dt, STATUS_MAX_STEPS
    dt = min(dt, dt_max, t_end - t)
    if dt < 1e-14 * max(1.0, abs(t)):
        return dt, STATUS_STEP_COLLAPSE
    return dt, STATUS_OK


@njit(**_DRIVER_INLINE)
def rosenbrock(system, z0, t0, t_end, dt_record, n_grid, args, tab, rtol, atol, dt_first,
               dt_max, max_steps, bound, out, sink, acc, z_end, counters):
    """Error-controlled Rosenbrock integration of a registered record, any tableau.

    Parameters
    ----------
    system : registered record
        Its ``rhs``, ``jacobian`` (its own or :func:`fd_jacobian`), ``update`` (after each
        accepted step and at ``t0``) and ``dense`` (the grid points) overloads.
    z0 : (n,) array
        State at ``t0``.
    t0, t_end, dt_record, n_grid : float, float, float, int
        The run, and its grid ``t0 + k dt_record``, ``k < n_grid``, sampled from each
        accepted step's dense output (the method's own, ``H``, or the cubic Hermite
        polynomial where ``H`` has no rows): no step is shortened to land on it.
    args
        Passed to the registered functions untouched (the continuous loop's law code).
    tab : tuple
        :func:`rosenbrock_tableau` of an ``integrate.RosenbrockTableau``.
    rtol, atol, dt_first, dt_max, max_steps, bound
        The RMS error norm of ``k_s / (atol + rtol max(|z|, |z_new|))``, the first and
        largest step, the most accepted steps (``STATUS_MAX_STEPS``), :func:`check`'s bound.
    out : (n_out,) array
        The outputs ``update`` writes (zero length where it writes none).
    sink, acc
        What the ``dense`` hook records into and accumulates (its own types; the default
        hook :func:`record_dense` takes ``(rec_t, rec_z, rec_o)`` and passes ``acc`` on).
    z_end : (n,) array
        Receives the state reached.
    counters : (4,) array
        On exit: accepted steps, right-hand side evaluations, rejected steps, Jacobians.

    Returns
    -------
    (n_done, status, t, acc) : grid points given to ``dense``, ``STATUS_*``, the time
    reached, the hook's accumulator.

    The solver holds no metric: what a grid point is worth (a record, a score) is the
    record's ``dense`` hook (``_kernels``: the continuous loop's metrics on the fly).
    """
    gamma, A, CC, C, D, H, order_err = tab
    n = z0.shape[0]
    n_stages = C.shape[0]
    z = z0.copy()
    z_new = np.empty(n)
    z_stage = np.empty(n)
    z_k = np.empty(n)
    kk = np.empty((n_stages, n))
    Dk = np.zeros((3, n))  # the dense output of a step, D_1..D_3
    f = np.empty((2, n))  # f(t, z) and f(t_new, z_new)
    row = np.empty((1, n))
    J = np.empty((n, n))
    W = np.empty((n, n))
    f_t = np.empty(n)
    piv = np.empty(n, dtype=np.int64)
    expo = 1.0 / (order_err + 1.0)
    t = t0
    update(system, t, z, args, out)
    rhs(system, t, z, args, f, np.int64(0))
    for i in range(n):
        f[1, i] = f[0, i]
        z_new[i] = z[i]
    n_done = np.int64(0)
    t_new = t0
    n_accept = 0
    n_reject = 0
    n_jac = 0
    # (0) the first grid point is the initial state (a step of length 0)
    n_done, acc = dense(system, args, sink, acc, n_done, n_grid, t, t, 1.0, z, z_new, Dk, t0,
                        dt_record, out, z_k)
    n_eval = 1
    status = check(z, bound)
    dt = dt_first
    need_jac = True
    max_factor = STIFF_MAX_FACTOR
    dt_acc = 0.0   # the last accepted step and its error (predictive controller)
    err_acc = 1.0
    while status == STATUS_OK and t < t_end:
        dt, status = next_step(dt, dt_max, t, t_end, n_accept, max_steps)
        if status != STATUS_OK:
            break
        # (1) Jacobian at (t, z), once per accepted step
        if need_jac:
            n_eval += jacobian(system, t, z, f[0], args, J, f_t, z_stage, row)
            n_jac += 1
            need_jac = False
        # (2) W = I/(gamma dt) - J, factorised once for all stages
        for i in range(n):
            for j in range(n):
                W[i, j] = -J[i, j]
            W[i, i] += 1.0 / (gamma * dt)
        if not lu_factor(W, piv):
            dt *= 0.5
            max_factor = 1.0
            continue
        # (3) the stages
        for s in range(n_stages):
            if s == 0:
                for i in range(n):
                    kk[0, i] = f[0, i]
            else:
                for i in range(n):
                    a_acc = 0.0
                    for j in range(s):
                        a_acc += A[s, j] * kk[j, i]
                    z_stage[i] = z[i] + a_acc
                rhs(system, t + C[s] * dt, z_stage, args, kk, s)
                n_eval += 1
            for i in range(n):
                c_acc = 0.0
                for j in range(s):
                    c_acc += CC[s, j] * kk[j, i]
                kk[s, i] += c_acc / dt + dt * D[s] * f_t[i]
            lu_solve(W, piv, kk[s])
        # (4) the solution (last stage point plus k_s) and its error k_s
        acc_err = 0.0
        for i in range(n):
            z_new[i] = z_stage[i] + kk[n_stages - 1, i]
            scale = atol + rtol * max(abs(z[i]), abs(z_new[i]))
            acc_err += (kk[n_stages - 1, i] / scale) ** 2
        err_norm = math.sqrt(acc_err / n)
        if not math.isfinite(err_norm):
            err_norm = 1e10
        if err_norm > 1.0:
            dt *= max(STIFF_MIN_FACTOR, STIFF_SAFETY * err_norm ** (-expo))
            max_factor = 1.0
            n_reject += 1
            continue
        # (5) accepted: the discrete part, then f at the new point, which serves the
        #     interpolant and the next step
        t_new = t + dt
        if t_end - t_new < 1e-12 * max(1.0, abs(t_end)):
            t_new = t_end
        update(system, t_new, z_new, args, out)
        rhs(system, t_new, z_new, args, f, np.int64(1))
        n_eval += 1
        if n_done < n_grid and t0 + n_done * dt_record <= t_new + 1e-12 * dt_record:
            if H.shape[0] == 0:
                hermite_dense(dt, z, z_new, f[0], f[1], Dk)
            else:
                for m in range(3):
                    for i in range(n):
                        h_acc = 0.0
                        for j in range(n_stages):
                            h_acc += H[m, j] * kk[j, i]
                        Dk[m, i] = h_acc
            n_done, acc = dense(system, args, sink, acc, n_done, n_grid, t, t_new, dt, z,
                                z_new, Dk, t0, dt_record, out, z_k)
        t = t_new
        for i in range(n):
            z[i] = z_new[i]
            f[0, i] = f[1, i]
        n_accept += 1
        need_jac = True
        status = check(z, bound)
        # (6) the next step: elementary controller, and Gustafsson's predictive one
        if err_norm == 0.0:
            factor = max_factor
        elif STIFF_CONTROLLER == 2 and n_accept > 1:
            factor = STIFF_SAFETY * err_norm ** (-STIFF_PI_ALPHA * expo) * err_acc ** (
                STIFF_PI_BETA * expo)
            factor = min(max_factor, max(STIFF_MIN_FACTOR, factor))
        else:
            factor = min(max_factor, STIFF_SAFETY * err_norm ** (-expo))
            if STIFF_CONTROLLER == 1 and n_accept > 1:
                pred = STIFF_SAFETY * (dt / dt_acc) * (err_acc / (err_norm * err_norm)) ** expo
                factor = min(factor, max(STIFF_MIN_FACTOR, pred))
        dt_acc = dt
        err_acc = max(STIFF_ERR_FLOOR, err_norm)
        max_factor = STIFF_MAX_FACTOR
        dt *= factor
    for i in range(n):
        z_end[i] = z[i]
    counters[0] = n_accept
    counters[1] = n_eval
    counters[2] = n_reject
    counters[3] = n_jac
    return n_done, status, t, acc


@njit(**_DRIVER_INLINE)
def rosenbrock_grid(system, z0, t0, t_end, dt_record, args, n_out, tab, rtol, atol, dt_max,
                    max_steps):
    """:func:`rosenbrock` into new arrays on the grid ``t0 + k dt_record`` up to ``t_end``,
    with the default grid hook (:func:`record_dense`) and the first step ``1e-6`` s.

    Returns ``(T, Z, Y, counters, status)``: rows ``floor((t_end - t0) / dt_record) + 1``
    (NaN after a stop), ``Y`` the outputs ``update`` wrote at the end of the step that
    holds each point, ``counters`` as :func:`rosenbrock`'s.
    """
    rows = int(math.floor((t_end - t0) / dt_record + 1e-9)) + 1
    T = np.full(rows, np.nan)
    Z = np.full((rows, z0.size), np.nan)
    Y = np.full((rows, n_out), np.nan)
    z_end = np.empty(z0.size)
    counters = np.zeros(4)
    _, status, _, _ = rosenbrock(system, z0, t0, t_end, dt_record, np.int64(rows), args, tab,
                                 rtol, atol, 1e-6, dt_max, max_steps, np.inf,
                                 np.zeros(n_out), (T, Z, Y), 0.0, z_end, counters)
    return T, Z, Y, counters, status


@njit(**_HELPER)
def error_norm(err, z, z_new, rtol, atol):
    """RMS of ``err / (atol + rtol max(|z|, |z_new|))`` (Hairer, Norsett and Wanner's)."""
    acc = 0.0
    n = z.shape[0]
    for i in range(n):
        scale = atol + rtol * max(abs(z[i]), abs(z_new[i]))
        acc += (err[i] / scale) ** 2
    return math.sqrt(acc / n)


@njit(**_DRIVER_INLINE)
def adaptive(system, z0, t0, t_end, dt_record, args, a, b, c, e, P_dense, rtol, atol,
             dt_first, dt_max, max_steps, bound, rec_t, rec_z, rec_o, z_end, counters):
    """Error-controlled explicit Runge-Kutta with dense output on a fixed grid (scipy's RK45).

    For a registered record with no discrete memory (its ``update`` is not called: the
    first-same-as-last stage is reused across steps). ``a, b, c, e, P_dense`` is the
    tableau as tuples (``ButcherTableau.adaptive_stages``); step control is scipy's RK45
    (``SAFETY``, ``MIN_FACTOR``, ``MAX_FACTOR`` from ``integrate.py`` arrive through
    ``counters[2:5]``); the continuous extension ``P_dense`` samples the solution at
    ``t0 + k dt_record`` without shortening steps, where the record's ``outputs`` give the
    recorded outputs (``rec_o``). Unlike :func:`dopri`, which steps onto every output time.

    ``counters`` on exit: [accepted steps, rhs evaluations, ...]. Returns ``(n_rec,
    status, t_reached)`` like :func:`fixed`; ``z_end`` holds the state reached.
    """
    safety = counters[2]
    min_factor = counters[3]
    max_factor = counters[4]
    n = z0.shape[0]
    n_stages = len(b)
    order_err = 4.0  # error estimator order: step factor err^(-1/(order_err+1))
    K = np.empty((n_stages + 1, n))
    z = z0.copy()
    z_stage = np.empty(n)
    z_new = np.empty(n)
    err = np.empty(n)
    dz = np.empty((1, n))
    out = np.zeros(rec_o.shape[1])
    n_rec_max = rec_t.shape[0]
    t = t0
    # (0) the first record; f(t0, z0) in K[0]
    if not outputs(system, t, z, args, K, out):
        rhs(system, t, z, args, K, np.int64(0))
    rec_t[0] = t
    _put(rec_z, np.int64(0), z)
    _put(rec_o, np.int64(0), out)
    n_rec = np.int64(1)
    n_eval = 2  # the first record and f(t0, z0) were two calls before reuse
    n_accept = 0
    status = check(z, bound)
    dt = dt_first
    while status == STATUS_OK and t < t_end:
        dt, status = next_step(dt, dt_max, t, t_end, n_accept, max_steps)
        if status != STATUS_OK:
            break
        # (1) one step; the last stage is f(t + dt, z_new) (FSAL)
        for s in range(1, len(a)):
            stage_state(scales_after_sum(system), a, s, z, K, dt, z_stage)
            rhs(system, t + c[s] * dt, z_stage, args, K, s)
        step_state(b, n_stages, z, K, dt, z_new)
        rhs(system, t + dt, z_new, args, K, np.int64(n_stages))
        n_eval += n_stages
        # (2) embedded error estimate, weights e over all n_stages + 1 stages
        for i in range(n):
            acc = 0.0
            for j in range(n_stages + 1):
                acc += e[j] * K[j, i]
            err[i] = dt * acc
        err_norm = error_norm(err, z, z_new, rtol, atol)
        if not math.isfinite(err_norm):
            err_norm = 1e10
        if err_norm > 1.0:
            dt *= max(min_factor, safety * err_norm ** (-1.0 / (order_err + 1.0)))
            continue
        # (3) accepted: sample the dense output on the recording grid
        t_new = t + dt
        while n_rec < n_rec_max:
            t_k = t0 + n_rec * dt_record
            if t_k > t_new + 1e-12 * dt_record:
                break
            sigma = (t_k - t) / dt
            for i in range(n):
                q_i = 0.0
                s_pow = sigma
                for m in range(len(P_dense[0])):
                    acc = 0.0
                    for j in range(n_stages + 1):
                        acc += K[j, i] * P_dense[j][m]
                    q_i += acc * s_pow
                    s_pow *= sigma
                z_stage[i] = z[i] + dt * q_i
            if not outputs(system, t_k, z_stage, args, dz, out):
                rhs(system, t_k, z_stage, args, dz, np.int64(0))
            rec_t[n_rec] = t_k
            _put(rec_z, n_rec, z_stage)
            _put(rec_o, n_rec, out)
            n_eval += 1
            n_rec += 1
        t = t_new
        for i in range(n):
            z[i] = z_new[i]
            K[0, i] = K[n_stages, i]
        n_accept += 1
        status = check(z, bound)
        if err_norm == 0.0:
            factor = max_factor
        else:
            factor = min(max_factor, safety * err_norm ** (-1.0 / (order_err + 1.0)))
        dt *= factor
    for i in range(n):
        z_end[i] = z[i]
    counters[0] = n_accept
    counters[1] = n_eval
    return n_rec, status, t
