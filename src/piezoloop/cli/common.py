"""What the commands share: the one-line failure, output checks, JSON, the scenario options.

:func:`fail` raises the error :func:`piezoloop.cli.main` prints as ``error: ...`` (exit 2);
:func:`check_output_path` and :func:`check_output_dir` refuse an output before any
computation; the option decorators and :func:`apply_options` turn ``simulate``'s flags
(generated from the blocks' registries: :data:`piezoloop.laws.LAWS`,
:data:`piezoloop.scenario.CONDITIONS`) into a :class:`~piezoloop.scenario.ScenarioFile`.
This module imports nothing of :mod:`piezoloop.cli` itself.
"""

import errno
import re
from pathlib import Path

import click

from ..params import (
    Gains, InitialConditions, PiezoloopError, load_params, load_params_file, plant_from_set,
)
from ..scenario import (
    CONDITIONS, RUN_DEFAULTS, RUN_KEYS, SAMPLED_DEFAULTS, SAMPLED_KEYS, ScenarioFile,
    default_gains, field_docs,
)
from ..laws import LAWS, gain_fields
from ..api import SOLVERS


def fail(message):
    """Raise the error that :func:`main` prints as ``error: message``."""
    raise PiezoloopError(message)


def check_output_dir(directory, option="--out"):
    """Fail now, before any computation, if no file can be created in ``directory``."""
    from .._files import check_writable_dir

    directory = Path(directory)
    if not directory.exists():
        fail(f"{option}: directory {directory} does not exist")
    if not directory.is_dir():
        fail(f"{option}: {directory} is a file, not a directory")
    try:
        check_writable_dir(directory)
    except OSError as exc:
        fail(f"{option}: cannot write in {directory}: {os_reason(exc)}")


def check_output_path(path, force, suffixes=None, option="--out"):
    """Validate an output file path before computing: name, suffix, overwrite, writability."""
    if path is None or str(path).strip() == "":
        fail(f"{option}: empty file name; give a path such as run.csv")
    path = Path(path)
    if suffixes is not None and path.suffix.lower() not in suffixes:
        fail(f"{path}: unsupported file type {path.suffix or '(none)'}; use one of "
             + ", ".join(suffixes))
    if path.is_dir():
        fail(f"{path} is a directory")
    if path.exists() and not force:
        fail(f"{path} exists; use --force to overwrite it")
    check_output_dir(path.parent, option)
    return path


def print_json(obj):
    """Print ``obj`` as JSON; non-finite numbers become ``null`` with a warning."""
    from ..io import json_text
    click.echo(json_text(obj))


_HINTS = {
    errno.ENOSPC: "free some space or write somewhere else",
    errno.EDQUOT: "free some space or write somewhere else",
    errno.EROFS: "write somewhere else",
    errno.EACCES: "check the permissions or write somewhere else",
    errno.EPERM: "check the permissions or write somewhere else",
    errno.ENOTDIR: "a part of the path is a file, not a directory",
    errno.EISDIR: "it is a directory; give a file name",
    errno.ENOENT: "check the path",
    errno.ENAMETOOLONG: "use a shorter name",
}


