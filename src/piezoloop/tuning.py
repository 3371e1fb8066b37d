"""Digital gains of the corrected law for an identified stage, by a written rule.

The rule (``docs/identification.md``, "Tuning"; ``docs/digital.md`` section 4 applies
it by hand to Table I set 1):

    gains(p) = (kappa_1 = 2 p, kappa_I = p^2, lambda = r_lambda p, theta = r_theta p)

one knob, the outer loop's double pole ``p`` (1/s): the bandwidth. ``r_lambda =
r_theta = 0.4`` are the ratios of :data:`~piezoloop.digital.DIGITAL_GAINS`
(p = 750, lambda = theta = 300), whose section 4 explains why the inner loop and the
observer sit below the outer loop (a low lambda offsets kappa_I in the gain that
reaches the modes; theta^2 adds to it). The tuned p is the largest with

    max over the 2^5 corners (d_p, A_bw, B_bw, G_bw, tau each at (1 +- uncertainty))
        of Ms(p, corner) <= MS_MAX = 1.35,   every corner's sampled loop stable,

Ms from :func:`piezoloop.analysis.loop` (the linearised sampled loop with the stage's
modes, creep, ``sample_time`` and ``delay_samples``). The search brackets p on the
nominal plant (Ms of the nominal loop is a lower bound of the worst corner's), then
bisects ln p over all corners. Units: 1/s for p, lambda, theta; s, Hz.
"""

import math
from dataclasses import dataclass, field

import numpy as np

from .params import Gains, PiezoloopError, PlantParams, real

MS_MAX = 1.35
"""The rule's bound on the peak sensitivity over the uncertainty corners."""

RATIO_LAMBDA = 0.4
"""lambda / p of the rule (DIGITAL_GAINS: 300 / 750)."""

RATIO_THETA = 0.4
"""theta / p of the rule (DIGITAL_GAINS: 300 / 750)."""

P_RANGE = (50.0, 20_000.0)
"""Search range of p, 1/s."""

BISECTIONS = 4
"""Bisections of ln p over all corners: p to 3 % (the grid's ratio 1.65 to the 1/16)."""

BASELINE_KINDS = ("pi", "pi-notch", "feedforward-pi")


def gains_for(p, ratio_lambda=RATIO_LAMBDA, ratio_theta=RATIO_THETA):
    """The rule's digital gains at bandwidth knob ``p`` (1/s)."""
    from .digital import DIGITAL_GAINS

    return DIGITAL_GAINS._replace(kappa_1=2.0 * p, kappa_I=p * p, lambda_=ratio_lambda * p,
                                  theta=ratio_theta * p)


@dataclass(frozen=True)
class Tuning:
    """Gains of the corrected law for one stage and sample time, with their margins.

    Attributes
    ----------
    gains : Gains
        The corrected law's digital gains.
    p : float
        The rule's bandwidth knob, 1/s (kappa_1 = 2p, kappa_I = p^2).
    margins : dict
        Nominal loop (:meth:`piezoloop.analysis.LoopAnalysis.summary`) plus
        ``worst_corner_peak_sensitivity``, ``ms_max``, ``uncertainty``.
    search : tuple of dict
        Every p tried: ``p``, ``plants`` ("nominal" or "corners"), ``passed``
        (Ms <= ms_max on each, every loop stable), ``loops`` analysed.
    baselines : dict
        The baselines' tunings by their own rule (:func:`piezoloop.baselines.tune`),
        each with its loop's margins (:func:`baseline_tunings`), or the reason
        there is none.
    """

    gains: Gains
    p: float
    margins: dict
    search: tuple
    baselines: dict
    model: object = field(repr=False)
    modes: tuple = ()
    creep: tuple = ()
    sample_time: float = 1e-4
    delay_samples: int = 1
    sensor: object = None
    amplifier: object = None

    def scenario_dict(self, plant=None, t_end=10.0):
        """A scenario file (``piezoloop simulate --scenario``) of the tuned loop.

        ``[plant]`` (the true stage: the identified one unless ``plant`` is
        given), ``[model]``, ``[controller]`` (corrected, the tuned gains),
        ``[stage]``, ``[sensor]``, ``[amplifier]``, ``[run]``.
        """
        from .laws import gain_key

        def bw(p):
            return {"kind": "bouc-wen", **{k: float(v) for k, v in p._asdict().items()}}

        out = {"plant": bw(plant or self.model), "model": bw(self.model),
               "controller": {"kind": "corrected",
                              **{gain_key(k): float(getattr(self.gains, k))
                                 for k in ("kappa_1", "kappa_I", "lambda_", "theta")}},
               "run": {"t_end": float(t_end), "sample_time": float(self.sample_time),
                       "delay_samples": int(self.delay_samples)}}
        stage = {}
        if self.modes:
            stage["modes"] = [[float(m[0]), float(m[1])] for m in self.modes]
        if self.creep:
            stage["creep"] = [[float(c[0]), float(c[1])] for c in self.creep]
        if stage:
            out["stage"] = stage
        for name, block in (("sensor", self.sensor), ("amplifier", self.amplifier)):
            if block is not None:
                out[name] = _block_dict(block)
        return out


