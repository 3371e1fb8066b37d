"""Parameter packs, the paper's Table I, validation and the boundedness class.

Notation: eq. (1) of Flores & Rakotondrabe (2021). ``d_p`` in µm/V,
``A_bw`` in µm/V, ``B_bw`` and ``G_bw`` in 1/V, ``tau`` in s.
"""

import math
import numbers
import tomllib
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple

import numpy as np

from . import _kernels as K


class PiezoloopError(ValueError):
    """Bad input from a user: the CLI prints it as one ``error:`` line."""


class BoucWenClassWarning(UserWarning):
    """A Bouc-Wen set outside the bounded class of Ikhouane and Rodellar."""


class PlantParams(NamedTuple):
    """Hammerstein plant of eq. (1): Bouc-Wen (1a) feeding (1b).

    Parameters
    ----------
    d_p : float
        Piezoelectric coefficient, initial slope (µm/V).
    A_bw : float
        Hysteresis amplitude (µm/V).
    B_bw, G_bw : float
        Hysteresis shape (1/V).
    tau : float
        Time constant of (1b), s; ``A = -1/tau``, ``B = 1/tau``.
    """

    d_p: float
    A_bw: float
    B_bw: float
    G_bw: float
    tau: float = 1e-3

    @property
    def A(self):
        """Pole of (1b), 1/s."""
        return -1.0 / self.tau

    @property
    def B(self):
        """Input gain of (1b), 1/s."""
        return 1.0 / self.tau

    def to_array(self):
        """``[d_p, A_bw, B_bw, G_bw, tau]``: the parameter vector (``monte_carlo``'s draws)."""
        return np.array([self.d_p, self.A_bw, self.B_bw, self.G_bw, self.tau], dtype=float)

    def record(self):
        """The kernels' plant record (``_kernels.BoucWenPlant``: ``A = -1/tau``, ``B = 1/tau``
        formed once), for ``plant_response``."""
        return K.bouc_wen_record(self.d_p, self.A_bw, self.B_bw, self.G_bw, self.tau)

    # --- the hysteresis-model interface (``piezoloop.models``) ---------------
    kind = "bouc-wen"
    n_states = 1
    """States of the model in the plant block: ``h`` (µm)."""
    state_names = ("h",)

    def kernel_pack(self):
        """``[A, B, d_p, A_bw, B_bw, G_bw]``, the kernels' PK_* layout."""
        return np.array([-1.0 / self.tau, 1.0 / self.tau, self.d_p, self.A_bw, self.B_bw,
                         self.G_bw], dtype=float)

    def rate(self, h, u, u_dot):
        """h_dot of eq. (1a) (µm/s), NumPy, vectorised; ``u`` is unused."""
        h, u_dot = np.asarray(h, dtype=float), np.asarray(u_dot, dtype=float)
        return self.A_bw * u_dot - self.B_bw * np.abs(u_dot) * h - self.G_bw * u_dot * np.abs(h)

    def branch_slopes(self, h):
        """dv/du of the lumped input v = d_p u - h on the rising and falling branches (µm/V).

        ``b(+-) = d_p - A_bw +- B_bw h + G_bw |h|``; the corrected law divides by
        the one of the sign of u_dot (docs/corrected-law.md).
        """
        h = np.asarray(h, dtype=float)
        base = self.d_p - self.A_bw + self.G_bw * np.abs(h)
        return base + self.B_bw * h, base - self.B_bw * h

    def boundedness(self):
        """:func:`boundedness_class` of this set."""
        return boundedness_class(self)

    def initial_state(self, h0=0.0):
        """The model's state with ``h = h0`` (µm)."""
        return np.array([float(h0)])

    def sampled_part(self, initial, model, n_linear):
        """The sampled plant's part of this model (``digital.plant_record``): ``(fields,
        own, h, ps_extra)``: (1a)'s parameters and d_p as fields of the record, h(0)."""
        return ({"d_p": self.d_p, "A_bw": self.A_bw, "B_bw": self.B_bw, "G_bw": self.G_bw},
                np.zeros(0), float(initial.h), np.zeros(0))


