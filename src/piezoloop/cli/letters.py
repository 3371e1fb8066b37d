"""``piezoloop letters``: the authors' four sister letters, reproduced (issue 18)."""

from pathlib import Path

import click

from .common import fail
from ..letters import LETTERS


@click.command()
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True,
              help="Directory for results.json, summary.md and the figures.")
@click.option("--letter", "names", type=click.Choice(list(LETTERS)), multiple=True,
              help="Run only this letter (repeatable); default: all four.")
@click.option("--switch", "switches", multiple=True, metavar="NAME=VALUE",
              help="A letter's switch (repeatable; with one --letter): where the shipped "
                   "model and the printed letter differ, e.g. --switch sat=atan. "
                   "docs/letters.md lists each letter's switches.")
@click.option("--quick", is_flag=True, help="Shortened runs (the tests' horizons).")
@click.option("--force", is_flag=True, help="Overwrite files in --out not written by piezoloop.")
def letters(out_dir, names, switches, quick, force):
    """Reproduce the sister letters from their Simulink models: one row per compared number
    (letter, case, quantity, unit, published, reproduced) in results.json.

    \b
    piezoloop letters --out letters/
    piezoloop letters --out letters/ --letter dahl-2023
    piezoloop letters --out atan/ --letter force-barrier-2023 --switch sat=atan
    """
    from .. import letters as L
    from .._files import check_output_folder
    if not out_dir.strip():
        fail("--out: empty directory name; give a path such as letters/")
    out = Path(out_dir)
    check_output_folder(out)
    chosen = dict(L.parse_switch(t) for t in switches)
    runs = L.run(list(names), quick=quick, switches=chosen, echo=click.echo)
    command = "piezoloop letters" + "".join(f" --letter {n}" for n in names) \
        + "".join(f" --switch {t}" for t in switches) + (" --quick" if quick else "")
    written = L.write(out, runs, force=force, command=command)
    click.echo(L.summary_markdown(runs, command))
    click.echo(f"wrote {len(written)} files to {out}/")
