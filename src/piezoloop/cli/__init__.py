"""The ``piezoloop`` command line (click): the group, :func:`main`, and how failures end.

Every failure ends as one line ``error: ...`` on stderr, without a
traceback: exit status 2 for bad input, unwritable outputs, arithmetic
out of range and internal errors; 130 for Ctrl-C, 143 for SIGTERM. No file
of the user's is overwritten without ``--force``, outputs are checked for
writability before any computation, and every output is written atomically
(:mod:`piezoloop._files`).

Layout: this module holds the group :data:`cli` and :func:`main`;
:mod:`piezoloop.cli.common` what the commands share (the one-line failure
:func:`~piezoloop.cli.common.fail`, output checks, the scenario options of ``simulate``);
one module per command (``simulate``, ``reproduce``, ``identify`` with ``excite``,
``hand``, ``benchmark``, ``scenario``, ``tune``, ``cite``, ``export``, ``letters``), each
defining plain click commands that no module here imports until that command runs
(:data:`COMMANDS`), so ``piezoloop --help``, ``--version`` and ``cite`` load neither numba
nor numpy. The command modules import :mod:`~piezoloop.cli.common`, never this module.
"""

import importlib
import os
import signal
import sys
import textwrap
import threading
import warnings
from typing import NamedTuple

import click

from .. import __version__

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 128 + signal.SIGTERM
TRACEBACK_ENV = "PIEZOLOOP_TRACEBACK"
"""Set to 1 to let unexpected exceptions propagate with their traceback (debugging, tests)."""


class Command(NamedTuple):
    """Where a command lives and the line ``piezoloop --help`` shows for it."""

    module: str
    """Its module in :mod:`piezoloop.cli`."""
    attribute: str
    """The click command (or group) in that module."""
    summary: str
    """The first sentence of its help, as click would shorten it (a test checks they agree)."""


COMMANDS = {
    "benchmark": Command("benchmark", "benchmark_command",
                         "Every controller x reference x condition x plant; the comparison "
                         "table."),
    "cite": Command("cite", "cite", "Print how to cite piezoloop and the letters it implements."),
    "excite": Command("identify", "excite",
                      "Write an identification experiment: a decaying multi-sine voltage."),
    "export": Command("export", "export", "Export a controller for a target: `piezoloop export c "
                      "--scenario run.toml --out DIR`."),
    "hand": Command("hand", "hand",
                    "Grasp an object with three piezoelectric fingers (docs/hand.md)."),
    "identify": Command("identify", "identify", "Identify d_p, A_bw, B_bw, G_bw and tau of the "
                        "plant from a recording of (t, u, y)."),
    "letters": Command("letters", "letters", "Reproduce the sister letters from their Simulink "
                       "models: one row per compared number (letter, case, quantity, unit, "
                       "published, reproduced) in results.json."),
    "reproduce": Command("reproduce", "reproduce", "Section V of the paper: Figures 4-9, "
                         "metrics.json and summary.md, for the corrected law, the published "
                         "law as printed (_published) and as its authors coded it (_as_coded)."),
    "scenario": Command("scenario", "scenario", "Print the scenario template, or check FILE and "
                        "print it with every default filled in."),
    "simulate": Command("simulate", "simulate", "Simulate one scenario and print its metrics."),
    "tune": Command("tune", "tune", "Tune the corrected law's digital gains for an identified "
                    "stage; write a scenario."),
}
"""Every subcommand: name -> :class:`Command`."""


class Terminated(KeyboardInterrupt):
    """Raised in the main thread by SIGTERM, so that ``finally`` blocks clean up."""


class _Group(click.Group):
    """The top-level group: a command's module is imported when the command is looked up.

    This is click's documented pattern for lazy subcommands (``list_commands`` and
    ``get_command`` overridden); the help listing is written from :data:`COMMANDS`, which
    spares ``piezoloop --help`` the imports of every command (numba, numpy, the kernels).
    """

    def list_commands(self, ctx):
        return sorted(set(self.commands) | set(COMMANDS))

    def get_command(self, ctx, cmd_name):
        if cmd_name not in self.commands and cmd_name in COMMANDS:
            where = COMMANDS[cmd_name]
            module = importlib.import_module(f"{__name__}.{where.module}")
            self.add_command(getattr(module, where.attribute), cmd_name)
        return self.commands.get(cmd_name)

    def format_commands(self, ctx, formatter):
        names = self.list_commands(ctx)
        limit = formatter.width - 6 - max(len(n) for n in names)
        rows = []
        for name in names:
            if name in COMMANDS:
                # click's own shortening (Command.get_short_help_str) of the same sentence
                text = COMMANDS[name].summary
                if len(text) > limit:
                    text = textwrap.shorten(text, limit, placeholder="...",
                                            break_on_hyphens=False)
            else:
                text = self.commands[name].get_short_help_str(limit)
            rows.append((name, text))
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="piezoloop")
def cli():
    """piezoloop: hysteretic piezoelectric actuators, as in Flores & Rakotondrabe (2022).

    Units everywhere: µm, V, s.
    """


_EXPECTED = (KeyboardInterrupt, click.exceptions.Abort, click.ClickException, OSError,
             OverflowError, FloatingPointError, ZeroDivisionError, MemoryError)


