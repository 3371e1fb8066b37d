"""Many closed loops at once (Monte Carlo over the plant) and very long runs.

:func:`monte_carlo` draws every plant parameter of eq. (1) (``d_p``,
``A_bw``, ``B_bw``, ``G_bw``, ``tau``) uniformly within ``+-spread`` of its
nominal value while the observer (4) and the law keep the nominal model, and
integrates each loop with the Rodas5P kernel (``solver="stiff"``), scoring the
metrics of the core contract on the recording grid without storing any
trajectory. The rows run on every core: the kernels release the GIL, so a
thread pool is enough; Dask schedulers and ``dask.distributed`` clients are
accepted too. All parameters are drawn up front from
``numpy.random.default_rng(seed)``, so a seed gives the same table whatever
the number of workers or the chunking.

:func:`run_long` chains the fixed-step (or stiff) kernel over chunks, which
bounds memory to the decimated record, and shows a progress bar.

Units: µm, V, s.
"""

import math
import signal
import threading
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FuturesTimeout

import numpy as np

from . import _kernels as K
from . import guard
from .integrate import FIXED_SOLVERS
from .params import PiezoloopError, PlantParams, integer, real
from .api import DIVERGENCE_BOUND, METRICS_FROM_S, STATUS_TEXT, make_scenario, wrap_result

PARAM_NAMES = PlantParams._fields
"""The drawn plant parameters, in the order of the plant pack (``P_*``)."""

METRIC_FIELDS = ("max_abs_error_um", "rms_error_um", "max_abs_u_V", "max_abs_udot_V_per_s")

TABLE_DTYPE = np.dtype(
    [("run", np.int64), ("set", np.int64), ("controller", "U20"), ("disturbance", "U8"),
     ("diverged", np.bool_), ("diverged_at_s", np.float64), ("divergence_kind", "U6")]
    + [(name, np.float64) for name in METRIC_FIELDS]
    + [(name, np.float64) for name in PARAM_NAMES]
    + [("steps", np.int64), ("rhs_evaluations", np.int64)])
"""Columns of the :func:`monte_carlo` table (a NumPy structured array).

``set`` is -1 for a custom plant; ``diverged_at_s`` and the error metrics are
NaN where they are None in ``Result.metrics``; ``divergence_kind`` is ""
(no divergence), "loop" or "solver" (``Divergence.kind``).
"""
BYTES_PER_RUN = 2 * 8 * len(PARAM_NAMES) + 2 * 8 * (5 + 4 + 2) + TABLE_DTYPE.itemsize
"""Memory of one :func:`monte_carlo` row: draws and plant pack, the kernel's
per-run outputs (scores, counters, status, t_stop) and their concatenation,
and the table row."""
CHUNK_SIMULATED_S = 640.0
"""Default chunks hold at most this many simulated seconds (about 0.2 s of
wall time), so an interrupt waits for little more than that."""


def _require_fast(scenario, what):
    """These drivers run the kernels' fast path only (a Bouc-Wen plant, the paper's sines)."""
    if not scenario.fast:
        raise PiezoloopError(f"{what} runs Bouc-Wen plants with sine references and "
                             "disturbances only; use simulate for other models and signals")


def draw_plants(nominal, n_runs, spread, seed):
    """(n_runs, 5) plant packs, each parameter uniform in nominal * [1 - spread, 1 + spread].

    The draws are made once, row after row, from ``default_rng(seed)``.
    """
    rng = np.random.default_rng(seed)
    factors = rng.uniform(1.0 - spread, 1.0 + spread, size=(n_runs, len(PARAM_NAMES)))
    return nominal.to_array()[None, :] * factors


def _run_rows(plants, job):
    """Integrate the rows of ``plants``; returns (scores, status, t_stop, counters)."""
    n = plants.shape[0]
    scores, counters = np.zeros((n, 5)), np.zeros((n, 4))
    status, t_stop = np.zeros(n, dtype=np.int64), np.zeros(n)
    K.integrate_stiff_rows(np.ascontiguousarray(plants), *job, scores, status, t_stop, counters)
    return scores, status, t_stop, counters


