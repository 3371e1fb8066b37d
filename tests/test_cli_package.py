"""The ``cli/`` package: commands load on use, ``--help`` lists them all without loading them.

The group (``piezoloop.cli``) imports a command's module only when that command is looked up
(``COMMANDS``); these tests check that the listing written from the registry is the one click
writes from the loaded commands, and that the cheap calls stay cheap in what they import.
"""

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import click
import pytest

from piezoloop.cli import COMMANDS, cli

CLI_DIR = Path(__file__).resolve().parents[1] / "src" / "piezoloop" / "cli"


def _loaded(name):
    return cli.get_command(None, name)


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_each_registered_command_loads_under_its_name_with_its_summary(name):
    command = _loaded(name)
    assert isinstance(command, click.Command)
    assert command.name == name
    assert command.callback.__module__ == f"piezoloop.cli.{COMMANDS[name].module}"
    # the line --help shows without loading the command is click's own for the loaded one
    assert COMMANDS[name].summary == command.get_short_help_str(limit=10_000)


def test_the_registry_holds_every_command_of_the_package():
    """A click command defined in a module of cli/ but missing from COMMANDS is caught."""
    found, subcommands = {}, set()
    for path in CLI_DIR.glob("*.py"):
        if path.stem == "__init__":
            continue
        module = importlib.import_module(f"piezoloop.cli.{path.stem}")
        for attribute, value in vars(module).items():
            if isinstance(value, click.Command) and value.callback.__module__ == module.__name__:
                found[value.name] = (path.stem, attribute)
                if isinstance(value, click.Group):
                    subcommands |= set(value.commands)
    top = {name: where for name, where in found.items() if name not in subcommands}
    assert top == {name: (c.module, c.attribute) for name, c in COMMANDS.items()}


def test_the_lazy_listing_equals_clicks_listing_of_the_loaded_commands():
    for name in COMMANDS:
        _loaded(name)
    plain = click.Group("piezoloop", commands={n: _loaded(n) for n in COMMANDS})
    for width in (60, 80, 120):
        lazy_f, plain_f = click.HelpFormatter(width=width), click.HelpFormatter(width=width)
        cli.format_commands(click.Context(cli), lazy_f)
        click.Group.format_commands(plain, click.Context(plain), plain_f)
        assert lazy_f.getvalue() == plain_f.getvalue()
        assert all(n in lazy_f.getvalue() for n in COMMANDS)


@pytest.mark.parametrize("argv, extra", [(["--help"], ()), (["--version"], ()),
                                         (["cite"], ("piezoloop.cli.cite",))])
def test_help_version_and_cite_load_neither_numba_nor_numpy_nor_another_command(argv, extra):
    code = ("import sys\nfrom piezoloop.cli import main\n"
            f"rc = main({argv!r})\n"
            "print(rc, sorted(m for m in sys.modules if m.split('.')[0] in ('numba', 'numpy')"
            " or m.startswith('piezoloop.cli.')), file=sys.stderr)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stderr.strip() == f"0 {sorted(extra)!r}"


def test_no_command_module_imports_the_group():
    """The command modules import ``.common`` and the library, never ``piezoloop.cli``'s
    ``__init__`` (no import circle: the group imports them, not the other way round)."""
    for path in CLI_DIR.glob("*.py"):
        if path.stem == "__init__":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                assert not (node.level == 1 and node.module is None), (path.name, node.lineno)
                assert node.module not in ("piezoloop.cli",), (path.name, node.lineno)


def test_every_relative_import_of_the_commands_names_a_module_that_exists():
    """``from .x`` in ``cli/`` is ``piezoloop.cli.x``, ``from ..x`` is ``piezoloop.x``: an import
    written for the old flat ``cli_*.py`` files (``from .instruments import ...`` inside a
    command) fails only when that command runs, so every one, at any depth, is checked here."""
    package = CLI_DIR.parent
    for path in CLI_DIR.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.ImportFrom) or node.level == 0 or node.module is None:
                continue
            base = {1: CLI_DIR, 2: package}[node.level] / node.module.replace(".", "/")
            assert base.with_suffix(".py").is_file() or (base / "__init__.py").is_file(), (
                f"{path.name}:{node.lineno}: from {'.' * node.level}{node.module} "
                "names no module")
