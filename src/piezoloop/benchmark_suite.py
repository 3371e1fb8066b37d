"""The comparison suite: the corrected law against tuned baselines (``piezoloop benchmark``).

One row per controller x reference x condition x plant, measured on the
sampled-data loop (``piezoloop.digital``); ``results.json``, ``summary.md``
(tables, winners in bold, a sentence per reference) and figures. The
method, the tunings and the reading of the numbers are in
``docs/baselines.md``. Units: µm, V, s, Hz.

Conditions
----------
``ideal``
    The digital loop at 100 kHz, no delay, no sensor or amplifier effects,
    for every controller: the stand-in for continuous time (the baselines
    have no continuous-time form; the corrected law at 100 kHz is within
    1e-4 µm of its continuous form, ``test_ideal_condition_is_the_continuous_law_to_first_order``).
``realistic``
    ``digital.REALISTIC`` (10 kHz, one sample of delay, 10 nm noise, 16-bit
    converters, ±150 V, 10 V/ms, modes at 1 and 3 kHz, creep).
``corners``
    ``realistic`` on the 32 ±20 % corners of the plant (the model nominal);
    each metric is the worst over the corners.
``pi-plant``
    ``realistic`` with a Prandtl-Ishlinskii true plant fitted to set 1
    (``PrandtlIshlinskii.approximating(TABLE_I[1])``, 10 plays; structure
    mismatch), every controller keeping its set 1 Bouc-Wen model; set 1 only.

Every controller uses the same tuning in every condition (the corrected
law its ``DIGITAL_GAINS``, corrected-notch ``digital.NOTCH_GAINS_BY_SET`` of
the set (with the internal model and the disturbance observer the rule allows there,
docs/digital.md sections 10 and 15), the published law the paper's gains, the
baselines :func:`piezoloop.baselines.tune` for the realistic condition, with the DAC's
noise shaping (4q) on the sets where corrected-notch has it: :func:`baseline_shaping`, the
same output stage for every controller of a set); every run starts at rest.
"""

import functools
import json
import math
import os
from dataclasses import dataclass

import numpy as np

from . import digital
from .params import InitialConditions, PiezoloopError, TABLE_I
from .guard import usable_cores
from .report import markdown_cell
from .signals import MultiSine, Sine, Steps, Triangle

CONTROLLERS = ("corrected", "corrected-notch", "pi", "pi-notch", "feedforward", "feedforward-pi",
               "published")
LAWS = ("corrected", "corrected-notch")
BASELINE_KINDS = tuple(c for c in CONTROLLERS if c not in LAWS + ("published",))
"""The baselines of the suite (``piezoloop.baselines.KINDS``)."""
"""piezoloop's laws in the suite; the margins compare the better of them with the best
baseline (the published law is the paper's, not a contender)."""
NOTCH_DESIGN = dict(zip(("notch_hz", "notch_zeta"), digital.REALISTIC["modes"][0]))
"""The mode ``corrected-notch`` notches in every condition (the realistic stage's first
mode): every controller keeps its design in every condition."""
REST = InitialConditions(x=0.0, h=0.0, x_hat=0.0, h_hat=0.0, u=0.0)
METRICS_FROM_S = 2.0
TIE_UM = 1e-3
"""A loss by less than 1 nm (a tenth of the sensor noise) counts as a tie in the sentences."""
TIE_FRACTION = 0.05
"""A loss by less than 5 % of the best baseline's max error counts as a tie."""
OSC_FRACTION = 0.1
"""A limit-cycle line counts as oscillation only above this fraction of the RMS error."""
SETTLE_BAND = 0.01
"""Settling band: 1 % of the step."""
SATURATED_PCT = 1.0
"""A row is marked ``sat`` when the applied voltage sits at an amplifier limit more than this
percentage of the metric window."""
IDEAL = dict(sample_time=1e-5, delay_samples=0)
"""The ideal condition: 100 kHz, no delay, exact converters and amplifier."""


@dataclass(frozen=True)
class Case:
    """A reference of the suite: the signal, the run's horizon (s), its kind."""

    name: str
    signal: object
    t_end: float
    kind: str            # "sine", "triangle", "multisine", "steps"
    frequency_hz: float = math.nan


def _steps():
    times = (2.0, 2.4, 2.8, 3.2, 3.6)
    levels = (40.0, -40.0, 10.0, 70.0, 0.0)
    return Steps(times=times, levels=levels, rise_time=0.02, initial=0.0)


STROKE_UM = 160.0
"""The range of the stage the suite drives, µm: ±80 µm, the paper's reference (the 80 µm
sine at 0.1 Hz), the widest swing of the suite, inside the ±100 µm ADC range and what ±150 V
reach on sets 1-3. The field's references are sized on it (triangles over 80 %, steps of
10 % and 80 %) and the ``*_pct_stroke`` metrics are per cent of it."""
FIELD_TRIANGLE_FRACTION = 0.8
"""The field's triangles span 80 % of :data:`STROKE_UM` (±64 µm)."""


def _field_steps(fraction):
    """Steps of ``fraction`` of the stroke inside the metric window (t >= 2 s): up, down,
    the other way, back; the 80 % staircase is pre-positioned at -40 % of the stroke at
    1 s (outside the window, so its settling is not scored)."""
    s = fraction * STROKE_UM
    if fraction <= 0.5:
        times, levels = (2.0, 2.4, 2.8, 3.2), (s, 0.0, -s, 0.0)
    else:
        times, levels = (1.0, 2.0, 2.4, 2.8, 3.2), (-s / 2, s / 2, -s / 2, s / 2, -s / 2)
    return Steps(times=times, levels=levels, rise_time=0.02, initial=0.0)


def _field_multisine():
    """0.1-100 Hz, ten lines, amplitudes falling with frequency, Schroeder phases; the
    amplitudes sum to 62 µm, under the triangles' ±64 µm."""
    f = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0)
    a = (16.0, 12.0, 9.0, 7.0, 5.0, 4.0, 3.0, 2.5, 2.0, 1.5)
    ph = tuple(math.pi * k * k / len(f) for k in range(len(f)))
    return MultiSine(a, f, ph)