TABLE_I = {
    1: PlantParams(d_p=1.0773, A_bw=0.40648, B_bw=0.00833, G_bw=0.00833),
    2: PlantParams(d_p=1.6, A_bw=0.9, B_bw=0.008, G_bw=0.0),
    3: PlantParams(d_p=10.0, A_bw=0.4297, B_bw=0.03438, G_bw=-0.002865),
    4: PlantParams(d_p=0.2, A_bw=0.2, B_bw=-0.002, G_bw=0.04),
}
"""Table I of the paper, with tau = 0.001 s (Section V): ``{set: PlantParams}``.

=====  ======  =======  ========  =========
set    d_p     A_bw     B_bw      G_bw
=====  ======  =======  ========  =========
1      1.0773  0.40648  0.00833   0.00833
2      1.6     0.9      0.008     0.0
3      10.0    0.4297   0.03438   -0.002865
4      0.2     0.2      -0.002    0.04
=====  ======  =======  ========  =========

d_p and A_bw in µm/V, B_bw and G_bw in 1/V. Set 4 lies outside the bounded Bouc-Wen class
(:func:`boundedness_class`).
"""


class Gains(NamedTuple):
    """Controller and observer gains.

    Parameters
    ----------
    k_1 : float
        Published law (12)/(21): gain of the square-root term sgn(e) sqrt|e|,
        e = h_hat - h_d.
    k_2 : float
        Published law (12)/(21): gain of the linear term in e = h_hat - h_d.
    kappa_1 : float
        Gain of the virtual control (8), 1/s (both controllers).
    theta : float
        Observer parameter of (3)-(4), 1/s.
    kappa_I : float
        Integral gain of the corrected outer loop, 1/s^2.
    lambda_ : float
        Rate of the corrected inner loop, 1/s.
    b_min : float
        Floor on the estimated input gain dv/du of the corrected law, µm/V.
    h_sat : float
        Saturation of h_hat seen by the laws (Remark 1), µm; 0 disables it.
    dither_V : float
        Amplitude of the corrected law's dither (C7), V; 0 disables it. It acts
        only where the other branch's slope falls below ``b_warn``.
    dither_hz : float
        Frequency of the corrected law's dither, Hz.
    b_warn : float
        Slope of the other branch (µm/V) below which the dither starts.
    internal_model_rate : float
        ``corrected-notch`` and ``corrected-preview`` (sampled-data) only: the rate g
        (1/s) of the internal model of the reference's lines (step (3i), docs/digital.md
        section 10); 0 disables it.
    internal_model_hz : float
        The internal model's fundamental, Hz (its harmonics up to
        ``digital.INTERNAL_MODEL_MAX_HZ``); 0: the reference's own lines (a periodic
        reference's harmonics, a multi-sine's lines).
    dob_hz : float
        ``corrected-notch`` (sampled-data) only: the bandwidth (Hz) of its disturbance
        observer of the lumped model error (step (1d), docs/digital.md section 15); 0
        disables it.
    two_dof : float
        ``corrected-notch`` (sampled-data) only: 1 inverts the reference's share of the
        law's rate on the feedforward's own model path, the residual on the law's slope (a
        two-degree-of-freedom form, step (3f), docs/digital.md section 17); 0 (default) off.
    observer_mid_y : float
        ``corrected-notch`` (sampled-data) only: 1 holds the sample's mean measurement
        ``(y_{k-1} + y_k) / 2`` in the observer (4)'s step instead of ``y_{k-1}`` (step
        (1y), docs/digital.md section 16); 0 (default) the ZOH of (4) as derived.
    dac_shaping : float
        ``corrected-notch`` (sampled-data) only: 1 requantises the command to the DAC's
        codes with its quantisation error fed back so that the error's spectrum has zeros
        at the notched mode (a noise-shaping quantiser, step (4q), docs/digital.md section
        18); it acts only where the controller's amplifier model has a DAC (``bits``);
        0 (default) off.
    ref_slew : float
        ``corrected-notch`` (sampled-data) only: the fraction of the amplifier's slew limit
        (> 0) the law's reference may ask for; the reference is rate-limited at that fraction
        times the model's slope (a feasible-reference governor, step (3g), docs/digital.md
        section 19); 0 (default) off.
    slew_hold : float
        ``corrected-notch`` (sampled-data) only: 1 holds the disturbance observer and the
        internal model after a sample where the slew clamp cut the law's rate (step (4h),
        docs/digital.md section 19); 0 (default) off.
    pre_reverse : float
        ``corrected-notch`` (sampled-data) only: where the reference comes to rest after a
        move ``D``, the law's reference overshoots by ``pre_reverse D`` along a raised cosine
        of ``pre_reverse_ms`` and returns (step (3v), docs/digital.md section 19); 0
        (default) off.
    pre_reverse_ms : float
        The pre-reversal's duration, ms (> 0).

    Notes
    -----
    A shim for user code, kept on purpose (issue 16: "keep a shim only where user code
    needs it"). Each law owns its gains type (``laws.CorrectedGains``, ``PublishedGains``,
    ``PublishedAsCodedGains``, ``OpenLoopGains``), and only that type reaches the kernels
    (``Scenario.law_gains`` -> ``Law.params`` -> ``_kernels.LawGains``); this bag repeats
    every law's fields so that ``pl.simulate(gains=pl.Gains(...))``, the flat keywords
    (``simulate(kappa_1=...)``), ``Scenario.gains``, the CLI's gain flags and the examples
    keep working. New code passes the law's own type (``pl.simulate(gains=CorrectedGains(
    ...))``); removing this class would break the calls above, so it stays.
    """

    k_1: float = 20.0
    k_2: float = 15.0
    kappa_1: float = 500.0
    theta: float = 100.0
    kappa_I: float = 62500.0
    lambda_: float = 5000.0
    b_min: float = 1e-2
    h_sat: float = 0.0
    dither_V: float = 0.05
    dither_hz: float = 500.0
    b_warn: float = 0.1
    internal_model_rate: float = 0.0
    internal_model_hz: float = 0.0
    dob_hz: float = 0.0
    two_dof: float = 0.0
    observer_mid_y: float = 0.0
    ref_slew: float = 0.0
    slew_hold: float = 0.0
    pre_reverse: float = 0.0
    pre_reverse_ms: float = 10.0
    dac_shaping: float = 0.0


