"""Closed-loop assembly, the Result object, metrics and divergence reporting.

A :class:`Scenario` holds everything a run needs (``Scenario.loop()``: the kernels' record); the
drivers in ``_kernels.py`` integrate it; :func:`run` wraps the output in a
frozen :class:`Result` with the metrics of the core contract.

The state vector is built from blocks (:class:`Layout`): the plant (``x`` and
the hysteresis model's states), the observer (``x_hat``, ``h_hat``) and the
controller (``u``, ``xi``). A Bouc-Wen plant with the paper's single-sine
reference and sine disturbances runs on the kernels' fast path (the bits of
Section V); any other model or signal on their general path.
"""

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from . import _kernels as K
from . import guard
from . import models as M
from .laws import LAWS
from .integrate import DORMAND_PRINCE, FIXED_SOLVERS, MAX_FACTOR, MIN_FACTOR, SAFETY
from .params import (
    DISTURBANCES, Disturbance, Gains, InitialConditions, PiezoloopError, PlantParams,
    Reference, _finite, check_law_divisors, plant_from_set, validate_finite_pack, validate_gains,
    to_pack, validate_plant, warn_if_unbounded,
)
from .params import set_number as validate_set_number
from .result import METRICS_FROM_S, Divergence, Result, compute_metrics  # noqa: F401

PrandtlIshlinskii = M.PrandtlIshlinskii

CONTROLLERS = {name: law.law_id for name, law in LAWS.items()}
"""Kernel law id by controller name, generated from :data:`piezoloop.laws.LAWS`."""
SOLVERS = ("ode5", "ode4", "ode2", "ode1", "adaptive", "stiff", "rodas4", "rodas5")
DIVERGENCE_BOUND = 1e6
"""A state component beyond this magnitude (µm or V) counts as divergence."""
STATUS_TEXT = {
    K.STATUS_OK: "ok",
    K.STATUS_NONFINITE: "non-finite state",
    K.STATUS_BOUND: "state beyond bound",
    K.STATUS_STEP_COLLAPSE: "step size collapsed",
    K.STATUS_MAX_STEPS: "too many steps",
}
STATE_NAMES = ("x", "h", "x_hat", "h_hat", "u", "xi")
"""State names of a Bouc-Wen plant's layout (the fast path's ``Z_*`` order)."""


@dataclass(frozen=True)
class Layout:
    """The closed-loop state vector as blocks: name -> slice.

    ``plant`` holds ``x`` and the hysteresis model's states (``h`` for
    Bouc-Wen, ``p_1 .. p_n`` for Prandtl-Ishlinskii), ``observer`` holds
    ``x_hat, h_hat`` (eq. (4)) and ``controller`` ``u, xi``. A Bouc-Wen plant
    gives the kernels' ``Z_*`` order.
    """

    names: tuple
    blocks: dict

    @classmethod
    def for_model(cls, plant_model, controller_states=("u", "xi")):
        blocks, names = {}, []
        for block, block_names in (("plant", ("x",) + tuple(plant_model.state_names)),
                                   ("observer", ("x_hat", "h_hat")),
                                   ("controller", tuple(controller_states))):
            blocks[block] = slice(len(names), len(names) + len(block_names))
            names.extend(block_names)
        return cls(names=tuple(names), blocks=blocks)

    @property
    def size(self):
        return len(self.names)

    def index(self, name):
        """Position of the state ``name`` in the vector."""
        return self.names.index(name)

    def kernel_array(self):
        """int64 ``[x, first model state, end of plant block, x_hat, h_hat, u, xi]`` (``L_*``)."""
        plant = self.blocks["plant"]
        return np.array([self.index("x"), plant.start + 1, plant.stop, self.index("x_hat"),
                         self.index("h_hat"), self.index("u"), self.index("xi")],
                        dtype=np.int64)


def _sines_pack(offset, amplitude, omega, phase):
    """SIG_SINES pack of ``offset + amplitude sin(omega t + phase)`` (omega in rad/s)."""
    if amplitude == 0.0:
        return np.array([K.SIG_SINES, offset, 0.0])
    return np.array([K.SIG_SINES, offset, 1.0, amplitude, omega, phase])


