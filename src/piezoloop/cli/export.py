"""``piezoloop export c``: a scenario's sampled controller as C99 (:mod:`piezoloop.codegen`)."""

import click

from .common import check_output_path, fail


@click.group()
def export():
    """Export a controller for a target: `piezoloop export c --scenario run.toml --out DIR`."""


@export.command("c")
@click.option("--scenario", "scenario_file", type=click.Path(dir_okay=False), required=True,
              help="TOML scenario file of the sampled loop ([run] sample_time > 0).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True,
              help="Directory for piezoloop_controller.h and piezoloop_controller.c "
                   "(created if missing).")
@click.option("--force", is_flag=True, help="Overwrite the two files if they exist.")
def export_c_command(scenario_file, out_dir, force):
    """Write the scenario's controller as C99: piezoloop_controller.h and .c.

    The double build at -ffp-contract=off returns the bits of piezoloop.Controller.step;
    -DPIEZOLOOP_SINGLE builds it in float (docs/deploy.md).
    """
    from pathlib import Path

    from ..codegen import HEADER, SOURCE, controller_from_scenario, export_c
    from ..scenario import load_scenario

    if not out_dir.strip():
        fail("--out: empty directory name; give a path such as build/")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        fail(f"--out: {out} is a file, not a directory")
    if out.exists():
        for name in (HEADER, SOURCE):
            check_output_path(out / name, force)
    else:
        from .._files import check_output_folder
        check_output_folder(out)
    controller = controller_from_scenario(load_scenario(scenario_file))
    header, source = export_c(controller, out, overwrite=force)
    click.echo(f"wrote {header} and {source} ({controller.kind}, Ts = "
               f"{controller.sample_time:g} s, {controller.delay_samples} sample(s) of delay)")