class InitialConditions(NamedTuple):
    """Initial plant and observer states (µm) and voltage (V).

    The paper (Section V): plant ``[x, h] = [3, -2]``, observer at zero.
    """

    x: float = 3.0
    h: float = -2.0
    x_hat: float = 0.0
    h_hat: float = 0.0
    u: float = 0.0

    def to_state(self):
        z = np.zeros(K.N_STATE)
        z[K.Z_X], z[K.Z_H] = self.x, self.h
        z[K.Z_X_HAT], z[K.Z_H_HAT] = self.x_hat, self.h_hat
        z[K.Z_U] = self.u
        return z


class Reference(NamedTuple):
    """Sinusoidal reference ``y_d = offset + amplitude sin(2 pi f t + phase)``.

    The paper's: 80 µm at 0.1 Hz.
    """

    amplitude: float = 80.0
    frequency: float = 0.1
    offset: float = 0.0
    phase: float = 0.0


class Disturbance(NamedTuple):
    """``delta_x(t)`` and ``delta_h(t)`` as offset + amplitude sin(omega t + phase).

    ``delta_x`` enters (1b) and ``delta_h`` enters (1a), so both are rates
    (µm/s) in the equations although the paper quotes them in µm.
    """

    x_offset: float = 0.0
    x_amplitude: float = 0.0
    x_omega: float = 0.0
    x_phase: float = 0.0
    h_offset: float = 0.0
    h_amplitude: float = 0.0
    h_omega: float = 0.0
    h_phase: float = 0.0

    def to_array(self):
        return np.array(self, dtype=float)

    def __call__(self, t):
        """(delta_x, delta_h) at times ``t``."""
        t = np.asarray(t, dtype=float)
        dx = self.x_offset + self.x_amplitude * np.sin(self.x_omega * t + self.x_phase)
        dh = self.h_offset + self.h_amplitude * np.sin(self.h_omega * t + self.h_phase)
        return dx, dh


