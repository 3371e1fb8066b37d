"""The compile cache follows the kernels' sources, not only each kernel's own file.

numba revalidates a cached kernel against its own file only; a kernel whose
imported constants or inlined helpers changed elsewhere kept its stale machine
code (after a merge, a baseline kernel ran the old plant-pack layout and
diverged at once). ``import piezoloop`` drops the cached kernels of each module
whose import closure's digest differs from its stamp beside the cache, and only
those (an edit of the hand's kernels keeps the continuous loop's).
"""

import json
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


def test_closures_are_transitive_and_read_aliases_and_parent_imports(tmp_path):
    """``from . import m as alias`` and ``from ..pkg.mod import x`` count, through any depth."""
    (tmp_path / "_a.py").write_text("from numba import njit\nfrom . import _b as B\n")
    (tmp_path / "_b.py").write_text("from .c import X\n")
    (tmp_path / "c.py").write_text("X = 1\n")
    sub = tmp_path / "models"
    sub.mkdir()
    (sub / "__init__.py").write_text("")
    (sub / "_m.py").write_text("import numba\nfrom .._b import Y  # helper\n")
    (tmp_path / "d.py").write_text("D = 0\n")
    closures = C.kernel_closures(tmp_path)
    assert closures == {"_a.py": ["_a.py", "_b.py", "c.py"],
                        "models/_m.py": ["_b.py", "c.py", "models/_m.py"]}
    d0 = C.module_digests(tmp_path)
    (tmp_path / "d.py").write_text("D = 1\n")       # in no closure
    assert C.module_digests(tmp_path) == d0
    (sub / "_m.py").write_text("import numba\nfrom .._b import Y  # edited\n")
    d1 = C.module_digests(tmp_path)
    assert d1["_a.py"] == d0["_a.py"] and d1["models/_m.py"] != d0["models/_m.py"]
    (tmp_path / "c.py").write_text("X = 2\n")        # in both closures
    d2 = C.module_digests(tmp_path)
    assert d2["_a.py"] != d1["_a.py"] and d2["models/_m.py"] != d1["models/_m.py"]


def test_the_package_hashes_its_kernel_modules_and_integrate_not_the_cache_module():
    names = [n for n, _ in C.kernel_sources()]
    assert {"_kernels.py", "_digital_kernels.py", "integrate.py"} <= set(names)
    assert "_numba_cache.py" not in names and "digital.py" not in names
    closures = C.kernel_closures()
    # the hand's kernels read the sampled loop's helpers (imported as ``DK``)
    assert "_digital_kernels.py" in closures["_hand_kernels.py"]
    assert "_hand_kernels.py" not in closures["_kernels.py"]


def test_a_closure_mark_adds_the_registered_modules_it_names(tmp_path):
    """``# numba-cache-closure: models/__init__.py`` follows that module as an import: the
    drivers' compiled code holds the plant blocks the models register, so an edit of a
    model must drop them (and only the modules the mark names are added)."""
    (tmp_path / "_k.py").write_text(
        "from numba import njit\n# numba-cache-closure: models/__init__.py\n")
    sub = tmp_path / "models"
    sub.mkdir()
    (sub / "__init__.py").write_text("from .m import M\n")
    (sub / "m.py").write_text("M = 1\n")
    (tmp_path / "other.py").write_text("O = 1\n")
    assert C.kernel_closures(tmp_path) == {
        "_k.py": ["_k.py", "models/__init__.py", "models/m.py"]}
    d0 = C.module_digests(tmp_path)
    (sub / "m.py").write_text("M = 2\n")
    assert C.module_digests(tmp_path)["_k.py"] != d0["_k.py"]
    # in the package: every model module is in the closure of the drivers that run it
    closures = C.kernel_closures()
    for kernel in ("_kernels.py", "_digital_kernels.py", "_baseline_kernels.py"):
        assert {"models/prandtl_ishlinskii.py", "models/bouc_wen.py"} <= set(closures[kernel])


def _cached_of(cache_dir, stem):
    return [p for p in _cached(cache_dir) if p.name.startswith(stem + ".")]


def test_a_stale_stamp_drops_that_modules_kernels_only(tmp_path):
    cache = tmp_path / "cache"
    # fill the cache with one small kernel of each of two modules
    _python("import piezoloop, piezoloop._kernels as K, piezoloop._digital_kernels as D;"
            "K.dither_wave(0.25); D.quantise(0.3, -1.0, 1.0, 0.25)", cache)
    kernels, digital = _cached_of(cache, "_kernels"), _cached_of(cache, "_digital_kernels")
    assert kernels and digital, "the kernels were not cached"
    stamps = list(cache.rglob(C.STAMP))
    assert len(stamps) == 1
    digests = C.module_digests()
    # _kernels imports the options (_jit) and the Bouc-Wen leaf, which stamp themselves too
    loaded = {m: digests[m] for m in ("_kernels.py", "_digital_kernels.py", "_jit.py",
                                      "_bouc_wen_kernels.py")}
    assert json.loads(stamps[0].read_text()) == loaded   # each imported module stamps itself
    # same sources: a second import keeps every cached file
    _python("import piezoloop._digital_kernels", cache)
    assert _cached_of(cache, "_kernels") == kernels
    # the sampled loop's closure changed: its kernels go, the others stay
    stamp = json.loads(stamps[0].read_text())
    stamp["_digital_kernels.py"] = "0" * 64
    stamps[0].write_text(json.dumps(stamp))
    _python("import piezoloop._digital_kernels", cache)
    assert _cached_of(cache, "_digital_kernels") == []
    assert _cached_of(cache, "_kernels") == kernels
    assert json.loads(stamps[0].read_text()) == loaded
    # an unreadable stamp: every module counts as changed
    stamps[0].write_text("not json")
    _python("import piezoloop._digital_kernels", cache)
    assert _cached(cache) == []
    # and the kernel compiles and caches again
    assert _python("import piezoloop, piezoloop._kernels as K; print(K.dither_wave(0.25))", cache) == "6.0"
    assert _cached_of(cache, "_kernels")