def monte_carlo(n_runs=1000, set=1, controller="corrected", spread=0.2, seed=0, t_end=10.0,
                disturbance="none", *, record_dt=1e-4, rtol=1e-6, atol=1e-6, dt_max=None,
                metrics_from=METRICS_FROM_S, bound=DIVERGENCE_BOUND, max_steps=10_000_000,
                workers=None, scheduler=None, chunk_size=None, memory_limit=None,
                draw="uniform", **options):
    """Closed loops with plant parameters drawn around a nominal set.

    Parameters
    ----------
    n_runs : int
        Number of loops.
    set : int
        Table I set giving the nominal plant (or ``params=PlantParams(...)``).
    controller : {"corrected", "published", "published-as-coded", "open-loop"}
    spread : float
        Relative half-width of the uniform draws, in [0, 1).
    seed : int
        Seed of ``numpy.random.default_rng``; the table depends on nothing else.
    t_end : float
        Horizon of each run, s.
    disturbance : {"none", "paper"} or Disturbance
    record_dt : float
        Grid on which the metrics are scored, s (as ``simulate``'s recording).
    rtol, atol : float
        Tolerances of the Rodas5P kernel. At 1e-6 the recorded ``y`` of the
        paper's scenario is within 1e-5 µm of a fine ode5 reference.
    dt_max : float, optional
        Largest step, s (default ``t_end``).
    metrics_from : float
        Start of the window of the tracking metrics, s.
    bound : float
        A state beyond this magnitude counts as divergence.
    max_steps : int
        Step budget per run.
    workers : int, optional
        Threads of the default pool (default: the usable cores).
    scheduler : None, "threads", "processes", "synchronous" or dask.distributed.Client
        None runs a thread pool; a string runs ``dask.compute`` with that
        scheduler; a Client maps the chunks on its cluster.
    chunk_size : int, optional
        Rows per task (default: about four tasks per worker).
    memory_limit : int or str, optional
        Bytes (or e.g. ``"8GiB"``) the table may take; see ``guard.memory_limit``.
    draw : {"uniform", "corners"}
        ``"uniform"``: ``n_runs`` plants drawn uniformly within ``±spread``;
        ``"corners"``: the 32 plants with every parameter at ``nominal * (1 ±
        spread)`` (``n_runs`` is then ignored; ``seed`` too).
    **options
        Scenario options of :func:`piezoloop.make_scenario` (``params``,
        ``gains``, ``initial``, ``reference`` and the :class:`Gains` fields),
        applied to every run. With ``sample_time > 0`` the runs are the
        sampled-data loop of :func:`piezoloop.sampled.simulate_sampled` and
        ``options`` are its keywords (``sample_time``, ``delay_samples``,
        ``sensor``, ``amplifier``, ``modes``, ``creep``, ...); ``rtol``,
        ``atol``, ``dt_max``, ``record_dt`` and ``max_steps`` do not apply
        there, and the table gains ``limit_cycle_um`` and ``oscillating``.
        Unknown keywords raise TypeError.

    Returns
    -------
    numpy.ndarray
        Structured array with one row per run and the columns of
        :data:`TABLE_DTYPE`: the metrics of ``Result.metrics`` and the drawn
        parameters (``d_p`` µm/V, ``A_bw`` µm/V, ``B_bw``, ``G_bw`` 1/V,
        ``tau`` s).

    Notes
    -----
    Row ``k`` equals ``simulate(params=PlantParams(*drawn[k]), model=<nominal>,
    solver="stiff", rtol=rtol, atol=atol, record_dt=record_dt, ...)``
    (``tests/test_batch.py``).

    The table takes ``BYTES_PER_RUN`` bytes a run; a call above
    ``guard.memory_limit(memory_limit)`` is refused before anything is drawn.
    With the default thread pool, Ctrl-C cancels the chunks not yet started
    and returns at once; the running ones finish in the background.
    """
    n_runs = integer("n_runs", n_runs, minimum=1)
    spread = real("spread", spread, minimum=0.0)
    if not spread < 1.0:
        raise PiezoloopError(f"spread must be in [0, 1), got {spread!r}")
    if isinstance(seed, (bool, float)):
        raise PiezoloopError(f"seed must be an integer, got {seed!r}")
    t_end, record_dt = (guard.positive_real(name, value)
                        for name, value in (("t_end", t_end), ("record_dt", record_dt)))
    guard.check_record_interval("record_dt", record_dt, t_end)
    rtol, atol = guard.check_tolerances(rtol, atol)
    if dt_max is not None:
        dt_max = guard.positive_real("dt_max", dt_max)
    bound = guard.check_bound(bound)
    metrics_from = guard.check_metrics_from(metrics_from)
    max_steps = integer("max_steps", max_steps, minimum=1)
    workers = None if workers is None else integer("workers", workers, minimum=1)
    chunk_size = None if chunk_size is None else integer("chunk_size", chunk_size, minimum=1)
    guard.check_memory(n_runs * BYTES_PER_RUN,
                       f"monte_carlo(n_runs={n_runs:,}) ({BYTES_PER_RUN} bytes a run)",
                       "use fewer runs, or call monte_carlo in batches with distinct seeds",
                       memory_limit)
    if draw not in ("uniform", "corners"):
        raise PiezoloopError(f"draw must be 'uniform' or 'corners', got {draw!r}")
    if options.get("sample_time"):
        return _monte_carlo_sampled(n_runs, set, controller, spread, seed, t_end, disturbance,
                                    draw, metrics_from, bound, workers, scheduler, chunk_size,
                                    options)
    scenario = make_scenario(set, controller, disturbance, **options)
    _require_fast(scenario, "monte_carlo")
    plants = _plants(scenario.plant, n_runs, spread, seed, draw)
    n_runs = plants.shape[0]
    n_grid = int(math.floor(t_end / record_dt + 1e-9)) + 1
    job = (scenario.loop(), scenario.law, scenario.initial.to_state(), float(t_end),
           float(record_dt), n_grid, float(rtol), float(atol), 1e-6, float(dt_max or t_end),
           int(max_steps), float(bound), float(metrics_from))
    workers = guard.usable_cores() if workers is None else workers
    if chunk_size is None:
        chunk_size = max(1, min(math.ceil(n_runs / (4 * workers)),
                                int(CHUNK_SIMULATED_S / t_end)))
    bounds = [(lo, min(lo + chunk_size, n_runs)) for lo in range(0, n_runs, chunk_size)]
    chunks = [plants[lo:hi] for lo, hi in bounds]

    parts = _map_chunks(_run_rows, chunks, job, workers, scheduler)
    scores = np.concatenate([p[0] for p in parts])
    status = np.concatenate([p[1] for p in parts])
    t_stop = np.concatenate([p[2] for p in parts])
    counters = np.concatenate([p[3] for p in parts])
    return _table(scenario, plants, scores, status, t_stop, counters)