def _block_dict(block):
    import dataclasses

    out = {}
    for f in dataclasses.fields(block):
        v = getattr(block, f.name)
        if v is None:
            continue
        if isinstance(v, tuple):
            v = [float(x) for x in v]
        elif isinstance(v, (bool, np.bool_)):
            v = bool(v)
        elif isinstance(v, (int, np.integer)):
            v = int(v)
        elif isinstance(v, float):
            v = float(v)
        out[f.name] = v
    return out


def _stage_parts(stage):
    """(PlantParams model, modes, creep) of a StageIdentification, a dict or a PlantParams."""
    if isinstance(stage, PlantParams):
        return stage, (), ()
    if isinstance(stage, dict):
        params, modes, creep = stage.get("params"), stage.get("modes", ()), stage.get("creep", ())
    else:
        params = getattr(stage, "params", None)
        modes, creep = getattr(stage, "modes", ()), getattr(stage, "creep", ())
    if not isinstance(params, PlantParams):
        kind = getattr(params, "kind", type(params).__name__)
        raise PiezoloopError(f"the corrected law needs a Bouc-Wen model of the stage; its "
                             f"hysteresis is {kind}")
    return params, tuple(modes or ()), tuple(creep or ())


def worst_peak_sensitivity(model, gains, sample_time, delay_samples, modes, creep, plants):
    """max Ms of the linearised loops on ``plants`` (inf if any is unstable)."""
    import warnings

    from . import analysis

    worst = 0.0
    for plant in plants:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                stable, ms = analysis.loop_peak_sensitivity(model, gains, sample_time,
                                                            delay_samples, modes, creep=creep,
                                                            plant=plant)
            except PiezoloopError:
                return math.inf
        if not stable or not math.isfinite(ms):
            return math.inf
        worst = max(worst, ms)
    return worst


NOTCH_RULE_LINES_HZ = (5.0, 50.0, 1.0)
"""The internal model's line sets the rule checks ``corrected-notch`` with
(``internal_model_hz``): the harmonics of 5 Hz (lines 5, 10, 15, 20 Hz, which hold every
line set of the suite's references below 20 Hz but the 1 Hz triangles'), the one 50 Hz
line of the 50 Hz sine, and a 1 Hz fundamental's odd harmonics 1, 3, 5, 7 Hz (the 1 Hz
triangles', ``digital.INTERNAL_MODEL_FUNDAMENTAL_ODD``; 5, 7, 9 Hz before docs/digital.md
section 18)."""