def _pack_of(signal, label):
    """A signal object (``kernel_pack()``), a pack array or a number -> a checked pack."""
    if isinstance(signal, (int, float)) and not isinstance(signal, bool):
        return _sines_pack(_finite(label, signal), 0.0, 0.0, 0.0)
    pack = signal.kernel_pack() if hasattr(signal, "kernel_pack") else signal
    try:
        pack = np.ascontiguousarray(pack, dtype=float)
    except (TypeError, ValueError):
        raise PiezoloopError(f"{label} must be a signal, a number or a signal pack, "
                             f"got {signal!r}") from None
    if pack.ndim != 1 or pack.size < 3 or pack[0] not in (K.SIG_SINES, K.SIG_PPOLY):
        raise PiezoloopError(f"{label}: not a signal pack (the layouts of "
                             "docs/architecture.md, 'Signals')")
    if not np.all(np.isfinite(pack)):
        raise PiezoloopError(f"{label}: signal pack has non-finite entries")
    n = int(pack[2])
    need = 3 + 3 * n if pack[0] == K.SIG_SINES else (5 + n + (int(pack[3]) + 1) * n if pack.size > 3 else 0)
    if pack.size != need or (pack[0] == K.SIG_PPOLY and n < 1):
        raise PiezoloopError(f"{label}: signal pack has {pack.size} entries, its header asks {need}")
    return pack


def _single_sine(signal):
    """(offset, amplitude, omega, phase) when ``signal`` is one sine (pack n = 1), else None."""
    if isinstance(signal, Reference):
        return None
    pack = signal.kernel_pack() if hasattr(signal, "kernel_pack") else None
    if pack is None or len(pack) != 6 or pack[0] != K.SIG_SINES or pack[2] != 1:
        return None
    return float(pack[1]), float(pack[3]), float(pack[4]), float(pack[5])


