"""Cold compile cost of the plant blocks: one workload in an empty numba cache, per source tree.

The plant registry (docs/models.md, "A model is a plant block") inlines every registered
model's rate into each general-path driver and its sampled advance into the sampled plant's
step, so a new model costs compile time even in runs that do not use it. This script runs
one workload in a child process with a fresh ``NUMBA_CACHE_DIR`` for each ``--src`` tree,
alternately and back to back, and prints the child's user CPU and wall seconds and their
ratio to the first tree (the baseline, measured in the same run). CPU seconds are the
steadier figure on a shared machine.

Workloads: ``general`` (a Prandtl-Ishlinskii plant on ode5, adaptive and stiff and in the
sampled loop, 0.01 s each: every general driver and the sampled plant, no Dahl code run)
and ``dahl`` (the same on the Dahl plant; needs a tree that has ``models.Dahl``).

Run: ``.venv/bin/python benchmarks/plant_compile.py general --src /tmp/old/src src``
(``git archive <commit> | tar -x -C /tmp/old`` gives an old tree; about a minute a tree).
"""

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

WORKLOADS = {
    "general": """
pi = M.PrandtlIshlinskii(thresholds=(0, 5, 10), weights=(1, .3, .2))
for s in ("ode5", "adaptive", "stiff"):
    pl.simulate(params=pi, t_end=0.01, solver=s, warn=False)
pl.simulate(params=pi, t_end=0.01, sample_time=1e-4, warn=False)
""",
    "dahl": """
D = M.Dahl(m_p=1e-2, c_p=40.0, d_p=1e4, k_p=1e4, gamma=2e3, alpha=1.0, beta=0.1)
for s in ("ode5", "adaptive", "stiff"):
    pl.simulate(params=D, model=pl.TABLE_I[1], t_end=0.01, solver=s, warn=False)
pl.simulate(params=D, model=pl.TABLE_I[1], t_end=0.01, sample_time=1e-4, warn=False)
""",
}


def run_cold(src, workload):
    """(user CPU s, wall s) of ``workload`` in a child with ``src`` first and an empty cache."""
    code = "import warnings; warnings.simplefilter('ignore')\n" \
           "import piezoloop as pl\nfrom piezoloop import models as M\n" + WORKLOADS[workload]
    with tempfile.TemporaryDirectory(prefix="piezoloop-compile-") as cache:
        env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=cache)
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], env=env, check=True)
        wall = time.perf_counter() - t0
        return resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime - before, wall


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("workload", choices=sorted(WORKLOADS))
    ap.add_argument("--src", nargs="+", type=Path,
                    default=[Path(__file__).resolve().parent.parent / "src"],
                    help="source trees (the first is the baseline)")
    args = ap.parse_args(argv)
    base = None
    for src in args.src:
        cpu, wall = run_cold(src.resolve(), args.workload)
        base = base or (cpu, wall)
        print(f"{args.workload:8s} {str(src):40s} user CPU {cpu:6.1f} s ({cpu / base[0]:.2f}x)  "
              f"wall {wall:6.1f} s ({wall / base[1]:.2f}x)", flush=True)


if __name__ == "__main__":
    main()