def references(quick=False):
    """The suite's references (amplitudes within what ±150 V reach on sets 1-3).

    The first seven are the suite's own; the rest are the field's standard references
    (issue 20), sized on :data:`STROKE_UM`: triangles at 1, 10 and 100 Hz over 80 % of
    the stroke, a 0.1-100 Hz multi-sine, steps of 10 % and 80 % of the stroke.
    ``quick`` shortens the horizons to what the metric window (t >= 2 s) needs: one
    period of a periodic reference below 2 Hz (the 0.1 Hz sine keeps its 12 s, a full
    period, for its hysteresis ratio), five periods (at least 0.2 s) above.
    """
    f_ms = (0.1, 0.5, 2.0, 5.0, 10.0, 20.0)
    a_ms = (30.0, 15.0, 8.0, 4.0, 2.0, 1.0)
    ph_ms = tuple(math.pi * k * k / len(f_ms) for k in range(len(f_ms)))  # Schroeder phases
    a_tri = FIELD_TRIANGLE_FRACTION * STROKE_UM / 2.0
    cases = [
        Case("sine 0.1 Hz", Sine(80.0, 0.1), 12.0, "sine", 0.1),
        Case("sine 1 Hz", Sine(60.0, 1.0), 4.0, "sine", 1.0),
        Case("sine 10 Hz", Sine(40.0, 10.0), 2.5, "sine", 10.0),
        Case("sine 50 Hz", Sine(20.0, 50.0), 2.5, "sine", 50.0),
        Case("triangle 1 Hz", Triangle(60.0, 1.0), 4.0, "triangle", 1.0),
        Case("multi-sine 0.1-20 Hz", MultiSine(a_ms, f_ms, ph_ms), 12.0, "multisine"),
        Case("steps", _steps(), 4.0, "steps"),
        Case("triangle 1 Hz 80 %", Triangle(a_tri, 1.0), 4.0, "triangle", 1.0),
        Case("triangle 10 Hz 80 %", Triangle(a_tri, 10.0), 2.5, "triangle", 10.0),
        Case("triangle 100 Hz 80 %", Triangle(a_tri, 100.0), 2.5, "triangle", 100.0),
        Case("multi-sine 0.1-100 Hz", _field_multisine(), 12.0, "multisine"),
        Case("steps 10 %", _field_steps(0.1), 4.0, "steps"),
        Case("steps 80 %", _field_steps(0.8), 4.0, "steps"),
    ]
    if quick:
        cases = [Case(c.name, c.signal, _quick_horizon(c), c.kind, c.frequency_hz)
                 for c in cases]
    return cases


def _quick_horizon(case):
    if case.kind == "steps" or case.name == "sine 0.1 Hz":
        return case.t_end
    if case.kind in ("sine", "triangle") and case.frequency_hz >= 2.0:
        return min(case.t_end, METRICS_FROM_S + max(0.2, 5.0 / case.frequency_hz))
    return min(case.t_end, METRICS_FROM_S + 1.0)


PI_PLANT_SETS = (1,)
"""Sets with a ``pi-plant`` condition: the fit of :func:`pi_plant` is made and checked
(docs/models.md) for set 1 only; docs/baselines.md section 3 says why."""


N_SUITE_REFERENCES = 7
"""The suite's own references come first in :func:`references`; the field's follow."""
QUICK_FIELD_CONDITIONS = ("realistic",)
"""``--quick`` runs the field's references in the realistic condition only (the full suite
runs them in every condition): the quick subset keeps a row of every controller on every
reference without tripling the field's share of its time (the 100 kHz ideal rows are the
dearest)."""


def plan(quick=False):
    """The tasks: (controller, reference index, condition, plant set) in table order."""
    plants = (1,) if quick else (1, 2, 3)
    conditions = ("ideal", "realistic") if quick else ("ideal", "realistic", "corners")
    refs = range(len(references(quick)))
    tasks = []
    for p in plants:
        conds = conditions + (("pi-plant",) if p in PI_PLANT_SETS else ())
        tasks += [(c, i, cond, p) for cond in conds for i in refs for c in CONTROLLERS
                  if not (quick and i >= N_SUITE_REFERENCES
                          and cond not in QUICK_FIELD_CONDITIONS)]
    return tasks


@functools.lru_cache(maxsize=4)
def pi_plant(set_no=1):
    """The Prandtl-Ishlinskii true plant of the ``pi-plant`` condition: fitted to the set."""
    from .models import PrandtlIshlinskii
    return PrandtlIshlinskii.approximating(TABLE_I[set_no])


# ======================================================================================
# metrics
# ======================================================================================

def hysteresis_ratio(y_d, y, y_d_dot):
    """Closed-loop hysteresis ratio: the loop's largest width over its peak-to-peak output.

    ``H = max |y_up(y_d) - y_down(y_d)| / (max y - min y)`` (dimensionless): the field's
    figure for a hysteresis loop, its largest width in the output direction over the
    output's peak-to-peak, as the paper's group reports it (Rakotondrabe, IEEE TASE 8(2),
    2011, the paper's [4]; ACC 2012: "initially 23 % ... reduced to less than 2.5 %";
    docs/baselines.md section 6), here of the loop of y against y_d.

    Notes
    -----
    The rising (``y_d_dot > 0``) and falling samples are each interpolated on a grid of
    y_d over the middle 90 % of its range (at the turning points the two branches meet,
    and an interpolation there would extrapolate); the width is the largest gap between
    the two branches on that grid.
    """
    lo, hi = float(np.min(y_d)), float(np.max(y_d))
    rng = hi - lo
    span = float(np.max(y) - np.min(y))
    if rng <= 0 or span <= 0:
        return math.nan
    grid = np.linspace(lo + 0.05 * rng, hi - 0.05 * rng, 200)
    out = []
    for mask in (y_d_dot > 0, y_d_dot < 0):
        if mask.sum() < 4:
            return math.nan
        a, b = y_d[mask], y[mask]
        order = np.argsort(a)
        out.append(np.interp(grid, a[order], b[order]))
    return float(np.max(np.abs(out[0] - out[1])) / span)


def step_metrics(t, y, steps):
    """Worst settling time to 1 % (s, from the ramp's start) and overshoot (% of the step)."""
    settle, over = 0.0, 0.0
    prev = steps.initial
    edges = list(steps.times) + [math.inf]
    for i, (t0, level) in enumerate(zip(steps.times, steps.levels)):
        size = level - prev
        mask = (t >= t0) & (t < edges[i + 1])
        tt, yy = t[mask], y[mask]
        prev = level
        if size == 0 or tt.size == 0:
            continue
        out = np.abs(yy - level) > SETTLE_BAND * abs(size)
        if out[-1]:
            settle = math.inf
        elif out.any():
            settle = max(settle, float(tt[np.nonzero(out)[0][-1] + 1] - t0))
        over = max(over, float(max(0.0, np.max((yy - level) * math.copysign(1.0, size)))
                               / abs(size) * 100.0))
    return settle, over


