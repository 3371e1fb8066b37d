"""The compile cache follows the kernels' sources, not only each kernel's own file.

numba revalidates a cached kernel against its own file only; a kernel whose
imported constants or inlined helpers changed elsewhere kept its stale machine
code (after a merge, a baseline kernel ran the old plant-pack layout and
diverged at once). ``import piezoloop`` now drops the cache when the digest
of the modules that import numba differs from the stamp beside it.
"""

import os
import subprocess
import sys

from piezoloop import _numba_cache as C


def _python(code, cache_dir):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True)
    return out.stdout.strip()


def _cached(cache_dir):
    return sorted(p for p in cache_dir.rglob("*") if p.suffix in (".nbi", ".nbc"))


def test_digest_follows_kernel_sources_only(tmp_path):
    (tmp_path / "_k.py").write_text("from numba import njit\nX = 1\n")
    (tmp_path / "cli.py").write_text("import click\n")
    sub = tmp_path / "laws"
    sub.mkdir()
    (sub / "_lk.py").write_text("import numba\n")
    d0 = C.sources_digest(tmp_path)
    assert [n for n, _ in C.kernel_sources(tmp_path)] == ["_k.py", "laws/_lk.py"]
    (tmp_path / "cli.py").write_text("import click  # edited\n")
    assert C.sources_digest(tmp_path) == d0
    (tmp_path / "_k.py").write_text("from numba import njit\nX = 2\n")
    d1 = C.sources_digest(tmp_path)
    assert d1 != d0
    (sub / "_lk.py").write_text("import numba\nY = 0\n")
    assert C.sources_digest(tmp_path) not in (d0, d1)


def test_kernel_sources_are_import_lines_and_the_modules_they_import(tmp_path):
    """A numba import line makes a kernel module, and the package modules it imports count
    (their constants are frozen into the compiled code); the words "from numba" in a
    string, or numba imported inside a function (never cached), do not."""
    (tmp_path / "_k.py").write_text("import math\nfrom numba import njit\n"
                                    "from .tables import A as _A, B  # coefficients\n"
                                    "from . import helpers\n")
    (tmp_path / "tables.py").write_text("A = 1.0\n")
    (tmp_path / "helpers.py").write_text("H = 2\n")
    (tmp_path / "cache.py").write_text('WHY = b"from numba"\n')
    (tmp_path / "late.py").write_text("def f():\n    from numba import cfunc\n")
    (tmp_path / "other.py").write_text("from .late import f\n")
    assert [n for n, _ in C.kernel_sources(tmp_path)] == ["_k.py", "helpers.py", "tables.py"]
    d0 = C.sources_digest(tmp_path)
    (tmp_path / "late.py").write_text("def f():\n    from numba import cfunc  # edited\n")
    assert C.sources_digest(tmp_path) == d0
    (tmp_path / "tables.py").write_text("A = 2.0\n")
    assert C.sources_digest(tmp_path) != d0


def test_the_package_hashes_its_kernel_modules_and_integrate_not_the_cache_module():
    names = [n for n, _ in C.kernel_sources()]
    assert {"_kernels.py", "_digital_kernels.py", "integrate.py"} <= set(names)
    assert "_numba_cache.py" not in names and "digital.py" not in names


def test_a_stale_stamp_drops_the_cache_and_a_current_one_keeps_it(tmp_path):
    cache = tmp_path / "cache"
    # fill the cache with one small kernel
    _python("import piezoloop, piezoloop._kernels as K; K.sgn(-2.0)", cache)
    files = _cached(cache)
    assert files, "the kernel was not cached"
    stamps = list(cache.rglob(C.STAMP))
    assert len(stamps) == 1
    assert stamps[0].read_text().strip() == C.sources_digest()
    # same sources: a second import keeps every cached file
    _python("import piezoloop", cache)
    assert _cached(cache) == files
    # a cache filled from other sources: the import drops it and restamps
    stamps[0].write_text("0" * 64 + "\n")
    _python("import piezoloop", cache)
    assert _cached(cache) == []
    assert stamps[0].read_text().strip() == C.sources_digest()
    # and the kernel compiles and caches again
    assert _python("import piezoloop, piezoloop._kernels as K; print(K.sgn(-2.0))", cache) == "-1.0"
    assert _cached(cache)