def notch_rule(model, gains, *, controller="corrected-notch", lines_hz=NOTCH_RULE_LINES_HZ,
               sample_time=1e-4, delay_samples=1, modes=None, creep=None, ms_max=MS_MAX,
               faster_than_hz=None):
    """The baselines' written rule (docs/baselines.md section 2) applied to a law's gains.

    The linearised realistic loop (:func:`piezoloop.analysis.loop`: modes, creep, ZOH,
    ``delay_samples``) must be stable with peak sensitivity <= ``ms_max`` at the nominal
    slope and at the highest slope of the ±20 % corners, ``r_hi`` of
    :func:`piezoloop.baselines.slope_ratios`: the largest ratio of a corner's branch slope
    to the model's along the model's loop, both directions, over the 32 corners, the figure
    feedforward-pi is tuned with (the law, like the compensator, divides by its model's
    slope, so the loop gain it sees scales by that ratio). The loop at ``r_hi`` is the
    nominal loop with its plant scaled by ``r_hi`` (``slope_ratio``), as
    :func:`piezoloop.baselines.loop_analysis` scales the baselines'. A lower slope only
    lowers the loop gain and is not checked, as for the baselines.

    With the internal model on (``gains.internal_model_rate > 0``) each line set of
    ``lines_hz`` is checked (``internal_model_hz``); without it, the loop once.

    The law divides by ``max(b_model, b_min)`` (``gains.b_min``): where the model's slope
    falls below ``b_min`` its loop gain falls by ``q = b_model / b_min`` on the nominal
    plant, and its ratio on the corners is ``b_true / max(b_model, b_min)``
    (``slope_ratios(..., b_min=)``). ``crossover_low_hz`` is the crossover of the nominal
    loop scaled by the smallest ``q`` along the model's loop: the crossover where the loop
    is slowest, the figure a design with ``b_min`` above the model's smallest slope is
    compared by (it equals ``crossover_hz`` otherwise; docs/digital.md section 13).

    ``faster_than_hz`` (a search's best so far): stop as soon as the design is known not to
    beat it, its ``crossover_low_hz`` not above it or one Ms over ``ms_max`` (``passed``
    False, ``stopped`` True, the Ms the worst of the loops evaluated so far, 0 where none
    was). The answer to "does it
    pass faster" is the same; only the loops that cannot change it are skipped.

    Returns
    -------
    dict
        ``slope_ratio`` (r_hi), ``crossover_hz`` (nominal, the first line set),
        ``slope_low`` (q), ``crossover_low_hz``, ``ms_nominal``, ``ms_high`` (the worst
        over the line sets; inf where unstable), ``passed``, ``stopped``.
    """
    import warnings

    from . import analysis
    from . import baselines as B
    from .digital import REALISTIC, _digital_gains

    modes = REALISTIC["modes"] if modes is None else modes
    creep = REALISTIC["creep"] if creep is None else creep
    gains = _digital_gains(gains, {}, controller)
    r_hi = max(1.0, B.slope_ratios(model, controller, b_min=gains.b_min)[1])
    q = min(1.0, B.branch_slopes(model)[0] / gains.b_min)
    sets = lines_hz if gains.internal_model_rate > 0.0 else (gains.internal_model_hz,)
    fc, fc_low, ms = math.nan, math.nan, {1.0: 0.0, r_hi: 0.0}

    def result(passed, stopped=False):
        return {"slope_ratio": r_hi, "crossover_hz": float(fc), "slope_low": q,
                "crossover_low_hz": float(fc_low), "ms_nominal": ms[1.0],
                "ms_high": ms[r_hi], "passed": passed, "stopped": stopped}

    for f0 in sets:
        g = gains._replace(internal_model_hz=float(f0))
        for r in ms:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                a = analysis.loop(model, g, sample_time, delay_samples, modes, creep=creep,
                                  controller=controller, slope_ratio=r)
            value = a.peak_sensitivity if a.stable else math.inf
            ms[r] = max(ms[r], value if math.isfinite(value) else math.inf)
            if r == 1.0 and math.isnan(fc):
                fc = a.crossover_hz
                fc_low = (fc if q == 1.0 else
                          analysis.loop_margins(q * a.L, sample_time, a.poles,
                                                factors=(q * a.K, a.P))["crossover_hz"])
            if faster_than_hz is not None and not (fc_low > faster_than_hz
                                                   and ms[r] <= ms_max):
                return result(False, True)
    return result(bool(max(ms.values()) <= ms_max))


DOB_GRID_HZ = (5.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 100.0, 150.0, 200.0, 300.0)
"""The disturbance observer's bandwidths (Hz) :func:`dob_rule` chooses among."""


def dob_rule(model, gains, *, grid_hz=DOB_GRID_HZ, **rule):
    """The disturbance observer's bandwidth of ``corrected-notch`` by the same written rule.

    ``gains`` are the law's (the rule's design without the observer); each bandwidth
    ``f_d`` of ``grid_hz`` is the loop of :func:`notch_rule` with the observer (1d) in the
    controller's linearisation (its estimate is one more state of ``K``), checked at the
    nominal slope and at ``r_hi`` as the gains were. The choice is the rule's: the largest
    crossover (``crossover_low_hz``, the crossover where the loop is slowest) of the
    bandwidths that pass; none passing: 0 (the observer off). Never chosen by benchmark
    rows (docs/digital.md section 15).

    Returns
    -------
    dict
        ``dob_hz`` (0: none passes), ``gains`` (with it), ``candidates``: ``notch_rule``'s
        dict of every bandwidth tried, with its ``dob_hz``.
    """
    from .digital import _digital_gains

    gains = _digital_gains(gains, {}, rule.get("controller", "corrected-notch"))
    cands = []
    for f in grid_hz:
        res = notch_rule(model, gains._replace(dob_hz=float(f)), **rule)
        cands.append(dict(res, dob_hz=float(f)))
    ok = [c for c in cands if c["passed"]]
    best = max(ok, key=lambda c: c["crossover_low_hz"])["dob_hz"] if ok else 0.0
    return {"dob_hz": best, "gains": gains._replace(dob_hz=best), "candidates": cands}


