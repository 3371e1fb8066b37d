"""``monte_carlo(200)`` on this tree and another, alternating, each in its own process.

    python benchmarks/monte_carlo_trees.py --old-src DIR [--rounds 3] [--runs 200]

``DIR`` is another tree's ``src`` (``git archive REV src | tar -x -C /tmp/old``); it runs
with its own numba cache (``$OLD_NUMBA_CACHE_DIR``, default ``/tmp/nbc_monte_carlo_old``),
this tree with the environment's.
Each process warms up, then times ``monte_carlo(runs, seed=0)`` on one thread (CPU time,
less moved by other jobs than wall) and on every core (wall), seven times each, and prints
the minimum and the median; the rounds alternate the trees so that a change of load falls
on both. The last lines are the ratios of the medians (this tree / the other).
"""

import os
import statistics

from tree_runs import SRC, alternate, numbers, parse, timed

CHILD = """
import os, statistics, sys, time
import piezoloop as pl
n = int(sys.argv[1])
pl.monte_carlo(n_runs=4, workers=1)
one, par = [], []
for _ in range(7):
    c0 = time.process_time(); pl.monte_carlo(n_runs=n, seed=0, workers=1)
    one.append(time.process_time() - c0)
    t0 = time.perf_counter(); pl.monte_carlo(n_runs=n, seed=0)
    par.append(time.perf_counter() - t0)
print(min(one), statistics.median(one), min(par), statistics.median(par), os.getloadavg()[0])
"""


OLD_CACHE = os.environ.get("OLD_NUMBA_CACHE_DIR", "/tmp/nbc_monte_carlo_old")


def main():
    a = parse(__doc__, 3, 200)
    here = SRC
    res = {"this": [], "old": []}
    trees = (("old", a.old_src, OLD_CACHE, a.runs), ("this", here, None, a.runs))
    for k, name, r in alternate(a.rounds, trees, numbers(CHILD)):
        res[name].append(r)
        print(f"round {k} {name:4s}: 1 thread CPU min {r[0]:.3f} median {r[1]:.3f} s; "
              f"all cores wall min {r[2]:.3f} median {r[3]:.3f} s; load {r[4]:.2f}",
              flush=True)
    for i, label in ((1, "1 thread CPU"), (3, "all cores wall")):
        new = statistics.median(r[i] for r in res["this"])
        old = statistics.median(r[i] for r in res["old"])
        print(f"{label}, median of the rounds' medians: {new:.3f} s against {old:.3f} s "
              f"(x{new / old:.2f})")


if __name__ == "__main__":
    timed(main)
