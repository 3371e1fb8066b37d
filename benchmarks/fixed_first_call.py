"""The first call of the fixed-step driver, in CPU seconds, in an empty numba cache.

What the generic driver ``solvers.fixed`` costs to compile for the continuous loop
(``_kernels.integrate_fixed`` with ode5's unrolled tuples, then ode4's arrays, on the paper's
record) and for a letter (``letters.finite_time.simulate``, 0.01 s). Each call runs in a child
process with a fresh ``NUMBA_CACHE_DIR``; CPU time (``process_time``) rather than wall, since
the other jobs of a shared machine move wall time by tens of percent. With ``--old-src`` the
same in that tree, alternately, and the ratio of the medians.

Run: ``.venv/bin/python benchmarks/fixed_first_call.py [--old-src /tmp/main/src] [--repeat 3]``
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

CHILD = r"""
import json, time, numpy as np
from piezoloop import _kernels as K
from piezoloop.api import make_scenario
from piezoloop.integrate import DORMAND_PRINCE, FIXED_SOLVERS
sc = make_scenario(1, "corrected", "paper", warn=False)
P, n = sc.loop(), 100
rec = [np.empty(n + 1), np.empty((n + 1, 6)), np.empty((n + 1, 5))]
out = {}
for name in ("ode5", "ode4"):
    tab = DORMAND_PRINCE if name == "ode5" else FIXED_SOLVERS[name]
    t = time.process_time()
    K.integrate_fixed(sc.initial.to_state(), 0.0, 1e-4, n, 1, *tab.stages, P, sc.law, 1e6,
                      *rec, np.empty(6), 0)
    out[name] = time.process_time() - t
from piezoloop.letters import finite_time as F
t = time.process_time()
F.simulate(F.make_loop(), t_end=0.01)
out["letter"] = time.process_time() - t
print(json.dumps(out))
"""


def first_calls(src):
    cache = tempfile.mkdtemp(prefix="piezoloop-first-")
    try:
        env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True,
                             text=True, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])
    finally:
        shutil.rmtree(cache, ignore_errors=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old-src", help="src folder of the tree to compare against")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    trees = {"this": SRC} if not args.old_src else {"this": SRC, "old": Path(args.old_src)}
    got = {k: [] for k in trees}
    for _ in range(args.repeat):
        for name, src in trees.items():
            r = first_calls(src)
            got[name].append(r)
            print(f"{name:5s} ode5 {r['ode5']:5.2f} s  ode4 {r['ode4']:5.2f} s  letter "
                  f"{r['letter']:5.2f} s CPU  (load average {os.getloadavg()[0]:.2f})",
                  flush=True)
    med = {k: {w: statistics.median(r[w] for r in v) for w in ("ode5", "ode4", "letter")}
           for k, v in got.items()}
    for k, m in med.items():
        print(f"median {k:5s} ode5 {m['ode5']:5.2f}  ode4 {m['ode4']:5.2f}  letter "
              f"{m['letter']:5.2f}")
    if "old" in med:
        print("this/old " + "  ".join(f"{w} {med['this'][w] / med['old'][w]:.2f}x"
                                      for w in ("ode5", "ode4", "letter")))


if __name__ == "__main__":
    main()
