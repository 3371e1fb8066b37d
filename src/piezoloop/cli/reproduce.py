"""``piezoloop reproduce``: Section V of the paper, its figures and metrics."""

from pathlib import Path

import click

from ..params import load_params
from .common import fail


@click.command()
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
