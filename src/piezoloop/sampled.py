"""The sampled-data loop: every controller kind through one builder and one driver.

``pl.simulate(..., sample_time=Ts)`` comes here (:func:`simulate_sampled`). A run is

1. :func:`make_sampled_scenario`: the inputs validated into a :class:`SampledScenario`
   (the true plant, the controller's model, the law's gains or a baseline's tuning,
   sensor, amplifier, stage);
2. :func:`controller_for`: the controller object, built exactly as
   ``pl.Controller(kind, ...)`` builds it (:func:`Controller`), so the simulation runs
   the state and pack a user's loop would;
3. ``digital.plant_record``: the plant's record and state;
4. the controller's entry of the one compiled driver ``_sampled_kernels.sample_loop``
   (:data:`LOOP_ENTRY`: the step function is the only difference between the kinds);
5. :func:`_wrap`: one :class:`piezoloop.result.Result`, the continuous loop's, with the
   sampled fields (``y_meas``, ``u_cmd``, ``faults``) and the limit-cycle metrics.

Layering (no import circles, ``tests/test_import_graph.py``): ``result`` and
``digital`` (the blocks: sensor, amplifier, stage, the laws' controller) at the bottom,
``analysis`` (the loop's linearisation) above ``digital``, ``baselines`` above both, this
module above them, and ``api`` (the continuous front door) on top, importing this module
only when ``sample_time`` is given. Units: µm, V, s.
"""

import math
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from . import _digital_kernels as DK
from . import _sampled_kernels as SK
from . import baselines as B
from .digital import (
    BASELINE_KINDS, CORNER_FIELDS, IDEAL_AMPLIFIER, IDEAL_SENSOR, LAW_KINDS, PRINTED_LAW_KINDS,
    LIMIT_CYCLE_UM, Amplifier, LawController, Sensor, _check_sampling, _creep, _digital_gains,
    _dither_band, _modes, _sampled_blocks, check_sampled_run, corner_plants, limit_cycle,
    notch_of, plant_record, warn_if_unbounded,
)
from .params import (
    Disturbance, Gains, InitialConditions, PiezoloopError, PlantParams, check_law_divisors,
    plant_from_set, validate_finite_pack, validate_plant,
)
from .result import Divergence, Result, compute_metrics
from .guard import usable_cores
from .signals import fundamental_hz

KINDS = LAW_KINDS + BASELINE_KINDS
"""Every controller kind of the sampled-data loop."""

LOOP_ENTRY = {"digital": SK.simulate_law, "baseline": SK.simulate_baseline}
"""The compiled loop of each controller family: ``_sampled_kernels.sample_loop`` with the
family's step (``Controller.family``)."""

_BASELINE_OPTIONS = ("tuning", "crossover_hz", "design_modes", "anti_windup", "lead")
_LAW_OPTIONS = ("gains", "observer_input", "freeze_integral", "clamp_slew", "notch_zeta")


# ======================================================================================
# the controller: one protocol, one factory
# ======================================================================================

@runtime_checkable
class SampledController(Protocol):
    """What every controller of the sampled loop is (``pl.Controller(kind, ...)``).

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    family : {"digital", "baseline"}
        Which compiled step runs it (the laws' ``_controller_step`` or the baselines'
        ``_baseline_step``); what ``export_c`` translates to C.
    kernel : numba dispatcher
        That step compiled, ``u = kernel(state, pack, y, u_applied)``, for the user's
        own ``numba.njit`` loop.
    state, pack : ndarray
        The controller's state (changed by every step) and its constant pack.
    model : PlantParams
        The controller's Bouc-Wen model.
    sample_time : float
        Ts, s.
    delay_samples : int
    amplifier : Amplifier or None
        The controller's model of the amplifier.
    initial : InitialConditions
    faults : int
        Samples since the last reset whose measurement (or law) was not used.
    time : float
        Time of the next sample, s.

    Methods
    -------
    step(y, u_applied=nan) -> float
        The command (V) from the position measured now (µm); ``u_applied`` the level
        the hardware reports for the last sample (V), NaN: the controller's model.
    steps(y, u_applied=None) -> ndarray
        :meth:`step` over arrays, in one compiled call.
    reset()
        Back to the initial state.
    """

    kind: str
    family: str
    state: np.ndarray
    pack: np.ndarray
    sample_time: float
    delay_samples: int

    def step(self, y, u_applied=math.nan): ...

    def steps(self, y, u_applied=None): ...

    def reset(self): ...