def _plants(nominal, n_runs, spread, seed, draw):
    """The (n, 5) plant packs of a study: uniform draws, or the ±spread corners."""
    if draw == "corners":
        from .digital import corner_plants
        return np.array([p.to_array() for p in corner_plants(nominal, spread)])
    return draw_plants(nominal, n_runs, spread, seed)


def _map_chunks(fn, chunks, job, workers, scheduler):
    """``[fn(c, job) for c in chunks]`` on the thread pool, a dask scheduler or a Client."""
    if scheduler is None:
        return _map_interruptibly(lambda c: fn(c, job), chunks, workers)
    if isinstance(scheduler, str):
        import dask
        tasks = [dask.delayed(fn)(c, job) for c in chunks]
        kwargs = {"num_workers": workers} if scheduler in ("threads", "processes") else {}
        return list(dask.compute(*tasks, scheduler=scheduler, **kwargs))
    if hasattr(scheduler, "map") and hasattr(scheduler, "gather"):
        return scheduler.gather(scheduler.map(fn, chunks, job=job, pure=False))
    raise PiezoloopError(f"scheduler must be None, a dask scheduler name or a "
                         f"dask.distributed.Client, got {scheduler!r}")


SAMPLED_TABLE_DTYPE = np.dtype(TABLE_DTYPE.descr + [("limit_cycle_um", np.float64),
                                                     ("oscillating", np.bool_),
                                                     ("limit_cycle_measured", np.bool_)])
"""Columns of a sampled-data :func:`monte_carlo` table: :data:`TABLE_DTYPE`
(``steps`` is the number of samples, ``rhs_evaluations`` 0) plus the
limit-cycle amplitude (µm) and the oscillation flag of
:func:`piezoloop.sampled.simulate_sampled`, and whether they were measured: where the
metric window held too few samples (the run's metrics say None), ``limit_cycle_measured``
is False, ``limit_cycle_um`` NaN and ``oscillating`` False (a boolean column has no None)."""


