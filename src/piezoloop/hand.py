"""Three piezoelectric fingers closing on an object: approach, contact, grasp force, release.

The paper's setting (Flores & Rakotondrabe 2021, Section I, Fig. 1(b)): a
robotic hand whose three fingers are piezoelectric actuators, each a
Hammerstein stage (1). Here each finger is its own stage, placed at 120°
around an object at the centre with its own gap to the object's surface;
only the fingers' positions are measured. Per finger the corrected law
(``docs/corrected-law.md``) approaches in position control, the observer's
residual detects the contact, and the grasp force is regulated through the
position reference, estimated from position data only. The model, the
estimators and the measured numbers are in ``docs/hand.md``. With
``condition="realistic"`` (or ``sample_time=...``) every finger runs on the
sampled-data blocks of :mod:`piezoloop.digital` instead (digital plant with
creep and modes, ADC, DAC and amplifier, the digital corrected law):
``docs/hand.md`` section 6.

Units: µm, V, s, and mN for forces (so stiffness in mN/µm, damping in
mN s/µm, compliance in µm/mN, mass in mN s²/µm = 1e3 kg).
"""

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from . import _hand_kernels as HK
from .integrate import DORMAND_PRINCE
from .params import TABLE_I, Gains, PiezoloopError, PlantParams, load_params
from .params import InitialConditions, _finite, integer, validate_plant
from . import digital as DG
from .digital import Sensor
from .sampled import make_sampled_scenario
from .guard import call_interruptibly, check_memory, usable_cores

K_OB_DEFAULT = 1.0 / 3.738
"""Object stiffness, mN/µm (the force-control work's 3.738 µm/mN compliance)."""
C_OB_DEFAULT = 1e-3
"""Object damping, mN s/µm. The issue's 1 mN s/µm reads as 1 mN s/mm (docs/hand.md 1.2)."""
S_A_DEFAULT = 1.3
"""Actuator compliance s_a, µm/mN."""
GAPS_DEFAULT = (20.0, 30.0, 40.0)
"""Initial gap of each finger to the object's surface, µm."""
FINGER_SPREAD = (0.9, 1.0, 1.1)
"""Default fingers: Table I set 1 with every parameter scaled by these factors."""
ANGLES_DEG = (90.0, 210.0, 330.0)
"""Finger directions (from the centre), degrees."""
GRASP_BAND = 0.02
"""Force band of the settling time, relative to F_d."""

CONDITIONS = {"realistic": DG.REALISTIC}
"""Named digital conditions of :func:`grasp` (``piezoloop.digital.REALISTIC``)."""

OBJECT_SUBSTEPS = 2
"""RK4 substeps of the object and the indentations per sample (digital loop)."""

ESTIMATORS = {"stiffness": HK.EST_STIFFNESS, "observer": HK.EST_OBSERVER, "both": HK.EST_BOTH}


def default_fingers(set=1, factors=FINGER_SPREAD):
    """Three stages: Table I ``set`` with every parameter (tau too) scaled per finger."""
    base = TABLE_I[set].to_array()
    return tuple(PlantParams(*(base * f)) for f in factors)


@dataclass(frozen=True)
class HandResult:
    """A recorded grasp (µm, V, s, mN) and its metrics.

    Attributes
    ----------
    t : ndarray (n,)
        Time, s.
    y, y_d, u : ndarray (n, 3)
        Measured tip position and its reference (µm), voltage (V), per finger.
    force, force_hat : ndarray (n, 3)
        True contact force and the controller's estimate from position (mN).
    force_cmd : ndarray (n, 3)
        Force the controller asks for while in contact (mN).
    residual : ndarray (n, 3)
        Contact residual ``x_hat - y`` (µm).
    mode : ndarray (n, 3)
        0 approach, 1 contact (force regulation), 2 retract.
    object_xy : ndarray (n, 2)
        Object position, µm.
    contact_statistic : ndarray (n, 3)
        The deficit fit's statistic (innovation over its standard deviation)
        during the approach; frozen after the contact (docs/hand.md 3.2).
    contact_excess : ndarray (n, 3)
        The free-motion deficit's excess over the largest one a model error
        within ``model_spread`` can give, in sigmas of the reading (E2); frozen
        after the contact.
    contact_cusum : ndarray (n, 3)
        Its one-sided cumulative sum (E3), sigmas: a contact above
        ``_hand_kernels.EXCESS_LIMIT``; frozen after the contact.
    metrics : dict
        See :func:`grasp_metrics`.
    settings : dict
        The inputs of the run, as plain numbers.
    """

    t: np.ndarray
    y: np.ndarray
    y_d: np.ndarray
    u: np.ndarray
    force: np.ndarray
    force_hat: np.ndarray
    force_cmd: np.ndarray
    residual: np.ndarray
    mode: np.ndarray
    object_xy: np.ndarray
    contact_statistic: np.ndarray
    contact_excess: np.ndarray
    contact_cusum: np.ndarray
    metrics: dict = field(repr=False)
    settings: dict = field(repr=False)
    diverged: bool = False

    def columns(self):
        """Named columns with units, as written to CSV / npz."""
        cols = {"t_s": self.t}
        for i in range(3):
            cols[f"y{i}_um"] = self.y[:, i]
            cols[f"y_d{i}_um"] = self.y_d[:, i]
            cols[f"u{i}_V"] = self.u[:, i]
            cols[f"F{i}_mN"] = self.force[:, i]
            cols[f"F_hat{i}_mN"] = self.force_hat[:, i]
        cols["object_x_um"] = self.object_xy[:, 0]
        cols["object_y_um"] = self.object_xy[:, 1]
        return cols


CENTERING_GAIN_GRASP = 200.0
"""Default centring rate (1/s) with ``force_regulation="grasp"``."""
SIGMA_FLOOR_UM = 2e-3
"""Smallest noise (µm RMS) the deficit fit's statistic is normalised by (noise-free runs
still carry the fit's own second-order misfit)."""
PUSH_EDGE_S = 1e-3
"""Rise and fall time of a step push, s."""
MODEL_SPREAD_IDENTIFIED = 0.05
"""Default ``model_spread`` where the models are identified (the fingers' own, or a
:class:`HandCalibration`): "each within a few per cent" (issue 21)."""
MODEL_SPREAD_GIVEN = 0.2
"""Default ``model_spread`` for models given as stages, files or "nominal": the issue's
+-20 %."""


def _is_signal(value):
    return hasattr(value, "kernel_pack") and hasattr(value, "evaluate")


def _describe(value):
    return repr(value) if _is_signal(value) else float(value)


def _force_profile(force_mN, t_end):
    """(pack, F at the end of the ramp's reference, smallest and largest set-point), mN."""
    from .signals import Constant
    if _is_signal(force_mN):
        t_end_ = _positive("t_end", t_end)
        tt = np.linspace(0.0, t_end_, 2001)
        v = np.asarray(force_mN.evaluate(tt)[0], dtype=float)
        if not np.isfinite(v).all() or v.min() <= 0.0:
            raise PiezoloopError("force_mN: a force profile must stay > 0 mN over the run, "
                                 f"got a minimum of {v.min():g} mN")
        return (np.asarray(force_mN.kernel_pack(), dtype=float), float(v.max()),
                float(v.min()), float(v.max()))
    F_d = _positive("force_mN", force_mN)
    return Constant(F_d).kernel_pack(), F_d, F_d, F_d


def _push_signal(push_mN, start, duration):
    """The push's signal pack, mN."""
    from .signals import Constant, Steps
    if _is_signal(push_mN):
        return np.asarray(push_mN.kernel_pack(), dtype=float)
    P = _finite("push_mN", push_mN)
    if P == 0.0:
        return Constant(0.0).kernel_pack()
    start = _positive("push_start_s", start, allow_zero=True)
    duration = _positive("push_duration_s", duration)
    if duration < PUSH_EDGE_S:
        raise PiezoloopError(f"push_duration_s must be at least {PUSH_EDGE_S:g} s")
    return Steps(times=(start, start + duration), levels=(P, 0.0),
                 rise_time=PUSH_EDGE_S).kernel_pack()


