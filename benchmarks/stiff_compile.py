"""The error-controlled drivers' first calls in an empty numba cache: this tree against another.

    python benchmarks/stiff_compile.py --old-src DIR [--rounds 2] [--only adaptive ...]

Each child process (its own empty ``NUMBA_CACHE_DIR``) makes the first calls that compile the
continuous loop's Rosenbrock and adaptive kernels: ``solver="stiff"``, ``"rodas5"``,
``"rodas4"`` and ``"adaptive"`` on the paper's loop and on the general path (a MultiSine
reference), ``monte_carlo`` (``integrate_stiff_rows``) and the Dahl letter's stiff run (the
generic driver on another record), 10 ms each; ``--only`` some of them. It prints the CPU seconds of compilation
(``tests/compile_times.py`` with ``time.thread_time``: what the other jobs on a shared machine
move least), the count of compilations, and the functions that cost most; the trees
alternate over ``--rounds``, and the last line is the ratio of the medians (this / other).
``DIR`` is another tree's ``src`` (``git archive REV src | tar -x -C /tmp/old``).
"""

import json
import os
import statistics
import tempfile

from tree_runs import SRC, alternate, child, parse, timed

HERE = os.path.dirname(os.path.abspath(__file__))

CHILD = r"""
import json, sys, time, warnings
warnings.simplefilter("ignore")
sys.path.insert(0, sys.argv[1])
from compile_times import CompileTimes
ct = CompileTimes(clock=time.thread_time).register()
import piezoloop as pl
from piezoloop import signals as S
ref = S.MultiSine(amplitudes=(40.0, 20.0), frequencies=(0.5, 3.0))
w0 = time.perf_counter()
only = sys.argv[2].split(",")
for solver in ("stiff", "rodas5", "rodas4", "adaptive"):
    if solver in only:
        pl.simulate(t_end=0.01, solver=solver, check_stability=False)
        pl.simulate(t_end=0.01, solver=solver, reference=ref, check_stability=False)
if "monte_carlo" in only:
    pl.monte_carlo(n_runs=2, t_end=0.01, workers=1)
import numpy as np
from piezoloop import solvers
from piezoloop.integrate import RODAS5P
from piezoloop.letters import dahl as D
x0 = np.array([0.25, 1.0, 2.0])
"dahl" in only and D.simulate_loop_stiff(D.build("variations"), np.concatenate([x0, np.zeros(5), x0]), 4e-3, 2e-4,
                      np.zeros(3), solvers.rosenbrock_tableau(RODAS5P), 1e-7, 1e-7, 4e-3, 10**6)
wall = time.perf_counter() - w0
print(json.dumps({"own": ct.own, "count": ct.count, "wall": wall}))
"""


PARTS = ("stiff", "rodas5", "rodas4", "adaptive", "monte_carlo", "dahl")


def run(src, only):
    cache = tempfile.mkdtemp(prefix="piezoloop-stiff-compile-")
    out = child(CHILD, src, cache, os.path.join(HERE, "..", "tests"), ",".join(only))
    return json.loads(out.strip().splitlines()[-1])


def main():
    a = parse(__doc__, 2, only=PARTS)
    tot = {"this": [], "old": []}
    for k, name, r in alternate(a.rounds, (("old", a.old_src, a.only), ("this", SRC, a.only)),
                                  run):
        total = sum(r["own"].values())
        tot[name].append(total)
        top = sorted(r["own"].items(), key=lambda kv: -kv[1])[:6]
        print(f"round {k} {name:4s}: {total:6.1f} s CPU compiling, "
              f"{sum(r['count'].values())} compilations, wall {r['wall']:.1f} s, load "
              f"{os.getloadavg()[0]:.2f}; " + ", ".join(
                  f"{n.rsplit('.', 1)[-1]} {s:.1f} ({r['count'][n]})" for n, s in top),
              flush=True)
    new, old = statistics.median(tot["this"]), statistics.median(tot["old"])
    print(f"compile CPU s, median of the rounds: this {new:.1f} against {old:.1f} "
          f"(x{new / old:.2f})")


if __name__ == "__main__":
    timed(main)
