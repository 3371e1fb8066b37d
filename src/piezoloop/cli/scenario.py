"""``piezoloop scenario``: start a scenario file from the template, or check one."""

import click

from .common import fail


@click.command()
@click.argument("file", required=False, type=click.Path(dir_okay=False))
@click.option("--template", is_flag=True,
              help="Print a commented scenario file holding the defaults.")
def scenario(file, template):
    """Print the scenario template, or check FILE and print it with every default filled in.

    \b
    piezoloop scenario --template > run.toml
    piezoloop simulate --scenario run.toml --t-end 2
    """
    import tomli_w

    from ..scenario import load_scenario
    from ..scenario import template as make_template

    if template == (file is not None):
        fail("give either --template or a scenario FILE to check")
    if template:
        click.echo(make_template(), nl=False)
        return
    click.echo(tomli_w.dumps(load_scenario(file).to_dict()), nl=False)
