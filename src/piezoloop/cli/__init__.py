"""Thin command-line layer over the library (click).

Every failure ends as one line ``error: ...`` on stderr, without a
traceback: exit status 2 for bad input, unwritable outputs, arithmetic
out of range and internal errors; 130 for Ctrl-C, 143 for SIGTERM. No file
of the user's is overwritten without ``--force``, outputs are checked for
writability before any computation, and every output is written atomically
(:mod:`piezoloop._files`). Subcommands live in ``cli_*`` modules and register
on :data:`cli`.
"""

import errno
import os
import signal
import sys
import threading
import warnings
from pathlib import Path

import click

from .. import __version__
from ..params import PiezoloopError

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 128 + signal.SIGTERM
TRACEBACK_ENV = "PIEZOLOOP_TRACEBACK"
"""Set to 1 to let unexpected exceptions propagate with their traceback (debugging, tests)."""


class Terminated(KeyboardInterrupt):
    """Raised in the main thread by SIGTERM, so that ``finally`` blocks clean up."""


class _Group(click.Group):
    """A group whose usage errors are reported as one ``error:`` line."""


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="piezoloop")
def cli():
    """piezoloop: hysteretic piezoelectric actuators, as in Flores & Rakotondrabe (2022).

    Units everywhere: µm, V, s.
    """


def fail(message):
    """Raise the error that :func:`main` prints as ``error: message``."""
    raise PiezoloopError(message)


def check_output_dir(directory, option="--out"):
    """Fail now, before any computation, if no file can be created in ``directory``."""
    from .._files import check_writable_dir

    directory = Path(directory)
    if not directory.exists():
        fail(f"{option}: directory {directory} does not exist")
    if not directory.is_dir():
        fail(f"{option}: {directory} is a file, not a directory")
    try:
        check_writable_dir(directory)
    except OSError as exc:
        fail(f"{option}: cannot write in {directory}: {_os_reason(exc)}")


def check_output_path(path, force, suffixes=None, option="--out"):
    """Validate an output file path before computing: name, suffix, overwrite, writability."""
    if path is None or str(path).strip() == "":
        fail(f"{option}: empty file name; give a path such as run.csv")
    path = Path(path)
    if suffixes is not None and path.suffix.lower() not in suffixes:
        fail(f"{path}: unsupported file type {path.suffix or '(none)'}; use one of "
             + ", ".join(suffixes))
    if path.is_dir():
        fail(f"{path} is a directory")
    if path.exists() and not force:
        fail(f"{path} exists; use --force to overwrite it")
    check_output_dir(path.parent, option)
    return path


def print_json(obj):
    """Print ``obj`` as JSON; non-finite numbers become ``null`` with a warning."""
    from ..io import json_text
    click.echo(json_text(obj))


def warn_to_stderr(message, category, filename, lineno, file=None, line=None):
    click.echo(f"warning: {message}", err=True)


_HINTS = {
    errno.ENOSPC: "free some space or write somewhere else",
    errno.EDQUOT: "free some space or write somewhere else",
    errno.EROFS: "write somewhere else",
    errno.EACCES: "check the permissions or write somewhere else",
    errno.EPERM: "check the permissions or write somewhere else",
    errno.ENOTDIR: "a part of the path is a file, not a directory",
    errno.EISDIR: "it is a directory; give a file name",
    errno.ENOENT: "check the path",
    errno.ENAMETOOLONG: "use a shorter name",
}


def _os_reason(exc):
    reason = exc.strerror or str(exc) or type(exc).__name__
    hint = _HINTS.get(exc.errno)
    return f"{reason}; {hint}" if hint else reason


_EXPECTED = (KeyboardInterrupt, click.exceptions.Abort, click.ClickException, PiezoloopError,
             OSError, OverflowError, FloatingPointError, ZeroDivisionError, MemoryError)


def _is_internal(exc):
    """An exception none of the handlers expects: a bug, reported as an internal error."""
    from .. import _numba_cache
    return isinstance(exc, Exception) and not isinstance(exc, _EXPECTED) \
        and not _numba_cache.is_cache_error(exc)


def describe_error(exc):
    """(message, exit status) of the one ``error:`` line for ``exc``; None if not ours."""
    from .. import _numba_cache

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
        where = f" ({exc.filename})" if exc.filename else ""
        return f"{_os_reason(exc)}{where}", EXIT_USAGE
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


# Subcommands register themselves on ``cli`` when imported.
from . import common  # noqa: E402,F401
from . import identify  # noqa: E402,F401
from . import hand  # noqa: E402,F401
from . import benchmark  # noqa: E402,F401
from . import scenario  # noqa: E402,F401
from . import tune  # noqa: E402,F401
from . import cite  # noqa: E402,F401
from . import export  # noqa: E402,F401
from . import letters  # noqa: E402,F401