def warn_to_stderr(message, category, filename, lineno, file=None, line=None):
    click.echo(f"warning: {message}", err=True)


def _is_internal(exc):
    """An exception none of the handlers expects: a bug, reported as an internal error."""
    from .. import _numba_cache
    # imported here, not at the top: piezoloop.params loads numba, which --help does without
    from ..params import PiezoloopError
    return isinstance(exc, Exception) and not isinstance(exc, (*_EXPECTED, PiezoloopError)) \
        and not _numba_cache.is_cache_error(exc)


def describe_error(exc):
    """(message, exit status) of the one ``error:`` line for ``exc``; None if not ours."""
    from .. import _numba_cache
    from ..params import PiezoloopError

    if isinstance(exc, Terminated):
        return "terminated by SIGTERM; no partial output was left", EXIT_TERMINATED
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted; no partial output was left", EXIT_INTERRUPTED
    if isinstance(exc, click.exceptions.Abort):
        return "aborted", 1
    if isinstance(exc, click.ClickException):  # UsageError included
        return exc.format_message().splitlines()[0], EXIT_USAGE
    if isinstance(exc, PiezoloopError):
        return (str(exc).splitlines() or [type(exc).__name__])[0], EXIT_USAGE
    if isinstance(exc, Exception) and _numba_cache.is_cache_error(exc):
        return (f"numba's compile cache is unreadable ({type(exc).__name__}) even after "
                f"clearing it; delete {_numba_cache.describe_dirs()} and run again"), EXIT_USAGE
    if isinstance(exc, OSError):
        from .common import os_reason
        where = f" ({exc.filename})" if exc.filename else ""
        return f"{os_reason(exc)}{where}", EXIT_USAGE
    if isinstance(exc, (OverflowError, FloatingPointError, ZeroDivisionError)):
        return (f"arithmetic out of range ({type(exc).__name__}: "
                f"{(str(exc).splitlines() or [''])[0]}); the parameters or options drive "
                "the computation beyond floating-point range: check them"), EXIT_USAGE
    if isinstance(exc, MemoryError):
        return "out of memory; shorten the run or record less often", EXIT_USAGE
    if isinstance(exc, Exception):
        text = (str(exc).splitlines() or [""])[0]
        return (f"internal error: {type(exc).__name__}: {text} (please report, with the "
                "command; PIEZOLOOP_TRACEBACK=1 shows the traceback)"), EXIT_USAGE
    return None


def _invoke(argv):
    # make_context/invoke rather than cli.main: click's main turns Ctrl-C into
    # Abort after printing an empty line, and SIGTERM would go the same way.
    try:
        with cli.make_context("piezoloop", argv) as ctx:
            cli.invoke(ctx)
    except click.exceptions.Exit as exc:
        return exc.exit_code
    return 0


def _invoke_recovering_cache(argv):
    """Run the command; if numba's cache fails to load, clear it and run once more."""
    from .. import _numba_cache

    try:
        return _invoke(argv)
    except Exception as exc:
        if not _numba_cache.is_cache_error(exc):
            raise
        removed = _numba_cache.clear()
        click.echo(f"warning: numba's compile cache was unreadable ({type(exc).__name__}); "
                   f"removed {len(removed)} file(s) in {_numba_cache.describe_dirs()} and "
                   "compiling again", err=True)
    return _invoke(argv)


def _signal_cause(exc):
    """``exc``, or the Ctrl-C or SIGTERM exception it was raised from.

    An extension module's initialisation turns whatever interrupts it into its own error:
    pybind11's modules (matplotlib's ``_image``, ``ft2font``, imported lazily while a
    figure is written) raise ``ImportError("initialization failed")`` *from* the
    :class:`Terminated` our handler raised, which would otherwise be reported as an
    internal error with exit status 2. Only ``__cause__`` (``raise ... from``) is
    followed: an error raised by a clean-up after the signal (``__context__``) is its own.
    """
    seen, cause = set(), exc
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, KeyboardInterrupt):
            return cause
        seen.add(id(cause))
        cause = cause.__cause__
    return exc


def _raise_terminated(signum, frame):
    # Once: a second SIGTERM must not interrupt the clean-up the first started.
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise Terminated()


def main(argv=None):
    """Console entry point; returns the exit status instead of raising."""
    argv = list(sys.argv[1:] if argv is None else argv)
    old_showwarning = warnings.showwarning
    warnings.showwarning = warn_to_stderr
    in_main_thread = threading.current_thread() is threading.main_thread()
    old_sigterm = signal.signal(signal.SIGTERM, _raise_terminated) if in_main_thread else None
    try:
        return _invoke_recovering_cache(argv)
    except BaseException as exc:  # noqa: B902 -- every failure becomes one line
        exc = _signal_cause(exc)
        described = describe_error(exc)
        if described is None:  # SystemExit, GeneratorExit: not ours to report
            raise
        message, status = described
        if _is_internal(exc) and os.environ.get(TRACEBACK_ENV):
            raise
        click.echo(f"error: {message}", err=True)
        return status
    finally:
        warnings.showwarning = old_showwarning
        if in_main_thread:
            signal.signal(signal.SIGTERM, signal.SIG_DFL if old_sigterm is None else old_sigterm)
