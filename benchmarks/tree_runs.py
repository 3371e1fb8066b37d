"""What the benchmarks that set this tree against another share: child processes, alternation.

Each tree runs in child processes of its own (``PYTHONPATH`` its ``src``, its own numba
cache), and the trees alternate round after round, so that a change of the shared machine's
load falls on both (``monte_carlo_trees.py``, ``stiff_rows_trees.py``,
``stiff_instructions.py``, ``stiff_compile.py``).
"""

import argparse
import os
import subprocess
import sys
import time

SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src")
"""This tree's ``src``."""

ROWS_SETUP = r"""
import math, sys
import numpy as np
import piezoloop as pl
from piezoloop import _kernels as K
from piezoloop.batch import draw_plants, monte_carlo
n = int(sys.argv[1])
sc = pl.make_scenario(1, "corrected")
plants = np.ascontiguousarray(draw_plants(sc.plant, n, 0.2, seed=0))
P, z0 = sc.loop(), sc.initial.to_state()

def rows(record_dt):
    # the kernel one worker of monte_carlo(n, seed=0) runs, scored on a record_dt grid
    n_grid = int(math.floor(10.0 / record_dt + 1e-9)) + 1
    out = np.zeros((n, 5)), np.zeros(n, dtype=np.int64), np.zeros(n), np.zeros((n, 4))
    K.integrate_stiff_rows(plants, P, sc.law, z0, 10.0, record_dt, n_grid, 1e-6, 1e-6,
                           1e-6, 10.0, 10_000_000, 1e6, 2.0, *out)
    return out
"""
"""Child code: the rows of ``monte_carlo(n, seed=0)`` (``n = argv[1]``) and ``rows(dt)``."""


def child(code, src, cache, *args, prefix=()):
    """stdout of ``python -c code args`` on the tree of ``src`` (numba cache ``cache``, or
    the environment's when None), behind the command ``prefix`` (valgrind, say)."""
    env = dict(os.environ, PYTHONPATH=src)
    if cache:
        env["NUMBA_CACHE_DIR"] = cache
    return subprocess.run([*prefix, sys.executable, "-c", code, *map(str, args)], env=env,
                          check=True, capture_output=True, text=True).stdout


def alternate(rounds, trees, run):
    """``run(*spec)`` for each ``(name, *spec)`` of ``trees``, round after round; yields
    ``(round, name, result)``."""
    for k in range(rounds):
        for name, *spec in trees:
            yield k + 1, name, run(*spec)


def numbers(code):
    """``run(src, cache, *args)``: the numbers that ``child(code, ...)`` prints."""
    return lambda src, cache, *args: [float(v) for v in child(code, src, cache, *args).split()]


def parse(doc, rounds, runs=None, only=None):
    """``--old-src`` (required), ``--rounds``, with a default ``runs`` ``--runs``, and with
    the choices ``only`` ``--only`` (all of them by default)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--old-src", required=True)
    ap.add_argument("--rounds", type=int, default=rounds)
    if runs is not None:
        ap.add_argument("--runs", type=int, default=runs)
    if only is not None:
        ap.add_argument("--only", nargs="+", choices=only, default=list(only))
    return ap.parse_args()


def timed(main):
    """``main()``, then its wall seconds."""
    t0 = time.perf_counter()
    main()
    print(f"{time.perf_counter() - t0:.0f} s")