def dither_rule(model, spread=None):
    """``b_warn`` of the dither (C7) by the uncertainty box, not by the model alone.

    The dither acts where the model's smaller branch slope ``b_low(|h|) = (d_p - A_bw) +
    (G_bw - B_bw) |h|`` falls below ``b_warn`` (docs/corrected-law.md 3.5). With the model
    alone it is set where the *model's* slope nears zero (set 2: |h| > 75 µm), which the
    model's loop never reaches; but a ±``spread`` corner's slope reaches zero much earlier,
    and a command reversal there is a snap-through (docs/digital.md section 16). This rule
    moves the band to where the box's smallest slope, ``(1 - s) d_p - (1 + s) A_bw + ((1 - s)
    G_bw - (1 + s) B_bw) |h|`` (each term affine in one parameter, so a corner's), is zero
    at ``|h|*``: ``b_warn = b_low(|h|*)``. Where ``|h|*`` lies beyond the model's steady
    loop (``baselines.branch_slopes``' ``h_max``), or the box's slope never falls, the
    dither stays off (0). Returns ``(b_warn, h_star)`` (µm/V, µm; ``h_star`` inf when
    off)."""
    from . import baselines as B

    s = B.CORNER_SPREAD if spread is None else float(spread)
    c0 = (1.0 - s) * model.d_p - (1.0 + s) * model.A_bw
    c1 = (1.0 - s) * model.G_bw - (1.0 + s) * model.B_bw
    h_max = B.branch_slopes(model)[2]
    if c0 <= 0.0:
        h_star = 0.0
    elif c1 < 0.0:
        h_star = -c0 / c1
    else:
        return 0.0, math.inf
    if h_star >= h_max:
        return 0.0, math.inf
    return (model.d_p - model.A_bw) + (model.G_bw - model.B_bw) * h_star, h_star


NOTCH_GRID = {
    "p": (400.0, 500.0, 600.0, 800.0, 1000.0, 1250.0, 1500.0, 1750.0, 2000.0, 2500.0, 3000.0),
    "lambda_": (60.0, 80.0, 100.0, 150.0, 200.0, 250.0, 300.0, 400.0, 500.0, 600.0, 800.0,
                1000.0, 1250.0),
    "theta": (50.0, 100.0, 200.0, 300.0, 500.0, 800.0),
    "internal_model_rate": (0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0),
    "dob_hz": (0.0,) + DOB_GRID_HZ,
}
"""The grids of :func:`notch_design`: those of ``benchmarks/internal_model_design.py``'s
scan (p; lambda, theta with set 2's extension to 60, 80 and 50 1/s, where its rule's
optimum lay, docs/digital.md section 10; g with 0, the model off) and the observer's
bandwidths of :data:`DOB_GRID_HZ` with 0 (off), extended where sets 1 and 3's choice sat at
the top (docs/digital.md 15.2): lambda 600-1250 and g 20, 50 in the grid's own steps, p 3000
and theta 800 one step beyond; the rule's choice is now interior in every knob (lambda 600,
g 20; g 50 fails, Ms ~2). ``kappa_1 = 2 p``, ``kappa_I = p^2``."""


def _on_grid(grid, key, value):
    values = grid[key]
    if value not in values:
        raise PiezoloopError(f"notch_design: the start's {key} {value:g} is not on its grid "
                             f"{values}")
    return values.index(value)