def Controller(kind="corrected", **options):
    """A controller of the sampled loop for real loops: a :class:`SampledController`.

    Parameters
    ----------
    kind : str
        A digital law (:data:`piezoloop.digital.LAW_KINDS`: ``corrected``,
        ``published``, ``published-as-coded``, ``corrected-preview``,
        ``corrected-notch``) or a baseline (:data:`piezoloop.baselines.KINDS`: ``pi``,
        ``pi-notch``, ``feedforward``, ``feedforward-pi``).
    **options
        The options of :class:`piezoloop.digital.LawController` (``model``,
        ``sample_time``, ``reference``, ``amplifier``, ``delay_samples``, ``initial``,
        ``gains`` and its fields, ``measurement_range_um``, the law's switches,
        ``notch_hz``) or of :class:`piezoloop.baselines.BaselineController` (the same
        first seven, then ``tuning``, ``crossover_hz``, ``modes``, ``notch_hz``,
        ``anti_windup``, ``lead``). Unknown keywords raise TypeError.

    Returns
    -------
    LawController or BaselineController
        Both follow :class:`SampledController`; ``u = ctrl.step(y)`` per sample.

    Examples
    --------
    >>> ctrl = Controller("corrected", sample_time=1e-4)
    >>> isinstance(ctrl, SampledController)
    True
    """
    if kind in BASELINE_KINDS:
        return B.BaselineController(kind, **options)
    return LawController(kind, **options)


def controller_for(sc, reference=None):
    """The controller object a :class:`SampledScenario` runs (as :func:`Controller` builds
    it: its ``state`` and ``pack`` go to the driver)."""
    amplifier = None if sc.amplifier is IDEAL_AMPLIFIER else sc.amplifier
    common = dict(model=sc.model, sample_time=sc.sample_time, reference=reference,
                  amplifier=amplifier, delay_samples=sc.delay_samples, initial=sc.initial)
    if sc.controller in BASELINE_KINDS:
        return B.BaselineController(sc.controller, tuning=sc.gains, **common)
    observer_input, freeze_integral, clamp_slew = sc.law_options[:3]
    notch = sc.notch or (None, 0.02)
    return LawController(sc.controller, gains=sc.gains, observer_input=observer_input,
                         freeze_integral=freeze_integral, clamp_slew=clamp_slew,
                         notch_hz=notch[0], notch_zeta=notch[1], **common)


# ======================================================================================
# the scenario
# ======================================================================================

@dataclass(frozen=True)
class SampledScenario:
    """What a sampled-data run was given (for reports).

    ``gains`` holds the law's :class:`~piezoloop.Gains`, or a baseline's
    :class:`piezoloop.baselines.Tuning`; ``law_options`` the law's switches
    ``(observer_input, freeze_integral, clamp_slew, controller)``; ``notch`` the mode
    ``corrected-notch`` notches.
    """

    plant: PlantParams
    model: PlantParams
    gains: object
    sample_time: float
    delay_samples: int
    sensor: Sensor
    amplifier: Amplifier
    modes: tuple
    creep: tuple
    disturbance: Disturbance
    disturbance_name: str
    initial: InitialConditions
    set_number: int | None
    controller: str = "corrected"
    law_options: tuple = ()
    notch: tuple | None = None

    @property
    def family(self):
        """``"baseline"`` or ``"digital"``: which step runs it."""
        return "baseline" if self.controller in BASELINE_KINDS else "digital"


