"""The stiff kernel call of this tree against another's: best of 60 per process, alternating.

``K.integrate_stiff`` (Rodas5P) on set 1's corrected loop, 1 s, rtol = atol = 1e-6, metrics
only (``monte_carlo``'s form) and recording 10001 points (``simulate``'s); each tree in its
own child processes with its own numba cache (the first round fills it and is not counted),
four rounds, alternating, so the machine's load moves both alike. The kernel alone: the
Python around it (``pl.simulate``) is the same code on both trees, and at 1 ms a call its
timing under load varies more than the kernel's.

    python benchmarks/stiff_kernel_time.py --old-src /tmp/main/src
"""

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

CHILD = r'''
import time, numpy as np, piezoloop as pl
from piezoloop import _kernels as K
sc = pl.make_scenario(1, "corrected", "none", warn=False)
P, z0 = sc.loop(), sc.initial.to_state()
def call(n):
    rec = [np.empty(n), np.empty((n, 6)), np.empty((n, 5))]
    K.integrate_stiff(z0, 0.0, 1.0, 1e-4, 10001, 1e-6, 1e-6, 1e-6, 1.0, 10**7, P, sc.law, 1e6,
                      2.0, *rec, np.empty(6), np.zeros(4), np.zeros(5))
for n in (0, 10001):
    call(n)
    best = 1e9
    for _ in range(60):
        t0 = time.perf_counter(); call(n); best = min(best, time.perf_counter() - t0)
    print(best)
'''


def best(src, cache):
    env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=str(cache))
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True,
                         text=True, check=True)
    return [float(v) for v in out.stdout.split()[-2:]]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old-src", type=Path, required=True)
    ap.add_argument("--cache-dir", type=Path, default=None)
    args = ap.parse_args(argv)
    root = args.cache_dir or Path(tempfile.mkdtemp(prefix="piezoloop-stiff-"))
    print(f"load average {os.getloadavg()[0]:.2f}")
    trees = {"new": SRC, "old": args.old_src}
    times = {k: [] for k in trees}
    for rnd in range(5):
        for k, src in trees.items():
            t = best(src, root / k)
            if rnd:
                times[k].append(t)
    for i, what in enumerate(("metrics only", "recorded 10001 points")):
        n = min(t[i] for t in times["new"])
        o = min(t[i] for t in times["old"])
        print(f"{what:22s} this tree {n * 1e3:.3f} ms, old tree {o * 1e3:.3f} ms, "
              f"new/old {n / o:.3f}")


if __name__ == "__main__":
    main()
