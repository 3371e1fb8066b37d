"""Scenario files: one TOML file holds everything a run needs.

``load_scenario(path)`` reads a file with the tables

- ``[plant]``: ``set = N`` (Table I), ``file = "p.toml"`` (a parameter file,
  relative to the scenario file), or ``kind = "bouc-wen"`` and the model's keys;
- ``[model]``: the controller's and observer's Bouc-Wen model, same keys
  (default: the plant);
- ``[controller]``: ``kind`` (corrected | published | published-as-coded | open-loop) and that law's
  gains, the fields of its gain type in :data:`piezoloop.laws.LAWS`
  (``lambda`` for ``lambda_``; the open loop's are ``u_amplitude`` (V),
  ``u_frequency`` (Hz) and ``theta``); another law's gain is an error;
- ``[reference]``: ``kind`` (sine | multisine | triangle | steps | constant |
  sampled | file) and the signal's fields (:mod:`piezoloop.signals`);
- ``[disturbance]``: ``name = "none" | "paper"``, or ``x`` and ``h``, each a
  number (µm/s) or a sub-table ``[disturbance.x]`` with a signal kind;
- ``[initial]``: the fields of :class:`~piezoloop.params.InitialConditions`;
- ``[identification]``: the record of a stage file (``piezoloop identify --modes``): keys
  checked, values not used;
- ``[run]``: ``t_end``, ``dt``, ``solver``, ``record_dt``, ``rtol``, ``atol``.

Every table and key is optional; missing ones take the defaults of
:func:`piezoloop.simulate`. Unknown tables and keys, wrong types and bad
values are :class:`~piezoloop.params.PiezoloopError` naming the file, the table
and the key. The result is a frozen :class:`ScenarioFile`; its
:meth:`~ScenarioFile.simulate_kwargs` are the keyword arguments of
:func:`piezoloop.simulate`, and :meth:`~ScenarioFile.run` calls it.
"""

import dataclasses
import inspect
import math
import re
import tomllib
import types
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .params import (
    DISTURBANCES, TABLE_I, Gains, InitialConditions, PiezoloopError, PlantParams,
    Reference, load_params_file, validate_finite_pack, validate_gains,
)
from . import digital, models, sampled
from .laws import LAWS, gain_fields
from .laws import gain_key  # noqa: F401  (re-exported: the TOML key of a gain field)
from .digital import (
    BASELINE_KINDS, DIGITAL_GAINS, LAW_KINDS, PRINTED_LAW_KINDS, SAMPLED_ONLY_LAW_KINDS,
    Amplifier, Sensor,
)
from .params import set_number as validate_set_number
from .signals import SIGNALS, Sampled, Sine
from .api import CONTROLLERS, SOLVERS, _check_run_options
from .api import run as _run

TABLES = ("plant", "model", "controller", "reference", "disturbance", "initial", "run",
          "sensor", "amplifier", "stage", "identification")
"""``[identification]`` is the record ``piezoloop identify --modes/--creep --out`` leaves
(:data:`IDENTIFICATION_KEYS`): its keys are checked, its values are not used, so that a
stage file is itself a scenario file of the identified stage."""
IDENTIFICATION_KEYS = ("hysteresis", "y_offset", "warnings", "standard_errors", "fit",
                       "validation", "candidates")
RUN_KEYS = ("t_end", "dt", "solver", "record_dt", "rtol", "atol")
SAMPLED_KEYS = ("sample_time", "delay_samples")
"""``[run]`` keys of the sampled-data loop (:func:`piezoloop.sampled.simulate_sampled`)."""
SAMPLED_DEFAULTS = {"sample_time": 0.0, "delay_samples": inspect.signature(
    sampled.simulate_sampled).parameters["delay_samples"].default}
"""``sample_time = 0``: the continuous loop; ``> 0``: the sampled one."""
STAGE_KEYS = {"modes": ("f_hz", "zeta"), "creep": ("gain", "time_constant_s")}
"""``[stage]`` keys: arrays of pairs (:func:`piezoloop.digital.linear_plant`)."""
BLOCKS = {"sensor": Sensor, "amplifier": Amplifier}
"""Tables holding one digital block each: their keys are the block's fields."""
CONDITIONS = {"realistic": digital.REALISTIC}
"""Named sampled-data conditions (``simulate --condition``)."""
SAMPLED_CONTROLLERS = LAW_KINDS + BASELINE_KINDS
"""Controller kinds of the sampled loop (``sample_time > 0``)."""
ALL_CONTROLLERS = tuple(CONTROLLERS) + SAMPLED_ONLY_LAW_KINDS + BASELINE_KINDS
_RUN_SIGNATURE = inspect.signature(_run).parameters
RUN_DEFAULTS = {k: _RUN_SIGNATURE[k].default for k in RUN_KEYS}
"""Defaults of ``[run]``: those of :func:`piezoloop.api.run`."""
DEFAULT_REFERENCE = Sine(**Reference()._asdict())
"""The paper's reference, 80 µm at 0.1 Hz (:class:`~piezoloop.params.Reference`)."""
FILE_KEYS = {"path": "string", "column": "string", "time_column": "string"}
FILE_DEFAULTS = {"time_column": "t_s"}


