"""The law as a runtime integer against the law as a compile-time constant (issue 16).

The continuous drivers take the law as an int (``Scenario.law``: ``_kernels.LAW_*``) and
branch on it at run time; every law shares one compiled driver per loop type. Dispatching
the law by its record's type instead compiles each driver once per law. This script
measures both on ``_kernels.integrate_fixed`` (ode5, the paper's configuration), each in a
child process with an empty numba cache:

* ``runtime``: the driver called with ``law`` an ``int64``, once per law (one compilation
  serves the three laws);
* ``by law``: the driver called from a compiled two-line wrapper with the law a constant,
  so numba types it as ``Literal[int](law)`` and compiles the driver, the assembler and the
  law's dispatch once per law -- what a law-typed record would cost -- with the other
  branches pruned.

It prints the compilations and seconds (numba's compile events, nested ones subtracted as
in ``tests/conftest.py``), and, warm, the best of 7 ode5 runs of 10 s at 1e-4 s of the
corrected law through each: whether the specialisation buys speed.

Run: ``.venv/bin/python benchmarks/law_dispatch.py`` (about 2 minutes cold).
"""

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "src"
TESTS = SRC.parent / "tests"

CHILD = r'''
import sys
import time
import numpy as np
from numba import njit
import piezoloop as pl
from piezoloop import _kernels as K, integrate

sys.path.insert(0, sys.argv[1])   # tests/: compile_times, the test plugin's listener
from compile_times import CompileTimes
times = CompileTimes().register()

MODE = "{mode}"
tab = integrate.DORMAND_PRINCE
a, b, c = tab.stages
n = 100_000
rec = np.empty(n + 1), np.empty((n + 1, K.N_STATE)), np.empty((n + 1, K.N_OUT))
z_end = np.empty(K.N_STATE)

def wrapper(law):
    # the law a constant of the wrapper: numba types it as Literal[int](law)
    src = ("def w(z0, a, b, c, P, rt, rz, ro, ze):\n"
           f"    return K.integrate_fixed(z0, 0.0, 1e-4, {{n}}, 1, a, b, c, P, {{law}}, 1e6,"
           " rt, rz, ro, ze, 0)\n")
    ns = {{"K": K}}
    exec(src, ns)
    return njit(ns["w"])

runs = {{}}
for name in ("open-loop", "published", "corrected"):
    sc = pl.make_scenario(1, name, warn=False)
    P, z0 = sc.loop(), sc.initial.to_state()
    if MODE == "runtime":
        call = (lambda z0=z0, P=P, law=sc.law: K.integrate_fixed(
            z0, 0.0, 1e-4, n, 1, a, b, c, P, law, 1e6, *rec, z_end, 0))
    else:
        w = wrapper(sc.law)
        call = lambda z0=z0, P=P, w=w: w(z0, a, b, c, P, *rec, z_end)
    call()
    runs[name] = call
best = float("inf")
for _ in range(7):
    t0 = time.perf_counter()
    runs["corrected"]()
    best = min(best, time.perf_counter() - t0)
import hashlib
print(sum(times.count.values()), sum(times.own.values()), best, hashlib.sha256(rec[2].tobytes()).hexdigest())
'''


def run(mode):
    cache = tempfile.mkdtemp(prefix="piezoloop-law-")
    try:
        env = dict(os.environ, PYTHONPATH=str(SRC), NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", CHILD.format(mode=mode), str(TESTS)],
                             env=env,
                             capture_output=True, text=True)
        if out.returncode:
            raise RuntimeError(out.stderr[-2000:])
        n, sec, best, digest = out.stdout.split()[-4:]
        return int(n), float(sec), float(best), digest
    finally:
        shutil.rmtree(cache, ignore_errors=True)


def main():
    print(f"load average {os.getloadavg()[0]:.2f}")
    print(f"{'law':10s} {'compilations':>12s} {'compile s':>10s} {'ode5 10 s corrected':>20s}")
    rt = run("runtime")
    print(f"{'runtime':10s} {rt[0]:12d} {rt[1]:10.1f} {rt[2] * 1e3:17.1f} ms", flush=True)
    bl = run("by law")
    print(f"{'by law':10s} {bl[0]:12d} {bl[1]:10.1f} {bl[2] * 1e3:17.1f} ms")
    print(f"{'ratio':10s} {bl[0] / rt[0]:12.2f} {bl[1] / rt[1]:10.2f} {bl[2] / rt[2]:20.3f}")
    print(f"the corrected law's record, same bits both ways: {rt[3] == bl[3]}")
    print(f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