def make_sampled_scenario(set=1, controller="corrected", disturbance="none", *, sample_time,
                          delay_samples=1, sensor=None, amplifier=None, modes=(), creep=(),
                          params=None, model=None, gains=None, initial=None, warn=True,
                          observer_input="applied", freeze_integral=True, clamp_slew=True,
                          notch_hz=None, notch_zeta=None, tuning=None, crossover_hz=None,
                          design_modes=None, anti_windup=None, lead=None, **gain_options):
    """Validate the inputs of a sampled-data run of any controller kind into a
    :class:`SampledScenario`.

    Parameters
    ----------
    set, controller, disturbance, sample_time, delay_samples, sensor, amplifier, modes, creep
        As :func:`simulate_sampled`.
    params, model, gains, initial, warn
        As :func:`piezoloop.make_scenario`; ``gains`` default to
        :data:`~piezoloop.digital.DIGITAL_GAINS` (the laws only).
    observer_input, freeze_integral, clamp_slew
        The law's switches (``digital.controller_pack``; the laws only).
    notch_hz, notch_zeta : float, optional
        ``corrected-notch``: the mode its innovation notch cancels (default the first
        of ``modes``; damping 0.02). A baseline: the frequency of its notch
        (``baselines.tune``).
    tuning, crossover_hz, design_modes, anti_windup, lead
        The baselines only: a :class:`~piezoloop.baselines.Tuning`, or the options of
        :func:`piezoloop.baselines.tune` (``design_modes``: the modes the notch goes
        on, default ``modes`` if given, else the realistic condition's; ``dac_shaping``
        0 or 1, the one :class:`~piezoloop.Gains` field a baseline takes: its DAC's noise
        shaping (4q), as ``baselines.tune(..., dac_shaping=True)``).
    **gain_options
        Any :class:`~piezoloop.Gains` field (the laws only); unknown keywords raise
        TypeError.
    """
    if controller not in KINDS:
        raise PiezoloopError(f"sample_time > 0 needs controller "
                             f"{', '.join(map(repr, LAW_KINDS))} or one "
                             f"of {', '.join(BASELINE_KINDS)}, got {controller!r}")
    unknown = sorted(k for k in gain_options if k not in Gains._fields)
    if unknown:
        raise TypeError(f"unknown option(s): {', '.join(unknown)}")
    baseline = controller in BASELINE_KINDS
    shaping = False
    if baseline and "dac_shaping" in gain_options:
        # (4q) the one output-stage option a baseline shares with the laws' Gains field
        shaping = gain_options.pop("dac_shaping")
        if shaping not in (0, 1):
            raise PiezoloopError(f"dac_shaping must be 0 or 1 (got {shaping!r})")
        shaping = bool(shaping)
    given = dict(tuning=tuning, crossover_hz=crossover_hz, design_modes=design_modes,
                 anti_windup=anti_windup, lead=lead, gains=gains, notch_zeta=notch_zeta,
                 observer_input=None if observer_input == "applied" else observer_input,
                 freeze_integral=None if freeze_integral is True else freeze_integral,
                 clamp_slew=None if clamp_slew is True else clamp_slew)
    foreign = sorted(k for k in (_LAW_OPTIONS if baseline else _BASELINE_OPTIONS)
                     if given[k] is not None)
    if baseline:
        foreign += sorted(gain_options)
    if foreign:
        other = "a digital law's" if baseline else "a baseline's"
        raise TypeError(f"unknown option(s) for controller {controller!r}: "
                        f"{', '.join(foreign)} ({other})")
    Ts, d = _check_sampling(sample_time, delay_samples)
    plant, set_no, model, dist, name = _sampled_blocks(set, params, model, disturbance,
                                                       sensor, amplifier)
    initial = validate_finite_pack(initial or InitialConditions(), "initial")
    if warn:
        warn_if_unbounded(plant, stacklevel=4)
    modes, creep = _modes(modes), _creep(creep)
    if baseline:
        if design_modes is None:
            design_modes = modes or B.DESIGN_CONDITION["modes"]
        g = B._tuning_for(controller, model, Ts, _modes(design_modes), tuning, crossover_hz,
                          notch_hz, True if anti_windup is None else anti_windup,
                          True if lead is None else lead, dac_shaping=shaping)
        notch, law_options = None, ()
    else:
        g = _digital_gains(gains, gain_options, controller)
        if controller in PRINTED_LAW_KINDS:
            check_law_divisors(model, controller)
        notch = notch_of(controller, modes, notch_hz, 0.02 if notch_zeta is None else notch_zeta)
        law_options = (observer_input, bool(freeze_integral), bool(clamp_slew), controller)
    return SampledScenario(plant=plant, model=model, gains=g, sample_time=Ts, delay_samples=d,
                           sensor=sensor or IDEAL_SENSOR, amplifier=amplifier or IDEAL_AMPLIFIER,
                           modes=modes, creep=creep, disturbance=dist, disturbance_name=name,
                           initial=initial, set_number=set_no, controller=controller,
                           law_options=law_options, notch=notch)


# ======================================================================================
# the run
# ======================================================================================

def _kernel_job(sc, reference, t_end, substeps, bound):
    """(the driver's entry, its arguments, the controller) for ``t_end`` (a whole number
    of samples, :func:`~piezoloop.digital.check_sampled_run`)."""
    n = int(round(t_end / sc.sample_time)) + 1
    pp, ps = plant_record(sc.plant, sc.sample_time, sc.delay_samples, sc.amplifier, sc.sensor,
                          sc.modes, sc.creep, sc.disturbance, sc.initial, substeps, model=sc.model)
    ctrl = controller_for(sc, reference)
    rec = DK.new_record(n)
    args = (n, ctrl.state, ctrl.pack, ps, pp, sc.sensor.noise(n), float(bound), rec)
    return LOOP_ENTRY[ctrl.family], args, ctrl


