"""Recognise and clear a corrupt numba compile cache of piezoloop's kernels.

numba caches compiled kernels as ``*.nbi`` (index) and ``*.nbc`` (code)
files, in the package's ``__pycache__`` or under ``NUMBA_CACHE_DIR``. A file
truncated by a full disk or an interrupted write makes every later call
fail while loading it (``UnpicklingError``, ``EOFError``, an LLVM bitcode
error, ...), until the files are deleted. The CLI uses :func:`is_cache_error`
to recognise such a failure by where it was raised (numba's cache loader),
:func:`clear` to remove piezoloop's cache files, and then retries once.
"""

import os
import re
import sys
from pathlib import Path

_LOADERS = {"load_overload", "_load_overload", "_load_index", "_load_data", "rebuild",
            "_rebuild"}
_CACHING = os.path.join("numba", "core", "caching.py")


def _chain(exc):
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        yield exc
        exc = exc.__cause__ or exc.__context__


def is_cache_error(exc):
    """True if ``exc`` (or an exception it chains to) was raised loading numba's cache."""
    for e in _chain(exc):
        tb = e.__traceback__
        while tb is not None:
            code = tb.tb_frame.f_code
            if code.co_filename.endswith(_CACHING) and code.co_name in _LOADERS:
                return True
            tb = tb.tb_next
    return False


def cache_dirs():
    """Directories holding the compile cache of piezoloop's loaded kernels."""
    dirs = set()
    for name, module in list(sys.modules.items()):
        if module is None or not (name == "piezoloop" or name.startswith("piezoloop.")):
            continue
        for obj in list(vars(module).values()):
            path = getattr(getattr(obj, "_cache", None), "_cache_path", None)
            if isinstance(path, str) and path:
                dirs.add(Path(path))
    if not dirs:  # numba's internals moved: fall back to its default, in-tree location
        dirs.add(Path(__file__).resolve().parent / "__pycache__")
    return sorted(dirs)


def clear():
    """Remove the ``*.nbi`` / ``*.nbc`` files of piezoloop's cache; return them.

    Only the directories of piezoloop's own kernels are touched: numba names
    them after the package (``piezoloop/__pycache__`` or
    ``$NUMBA_CACHE_DIR/piezoloop_<hash>``).
    """
    removed = []
    for directory in cache_dirs():
        for pattern in ("*.nbi", "*.nbc"):
            for f in directory.glob(pattern):
                try:
                    f.unlink()
                    removed.append(f)
                except OSError:  # gone already, or not ours to remove: the retry says
                    pass
    return removed


def describe_dirs():
    """The cache directories as one comma-separated string, for messages."""
    return ", ".join(str(d) for d in cache_dirs())


# --- a cache compiled from other sources -------------------------------------------------
# numba checks a cached kernel against the time stamp and size of the file that defines it,
# but not of the files it imports from: a kernel in _baseline_kernels.py that reads slot
# constants or inlines helpers of _digital_kernels.py keeps its old machine code when only
# _digital_kernels.py changes (a merge, a checkout, an edit), and then runs the old layout
# on the new packs: silently wrong numbers. So the package keeps one stamp, the digest of
# the kernels' sources, beside the cache, and drops the whole cache when it differs. numba
# has no option for this (its ``cache=True`` is per function).
STAMP = "piezoloop-kernel-sources.sha256"
_NUMBA_IMPORT = re.compile(rb"^(?:from\s+numba[\s.]|import\s+numba\b)", re.M)
_RELATIVE_IMPORT = re.compile(rb"^from\s+\.(\w*)\s+import\s+([\w\s,()]+?)(?:#.*)?$", re.M)


def _imported_modules(text, parent):
    """Package-relative modules that ``text`` (a module in folder ``parent``) imports at top level."""
    names = []
    for mod, what in _RELATIVE_IMPORT.findall(text):
        if mod:
            names.append(parent / (mod.decode() + ".py"))
        else:   # from . import a, b
            names += [parent / (w.strip().decode() + ".py")
                      for w in what.replace(b"(", b"").replace(b")", b"").split(b",")
                      if w.strip()]
    return names


def kernel_sources(package_dir=None):
    """The kernels' sources, sorted: the package's ``.py`` files with a top-level numba import,
    and the package modules those import at top level (their constants are frozen into the
    compiled code: the Rosenbrock tableaux of ``integrate.py``).

    An import of numba inside a function (``digital.controller_cfunc``: compiled on each
    call, never cached) or the text "from numba" elsewhere does not count.
    """
    root = Path(package_dir) if package_dir else Path(__file__).resolve().parent
    texts = {}
    for path in sorted(root.rglob("*.py")):
        try:
            texts[path] = path.read_bytes()
        except OSError:
            continue
    kernels = {p for p, text in texts.items() if _NUMBA_IMPORT.search(text)}
    found = set(kernels)
    for p in kernels:
        found.update(q for q in _imported_modules(texts[p], p.parent) if q in texts)
    return [(p.relative_to(root).as_posix(), texts[p]) for p in sorted(found)]


def sources_digest(package_dir=None):
    """sha256 (hex) over the names and bytes of :func:`kernel_sources`."""
    import hashlib

    h = hashlib.sha256()
    for name, text in kernel_sources(package_dir):
        h.update(name.encode() + b"\0" + len(text).to_bytes(8, "little") + text)
    return h.hexdigest()


def drop_if_sources_changed():
    """Clear the cache when the kernels' sources differ from those that filled it.

    Called once by ``import piezoloop``, after the kernel modules are imported and
    before any kernel runs (numba loads a cached kernel at its first call).
    Returns the removed files. Errors (a read-only install, a race with another
    process) leave the cache as it is: numba's own per-file check still applies.
    """
    digest = sources_digest()
    removed = []
    for directory in cache_dirs():
        stamp = directory / STAMP
        try:
            if stamp.is_file() and stamp.read_text().strip() == digest:
                continue
            for pattern in ("*.nbi", "*.nbc"):   # the directory is piezoloop's own
                for f in directory.glob(pattern):
                    f.unlink(missing_ok=True)
                    removed.append(f)
            directory.mkdir(parents=True, exist_ok=True)
            tmp = directory / (STAMP + f".{os.getpid()}.tmp")
            tmp.write_text(digest + "\n")
            os.replace(tmp, stamp)
        except OSError:
            pass
    return removed