def row_metrics(case, r):
    """The suite's metrics of one run (SampledResult or continuous Result)."""
    t = np.asarray(r.t)
    diverged = bool(r.divergence is not None)
    m = {"diverged": diverged, "oscillating": diverged,
         "limit_cycle_um": r.metrics.get("limit_cycle_um"),
         "limit_cycle_hz": r.metrics.get("limit_cycle_hz")}
    keys = ("max_abs_error_um", "rms_error_um", "max_abs_error_pct", "rms_error_pct",
            "max_abs_error_pct_stroke", "rms_error_pct_stroke", "hysteresis_ratio",
            "peak_voltage_V", "rms_voltage_V", "saturated_pct", "slew_limited_pct",
            "settling_time_s", "overshoot_pct")
    for k in keys:
        m[k] = None
    if diverged:
        m["diverged_at_s"] = float(r.divergence.time_s)
        return m
    mask = t >= METRICS_FROM_S - 1e-12
    y, y_d, u = np.asarray(r.y)[mask], np.asarray(r.y_d)[mask], np.asarray(r.u)[mask]
    e = y - y_d
    rng = float(np.max(y_d) - np.min(y_d))
    m["max_abs_error_um"] = float(np.max(np.abs(e)))
    m["rms_error_um"] = float(np.sqrt(np.mean(e * e)))
    m["max_abs_error_pct"] = 100.0 * m["max_abs_error_um"] / rng
    m["rms_error_pct"] = 100.0 * m["rms_error_um"] / rng
    m["max_abs_error_pct_stroke"] = 100.0 * m["max_abs_error_um"] / STROKE_UM
    m["rms_error_pct_stroke"] = 100.0 * m["rms_error_um"] / STROKE_UM
    m["peak_voltage_V"] = float(np.max(np.abs(u)))
    m["rms_voltage_V"] = float(np.sqrt(np.mean(u * u)))
    amp = getattr(getattr(r, "scenario", None), "amplifier", None)
    if amp is not None and (math.isfinite(amp.u_min) or math.isfinite(amp.u_max)):
        q = max(amp.quantum_V, 1e-9)     # the DAC's top code sits a step below u_max
        m["saturated_pct"] = 100.0 * float(np.mean((u >= amp.u_max - q) | (u <= amp.u_min)))
    slew = getattr(amp, "slew_V_per_ms", None)
    if slew is not None and math.isfinite(slew) and u.size > 1:
        # the applied voltage moving by the slew limit's whole step: the amplifier, not
        # the controller, sets the motion (the field's 100 Hz triangle over 80 % of the
        # stroke asks about 24 V/ms of the 10 V/ms amplifier)
        step = slew * 1e3 * float(np.median(np.diff(t[mask])))
        m["slew_limited_pct"] = 100.0 * float(np.mean(np.abs(np.diff(u)) >= step * (1 - 1e-6)))
    # a spectral line above 200 Hz of more than 2 nm (digital.limit_cycle) that is also
    # more than OSC_FRACTION of the RMS error: a limit cycle, not the harmonics of a
    # tracking error that is large anyway
    lc = r.metrics.get("limit_cycle_um")
    m["oscillating"] = (None if lc is None and "limit_cycle_um" in r.metrics  # not measured
                        else bool(lc is not None and lc > digital.LIMIT_CYCLE_UM
                                  and lc > OSC_FRACTION * m["rms_error_um"]))
    if case.kind in ("sine", "triangle"):
        period = 1.0 / case.frequency_hz
        last = t[mask] >= t[mask][-1] - period
        _, yd_dot, _ = case.signal.evaluate(t[mask][last])
        m["hysteresis_ratio"] = hysteresis_ratio(y_d[last], y[last], yd_dot)
    if case.kind == "steps":
        m["settling_time_s"], m["overshoot_pct"] = step_metrics(t[mask], y, case.signal)
    return m


def _worst(rows):
    """Worst case over corner runs: max of each number, any flag, the earliest divergence
    (``diverged_at_s``) and how many corners diverged (``corners_diverged``)."""
    out = {}
    keys = list(dict.fromkeys(k for r in rows for k in r))
    for k in keys:
        vals = [r.get(k) for r in rows]
        if k == "diverged_at_s":
            out[k] = float(min(v for v in vals if v is not None))
        elif any(isinstance(v, bool) for v in vals):
            out[k] = any(bool(v) for v in vals)
        elif all(v is None for v in vals):
            out[k] = None
        elif any(v is None for v in vals):      # some corner diverged
            out[k] = None
        else:
            out[k] = float(np.max(vals))
    out["corners_diverged"] = sum(1 for r in rows if r.get("diverged"))
    return out


# ======================================================================================
# one task
# ======================================================================================

def _options(condition):
    if condition == "ideal":
        return dict(IDEAL)
    return dict(digital.REALISTIC)


def law_gains(controller, set_no):
    """The gains a piezoloop law's rows run with on Table I set ``set_no`` (in every
    condition): the corrected law :data:`~piezoloop.digital.DIGITAL_GAINS` (its default),
    corrected-notch the set's :data:`~piezoloop.digital.NOTCH_GAINS_BY_SET`. The loop
    table and the bandwidth table's linear loops analyse these, not the kinds' defaults."""
    if controller == "corrected-notch":
        return digital.NOTCH_GAINS_BY_SET[set_no]
    if controller == "corrected":
        return digital.DIGITAL_GAINS
    raise PiezoloopError(f"law_gains: {controller!r} is not one of piezoloop's laws {LAWS}")


def baseline_shaping(set_no):
    """Whether the baselines' rows on set ``set_no`` run with the DAC's noise shaping (4q)
    (``baselines.tune(..., dac_shaping=True)``): where corrected-notch's gains have it
    (``Gains.dac_shaping`` of :data:`~piezoloop.digital.NOTCH_GAINS_BY_SET`), the same
    output stage for every controller of the set (docs/baselines.md "4a, set 3's slow
    rows", docs/digital.md section 18)."""
    return law_gains("corrected-notch", set_no).dac_shaping != 0.0


def baseline_tuning(kind, set_no):
    """The tuning a baseline's rows run with on set ``set_no`` in the realistic condition
    (what ``pl.simulate(controller=kind, **digital.REALISTIC)`` derives: ``baselines.tune``
    of the set's model with the realistic modes at 10 kHz, and the DAC's noise shaping
    where :func:`baseline_shaping` says); the loop table analyses it (the shaping leaves
    the linear loop as it is)."""
    from . import baselines

    R = digital.REALISTIC
    return baselines.tune(kind, TABLE_I[set_no], sample_time=R["sample_time"],
                          modes=R["modes"], dac_shaping=baseline_shaping(set_no))


def run_one(controller, case, condition, set_no, params=None, metrics_from=METRICS_FROM_S,
            **extra):
    """One simulation of the suite; returns the result object (traces and metrics)."""
    import piezoloop as pl

    model = TABLE_I[set_no]
    opts = _options(condition)
    if controller == "corrected-notch":
        opts.update(NOTCH_DESIGN, gains=law_gains(controller, set_no))
    elif condition != "ideal" and controller in BASELINE_KINDS and baseline_shaping(set_no):
        # (4q) the set's output stage (the ideal condition has no DAC to shape)
        opts.update(tuning=baseline_tuning(controller, set_no))
    opts.update(extra)
    if condition == "pi-plant" and params is None:
        params = pi_plant(set_no)
    return pl.simulate(None if params is not None else set_no, controller,
                       t_end=case.t_end, reference=case.signal, initial=REST,
                       params=params if params is not None else model, model=model,
                       metrics_from=metrics_from, warn=False, **opts)


FIGURE_SET = 1
"""The set whose realistic runs :func:`figures` draws."""


def _figure_trace(r):
    """What :func:`figures` draws of a run: its traces over the metric window."""
    from types import SimpleNamespace

    t = np.asarray(r.t)
    m = t >= METRICS_FROM_S
    return SimpleNamespace(t=t[m], y_d=np.asarray(r.y_d)[m], y=np.asarray(r.y)[m],
                           error=np.asarray(r.error)[m], u=np.asarray(r.u)[m])