@dataclass(frozen=True)
class Scenario:
    """One closed-loop (or open-loop) experiment, as the kernels see it.

    Parameters
    ----------
    plant : PlantParams
        The true plant (1a)-(1b).
    model : PlantParams
        What the observer and controller believe (defaults to ``plant``).
    controller : {"open-loop", "published", "corrected", "published-as-coded"}
    gains : Gains
        Every law's gains in one bag; :attr:`law_gains` is the law's own
        gain type read off it.
    initial : InitialConditions
    reference : Reference
        ``y_d`` for closed loops.
    disturbance : Disturbance
    u_amplitude, u_frequency : float
        Open-loop voltage sine (V, Hz).
    set_number : int or None
        Table I set, for reports.
    disturbance_name : str
    signals : dict or None
        Packs (``SIG_*`` layouts) of ``reference``, ``disturbance_x``,
        ``disturbance_h`` and ``voltage`` where they are not the paper's
        sines; None on the fast path.
    """

    plant: PlantParams
    model: PlantParams
    controller: str = "corrected"
    gains: Gains = Gains()
    initial: InitialConditions = InitialConditions()
    reference: Reference = Reference()
    disturbance: Disturbance = Disturbance()
    u_amplitude: float = 0.0
    u_frequency: float = 0.1
    set_number: int | None = None
    disturbance_name: str = "none"
    signals: dict | None = field(default=None, compare=False)

    @property
    def law(self):
        """The kernels' law id."""
        return CONTROLLERS[self.controller]

    @property
    def law_gains(self):
        """The gains of this law as its own type (:mod:`piezoloop.laws`), e.g.
        ``CorrectedGains``; the open loop's holds ``u_amplitude`` and ``u_frequency``."""
        return LAWS[self.controller].from_gains(self.gains, u_amplitude=self.u_amplitude,
                                                u_frequency=self.u_frequency)

    @property
    def fast(self):
        """Whether the kernels' fast path runs this scenario (Bouc-Wen plant, paper's sines)."""
        return type(self.plant) is PlantParams and self.signals is None

    @property
    def layout(self):
        return Layout.for_model(self.plant)

    def initial_state(self):
        """z(0) in :attr:`layout` order (µm, V); a PI plant's plays start at 0."""
        ic = self.initial
        if self.fast:
            return ic.to_state()
        lay = self.layout
        z = np.zeros(lay.size)
        z[lay.index("x")] = ic.x
        z[lay.blocks["plant"].start + 1:lay.blocks["plant"].stop] = self.plant.initial_state(ic.h)
        z[lay.index("x_hat")], z[lay.index("h_hat")], z[lay.index("u")] = ic.x_hat, ic.h_hat, ic.u
        return z

    def loop(self):
        """The continuous loop's record for the kernels (``_kernels.Loop``), formed once.

        The true plant, the controller's model, the law's gains (``Law.params``), the
        observer's gain, the reference and the disturbances, every derived constant
        computed by ``_kernels.loop_record``. On the fast path (:attr:`fast`) the plant is
        a ``BoucWenPlant`` and the signals the paper's sines; otherwise the plant is a
        ``GeneralPlant`` (the model's kernel code, ``kernel_pack()`` and the state layout)
        and the signals are packs (``SignalReference``, ``SignalDisturbances``): the
        kernels' assembler specialises on these types.
        """
        P = self.model_loop()
        if self.fast:
            return P
        d = self.disturbance
        sig = dict(self.signals or {})
        ref = sig.get("reference")
        if ref is None:
            r = self.reference
            ref = _sines_pack(r.offset, r.amplitude, 2.0 * math.pi * r.frequency, r.phase)
        d_x = sig.get("disturbance_x")
        if d_x is None:
            d_x = _sines_pack(d.x_offset, d.x_amplitude, d.x_omega, d.x_phase)
        d_h = sig.get("disturbance_h")
        if d_h is None:
            d_h = _sines_pack(d.h_offset, d.h_amplitude, d.h_omega, d.h_phase)
        volt = sig.get("voltage")
        if volt is None:
            volt = _sines_pack(0.0, self.u_amplitude, 2.0 * math.pi * self.u_frequency, 0.0)
        plant = K.GeneralPlant(int(M.KERNEL_KIND[self.plant.kind]),
                               np.ascontiguousarray(self.plant.kernel_pack(), dtype=float),
                               np.ascontiguousarray(self.layout.kernel_array(), dtype=np.int64))
        f = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        return P._replace(plant=plant, ref=K.SignalReference(f(ref), f(volt)),
                          dist=K.SignalDisturbances(f(d_x), f(d_h)))

    def model_loop(self):
        """The fast path's record of this loop (``_kernels.Loop``): a non-Bouc-Wen plant
        replaced by the controller's model, the paper's sine reference and disturbances.
        What the fixed-step stability probe linearises (``guard.fixed_step_limit``)."""
        plant = self.plant if type(self.plant) is PlantParams else self.model
        return K.loop_record(plant, self.model, LAWS[self.controller].params(self.law_gains),
                             self.disturbance, self.reference)