DISTURBANCES = {
    "none": Disturbance(),
    "paper": Disturbance(x_offset=30.0, h_amplitude=25.0, h_omega=1.0),
}
"""Section V: none, or delta_x = 30 and delta_h = 25 sin(t)."""


def real(name, value, *, finite=True, minimum=None, strict=False):
    """``value`` as a float when it is a real number; PiezoloopError naming ``name``.

    Accepted: ``int``, ``float``, NumPy integer and floating scalars and 0-d
    arrays (anything registered as :class:`numbers.Real`). Refused: ``bool``
    (a flag, not a number), strings, ``None``, arrays with elements, NaN
    (always: no comparison with it holds, so no bound could refuse it), and,
    with ``finite``, infinities. ``minimum`` is a lower bound, exclusive
    with ``strict``.
    """
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise PiezoloopError(f"{name} must be a number, got {_describe(value)}")
    try:
        value = float(value)
    except (OverflowError, ValueError):
        raise PiezoloopError(f"{name} must be a finite number, got {value!r}") from None
    if finite and not math.isfinite(value):
        raise PiezoloopError(f"{name} must be finite, got {value}")
    if math.isnan(value):
        raise PiezoloopError(f"{name} must be a number (inf allowed), got nan")
    if minimum is not None and (value <= minimum if strict else value < minimum):
        raise PiezoloopError(f"{name} must be {'>' if strict else '>='} {minimum:g}, "
                             f"got {value:g}")
    return value


