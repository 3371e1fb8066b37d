"""``piezoloop simulate``: one scenario (a file, the options, or both) and its metrics."""

import click
from click.core import ParameterSource

from ..params import DISTURBANCES
from ..scenario import ALL_CONTROLLERS, ScenarioFile, load_scenario
from .common import (
    apply_options, check_output_path, gain_options, initial_options, plant_options, print_json,
    run_options, sampled_options,
)


@click.command()
@click.option("--scenario", "scenario_file", type=click.Path(dir_okay=False), default=None,
              help="TOML scenario file (see `piezoloop scenario --template`); options given "
                   "on the command line override it.")
@plant_options
@click.option("--controller", type=click.Choice(list(ALL_CONTROLLERS)),
              default=ScenarioFile.controller, show_default=True,
              help="pi, pi-notch, feedforward, feedforward-pi: baselines of the sampled loop "
                   "(--sample-time > 0).")
@click.option("--disturbance", type=click.Choice(list(DISTURBANCES)),
              default=ScenarioFile.disturbance, show_default=True,
              help="paper: delta_x = 30, delta_h = 25 sin(t).")
@run_options
@sampled_options
@gain_options
@initial_options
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