def make_scenario(set=1, controller="corrected", disturbance="none", *, params=None,
                  model=None, gains=None, initial=None, reference=None,
                  u_amplitude=None, u_frequency=None, warn=True, disturbance_x=None,
                  disturbance_h=None, voltage=None, **gain_options):
    """Build and validate a :class:`Scenario`.

    Parameters
    ----------
    set : int or None
        Table I set 1-4; ignored when ``params`` is given.
    controller : {"published", "corrected", "published-as-coded", "open-loop"}
    disturbance : {"none", "paper"} or Disturbance
    params : BoucWen, GeneralizedBoucWen or PrandtlIshlinskii, optional
        The true plant (any model of :mod:`piezoloop.models`), instead of a
        Table I set.
    model : BoucWen, optional
        The controller's and observer's model; defaults to the plant when it
        is Bouc-Wen, else to Table I set ``set``.
    gains : Gains, CorrectedGains, PublishedGains or OpenLoopGains, optional
        The law's own gain type (:mod:`piezoloop.laws`; it must be the
        controller's), or the :class:`Gains` bag of every law, or a mapping
        of the bag's fields.
    initial : InitialConditions, optional
        A Prandtl-Ishlinskii plant ignores ``initial.h`` (its plays start at 0).
    reference : Reference or signal, optional
        ``x_d`` (µm): the old :class:`Reference`, or any signal of
        :mod:`piezoloop.signals` (``Sine``, ``MultiSine``, ``Sampled``, ...).
        One sine runs on the fast path (Section V's bits).
    u_amplitude, u_frequency : float, optional
        Open-loop voltage sine (V, Hz); default: ``gains``' when it is an
        ``OpenLoopGains``, else 0 V and 0.1 Hz.
    warn : bool
        Warn when the plant is outside its model's bounded class.
    disturbance_x, disturbance_h : signal or float, optional
        delta_x(t) of (1b) and delta_h(t) of (1a) (µm/s), replacing that part
        of ``disturbance``; a number is a constant.
    voltage : signal, optional
        The open-loop voltage u(t) (V), instead of ``u_amplitude`` and
        ``u_frequency``.
    **gain_options
        Any field of :class:`Gains` (``k_1``, ``theta``, ...), overriding ``gains``.
    """
    if controller not in CONTROLLERS:
        from .digital import BASELINE_KINDS, SAMPLED_ONLY_LAW_KINDS

        if controller in BASELINE_KINDS + SAMPLED_ONLY_LAW_KINDS:
            raise PiezoloopError(f"controller {controller!r} runs in the sampled-data loop only: "
                                 f"give sample_time (e.g. sample_time=1e-4, or --sample-time "
                                 f"1e-4); the continuous loop's controllers are "
                                 f"{', '.join(CONTROLLERS)}")
        raise PiezoloopError(f"controller must be one of {', '.join(CONTROLLERS)}, "
                             f"got {controller!r}")
    law = LAWS[controller]
    unknown = sorted(k for k in gain_options if k not in Gains._fields)
    if unknown:
        raise TypeError(f"unknown option(s): {', '.join(unknown)}")
    if params is None:
        plant = plant_from_set(set)
        set_number = validate_set_number(set)
    else:
        plant = params if M.is_model(params) else to_pack("params", params, PlantParams)
        set_number = None
    if type(plant) is PlantParams:
        plant = validate_plant(plant)
    else:
        plant = M.validate(plant)
    if model is None:
        model = plant if type(plant) is PlantParams else plant_from_set(set if set is not None else 1)
    elif not M.is_model(model):
        model = to_pack("model", model, PlantParams)
    if type(model) is not PlantParams:
        raise PiezoloopError(f"model (the observer's and the law's) must be a BoucWen set, "
                             f"got {type(model).__name__}")
    model = validate_plant(model)
    law_type = next((lw for lw in LAWS.values() if isinstance(gains, lw.gains)), None)
    if law_type is not None:
        # a law's own gain type: checked as that law's, then carried in the bag
        if law_type is not law:
            raise PiezoloopError(f"gains are {type(gains).__name__}, the {law_type.name} law's; "
                                 f"controller {controller!r} takes {law.gains.__name__}")
        own = law.validate(gains)
        if law is LAWS["open-loop"]:
            u_amplitude = own.u_amplitude if u_amplitude is None else u_amplitude
            u_frequency = own.u_frequency if u_frequency is None else u_frequency
        gains = law.to_gains(own)
    gains = to_pack("gains", Gains() if gains is None else gains, Gains)._replace(**gain_options)
    gains = validate_gains(gains, controller)
    u_amplitude = 0.0 if u_amplitude is None else u_amplitude
    u_frequency = 0.1 if u_frequency is None else u_frequency
    check_law_divisors(model, controller)
    if isinstance(disturbance, (Disturbance, Mapping)):
        dist, dist_name = to_pack("disturbance", disturbance, Disturbance), "custom"
    else:
        if disturbance not in DISTURBANCES:
            raise PiezoloopError(f"disturbance must be one of {', '.join(DISTURBANCES)}, "
                                 f"got {disturbance!r}")
        dist, dist_name = DISTURBANCES[disturbance], disturbance
    initial = validate_finite_pack(
        to_pack("initial", InitialConditions() if initial is None else initial,
                InitialConditions), "initial")
    signals = {}
    if isinstance(reference, Mapping):
        reference = to_pack("reference", reference, Reference)
    if reference is not None and not isinstance(reference, Reference):
        sine = _single_sine(reference)
        if sine is not None and all(hasattr(reference, a) for a in ("amplitude", "frequency")):
            # one sine: the old Reference, so the fast path gives Section V's bits
            reference = Reference(amplitude=float(reference.amplitude),
                                  frequency=float(reference.frequency), offset=sine[0],
                                  phase=sine[3])
        else:
            signals["reference"] = _pack_of(reference, "reference")
            reference = None
    reference = validate_finite_pack(reference or Reference(), "reference")
    dist = validate_finite_pack(dist, "disturbance")
    for part, value in (("x", disturbance_x), ("h", disturbance_h)):
        if value is None:
            continue
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            sine = (_finite(f"disturbance_{part}", value), 0.0, 0.0, 0.0)
        else:
            sine = _single_sine(value)
        if sine is None:
            signals[f"disturbance_{part}"] = _pack_of(value, f"disturbance_{part}")
        else:   # a constant or one sine fits the Disturbance of the fast path
            dist = dist._replace(**{f"{part}_offset": sine[0], f"{part}_amplitude": sine[1],
                                    f"{part}_omega": sine[2], f"{part}_phase": sine[3]})
        dist_name = "custom"
    if voltage is not None:
        if controller != "open-loop":
            raise PiezoloopError("voltage is the open-loop input: use controller='open-loop'")
        signals["voltage"] = _pack_of(voltage, "voltage")
    if type(plant) is PrandtlIshlinskii and (
            "disturbance_h" in signals or dist.h_offset != 0.0 or dist.h_amplitude != 0.0):
        raise PiezoloopError("delta_h enters the Bouc-Wen state h of (1a): a "
                             "Prandtl-Ishlinskii plant has none (use disturbance_x)")
    u_amplitude = _finite("u_amplitude", u_amplitude)
    u_frequency = _finite("u_frequency", u_frequency)
    if warn:
        if type(plant) is PlantParams:
            warn_if_unbounded(plant, stacklevel=4)
        else:
            M.warn_if_unbounded(plant, stacklevel=4)
    return Scenario(plant=plant, model=model, controller=controller, gains=gains,
                    initial=initial, reference=reference,
                    disturbance=dist, u_amplitude=float(u_amplitude),
                    u_frequency=float(u_frequency), set_number=set_number,
                    disturbance_name=dist_name, signals=signals or None)