def run_task(task, quick=False, keep=None):
    """One row of the table (a dict); a pure function of the task (seeded noise).

    ``keep``: a dict that receives, for a realistic run of :data:`FIGURE_SET`, the traces
    :func:`figures` draws (``keep[(controller, reference index)]``), so that the figures
    do not run the same simulation again."""
    controller, i, condition, set_no = task
    case = references(quick)[i]
    row = {"controller": controller, "reference": case.name, "condition": condition,
           "plant": f"set {set_no}"}
    if condition == "corners":
        nominal = TABLE_I[set_no]
        rows = [row_metrics(case, run_one(controller, case, condition, set_no, params=p))
                for p in digital.corner_plants(nominal)]
        row.update(status="ok", corners=len(rows), **_worst(rows))
        return row
    r = run_one(controller, case, condition, set_no)
    row.update(status="ok", **row_metrics(case, r))
    if keep is not None and condition == "realistic" and set_no == FIGURE_SET:
        keep[(controller, i)] = _figure_trace(r)
    return row


def _chunk(tasks, quick, keep=None):
    return [run_task(t, quick, keep) for t in tasks]


def _pool_size(workers):
    if workers is None:
        workers = usable_cores()
    return max(1, int(workers))


def run_suite(quick=False, scheduler=None, workers=None, keep=None):
    """All rows, in :func:`plan` order, whatever runs them.

    Parameters
    ----------
    quick : bool
        Set 1, conditions ideal, realistic and pi-plant, shortened horizons.
    scheduler : None, "threads", "processes", "synchronous" or an address "tcp://..."
        None and "threads": a thread pool (the kernels release the GIL);
        "processes": a process pool; an address: a dask.distributed cluster.
    workers : int, optional
        Pool size (default the usable cores).
    keep : dict, optional
        Filled with the figures' traces (:func:`run_task`) where the tasks run in this
        process (threads, synchronous); other schedulers leave it alone.
    """
    tasks = plan(quick)
    workers = _pool_size(workers)
    # chunks of tasks, largest first so the pool stays busy
    chunks = [tasks[k::max(1, 4 * workers)] for k in range(max(1, 4 * workers))]
    chunks = [c for c in chunks if c]
    if scheduler in (None, "threads", "synchronous") and (workers == 1 or
                                                          scheduler == "synchronous"):
        parts = [_chunk(c, quick, keep) for c in chunks]
    elif scheduler in (None, "threads"):
        from concurrent.futures import ThreadPoolExecutor
        with ThreadPoolExecutor(max_workers=workers) as pool:
            parts = list(pool.map(lambda c: _chunk(c, quick, keep), chunks))
    elif scheduler == "processes":
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(max_workers=workers) as pool:
            parts = list(pool.map(_chunk, chunks, [quick] * len(chunks)))
    elif isinstance(scheduler, str) and "://" in scheduler:
        try:
            from dask.distributed import Client
        except ImportError as exc:    # pragma: no cover
            raise PiezoloopError("--scheduler ADDRESS needs dask.distributed") from exc
        try:
            client = Client(scheduler, timeout=10)
        except OSError as exc:
            raise PiezoloopError(f"cannot reach the scheduler at {scheduler}: {exc}") from None
        try:
            parts = client.gather(client.map(_chunk, chunks, quick=quick, pure=False))
        finally:
            client.close()
    else:
        raise PiezoloopError(f"scheduler must be threads, processes, synchronous or an "
                             f"address tcp://host:port, got {scheduler!r}")
    by_task = {}
    for c, p in zip(chunks, parts):
        for t, r in zip(c, p):
            by_task[t] = r
    return [by_task[t] for t in tasks]


# ======================================================================================
# loop analysis of every controller (the reason behind the numbers)
# ======================================================================================

def loop_table(set_no=1):
    """Crossover, margins and peak sensitivity of each closed-loop controller, realistic
    linear elements (modes, creep, 10 kHz, one sample of delay; all from
    :func:`piezoloop.baselines.grid_margins` of the linearised loop), each with the gains its
    rows run with (:func:`law_gains`, :func:`baseline_tuning`; ``gains`` in each entry)."""
    from . import analysis, baselines

    model = TABLE_I[set_no]
    R = digital.REALISTIC
    rows = []
    for law in LAWS:
        g = law_gains(law, set_no)
        a = analysis.loop(model, g, R["sample_time"], R["delay_samples"], R["modes"],
                          creep=R["creep"], controller=law)
        gm, pm, fc, ms = baselines.grid_margins(a.L, R["sample_time"])
        rows.append({"controller": law, "crossover_hz": fc, "gain_margin": gm,
                     "phase_margin_deg": pm, "peak_sensitivity": ms,
                     "L_at_1kHz": a.mode_gains.get(1000.0), "gains": g._asdict()})
    for kind in ("pi", "pi-notch", "feedforward-pi"):
        t = baseline_tuning(kind, set_no)
        a = baselines.loop_analysis(t, model, delay_samples=R["delay_samples"],
                                    modes=R["modes"], creep=R["creep"])
        rows.append({"controller": kind, **_loop_row(a), "gains": t.summary()})
    return rows


# ======================================================================================
# -3 dB tracking bandwidth: stepped sines in the sampled loop, against the linear loop
# ======================================================================================

BANDWIDTH_AMPLITUDE_UM = 0.2
"""Amplitude of the stepped sines, µm: small, so that the hysteresis stays on minor loops
about h = 0 (branch slope ``d_p - A_bw``) and the 10 V/ms slew limit stays out of the way
(at 1 µm the model-based laws reach it from 450 Hz); 20 times the 10 nm noise, which the
fit over thousands of samples averages out (to about 0.3 nm)."""
BANDWIDTH_GRID_HZ = tuple(float(f) for f in np.logspace(0.0, math.log10(2000.0), 27))
"""Stepped-sine frequencies, Hz (1 Hz to 2 kHz, eight a decade); 1 Hz gives the
low-frequency value."""
BANDWIDTH_REFINE = 5
"""Bisections (in log f) of the grid interval where the gain first falls 3 dB."""
BANDWIDTH_SETTLE_S = 0.3
"""Discarded start of each stepped-sine run, s (the loops' transients are over by then)."""
MINUS_3DB = 10.0 ** (-3.0 / 20.0)
"""|Y/Y_d| ratio 3 dB below the low-frequency value."""
BANDWIDTH_AGREE = 0.05
"""Relative tolerance between the measured and the linear loop's -3 dB frequency
(``test_benchmark_suite``): the measured loop has hysteresis, noise and converters."""


def tracking_gain(t, y_d, y, f_hz):
    """Complex ``Y/Y_d`` at ``f_hz`` from samples: least-squares fit of sin, cos and an offset.

    A least-squares fit rather than a DFT so that a window of a non-integer number of
    periods (the sample grid rarely holds an integer number) and an offset (creep, a
    starting transient's remainder) bias nothing.
    """
    w = 2.0 * math.pi * float(f_hz)
    X = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    (sy, cy, _), *_ = np.linalg.lstsq(X, np.asarray(y, float), rcond=None)
    (sd, cd, _), *_ = np.linalg.lstsq(X, np.asarray(y_d, float), rcond=None)
    return complex(sy, cy) / complex(sd, cd)