def notch_design(model, start, *, grid=None, max_rounds=8, **rule):
    """``corrected-notch``'s design (p, lambda, theta, g, dob_hz) by the written rule, jointly.

    The rule (:func:`notch_rule`): the largest ``crossover_low_hz`` among the designs on
    ``grid`` (:data:`NOTCH_GRID`) whose linearised realistic loop, the disturbance observer
    and the internal model in it, has Ms <= 1.35 at the nominal slope and at ``r_hi``.
    The full grid (some 40 000 designs a set, 0.5-2 s each) is out of reach, so the search
    is local, from ``start`` (on the grid; its ``b_min`` and other fields kept): each round
    checks every design one grid step from the best so far in one or two of the five knobs
    (50 neighbours), and moves to the fastest that passes; it stops when none of them is
    faster (a local optimum of the rule on the grid: no neighbour passes faster) or after
    ``max_rounds``. ``start`` itself must pass. Deterministic: no randomness, ties go to
    the first neighbour in the order of the knobs.

    Returns
    -------
    dict
        ``gains``, ``result`` (:func:`notch_rule`'s dict of the chosen design),
        ``start_result``, ``rounds`` (the designs chosen, one per round, with their
        crossover), ``evaluated`` (how many designs were checked), ``converged`` (no
        neighbour of the last one is faster).
    """
    from itertools import combinations, product

    from .digital import _digital_gains

    grid = NOTCH_GRID if grid is None else grid
    keys = tuple(grid)
    start = _digital_gains(start, {}, rule.get("controller", "corrected-notch"))
    fields = {"p": 0.5 * start.kappa_1, **{k: getattr(start, k) for k in keys if k != "p"}}
    if start.kappa_I != fields["p"] ** 2:
        raise PiezoloopError("notch_design: the start needs kappa_I = (kappa_1 / 2)^2")
    index = tuple(_on_grid(grid, k, fields[k]) for k in keys)

    def gains_at(ix):
        v = {k: grid[k][i] for k, i in zip(keys, ix)}
        p = v.pop("p")
        return start._replace(kappa_1=2.0 * p, kappa_I=p * p, **v)

    best = notch_rule(model, gains_at(index), **rule)
    if not best["passed"]:
        raise PiezoloopError(f"notch_design: the start does not pass the rule (Ms "
                             f"{best['ms_nominal']:.3f} / {best['ms_high']:.3f})")
    first, rounds, evaluated, converged = best, [], 1, False
    for _ in range(max_rounds):
        moved = None
        for n in (1, 2):
            for dims in combinations(range(len(keys)), n):
                for steps in product((-1, 1), repeat=n):
                    ix = list(index)
                    for d, st in zip(dims, steps):
                        ix[d] += st
                    if any(not 0 <= ix[d] < len(grid[keys[d]]) for d in dims):
                        continue
                    evaluated += 1
                    res = notch_rule(model, gains_at(tuple(ix)), faster_than_hz=(
                        moved or best)["crossover_low_hz"], **rule)
                    if res["passed"]:
                        moved = dict(res, index=tuple(ix))
        if moved is None:
            converged = True
            break
        index, best = moved.pop("index"), moved
        rounds.append((gains_at(index), best["crossover_low_hz"]))
    return {"gains": gains_at(index), "result": best, "start_result": first,
            "rounds": rounds, "evaluated": evaluated, "converged": converged}


def baseline_tunings(model, sample_time, delay_samples=1, modes=(), creep=()):
    """The baselines' tunings by their own rule, each with its loop's margins.

    Returns ``{kind: {"tuning": baselines.Tuning, "margins": dict}}`` for pi,
    pi-notch and feedforward-pi (``{kind: "no tuning: ..."}`` where the rule has
    none). ``margins`` is :meth:`~piezoloop.analysis.LoopAnalysis.summary` of
    :func:`piezoloop.baselines.loop_analysis` on the nominal stage with its
    ``modes``, ``creep`` and ``delay_samples``: the same dense evaluation of the
    loop as the corrected law's (``analysis.loop_margins``, ``peak_sensitivity``).
    """
    import warnings

    from . import baselines as B

    out = {}
    for kind in BASELINE_KINDS:
        try:
            t = B.tune(kind, model, sample_time=sample_time,
                       modes=modes or B.DESIGN_CONDITION["modes"])
        except PiezoloopError as exc:
            out[kind] = f"no tuning: {exc}"
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            a = B.loop_analysis(t, model, delay_samples=delay_samples, modes=modes,
                                creep=creep)
        m = a.summary()
        if not a.stable:
            m.update(gain_margin=math.nan, gain_margin_low=math.nan,
                     phase_margin_deg=math.nan, peak_sensitivity=math.nan)
        out[kind] = {"tuning": t, "margins": m}
    return out


