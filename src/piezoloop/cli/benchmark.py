"""``piezoloop benchmark``: the corrected law against tuned baselines (one table)."""

import time
from pathlib import Path

import click

from .common import fail


@click.command("benchmark")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Directory for results.json, summary.md and the figures.")
@click.option("--quick", is_flag=True,
              help="Set 1, ideal, realistic and pi-plant (the field's references realistic "
                   "only), short runs (tests).")
@click.option("--scheduler", default=None,
              help="threads (default), processes, synchronous, or a dask.distributed "
                   "address tcp://host:port.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Pool size (default: the usable cores).")
@click.option("--no-figures", is_flag=True, help="Skip the figures.")
@click.option("--force", is_flag=True, help="Overwrite the files of an earlier run in --out.")
def benchmark_command(out_dir, quick, scheduler, workers, no_figures, force):
    """Every controller x reference x condition x plant; the comparison table.

    Units: µm, V, s. The method is in docs/baselines.md.
    """
    from .. import benchmark_suite
    from .._files import check_destinations, check_output_folder

    if not out_dir.strip():   # Path("") is the current folder: never write there by accident
        fail("--out: empty directory name; give a path such as bench/")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        fail(f"{out} is not a directory")
    if not out.parent.exists():
        fail(f"directory {out.parent} does not exist")
    for name in ("results.json", "summary.md"):
        if (out / name).exists() and not force:
            fail(f"{out / name} exists; use --force to overwrite it")
    # every file of the set, before the suite runs (a directory, a dangling link, a figure
    # of an earlier run without --force)
    check_destinations([out / n for n in benchmark_suite.output_names(quick, not no_figures)],
                       force)
    t0 = time.perf_counter()
    check_output_folder(out)  # before the suite: an unwritable --out fails at once
    rows, files = benchmark_suite.write(str(out), quick=quick, scheduler=scheduler,
                                        workers=workers, make_figures=not no_figures,
                                        overwrite=force)
    click.echo(f"{len(rows)} rows in {time.perf_counter() - t0:.1f} s -> "
               f"{out / 'results.json'}, {out / 'summary.md'}, {len(files)} figures")