def os_reason(exc):
    """The reason of an OSError, with a hint of what to do where one helps."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    hint = _HINTS.get(exc.errno)
    return f"{reason}; {hint}" if hint else reason

_IC = InitialConditions()


def plant_options(f):
    f = click.option("--params", "params_file", type=click.Path(dir_okay=False),
                     help="TOML file with d_p, A_bw, B_bw, G_bw [, tau, h0, y_offset] instead of "
                          "--set (h0: initial h, µm; y_offset: sensor offset, µm).")(f)
    f = click.option("--set", "set_number", type=int, default=None,
                     help="Table I parameter set, 1 to 4 (default 1).")(f)
    return f


def resolve_plant(set_number, params_file):
    """(set number or None, PlantParams) from the --set / --params pair."""
    if set_number is not None and params_file is not None:
        fail("give either --set or --params, not both")
    if params_file is not None:
        return None, load_params(params_file)
    number = 1 if set_number is None else set_number
    return number, plant_from_set(number)


def _tolerance(ctx, param, value):
    """Click callback: --rtol / --atol finite, > 0 and within float64 (guard.check_tolerance)."""
    from ..guard import check_tolerance
    try:
        return check_tolerance(param.name, value)
    except PiezoloopError as exc:
        raise click.BadParameter(str(exc)) from None


def gain_flag(name):
    """``--k1``, ``--kappa-i``, ``--lambda``, ... from a gain field name."""
    flag = re.sub(r"_(\d)", r"\1", name.rstrip("_")).lower().replace("_", "-")
    return "--" + flag


GAIN_FLAGS = {name: gain_flag(name) for name in gain_fields()}
"""One flag per gain field of every law in :data:`piezoloop.laws.LAWS`."""
INITIAL_FLAGS = {name: "--" + name.replace("_", "-") + "0" for name in InitialConditions._fields}
_SCENARIO_FIELDS = {"u_amplitude", "u_frequency"}
"""Gain fields that a ScenarioFile holds itself (the open loop's voltage), not in its Gains."""


def _gain_default(name, laws):
    if name in _SCENARIO_FIELDS:
        return getattr(ScenarioFile, name)
    return LAWS[laws[0]].gains._field_defaults[name]


def gain_options(f):
    """One ``--flag`` per gain field of the laws (:func:`piezoloop.laws.gain_fields`);
    help and default from the law's gain type, with the laws that use it."""
    fields = gain_fields()
    for name in reversed(fields):
        laws = fields[name]
        doc = field_docs(LAWS[laws[0]].gains).get(name, "")
        f = click.option(GAIN_FLAGS[name], name, type=float, default=_gain_default(name, laws),
                         show_default=True, help=f"{doc} Laws: {', '.join(laws)}.")(f)
    return f


def check_law_flags(controller, typed):
    """A typed gain flag that ``controller``'s law does not use is an error."""
    law = LAWS.get(controller)
    if law is None:
        return
    for name in GAIN_FLAGS:
        if name in typed and name not in law.gains._fields:
            fail(f"{GAIN_FLAGS[name]} is not a gain of --controller {controller} (its gains: "
                 + ", ".join(GAIN_FLAGS[n] for n in law.gains._fields) + ")")


def initial_options(f):
    for name in reversed(InitialConditions._fields):
        unit = "V" if name == "u" else "µm"
        f = click.option(INITIAL_FLAGS[name], f"{name}0", type=float,
                         default=_IC._asdict()[name], show_default=True,
                         help=f"Initial {name}, {unit}.")(f)
    return f


_RUN_HELP = {"t_end": "Horizon, s.",
             "dt": "Fixed step (ode5) or recording interval (adaptive), s.",
             "rtol": "Relative tolerance of adaptive and stiff, >= 2.2e-14.",
             "atol": "Absolute tolerance of adaptive and stiff (µm, V), >= 2.2e-14."}


def run_options(f):
    f = click.option("--atol", type=float, default=RUN_DEFAULTS["atol"], show_default=True,
                     callback=_tolerance, help=_RUN_HELP["atol"])(f)
    f = click.option("--rtol", type=float, default=RUN_DEFAULTS["rtol"], show_default=True,
                     callback=_tolerance, help=_RUN_HELP["rtol"])(f)
    f = click.option("--solver", type=click.Choice(list(SOLVERS)),
                     default=RUN_DEFAULTS["solver"], show_default=True)(f)
    f = click.option("--dt", type=float, default=RUN_DEFAULTS["dt"], show_default=True,
                     help=_RUN_HELP["dt"])(f)
    f = click.option("--t-end", type=float, default=RUN_DEFAULTS["t_end"], show_default=True,
                     help=_RUN_HELP["t_end"])(f)
    return f


_SAMPLED_HELP = {
    "sample_time": "Sample time Ts of the sampled-data (digital) loop, s; 0: the continuous "
                   "loop. With Ts > 0 the gains default to digital.DIGITAL_GAINS.",
    "delay_samples": "Sampled loop: samples of computation delay.",
}
_SAMPLED_TYPES = {"sample_time": float, "delay_samples": click.IntRange(min=0)}


def sampled_options(f):
    """``--sample-time``, ``--delay-samples`` (scenario.SAMPLED_KEYS) and ``--condition``
    (scenario.CONDITIONS)."""
    f = click.option("--condition", type=click.Choice(list(CONDITIONS)), default=None,
                     help="A named sampled-data condition (sample time, delay, sensor, "
                          "amplifier, modes, creep): realistic is digital.REALISTIC; "
                          "--sample-time and --delay-samples override it.")(f)
    for key in reversed(SAMPLED_KEYS):
        f = click.option("--" + key.replace("_", "-"), key, type=_SAMPLED_TYPES[key],
                         default=SAMPLED_DEFAULTS[key], show_default=True,
                         help=_SAMPLED_HELP[key])(f)
    return f


def apply_options(scenario, options, given, typed=None):
    """``scenario`` with the command-line options named in ``given`` put in.

    ``options`` maps parameter names to values as click passes them; only
    those in ``given`` change the scenario. ``typed`` (default ``given``) are
    the ones the user actually typed: a ``--params`` file's ``h0`` sets the
    initial h unless ``--h0`` was typed, and its ``y_offset`` the sensor
    offset. ``--condition`` puts in its blocks, then a typed ``--sample-time``
    or ``--delay-samples`` overrides it. Gains change only where typed; gains
    that are one loop's defaults become the other loop's defaults when the
    sample time switches loops.
    """
    typed = given if typed is None else typed
    changes = {}
    initial = {n: options[f"{n}0"] for n in InitialConditions._fields if f"{n}0" in given}
    if "set_number" in given or "params_file" in given:
        set_no, plant = resolve_plant(options["set_number"], options["params_file"])
        changes.update(set_number=set_no, plant=plant, y_offset=None)
        if options["params_file"] is not None:
            recorded = load_params_file(options["params_file"])
            changes["y_offset"] = recorded.y_offset
            if recorded.h0 is not None and "h0" not in typed:
                initial["h"] = recorded.h0
    if "controller" in given:
        changes["controller"] = options["controller"]
    if "disturbance" in given:
        changes.update(disturbance=options["disturbance"], disturbance_x=None,
                       disturbance_h=None)
    for key in RUN_KEYS:
        if key in given:
            changes[key] = options[key]
    if options.get("condition") is not None:
        changes.update(CONDITIONS[options["condition"]])
    for key in SAMPLED_KEYS:
        if key in typed:
            changes[key] = options[key]
    base_gains = scenario.gains
    new_ts = changes.get("sample_time", scenario.sample_time)
    new_ctrl = changes.get("controller", scenario.controller)
    if ((bool(new_ts) != scenario.sampled or new_ctrl != scenario.controller)
            and base_gains == default_gains(scenario.sample_time, scenario.controller)):
        base_gains = default_gains(new_ts, new_ctrl)
    check_law_flags(new_ctrl, typed)
    gains = {n: options[n] for n in Gains._fields if n in typed}
    if gains or base_gains is not scenario.gains:
        changes["gains"] = base_gains._replace(**gains)
    if initial:
        changes["initial"] = scenario.initial._replace(**initial)
    for name in _SCENARIO_FIELDS:
        if name in given and name in options:
            changes[name] = options[name]
    return scenario.replace(**changes)
