"""``piezoloop simulate`` and ``piezoloop reproduce``."""

import re
from pathlib import Path

import click
from click.core import ParameterSource

from . import check_output_path, cli, fail, print_json
from ..params import (
    DISTURBANCES, Gains, InitialConditions, load_params, load_params_file, plant_from_set,
)
from ..scenario import (
    ALL_CONTROLLERS, CONDITIONS, RUN_DEFAULTS, RUN_KEYS, SAMPLED_DEFAULTS, SAMPLED_KEYS,
    ScenarioFile, default_gains, field_docs, load_scenario,
)
from ..laws import LAWS, gain_fields
from ..api import SOLVERS

_IC = InitialConditions()


def _plant_options(f):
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
    from ..params import PiezoloopError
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


def _gain_options(f):
    """One ``--flag`` per gain field of the laws (:func:`piezoloop.laws.gain_fields`);
    help and default from the law's gain type, with the laws that use it."""
    fields = gain_fields()
    for name in reversed(fields):
        laws = fields[name]
        doc = field_docs(LAWS[laws[0]].gains).get(name, "")
        f = click.option(GAIN_FLAGS[name], name, type=float, default=_gain_default(name, laws),
                         show_default=True, help=f"{doc} Laws: {', '.join(laws)}.")(f)
    return f


def _check_law_flags(controller, typed):
    """A typed gain flag that ``controller``'s law does not use is an error."""
    law = LAWS.get(controller)
    if law is None:
        return
    for name in GAIN_FLAGS:
        if name in typed and name not in law.gains._fields:
            fail(f"{GAIN_FLAGS[name]} is not a gain of --controller {controller} (its gains: "
                 + ", ".join(GAIN_FLAGS[n] for n in law.gains._fields) + ")")


def _initial_options(f):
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


def _run_options(f):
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


def _sampled_options(f):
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
    _check_law_flags(new_ctrl, typed)
    gains = {n: options[n] for n in Gains._fields if n in typed}
    if gains or base_gains is not scenario.gains:
        changes["gains"] = base_gains._replace(**gains)
    if initial:
        changes["initial"] = scenario.initial._replace(**initial)
    for name in _SCENARIO_FIELDS:
        if name in given and name in options:
            changes[name] = options[name]
    return scenario.replace(**changes)


@cli.command()
@click.option("--scenario", "scenario_file", type=click.Path(dir_okay=False), default=None,
              help="TOML scenario file (see `piezoloop scenario --template`); options given "
                   "on the command line override it.")
@_plant_options
@click.option("--controller", type=click.Choice(list(ALL_CONTROLLERS)),
              default=ScenarioFile.controller, show_default=True,
              help="pi, pi-notch, feedforward, feedforward-pi: baselines of the sampled loop "
                   "(--sample-time > 0).")
@click.option("--disturbance", type=click.Choice(list(DISTURBANCES)),
              default=ScenarioFile.disturbance, show_default=True,
              help="paper: delta_x = 30, delta_h = 25 sin(t).")
@_run_options
@_sampled_options
@_gain_options
@_initial_options
@click.option("--json", "as_json", is_flag=True, help="Print the metrics as JSON.")
@click.option("--save", type=click.Path(dir_okay=False), default=None,
              help="Write the trajectory (.csv or .npz by suffix).")
@click.option("--force", is_flag=True, help="Overwrite --save's file if it exists.")
@click.pass_context
def simulate(ctx, scenario_file, as_json, save, force, **options):
    """Simulate one scenario and print its metrics."""
    from ..io import save_result

    typed = {name for name in options
             if ctx.get_parameter_source(name) is not ParameterSource.DEFAULT}
    if scenario_file is not None:
        base, given = load_scenario(scenario_file), typed
    else:
        base, given = ScenarioFile(), set(options)
    scenario = apply_options(base, options, given, typed)
    save_path = (check_output_path(save, force, (".csv", ".npz"), option="--save")
                 if save is not None else None)
    result = scenario.run()
    if save_path is not None:
        save_result(result, save_path, overwrite=force)
    m = result.metrics
    if as_json:
        print_json(m)
        return
    from ..report import metrics_table
    from rich.console import Console
    import sys
    console = Console() if sys.stdout.isatty() else Console(width=160)
    console.print(metrics_table([m], title="piezoloop simulate"))
    if result.divergence is not None:
        d = result.divergence
        click.echo(f"diverged at t = {d.time_s:.6g} s ({d.reason}); state: "
                   + ", ".join(f"{k}={v:.4g}" for k, v in d.state.items()))
    if save_path is not None:
        click.echo(f"wrote {save_path}")


@cli.command()
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True,
              help="Directory for fig4.png ... fig9.png, metrics.json, summary.md.")
@click.option("--params", "params_file", type=click.Path(dir_okay=False), default=None,
              help="Reproduce with this TOML plant in place of set 1 (figures 4-7, 9).")
@click.option("--solver", type=click.Choice(["ode5", "adaptive", "stiff"]), default="ode5",
              show_default=True)
@click.option("--dt", type=float, default=1e-4, show_default=True)
@click.option("--force", is_flag=True, help="Overwrite files in --out not written by piezoloop.")
def reproduce(out_dir, params_file, solver, dt, force):
    """Section V of the paper: Figures 4-9, metrics.json and summary.md, for the corrected
    law, the published law as printed (_published) and as its authors coded it (_as_coded)."""
    from ..reproduce import reproduce as run_reproduce
    if not out_dir.strip():
        fail("--out: empty directory name; give a path such as results/")
    plant = load_params(params_file) if params_file else None
    run_reproduce(Path(out_dir), plant=plant, solver=solver, dt=dt, force=force, echo=click.echo)