def _sampled_rows(plants, job):
    """Metrics dicts of the sampled-data runs of the rows of ``plants`` (one thread)."""
    from .sampled import corners
    set_no, t_end, options = job
    return corners(set_no, t_end=t_end, workers=1, plants=[PlantParams(*row) for row in plants],
                   **options)


def _monte_carlo_sampled(n_runs, set_no, controller, spread, seed, t_end, disturbance, draw,
                         metrics_from, bound, workers, scheduler, chunk_size, options):
    """:func:`monte_carlo` on the sampled-data loop (``sampled.corners`` per chunk)."""
    from .params import plant_from_set, set_number, validate_plant
    custom = options.get("params") is not None
    nominal = validate_plant(options["params"] if custom else plant_from_set(set_no))
    options = dict(options, params=nominal, controller=controller, disturbance=disturbance,
                   metrics_from=metrics_from, bound=bound)
    plants = _plants(nominal, n_runs, spread, seed, draw)
    n = plants.shape[0]
    workers = guard.usable_cores() if workers is None else workers
    if chunk_size is None:
        chunk_size = max(1, math.ceil(n / (4 * workers)))
    chunks = [plants[lo:lo + chunk_size] for lo in range(0, n, chunk_size)]
    rows = [r for part in _map_chunks(_sampled_rows, chunks, (set_no, float(t_end), options),
                                      workers, scheduler) for r in part]
    table = np.zeros(n, dtype=SAMPLED_TABLE_DTYPE)
    table["run"] = np.arange(n)
    table["set"] = -1 if custom else set_number(set_no)
    for k, r in enumerate(rows):
        table[k]["controller"] = r["controller"]
        table[k]["disturbance"] = r["disturbance"]
        table[k]["diverged"] = r["diverged"]
        table[k]["diverged_at_s"] = np.nan if r["diverged_at_s"] is None else r["diverged_at_s"]
        table[k]["divergence_kind"] = "loop" if r["diverged"] else ""
        for name in METRIC_FIELDS + ("limit_cycle_um",):
            table[k][name] = np.nan if r[name] is None else r[name]
        table[k]["oscillating"] = bool(r["oscillating"])
        table[k]["limit_cycle_measured"] = r["oscillating"] is not None
        table[k]["steps"] = round(t_end / options["sample_time"])
    for i, name in enumerate(PARAM_NAMES):
        table[name] = plants[:, i]
    return table


def _map_interruptibly(fn, items, workers):
    """``[fn(x) for x in items]`` on a thread pool whose waits Ctrl-C can break.

    The main thread waits in short timeouts, so a KeyboardInterrupt (or a
    SIGTERM handler's exception) is raised at once; the pending items are
    then cancelled and the running ones left to finish in the background.
    """
    pool = ThreadPoolExecutor(max_workers=workers)
    try:
        futures = _submit_all(pool, fn, items)
        out = []
        for f in futures:
            while True:
                try:
                    out.append(f.result(timeout=guard.JOIN_POLL_S))
                    break
                except FuturesTimeout:
                    continue
    except BaseException as exc:
        pool.shutdown(wait=False, cancel_futures=True)
        # An interrupt that lands inside threading's own lock handling makes the
        # lock's exit fail too ("release unlocked lock"): report the interrupt.
        if (isinstance(exc, RuntimeError) and exc.__context__ is not None
                and not isinstance(exc.__context__, Exception)):
            raise exc.__context__ from None
        raise
    pool.shutdown(wait=True)
    return out