def minus_3db_hz(gain_at, f_grid_hz, refine=BANDWIDTH_REFINE):
    """Lowest frequency where ``|gain_at(f)|`` falls 3 dB below ``|gain_at(f_grid_hz[0])|``.

    Scans the grid for the first point below the threshold, then bisects that interval in
    log f ``refine`` times and interpolates log|G| linearly in log f in the last interval.
    Returns (f_-3dB in Hz or NaN when the gain never falls 3 dB on the grid, the
    low-frequency |G|, and the list of (f_hz, |G|) evaluated).
    """
    pts = []

    def mag(f):
        g = abs(gain_at(f))
        pts.append((float(f), float(g)))
        return g

    f_grid = [float(f) for f in f_grid_hz]
    g0 = mag(f_grid[0])
    target = MINUS_3DB * g0
    lo, g_lo = f_grid[0], g0
    for f in f_grid[1:]:
        g = mag(f)
        if not math.isfinite(g):
            return math.nan, g0, pts
        if g < target:
            hi, g_hi = f, g
            break
        lo, g_lo = f, g
    else:
        return math.nan, g0, pts
    for _ in range(int(refine)):
        mid = math.sqrt(lo * hi)
        g = mag(mid)
        if g < target:
            hi, g_hi = mid, g
        else:
            lo, g_lo = mid, g
    x = (math.log(target) - math.log(g_lo)) / (math.log(g_hi) - math.log(g_lo))
    return float(math.exp(math.log(lo) + x * (math.log(hi) - math.log(lo)))), g0, pts


def measured_gain(controller, f_hz, set_no=1, condition="realistic",
                  amplitude_um=BANDWIDTH_AMPLITUDE_UM):
    """``Y/Y_d`` at ``f_hz`` of ``controller`` in the suite's sampled loop (a stepped sine).

    One run from rest of a sine of ``amplitude_um``; the first
    :data:`BANDWIDTH_SETTLE_S` discarded; then at least 0.2 s and three periods fitted
    (:func:`tracking_gain`). NaN where the run diverges or sits at a limit.
    """
    Ts = digital.REALISTIC["sample_time"]
    t_end = round(math.ceil((BANDWIDTH_SETTLE_S + max(0.2, 3.0 / f_hz)) / Ts) * Ts, 9)
    case = Case(f"bandwidth {f_hz:.4g} Hz", Sine(amplitude_um, f_hz), t_end, "sine", f_hz)
    r = run_one(controller, case, condition, set_no, metrics_from=BANDWIDTH_SETTLE_S)
    if r.divergence is not None:
        return complex(math.nan, math.nan)
    t = np.asarray(r.t)
    m = t >= BANDWIDTH_SETTLE_S - 1e-12
    u = np.asarray(r.u)[m]
    if np.max(np.abs(u)) >= digital.REALISTIC["amplifier"].u_max * 0.999:
        return complex(math.nan, math.nan)      # at the rail: no tracking gain to speak of
    return tracking_gain(t[m], np.asarray(r.y_d)[m], np.asarray(r.y)[m], f_hz)


def predicted_loop(controller, set_no=1):
    """The linearised sampled loop of ``controller`` (set ``set_no``, realistic linear
    elements), its branch slope the small-signal one about h = 0 for the baselines.

    Returns the loop gain ``L`` (python-control, dt = 1e-4 s) or None for the open-loop
    feedforward and the published law. Y/Y_d is ``T = L / (1 + L)`` for the PI and the
    notched PI (their reference enters through the error only); the corrected laws and
    feedforward-pi also feed the reference forward, so their T is the feedback path's
    share only.
    """
    from . import analysis, baselines

    model = TABLE_I[set_no]
    if controller in LAWS:
        return analysis.loop(model, law_gains(controller, set_no), sample_time=1e-4,
                             delay_samples=1, modes=digital.REALISTIC["modes"],
                             creep=digital.REALISTIC["creep"], controller=controller).L
    if controller in ("pi", "pi-notch", "feedforward-pi"):
        tuning = baseline_tuning(controller, set_no)
        # the small-signal slope about h = 0 (dh/du = A_bw there): what a 1 µm sine from
        # rest sees; behind the compensator the model's slope divides it out
        ratio = ((model.d_p - model.A_bw) / tuning.slope if controller != "feedforward-pi"
                 else 1.0)
        return baselines.loop_analysis(tuning, model, slope_ratio=ratio,
                                       modes=digital.REALISTIC["modes"],
                                       creep=digital.REALISTIC["creep"]).L
    return None


def complementary_gain(L, f_hz, sample_time=1e-4):
    """``T = L / (1 + L)`` of a discrete loop at ``f_hz`` (on the unit circle)."""
    z = np.exp(1j * 2.0 * math.pi * float(f_hz) * sample_time)
    Lz = complex(np.asarray(L(z)).ravel()[0])
    return Lz / (1.0 + Lz)


TRACKING_IS_T = ("pi", "pi-notch")
"""Controllers whose Y/Y_d is the loop's T: the two paths must agree there."""


BANDWIDTH_GRID_QUICK_HZ = BANDWIDTH_GRID_HZ[::2]
"""The quick suite's grid: four a decade (the bisections make up the resolution)."""
BANDWIDTH_REFINE_QUICK = 3
"""The quick suite's bisections: the last interval spans 7.5 % in f (four points a decade,
halved three times), and log|G| is interpolated linearly in log f inside it."""


def bandwidth_table(set_no=1, controllers=CONTROLLERS, quick=False, workers=1):
    """Per controller: the measured -3 dB tracking bandwidth (stepped sines in the sampled
    loop, realistic condition) and the linear loop's -3 dB frequency of T.

    Returns a list of dicts: ``controller``, ``bandwidth_hz`` (measured),
    ``gain_1hz`` (|Y/Y_d| at 1 Hz), ``peak_gain_db`` (the largest |Y/Y_d| below the -3 dB
    frequency over the 1 Hz value, dB: a resonance the definition passes over),
    ``t_bandwidth_hz`` (of the linear T, on the same grid and
    rule), ``t_is_tracking`` (True where T is Y/Y_d, so the two must agree), ``points``.
    """
    grid = BANDWIDTH_GRID_QUICK_HZ if quick else BANDWIDTH_GRID_HZ
    refine = BANDWIDTH_REFINE_QUICK if quick else BANDWIDTH_REFINE

    def one(c):
        f3, g0, pts = minus_3db_hz(lambda f: measured_gain(c, f, set_no), grid, refine)
        L = predicted_loop(c, set_no)
        ft = (minus_3db_hz(lambda f: complementary_gain(L, f), BANDWIDTH_GRID_HZ,
                           refine=20)[0] if L is not None else None)
        below = [g for f, g in pts if math.isfinite(f3) and f < f3 and math.isfinite(g)]
        peak_db = 20.0 * math.log10(max(below) / g0) if below else None
        return {"controller": c, "bandwidth_hz": None if math.isnan(f3) else f3,
                "gain_1hz": None if math.isnan(g0) else g0, "peak_gain_db": peak_db,
                "t_bandwidth_hz": None if ft is None or math.isnan(ft) else ft,
                "t_is_tracking": c in TRACKING_IS_T,
                "points": [[f, None if math.isnan(g) else g] for f, g in pts]}

    if workers is None or workers > 1:
        # each controller's scan is sequential (bisection); the controllers are not
        from concurrent.futures import ThreadPoolExecutor
        with ThreadPoolExecutor(max_workers=workers) as pool:
            return list(pool.map(one, controllers))
    return [one(c) for c in controllers]