def default_open_loop_amplitude(plant, set_number=None):
    """The amplitude reaching 80 µm; for a set that diverges first, the one that diverged.

    Sets outside the bounded Bouc-Wen class (Table I set 4) diverge in open
    loop before their output reaches the paper's peak; the run at the
    diverging amplitude is then the honest result, with a warning.
    """
    import warnings
    from .reproduce import PAPER_PEAK_UM, OpenLoopDiverged, open_loop_amplitude

    try:
        return open_loop_amplitude(plant)
    except OpenLoopDiverged as exc:
        name = f"set {set_number}" if set_number is not None else "this plant"
        warnings.warn(f"the open loop of {name} diverges before its output reaches "
                      f"{PAPER_PEAK_UM:g} µm; running at {exc.amplitude:.4g} V, where it "
                      "diverged (--u-amplitude chooses another)", stacklevel=2)
        return exc.amplitude


def model_kinds():
    """Hysteresis model classes by the ``kind`` a ``[plant]`` table names
    (:data:`piezoloop.models.KINDS`)."""
    return dict(models.KINDS)


GAIN_KEYS = {gain_key(n): n for n in gain_fields()}
"""``[controller]`` key -> gain field, over every law (:func:`piezoloop.laws.gain_fields`)."""


# --- field documentation, for the template and the CLI help --------------------------------

def field_docs(cls):
    """First sentence of each parameter's description in a numpydoc ``Parameters`` section.

    ``k_1, k_2 : float`` entries give both names the same text.
    """
    doc = inspect.cleandoc(cls.__doc__ or "")
    m = re.search(r"^Parameters\n-+\n(.*?)(?:\n\S[^\n]*\n-+\n|\Z)", doc, re.S | re.M)
    out = {}
    if not m:
        return out
    names, text = [], []

    def flush():
        sentence = " ".join(text).strip()
        for n in names:
            out[n] = sentence
    for line in m.group(1).splitlines():
        if line and not line[0].isspace():
            flush()
            names, text = [n.strip() for n in line.split(":")[0].split(",")], []
        elif line.strip():
            text.append(line.strip())
    flush()
    return {k: v.replace("``", "") for k, v in out.items()}


# --- the parsed file ---------------------------------------------------------------------------

