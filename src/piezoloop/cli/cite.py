"""``piezoloop cite``: how to cite piezoloop and the letters it implements."""

import click


@click.command()
@click.option("--format", "fmt", type=click.Choice(["bibtex", "cff"]), default="bibtex",
              show_default=True,
              help="bibtex: @software for piezoloop and @article for each letter; "
                   "cff: the CITATION.cff file.")
def cite(fmt):
    """Print how to cite piezoloop and the letters it implements.

    \b
    piezoloop cite > piezoloop.bib
    piezoloop cite --format cff
    """
    from ..citation import bibtex, cff

    click.echo(bibtex() if fmt == "bibtex" else cff(), nl=False)