def _loop_row(a):
    return {"crossover_hz": a.crossover_hz, "gain_margin": a.gain_margin,
            "phase_margin_deg": a.phase_margin_deg, "peak_sensitivity": a.peak_sensitivity,
            "L_at_1kHz": a.mode_gains.get(1000.0)}


# ======================================================================================
# outputs
# ======================================================================================

def _f(v, spec="{:.3g}"):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float) and math.isinf(v):
        return "never"
    return spec.format(v)


def _score(row):
    """Ranking key of a row: its max error (diverged and not run last)."""
    if row.get("status") != "ok" or row.get("diverged") or row.get("max_abs_error_um") is None:
        return math.inf
    return row["max_abs_error_um"]


@functools.lru_cache(maxsize=None)
def meets_rule(controller, set_no):
    """Whether a piezoloop law's suite gains (:func:`law_gains`) meet the baselines' written
    rule on set ``set_no`` (``tuning.notch_rule``: Ms <= 1.35 at the nominal slope and at
    the highest ±20 % corner slope, the realistic linear elements). A law whose gains break
    it is not a contender in :func:`margins`: its rows stay in the tables, but a win with a
    tuning the baselines were not allowed would not be a fair one (the corrected law's
    ``DIGITAL_GAINS`` on set 2: Ms 1.95 at the slope ratio 6.02)."""
    from . import tuning

    return tuning.notch_rule(TABLE_I[set_no], law_gains(controller, set_no),
                             controller=controller)["passed"]


def _set_of(plant):
    return int(str(plant).split()[-1])


def margins(rows):
    """Per (reference, condition, plant): piezoloop's best law's max error (of
    :data:`LAWS`, those whose gains meet the rule on the set, :func:`meets_rule`), the best
    baseline's, and their ratio (> 1: piezoloop's law wins by that factor)."""
    out = []
    keys = list(dict.fromkeys((r["reference"], r["condition"], r["plant"]) for r in rows))
    for key in keys:
        group = [r for r in rows if (r["reference"], r["condition"], r["plant"]) == key]
        laws = [r for r in group if r["controller"] in LAWS]
        fair = [r for r in laws if meets_rule(r["controller"], _set_of(key[2]))]
        corr = min(fair or laws, key=_score)
        base = [r for r in group if r["controller"] not in LAWS + ("published",)]
        best = min(base, key=_score)
        out.append({"reference": key[0], "condition": key[1], "plant": key[2],
                    "law": corr["controller"],
                    "corrected_um": corr.get("max_abs_error_um"), "best_baseline": best["controller"],
                    "best_baseline_um": best.get("max_abs_error_um"),
                    "ratio": (_score(best) / _score(corr)) if _score(corr) < math.inf else 0.0})
    return out


QUICK_NOTE = ("Quick subset (set 1, ideal, realistic and pi-plant; the field's references "
              "realistic only; short horizons). ")