@dataclass(frozen=True)
class ScenarioFile:
    """Everything one run needs, as read from a scenario file.

    Attributes
    ----------
    plant : PlantParams
        The true plant.
    set_number : int or None
        Its Table I set, None for other parameters.
    model : PlantParams or None
        The controller's and observer's model; None means the plant.
    controller : {"corrected", "published", "published-as-coded", "open-loop"}
    gains : Gains
    u_amplitude : float or None
        Open loop: voltage amplitude, V; None: the one whose output peaks at
        80 µm at 0.1 Hz.
    u_frequency : float
        Open loop: voltage frequency, Hz.
    reference : signal
        ``y_d`` (µm), any object of :mod:`piezoloop.signals`.
    disturbance : {"none", "paper"}
        Named disturbance, used when ``disturbance_x`` and ``disturbance_h``
        are both None.
    disturbance_x, disturbance_h : signal, float or None
        ``delta_x``, ``delta_h`` of (1b), (1a), µm/s.
    initial : InitialConditions
    y_offset : float or None
        Sensor offset, µm: the sensor reads ``y = x + y_offset``
        (:func:`piezoloop.api.with_sensor_offset`), as a parameter file
        from ``identify`` states it; None or 0: none.
    t_end, dt, solver, record_dt, rtol, atol
        Run options of :func:`piezoloop.api.run` (s, s, name, s, -, -).
    sample_time : float
        Ts, s; 0: the continuous loop, > 0: the sampled-data loop
        (:func:`piezoloop.sampled.simulate_sampled`; ``dt``, ``solver``,
        ``record_dt``, ``rtol``, ``atol`` do not apply).
    delay_samples : int
        Samples between a command and its application (sampled loop).
    sensor : Sensor or None
    amplifier : Amplifier or None
        Sampled loop: ADC and DAC/amplifier; None: ideal.
    modes, creep : tuple of (float, float)
        Sampled loop: structural modes ``(f_hz, zeta)`` and creep branches
        ``(gain, time_constant_s)`` of the stage.
    source : str or None
        The file it was read from (not compared).

    Notes
    -----
    ``gains=None`` (the default) takes the loop's defaults: the paper's
    (:class:`~piezoloop.params.Gains`) for ``sample_time = 0``,
    :data:`~piezoloop.digital.DIGITAL_GAINS` for ``sample_time > 0``.
    """

    plant: PlantParams = TABLE_I[1]
    set_number: int | None = 1
    model: PlantParams | None = None
    controller: str = "corrected"
    gains: Gains | None = None
    u_amplitude: float | None = None
    u_frequency: float = 0.1
    reference: object = DEFAULT_REFERENCE
    disturbance: str = "none"
    disturbance_x: object = None
    disturbance_h: object = None
    initial: InitialConditions = InitialConditions()
    y_offset: float | None = None
    t_end: float = RUN_DEFAULTS["t_end"]
    dt: float = RUN_DEFAULTS["dt"]
    solver: str = RUN_DEFAULTS["solver"]
    record_dt: float | None = RUN_DEFAULTS["record_dt"]
    rtol: float = RUN_DEFAULTS["rtol"]
    atol: float = RUN_DEFAULTS["atol"]
    sample_time: float = SAMPLED_DEFAULTS["sample_time"]
    delay_samples: int = SAMPLED_DEFAULTS["delay_samples"]
    sensor: Sensor | None = None
    amplifier: Amplifier | None = None
    modes: tuple = ()
    creep: tuple = ()
    source: str | None = field(default=None, compare=False)

    def __post_init__(self):
        if self.gains is None:
            object.__setattr__(self, "gains", default_gains(self.sample_time, self.controller))

    @property
    def sampled(self):
        """Whether this is the sampled-data loop (``sample_time > 0``)."""
        return bool(self.sample_time)

    def check(self):
        """Raise PiezoloopError where the options do not fit the loop; returns self."""
        if self.sampled:
            if self.controller not in SAMPLED_CONTROLLERS:
                raise PiezoloopError(f"controller {self.controller!r} has no sampled-data loop; "
                                     f"with sample_time > 0 use one of "
                                     f"{', '.join(SAMPLED_CONTROLLERS)}")
            if self.disturbance_x is not None or self.disturbance_h is not None:
                raise PiezoloopError("disturbance x / h signals need sample_time = 0; the "
                                     "sampled loop takes name = \"none\" | \"paper\"")
            if self.y_offset:
                raise PiezoloopError("y_offset needs sample_time = 0 (the sampled loop has no "
                                     "sensor offset)")
            digital.check_sampled_run(self.t_end, self.sample_time)
            digital.check_fast_dynamics(self.modes, self.sensor, self.sample_time)
            return self
        if self.controller not in CONTROLLERS:
            what = ("a baseline of the sampled-data loop" if self.controller in BASELINE_KINDS
                    else "a law of the sampled-data loop only")
            raise PiezoloopError(f"controller {self.controller!r} is {what}: it needs "
                                 "sample_time > 0")
        for name in ("sensor", "amplifier", "modes", "creep"):
            if getattr(self, name):
                raise PiezoloopError(f"{name} needs sample_time > 0 (the sampled-data loop)")
        return self

    def replace(self, **changes):
        """A copy with some fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def simulate_kwargs(self):
        """Keyword arguments of :func:`piezoloop.simulate` for this scenario.

        ``reference``, ``disturbance_x`` and ``disturbance_h`` are signal
        objects (or floats), as ``docs/architecture.md`` describes.
        """
        self.check()
        kw = {"controller": self.controller, "disturbance": self.disturbance,
              "gains": self.gains, "initial": self.initial, "reference": self.reference}
        if self.controller in BASELINE_KINDS:
            del kw["gains"]             # the baselines are tuned from the model
        if self.set_number is not None:
            kw["set"] = self.set_number
        else:
            kw["params"] = self.plant
        if self.model is not None:
            kw["model"] = self.model
        if self.controller == "open-loop":
            if self.u_amplitude is None:
                kw["u_amplitude"] = default_open_loop_amplitude(self.plant, self.set_number)
            else:
                kw["u_amplitude"] = self.u_amplitude
            kw["u_frequency"] = self.u_frequency
        if self.disturbance_x is not None:
            kw["disturbance_x"] = self.disturbance_x
        if self.disturbance_h is not None:
            kw["disturbance_h"] = self.disturbance_h
        if self.sampled:
            kw.update(t_end=self.t_end, sample_time=self.sample_time,
                      delay_samples=self.delay_samples, modes=self.modes, creep=self.creep)
            kw.update({k: getattr(self, k) for k in BLOCKS if getattr(self, k) is not None})
            return kw
        kw.update({k: getattr(self, k) for k in RUN_KEYS})
        return kw

    def run(self, **options):
        """``piezoloop.simulate(**self.simulate_kwargs(), **options)``; returns its Result.

        A sensor offset (``y_offset``) is put in with
        :func:`piezoloop.api.with_sensor_offset` between
        ``make_scenario`` and ``run``, which is what ``simulate`` does in two steps.
        """
        from .api import _RUN_OPTIONS, make_scenario, run, simulate, with_sensor_offset
        kw = {**self.simulate_kwargs(), **options}
        if self.sampled or not self.y_offset:
            return simulate(**kw)
        run_kw = {k: kw.pop(k) for k in ("t_end", "dt", "solver") + _RUN_OPTIONS if k in kw}
        scenario = with_sensor_offset(make_scenario(**kw), self.y_offset)
        return run(scenario, **run_kw)

    def to_dict(self):
        """The scenario as TOML-ready tables; ``parse_scenario(s.to_dict()) == s``."""
        out = {"plant": _model_table(self.plant, self.set_number)}
        if self.y_offset is not None:
            out["plant"]["y_offset"] = self.y_offset
        if self.model is not None:
            out["model"] = _model_table(self.model, None)
        ctrl = {"kind": self.controller}
        if self.controller in LAWS:     # the law's own keys (the baselines have none)
            own = LAWS[self.controller].from_gains(self.gains, u_amplitude=self.u_amplitude,
                                                   u_frequency=self.u_frequency)
            ctrl.update({gain_key(n): float(v) for n, v in zip(own._fields, own)
                         if v is not None})
        out["controller"] = ctrl
        out["reference"] = signal_table(self.reference)
        dist = {}
        if self.disturbance_x is None and self.disturbance_h is None:
            dist["name"] = self.disturbance
        for key, sig in (("x", self.disturbance_x), ("h", self.disturbance_h)):
            if sig is not None:
                dist[key] = float(sig) if isinstance(sig, (int, float)) else signal_table(sig)
        out["disturbance"] = dist
        out["initial"] = dict(self.initial._asdict())
        out["run"] = {k: getattr(self, k) for k in RUN_KEYS if getattr(self, k) is not None}
        if self.sampled:
            out["run"].update({k: getattr(self, k) for k in SAMPLED_KEYS})
        for name in BLOCKS:
            block = getattr(self, name)
            if block is not None:
                out[name] = {f.name: list(v) if isinstance(v, tuple) else v
                             for f in dataclasses.fields(block)
                             if (v := getattr(block, f.name)) is not None}
        stage = {k: [list(p) for p in getattr(self, k)] for k in STAGE_KEYS if getattr(self, k)}
        if stage:
            out["stage"] = stage
        return out


def default_gains(sample_time, controller="corrected"):
    """The gains a scenario takes when it names none: the paper's for ``sample_time = 0``,
    :data:`~piezoloop.digital.DIGITAL_GAINS` for the sampled loop, except for the published
    laws (printed and as coded), whose digital port keeps the paper's gains
    (``digital._digital_gains``)."""
    if sample_time and controller in SAMPLED_ONLY_LAW_KINDS:
        return digital._digital_gains(None, {}, controller)
    return DIGITAL_GAINS if sample_time and controller not in PRINTED_LAW_KINDS else Gains()


def _model_table(p, set_number):
    if set_number is not None:
        return {"set": set_number}
    kind = next(k for k, cls in model_kinds().items() if type(p) is cls)
    return {"kind": kind, **{k: list(map(float, v)) if isinstance(v, (tuple, list)) else float(v)
                             for k, v in p._asdict().items()}}


def signal_table(sig):
    """A signal object as a ``[reference]``-style table (``kind`` and its fields)."""
    kind = next((k for k, cls in SIGNALS.items() if type(sig) is cls), None)
    if kind is None:
        raise PiezoloopError(f"cannot write a {type(sig).__name__} as a scenario table")
    table = {"kind": kind}
    for f in dataclasses.fields(sig):
        if f.init:
            value = getattr(sig, f.name)
            table[f.name] = (value.tolist() if isinstance(value, np.ndarray)
                             else list(value) if isinstance(value, tuple) else value)
    return table


# --- parsing -----------------------------------------------------------------------------------

_TOML_TYPE = {str: "a string", bool: "a boolean", int: "an integer", float: "a number",
              list: "an array", dict: "a table"}


def _toml_type(value):
    return _TOML_TYPE.get(type(value), f"a {type(value).__name__}")


class _Reader:
    """Checks one table of a scenario file; every message names file, table and key."""

    def __init__(self, source, table, data):
        self.source, self.table = source, table
        if not isinstance(data, dict):
            self.fail(f"must be a table, got {_toml_type(data)}")
        self.data = data

    def fail(self, message):
        raise PiezoloopError(f"{self.source}: [{self.table}] {message}")

    def only(self, known):
        for key in self.data:
            if key not in known:
                self.fail(f"unknown key {key!r} (known: {', '.join(known)})")

    def get(self, key, kind, default=inspect.Parameter.empty, finite=True):
        """The value of ``key``, checked to be of ``kind``; numbers finite unless
        ``finite`` is False (then TOML's ``inf`` and ``-inf`` are taken, ``nan`` not)."""
        if key not in self.data:
            if default is inspect.Parameter.empty:
                self.fail(f"missing key {key!r}")
            return default
        value = self.data[key]
        ok = {"number": isinstance(value, (int, float)) and not isinstance(value, bool),
              "integer": isinstance(value, int) and not isinstance(value, bool),
              "string": isinstance(value, str),
              "numbers": isinstance(value, list) and all(
                  isinstance(v, (int, float)) and not isinstance(v, bool) for v in value),
              "any": True}[kind]
        if not ok:
            expected = {"number": "a number", "integer": "an integer", "string": "a string",
                        "numbers": "an array of numbers"}[kind]
            self.fail(f"{key} must be {expected}, got {_toml_type(value)} ({value!r})")
        if kind == "number":
            value = float(value)
            if not (math.isfinite(value) or (not finite and math.isinf(value))):
                self.fail(f"{key} must be {'finite' if finite else 'a number or +-inf'}, "
                          f"got {value}")
        if kind == "numbers":
            value = tuple(float(v) for v in value)
        return value

    def choice(self, key, choices, default):
        value = self.get(key, "string", default)
        if value not in choices:
            self.fail(f"{key} must be one of {', '.join(map(repr, choices))}, got {value!r}")
        return value

    def sub(self, key):
        return _Reader(self.source, f"{self.table}.{key}", self.data[key])


def _annotation_kind(annotation):
    """TOML kind of a field from its annotation: numbers, a list of numbers, or anything."""
    if isinstance(annotation, types.UnionType):
        args = [a for a in annotation.__args__ if a is not type(None)]
        annotation = args[0] if len(args) == 1 else annotation
    if annotation in (float, int):
        return "number"
    if annotation in (tuple, list, np.ndarray):
        return "numbers"
    return "any"


def _model(reader, kinds, base_dir, extras=()):
    """(model, set number or None, file's h0 or None) from a ``[plant]``-style table.

    ``extras`` are further keys the table may hold (``y_offset`` for the plant).
    """
    data = reader.data
    if "set" in data:
        reader.only(("set",) + extras)
        number = reader.get("set", "integer")
        try:
            number = validate_set_number(number)
        except PiezoloopError as exc:
            reader.fail(str(exc))
        return TABLE_I[number], number, None
    if "file" in data:
        reader.only(("file",) + extras)
        path = Path(reader.get("file", "string"))
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        recorded = load_params_file(path)
        if "y_offset" in extras and "y_offset" not in data and recorded.y_offset is not None:
            data = reader.data = {**data, "y_offset": recorded.y_offset}
        return recorded.plant, None, recorded.h0
    kind = reader.choice("kind", tuple(kinds), "bouc-wen")
    cls = kinds[kind]
    reader.only(("set", "file", "kind") + tuple(cls._fields) + extras)
    values = {}
    for name in cls._fields:
        default = cls._field_defaults.get(name, inspect.Parameter.empty)
        values[name] = reader.get(name, _annotation_kind(cls.__annotations__.get(name)),
                                  default)
    try:
        return models.validate(cls(**values)), None, None
    except PiezoloopError as exc:
        reader.fail(str(exc))


def parse_signal(reader, base_dir=None):
    """A signal object from a table with ``kind`` and the signal's fields."""
    kinds = tuple(SIGNALS) + ("file",)
    kind = reader.choice("kind", kinds, inspect.Parameter.empty)
    if kind == "file":
        reader.only(("kind",) + tuple(FILE_KEYS))
        args = {k: reader.get(k, t, FILE_DEFAULTS.get(k, inspect.Parameter.empty))
                for k, t in FILE_KEYS.items()}
        path = Path(args.pop("path"))
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        try:
            return Sampled.from_file(path, args["column"], args["time_column"])
        except PiezoloopError as exc:
            reader.fail(str(exc))
    cls = SIGNALS[kind]
    fields = [f for f in dataclasses.fields(cls) if f.init]
    reader.only(("kind",) + tuple(f.name for f in fields))
    args = {}
    for f in fields:
        default = inspect.Parameter.empty
        if f.default is not dataclasses.MISSING:
            default = f.default
        if f.name in reader.data or default is inspect.Parameter.empty:
            args[f.name] = reader.get(f.name, _annotation_kind(f.type), default)
    try:
        return cls(**args)
    except PiezoloopError as exc:
        reader.fail(str(exc))


def parse_scenario(data, source=None):
    """A :class:`ScenarioFile` from already-parsed TOML tables (a dict).

    Parameters
    ----------
    data : dict
        Tables as ``tomllib`` returns them.
    source : str or Path, optional
        The file they came from: named in error messages; relative paths in
        the file (``[plant] file``, ``kind = "file"``) are relative to it.
    """
    src = "scenario" if source is None else str(source)
    base_dir = None if source is None else Path(source).parent
    for key, value in data.items():
        if key not in TABLES:
            what = "table" if isinstance(value, dict) else "top-level key"
            raise PiezoloopError(f"{src}: unknown {what} {key!r} (known tables: "
                                 f"{', '.join(TABLES)})")
    r = {name: _Reader(src, name, data.get(name, {})) for name in TABLES}
    out = {"source": None if source is None else str(source)}

    # [plant], [model]
    h0_of_file = None
    if "plant" in data:
        out["plant"], out["set_number"], h0_of_file = _model(r["plant"], model_kinds(),
                                                             base_dir, ("y_offset",))
        if "y_offset" in r["plant"].data:
            out["y_offset"] = r["plant"].get("y_offset", "number")
    if "model" in data:
        model, _, _ = _model(r["model"], model_kinds(), base_dir)
        if type(model) is not models.BoucWen:
            r["model"].fail("the controller's model must be of kind 'bouc-wen'")
        out["model"] = model

    # [run]
    u = r["run"]
    u.only(RUN_KEYS + SAMPLED_KEYS)
    for key in RUN_KEYS:
        if key in u.data:
            out[key] = (u.choice(key, SOLVERS, None) if key == "solver"
                        else u.get(key, "number"))
    try:
        _check_run_options(*(out.get(k, RUN_DEFAULTS[k]) for k in RUN_KEYS))
    except PiezoloopError as exc:
        u.fail(str(exc))
    if "sample_time" in u.data:
        out["sample_time"] = u.get("sample_time", "number")
        if out["sample_time"] < 0:
            u.fail(f"sample_time must be >= 0 (0: the continuous loop), "
                   f"got {out['sample_time']}")
    if "delay_samples" in u.data:
        try:
            out["delay_samples"] = digital.check_delay_samples(u.get("delay_samples", "integer"))
        except PiezoloopError as exc:
            u.fail(str(exc))
    sampled = bool(out.get("sample_time", 0.0))

    # [controller]
    c = r["controller"]
    c.only(("kind",) + tuple(GAIN_KEYS))
    kinds = SAMPLED_CONTROLLERS if sampled else tuple(CONTROLLERS)
    if not sampled and c.data.get("kind") in BASELINE_KINDS:
        c.fail(f"kind {c.data['kind']!r} is a baseline of the sampled-data loop: it needs "
               "[run] sample_time > 0")
    if not sampled and c.data.get("kind") in SAMPLED_ONLY_LAW_KINDS:
        c.fail(f"kind {c.data['kind']!r} is a law of the sampled-data loop only: it needs "
               "[run] sample_time > 0")
    kind = out["controller"] = c.choice("kind", kinds, ScenarioFile.controller)
    given = {GAIN_KEYS[k]: c.get(k, "number") for k in GAIN_KEYS if k in c.data}
    if given and kind in BASELINE_KINDS:
        c.fail(f"gains ({', '.join(given)}) do not apply to kind {kind!r}: "
               "the baselines are tuned from the model (piezoloop.baselines.tune)")
    if kind in LAWS:
        law = LAWS[kind]
        for key in c.data:
            if key != "kind" and key not in law.keys:
                c.fail(f"{key!r} is not a gain of kind {kind!r} (its keys: "
                       f"{', '.join(law.keys)})")
        base = default_gains(sampled, kind)
        try:
            law.validate(law.from_gains(base, **given), **given)
            out["gains"] = validate_gains(
                base._replace(**{n: v for n, v in given.items() if n in Gains._fields}),
                kind if not sampled or kind in PRINTED_LAW_KINDS else "corrected")
        except PiezoloopError as exc:
            c.fail(str(exc))
    for name in ("u_amplitude", "u_frequency"):
        if name in given:
            out[name] = given[name]

    # [reference]
    if "reference" in data:
        out["reference"] = parse_signal(r["reference"], base_dir)

    # [disturbance]
    d = r["disturbance"]
    d.only(("name", "x", "h"))
    if "name" in d.data and ("x" in d.data or "h" in d.data):
        d.fail("give either name or x / h, not both")
    out["disturbance"] = d.choice("name", tuple(DISTURBANCES), ScenarioFile.disturbance)
    for key in ("x", "h"):
        if key in d.data:
            value = d.data[key]
            out[f"disturbance_{key}"] = (parse_signal(d.sub(key), base_dir)
                                         if isinstance(value, dict) else d.get(key, "number"))

    # [initial]
    i = r["initial"]
    i.only(InitialConditions._fields)
    ic = InitialConditions(**{k: i.get(k, "number") for k in InitialConditions._fields
                              if k in i.data})
    if h0_of_file is not None and "h" not in i.data:
        ic = ic._replace(h=h0_of_file)      # the recording's h0 unless [initial] h says

    out["initial"] = validate_finite_pack(ic, "initial")

    # [sensor], [amplifier], [stage]: the sampled loop's blocks
    for name, cls in BLOCKS.items():
        if name in data:
            if not sampled:
                r[name].fail("needs [run] sample_time > 0 (the sampled-data loop)")
            out[name] = _block(r[name], cls)
    r["identification"].only(IDENTIFICATION_KEYS)
    if "stage" in data:
        s = r["stage"]
        s.only(tuple(STAGE_KEYS))
        if not sampled:
            s.fail("needs [run] sample_time > 0 (the sampled-data loop)")
        for key, names in STAGE_KEYS.items():
            if key in s.data:
                out[key] = _pairs(s, key, names)
    try:
        return ScenarioFile(**out).check()
    except PiezoloopError as exc:
        raise PiezoloopError(f"{src}: {exc}") from None


def _block(reader, cls):
    """A digital block (Sensor, Amplifier) from a table of its fields.

    A field whose default is infinite (the amplifier's ``u_min = -inf``, ``u_max = inf``:
    no limit) takes TOML's ``inf`` and ``-inf``, so that what ``to_dict`` writes reads back.
    """
    fields = [f for f in dataclasses.fields(cls) if f.init]
    reader.only(tuple(f.name for f in fields))
    args = {}
    for f in fields:
        if f.name in reader.data:
            kind = _annotation_kind(f.type)
            if kind == "any" or f.type in (int, int | None):
                kind = "integer" if f.type in (int, int | None) else "numbers"
            unbounded = isinstance(f.default, float) and math.isinf(f.default)
            args[f.name] = reader.get(f.name, kind, finite=not unbounded)
    try:
        return cls(**args)
    except PiezoloopError as exc:
        reader.fail(str(exc))


def _pairs(reader, key, names):
    """``key = [[a, b], ...]`` as a tuple of float pairs (checked by the digital loop)."""
    value = reader.get(key, "any")
    if not (isinstance(value, list) and all(
            isinstance(p, list) and len(p) == 2 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in p)
            for p in value)):
        reader.fail(f"{key} must be an array of [{', '.join(names)}] pairs, got {value!r}")
    check = digital._modes if key == "modes" else digital._creep
    try:
        return check(tuple((float(a), float(b)) for a, b in value))
    except PiezoloopError as exc:
        reader.fail(str(exc))