def _submit_all(pool, fn, items):
    """Submit every item with SIGINT and SIGTERM held back.

    ``submit`` takes the pool's locks once per item; a signal handler raising
    in the middle of that leaves a lock half-released (seen with 15,625 chunks:
    RuntimeError instead of KeyboardInterrupt). Signals that arrive meanwhile
    are delivered as soon as the mask is restored, a fraction of a second later.
    """
    held = {signal.SIGINT, signal.SIGTERM}
    can_hold = (hasattr(signal, "pthread_sigmask")  # not on Windows
                and threading.current_thread() is threading.main_thread())
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held) if can_hold else None
    try:
        return [pool.submit(fn, x) for x in items]
    finally:
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _table(scenario, plants, scores, status, t_stop, counters):
    n = plants.shape[0]
    table = np.zeros(n, dtype=TABLE_DTYPE)
    diverged = status != K.STATUS_OK
    table["run"] = np.arange(n)
    table["set"] = -1 if scenario.set_number is None else scenario.set_number
    table["controller"] = scenario.controller
    table["disturbance"] = scenario.disturbance_name
    table["diverged"] = diverged
    table["diverged_at_s"] = np.where(diverged, t_stop, np.nan)
    solver_failed = (status == K.STATUS_STEP_COLLAPSE) | (status == K.STATUS_MAX_STEPS)
    table["divergence_kind"] = np.where(diverged, np.where(solver_failed, "solver", "loop"), "")
    has_error = (~diverged) & (scores[:, 2] > 0) & (scenario.controller != "open-loop")
    with np.errstate(invalid="ignore", divide="ignore"):
        table["max_abs_error_um"] = np.where(has_error, scores[:, 0], np.nan)
        table["rms_error_um"] = np.where(has_error, np.sqrt(scores[:, 1] / scores[:, 2]), np.nan)
    table["max_abs_u_V"] = scores[:, 3]
    table["max_abs_udot_V_per_s"] = scores[:, 4]
    for i, name in enumerate(PARAM_NAMES):
        table[name] = plants[:, i]
    table["steps"] = counters[:, 0]
    table["rhs_evaluations"] = counters[:, 1]
    return table


