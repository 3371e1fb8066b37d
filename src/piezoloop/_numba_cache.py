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
# on the new packs: silently wrong numbers. So each kernel module has a stamp, the digest of
# the sources of its import closure (itself and the package modules it imports, directly
# or through others), kept beside the cache; ``import piezoloop`` drops the cached kernels
# of exactly the modules whose digest differs. An edit of _hand_kernels.py recompiles the
# hand's kernels only; an edit of _kernels.py, which every kernel module imports, all of
# them. numba has no option for this (its ``cache=True`` is per function and per file).
STAMP = "piezoloop-kernel-sources.json"
_NUMBA_IMPORT = re.compile(rb"^(?:from\s+numba[\s.]|import\s+numba\b)", re.M)
_CLOSURE_MARK = re.compile(rb"^# numba-cache-closure: (\S+)\s*$", re.M)
"""A kernel module whose compiled code holds functions registered from modules it does not
import (``_kernels.plant_rate``: the models' plant blocks) names them on such a line, a path
relative to its folder; the closure follows it as an import."""
_RELATIVE_IMPORT = re.compile(
    rb"^from\s+(\.+)([\w.]*)\s+import\s+([\w\s,()]+?)(?:#.*)?$", re.M)


def _imported_modules(text, parent):
    """Package-relative modules that ``text`` (a module in folder ``parent``) imports at top level.

    ``from .a import x`` and ``from ..b.c import y`` name a module (``a.py``,
    ``../b/c.py``, or the package ``__init__.py`` of a folder); ``from . import a, b``
    names the modules ``a`` and ``b`` of the folder.
    """
    names = []
    for dots, mod, what in _RELATIVE_IMPORT.findall(text):
        base = parent
        for _ in range(len(dots) - 1):
            base = base.parent
        if mod:
            target = base.joinpath(*mod.decode().split("."))
            names += [target.with_suffix(".py"), target / "__init__.py"]
        else:   # from . import a, b
            for w in what.replace(b"(", b"").replace(b")", b"").split(b","):
                w = w.strip().split()[0].decode() if w.strip() else ""
                if w:
                    names += [base / (w + ".py"), base / w / "__init__.py"]
    names += [parent.joinpath(*m.decode().split("/")) for m in _CLOSURE_MARK.findall(text)]
    return names


def _package_texts(package_dir):
    root = Path(package_dir) if package_dir else Path(__file__).resolve().parent
    texts = {}
    for path in sorted(root.rglob("*.py")):
        try:
            texts[path] = path.read_bytes()
        except OSError:
            continue
    return root, texts


def kernel_closures(package_dir=None):
    """``{kernel module: [its import closure]}``, paths relative to the package, sorted.

    A kernel module has a top-level numba import; its closure is itself and every
    package module it imports at top level, directly or through others (their
    constants and inlined helpers are frozen into its compiled code: the Rosenbrock
    tableaux of ``integrate.py``, the helpers of ``_kernels.py``). An import of numba
    inside a function (``digital.controller_cfunc``: compiled on each call, never
    cached) or the text "from numba" elsewhere does not make a kernel module.
    """
    return _closures(*_package_texts(package_dir))


def _closures(root, texts):
    out = {}
    for p in sorted(p for p, text in texts.items()
                    if _NUMBA_IMPORT.search(text) and p != root / "_numba_cache.py"):
        # (this module compiles nothing; the kernel modules import it for the stamp)
        seen, todo = {p}, [p]
        while todo:
            cur = todo.pop()
            for q in _imported_modules(texts[cur], cur.parent):
                if q in texts and q not in seen and q != root / "_numba_cache.py":
                    seen.add(q)
                    todo.append(q)
        out[p.relative_to(root).as_posix()] = sorted(q.relative_to(root).as_posix()
                                                     for q in seen)
    return out


def kernel_sources(package_dir=None):
    """The kernels' sources, sorted ``(name, bytes)``: every module of every kernel closure."""
    root, texts = _package_texts(package_dir)
    names = sorted({n for closure in _closures(root, texts).values() for n in closure})
    return [(n, texts[root / n]) for n in names]


def _digest(names, texts, root):
    import hashlib

    h = hashlib.sha256()
    for name in names:
        text = texts[root / name]
        h.update(name.encode() + b"\0" + len(text).to_bytes(8, "little") + text)
    return h.hexdigest()


def module_digests(package_dir=None):
    """``{kernel module: sha256 (hex) over the names and bytes of its import closure}``."""
    root, texts = _package_texts(package_dir)
    return {m: _digest(closure, texts, root) for m, closure in _closures(root, texts).items()}


def sources_digest(package_dir=None):
    """sha256 (hex) over the names and bytes of :func:`kernel_sources` (all kernel modules)."""
    root, texts = _package_texts(package_dir)
    names = sorted({n for closure in _closures(root, texts).values() for n in closure})
    return _digest(names, texts, root)


_PACKAGE_DIGESTS = {}
"""This process's :func:`module_digests` of the package itself: the kernel modules each check
their stamp at import, and the package's sources are read and hashed once for all of them."""


def _cache_prefix(module):
    """numba names a kernel's cache files ``<module stem>.<qualname>-<line>.<python>...``."""
    return Path(module).stem + "."


def _read_stamp(stamp):
    import json

    try:
        data = json.loads(stamp.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def drop_if_sources_changed(module_file=None):
    """Clear the cached kernels of every module whose import closure changed since they were filled.

    Each kernel module calls this with its own ``__file__`` as the last step of its
    import, after its kernels are defined and before any runs (numba loads a cached
    kernel at its first call); without ``module_file`` every kernel module is checked.
    Returns the removed files. A missing or unreadable stamp counts as every module
    changed. Errors (a read-only install, a race with another process) leave the
    cache as it is: numba's own per-file check still applies.
    """
    import json

    if not _PACKAGE_DIGESTS:
        _PACKAGE_DIGESTS.update(module_digests())
    digests = dict(_PACKAGE_DIGESTS)
    if module_file is not None:
        root = Path(__file__).resolve().parent
        name = Path(module_file).resolve().relative_to(root).as_posix()
        digests = {name: digests[name]}
    removed = []
    for directory in cache_dirs():
        stamp = directory / STAMP
        try:
            old = _read_stamp(stamp)
            stale = [m for m, d in digests.items() if old.get(m) != d]
            if not stale:
                continue
            new = dict(old, **digests)
            for module in stale:   # the directory is piezoloop's own
                for pattern in ("*.nbi", "*.nbc"):
                    for f in directory.glob(_cache_prefix(module) + pattern):
                        f.unlink(missing_ok=True)
                        removed.append(f)
            directory.mkdir(parents=True, exist_ok=True)
            tmp = directory / (STAMP + f".{os.getpid()}.tmp")
            tmp.write_text(json.dumps(new, indent=1, sort_keys=True) + "\n")
            os.replace(tmp, stamp)
        except OSError:
            pass
    return removed
