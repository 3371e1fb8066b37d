"""The continuous loop before and after a refactor: several source trees, CPU time, alternated.

Each tree (``name=path/to/src``) runs in child processes of its own, with a numba cache of its
own (``$TMPDIR/piezoloop-ab-<name>``, kept between runs so the first round compiles and the
next ones load), the trees alternated round after round; each figure is the best over the
rounds of the best of N calls, in CPU time of the child (``time.process_time``: less moved by
the other jobs of a shared machine than wall time). The first tree is the baseline every
other is divided by. Workloads: ode5 at 1e-4 s over 10 s through ``pl.simulate``; stiff
(Rodas5P) 1e-8 on a 1e-3 s grid; ``monte_carlo(200)`` on one thread; the general path (a
3-tone MultiSine reference, a 10-play Prandtl-Ishlinskii plant, ode5; the MultiSine, stiff).

Run: ``.venv/bin/python benchmarks/record_ab.py before=/tmp/old/src after=src --rounds 3``
(issue 16's record refactor, docs/performance.md "The continuous loop on one record").
"""

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r'''
import time, warnings
warnings.simplefilter("ignore")
import piezoloop as pl
import piezoloop.models as M
import piezoloop.signals as S
from piezoloop.batch import monte_carlo
ms = S.MultiSine(amplitudes=(40.0, 20.0, 10.0), frequencies=(0.5, 3.0, 12.0))
pi = M.PrandtlIshlinskii.approximating(pl.TABLE_I[1], n_operators=10, u_max=120.0)
work = {
    "ode5 1e-4 s, 10 s": (lambda: pl.simulate(t_end=10.0), 15),
    "stiff 1e-8, record 1e-3 s": (lambda: pl.simulate(t_end=10.0, solver="stiff", record_dt=1e-3,
                                                      rtol=1e-8, atol=1e-8), 15),
    "monte_carlo(200), 1 thread": (lambda: monte_carlo(n_runs=200, workers=1), 3),
    "general: MultiSine, ode5": (lambda: pl.simulate(t_end=10.0, reference=ms,
                                                     check_stability=False), 7),
    "general: 10-play PI, ode5": (lambda: pl.simulate(t_end=10.0, params=pi, model=pl.TABLE_I[1],
                                                      check_stability=False), 7),
    "general: MultiSine, stiff": (lambda: pl.simulate(t_end=10.0, reference=ms, solver="stiff"), 7),
}
for name, (f, n) in work.items():
    f()   # load or compile
    best = 1e9
    for _ in range(n):
        t = time.process_time()
        f()
        best = min(best, time.process_time() - t)
    print(f"{name}\t{best}")
'''


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trees", nargs="+", help="name=path/to/src; the first is the baseline")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    trees = dict(t.split("=", 1) for t in args.trees)
    best = {name: {} for name in trees}
    for r in range(args.rounds):
        for name, src in trees.items():
            cache = Path(tempfile.gettempdir()) / f"piezoloop-ab-{name}"
            env = dict(os.environ, PYTHONPATH=str(Path(src).resolve()), NUMBA_CACHE_DIR=str(cache))
            out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True,
                                 text=True)
            if out.returncode:
                raise SystemExit(out.stderr[-2000:])
            for line in out.stdout.strip().splitlines():
                k, v = line.split("\t")
                best[name][k] = min(best[name].get(k, 1e9), float(v))
        print(f"round {r}: load average {os.getloadavg()[0]:.2f}", flush=True)
    base = next(iter(trees))
    print(f"{'workload':28s}" + "".join(f"{n:>12s}" for n in trees)
          + "".join(f"{n + '/' + base:>16s}" for n in list(trees)[1:]))
    for k in best[base]:
        print(f"{k:28s}" + "".join(f"{best[n][k] * 1e3:10.2f}ms" for n in trees)
              + "".join(f"{best[n][k] / best[base][k]:16.3f}" for n in list(trees)[1:]))


if __name__ == "__main__":
    main()