def integer(name, value, *, minimum=None, maximum=None):
    """``value`` as an int when it is an integer; PiezoloopError naming ``name``.

    Accepted: ``int`` and NumPy integer scalars (:class:`numbers.Integral`).
    Refused: ``bool``, floats (``1.7`` is not truncated, ``2.0`` is refused
    too: a count is written as an integer), strings, ``None``.
    """
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iu":
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise PiezoloopError(f"{name} must be an integer, got {_describe(value)}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise PiezoloopError(f"{name} must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise PiezoloopError(f"{name} must be <= {maximum}, got {value}")
    return value


def to_pack(name, value, cls):
    """A ``cls`` NamedTuple from an instance or a mapping of its fields.

    A :class:`collections.abc.Mapping` gives ``cls(**value)`` with the
    defaults for absent fields; an unknown key is a PiezoloopError naming it
    and the accepted ones. Anything else (a plain tuple, a list) is a
    TypeError naming ``name``. Field values are not checked here.
    """
    if isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        unknown = [k for k in value if k not in cls._fields]
        if unknown:
            raise PiezoloopError(f"{name}: unknown key(s) {', '.join(map(repr, unknown))}; "
                                 f"{cls.__name__} has {', '.join(cls._fields)}")
        return cls(**value)
    raise TypeError(f"{name} must be a {cls.__name__} or a mapping of its fields, got "
                    f"{type(value).__name__}")


def _describe(value):
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{type(value).__name__} {text}"


_finite = real
"""Former name of :func:`real` (kept for the modules that import it)."""


def validate_plant(p):
    """Check a plant pack (or a mapping of its fields); returns it with floats.

    Raises PiezoloopError naming the parameter.
    """
    p = to_pack("params", p, PlantParams)
    vals = {name: real(name, getattr(p, name)) for name in PlantParams._fields}
    if vals["tau"] <= 0.0:
        raise PiezoloopError(
            f"tau must be > 0 (got {vals['tau']}): B = 1/tau would be infinite or negative, "
            "and with B = 0 the system is unobservable (Lemma 1)")
    return PlantParams(**vals)


INTERNAL_MODEL_LAWS = ("corrected-notch", "corrected-preview")
"""The laws with the internal model of the reference (``Gains.internal_model_rate``)."""
INTERNAL_MODEL_FIELDS = ("internal_model_rate", "internal_model_hz", "dob_hz", "two_dof",
                         "observer_mid_y", "ref_slew", "slew_hold", "pre_reverse",
                         "pre_reverse_ms", "dac_shaping")
"""The :class:`Gains` fields of the sampled laws' internal model (and of
``corrected-notch``'s disturbance observer, ``dob_hz``, feedforward, ``two_dof``, and
its observer's measurement hold, ``observer_mid_y``, and its DAC's noise shaping,
``dac_shaping``) only: no continuous law
(``piezoloop.laws``) has them, so the command line has no flag for them (set them through
``pl.simulate``, ``pl.Controller`` or ``gains=``)."""


def validate_gains(g, controller):
    """Check gains (or a mapping of them) for a controller; raises PiezoloopError naming the parameter."""
    g = to_pack("gains", g, Gains)
    vals = {name: real(name, getattr(g, name)) for name in Gains._fields}
    if vals["theta"] <= 0.0:
        raise PiezoloopError(f"theta must be > 0 (got {vals['theta']}): S of eq. (3) is "
                             "positive definite only for theta > 0")
    for name in ("dither_V", "dither_hz", "b_warn"):
        if vals[name] < 0.0:
            raise PiezoloopError(f"{name} must be >= 0 (got {vals[name]})")
    if vals["h_sat"] < 0.0:
        raise PiezoloopError(f"h_sat must be >= 0 (got {vals['h_sat']}); 0 disables it")
    for name in ("internal_model_rate", "internal_model_hz", "dob_hz", "ref_slew"):
        if vals[name] < 0.0:
            raise PiezoloopError(f"{name} must be >= 0 (got {vals[name]}); 0 disables it")
    if vals["internal_model_rate"] != 0.0 and controller not in INTERNAL_MODEL_LAWS:
        raise PiezoloopError(f"internal_model_rate is an option of the sampled-data laws "
                             f"{' and '.join(INTERNAL_MODEL_LAWS)}, not of {controller!r}")
    if vals["dob_hz"] != 0.0:
        if controller != "corrected-notch":
            raise PiezoloopError(f"dob_hz (the disturbance observer) is an option of the "
                                 f"sampled-data law corrected-notch, not of {controller!r}")
        if not vals["kappa_I"] > 0.0:
            raise PiezoloopError(f"dob_hz needs kappa_I > 0 (got {vals['kappa_I']}): the "
                                 "estimate enters v_d through the integral's gain")
    for name, what in (("ref_slew", "the feasible-reference governor"),
                       ("pre_reverse", "the pre-reversal")):
        if vals[name] != 0.0 and controller != "corrected-notch":
            raise PiezoloopError(f"{name} ({what}) is an option of the sampled-data law "
                                 f"corrected-notch, not of {controller!r}")
    if not vals["pre_reverse_ms"] > 0.0:
        raise PiezoloopError(f"pre_reverse_ms must be > 0 (got {vals['pre_reverse_ms']})")
    for name, what in (("two_dof", "the two-degree-of-freedom feedforward"),
                       ("observer_mid_y", "the observer's mean measurement"),
                       ("slew_hold", "the hold after the slew clamp"),
                       ("dac_shaping", "the DAC's noise shaping")):
        # corrected-notch's switches (steps (3f), (1y), (4h), (4q)): 0 or 1, and that law's only
        if vals[name] not in (0.0, 1.0):
            raise PiezoloopError(f"{name} must be 0 or 1 (got {vals[name]})")
        if vals[name] != 0.0 and controller != "corrected-notch":
            raise PiezoloopError(f"{name} ({what}) is an option of the sampled-data law "
                                 f"corrected-notch, not of {controller!r}")
    if controller in ("corrected",) + INTERNAL_MODEL_LAWS:
        if vals["b_min"] <= 0.0:
            raise PiezoloopError(f"b_min must be > 0 (got {vals['b_min']}): it is the divisor "
                                 "floor of the corrected law")
        for name in ("kappa_1", "lambda_"):
            if vals[name] <= 0.0:
                raise PiezoloopError(f"{name.rstrip('_')} must be > 0 (got {vals[name]})")
        if vals["kappa_I"] < 0.0:
            raise PiezoloopError(f"kappa_I must be >= 0 (got {vals['kappa_I']})")
    return Gains(**vals)


def check_law_divisors(model, controller):
    """Reject parameters that put a zero in a divisor of the chosen law."""
    if controller in ("published", "published-as-coded") and model.A_bw == 0.0:
        raise PiezoloopError(f"A_bw must be nonzero for the {controller} law: eq. (21) "
                             "divides by A_bw")


def boundedness_class(p):
    """Classify a Bouc-Wen set against Ikhouane and Rodellar's bounded class.

    Returns
    -------
    dict
        ``bounded`` (bool): whether A_bw > 0, B_bw + G_bw > 0 and
        B_bw - G_bw >= 0 all hold; ``h_bound`` (µm/V * V): the bound
        ``A_bw / (B_bw + G_bw)`` on ``|h|`` reached from ``|h(0)|`` below it, or None;
        ``violations``: the conditions that fail; ``warning``: what can happen.

    Notes
    -----
    For the classical model (n = 1) with A_bw > 0, B_bw + G_bw > 0 and
    B_bw - G_bw >= 0, ``|h(t)| <= max(|h(0)|, A_bw/(B_bw + G_bw))`` for every
    input (Ikhouane & Rodellar, "On the hysteretic Bouc-Wen model", Nonlinear
    Dyn. 42, 2005). With B_bw - G_bw < 0, a branch on which u_dot and h have
    opposite signs has slope ``dh/du = A_bw - (G_bw - B_bw)|h|``, which turns
    negative once ``|h| > A_bw/(G_bw - B_bw)``: h then runs away as u grows,
    although the input is bounded.
    """
    A_bw, B_bw, G_bw = float(p.A_bw), float(p.B_bw), float(p.G_bw)
    violations = []
    if not A_bw > 0.0:
        violations.append("A_bw > 0")
    if not B_bw + G_bw > 0.0:
        violations.append("B_bw + G_bw > 0")
    if not B_bw - G_bw >= 0.0:
        violations.append("B_bw - G_bw >= 0")
    bounded = not violations
    h_bound = A_bw / (B_bw + G_bw) if bounded else None
    warning = None
    if not bounded:
        what = []
        if "B_bw - G_bw >= 0" in violations and A_bw > 0 and B_bw + G_bw > 0:
            h_turn = A_bw / (G_bw - B_bw)
            what.append(
                f"where u_dot and h have opposite signs the slope dh/du = A_bw - (G_bw - B_bw)|h| "
                f"turns negative beyond |h| = {h_turn:.4g}, so a large enough bounded input can "
                "drive h without bound")
        if "B_bw + G_bw > 0" in violations:
            what.append("h has no saturation (B_bw + G_bw <= 0): a monotone input drives it "
                        "past any bound as the input grows")
        if "A_bw > 0" in violations:
            what.append("the loop runs clockwise or degenerates (A_bw <= 0)")
        warning = ("Bouc-Wen set outside the bounded class (fails " + ", ".join(violations)
                   + "): " + "; ".join(what))
    return {"bounded": bounded, "h_bound": h_bound, "violations": violations, "warning": warning}


def warn_if_unbounded(p, stacklevel=3):
    """Issue a BoucWenClassWarning when ``p`` is outside the bounded class."""
    cls = boundedness_class(p)
    if not cls["bounded"]:
        warnings.warn(cls["warning"], BoucWenClassWarning, stacklevel=stacklevel)
    return cls


def set_number(number):
    """Validate a Table I set number: an integer 1 to 4 (NumPy integers too; no bool, no 1.7)."""
    try:
        number = integer("set", number, minimum=1, maximum=len(TABLE_I))
    except PiezoloopError:
        raise PiezoloopError(f"set must be one of 1, 2, 3, 4 (Table I), got {number!r}") from None
    return number


def plant_from_set(number):
    """Table I set ``number`` (1 to 4)."""
    return TABLE_I[set_number(number)]


def validate_finite_pack(pack, label):
    """Every field of a NamedTuple pack finite; the message names the field.

    Returns the pack with its fields as floats (NumPy scalars converted).
    """
    return type(pack)(*(real(f"{label} {name}", value)
                        for name, value in zip(pack._fields, pack)))


class ParamsFile(NamedTuple):
    """What a parameter file holds: the plant and the state of its recording.

    Parameters
    ----------
    plant : PlantParams
    h0 : float or None
        Hysteresis state h at the start of the identification record, µm
        (None when the file has none).
    y_offset : float or None
        Sensor offset, µm: the sensor reads ``y = x + y_offset`` (None when
        the file has none).
    """

    plant: PlantParams
    h0: float | None = None
    y_offset: float | None = None


PARAMS_FILE_KEYS = ("d_p", "A_bw", "B_bw", "G_bw", "tau", "h0", "y_offset")
"""Top-level keys of a parameter file; ``warnings`` (a list of strings) and tables
(``[fit]``, ``[standard_errors]``, ...) written by ``identify`` are metadata."""


def load_params_file(path):
    """Read a TOML parameter file: ``d_p, A_bw, B_bw, G_bw`` [, ``tau, h0, y_offset``].

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    ParamsFile
        The plant (d_p, A_bw in µm/V; B_bw, G_bw in 1/V; tau in s) and the
        recording's ``h0`` and ``y_offset`` (µm) when present.

    Raises
    ------
    PiezoloopError
        Missing file, invalid TOML, a missing or unknown key, a value that
        is not a finite number (booleans and strings included), tau <= 0.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise PiezoloopError(f"params file not found: {path}") from None
    except IsADirectoryError:
        raise PiezoloopError(f"params file {path} is a directory") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PiezoloopError(f"cannot read params file {path}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise PiezoloopError(f"params file {path} is not valid TOML: {exc}") from None
    required = ("d_p", "A_bw", "B_bw", "G_bw")
    missing = [k for k in required if k not in data]
    if missing:
        raise PiezoloopError(f"params file {path} misses key(s): {', '.join(missing)}")
    # identification adds tables (fit metrics, standard errors) and a list of
    # warnings: metadata, not parameters
    unknown = sorted(k for k in data if k not in PARAMS_FILE_KEYS and not isinstance(data[k], dict)
                     and not (k == "warnings" and isinstance(data[k], list)))
    if unknown:
        raise PiezoloopError(f"params file {path} has unknown key(s): {', '.join(unknown)}; "
                             f"known: {', '.join(PARAMS_FILE_KEYS)}")
    try:
        vals = {k: real(k, data[k]) for k in PARAMS_FILE_KEYS if k in data}
        plant = validate_plant(PlantParams(**{k: vals[k] for k in required},
                                           tau=vals.get("tau", 1e-3)))
    except PiezoloopError as exc:
        raise PiezoloopError(f"params file {path}: {exc}") from None
    return ParamsFile(plant=plant, h0=vals.get("h0"), y_offset=vals.get("y_offset"))


def load_params(path):
    """The plant of a TOML parameter file (see :func:`load_params_file`)."""
    return load_params_file(path).plant