def _check_run_options(t_end, dt, solver, record_dt, rtol=1e-8, atol=1e-8, dt_max=None,
                       bound=DIVERGENCE_BOUND, max_steps=50_000_000, memory_limit=None,
                       metrics_from=METRICS_FROM_S):
    """Validate :func:`run`'s options before anything is allocated; returns (rtol, atol).

    Besides types and ranges: the tolerances (``guard.check_tolerances``), the
    bound and the metric window (``guard.check_bound``, ``guard.check_metrics_from``,
    shared with the sampled-data loop), a recording interval no longer than
    the horizon, and the memory of the record (``guard.check_record_memory``).
    """
    for name, value in (("t_end", t_end), ("dt", dt)):
        guard.positive_real(name, value)
    if solver not in SOLVERS:
        raise PiezoloopError(f"solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
    if record_dt is not None:
        guard.positive_real("record_dt", record_dt)
    rtol, atol = guard.check_tolerances(rtol, atol)
    if dt_max is not None:
        guard.positive_real("dt_max", dt_max)
    guard.check_bound(bound)
    guard.check_metrics_from(metrics_from)
    if (isinstance(max_steps, bool) or not isinstance(max_steps, numbers.Real)
            or not max_steps >= 1 or max_steps != int(max_steps)):
        raise PiezoloopError(f"max_steps must be an integer >= 1, got {max_steps!r}")
    if t_end / dt > 5e8:
        raise PiezoloopError(f"t_end/dt = {t_end / dt:.3g} steps is too many (limit 5e8)")
    if solver in ("adaptive", "stiff", "rodas4", "rodas5"):
        dt_rec, name = (dt, "dt (the recording interval)") if record_dt is None else \
            (record_dt, "record_dt")
        guard.check_record_interval(name, dt_rec, t_end)
        rows = math.floor(t_end / dt_rec + 1e-9) + 1
    else:
        dt_rec = dt if record_dt is None else record_dt
        if record_dt is not None:
            guard.check_record_interval("record_dt", record_dt, t_end)
        rows = int(round(t_end / dt)) // max(1, int(round(dt_rec / dt))) + 1
    guard.check_record_memory(rows, dt_rec, memory_limit)
    return rtol, atol


def run(scenario, t_end=10.0, dt=1e-4, solver="ode5", *, record_dt=None, rtol=1e-8,
        atol=1e-8, dt_max=None, bound=DIVERGENCE_BOUND, metrics_from=METRICS_FROM_S,
        max_steps=50_000_000, check_stability=True, memory_limit=None):
    """Integrate a scenario and return a :class:`Result`.

    Parameters
    ----------
    scenario : Scenario
    t_end : float
        Final time, s.
    dt : float
        Fixed step for ``ode5`` (and the other ``odeN``), s. For
        ``adaptive`` it is the recording interval unless ``record_dt`` is set.
    solver : {"ode5", "ode4", "ode2", "ode1", "adaptive", "stiff", "rodas4", "rodas5"}
        ``adaptive`` is error-controlled Dormand-Prince 5(4); ``stiff`` is
        Rodas5P, a linearly implicit method whose steps are not limited by
        the loop's fast poles (docs/performance.md); ``rodas4`` (what
        ``stiff`` was before) and ``rodas5`` are the other Rosenbrock methods.
    record_dt : float, optional
        Recording interval, s; a multiple of ``dt`` for fixed-step solvers.
        Default: every step (fixed) or ``dt`` (adaptive).
    rtol, atol : float
        Tolerances of the adaptive solver (µm, V units mixed: the state is
        well scaled, all components of order 1-100).
    dt_max : float, optional
        Largest adaptive step, s (default ``t_end``).
    bound : float
        A state beyond this magnitude is reported as divergence.
    metrics_from : float
        Start of the metric window, s.
    max_steps : int
        Adaptive step budget.
    check_stability : bool
        Fixed-step solvers: refuse a ``dt`` clearly beyond the method's
        stability limit for this loop (``guard.check_fixed_step``). With
        False the run goes ahead; a blow-up is then reported as
        ``Divergence(kind="solver")`` all the same.
    memory_limit : float or str, optional
        Bytes the record may take (default ``guard.memory_limit``: half the
        available memory, at most 4 GiB, or ``PIEZOLOOP_MEMORY_LIMIT``).

    Raises
    ------
    PiezoloopError
        Invalid options, a tolerance below what float64 delivers
        (``guard.RTOL_MIN``), a recording interval above ``t_end``, a record
        above the memory limit, or a fixed step beyond the stability limit.

    Notes
    -----
    A fixed-step run goes to the kernel in chunks (``guard.integrate_fixed_chunked``,
    bit for bit one call) and adaptive and stiff runs in a worker thread, so
    Ctrl-C stops a run within a fraction of a second. A run that stops early
    carries ``divergence.kind``: ``"solver"`` when the solver, not the loop,
    failed (also warned as ``guard.SolverFailureWarning``).
    """
    rtol, atol = _check_run_options(t_end, dt, solver, record_dt, rtol, atol, dt_max, bound,
                                    max_steps, memory_limit, metrics_from)
    P = scenario.loop()
    z0 = scenario.initial_state()
    n_z = z0.shape[0]
    z_end = np.empty(n_z)
    stats = {"solver": solver}
    if solver in ("stiff", "rodas4", "rodas5"):
        dt_rec = dt if record_dt is None else record_dt
        n_rec = int(math.floor(t_end / dt_rec + 1e-9)) + 1
        rec_t, rec_z, rec_o = np.empty(n_rec), np.empty((n_rec, n_z)), np.empty((n_rec, K.N_OUT))
        counters, scores = np.zeros(4), np.zeros(5)
        n, status, t_stop = guard.call_interruptibly(
            K.STIFF_KERNELS.get(solver, K.integrate_stiff), z0, 0.0,
            float(t_end), float(dt_rec), n_rec, float(rtol), float(atol), 1e-6,
            float(dt_max or t_end), int(max_steps), P, scenario.law,
            float(bound), float(metrics_from), rec_t, rec_z, rec_o, z_end, counters, scores)
        stats.update(steps=int(counters[0]), rhs_evaluations=int(counters[1]),
                     rejected=int(counters[2]), jacobians=int(counters[3]), rtol=rtol, atol=atol)
    elif solver == "adaptive":
        dt_rec = dt if record_dt is None else record_dt
        n_rec = int(math.floor(t_end / dt_rec + 1e-9)) + 1
        rec_t, rec_z, rec_o = np.empty(n_rec), np.empty((n_rec, n_z)), np.empty((n_rec, K.N_OUT))
        counters = np.array([0.0, 0.0, SAFETY, MIN_FACTOR, MAX_FACTOR])
        tab = DORMAND_PRINCE
        n, status, t_stop = guard.call_interruptibly(
            K.integrate_adaptive, z0, 0.0, float(t_end), float(dt_rec), *tab.adaptive_stages,
            float(rtol), float(atol), 1e-6, float(dt_max or t_end), int(max_steps),
            P, scenario.law, float(bound), rec_t, rec_z, rec_o,
            z_end, counters)
        stats.update(steps=int(counters[0]), rhs_evaluations=int(counters[1]),
                     rtol=rtol, atol=atol)
    else:
        tab = FIXED_SOLVERS[solver]
        n_steps = int(round(t_end / dt))
        if abs(n_steps * dt - t_end) > 1e-9 * t_end:
            raise PiezoloopError(f"t_end = {t_end} is not a whole number of steps dt = {dt}")
        every = 1 if record_dt is None else int(round(record_dt / dt))
        if every < 1 or abs(every * dt - (record_dt or dt)) > 1e-9 * dt:
            raise PiezoloopError(f"record_dt must be a whole multiple of dt = {dt}")
        if check_stability:
            guard.check_fixed_step(scenario, solver, dt, t_end, bound)
        n_rec = n_steps // every + 1
        rec_t, rec_z, rec_o = np.empty(n_rec), np.empty((n_rec, n_z)), np.empty((n_rec, K.N_OUT))
        n, status, t_stop, _ = guard.integrate_fixed_chunked(
            z0, 0.0, float(dt), n_steps, every, *tab.stages,
            P, scenario.law, float(bound), rec_t, rec_z, rec_o, z_end)
        stats.update(steps=n_steps if status == K.STATUS_OK else int(round(t_stop / dt)),
                     rhs_evaluations=(tab.b.shape[0]) * int(round(t_stop / dt)), dt=dt)
    kind = None if status == K.STATUS_OK else guard.classify_divergence(
        scenario, status, t_stop, t_end, solver, dt, bound, STATUS_TEXT[int(status)])
    return wrap_result(scenario, rec_t[:n], rec_z[:n], rec_o[:n], status, t_stop, z_end, stats,
                       metrics_from, kind)


def wrap_result(scenario, rec_t, rec_z, rec_o, status, t_stop, z_end, stats, metrics_from,
                kind=None):
    """A :class:`Result` from a driver's records (already cut to the rows written).

    ``kind`` is ``(kind, reason)`` from ``guard.classify_divergence``; a
    solver failure is also warned (``guard.SolverFailureWarning``).
    """
    lay = scenario.layout
    divergence = None
    if status != K.STATUS_OK:
        kind, reason = kind or ("loop", STATUS_TEXT[int(status)])
        if kind == "solver":
            guard.warn_solver_failure(reason, stacklevel=4)
        divergence = Divergence(time_s=float(t_stop), reason=reason,
                                state=dict(zip(lay.names, map(float, z_end))), kind=kind)
    y, y_d, u, u_dot = rec_o[:, K.O_Y], rec_o[:, K.O_Y_D], rec_o[:, K.O_U], rec_o[:, K.O_U_DOT]
    metrics = compute_metrics(scenario, rec_t, y, y_d, u, u_dot, divergence, metrics_from)
    plant = lay.blocks["plant"]
    if "h" in lay.names:
        h = rec_z[:, lay.index("h")]
    else:   # the model says (Prandtl-Ishlinskii: d_p u - v, what h_hat estimates; see Result)
        h = scenario.plant.recorded_h(rec_z[:, plant.start + 1:plant.stop], u, scenario.model)
    return Result(scenario=scenario, t=rec_t, y=y, y_d=y_d, u=u, u_dot=u_dot,
                  x=rec_z[:, lay.index("x")], h=h, x_hat=rec_z[:, lay.index("x_hat")],
                  h_hat=rec_z[:, lay.index("h_hat")], h_d=rec_o[:, K.O_H_D],
                  xi=rec_z[:, lay.index("xi")], metrics=metrics, divergence=divergence,
                  stats=stats, states=rec_z, layout=lay)


_RUN_OPTIONS = ("record_dt", "rtol", "atol", "dt_max", "bound", "metrics_from", "max_steps",
                "check_stability", "memory_limit")


def simulate(set=1, controller="corrected", disturbance="none", t_end=10.0, dt=1e-4,
             solver="ode5", **options):
    """Simulate one scenario of the paper; returns a :class:`Result`.

    Parameters
    ----------
    set : int
        Table I set (1-4); use ``params=PlantParams(...)`` for another plant.
    controller : {"corrected", "published", "published-as-coded", "open-loop"}
    disturbance : {"none", "paper"} or Disturbance
    t_end, dt : float
        Horizon and step (s).
    solver : {"ode5", "adaptive", "stiff", "rodas4", "rodas5", "ode4", "ode2", "ode1"}
    **options
        Scenario options of :func:`make_scenario` (``params``, ``model``,
        ``gains``, ``initial``, ``reference``, ``u_amplitude``,
        ``u_frequency``, ``warn`` and every :class:`Gains` field) and run
        options of :func:`run` (``record_dt``, ``rtol``, ``atol``, ``dt_max``,
        ``bound``, ``metrics_from``, ``max_steps``, ``check_stability``,
        ``memory_limit``). Unknown keywords raise
        TypeError.
        ``sample_time=Ts > 0`` (s) runs the sampled-data loop of the digital
        loop instead (:func:`piezoloop.sampled.simulate_sampled`, every controller
        kind of the sampled loop, with ``delay_samples``, ``sensor``, ``amplifier``,
        ``modes``, ``creep``; ``dt`` and ``solver`` do not apply); it returns the same
        :class:`Result`, with ``y_meas``, ``u_cmd`` and ``faults`` filled. Its gains
        default to :data:`piezoloop.digital.DIGITAL_GAINS`, not the paper's.

    Examples
    --------
    >>> r = simulate(set=1, controller="corrected", t_end=4.0)
    >>> r.metrics["max_abs_error_um"] < 0.01
    True
    """
    if options.get("sample_time"):
        from . import sampled
        return sampled.simulate_sampled(set, controller, disturbance, t_end, **options)
    options.pop("sample_time", None)
    run_opts = {k: options.pop(k) for k in _RUN_OPTIONS if k in options}
    scenario = make_scenario(set, controller, disturbance, **options)
    return run(scenario, t_end=t_end, dt=dt, solver=solver, **run_opts)


def with_sensor_offset(scenario, y_offset):
    """The scenario seen through a sensor that reads ``y = x + y_offset`` (µm).

    Parameters
    ----------
    scenario : Scenario
    y_offset : float
        Sensor offset, µm (``identify``'s ``y_offset``).

    Returns
    -------
    Scenario
        The same experiment in the sensor's frame: the law, the observer and
        the recorded ``y``, ``x`` (and ``y_d``, which the loop tracks) are
        sensor readings.

    Notes
    -----
    With ``x' = x + c``, (1b) ``x_dot = A x + B (d_p u - h) + delta_x`` becomes
    ``x'_dot = A x' + B (d_p u - h) + delta_x - A c``: a sensor offset ``c``
    is exactly a constant ``delta_x`` of ``c / tau`` (µm/s) and an initial
    ``x'(0) = x(0) + c``; (1a) does not involve x. The disturbance keeps its
    name in the metrics.
    """
    import dataclasses
    c = _finite("y_offset", y_offset)
    if c == 0.0:
        return scenario
    dist = scenario.disturbance._replace(
        x_offset=scenario.disturbance.x_offset - scenario.plant.A * c)
    initial = scenario.initial._replace(x=scenario.initial.x + c)
    if not (math.isfinite(dist.x_offset) and math.isfinite(initial.x)):
        raise PiezoloopError(f"y_offset = {c:g} µm is too large: y_offset / tau overflows")
    return dataclasses.replace(scenario, disturbance=dist, initial=initial)