def _wrap(sc, rec, n_done, status, metrics_from, reference=None, faults=None):
    """The :class:`~piezoloop.result.Result` of the driver's record (its first ``n_done``
    samples): the core metrics of both loops, plus the limit-cycle ones."""
    rec = rec[:, :n_done]
    t = np.arange(n_done) * sc.sample_time
    divergence = None
    if status != DK.STATUS_OK:
        divergence = Divergence(time_s=float(t[-1]), reason=("non-finite state"
                                if status == DK.STATUS_NONFINITE else "state beyond bound"),
                                state={"y": float(rec[DK.R_Y, -1]), "h": float(rec[DK.R_H, -1]),
                                       "u": float(rec[DK.R_U_CMD, -1])})
    y, y_d = rec[DK.R_Y], rec[DK.R_Y_D]
    metrics = compute_metrics(sc, t, y, y_d, rec[DK.R_U], rec[DK.R_U_DOT], divergence,
                              metrics_from)
    # where the dither (C7) acts it is a commanded 500 Hz line, not a limit cycle
    # (the published laws and the baselines have none)
    lo, hi = (_dither_band(sc.model, sc.gains)
              if sc.family == "digital" and sc.controller not in PRINTED_LAW_KINDS
              else (math.inf, math.inf))
    h_hat = np.abs(rec[DK.R_H_HAT])
    dither_s = float(np.count_nonzero((h_hat > lo) & (h_hat < hi)) * sc.sample_time)
    exclude = sc.gains.dither_hz if dither_s > 0 else None
    amp, f = ((None, None) if divergence
              else limit_cycle(t, y - y_d, metrics_from, exclude_hz=exclude,
                               reference_hz=fundamental_hz(reference)))
    # a window too short (or sampled too slowly) to hold a line above 200 Hz measured
    # nothing: None (JSON null), not "no oscillation"
    oscillating = (True if divergence is not None
                   else None if amp is None else bool(amp > LIMIT_CYCLE_UM))
    metrics.update(limit_cycle_um=amp, limit_cycle_hz=f, dither_s=dither_s,
                   oscillating=oscillating, sample_time_s=sc.sample_time,
                   delay_samples=sc.delay_samples)
    return Result(scenario=sc, t=t, y=y, y_d=y_d, u=rec[DK.R_U], u_dot=rec[DK.R_U_DOT],
                  x=rec[DK.R_X], h=rec[DK.R_H], x_hat=rec[DK.R_X_HAT],
                  h_hat=rec[DK.R_H_HAT], h_d=rec[DK.R_H_D], xi=rec[DK.R_XI],
                  metrics=metrics, divergence=divergence,
                  stats={"solver": "sampled", "samples": n_done},
                  y_meas=rec[DK.R_Y_MEAS], u_cmd=rec[DK.R_U_CMD], faults=faults)


def _run(sc, reference, t_end, substeps, bound, metrics_from):
    entry, args, ctrl = _kernel_job(sc, reference, t_end, substeps, bound)
    n_done, status = entry(*args)
    return _wrap(sc, args[-1], n_done, status, metrics_from, reference, ctrl.faults)