def _positive(name, value, allow_zero=False):
    value = _finite(name, value)
    if value < 0.0 or (value == 0.0 and not allow_zero):
        raise PiezoloopError(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {value}")
    return value


def _resolve_fingers(fingers):
    if fingers is None:
        return default_fingers()
    if isinstance(fingers, (str, os.PathLike, PlantParams)) or not hasattr(fingers, "__len__"):
        raise PiezoloopError("fingers must be a sequence of three stages (PlantParams, "
                             "TOML parameter files or Table I set numbers)")
    if len(fingers) != 3:
        raise PiezoloopError(f"fingers must list three stages, got {len(fingers)}")
    out = []
    for f in fingers:
        if isinstance(f, PlantParams):
            out.append(validate_plant(f))
        elif isinstance(f, (str, os.PathLike)):
            out.append(load_params(f))
        elif isinstance(f, int) and not isinstance(f, bool) and f in TABLE_I:
            out.append(TABLE_I[f])
        else:
            raise PiezoloopError(f"a finger must be a PlantParams, a parameter file or a "
                                 f"Table I set number, got {f!r}")
    return tuple(out)


def grasp(object_stiffness_mN_per_um=K_OB_DEFAULT, object_damping=C_OB_DEFAULT,
          gaps_um=GAPS_DEFAULT, fingers=None, force_mN=5.0, *, models=None,
          actuator_compliance_um_per_mN=S_A_DEFAULT, assumed_compliance_um_per_mN=None,
          assumed_stiffness_mN_per_um=K_OB_DEFAULT,
          object_mass=0.0, support_damping=1e-3, friction_mN=0.0,
          approach_speed_um_per_s=500.0, touch_force_mN=0.0, ramp_s=0.1, release_s=1.5,
          t_end=2.0, dt=None, record_every=1, estimator="observer", force_gain=60.0,
          omega_approach=300.0, omega_force=600.0, threshold_um=None, debounce=2, baseline_s=2e-3,
          calibrate=True, centering_gain=None, sampled=False, delay_samples=None,
          adc_step_um=0.0, adapt_stiffness=False, normalise_force_gain=True,
          noise_um=None, seed=0, gains=None, reference=None, settle_window_s=0.2,
          condition=None, sample_time=None, sensor=None, amplifier=None, modes=None,
          creep=None, model_creep=True, push_mN=0.0, push_direction_deg=0.0,
          push_start_s=0.8, push_duration_s=0.2, detection_sigmas=6.0,
          force_regulation="finger", model_spread=None):
    """Close three fingers on an object, hold a grasp force, release.

    Parameters
    ----------
    object_stiffness_mN_per_um : float
        k_ob, mN/µm (default 1/3.738).
    object_damping : float
        c_ob, mN s/µm (default 1e-3; 0 gives the purely elastic contact (H3')).
    gaps_um : sequence of 3 floats
        Initial gap of each finger to the object's surface, µm (>= 0).
    fingers : sequence of 3 stages, optional
        ``PlantParams``, TOML files or Table I set numbers; default set 1
        scaled by 0.9, 1.0, 1.1 (every parameter).
    force_mN : float or signal
        Grasp force F_d per finger, mN: a number, or a signal of
        :mod:`piezoloop.signals` (``Steps``, ``Sampled``, ...; value in mN
        against the run's time in s), the set-point tracked after contact (its
        rate fed forward through ``assumed_stiffness_mN_per_um``).
    models : sequence of 3 PlantParams, "nominal" or HandCalibration, optional
        What each finger's observer and law believe; default the finger itself
        (identified fingers); "nominal" gives every finger Table I set 1; a
        :class:`HandCalibration` (from :func:`calibrate`) gives its models and,
        unless ``assumed_compliance_um_per_mN`` is given, its compliance.
    actuator_compliance_um_per_mN : float
        s_a, µm/mN: the true compliance of every finger's actuator.
    assumed_compliance_um_per_mN : float, optional
        s_a_hat, µm/mN: what the force estimate and the contact point assume
        (default: the true one). From :func:`calibrate` on a real hand; the
        force is known only to the accuracy of s_a_hat (docs/hand.md 2.1).
    assumed_stiffness_mN_per_um : float
        The controller's k_hat, mN/µm: sets the force loop's gain and, with
        ``estimator="stiffness"``, the force estimate. Not retuned when the
        true object stiffness changes.
    object_mass : float
        mN s²/µm (1 mN s²/µm = 1000 kg); 0 (default) is the quasi-static limit.
    support_damping : float
        c_s, viscous drag of the support on the object, mN s/µm.
    friction_mN : float
        F_c, net force below which the object does not slide, mN.
    approach_speed_um_per_s : float or sequence of 3
        Approach speed v_a, µm/s.
    touch_force_mN : float
        Force held by a finger in contact until all three touch, mN.
    ramp_s : float
        Duration of the quintic force ramps (grasp and release), s.
    release_s : float
        Start of the release, s.
    t_end, dt : float
        Horizon and fixed Dormand-Prince step, s (events at every step; default
        dt 1e-4). On the digital loop the step is ``sample_time``.
    record_every : int
        Record one step in this many.
    estimator : {"observer", "stiffness", "both"}
        Force estimate from position (docs/hand.md 2).
    force_gain : float
        K_F of the force integrator, 1/s.
    omega_approach, omega_force : float
        Bandwidths of the reference generator, 1/s.
    threshold_um : float, optional
        Contact residual threshold, µm; default max(0.02, 6 noise_um).
    debounce : int
        Samples above the threshold before a contact is declared.
    baseline_s : float
        Time constant of the residual's free-motion baseline (level and trend), s.
    calibrate : bool or "fit"
        True: scale the free-motion model's increments after contact by the
        ratio of measured to modelled elongation over the free approach
        (estimator ``observer``; needs an approach longer than 1 µm). "fit":
        correct the free-motion model by the deficit fitted on the approach
        (the contact detector's least squares on the model-error directions,
        docs/hand.md 3.2), which absorbs errors of every parameter, not only
        the gain. False: the model as it is.
    centering_gain : float, optional
        Rate of the centring loop (1/s) that translates the grip against the
        object's displacement estimated from the fingers' positions; 0 is off.
        Default 60 with ``force_regulation="finger"``, 200 with "grasp" (no
        force loop then fights it, docs/hand.md 3.6).
    sampled : bool
        Sampled-data controller at 1/dt (10 kHz by default): every controller
        state sees the sample y_k held over the step and the stage the rate
        u_dot_k held (u ramps between samples). False: continuous-time law.
    delay_samples : int, optional
        With ``sampled``: 0 (default) or 1 sample of computation delay. On the
        digital loop (``sample_time``): samples between command and
        application (default 1).
    adc_step_um : float
        With ``sampled``: quantisation step of the position converter, µm
        (0 = none).
    adapt_stiffness : bool
        Scale the force loop by the stiffness the finger feels,
        F_hat / (y - g_hat), instead of ``assumed_stiffness_mN_per_um``
        (estimator ``observer``).
    normalise_force_gain : bool
        Divide the force loop's gain by the grasp's own stiffness estimate,
        ``Delta sum F_hat / Delta sum y`` from all fingers touching to the end of
        the force ramp, clipped to ``[k_hat / 5, k_hat]``, instead of
        ``assumed_stiffness_mN_per_um`` from then on: an object softer than
        assumed then holds the loop's rate near ``force_gain`` (docs/hand.md 3.3).
        False: ``k_hat`` throughout (rate ``force_gain k_ob / k_hat``).
    noise_um : float, optional
        RMS position sensor noise, µm (a new sample every step; default 5 nm).
        On the digital loop the sensor's ``noise_um`` instead.
    seed : int
        Seed of the noise (``default_rng(seed)``, three sequences), in every
        mode; a ``sensor``'s own ``seed`` is not used.
    gains : Gains, optional
        Corrected-law gains (``kappa_1``, ``theta``, ``kappa_I``, ``lambda_``, ``b_min``).
    reference : Reference, optional
        Track this sine in position control with every finger instead of
        grasping (no contact logic): the single-finger law, for comparisons.
        Continuous hand only (not with ``sample_time`` or ``condition``).
    settle_window_s : float
        ``force_error_pct`` is scored from this long after the ramp's end to
        the release.
    condition : {"realistic"}, optional
        Shortcut for the digital loop on ``piezoloop.digital.REALISTIC`` (10 kHz,
        one sample of delay, its sensor, amplifier, modes and creep); any of
        ``sample_time``, ``delay_samples``, ``sensor``, ``amplifier``,
        ``modes``, ``creep`` given explicitly overrides its entry.
    sample_time : float, optional
        Ts, s: run every finger on the sampled-data loop of
        ``piezoloop.digital`` (digital corrected law with its observer driven by
        the applied voltage; ZOH stage with creep and modes; ADC; DAC and
        amplifier) instead of the continuous-time law (docs/hand.md 6).
    sensor : piezoloop.Sensor, optional
        Digital loop: noise level (µm RMS), ADC bits and range. No
        ``bandwidth_hz`` (the filter would act on the free elongation).
    amplifier : piezoloop.Amplifier, optional
        Digital loop: limits, slew, DAC (ideal if omitted).
    modes, creep : sequences, optional
        Digital loop: structural modes ``(f_hz, zeta)`` and creep branches
        ``(gain, time_constant_s)`` of every finger's stage
        (``piezoloop.digital.linear_plant``).
    model_creep : bool
        Digital loop: the free-motion model of the force estimate includes the
        stage's creep (identified with the finger); False: (1a)-(1b) only.
    push_mN : float or signal
        External force on the object in the plane, mN: a number is a step of
        that size from ``push_start_s`` for ``push_duration_s`` (1 ms quintic
        edges); a signal is used as it is (value in mN against time in s).
    push_direction_deg : float
        Direction of the push, degrees from the x axis.
    push_start_s, push_duration_s : float
        Start and length of a step push, s.
    force_regulation : {"finger", "grasp"}
        "finger": each finger's press integrates its own force error. "grasp":
        once all three hold, every press integrates the error of the mean of the
        three estimates (the grasp's squeeze force), leaving the differences
        between the fingers to the centring loop, which then holds the object
        against a push (docs/hand.md 3.6).
    detection_sigmas : float
        Threshold of the deficit fit's statistic (innovation over its standard
        deviation) that a contact must also pass (docs/hand.md 3.2).
    model_spread : float, optional
        The stated relative error of every model parameter (the true ``d_p``,
        ``A_bw``, ``B_bw``, ``G_bw``, ``tau`` within ``model * [1 - s, 1 + s]``), in
        [0, 1): a free-motion deficit beyond the largest one such an error can
        give at the current voltage confirms a contact, at once where the
        excess is large (a finger that touches at rest, docs/hand.md 3.2,
        (E1)-(E3)). Default
        ``MODEL_SPREAD_IDENTIFIED`` (0.05) where the models are the fingers'
        own or a :class:`HandCalibration`, ``MODEL_SPREAD_GIVEN`` (0.2, the
        issue's spread) for models given as stages, files or "nominal". A spread
        stated below the true error can confirm a false contact.

    Returns
    -------
    HandResult
    """
    digital_opts = dict(sample_time=sample_time, delay_samples=delay_samples, sensor=sensor,
                        amplifier=amplifier, modes=modes, creep=creep)
    if condition is not None:
        if condition not in CONDITIONS:
            raise PiezoloopError(f"condition must be one of {', '.join(CONDITIONS)}, "
                                 f"got {condition!r}")
        digital_opts = {k: (CONDITIONS[condition][k] if v is None else v)
                        for k, v in digital_opts.items()}
    digital = digital_opts["sample_time"] is not None
    if not digital:
        extra = sorted(k for k in ("sensor", "amplifier", "modes", "creep")
                       if digital_opts[k] is not None)
        if extra:
            raise PiezoloopError(f"{', '.join(extra)} need the digital loop: give sample_time "
                                 "or condition='realistic'")
    elif sampled:
        raise PiezoloopError("sampled=True is the hand's own sampled loop; the digital loop "
                             "(sample_time, condition) replaces it: give one of them")
    elif reference is not None:
        # the digital kernel has no tracking: it ran the approach with the detector off
        raise PiezoloopError("reference (tracking) runs on the continuous hand only: leave "
                             "out sample_time and condition")
    if digital:
        if noise_um is not None:
            raise PiezoloopError("noise_um is the sensor's on the digital loop: "
                                 "give sensor=Sensor(noise_um=...)")
        if adc_step_um:
            raise PiezoloopError("adc_step_um is the sensor's on the digital loop: "
                                 "give sensor=Sensor(bits=..., range_um=...)")
        if dt is not None and dt != digital_opts["sample_time"]:
            raise PiezoloopError(f"on the digital loop the step is the sample time: leave dt "
                                 f"out (got dt = {dt}, sample_time = "
                                 f"{digital_opts['sample_time']})")
        dt = digital_opts["sample_time"]
        delay_samples = 0
    else:
        noise_um = 0.005 if noise_um is None else noise_um
        dt = 1e-4 if dt is None else dt
        delay_samples = 0 if delay_samples is None else delay_samples
    k_ob = _positive("object_stiffness_mN_per_um", object_stiffness_mN_per_um)
    c_ob = _positive("object_damping", object_damping, allow_zero=True)
    s_a = _positive("actuator_compliance_um_per_mN", actuator_compliance_um_per_mN)
    s_a_hat = (s_a if assumed_compliance_um_per_mN is None
               else _positive("assumed_compliance_um_per_mN", assumed_compliance_um_per_mN))
    k_hat = _positive("assumed_stiffness_mN_per_um", assumed_stiffness_mN_per_um)
    fsig, F_d, F_lo, F_hi = _force_profile(force_mN, t_end)
    psig = _push_signal(push_mN, push_start_s, push_duration_s)
    push_dir = math.radians(_finite("push_direction_deg", push_direction_deg))
    detection_sigmas = _positive("detection_sigmas", detection_sigmas)
    if model_spread is None:
        model_spread = (MODEL_SPREAD_IDENTIFIED if models is None
                        or isinstance(models, HandCalibration) else MODEL_SPREAD_GIVEN)
    model_spread = _positive("model_spread", model_spread, allow_zero=True)
    if model_spread >= 1.0:
        raise PiezoloopError(f"model_spread must be in [0, 1), got {model_spread}")
    if force_regulation not in ("finger", "grasp"):
        raise PiezoloopError(f"force_regulation must be 'finger' or 'grasp', "
                             f"got {force_regulation!r}")
    for name, flag in (("normalise_force_gain", normalise_force_gain),
                       ("adapt_stiffness", adapt_stiffness)):
        if not isinstance(flag, (bool, np.bool_)):
            raise PiezoloopError(f"{name} must be true or false, got {flag!r}")
    if calibrate not in (True, False, "fit"):
        raise PiezoloopError(f"calibrate must be True, False or 'fit', got {calibrate!r}")
    mass = _positive("object_mass", object_mass, allow_zero=True)
    c_s = _positive("support_damping", support_damping, allow_zero=mass > 0)
    F_c = _positive("friction_mN", friction_mN, allow_zero=True)
    F_t = _positive("touch_force_mN", touch_force_mN, allow_zero=True)
    ramp_s = _positive("ramp_s", ramp_s)
    release_s = _positive("release_s", release_s)
    t_end = _positive("t_end", t_end)
    dt = _positive("dt", dt)
    noise_um = _positive("noise_um", noise_um, allow_zero=True) if not digital else None
    force_gain = _positive("force_gain", force_gain, allow_zero=True)
    if centering_gain is None:
        centering_gain = CENTERING_GAIN_GRASP if force_regulation == "grasp" else 60.0
    centering_gain = _positive("centering_gain", centering_gain, allow_zero=True)
    adc_step_um = _positive("adc_step_um", adc_step_um, allow_zero=True)
    if delay_samples not in (0, 1):
        raise PiezoloopError(f"delay_samples must be 0 or 1, got {delay_samples!r}")
    if (adc_step_um > 0.0 or delay_samples) and not sampled:
        raise PiezoloopError("adc_step_um and delay_samples need sampled=True")
    omega_approach = _positive("omega_approach", omega_approach)
    omega_force = _positive("omega_force", omega_force)
    baseline_s = _positive("baseline_s", baseline_s)
    settle_window_s = _positive("settle_window_s", settle_window_s, allow_zero=True)
    if isinstance(debounce, bool) or not isinstance(debounce, (int, np.integer)) or debounce < 1:
        raise PiezoloopError(f"debounce must be an integer >= 1, got {debounce!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise PiezoloopError(f"seed must be an integer >= 0, got {seed!r}")
    if not isinstance(estimator, str) or estimator not in ESTIMATORS:
        raise PiezoloopError(f"estimator must be one of {', '.join(ESTIMATORS)}, "
                             f"got {estimator!r}")
    if not digital:
        sigma_fit = noise_um
    if digital:
        sens = digital_opts["sensor"] or Sensor()
        if not isinstance(sens, Sensor):
            raise PiezoloopError(f"sensor must be a piezoloop.Sensor, got {sens!r}")
        if sens.bandwidth_hz is not None:
            raise PiezoloopError("a sensor bandwidth is not modelled in the hand (it would "
                                 "filter the free elongation, not the tip)")
        # the residual's noise is the reading's: white noise and the ADC's step
        noise_um = math.sqrt(sens.noise_um ** 2 + sens.quantum_um ** 2 / 12.0)
        sigma_fit = noise_um
    threshold = (max(0.02, 6.0 * noise_um) if threshold_um is None
                 else _positive("threshold_um", threshold_um))
    try:
        gaps = [float(g) for g in gaps_um]
    except (TypeError, ValueError):
        raise PiezoloopError(f"gaps_um must be three numbers, got {gaps_um!r}") from None
    if len(gaps) != 3:
        raise PiezoloopError(f"gaps_um must be three numbers, got {len(gaps)}")
    for g in gaps:
        _positive("a gap (gaps_um)", g, allow_zero=True)
    v_a = (list(approach_speed_um_per_s) if hasattr(approach_speed_um_per_s, "__len__")
           else [approach_speed_um_per_s] * 3)
    if len(v_a) != 3:
        raise PiezoloopError("approach_speed_um_per_s must be a number or three numbers")
    v_a = [_positive("approach_speed_um_per_s", v) for v in v_a]
    n_steps = int(round(t_end / dt))
    if abs(n_steps * dt - t_end) > 1e-9 * t_end:
        raise PiezoloopError(f"t_end = {t_end} is not a whole number of steps dt = {dt}")
    if n_steps > 5e7:
        raise PiezoloopError(f"t_end/dt = {n_steps} steps is too many (limit 5e7)")
    record_every = integer("record_every", record_every, minimum=1)   # 1.7 is no count
    # explicit steps must resolve the contact and the object (docs/hand.md 1.5)
    lam = 1.0 / s_a + k_ob
    if c_ob > 0.0 and lam / c_ob * dt > 1.0:
        raise PiezoloopError(f"object_damping = {c_ob:g} mN s/µm relaxes in "
                             f"{c_ob / lam:.3g} s, faster than dt = {dt:g} s resolves; "
                             "use 0 (purely elastic contact) or a smaller dt")
    if mass == 0.0 and 1.5 * lam / c_s * dt > 1.0:
        raise PiezoloopError(f"support_damping = {c_s:g} mN s/µm moves the massless object "
                             f"faster than dt = {dt:g} s resolves; raise it or lower dt")
    if mass > 0.0 and (math.sqrt(1.5 * lam / mass) * dt > 0.5 or c_s / mass * dt > 1.0):
        raise PiezoloopError(f"object_mass = {mass:g} mN s²/µm vibrates faster than dt = "
                             f"{dt:g} s resolves; use 0 (quasi-static) or a smaller dt")
    stages = _resolve_fingers(fingers)
    if isinstance(models, HandCalibration):
        if assumed_compliance_um_per_mN is None:
            s_a_hat = models.compliance_um_per_mN
        models = list(models.models)
    if models is None:
        model_stages = stages
    elif isinstance(models, str) and models == "nominal":
        model_stages = (TABLE_I[1],) * 3
    else:
        model_stages = _resolve_fingers(models)
    g = gains or (DG.DIGITAL_GAINS if digital else Gains())
    # the kernels' records (docs/hand.md "The kernels' records"), derived constants formed once
    rho = math.exp(-dt / baseline_s)    # the residual's baseline: Holt's double pole
    hand = HK.Hand(
        fingers=tuple(HK.Finger.make(st, md, g.theta, gaps[i], ANGLES_DEG[i], v_a[i])
                      for i, (st, md) in enumerate(zip(stages, model_stages))),
        gains=HK.HandGains.make(g),
        obj=HK.HandObject.make(k_ob, c_ob, s_a, mass, c_s, F_c),
        est=HK.Estimator.make(ESTIMATORS[estimator], calibrate == "fit" and estimator == "observer",
                              k_hat, s_a_hat, 1.0 if calibrate is True else math.inf,
                              bool(adapt_stiffness), bool(normalise_force_gain)),
        force=HK.ForceLoop.make(F_t, ramp_s, release_s, omega_approach, omega_force, force_gain,
                                force_regulation == "grasp", centering_gain, 0.2 * F_lo),
        det=HK.Detection.make(threshold, debounce, 1.0 - rho * rho, (1.0 - rho) ** 2,
                              max(sigma_fit, SIGMA_FLOOR_UM), detection_sigmas, model_spread),
        samp=HK.Sampling(int(bool(sampled)), int(delay_samples), float(adc_step_um)),
        track=HK.Tracking.make(reference),
        push_ex=math.cos(push_dir), push_ey=math.sin(push_dir))
    # (memory) the noise sequence and the record, refused before anything is allocated
    rows = n_steps + 1 if digital else n_steps // record_every + 1
    check_memory(8 * (3 * (n_steps + 1) + rows * (1 + HK.N_Z + 3 * HK.N_O)),
                 f"a grasp of {n_steps + 1:,} steps recording {rows:,} rows",
                 "shorten t_end, or record less often (record_every)")
    rng = np.random.default_rng(seed)
    if digital:
        noise = (rng.standard_normal((n_steps + 1, 3)) * sens.noise_um if sens.noise_um > 0.0
                 else np.zeros((n_steps + 1, 3)))
    else:
        noise = (rng.standard_normal((n_steps + 1, 3)) * noise_um if noise_um > 0.0
                 else np.zeros((n_steps + 1, 3)))
    settings = dict(object_stiffness_mN_per_um=k_ob, object_damping=c_ob, gaps_um=gaps,
                    force_mN=F_d, force_peak_mN=F_hi, force_min_mN=F_lo, force_profile=fsig[0] != 0 or
                    fsig[2] != 0, push_mN=_describe(push_mN),
                    push_direction_deg=float(push_direction_deg),
                    detection_sigmas=detection_sigmas, force_regulation=force_regulation,
                    model_spread=model_spread,
                    actuator_compliance_um_per_mN=s_a,
                    assumed_compliance_um_per_mN=s_a_hat,
                    assumed_stiffness_mN_per_um=k_hat, object_mass=mass,
                    support_damping=c_s, friction_mN=F_c, approach_speed_um_per_s=v_a,
                    touch_force_mN=F_t, ramp_s=ramp_s, release_s=release_s, t_end=t_end,
                    dt=dt, estimator=estimator, force_gain=force_gain,
                    threshold_um=threshold, debounce=int(debounce), baseline_s=baseline_s, calibrate=calibrate,
                    centering_gain=centering_gain, sampled=bool(sampled),
                    delay_samples=int(delay_samples), adc_step_um=adc_step_um,
                    adapt_stiffness=bool(adapt_stiffness),
                    normalise_force_gain=bool(normalise_force_gain), noise_um=noise_um,
                    seed=seed, settle_window_s=settle_window_s,
                    fingers=[st._asdict() for st in stages],
                    models=[md._asdict() for md in model_stages])
    sigs = (fsig, psig)
    if not digital:
        return _run(hand, noise, n_steps, dt, record_every, settings, sigs)
    if record_every != 1:
        raise PiezoloopError("the digital loop records every sample: leave record_every out")
    jobs = [make_sampled_scenario(params=st, model=md, gains=g, warn=False,
                                     **{**digital_opts, "sensor": sens,
                                        "delay_samples": (1 if digital_opts["delay_samples"]
                                                          is None
                                                          else digital_opts["delay_samples"]),
                                        "modes": digital_opts["modes"] or (),
                                        "creep": digital_opts["creep"] or ()})
            for st, md in zip(stages, model_stages)]
    sc0 = jobs[0]
    _check_reach(F_hi, gaps, model_stages, k_hat, s_a_hat, sens, sc0.amplifier, noise_um)
    settings.update(sample_time=sc0.sample_time, delay_samples=sc0.delay_samples,
                    condition=condition, sensor=dict(noise_um=sens.noise_um, bits=sens.bits,
                                                     range_um=sens.range_um),
                    amplifier=dict(u_min=sc0.amplifier.u_min, u_max=sc0.amplifier.u_max,
                                   slew_V_per_ms=sc0.amplifier.slew_V_per_ms,
                                   bits=sc0.amplifier.bits,
                                   bandwidth_hz=sc0.amplifier.bandwidth_hz),
                    modes=[list(m) for m in sc0.modes], creep=[list(c) for c in sc0.creep],
                    noise_um=sens.noise_um, gains=g._asdict(), model_creep=bool(model_creep))
    return _run_digital(hand, noise, n_steps, jobs, settings, sigs)


def static_elongation(stage, u):
    """Free elongation (µm) of ``stage`` held at ``u`` (V) after a monotone rise from rest.

    On a rising branch from ``h = 0``, (1a) reads ``dh/du = A_bw - (B_bw + G_bw) h``,
    so ``h(u) = A_bw / beta (1 - exp(-beta u))`` with ``beta = B_bw + G_bw``, and
    (1b) settles to ``x = d_p u - h(u)``.
    """
    beta = stage.B_bw + stage.G_bw
    h = stage.A_bw * u if abs(beta) < 1e-12 else stage.A_bw / beta * -math.expm1(-beta * u)
    return stage.d_p * u - h


def approach_blind_spread(stage, u_contact, u_hold, n_samples, noise_um=0.005,
                          spread=0.2, sigmas=3.0):
    """How far two rising branches the approach cannot tell apart differ at the hold.

    Over the approach, ``n_samples`` readings of noise ``noise_um`` (µm RMS) on
    ``u`` in ``[0, u_contact]`` (V) see the free elongation
    ``x(u) = d_p u - A_bw / beta (1 - exp(-beta u))`` (:func:`static_elongation`);
    a model whose branch departs from ``stage``'s by an RMS misfit ``m`` is
    rejected only when ``n m^2 / noise^2 > sigmas^2`` (the chi-square of the
    misfit). Within ``stage * [1 - spread, 1 + spread]`` (``d_p``, ``A_bw``,
    ``beta``), this returns the largest ``|x'(u_hold) - x(u_hold)|`` (µm) of a
    branch that is not rejected, and its factors on ``(d_p, A_bw, beta)``: an
    error of the free elongation at the hold that no estimator from the
    approach's positions can exclude (docs/hand.md 8.1). ``tau`` is left out (it
    vanishes at the hold) and so is every dynamic effect: a lower bound.

    SLSQP from scipy (a smooth objective, one smooth constraint, a box).
    """
    from scipy.optimize import minimize
    beta0 = stage.B_bw + stage.G_bw
    th0 = np.array([stage.d_p, stage.A_bw, beta0])
    ua = np.linspace(0.0, float(u_contact), int(n_samples))

    def branch(u, f):
        d_p, A_bw, beta = th0 * f
        return d_p * u - A_bw / beta * -np.expm1(-beta * u)

    xa0 = branch(ua, np.ones(3))
    x_h0 = branch(float(u_hold), np.ones(3))
    m_max = sigmas * noise_um / math.sqrt(n_samples)
    cons = [{"type": "ineq",
             "fun": lambda f: m_max - np.sqrt(np.mean((branch(ua, f) - xa0) ** 2))}]
    best, best_f = 0.0, np.ones(3)
    for sgn in (1.0, -1.0):
        res = minimize(lambda f: -sgn * (branch(float(u_hold), f) - x_h0), np.ones(3),
                       bounds=[(1.0 - spread, 1.0 + spread)] * 3, constraints=cons,
                       method="SLSQP")
        gap = abs(branch(float(u_hold), res.x) - x_h0)
        if gap > best:
            best, best_f = float(gap), res.x
    return best, best_f


FI_STEP = 1e-6
"""Finite-difference step on the parameter factors of :func:`force_interval`."""
FI_SPLITS = 7
"""Values of the split ``B_bw / (B_bw + G_bw)`` :func:`force_interval` scans."""


@dataclass(frozen=True)
class ForceInterval:
    """What the readings alone prove about each finger's true force (docs/hand.md 8.3).

    Attributes
    ----------
    t : ndarray (m,)
        The hold's times the interval is taken at, s.
    force_lo, force_hi : ndarray (m, 3)
        The true force lies in ``[force_lo, force_hi]`` (mN) for every stage in the
        stated box whose free approach the readings do not reject.
    force : ndarray (m, 3)
        The true force at those times (the simulation's, for checking), mN.
    force_cmd : ndarray (m, 3)
        The set-point then, mN.
    bound_pct : ndarray (3,)
        Per finger, the largest ``|F / F_cmd - 1|`` the interval allows, %: the proven
        bound on the force error.
    half_width_pct : ndarray (3,)
        Per finger, the largest half-width of the interval over ``F_cmd``, %: how well
        the force can be known from the readings (an estimator at the interval's
        centre errs by at most this).
    approach_samples : tuple of 3 int
        Readings of the free approach each finger's fit used.
    """

    t: np.ndarray
    force_lo: np.ndarray
    force_hi: np.ndarray
    force: np.ndarray
    force_cmd: np.ndarray
    bound_pct: np.ndarray
    half_width_pct: np.ndarray
    approach_samples: tuple


_BLAS = {"lock": None, "users": 0, "limits": None}


def _one_blas_thread(func):
    """Run ``func`` with BLAS on one thread (``threadpoolctl``), reentrant across threads.

    ``force_interval`` takes ``expm`` of the stage's 6 x 6 linear block for every new
    ``tau`` (``digital.zoh``); at load 8 on the 2-core machine OpenBLAS's threads made
    each one 15 ms against 0.02 ms on one thread (as ``identification.one_blas_thread``
    says of the fits). ``monte_carlo``'s workers call it concurrently, and nested
    ``threadpool_limits`` contexts restore out of order (the last one to leave would
    restore the first one's one-thread limit for good), so the first caller sets the
    limit and the last one to leave restores it."""
    import functools
    import threading
    _BLAS["lock"] = _BLAS["lock"] or threading.Lock()

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        from threadpoolctl import threadpool_limits
        with _BLAS["lock"]:
            if _BLAS["users"] == 0:
                _BLAS["limits"] = threadpool_limits(limits=1, user_api="blas")
            _BLAS["users"] += 1
        try:
            return func(*args, **kwargs)
        finally:
            with _BLAS["lock"]:
                _BLAS["users"] -= 1
                if _BLAS["users"] == 0:
                    _BLAS["limits"].restore_original_limits()
                    _BLAS["limits"] = None
    return wrapper


@_one_blas_thread
def force_interval(result, *, model_spread=None, compliance_spread=0.1, sigmas=3.0,
                   n_times=5, guard_s=1e-3, n_split=FI_SPLITS):
    """Bound each finger's true force during the hold from the readings alone.

    Every true parameter (``d_p``, ``A_bw``, ``B_bw``, ``G_bw``, ``tau``) is taken within
    ``model * [1 - model_spread, 1 + model_spread]`` and the true compliance within
    ``s_a_hat * [1 - compliance_spread, 1 + compliance_spread]``. The free approach (the
    readings up to ``guard_s`` before the detection) is fitted by those stages driven by
    the recorded voltages. On a rising branch from rest ``B_bw`` and ``G_bw`` enter only
    as ``beta = B_bw + G_bw``, so the fit is of ``(d_p, A_bw, beta, tau)``, and the split
    ``B_bw / beta``, which the approach cannot see and a reversal of ``u`` during the
    hold can, is scanned over all that the box allows (``n_split`` values). The
    accepted stages are those whose chi-square exceeds the best one's by at most
    ``sigmas**2`` (the profile-likelihood interval of a scalar), linearised about the
    best fit; over them and the split, the free elongation at each hold time ranges
    over ``[x_lo, x_hi]``, and by (H1) the true force over
    ``[(x_lo - y - e) / s_a_max, (x_hi - y + e) / s_a_min]`` (docs/hand.md 8.3,
    (B3)-(B4)), ``e`` the reading's error bound.

    The stage family follows the loop the grasp ran:

    * continuous loop: the identification's exact stage
      (``_stage_kernels.bouc_wen_lag_response``, voltages linear between records),
      ``e = sigmas sigma``;
    * digital loop (``condition="realistic"`` or ``sample_time=...``): the recorded
      applied levels (after delay, DAC, slew and limits), each held over its sample,
      move (1a) exactly (``_stage_kernels.bouc_wen_samples``) and drive the exact ZOH
      of (1b) **with the condition's creep and structural modes**
      (``digital.linear_plant``, ``_stage_kernels.dlti_response``): the plant's own
      arithmetic, so creep and modes are in the family exactly, known as the grasp's
      free-motion model knows the creep. The fit weights by
      ``sqrt(noise^2 + q^2 / 12)`` (the ADC's step ``q``, (B3')) and the force by
      ``e = sigmas noise + q / 2`` ((B4')); a reading at an end of the ADC's range
      bounds the force from above only (its lower end is then 0: compression only).

    Parameters
    ----------
    result : HandResult
        A continuous-loop grasp recorded at every step (``record_every=1``), or a
        digital-loop grasp without amplifier bandwidth.
    model_spread : float, optional
        Default: the grasp's own ``model_spread``.
    compliance_spread : float
        Relative half-width of the true compliance around the assumed one.
    sigmas : float
        Confidence of the interval, in standard deviations (3: 99.7 %).
    n_times : int
        Hold times, spread evenly over the force error's window.
    guard_s : float
        Readings this long before the detection are left out of the fit (the contact
        may have begun a few samples before it was confirmed), s.
    n_split : int
        Values of the split ``B_bw / (B_bw + G_bw)`` scanned.

    Returns
    -------
    ForceInterval
    """
    from scipy.optimize import least_squares
    s, m = result.settings, result.metrics
    digital = s.get("sample_time") is not None
    if s["sampled"]:
        raise PiezoloopError("force_interval needs the continuous loop or the digital one "
                             "(the hand's own sampled=True loop is not in its stage family)")
    dt = s["sample_time"] if digital else s["dt"]
    if result.t.size < 2 or not np.allclose(np.diff(result.t[:3]), dt):
        raise PiezoloopError("force_interval needs a grasp recorded at every step")
    spread = s["model_spread"] if model_spread is None else _finite("model_spread",
                                                                     model_spread)
    for name, v in (("model_spread", spread),
                    ("compliance_spread", _finite("compliance_spread", compliance_spread))):
        if not 0.0 <= v < 1.0:
            raise PiezoloopError(f"{name} must be in [0, 1), got {v}")
    sigmas = _positive("sigmas", sigmas)
    n_times = integer("n_times", n_times, minimum=1)
    n_split = integer("n_split", n_split, minimum=1)
    t_all = m["grasp_start_s"]
    t0 = None if t_all is None else t_all + s["ramp_s"] + s["settle_window_s"]
    t1 = min(s["release_s"], float(result.t[-1]))
    if t0 is None or t0 >= t1:
        raise PiezoloopError("force_interval: the grasp never held (no force window)")
    if digital:
        family = _DigitalStageFamily(s)
        sigma, e_read = family.sigma_fit, sigmas * family.noise_um + 0.5 * family.q
    else:
        sigma = max(s["noise_um"], SIGMA_FLOOR_UM)
        e_read = sigmas * sigma
    s_a_hat = s["assumed_compliance_um_per_mN"]
    ks = np.searchsorted(result.t, np.linspace(t0, t1, int(n_times)) - 1e-12)
    lo_box, hi_box = 1.0 - spread, 1.0 + spread
    F_lo = np.full((ks.size, 3), np.nan)
    F_hi = np.full((ks.size, 3), np.nan)
    n_app = []
    for i in range(3):
        md = s["models"][i]
        beta0 = md["B_bw"] + md["G_bw"]
        share0 = md["B_bw"] / beta0
        u = np.ascontiguousarray(result.u[:ks[-1] + 1, i])
        y = result.y[:, i]
        clipped = family.clipped(y) if digital else np.zeros(y.size, dtype=bool)
        t_det = m["contact_detected_s"][i]
        n_a = 0 if t_det is None else int(np.searchsorted(result.t, t_det - guard_s))
        n_app.append(n_a)
        if digital:
            elong = family.elongation(u, md)
        else:
            elong = _lag_elongation(u, md, dt)
        g_best = np.ones(4)
        M = np.zeros((4, 4))
        if n_a >= 10 and spread > 0.0:
            # a clipped reading says only that the tip is beyond the range: left out
            w = (~clipped[:n_a]) / sigma
            fit = least_squares(lambda g: (elong(g, share0, n_a) - y[:n_a]) * w,
                                np.ones(4), bounds=(lo_box, hi_box), x_scale=spread)
            g_best = fit.x
            # the approach's information on the factors: J^T J of the whitened residuals
            # (the chi-square rises by d^T M d for a move d, to second order)
            M = fit.jac.T @ fit.jac
        # the split the box allows at the fitted beta: B and G each within their box
        b = beta0 * g_best[2]
        s_lo = max(lo_box * md["B_bw"] / b, 1.0 - hi_box * md["G_bw"] / b)
        s_hi = min(hi_box * md["B_bw"] / b, 1.0 - lo_box * md["G_bw"] / b)
        shares = np.linspace(s_lo, s_hi, int(n_split)) if spread > 0.0 else [share0]
        for q, k in enumerate(ks):
            x_lo, x_hi = math.inf, -math.inf
            for share in shares:
                x_best = elong(g_best, share, k + 1)[-1]
                lo, hi = x_best, x_best
                if spread > 0.0:
                    lo, hi = _profile_range(lambda g: elong(g, share, k + 1)[-1], g_best, M,
                                            x_best, spread, sigmas)
                x_lo, x_hi = min(x_lo, lo), max(x_hi, hi)
            F_lo[q, i] = (0.0 if clipped[k] else
                          (x_lo - y[k] - e_read) / (s_a_hat * (1.0 + compliance_spread)))
            F_hi[q, i] = (x_hi - y[k] + e_read) / (s_a_hat * (1.0 - compliance_spread))
    cmd = result.force_cmd[ks]
    bound = 100.0 * np.maximum(F_hi / cmd - 1.0, 1.0 - F_lo / cmd).max(axis=0)
    half = 100.0 * (0.5 * (F_hi - F_lo) / cmd).max(axis=0)
    return ForceInterval(t=result.t[ks], force_lo=F_lo, force_hi=F_hi, force=result.force[ks],
                         force_cmd=cmd, bound_pct=bound, half_width_pct=half,
                         approach_samples=tuple(n_app))


def _lag_elongation(u, md, dt):
    """The continuous family's free elongation: ``elong(g, share, n)`` -> x at the first
    ``n`` records (µm), factors ``g`` on ``(d_p, A_bw, beta, tau)``, ``share = B_bw /
    beta``; the identification's exact stage, the voltages linear between records."""
    from ._stage_kernels import bouc_wen_lag_response
    beta0 = md["B_bw"] + md["G_bw"]
    out = np.empty(u.size)

    def elong(g, share, n):
        beta = beta0 * g[2]
        bouc_wen_lag_response(u[:n], md["d_p"] * g[0], md["A_bw"] * g[1], share * beta,
                              (1.0 - share) * beta, md["tau"] * g[3] / dt, 0.0, 0.0, out)
        return out[:n]
    return elong


class _DigitalStageFamily:
    """The digital loop's stage family for :func:`force_interval` (docs/hand.md 8.3).

    The plant of ``digital.plant_record`` without amplifier bandwidth advances one sample
    by (1) the exact jump of (1a) to the new level (``bw_jump``), (2) the exact ZOH of
    the linear part (``digital.linear_plant(tau, modes, creep)``) under
    ``v = d_p level - h`` held over the sample. The hand records at sample ``k`` the
    level held over the sample before it (``u[k]``, ``u[0] = 0`` at rest) and the
    reading of the position at ``t_k``, so ``x_k`` is the linear part's output after
    ``v_0 ... v_{k-1}``, ``v_j = d_p u[j + 1] - h(u[1..j + 1])``. Only ``tau`` enters
    the ZOH matrices; the creep and the modes are the condition's.
    """

    def __init__(self, s):
        from types import SimpleNamespace
        amp = s.get("amplifier") or {}
        if amp.get("bandwidth_hz") is not None:
            raise PiezoloopError("force_interval on the digital loop needs a held level "
                                 "(no amplifier bandwidth): its stage family is the ZOH")
        self.Ts = float(s["sample_time"])
        sens = s["sensor"]
        self.noise_um = float(sens["noise_um"])
        self.lo, self.hi = ((-math.inf, math.inf) if sens["range_um"] is None
                            else map(float, sens["range_um"]))
        self.q = (0.0 if sens["bits"] is None or not math.isfinite(self.hi - self.lo)
                  else (self.hi - self.lo) / 2.0 ** sens["bits"])
        # (B3'): the ADC's rounding is uniform on [-q/2, q/2] and, with Gaussian noise of
        # sigma >= q/2 before it, independent of the signal and white (Widrow's
        # quantisation theorem; its residual terms go as exp(-2 pi^2 sigma^2 / q^2))
        self.sigma_fit = max(math.sqrt(self.noise_um ** 2 + self.q ** 2 / 12.0),
                             SIGMA_FLOOR_UM)
        sys = DG.linear_plant(1.0, [tuple(md) for md in s["modes"]],
                              [tuple(c) for c in s["creep"]])
        self._A = np.array(sys.A, dtype=float)
        self._B = np.array(sys.B, dtype=float)[:, :1]
        self._C = np.ascontiguousarray(np.asarray(sys.C, dtype=float)[0])
        self._ns = SimpleNamespace

    def clipped(self, y):
        """Readings at an end of the ADC's range (the top code is ``hi - q``)."""
        return (y >= self.hi - 1.5 * self.q) | (y <= self.lo + 0.5 * self.q)

    def zoh(self, tau):
        """(Phi, Gam) of the linear part over one sample for the lag ``tau`` (s)."""
        A, B = self._A.copy(), self._B.copy()
        A[0, 0], B[0, 0] = -1.0 / tau, 1.0 / tau
        Phi, Gam = DG.zoh(self._ns(A=A, B=B), self.Ts)
        return np.ascontiguousarray(Phi), np.ascontiguousarray(Gam[:, 0])

    def elongation(self, u, md):
        """``elong(g, share, n)`` -> x at the first ``n`` samples (µm), as
        :func:`_lag_elongation`, driven by the held levels ``u`` (V)."""
        from ._stage_kernels import bouc_wen_samples, dlti_response
        beta0 = md["B_bw"] + md["G_bw"]
        h = np.empty(u.size)
        v = np.empty(u.size)
        out = np.empty(u.size)
        C = self._C

        def elong(g, share, n):
            beta = beta0 * g[2]
            bouc_wen_samples(u[:n], md["A_bw"] * g[1], share * beta, (1.0 - share) * beta,
                             h[:n])
            v[:n - 1] = md["d_p"] * g[0] * u[1:n] - h[1:n]
            v[n - 1] = 0.0          # drives x_n, which is not asked for
            Phi, Gam = self.zoh(md["tau"] * g[3])
            dlti_response(Phi, Gam, C, 0.0, v[:n], out[:n])
            return out[:n]
        return elong


def _profile_range(x_of, g_best, M, x_best, spread, sigmas):
    """(x_lo, x_hi), µm: ``x_of(g)`` over the factors the approach accepts,
    ``d^T M d <= sigmas^2`` about the best fit ``g_best`` and within the box, linearised.

    Solved in the approach's own coordinates, ``d = V diag(lambda)^(-1/2) w`` with
    ``M = V diag(lambda) V^T``: the accepted set is the ball ``|w| <= sigmas`` and the box
    eight linear constraints, so SLSQP sees a round problem (in the raw factors the
    ellipsoid's axes differ by 1e4 and its line search stalls). Without the box the
    extremum is the closed form ``sigmas sqrt(G M^-1 G)``; where SLSQP does not converge
    that and the box's own extent, the wider of them, are used. The worse of the linear
    value and the stage itself at the extremal factors is returned."""
    from scipy.optimize import minimize
    lo_box, hi_box = 1.0 - spread, 1.0 + spread
    n = g_best.size
    G = np.empty(n)
    for j in range(n):
        e = np.zeros(n)
        e[j] = FI_STEP
        G[j] = (x_of(g_best + e) - x_best) / FI_STEP
    lam, V = np.linalg.eigh(M)
    # a direction the approach leaves free (lambda ~ 0) is held by the box alone
    T = V / np.sqrt(np.maximum(lam, 1e-12 * max(lam.max(), 1e-300)))
    Gw = T.T @ G
    lo_d, hi_d = lo_box - g_best, hi_box - g_best
    cons = [{"type": "ineq", "fun": lambda w: sigmas * sigmas - w @ w,
             "jac": lambda w: -2.0 * w},
            {"type": "ineq", "fun": lambda w: hi_d - T @ w, "jac": lambda w: -T},
            {"type": "ineq", "fun": lambda w: T @ w - lo_d, "jac": lambda w: T}]
    box_hi = float(np.sum(np.maximum(G * lo_d, G * hi_d)))
    box_lo = float(np.sum(np.minimum(G * lo_d, G * hi_d)))
    out = []
    for sgn in (-1.0, 1.0):
        res = minimize(lambda w: -sgn * (Gw @ w), np.zeros(n), jac=lambda w: -sgn * Gw,
                       method="SLSQP", constraints=cons)
        d = T @ res.x
        ok = (res.success and res.x @ res.x <= sigmas * sigmas * (1 + 1e-6)
              and np.all(d <= hi_d + 1e-9) and np.all(d >= lo_d - 1e-9))
        if ok:
            x_lin = x_best + G @ d
        else:
            span = sigmas * math.sqrt(max(float(Gw @ Gw), 0.0))
            x_lin = x_best + (max(-span, box_lo) if sgn < 0 else min(span, box_hi))
            d = np.zeros(n)
        x_nl = x_of(np.clip(g_best + d, lo_box, hi_box))
        out.append(min(x_lin, x_nl) if sgn < 0 else max(x_lin, x_nl))
    return out[0], out[1]


def _check_reach(F_max, gaps, models, k_hat, s_a_hat, sensor, amplifier, sigma):
    """Refuse, before the run, a grasp force the sensor's range or the amplifier cannot
    give (docs/hand.md 7): as the controller knows the hand (its models, k_hat, s_a_hat)."""
    from scipy.optimize import brentq
    hi = (math.inf if sensor.range_um is None
          else sensor.range_um[1] - sensor.quantum_um - 6.0 * sigma)
    for i, (g, md) in enumerate(zip(gaps, models)):
        if g >= hi:
            continue    # the object is out of this finger's reach: free motion, no force
        y_need = g + F_max / k_hat
        if y_need > hi:
            raise PiezoloopError(
                f"force_mN = {F_max:g} cannot be measured: finger {i} must press its tip to "
                f"{y_need:.1f} µm (gap {g:g} µm + F / k_hat {F_max / k_hat:.1f} µm), beyond "
                f"the sensor's range ({sensor.range_um[1]:g} µm, less the top code and 6 "
                f"sigma of noise); the estimate would read the clipped part as force. "
                f"Largest force there: {(hi - g) * k_hat:.2f} mN")
        x_need = y_need + s_a_hat * F_max
        u_max = amplifier.u_max
        if math.isfinite(u_max) and static_elongation(md, u_max) < x_need:
            try:
                u_need = brentq(lambda v: static_elongation(md, v) - x_need, 0.0, 100.0 * u_max)
                need = f"about {u_need:.0f} V"
            except ValueError:
                need = "more than the stage can give"
            raise PiezoloopError(
                f"force_mN = {F_max:g} needs {need} on finger {i} (free elongation "
                f"{x_need:.1f} µm), beyond the amplifier's {u_max:g} V")


def _new_dsc():
    """Each finger's discrete state: modes, contact estimates and the deficit fit's prior."""
    dsc = np.zeros((3, HK.N_D))
    dsc[:, HK.D_T_DET] = np.nan
    for j, sd in enumerate(HK.FIT_PRIOR):
        dsc[:, HK.D_P + (HK.N_PHI + 1) * j] = sd * sd
    return dsc


def _integrate(hand, noise, n_steps, dt, record_every, z0=None, sigs=None):
    """The kernel call: (rows, status, t_reached, t_all, dsc, rec_t, rec_z, rec_o)."""
    tab = DORMAND_PRINCE
    n_rec = n_steps // record_every + 1
    rec_t, rec_z = np.empty(n_rec), np.empty((n_rec, HK.N_Z))
    rec_o = np.empty((n_rec, 3, HK.N_O))
    dsc = _new_dsc()
    z0 = np.zeros(HK.N_Z) if z0 is None else z0
    fsig, psig = sigs
    z_end, info = np.empty(HK.N_Z), np.zeros(1)
    # in a worker thread, so that Ctrl-C and SIGTERM reach Python within a fraction of a second
    n, status, t_stop = call_interruptibly(HK.integrate_hand, z0, float(dt), int(n_steps),
                                           int(record_every), tab.a, tab.b, tab.c, hand, dsc,
                                           noise, 1e6, rec_t, rec_z, rec_o, z_end, info,
                                           fsig, psig)
    return n, status, t_stop, float(info[0]), dsc, rec_t[:n], rec_z[:n], rec_o[:n]


class _QuadraticPiece:
    """A placeholder reference (one quadratic piece) the digital kernel rewrites per sample."""

    @staticmethod
    def kernel_pack():
        return np.array([1.0, 0.0, 1.0, 2.0, 0.0, 1.0, 0.0, 0.0, 0.0])


def _run_digital(hand, noise, n_steps, scenarios, settings, sigs):
    """The grasp on the digital loop: packs of ``piezoloop.digital`` per finger, one kernel."""
    rest = InitialConditions(0.0, 0.0, 0.0, 0.0, 0.0)
    pps, pss, cps, css, fms = [], [], [], [], []
    for sc in scenarios:
        pp, ps = DG.plant_record(sc.plant, sc.sample_time, sc.delay_samples, sc.amplifier,
                                 sc.sensor, sc.modes, sc.creep, sc.disturbance, rest)
        amp = None if sc.amplifier is DG.IDEAL_AMPLIFIER else sc.amplifier
        cp = DG.controller_pack(sc.model, sc.gains, sc.sample_time, sc.delay_samples, amp,
                                _QuadraticPiece())
        pps.append(pp), pss.append(ps), cps.append(cp)
        free = DG.linear_plant(sc.model.tau, (), sc.creep if settings["model_creep"] else ())
        Phi, Gam = DG.zoh(free, sc.sample_time)
        fms.append(np.concatenate([Phi.ravel(), Gam[:, 0], np.asarray(free.C)[0]]))
        css.append(DG.controller_state(sc.delay_samples, rest))
    n = n_steps + 1
    rec_t, rec_z, rec_o = np.empty(n), np.empty((n, HK.N_Z)), np.empty((n, 3, HK.N_O))
    dsc = _new_dsc()
    z, info = np.zeros(HK.N_Z), np.zeros(1)
    n_done, status = call_interruptibly(
        HK.integrate_hand_digital, z, n, OBJECT_SUBSTEPS, hand, dsc, np.array(pss),
        tuple(pps), np.array(css), np.array(cps), np.array(fms), noise, 1e6, rec_t, rec_z,
        rec_o, info, *sigs)
    return _wrap(n_done, status, float(info[0]), dsc, rec_t[:n_done], rec_z[:n_done],
                 rec_o[:n_done], settings, sigs[1], hand)


def _run(hand, noise, n_steps, dt, record_every, settings, sigs):
    n, status, t_stop, t_all, dsc, t, z, o = _integrate(hand, noise, n_steps, dt,
                                                         record_every, sigs=sigs)
    return _wrap(n, status, t_all, dsc, t, z, o, settings, sigs[1], hand)


def _wrap(n, status, t_all, dsc, t, z, o, settings, psig, hand):
    obj = z[:, [HK.Z_PX, HK.Z_PY]]
    result = dict(t=t, y=o[:, :, HK.O_Y], y_d=o[:, :, HK.O_Y_D], u=o[:, :, HK.O_U],
                  force=o[:, :, HK.O_F], force_hat=o[:, :, HK.O_F_HAT],
                  force_cmd=o[:, :, HK.O_F_CMD], residual=o[:, :, HK.O_RES],
                  mode=o[:, :, HK.O_MODE].astype(int), object_xy=obj,
                  contact_statistic=o[:, :, HK.O_STAT], contact_excess=o[:, :, HK.O_EXCESS],
                  contact_cusum=o[:, :, HK.O_CUSUM])
    diverged = status != HK.STATUS_OK
    from .signals import evaluate_pack
    P = evaluate_pack(psig, t)[0]
    push = np.stack([P * hand.push_ex, P * hand.push_ey], axis=1)
    metrics = grasp_metrics(t, result["force"], obj, dsc[:, HK.D_T_DET], t_all, settings,
                            diverged, y=result["y"], u=result["u"], mode=result["mode"],
                            force_cmd=result["force_cmd"], force_hat=result["force_hat"],
                            push=push)
    metrics.update(model_check(t, z, result["y"], dsc[:, HK.D_T_DET], settings))
    # the grasp's stiffness estimate the force loop's gain was normalised by (3.3)
    k_est = float(dsc[0, HK.D_K_EST])
    metrics["stiffness_estimate_mN_per_um"] = k_est if k_est > 0.0 else None
    return HandResult(**result, metrics=metrics, settings=settings, diverged=diverged)


def _none_if_nan(values):
    return [None if not math.isfinite(v) else float(v) for v in values]


def limit_metrics(y, u, mode, force_hat, settings):
    """What the hardware's limits did to each finger (docs/hand.md 7).

    Returns
    -------
    dict
        ``sensor_clipped`` (per finger: a reading at an end of the ADC range,
        which the digital loop has; False without one), ``amplifier_saturated_pct``
        (per finger: % of samples at a voltage limit or at the slew limit; 0
        without an amplifier) and ``force_estimate_valid`` (per finger: contact
        detected, the estimate finite, and no reading clipped while in contact,
        where the deficit ``x_free - y`` would read the clipped part as force).
    """
    n_f = y.shape[1]
    clipped_any = [False] * n_f
    clipped_contact = [False] * n_f
    sat_pct = [0.0] * n_f
    sens, amp = settings.get("sensor"), settings.get("amplifier")
    contact = mode == HK.MODE_CONTACT
    if sens is not None and sens.get("range_um") is not None:
        lo, hi = sens["range_um"]
        q = (hi - lo) / 2 ** sens["bits"] if sens.get("bits") else 0.0
        at_end = (y <= lo + 1e-9) | (y >= hi - q - 1e-9)
        clipped_any = [bool(at_end[:, i].any()) for i in range(n_f)]
        clipped_contact = [bool((at_end[:, i] & contact[:, i]).any()) for i in range(n_f)]
    if amp is not None and y.shape[0] > 1:
        q_V = (amp["u_max"] - amp["u_min"]) / 2 ** amp["bits"] if amp.get("bits") else 0.0
        at_lim = (u <= amp["u_min"] + 1e-9) | (u >= amp["u_max"] - q_V - 1e-9)
        slew = amp["slew_V_per_ms"]
        if slew is not None and math.isfinite(slew):
            step = 1e3 * slew * settings["sample_time"]
            du = np.abs(np.diff(u, axis=0, prepend=u[:1]))
            at_lim |= du >= step - 1e-9
        sat_pct = [float(100.0 * at_lim[:, i].mean()) for i in range(n_f)]
    valid = [bool(contact[:, i].any() and np.isfinite(force_hat[:, i]).all()
                  and not clipped_contact[i]) for i in range(n_f)]
    return {"sensor_clipped": clipped_any, "amplifier_saturated_pct": sat_pct,
            "force_estimate_valid": valid}


MODEL_BUDGET = 0.02
"""Share of ``s_a_hat F`` that the free-motion model may miss on the approach for the
force estimate to stay within bound (B2) (docs/hand.md 8.1)."""


def model_check(t, z, y, t_detected, settings):
    """How well each finger's free-motion model matched the free approach.

    Returns
    -------
    dict
        ``approach_deficit_um`` (per finger, the mean of ``x_m - y`` from 2 ms to
        0.5 ms before the detection, before the contact began; None without a
        detection) and ``model_consistent`` (per finger, ``|deficit| <= MODEL_BUDGET
        s_a_hat F_min``, the force budget of (B2) at the smallest set-point; a
        finger whose model missed by more rests on the calibration's extrapolation,
        which (B2) does not bound: identify it, :func:`calibrate`).
    """
    budget = (MODEL_BUDGET * settings["assumed_compliance_um_per_mN"]
              * settings.get("force_min_mN", settings["force_mN"]))
    deficit, ok = [], []
    for i, td in enumerate(t_detected):
        sel = (t >= td - 2e-3 - 1e-12) & (t < td - 5e-4) if math.isfinite(td) else None
        if sel is None or not sel.any():
            deficit.append(None)
            ok.append(None)
            continue
        d = float(np.mean(z[sel, HK.N_FS * i + HK.S_X_M] - y[sel, i]))
        deficit.append(d)
        ok.append(abs(d) <= budget)
    return {"approach_deficit_um": deficit, "model_consistent": ok}


def _all_met(targets):
    """True if every target is met, False if one is not, None if none failed but one
    was not evaluated."""
    vals = list(targets.values())
    if any(v is False for v in vals):
        return False
    return None if any(v is None for v in vals) else True


def grasp_metrics(t, force, obj, t_detected, t_all, settings, diverged=False, *, y=None,
                  u=None, mode=None, force_cmd=None, force_hat=None, push=None):
    """The grasp's metrics from its records.

    Parameters
    ----------
    t, force, obj, t_detected, t_all, settings, diverged
        Record times (s), true forces (mN), object position (µm), detection
        times (s, NaN where none), the time all fingers touched (s, inf if
        never), the run's settings and whether it stopped early.
    y, u, mode, force_cmd, force_hat : ndarray, optional
        Readings (µm), applied voltages (V), modes, force commands and
        estimates (mN): for the limit metrics and the profile's tracking.
    push : ndarray (n, 2), optional
        The push on the object at the record times (mN, x and y).

    Returns
    -------
    dict
        ``force_error_pct`` (per finger, ``max |F - F_cmd| / F_cmd`` in % from
        ``settle_window_s`` after the force ramp's end to the release, where
        ``F_cmd`` is the set-point, constant or the profile; outside a push's
        window, see below),
        ``squeeze_force_error_pct`` (the same for the mean of the three forces,
        the grasp's squeeze force, which a push leaves alone while the fingers'
        forces must differ to balance it; over the whole hold),
        ``push_force_error_pct`` (per finger, under a push: ``max |F_i - F_req_i| /
        F_req_i`` against the share the object's equilibrium requires,
        ``F_req_i = F_cmd + (2/3) P . e_i``, docs/hand.md (P1), from the push's start
        to ``settle_window_s`` after its end; None without a push),
        ``push_required_change_pct`` (the largest ``(2/3) |P . e_i| / F_cmd``, %: how
        much the fingers must change), ``peak_force_mN``,
        ``stiffness_estimate_mN_per_um`` (set by the caller: the grasp's frozen
        stiffness estimate, None where none was made),
        ``contact_time_s`` (first F > 0),
        ``contact_detected_s``, ``detection_delay_s``, ``false_contact`` (a
        detection before the true contact, per finger), ``settling_time_s``
        (from the start of the force ramp to the last exit from the 2 % band
        before the release), ``object_displacement_um`` (largest ``|p|`` before
        the release ends), ``grasp_start_s`` (all three fingers in contact),
        ``targets`` (each target of the issue: True, False, or None where it
        could not be evaluated, e.g. the force error of a grasp that never
        formed), ``all_targets_met`` (False if one target failed, None if none
        failed but one was not evaluated), the limit metrics of
        :func:`limit_metrics` and ``diverged``. Times in s, None where an
        event never happened.
    """
    F_d = settings["force_mN"]
    F_peak_d = settings.get("force_peak_mN", F_d)
    ramp, rel, win = settings["ramp_s"], settings["release_s"], settings["settle_window_s"]
    rel = min(rel, float(t[-1])) if t.size else rel  # a run that ends before the release
    contact = [float(t[np.argmax(force[:, i] > 0)]) if (force[:, i] > 0).any() else math.nan
               for i in range(3)]
    detected = [float(v) for v in t_detected]
    delay = [d - c for d, c in zip(detected, contact)]
    false_contact = [math.isfinite(d) and not (math.isfinite(c) and d >= c)
                     for d, c in zip(detected, contact)]
    peak = [float(force[:, i].max()) for i in range(3)]
    err_pct, settle = [math.nan] * 3, [math.nan] * 3
    push_pct, push_need = [math.nan] * 3, math.nan
    squeeze = math.nan
    # (P1): under a push P the object's equilibrium needs F_i = F_cmd + (2/3) P . e_i;
    # the push's window runs from its start to settle_window_s after its end
    pushed = np.zeros(t.shape, dtype=bool)
    P_e = np.zeros((t.size, 3))
    if push is not None and np.any(np.hypot(push[:, 0], push[:, 1]) > 1e-12):
        e = np.array([[math.cos(math.radians(a)), math.sin(math.radians(a))]
                      for a in ANGLES_DEG])
        P_e = push @ e.T
        acting = np.hypot(push[:, 0], push[:, 1]) > 1e-12
        last_acting = np.maximum.accumulate(np.where(acting, t, -math.inf))
        pushed = t - last_acting <= win + 1e-12
    if math.isfinite(t_all) and t_all + ramp + win < rel:
        hold = (t >= t_all + ramp + win - 1e-12) & (t <= rel + 1e-12)
        band = (t >= t_all - 1e-12) & (t <= rel + 1e-12)
        for i in range(3):
            # against the set-point the controller was given (a profile: its value then)
            ref = F_d if force_cmd is None or not settings.get("force_profile") else \
                np.where(force_cmd[:, i] > 0, force_cmd[:, i], np.nan)
            err = np.abs(force[:, i] - ref) / ref
            quiet = hold & ~pushed
            err_pct[i] = float(100.0 * np.nanmax(err[quiet])) if quiet.any() else math.nan
            if (hold & pushed).any():
                req = ref + (2.0 / 3.0) * P_e[:, i]
                share = np.abs(force[:, i] - req) / req
                push_pct[i] = float(100.0 * np.nanmax(share[hold & pushed]))
                push_need = max(0.0 if math.isnan(push_need) else push_need, float(
                    100.0 * np.nanmax(np.abs((2.0 / 3.0) * P_e[:, i] / ref)[hold & pushed])))
            # the settling band: against the share the finger must carry
            err = np.abs(force[:, i] - (ref + (2.0 / 3.0) * P_e[:, i])) / ref
            outside = np.nonzero(band & ~(err <= GRASP_BAND))[0]
            last = t[outside[-1]] if outside.size else t_all
            settle[i] = float(last - t_all) if last < rel - 1e-9 else math.nan
        if hold.any():
            ref = (np.full(int(hold.sum()), F_d) if force_cmd is None
                   or not settings.get("force_profile") else force_cmd[hold].mean(axis=1))
            squeeze = float(100.0 * np.max(np.abs(force[hold].mean(axis=1) - ref) / ref))
    grasped = t <= rel + ramp + 1e-12
    disp = float(np.hypot(obj[grasped, 0], obj[grasped, 1]).max()) if grasped.any() else 0.0

    def target(values, test):
        # None where a value does not exist (not evaluated), else the test
        if diverged or not all(math.isfinite(v) for v in values):
            return None
        return bool(test(values))
    det_ok = None
    if not diverged:
        if any(false_contact):
            det_ok = False
        elif all(math.isfinite(c) for c in contact):
            det_ok = all(math.isfinite(d) and 0.0 <= d <= 5e-3 for d in delay)
    targets = {
        "force_within_2pct": target(err_pct, lambda v: max(v) <= 2.0),
        # the peak beyond the share a push requires (P1): the fingers must carry that
        "peak_within_20pct": None if diverged else float(
            np.max(force - (2.0 / 3.0) * P_e)) <= 1.2 * F_peak_d,
        "object_within_1um": None if diverged else disp <= 1.0,
        "detected_within_5ms": det_ok,
    }
    if pushed.any():
        # under a push (issue 21): the squeeze force and every finger's required share
        targets["push_force_within_5pct"] = (
            None if diverged or any(math.isnan(v) for v in push_pct)
            or not math.isfinite(squeeze) else bool(max(push_pct) <= 5.0 and squeeze <= 5.0))
    out = {
        "force_mN": F_d,
        "force_error_pct": _none_if_nan(err_pct),
        "peak_force_mN": peak,
        "contact_time_s": _none_if_nan(contact),
        "contact_detected_s": _none_if_nan(detected),
        "detection_delay_s": _none_if_nan(delay),
        "false_contact": [bool(v) for v in false_contact],
        "settling_time_s": _none_if_nan(settle),
        "object_displacement_um": disp,
        "squeeze_force_error_pct": None if not math.isfinite(squeeze) else squeeze,
        "push_force_error_pct": (None if all(math.isnan(v) for v in push_pct)
                                 else _none_if_nan(push_pct)),
        "push_required_change_pct": None if math.isnan(push_need) else push_need,
        "grasp_start_s": t_all if math.isfinite(t_all) else None,
        "targets": targets,
        "all_targets_met": _all_met(targets),
        "diverged": bool(diverged),
    }
    if y is not None:
        out.update(limit_metrics(y, u, mode, force_hat, settings))
    return out


MC_DTYPE = np.dtype(
    [("run", np.int64), ("object_stiffness_mN_per_um", np.float64),
     ("max_force_error_pct", np.float64), ("max_peak_force_mN", np.float64),
     ("max_detection_delay_s", np.float64), ("max_settling_time_s", np.float64),
     ("object_displacement_um", np.float64), ("all_targets_met", np.bool_),
     ("noise_seed", np.int64), ("false_contact", np.bool_),
     ("max_grasp_force_error_pct", np.float64), ("compliance_um_per_mN", np.float64),
     ("assumed_compliance_um_per_mN", np.float64), ("all_estimates_valid", np.bool_),
     ("max_free_statistic", np.float64), ("max_scaled_force_error_pct", np.float64),
     ("all_models_consistent", np.bool_), ("max_free_excess", np.float64),
     ("max_free_cusum", np.float64), ("force_bound_pct", np.float64),
     ("force_half_width_pct", np.float64), ("force_model_half_width_pct", np.float64),
     ("force_error_at_interval_pct", np.float64), ("force_inside_interval", np.bool_)]
    + [(f"f{i}_{name}", np.float64) for i in range(3) for name in PlantParams._fields])
"""Columns of :func:`monte_carlo` (NaN where a metric does not exist)."""


def draw_hand(n_runs, seed, stiffness_factor=(1.0 / 3.0, 3.0), finger_spread=0.1, set=1):
    """Draws of the grasp Monte Carlo, all made up front from ``default_rng(seed)``.

    Returns (stiffness (n,), finger parameters (n, 3, 5), noise seeds (n,)): the
    object stiffness log-uniform in ``K_OB_DEFAULT * stiffness_factor``, every
    parameter of every finger uniform in nominal * [1 - spread, 1 + spread].
    """
    rng = np.random.default_rng(seed)
    lo, hi = (math.log(f) for f in stiffness_factor)
    k = K_OB_DEFAULT * np.exp(rng.uniform(lo, hi, size=n_runs))
    base = TABLE_I[set].to_array()
    fingers = base[None, None, :] * rng.uniform(1.0 - finger_spread, 1.0 + finger_spread,
                                                 size=(n_runs, 3, base.size))
    seeds = rng.integers(0, 2**31 - 1, size=n_runs)
    return k, fingers, seeds


def _interval_columns(r, compliance_spread):
    """The force interval's columns of a Monte Carlo row (NaN where none was asked for)."""
    if compliance_spread is None:
        return (math.nan,) * 4 + (False,)
    fi = force_interval(r, compliance_spread=compliance_spread)
    model = force_interval(r, compliance_spread=0.0)
    inside = bool(np.all((fi.force >= fi.force_lo) & (fi.force <= fi.force_hi)))
    err = float(100.0 * np.max(np.abs(fi.force / fi.force_cmd - 1.0)))
    return (float(fi.bound_pct.max()), float(fi.half_width_pct.max()),
            float(model.half_width_pct.max()), err, inside)


def _mc_row(k, fingers, noise_seed, s_a, calibrated, options, interval=None):
    stages = [PlantParams(*row) for row in fingers]
    extra = {}
    if s_a is not None:
        extra["actuator_compliance_um_per_mN"] = float(s_a)
        extra.setdefault("assumed_compliance_um_per_mN",
                         options.get("assumed_compliance_um_per_mN", S_A_DEFAULT))
    if calibrated:
        cal = calibrate(stages, actuator_compliance_um_per_mN=float(
            S_A_DEFAULT if s_a is None else s_a), seed=int(noise_seed))
        extra["models"] = cal
        extra.pop("assumed_compliance_um_per_mN", None)
    r = grasp(object_stiffness_mN_per_um=float(k), fingers=stages, seed=int(noise_seed),
              **{**options, **extra})
    m = r.metrics

    def worst(key):
        vals = m[key]
        return math.nan if any(v is None for v in vals) else max(vals)
    return (float(k), worst("force_error_pct"), max(m["peak_force_mN"]),
            worst("detection_delay_s"), worst("settling_time_s"),
            m["object_displacement_um"], m["all_targets_met"] is True,
            any(m["false_contact"]), grasp_force_error_pct(r),
            r.settings["actuator_compliance_um_per_mN"],
            r.settings["assumed_compliance_um_per_mN"], all(m["force_estimate_valid"]),
            max_free_statistic(r), grasp_force_error_pct(r, scaled=True, mean=False),
            all(v is True for v in m["model_consistent"]), max_free_statistic(r, "excess"),
            max_free_statistic(r, "cusum")) + _interval_columns(r, interval)


def max_free_statistic(result, which="fit"):
    """Largest contact statistic of any finger before its true contact (sigmas): the
    margin of the detector against a false alarm in free motion. ``which``: "fit" the
    deficit fit's (D2), "excess" the deficit's excess over the model-error envelope
    (E2), "cusum" its cumulative sum (E3)."""
    stat = {"fit": result.contact_statistic, "excess": result.contact_excess,
            "cusum": result.contact_cusum}[which]
    out = -math.inf
    for i in range(3):
        c = result.metrics["contact_time_s"][i]
        free = result.t < (c if c is not None else math.inf)
        free &= result.mode[:, i] == HK.MODE_APPROACH
        if free.any():
            out = max(out, float(stat[free, i].max()))
    return out


def grasp_force_error_pct(result, scaled=False, mean=True):
    """Largest error of the grasp's squeeze force, the mean of the three normal forces,
    against the set-point over the force error's window (%); NaN without a grasp.

    Under a push the fingers' forces must differ (they balance it): the squeeze
    force is what the grasp holds (docs/hand.md 3.6). ``mean=False``: the worst
    finger instead. ``scaled``: against ``rho F_cmd`` with ``rho = s_a_hat / s_a``,
    the force a perfect estimate on the assumed compliance gives (docs/hand.md 2.1)."""
    m, s, t = result.metrics, result.settings, result.t
    t_all = m["grasp_start_s"]
    rel = min(s["release_s"], float(t[-1]))
    if t_all is None or t_all + s["ramp_s"] + s["settle_window_s"] >= rel:
        return math.nan
    hold = (t >= t_all + s["ramp_s"] + s["settle_window_s"] - 1e-12) & (t <= rel + 1e-12)
    rho = (s["assumed_compliance_um_per_mN"] / s["actuator_compliance_um_per_mN"] if scaled
           else 1.0)
    cmd, F = result.force_cmd[hold], result.force[hold]
    ok = (cmd > 0).all(axis=1)
    if not ok.any():
        return math.nan
    if mean:
        cmd, F = cmd.mean(axis=1, keepdims=True), F.mean(axis=1, keepdims=True)
    err = np.abs(F[ok] - rho * cmd[ok]) / (rho * cmd[ok])
    return float(100.0 * err.max())


def monte_carlo(n_runs=32, seed=0, *, stiffness_factor=(1.0 / 3.0, 3.0), finger_spread=0.1,
                workers=None, compliance_spread=0.0, calibrated=False, interval=False,
                **options):
    """Grasps with the object stiffness and the fingers drawn at random.

    Parameters
    ----------
    n_runs : int
        Number of grasps.
    seed : int
        Seed of ``numpy.random.default_rng``; the table depends on nothing else.
    stiffness_factor : (float, float)
        Range of k_ob / K_OB_DEFAULT, drawn log-uniformly.
    finger_spread : float
        Relative half-width of the uniform draws of each finger's parameters
        (Table I set 1 nominal), in [0, 1).
    workers : int, optional
        Threads (default: the usable cores). The kernel releases the GIL.
    compliance_spread : float
        Relative half-width of the true compliance's uniform draw around the
        assumed one (``assumed_compliance_um_per_mN`` of ``options``, default
        ``S_A_DEFAULT``), in [0, 1); 0 leaves both at the default. Drawn after
        the other draws, so a seed's stiffnesses and fingers do not change.
    calibrated : bool
        Run :func:`calibrate` on each draw's fingers (10 nm noise, the draw's
        true compliance) and grasp with its models and compliance.
    interval : bool
        Also bound each run's true force from its readings alone
        (:func:`force_interval` with the draw's ``compliance_spread`` and the grasp's
        ``model_spread``): columns ``force_bound_pct``, ``force_half_width_pct``,
        ``force_model_half_width_pct`` (the same with the compliance known),
        ``force_error_at_interval_pct`` (the true error at the interval's times) and
        ``force_inside_interval``; NaN and False without it.
    **options
        Keywords of :func:`grasp` applied to every run (not
        ``object_stiffness_mN_per_um``, ``fingers``, ``seed``).

    Returns
    -------
    numpy.ndarray
        Structured array with the columns of :data:`MC_DTYPE`: the worst finger's
        metrics per run and the drawn parameters (``f{i}_d_p`` µm/V, ...).
    """
    n_runs = integer("n_runs", n_runs, minimum=1)
    if not 0.0 <= finger_spread < 1.0:
        raise PiezoloopError(f"finger_spread must be in [0, 1), got {finger_spread!r}")
    lo, hi = stiffness_factor
    if not (0.0 < lo <= hi and math.isfinite(hi)):
        raise PiezoloopError(f"stiffness_factor must be 0 < lo <= hi, got {stiffness_factor!r}")
    clash = sorted({"object_stiffness_mN_per_um", "fingers", "seed"} & set(options))
    if clash:
        raise TypeError(f"monte_carlo draws {', '.join(clash)} itself")
    if not 0.0 <= compliance_spread < 1.0:
        raise PiezoloopError(f"compliance_spread must be in [0, 1), got {compliance_spread!r}")
    k, fingers, seeds = draw_hand(n_runs, seed, stiffness_factor, finger_spread)
    s_a = [None] * n_runs
    if compliance_spread > 0.0:
        # after draw_hand's draws from a generator of its own seed: those stay as they were
        rng = np.random.default_rng([seed, 1])
        s_a_hat = options.get("assumed_compliance_um_per_mN", S_A_DEFAULT)
        s_a = list(s_a_hat * rng.uniform(1.0 - compliance_spread, 1.0 + compliance_spread,
                                         size=n_runs))
    # validate the options once, on a ten-step run, before any thread starts
    grasp(**{**options, "t_end": 10 * options.get("dt", 1e-4)})
    if workers is None:
        workers = usable_cores()
    jobs = [(k[j], fingers[j], seeds[j], s_a[j], calibrated, options,
             compliance_spread if interval else None) for j in range(n_runs)]
    if int(workers) <= 1:
        rows = [_mc_row(*job) for job in jobs]
    else:
        with ThreadPoolExecutor(max_workers=int(workers)) as pool:
            rows = list(pool.map(lambda job: _mc_row(*job), jobs))
    table = np.zeros(n_runs, dtype=MC_DTYPE)
    table["run"] = np.arange(n_runs)
    table["noise_seed"] = seeds
    names = [n for n in MC_DTYPE.names[1:8]] + ["false_contact", "max_grasp_force_error_pct",
                                                 "compliance_um_per_mN",
                                                 "assumed_compliance_um_per_mN",
                                                 "all_estimates_valid", "max_free_statistic",
                                                 "max_scaled_force_error_pct",
                                                 "all_models_consistent", "max_free_excess",
                                                 "max_free_cusum", "force_bound_pct",
                                                 "force_half_width_pct",
                                                 "force_model_half_width_pct",
                                                 "force_error_at_interval_pct",
                                                 "force_inside_interval"]
    for j, row in enumerate(rows):
        for name, value in zip(names, row):
            table[name][j] = value
    for i in range(3):
        for p, name in enumerate(PlantParams._fields):
            table[f"f{i}_{name}"] = fingers[:, i, p]
    return table


CALIBRATION_DEFAULTS = dict(duration=2.0, rate=2000.0, u_max=100.0, u_min=25.0)
"""Free-motion excitation of :func:`calibrate` (``piezoloop.excite.excitation``): 2 s at
2 kHz, 100 V decaying to 25 V, the package's default frequencies."""
REFERENCE_SPRING = dict(stiffness_mN_per_um=0.5, gap_um=10.0, u_V=60.0, ramp_s=0.2,
                        hold_s=0.3)
"""Compliance calibration of :func:`calibrate`: a spring of known stiffness at a known
gap, pressed by an open-loop voltage ramp to ``u_V`` and a hold."""


@dataclass(frozen=True)
class HandCalibration:
    """What :func:`calibrate` found, ready for ``grasp(models=...)``.

    Attributes
    ----------
    models : tuple of 3 PlantParams
        Each finger identified in free motion.
    compliance_um_per_mN : float
        s_a_hat, µm/mN: the mean of the three fingers' values.
    finger_compliance_um_per_mN : tuple of 3 float
        Each finger's s_a_hat against the reference spring, µm/mN.
    identification : tuple
        The three :class:`piezoloop.identification.IdentificationResult`.
    experiment_s : float
        Time the experiments take on the hand, s: the excitation and the press,
        one finger after the other.
    wall_s : float
        Computing time of the identification and the calibration, s.
    """

    models: tuple
    compliance_um_per_mN: float
    finger_compliance_um_per_mN: tuple
    identification: tuple = field(repr=False)
    experiment_s: float
    wall_s: float


def calibrate(fingers=None, *, actuator_compliance_um_per_mN=S_A_DEFAULT, noise_um=0.01,
              seed=0, excitation=None, spring=None, workers=1):
    """Identify each finger in place and calibrate the compliance against a spring.

    The whole chain from a fresh hand to a grasp, as a user would run it
    (docs/hand.md 8): ``cal = calibrate(fingers)`` then
    ``grasp(fingers=fingers, models=cal)``.

    Parameters
    ----------
    fingers : sequence of 3 stages, optional
        The true stages (as :func:`grasp`): they produce the measured records.
    actuator_compliance_um_per_mN : float
        The true s_a, µm/mN, which the spring press measures.
    noise_um : float
        RMS sensor noise of every record, µm (white, ``default_rng(seed)``).
    seed : int
        Seed of the noise and of the identification's global stage.
    excitation : dict, optional
        Keywords of :func:`piezoloop.excite.excitation` (default
        :data:`CALIBRATION_DEFAULTS`). The finger moves freely (no object).
    spring : dict, optional
        ``stiffness_mN_per_um``, ``gap_um``, ``u_V``, ``ramp_s``, ``hold_s``
        of the reference spring press (default :data:`REFERENCE_SPRING`).
    workers : int
        Threads of each identification's local stage.

    Returns
    -------
    HandCalibration

    Notes
    -----
    (1) Each finger: the excitation ``u(t)`` in free motion, ``y = x + noise``
    with ``x`` from (1a)-(1b) (``piezoloop.excite.simulate_response``), and
    :func:`piezoloop.identification.identify` on ``(t, u, y)``.
    (2) The press: an open-loop ramp to ``u_V`` and a hold against a spring of
    stiffness ``k_r`` at ``g_r``; the tip is ``y = x - s_a F`` with
    ``F = max(0, k_r (x - g_r) / (1 + k_r s_a))`` (H3') plus noise. The spring
    gives the force from the reading, ``F_r = k_r (y - g_r)``, the identified
    model the free elongation ``x_m``, and (H1) the compliance by least squares
    over the samples that press (``F_r > 0.2 max F_r``):
    ``s_a_hat = sum (x_m - y) F_r / sum F_r^2``.
    """
    import time as _time
    import warnings as _warnings

    from . import excite as EX
    from . import identification as ID

    stages = _resolve_fingers(fingers)
    s_a = _positive("actuator_compliance_um_per_mN", actuator_compliance_um_per_mN)
    noise_um = _positive("noise_um", noise_um, allow_zero=True)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise PiezoloopError(f"seed must be an integer >= 0, got {seed!r}")
    exc = {**CALIBRATION_DEFAULTS, **(excitation or {})}
    spr = {**REFERENCE_SPRING, **(spring or {})}
    unknown = sorted(set(spr) - set(REFERENCE_SPRING))
    if unknown:
        raise PiezoloopError(f"spring: unknown key(s) {', '.join(unknown)}")
    k_r = _positive("spring stiffness_mN_per_um", spr["stiffness_mN_per_um"])
    g_r = _positive("spring gap_um", spr["gap_um"], allow_zero=True)
    u_c = _positive("spring u_V", spr["u_V"])
    ramp, hold = _positive("spring ramp_s", spr["ramp_s"]), _positive("spring hold_s",
                                                                     spr["hold_s"])
    t0 = _time.perf_counter()
    t, u = EX.excitation(**exc)
    rate = exc["rate"]
    tp = np.arange(int(round((ramp + hold) * rate)) + 1) / rate
    up = u_c * np.minimum(tp / ramp, 1.0)
    seeds = np.random.SeedSequence(seed).generate_state(2 * len(stages))
    models, results, comp = [], [], []
    for i, st in enumerate(stages):
        y = EX.simulate_response(t, u, st, noise_um=noise_um, seed=int(seeds[2 * i]))
        with _warnings.catch_warnings():
            _warnings.simplefilter("ignore")
            res = ID.identify(t, u, y, seed=seed, validate=0.0, diagnose=False,
                              workers=workers)
        md = res.params
        models.append(md)
        results.append(res)
        # the press against the reference spring
        x = EX.simulate_response(tp, up, st)
        F = np.maximum(0.0, k_r * (x - g_r) / (1.0 + k_r * s_a))
        rng = np.random.default_rng(int(seeds[2 * i + 1]))
        y_p = x - s_a * F + (rng.standard_normal(tp.size) * noise_um if noise_um else 0.0)
        x_m = ID.simulate_model(tp, up, md)
        F_r = k_r * (y_p - g_r)
        use = F_r > 0.2 * F_r.max()
        if not use.any() or F_r.max() <= 0.0:
            raise PiezoloopError(f"finger {i} did not reach the reference spring at "
                                 f"{g_r:g} µm with {u_c:g} V: raise u_V or lower gap_um")
        comp.append(float(np.sum((x_m[use] - y_p[use]) * F_r[use]) / np.sum(F_r[use] ** 2)))
    wall = _time.perf_counter() - t0
    experiment = len(stages) * (float(t[-1]) + float(tp[-1]))
    return HandCalibration(models=tuple(models), compliance_um_per_mN=float(np.mean(comp)),
                           finger_compliance_um_per_mN=tuple(comp),
                           identification=tuple(results), experiment_s=experiment,
                           wall_s=wall)


OBJECT_RADIUS_DRAWN_UM = 100.0
"""Radius of the object in the top view (the model needs none: contact is along each axis)."""


def _frame_times(result, n_frames):
    """Instants worth a frame: start, contacts, grasp, hold, release, end."""
    m, s = result.metrics, result.settings
    events = [0.0] + [c for c in m["contact_detected_s"] if c is not None]
    if m["grasp_start_s"] is not None:
        events.append(min(m["grasp_start_s"] + s["ramp_s"] + 0.1, s["release_s"]))
    events += [s["release_s"] + 0.5 * s["ramp_s"], float(result.t[-1])]
    events = sorted(e for e in set(events) if e <= result.t[-1])
    return events[:n_frames] if len(events) >= n_frames else events


def figures(result, n_frames=7):
    """The grasp's figures: {file name: matplotlib Figure}.

    ``hand_positions.png`` (tip positions and references), ``hand_forces.png``
    (true and estimated forces), ``hand_object.png`` (object position) and
    ``hand_frames.png`` (the hand seen from above at ``n_frames`` instants).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, colors = result.t, ("C0", "C1", "C2")
    m = result.metrics
    out = {}
    fig, ax = plt.subplots(figsize=(7, 4))
    for i in range(3):
        ax.plot(t, result.y[:, i], color=colors[i], label=f"finger {i} y")
        ax.plot(t, result.y_d[:, i], color=colors[i], ls="--", lw=0.8, label=f"finger {i} y_d")
        if m["contact_detected_s"][i] is not None:
            ax.axvline(m["contact_detected_s"][i], color=colors[i], ls=":", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("tip position (µm)")
    ax.set_title("Finger positions (dotted: contact detected)")
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    out["hand_positions.png"] = fig

    fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    for i in range(3):
        for ax in axes:
            ax.plot(t, result.force[:, i], color=colors[i], label=f"finger {i} true")
            ax.plot(t, result.force_hat[:, i], color=colors[i], ls="--", lw=0.8,
                    label=f"finger {i} estimated")
    F_d = m["force_mN"]
    axes[0].axhline(1.2 * F_d, color="k", ls=":", lw=0.8, label="1.2 F_d")
    axes[0].set_ylabel("force (mN)")
    axes[0].set_title("Contact forces: true (solid) and estimated from position (dashed)")
    axes[0].legend(fontsize=7, ncol=3)
    axes[1].axhspan(F_d * (1 - GRASP_BAND), F_d * (1 + GRASP_BAND), color="0.9")
    axes[1].set_ylim(F_d * 0.95, F_d * 1.05)
    axes[1].set_ylabel("force (mN), zoom ±5 %")
    axes[1].set_xlabel("t (s)")
    if result.settings.get("force_profile"):
        axes[1].set_ylim(0.0, 1.2 * F_d)
        axes[1].set_ylabel("force (mN)")
    flags = [f"{k}: {'not evaluated' if v is None else ('yes' if v else 'NO')}"
             for k, v in m["targets"].items()]
    if "force_estimate_valid" in m:
        flags.append(f"estimate valid: {m['force_estimate_valid']}")
        flags.append(f"sensor clipped: {m['sensor_clipped']}")
        flags.append("amplifier saturated (%): "
                     + str([round(v, 2) for v in m["amplifier_saturated_pct"]]))
    flags.append(f"false contact: {m['false_contact']}")
    axes[1].text(0.01, 0.02, "\n".join(flags), transform=axes[1].transAxes, fontsize=6,
                 va="bottom", family="monospace",
                 bbox=dict(facecolor="white", alpha=0.8, lw=0.5))
    fig.tight_layout()
    out["hand_forces.png"] = fig

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(t, result.object_xy[:, 0], label="x")
    ax.plot(t, result.object_xy[:, 1], label="y")
    ax.plot(t, np.hypot(result.object_xy[:, 0], result.object_xy[:, 1]), "k", lw=0.8,
            label="|p|")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("object position (µm)")
    ax.set_title(f"Object: largest |p| while grasped {m['object_displacement_um']:.3g} µm")
    ax.legend(fontsize=8)
    fig.tight_layout()
    out["hand_object.png"] = fig

    gaps = result.settings["gaps_um"]
    times = _frame_times(result, n_frames)
    fig, axes = plt.subplots(1, len(times), figsize=(2.4 * len(times), 2.8))
    R = OBJECT_RADIUS_DRAWN_UM
    for ax, tf in zip(axes, times):
        k = int(np.searchsorted(t, tf - 1e-12))
        k = min(k, t.size - 1)
        px, py = result.object_xy[k]
        ax.add_patch(plt.Circle((px, py), R, color="0.8"))
        for i in range(3):
            phi = math.radians(ANGLES_DEG[i])
            e = np.array([math.cos(phi), math.sin(phi)])
            tip = (R + gaps[i] - result.y[k, i]) * e
            base = tip + 60.0 * e
            ax.plot([tip[0], base[0]], [tip[1], base[1]], color=colors[i], lw=4)
            ax.text(*(base + 15 * e), f"{result.force[k, i]:.2f}", fontsize=7, ha="center",
                    color=colors[i])
        ax.set_xlim(-200, 200)
        ax.set_ylim(-200, 200)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"t = {t[k]:.3f} s", fontsize=8)
    fig.suptitle("The hand from above (force in mN at each finger)", fontsize=9)
    fig.tight_layout()
    out["hand_frames.png"] = fig
    return out


def _digital_lines(s):
    if s.get("sample_time") is None or "amplifier" not in s:
        return []
    a, se = s["amplifier"], s["sensor"]
    return [f"Digital loop (`piezoloop.digital`{', condition ' + s['condition'] if s['condition'] else ''}): "
            f"Ts {s['sample_time']:g} s, delay {s['delay_samples']} sample(s), sensor "
            f"{se['noise_um']:g} µm RMS, {se['bits']}-bit ADC over {se['range_um']} µm, "
            f"amplifier {a['u_min']:g}/{a['u_max']:g} V, slew {a['slew_V_per_ms']} V/ms, "
            f"{a['bits']}-bit DAC, modes {s['modes']} (Hz, zeta), creep {s['creep']}.", ""]


def summary_markdown(result):
    """A short Markdown report of one grasp: settings, per-finger table, targets."""
    from .report import markdown_table

    m, s = result.metrics, result.settings

    def num(v, fmt):
        return "n/a" if v is None else format(v, fmt)
    lines = ["# piezoloop hand: one grasp", "",
             f"Object stiffness {s['object_stiffness_mN_per_um']:.4g} mN/µm, damping "
             f"{s['object_damping']:.3g} mN s/µm, gaps {s['gaps_um']} µm, grasp force "
             f"{s['force_mN']:g} mN per finger, estimator `{s['estimator']}`, sensor noise "
             f"{s['noise_um']:g} µm RMS, support friction {s['friction_mN']:g} mN.", "",
             *_digital_lines(s),
             markdown_table(
                 [[i, num(m["contact_time_s"][i], ".4f"), num(m["contact_detected_s"][i], ".4f"),
                   num(None if m["detection_delay_s"][i] is None
                       else 1e3 * m["detection_delay_s"][i], ".2f"),
                   f"{m['peak_force_mN'][i]:.4f}", num(m["settling_time_s"][i], ".4f"),
                   num(m["force_error_pct"][i], ".3f")] for i in range(3)],
                 ["finger", "contact (s)", "detected (s)", "delay (ms)", "peak F (mN)",
                  "settling (s)", "force error (%)"])]
    lines += ["", f"Largest object displacement while grasped: "
              f"{m['object_displacement_um']:.4g} µm.", ""]
    if "force_estimate_valid" in m:
        lines += ["Limits: force estimate valid " + str(m["force_estimate_valid"])
                  + ", sensor clipped " + str(m["sensor_clipped"])
                  + ", amplifier saturated (% of samples) "
                  + str([round(v, 3) for v in m["amplifier_saturated_pct"]])
                  + ", false contact " + str(m["false_contact"]) + ".", ""]
    if "model_consistent" in m:
        lines += ["Models against the free approach: deficit x_m - y (µm) "
                  + str([None if d is None else round(d, 4) for d in m["approach_deficit_um"]])
                  + ", within the force budget " + str(m["model_consistent"]) + ".", ""]
    lines += [
              "Settling time: from the start of the force ramp (all fingers in contact) to "
              "the last exit from the ±2 % band; force error: largest |F - F_d| / F_d from "
              f"{s['settle_window_s']:g} s after the ramp's end to the release (outside a "
              "push's window; under a push each finger is scored against its required share "
              "F_d + (2/3) P.e_i, push_force_error_pct).", "",
              markdown_table([[name, "not evaluated" if ok is None else ("yes" if ok else "no")]
                              for name, ok in m["targets"].items()],
                             ["target", "met"], align="---")]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class ForceLoopAnalysis:
    """The grasp's force loop, linearised in contact, beside the finger's position loop.

    Attributes
    ----------
    L : control.TransferFunction
        Force loop gain broken at the force integrator (continuous time, 1/s).
    crossover_hz, phase_margin_deg, gain_margin : float
        Of L.
    first_mode_hz : float
        Lowest structural mode (nan without modes).
    gain_at_first_mode : float
        ``|L|`` at the first mode (the peak within ±5 %).
    position : piezoloop.analysis.LoopAnalysis
        The digital position loop of the finger with the condition's modes.
    """

    L: object
    crossover_hz: float
    phase_margin_deg: float
    gain_margin: float
    first_mode_hz: float
    gain_at_first_mode: float
    position: object


def force_loop(object_stiffness_mN_per_um=K_OB_DEFAULT, *, condition="realistic",
               assumed_stiffness_mN_per_um=K_OB_DEFAULT, force_gain=60.0, omega_force=600.0,
               finger=None, gains=None):
    """Bandwidth of the force loop against the first structural mode (docs/hand.md 6.3).

    Parameters
    ----------
    object_stiffness_mN_per_um : float
        k_ob, mN/µm.
    condition : {"realistic"}
        Digital condition (sample time, delay, modes, creep).
    assumed_stiffness_mN_per_um, force_gain, omega_force : float
        k_hat (mN/µm), K_F (1/s) and omega_f (1/s) of :func:`grasp`.
    finger : PlantParams, optional
        Stage of the position loop (default Table I set 1).
    gains : Gains, optional
        Digital law's gains (default ``DIGITAL_GAINS``).

    Returns
    -------
    ForceLoopAnalysis

    Notes
    -----
    In contact the estimate follows the tip, ``F_hat = k_c (y - g)`` with the
    object's stiffness seen at the tip ``k_c = k_ob`` (the compliance s_a is
    inside the free-motion model's prediction); the tip follows the
    reference through the position loop, ``y = T r`` with ``T = 1`` in the
    corrected law's band (its feedforward of ``x_d_dot``, ``x_d_ddot``), here
    the condition's modes ``M(s)`` and its delay ``exp(-(d + 1/2) Ts s)``
    (one sample plus the hold's half, a first-order Padé); the reference
    generator is ``G_r = omega_f^2 / (s + omega_f)^2`` and the integrator
    ``eta_dot = K_F (F_d - F_hat) / k_hat``. So

        L(s) = (K_F k_ob / k_hat) / s  G_r(s)  M(s)  exp(-(d + 1/2) Ts s),

    a crossover near ``K_F k_ob / k_hat`` rad/s. ``position`` is
    :func:`piezoloop.analysis.loop` of the finger with the condition's modes
    (not its creep): the inner loop the force loop sits in.
    """
    import control

    from . import analysis

    if condition not in CONDITIONS:
        raise PiezoloopError(f"condition must be one of {', '.join(CONDITIONS)}, "
                             f"got {condition!r}")
    cond = CONDITIONS[condition]
    k_ob = _positive("object_stiffness_mN_per_um", object_stiffness_mN_per_um)
    k_hat = _positive("assumed_stiffness_mN_per_um", assumed_stiffness_mN_per_um)
    K_F = _positive("force_gain", force_gain)
    w_f = _positive("omega_force", omega_force)
    Ts, d = cond["sample_time"], cond["delay_samples"]
    modes = DG._modes(cond["modes"])
    L = control.tf([K_F * k_ob / k_hat], [1.0, 0.0]) * control.tf([w_f * w_f],
                                                                  [1.0, 2.0 * w_f, w_f * w_f])
    for f, zeta in modes:
        w = 2.0 * math.pi * f
        L = L * control.tf([w * w], [1.0, 2.0 * zeta * w, w * w])
    num, den = control.pade((d + 0.5) * Ts, 1)
    L = L * control.tf(num, den)
    gm, pm, _, _, wgc, _ = control.stability_margins(L)
    f1 = min((f for f, _ in modes), default=math.nan)
    g1 = math.nan
    if math.isfinite(f1):
        w = 2.0 * math.pi * np.linspace(0.95 * f1, 1.05 * f1, 201)
        g1 = float(np.abs(L(1j * w)).max())
    # without the creep: its 10 s pole sits on the unit circle at this scale and
    # only makes the margins ill-conditioned; it is slow against every loop here
    position = analysis.loop(model=finger, gains=gains, sample_time=Ts, delay_samples=d,
                             modes=modes)
    return ForceLoopAnalysis(L=L, crossover_hz=float(wgc) / (2.0 * math.pi),
                             phase_margin_deg=float(pm), gain_margin=float(gm),
                             first_mode_hz=f1, gain_at_first_mode=g1, position=position)