def summary_markdown(rows, loops, quick=False, bandwidth=None):
    """summary.md: per reference, max |e| of every controller per condition and plant, the
    winner in bold, what decides it; then the margins, the loop analysis and (given
    ``bandwidth``, :func:`bandwidth_table`'s rows) the -3 dB tracking bandwidths."""
    lines = ["# Benchmark: the corrected law against tuned baselines", "",
             f"{QUICK_NOTE if quick else ''}"
             "Max |y - y_d| in µm over t >= 2 s (RMS in parentheses); bold: the row's "
             "winner; `osc`: a spectral line above 200 Hz over 2 nm and over 10 % of the RMS "
             "error (a limit cycle); `sat`: the voltage at an amplifier limit over 1 % of the "
             "time; `slew`: the voltage moving at the amplifier's slew limit over 1 % of "
             "the time; `div at T s`: diverged at T (on the corners: the earliest "
             "corner, and how many of the 32); the published law is the one printed in the "
             "paper, run as a digital law (docs/corrected-law.md: it diverges where nothing "
             "limits it and saturates the amplifier where something does). `pi-plant`: the "
             "realistic condition with a Prandtl-Ishlinskii true plant fitted to set 1 "
             "(structure mismatch). Method and tunings: docs/baselines.md.", ""]
    refs = list(dict.fromkeys(r["reference"] for r in rows))
    marg = margins(rows)
    for ref in refs:
        lines += [f"## {markdown_cell(ref)}", ""]
        head = ["condition", "plant"] + list(CONTROLLERS)
        lines.append("| " + " | ".join(markdown_cell(h) for h in head) + " |")
        lines.append("|---|---|" + "---:|" * len(CONTROLLERS))
        keys = list(dict.fromkeys((r["condition"], r["plant"]) for r in rows
                                  if r["reference"] == ref))
        for cond, plant in keys:
            group = {r["controller"]: r for r in rows
                     if (r["reference"], r["condition"], r["plant"]) == (ref, cond, plant)}
            best = min(group.values(), key=_score)
            cells = []
            for c in CONTROLLERS:
                r = group[c]
                if r.get("status") != "ok":
                    cell = "-"
                elif r.get("diverged"):
                    cell = f"div at {_f(r.get('diverged_at_s'))} s"
                    if r.get("corners"):
                        cell += f" ({r.get('corners_diverged')}/{r['corners']})"
                else:
                    cell = f"{_f(r['max_abs_error_um'])} ({_f(r['rms_error_um'])})"
                    if r.get("oscillating"):
                        cell += " osc"
                    if (r.get("saturated_pct") or 0.0) > SATURATED_PCT:
                        cell += " sat"
                    if (r.get("slew_limited_pct") or 0.0) > SATURATED_PCT:
                        cell += " slew"
                if r is best and _score(r) < math.inf:
                    cell = f"**{cell}**"
                cells.append(markdown_cell(cell))
            lines.append("| " + " | ".join([cond, plant] + cells) + " |")
        lines.append("")
        lines.append(_sentence(ref, rows, [m for m in marg if m["reference"] == ref]))
        lines.append("")
        # details of the realistic condition, first plant
        det = [r for r in rows if r["reference"] == ref and r["condition"] == "realistic"
               and r["plant"] == keys[0][1] and r.get("status") == "ok"]
        if det:
            cols = [("controller", "controller", "{}"), ("max_abs_error_pct", "max %", "{:.3g}"),
                    ("rms_error_pct", "RMS %", "{:.3g}"),
                    ("max_abs_error_pct_stroke", "max % stroke", "{:.3g}"),
                    ("rms_error_pct_stroke", "RMS % stroke", "{:.3g}"),
                    ("hysteresis_ratio", "hysteresis ratio", "{:.3g}"),
                    ("peak_voltage_V", "peak V", "{:.4g}"), ("rms_voltage_V", "RMS V", "{:.4g}"),
                    ("saturated_pct", "at a limit %", "{:.3g}"),
                    ("slew_limited_pct", "slew-limited %", "{:.3g}"),
                    ("settling_time_s", "settling 1 % (s)", "{:.3g}"),
                    ("overshoot_pct", "overshoot %", "{:.3g}"),
                    ("oscillating", "oscillating", "{}")]
            lines.append(f"Realistic condition, {det[0]['plant']}:")
            lines.append("")
            lines.append("| " + " | ".join(h for _, h, _ in cols) + " |")
            lines.append("|---|" + "---:|" * (len(cols) - 1))
            for r in det:
                lines.append("| " + " | ".join(markdown_cell(_f(r.get(k), s) if k != "controller"
                                                         else r[k]) for k, _, s in cols) + " |")
            lines.append("")
    sets = sorted({_set_of(r["plant"]) for r in rows})
    out_of_rule = [f"{c} on set {n}" for n in sets for c in LAWS if not meets_rule(c, n)]
    lines += ["## piezoloop's best law's margin over the best baseline", "",
              "ratio = best baseline's max |e| / the better of piezoloop's laws (corrected, "
              "corrected-notch) (> 1: piezoloop wins by that factor; < 1: it loses; a loss by "
              "at most 5 % or 1 nm is a tie). Only a law whose gains meet the baselines' "
              "rule on the set (Ms <= 1.35 at the nominal and at the highest corner slope) "
              "contends" + (f"; not: {', '.join(out_of_rule)}" if out_of_rule else "") + ".",
              "",
              "| reference | condition | plant | law | its max \\|e\\| (µm) | best baseline "
              "| its max \\|e\\| (µm) | ratio |", "|---|---|---|---|---:|---|---:|---:|"]
    for m in marg:
        lines.append("| " + " | ".join(markdown_cell(x) for x in (
            m["reference"], m["condition"], m["plant"], m["law"], _f(m["corrected_um"]),
            m["best_baseline"], _f(m["best_baseline_um"]), _f(m["ratio"]))) + " |")
    lines += ["", "## Loop analysis (set 1, realistic linear elements)", "",
              "| controller | crossover (Hz) | gain margin | phase margin (°) | peak sensitivity "
              "| \\|L\\| at 1 kHz |", "|---|---:|---:|---:|---:|---:|"]
    for r in loops:
        lines.append("| " + " | ".join([r["controller"], _f(r["crossover_hz"]),
                                        _f(r["gain_margin"]), _f(r["phase_margin_deg"]),
                                        _f(r["peak_sensitivity"]), _f(r["L_at_1kHz"])]) + " |")
    lines.append("")
    if bandwidth:
        lines += ["## -3 dB tracking bandwidth (set 1, realistic, stepped sines)", "",
                  f"Stepped sines of {BANDWIDTH_AMPLITUDE_UM:g} µm in the sampled loop; the "
                  "bandwidth is the lowest frequency where |Y/Y_d| falls 3 dB below its value "
                  "at 1 Hz; peak: the largest |Y/Y_d| below it (dB over the 1 Hz value, on the "
                  "scan's points). T: the -3 dB frequency of the linearised loop's "
                  "T = L / (1 + L); it is Y/Y_d for pi and pi-notch (reference through the "
                  "error only), the feedback path alone for the laws that also feed the "
                  "reference forward. `-`: not measured (diverged or at the rail).", "",
                  "| controller | bandwidth (Hz) | peak (dB) | T's -3 dB (Hz) | T is Y/Y_d |",
                  "|---|---:|---:|---:|---|"]
        for r in bandwidth:
            lines.append("| " + " | ".join(markdown_cell(x) for x in (
                r["controller"], _f(r["bandwidth_hz"]), _f(r["peak_gain_db"]),
                _f(r["t_bandwidth_hz"]), _f(r["t_is_tracking"]))) + " |")
        lines.append("")
    return "\n".join(lines)


REASONS = {
    "low": ("at this speed the loop bandwidth is not the limit: sensor noise, creep and, on "
            "the corners, the model error are; the controllers with an integral on the "
            "measured error behind a model of the hysteresis (corrected, feedforward-pi) "
            "lead, the PI alone lags by the loop width, the feedforward alone by the creep "
            "and the model error."),
    "fast": ("the loop bandwidth and the delay decide: the corrected law crosses at about "
             "40 Hz and acts a sample after it computes; corrected-notch previews the "
             "delay on the model's prediction, holds its command at mid-sample and "
             "notches the 1 kHz mode out of its innovation (56 Hz, docs/digital.md "
             "section 8); the feedforward-pi's PI crosses at 85 Hz behind an exact "
             "inverse; on the corners the model error the predictions and the inverse "
             "rest on decides (loop analysis below)."),
}


REASONS["pi-plant"] = (
    "every model-based controller sees the structure mismatch as an unmodelled input: "
    "the feedforward alone suffers it in full, the feedback laws reject it with their loop "
    "gain (docs/baselines.md section 5).")


REASONS["slew"] = (
    "the reference asks the amplifier for more than its 10 V/ms slew (the 100 Hz "
    "triangle over 80 % of the stroke about 24-38 V/ms, the 80 % steps' ramps 11-18 V/ms): "
    "the voltage of every controller that feeds the reference forward runs at the slew "
    "limit (`slew`), and the errors measure the amplifier more than the controller "
    "(docs/baselines.md section 4b).")


def _reason(case):
    if case.kind in ("sine", "triangle") and case.frequency_hz <= 1.0:
        return REASONS["low"]
    if ((case.kind == "triangle" and case.frequency_hz >= 100.0)
            or case.name == "steps 80 %"):
        return REASONS["slew"]
    return REASONS["fast"]


def tally(marg):
    """(wins, ties, losses) of the corrected law over rows of :func:`margins`.

    A win: its max error at most the best baseline's. A tie: a loss by at most
    :data:`TIE_UM` (1 nm, below the noise) or by at most :data:`TIE_FRACTION`
    (5 %) of the best baseline's error. Everything else (a diverged corrected
    law included) is a loss.
    """
    wins = ties = losses = 0
    for m in marg:
        c, b = m["corrected_um"], m["best_baseline_um"]
        if m["ratio"] >= 1.0:
            wins += 1
        elif c is not None and b is not None and (c - b <= TIE_UM
                                                  or c <= (1.0 + TIE_FRACTION) * b):
            ties += 1
        else:
            losses += 1
    return wins, ties, losses