def load_scenario(path):
    """Read a scenario file (TOML) into a :class:`ScenarioFile`.

    Raises
    ------
    PiezoloopError
        Missing or unreadable file, TOML syntax (with its line), unknown
        table or key, wrong type or bad value (naming table and key).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PiezoloopError(f"scenario file not found: {path}") from None
    except IsADirectoryError:
        raise PiezoloopError(f"scenario file {path} is a directory") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PiezoloopError(f"cannot read scenario file {path}: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PiezoloopError(f"{path}: not valid TOML: {exc}") from None
    return parse_scenario(data, path)


# --- the template ------------------------------------------------------------------------------

def _toml_value(value):
    """One TOML value on one line (arrays inline)."""
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    import tomli_w
    return tomli_w.dumps({"v": value})[len("v = "):].strip()


def _line(key, value, comment=""):
    """``key = value  # comment``; a long comment goes on wrapped lines above instead."""
    text = f"{key} = {_toml_value(value)}"
    if not comment:
        return text
    if len(comment) <= 64:
        return f"{text:<26}# {comment}"
    import textwrap
    return "\n".join(["# " + c for c in textwrap.wrap(comment, 86)] + [text])


def template():
    """A commented scenario file whose values are the defaults (``piezoloop scenario
    --template``)."""
    d = ScenarioFile()
    ref = d.reference
    lines = [
        "# piezoloop scenario: everything one run needs. Units: µm, V, s.",
        "# Run:  piezoloop simulate --scenario THIS.toml   (command-line options override it)",
        "# Every table and key is optional; the values written here are the defaults.",
        "",
        "[plant]",
        "# a Table I set (1-4); or file = \"identified.toml\" (a parameter file, relative to",
        "# this one; its h0 and y_offset are used too); or a model's parameters:",
        "#   kind = \"bouc-wen\"",
        *(f"#   {_line(k, v)}" for k, v in TABLE_I[1]._asdict().items()),
        _line("set", d.set_number),
        "# y_offset = 0.0          # sensor offset, µm: the sensor reads y = x + y_offset",
        "",
        "# [model]                 # the observer's and controller's model; default: the plant",
        "# set = 2",
        "",
        "[controller]",
        _line("kind", d.controller, " | ".join(CONTROLLERS)),
        f"# the gains of kind = \"{d.controller}\"; each law takes its own keys only:",
    ]
    own = LAWS[d.controller]
    for name, value in zip(own.gains._fields, own.from_gains(d.gains)):
        lines.append(_line(gain_key(name), float(value), field_docs(own.gains).get(name, "")))
    for law in LAWS.values():
        if law is own:
            continue
        docs = field_docs(law.gains)
        lines.append(f"# kind = \"{law.name}\" ({law.summary}) takes:")
        for name, value in zip(law.gains._fields, law.gains()):
            if name == "u_amplitude":
                lines.append("#   u_amplitude = 80.0   # V; default: the amplitude whose "
                             "output peaks at 80 µm")
            else:
                lines.append("#   " + _line(gain_key(name), float(value),
                                            docs.get(name, "").split(",")[0]))
    lines += [
        "",
        "[reference]",
        _line("kind", "sine", " | ".join(tuple(SIGNALS) + ("file",))),
        _line("amplitude", ref.amplitude, "µm"),
        _line("frequency", ref.frequency, "Hz"),
        _line("offset", ref.offset, "µm"),
        _line("phase", ref.phase, "rad"),
        "# other kinds and their keys:",
        "#   kind = \"multisine\"  amplitudes = [40.0, 20.0]  frequencies = [0.5, 3.0]"
        "  phases = [0.0, 0.0]",
        "#   kind = \"triangle\"   amplitude = 40.0  frequency = 0.5  smoothing = 0.05"
        "  offset = 0.0",
        "#   kind = \"steps\"      times = [1.0, 3.0]  levels = [40.0, -20.0]"
        "  rise_time = 0.05  initial = 0.0",
        "#   kind = \"constant\"   value = 10.0",
        "#   kind = \"sampled\"    t = [...]  values = [...]   (at least 6 samples)",
        "#   kind = \"file\"       path = \"ref.csv\"  column = \"y_d_um\"  time_column = \"t_s\"",
        "",
        "[disturbance]",
        _line("name", d.disturbance, "none | paper (delta_x = 30, delta_h = 25 sin(t))"),
        "# or, instead of name, delta_x and delta_h (µm/s): a number or a signal table,",
        "#   x = 30.0",
        "#   [disturbance.h]",
        "#   kind = \"sine\"",
        "#   amplitude = 25.0",
        "#   frequency = 0.5",
        "",
        "[initial]",
        *(_line(k, v, "V" if k == "u" else "µm") for k, v in d.initial._asdict().items()),
        "",
        "[run]",
        _line("t_end", d.t_end, "horizon, s"),
        _line("dt", d.dt, "fixed step (odeN) or recording interval (adaptive, stiff), s"),
        _line("solver", d.solver, " | ".join(SOLVERS)),
        "# record_dt = 0.001       # recording interval, s (default: every step, or dt)",
        _line("rtol", d.rtol, "adaptive and stiff only"),
        _line("atol", d.atol, "adaptive and stiff only"),
        "# the sampled-data (digital) loop, piezoloop.digital; 0: the continuous loop above.",
        "# With sample_time > 0, [controller] kind is one of "
        + " | ".join(SAMPLED_CONTROLLERS) + ",",
        "# the gains default to digital.DIGITAL_GAINS (published, published-as-coded: the",
        "# paper's), and dt, solver, record_dt, rtol and atol do not apply;",
        "# `simulate --condition realistic` is digital.REALISTIC.",
        f"# {_line('sample_time', float(CONDITIONS['realistic']['sample_time']), 'Ts, s')}",
        f"# {_line('delay_samples', d.delay_samples, 'samples of computation delay')}",
        "",
    ]
    real = CONDITIONS["realistic"]
    for name, cls in BLOCKS.items():
        docs = field_docs(cls)
        block = real[name]
        lines.append(f"# [{name}]{'':<{15 - len(name)}}# {cls.__doc__.strip().splitlines()[0]}"
                     " The values: the realistic condition's.")
        for f in dataclasses.fields(cls):
            value = getattr(block, f.name)
            doc = docs.get(f.name, "").split(";")[0].split(":")[0].rstrip(".")
            if value is None:
                lines.append(f"#   {f.name + ' = ...':<22}# {doc} (default: none)")
            else:
                lines.append(f"#   {_line(f.name, value, doc)}")
        lines.append("")
    lines.append("# [stage]                 # structural modes and creep of the stage")
    for key, names in STAGE_KEYS.items():
        lines.append(f"#   {key} = {_toml_value(real[key])}   # [{', '.join(names)}], ...")
    lines.append("")
    return "\n".join(lines)