def simulate_sampled(set=1, controller="corrected", disturbance="none", t_end=10.0, *,
                     sample_time, delay_samples=1, sensor=None, amplifier=None, modes=(),
                     creep=(), reference=None, substeps=None, metrics_from=2.0,
                     bound=1e6, **options):
    """Sampled-data closed loop of any controller kind; returns a
    :class:`~piezoloop.result.Result` (``pl.simulate(..., sample_time=Ts)``).

    Parameters
    ----------
    set : int
        Table I set (or ``params=``: a PlantParams, or a
        :class:`~piezoloop.models.PrandtlIshlinskii` true plant, the controller's
        ``model`` then Bouc-Wen, default Table I ``set``).
    controller : str
        One of :data:`KINDS`: a digital law ("corrected"; "published" the published law
        as printed, which diverges, its gains default to the paper's;
        "published-as-coded" the same step with ``(A - kappa_1)`` in (8);
        "corrected-preview", "corrected-notch") or a baseline ("pi", "pi-notch",
        "feedforward", "feedforward-pi", tuned by ``baselines.tune``).
    disturbance : {"none", "paper"} or Disturbance
    t_end : float
        Horizon, s: a whole number of samples, at least one (``digital.check_sampled_run``).
    sample_time : float
        Ts, s (> 0).
    delay_samples : int
        Samples between a command and its application (0 ...
        :data:`~piezoloop.digital.MAX_DELAY_SAMPLES`).
    sensor : Sensor, optional
        Default: exact measurement.
    amplifier : Amplifier, optional
        Default: ideal (no limit, no DAC, no slew).
    modes : sequence of (f_hz, zeta)
        Structural modes in series at the output, each at most
        :data:`~piezoloop.digital.FAST_DYNAMICS_FACTOR` x the sampling frequency.
    creep : sequence of (gain, time_constant_s)
        Creep branches (see ``digital.linear_plant``).
    reference : Reference or signal, optional
        Default the paper's 80 sin(0.2 pi t) µm.
    substeps : int, optional
        Plant substeps per sample (default 1 where ZOH is exact, else
        :data:`~piezoloop.digital.SUBSTEPS`).
    metrics_from : float
        Start of the metric window, s (finite).
    bound : float
        ``|y|``, ``|u|`` or ``|h|`` beyond it counts as divergence (> 0; inf: none).
    **options
        Those of :func:`make_sampled_scenario`: ``params``, ``model``, ``initial``,
        ``warn``; for the laws ``gains`` (default :data:`~piezoloop.digital.DIGITAL_GAINS`,
        not the paper's) and every :class:`~piezoloop.Gains` field, the switches
        ``observer_input``, ``freeze_integral``, ``clamp_slew``, ``notch_hz``,
        ``notch_zeta``; for the baselines ``tuning``, ``crossover_hz``, ``notch_hz``,
        ``design_modes``, ``anti_windup``, ``lead``, ``dac_shaping``. Unknown keywords
        raise TypeError.

    Notes
    -----
    Every kind runs the one driver ``_sampled_kernels.sample_loop`` with its controller's
    step (:data:`LOOP_ENTRY`), on the state and pack of the object :func:`Controller`
    builds. For a baseline the record's ``x_hat`` is the compensator's target ``w`` (µm),
    ``h_hat`` its model's state (µm), ``xi`` the PI integral (µm s), ``h_d`` the PI
    output ``c``.
    """
    Ts, _ = _check_sampling(sample_time, delay_samples)
    t_end, _, bound, metrics_from = check_sampled_run(t_end, Ts, bound, metrics_from)
    sc = make_sampled_scenario(set, controller, disturbance, sample_time=sample_time,
                               delay_samples=delay_samples, sensor=sensor, amplifier=amplifier,
                               modes=modes, creep=creep, **options)
    return _run(sc, reference, t_end, substeps, bound, metrics_from)


def corners(set=1, spread=0.2, t_end=10.0, *, workers=None, fields=CORNER_FIELDS, plants=None,
            **options):
    """Sampled-data runs on every ±spread corner of the plant, the model nominal.

    Parameters
    ----------
    set : int
        Table I set of the nominal plant (the controller's model).
    spread : float
        Relative deviation of each field.
    t_end : float
        Horizon, s.
    workers : int, optional
        Threads (the kernels release the GIL); default the usable cores.
    fields : tuple of str
        The PlantParams fields varied (default all five: 32 corners).
    plants : sequence of PlantParams, optional
        Run these true plants instead of the corners (the model stays nominal).
    **options
        Everything :func:`simulate_sampled` takes (``sample_time`` needed).

    Returns
    -------
    list of dict
        Per corner: the plant's fields and the run's metrics.
    """
    nominal = validate_plant(options.pop("params", None) or plant_from_set(set))
    reference = options.pop("reference", None)
    substeps = options.pop("substeps", None)
    metrics_from = options.pop("metrics_from", 2.0)
    bound = options.pop("bound", 1e6)
    options.setdefault("warn", False)
    plants = (corner_plants(nominal, spread, fields) if plants is None
              else [validate_plant(p) for p in plants])
    scs = [make_sampled_scenario(None, params=p, model=nominal, **options) for p in plants]
    if not scs:
        return []
    t_end, _, bound, metrics_from = check_sampled_run(t_end, scs[0].sample_time, bound,
                                                      metrics_from)

    def one(sc):
        r = _run(sc, reference, t_end, substeps, bound, metrics_from)
        return dict(sc.plant._asdict(), **r.metrics)

    if workers is None:
        workers = usable_cores()
    if workers <= 1:
        return [one(sc) for sc in scs]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(one, scs))


def __getattr__(name):
    """``SampledResult``: the old name of the sampled loop's result, now
    :class:`piezoloop.result.Result` (deprecated)."""
    if name == "SampledResult":
        warnings.warn("SampledResult is piezoloop.Result now (both loops return one Result); "
                      "the name will go", DeprecationWarning, stacklevel=2)
        return Result
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