def run_long(set=1, controller="corrected", disturbance="none", t_end=3600.0, dt=1e-4,
             solver="ode5", *, record_dt=1e-2, chunk_s=10.0, progress=True, rtol=1e-8,
             atol=1e-8, bound=DIVERGENCE_BOUND, metrics_from=METRICS_FROM_S,
             check_stability=True, memory_limit=None, **options):
    """A long simulation in chunks, with a decimated record and a progress bar.

    Parameters
    ----------
    set, controller, disturbance
        As :func:`piezoloop.simulate`.
    t_end : float
        Horizon, s (default one hour).
    dt : float
        Fixed step of ``ode5`` (or another ``odeN``), s.
    solver : {"ode5", "ode4", "ode2", "ode1", "stiff"}
    record_dt : float
        Recording interval, s; a whole multiple of ``dt`` for fixed steps.
    chunk_s : float
        Simulated seconds per kernel call (at most; fixed-step calls are also
        capped at ``guard.FIXED_CHUNK_EVALUATIONS`` evaluations so Ctrl-C acts
        within a fraction of a second); memory is the record.
    progress : bool
        Show a rich progress bar on stderr.
    rtol, atol : float
        Tolerances of ``stiff`` (validated for every solver).
    bound, metrics_from
        As :func:`piezoloop.run`.
    check_stability, memory_limit
        As :func:`piezoloop.run`: a fixed ``dt`` clearly beyond the stability
        limit, or a record above the memory limit, is refused up front.
    **options
        Scenario options of :func:`piezoloop.make_scenario`.

    Returns
    -------
    Result
        As ``simulate`` returns, recorded every ``record_dt``; ``stats``
        counts chunks, steps and evaluations. A fixed-step run equals
        ``simulate`` with the same ``record_dt`` bit for bit.
    """
    if solver not in FIXED_SOLVERS and solver != "stiff":
        raise PiezoloopError(f"solver must be one of {', '.join(FIXED_SOLVERS)}, stiff; "
                             f"got {solver!r}")
    t_end, dt, record_dt, chunk_s = (
        guard.positive_real(name, value)
        for name, value in (("t_end", t_end), ("dt", dt), ("record_dt", record_dt),
                            ("chunk_s", chunk_s)))
    guard.check_record_interval("record_dt", record_dt, t_end)
    rtol, atol = guard.check_tolerances(rtol, atol)
    bound = guard.check_bound(bound)
    metrics_from = guard.check_metrics_from(metrics_from)
    if not isinstance(progress, (bool, np.bool_)):
        raise PiezoloopError(f"progress must be True or False, got {progress!r}")
    if solver == "stiff":
        every, unit = 1, record_dt      # chunk in whole recording intervals
    else:
        every = int(round(record_dt / dt))
        if every < 1 or abs(every * dt - record_dt) > 1e-9 * dt:
            raise PiezoloopError(f"record_dt must be a whole multiple of dt = {dt}")
        unit = dt
    n_units = int(round(t_end / unit))
    if abs(n_units * unit - t_end) > 1e-9 * t_end:
        raise PiezoloopError(f"t_end = {t_end} is not a whole number of steps {unit}")
    n_rec = n_units // every + 1
    guard.check_record_memory(n_rec, record_dt, memory_limit, suggest_run_long=False)
    scenario = make_scenario(set, controller, disturbance, **options)
    _require_fast(scenario, "run_long")
    tab = FIXED_SOLVERS.get(solver)
    if tab is not None and check_stability:
        guard.check_fixed_step(scenario, solver, dt, t_end, bound)
    P = scenario.loop()
    z = scenario.initial.to_state()
    z_end = np.empty(K.N_STATE)
    per_chunk = max(every, int(round(chunk_s / unit)) // every * every)
    rec_t, rec_z, rec_o = np.empty(n_rec), np.empty((n_rec, K.N_STATE)), np.empty((n_rec, K.N_OUT))
    status, n_done, t_reached, stats = K.STATUS_OK, 0, 0.0, {"solver": solver, "chunks": 0,
                                                            "steps": 0, "rhs_evaluations": 0}
    bar = _progress_bar(t_end) if progress else None
    try:
        if tab is not None:
            # one chunked driver: the global step count keeps simulate's time grid
            def advance(steps_done):
                if bar is not None:
                    bar[0].update(bar[1], completed=min(steps_done * dt, t_end))
            chunk_steps = min(per_chunk, max(1, guard.FIXED_CHUNK_EVALUATIONS // tab.b.shape[0]))
            n_done, status, t_reached, calls = guard.integrate_fixed_chunked(
                z, 0.0, float(dt), n_units, every, *tab.stages, P,
                scenario.law, float(bound), rec_t, rec_z, rec_o, z_end, chunk_steps=chunk_steps,
                on_chunk=advance)
            steps = n_units if status == K.STATUS_OK else int(round(t_reached / dt))
            stats.update(chunks=calls, steps=steps, rhs_evaluations=steps * tab.b.shape[0])
        else:
            c_t, c_z, c_o = (np.empty(per_chunk + 1), np.empty((per_chunk + 1, K.N_STATE)),
                             np.empty((per_chunk + 1, K.N_OUT)))
        done_units = n_units if tab is not None else 0
        while done_units < n_units and status == K.STATUS_OK:
            m = min(per_chunk, n_units - done_units)
            t0 = done_units * unit
            counters, scores = np.zeros(4), np.zeros(5)
            n, status, t_reached = guard.call_interruptibly(
                K.integrate_stiff, z, t0, t0 + m * unit, float(record_dt), m + 1, float(rtol),
                float(atol), 1e-6, float(chunk_s), 10**9, P, scenario.law,
                float(bound), float(metrics_from), c_t, c_z, c_o, z_end, counters, scores)
            stats["steps"] += int(counters[0])
            stats["rhs_evaluations"] += int(counters[1])
            # row 0 of a chunk repeats the last row of the previous one
            first = 0 if done_units == 0 else 1
            take = n - first
            rec_t[n_done:n_done + take] = c_t[first:n]
            rec_z[n_done:n_done + take] = c_z[first:n]
            rec_o[n_done:n_done + take] = c_o[first:n]
            n_done += take
            z = z_end.copy()
            done_units += m
            stats["chunks"] += 1
            if bar is not None:
                bar[0].update(bar[1], completed=min(done_units * unit, t_end))
    finally:
        if bar is not None:
            bar[0].stop()
    kind = None if status == K.STATUS_OK else guard.classify_divergence(
        scenario, status, t_reached, t_end, solver, dt, bound, STATUS_TEXT[int(status)])
    return wrap_result(scenario, rec_t[:n_done], rec_z[:n_done], rec_o[:n_done], status,
                       t_reached, z_end, stats, metrics_from, kind)


def _progress_bar(t_end):
    """A started rich progress bar over simulated seconds, on stderr."""
    from rich.console import Console
    from rich.progress import (BarColumn, Progress, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)
    bar = Progress(TextColumn("simulating"), BarColumn(),
                   TextColumn("{task.completed:.0f}/{task.total:.0f} s"),
                   TimeElapsedColumn(), TimeRemainingColumn(),
                   console=Console(stderr=True))
    task = bar.add_task("simulate", total=t_end)
    bar.start()
    return bar, task