def tune(stage, sample_time=1e-4, delay_samples=1, sensor=None, amplifier=None,
         uncertainty=0.2, *, ms_max=MS_MAX, baselines=False):
    """The corrected law's digital gains for ``stage`` at ``sample_time``, by the rule above.

    Parameters
    ----------
    stage : StageIdentification, dict or PlantParams
        The identified stage (``params`` Bouc-Wen, ``modes``, ``creep``).
    sample_time : float
        Ts, s.
    delay_samples : int
        Samples of computation delay.
    sensor, amplifier : Sensor, Amplifier, optional
        Carried into the scenario (the linear analysis leaves converters, noise
        and limits out: they are not linear elements).
    uncertainty : float
        Relative spread of the corners (0.2: each field at +-20 %).
    ms_max : float
        The rule's bound on the worst corner's peak sensitivity.
    baselines : bool
        Also tune the baselines (pi, pi-notch, feedforward-pi) by their own rule
        (:func:`piezoloop.baselines.tune`) and report each one's gain margin,
        phase margin and Ms on the stage (:func:`baseline_tunings`).

    Returns
    -------
    Tuning

    Raises
    ------
    PiezoloopError
        No p in the search range meets the bound, or a stage the law cannot use.
    """
    from .digital import _check_sampling, _creep, _modes, corner_plants

    model, modes, creep = _stage_parts(stage)
    Ts, d = _check_sampling(sample_time, delay_samples)
    modes, creep = _modes(modes), _creep(creep)
    uncertainty = real("uncertainty", uncertainty, minimum=0.0)
    if not uncertainty < 1.0:
        raise PiezoloopError(f"uncertainty must be below 1 (a fraction), got {uncertainty}")
    ms_max = real("ms_max", ms_max, minimum=1.0, strict=True)
    corners = corner_plants(model, uncertainty) if uncertainty > 0 else [model]
    search = []
    order = list(range(len(corners)))

    def ms(p, plants):
        value = worst_peak_sensitivity(model, gains_for(p), Ts, d, modes, creep, plants)
        search.append({"p": float(p), "plants": "nominal", "passed": bool(value <= ms_max),
                       "loops": 1})
        return value

    corner_ms = {}      # (p, corner) -> Ms: the passing p's corners are reported below

    def corner_loop(p, i):
        if (p, i) not in corner_ms:
            corner_ms[p, i] = worst_peak_sensitivity(model, gains_for(p), Ts, d, modes, creep,
                                                     [corners[i]])
        return corner_ms[p, i]

    def corners_pass(p):
        # the corner that failed last goes first: a failing p usually stops at one loop
        for n, i in enumerate(order):
            if corner_loop(p, i) > ms_max:
                order.insert(0, order.pop(n))
                search.append({"p": float(p), "plants": "corners", "passed": False,
                               "loops": n + 1})
                return False
        search.append({"p": float(p), "plants": "corners", "passed": True,
                       "loops": len(corners)})
        return True

    # (1) bracket on the nominal loop, upwards: the first p that passes and the first
    #     after it that fails (a p the nominal loop fails, every corner set fails too)
    grid = np.geomspace(*P_RANGE, 13)
    lo = hi = None
    for p in grid:
        ok = ms(p, [model]) <= ms_max
        if ok:
            lo = p
        elif lo is not None:
            hi = p
            break
    if lo is None:
        raise PiezoloopError(f"no p in {P_RANGE[0]:g}-{P_RANGE[1]:g} 1/s gives the nominal loop "
                             f"Ms <= {ms_max:g} at Ts = {Ts:g} s")
    hi = hi or lo * (grid[1] / grid[0])
    # (2) downwards on the grid until every corner passes
    while not corners_pass(lo):
        hi, lo = lo, lo / (grid[1] / grid[0])
        if lo < P_RANGE[0]:
            raise PiezoloopError(f"no p in the search range keeps Ms <= {ms_max:g} over the "
                                 f"+-{100 * uncertainty:g} % corners at Ts = {Ts:g} s")
    # (3) bisect ln p between the passing lo and the failing hi
    for _ in range(BISECTIONS):
        mid = math.sqrt(lo * hi)
        if corners_pass(mid):
            lo = mid
        else:
            hi = mid
    gains = gains_for(lo)
    from . import analysis

    nominal = analysis.loop(model, gains, Ts, d, modes, creep=creep).summary()
    worst = max(corner_loop(lo, i) for i in range(len(corners)))
    margins = dict(nominal, worst_corner_peak_sensitivity=worst,
                   ms_max=ms_max, uncertainty=uncertainty, corners=len(corners))
    base = baseline_tunings(model, Ts, d, modes, creep) if baselines else {}
    return Tuning(gains=gains, p=float(lo), margins=margins, search=tuple(search),
                  baselines=base, model=model, modes=modes, creep=creep, sample_time=Ts,
                  delay_samples=d, sensor=sensor, amplifier=amplifier)