def _sentence(ref, rows, marg):
    case = next(c for c in references(False) + references(True) if c.name == ref)
    n = len(marg)
    wins, ties, _ = tally(marg)
    parts = []
    for m in marg:
        if m["condition"] == "realistic":
            parts.append(f"{m['plant']} {m['law']} {_f(m['corrected_um'])} µm against "
                         f"{m['best_baseline']} {_f(m['best_baseline_um'])} µm "
                         f"(x{_f(m['ratio'])})")
    mismatch = [m for m in marg if m["condition"] == "pi-plant"]
    text = (f"**What decides it:** realistic condition, piezoloop's best law against the best "
            f"baseline: {'; '.join(parts)}. Over all {n} rows piezoloop's best law wins {wins}"
            f"{f' and ties {ties} (loses by less than 1 nm or 5 %)' if ties else ''}"
            f"; {_reason(case)}")
    for m in mismatch:
        text += (f" On the Prandtl-Ishlinskii plant ({m['plant']} fit): "
                 f"{_f(m['corrected_um'])} µm against {m['best_baseline']} "
                 f"{_f(m['best_baseline_um'])} µm (x{_f(m['ratio'])}); {REASONS['pi-plant']}")
    return text


def _slug(case):
    return case.name.replace(" %", "pct").replace(" ", "_").replace(".", "p")


def output_names(quick=False, make_figures=True):
    """The file names :func:`write` puts in its folder, in the order it writes them."""
    names = ["results.json", "summary.md"]
    if make_figures:
        for case in references(quick):
            names += [f"tracking_{_slug(case)}.png", f"loops_{_slug(case)}.png"]
        names.append("error_vs_frequency.png")
    return names


def figures(out_dir, quick=False, set_no=FIGURE_SET, save=None, runs=None):
    """Per reference: tracking and error of every controller; y against u; error vs frequency.

    Realistic condition, Table I set ``set_no``. ``save(fig, path)`` stores a
    figure (default: :func:`piezoloop.plots.save`, atomic). ``runs``: traces already run
    (``run_suite(keep=...)``), by (controller, reference index); the others are run here.
    Returns the paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if save is None:
        from .plots import save as _plots_save

        def save(fig, path):
            _plots_save(fig, path, dpi=90)
    files = []
    sine_err = {}
    kept = runs if runs is not None and set_no == FIGURE_SET else {}
    for k, case in enumerate(references(quick)):
        runs = {c: kept.get((c, k)) or _figure_trace(run_one(c, case, "realistic", set_no))
                for c in CONTROLLERS if c != "published"}
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        first = next(iter(runs.values()))
        m = first.t >= METRICS_FROM_S
        ax1.plot(first.t[m], first.y_d[m], "k--", lw=1, label="y_d")
        for c, r in runs.items():
            ax1.plot(r.t[m], r.y[m], lw=0.8, label=c)
            ax2.plot(r.t[m], r.error[m], lw=0.8, label=c)
        ax1.set_ylabel("y (µm)")
        ax2.set_ylabel("y - y_d (µm)")
        ax2.set_xlabel("t (s)")
        ax2.set_yscale("symlog", linthresh=1e-2)
        ax1.legend(fontsize=7, ncol=3)
        ax1.set_title(f"{case.name}, realistic, set {set_no}")
        slug = _slug(case)
        # fixed margins: tight_layout draws every figure a second time (a third of the
        # figures' cost, 5 s of the quick suite)
        fig.subplots_adjust(left=0.1, right=0.98, bottom=0.09, top=0.95, hspace=0.08)
        path = os.path.join(out_dir, f"tracking_{slug}.png")
        save(fig, path)
        files.append(path)
        fig, ax = plt.subplots(figsize=(6, 5))
        for c, r in runs.items():
            ax.plot(r.u[m], r.y[m], lw=0.8, label=c)
        ax.set_xlabel("u (V)")
        ax.set_ylabel("y (µm)")
        ax.legend(fontsize=7)
        ax.set_title(f"y against u, {case.name}")
        fig.subplots_adjust(left=0.13, right=0.97, bottom=0.1, top=0.94)
        path = os.path.join(out_dir, f"loops_{slug}.png")
        save(fig, path)
        files.append(path)
        if case.kind == "sine":
            for c, r in runs.items():
                sine_err.setdefault(c, []).append(
                    (case.frequency_hz, float(np.max(np.abs(r.error[m])))))
    fig, ax = plt.subplots(figsize=(6, 4))
    for c, pts in sine_err.items():
        f, e = zip(*pts)
        ax.loglog(f, e, "o-", label=c)
    ax.set_xlabel("reference frequency (Hz)")
    ax.set_ylabel("max |y - y_d| (µm)")
    ax.legend(fontsize=7)
    ax.set_title(f"error against frequency, realistic, set {set_no}")
    fig.subplots_adjust(left=0.14, right=0.97, bottom=0.13, top=0.92)
    path = os.path.join(out_dir, "error_vs_frequency.png")
    save(fig, path)
    files.append(path)
    return files


def _json_safe(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    if isinstance(v, np.generic):
        return _json_safe(v.item())
    return v


def write(out_dir, quick=False, scheduler=None, workers=None, make_figures=True,
          overwrite=False):
    """Run the suite and write results.json, summary.md and the figures into ``out_dir``.

    Every destination (:func:`output_names`) is checked before the suite runs; every
    file goes to a synced temporary first and all are moved in together at the end
    (:class:`piezoloop._files.StagedFiles`): a failure or a signal, even part-way
    through the moves, leaves the previous set exactly as it was and no partial
    file. Without ``overwrite`` an existing target is an error, also at the moment
    of writing.
    """
    from . import baselines
    from ._files import StagedFiles, check_destinations, output_dir
    import matplotlib.pyplot as plt

    check_destinations([os.path.join(out_dir, n) for n in output_names(quick, make_figures)],
                       overwrite)    # all of them before the suite runs
    traces = {} if make_figures else None
    rows = run_suite(quick, scheduler, workers, keep=traces)
    loops = loop_table(1)
    bandwidth = bandwidth_table(1, quick=quick, workers=_pool_size(workers))
    tunings = {f"{k} set {s}": baseline_tuning(k, s).summary()     # (4q) where it runs
               for s in ((1,) if quick else (1, 2, 3)) for k in baselines.KINDS}
    doc = {"quick": bool(quick), "rows": rows, "loop_analysis": loops,
           "bandwidth": bandwidth, "stroke_um": STROKE_UM, "tunings": tunings,
           "corrected_gains": digital.DIGITAL_GAINS._asdict()}
    results = (json.dumps(_json_safe(doc), indent=1, allow_nan=False) + "\n").encode("utf-8")
    summary = summary_markdown(rows, loops, quick, bandwidth).encode("utf-8")
    with output_dir(out_dir), StagedFiles() as staged:
        staged.add(os.path.join(out_dir, "results.json"), lambda fh: fh.write(results),
                   overwrite=overwrite)
        staged.add(os.path.join(out_dir, "summary.md"), lambda fh: fh.write(summary),
                   overwrite=overwrite)

        def save(fig, path):
            try:
                staged.add(path, lambda fh: fig.savefig(fh, dpi=90, format="png"),
                           overwrite=overwrite)
            finally:
                plt.close(fig)
        files = figures(out_dir, quick, save=save, runs=traces) if make_figures else []
        traces = None
        staged.commit()
    return rows, files
