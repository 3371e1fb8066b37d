"""Instructions of ``monte_carlo``'s kernel on this tree and another (callgrind): no timer.

    python benchmarks/stiff_instructions.py --old-src DIR [--runs 20]

On a shared machine a few per cent of CPU time are within the load's noise; the count of
instructions executed is not. Each tree runs in its own process under ``valgrind
--tool=callgrind --instr-atstart=no`` (its own numba cache: ``/tmp/nbc_stiff_rows_old`` for
``DIR``, the environment's for this tree), warms up uninstrumented (cache load, first
calls), then counts, one after the other: ``_kernels.integrate_stiff_rows`` on the rows of
``monte_carlo(runs, seed=0)`` scored on the 1e-4 s grid (what a worker runs), the same rows
on a 1 s grid (the steps), and ``monte_carlo(runs, workers=1, seed=0)`` (the kernel and the
Python around it). ``benchmarks/c/callgrind_toggle.c`` (compiled here with ``cc``) starts,
dumps and stops the counting through ctypes. Prints instructions a run and the ratios.
Needs valgrind and a C compiler; a few minutes.
"""

import argparse
import glob
import os
import re
import subprocess
import tempfile

from tree_runs import ROWS_SETUP, child

HERE = os.path.dirname(os.path.abspath(__file__))

CHILD = ROWS_SETUP + r"""
import ctypes
cg = ctypes.CDLL(sys.argv[2])
rows(1e-4), rows(1.0), monte_carlo(n_runs=2, workers=1)
cg.cg_start()
rows(1e-4)
cg.cg_dump()
rows(1.0)
cg.cg_dump()
monte_carlo(n_runs=n, workers=1, seed=0)
cg.cg_dump()
cg.cg_stop()
"""


def instructions(src, cache, runs, lib, tmp, name):
    base = os.path.join(tmp, f"cg.{name}")
    # warm the cache outside valgrind (a cold compile under it would take an hour)
    child(CHILD, src, cache, runs, lib)
    child(CHILD, src, cache, runs, lib, prefix=("valgrind", "--tool=callgrind",
                                                "--instr-atstart=no",
                                                f"--callgrind-out-file={base}"))
    counts = []
    for path in sorted(glob.glob(base + ".*"), key=lambda p: int(p.rsplit(".", 1)[1])):
        with open(path) as f:
            text = f.read()
        m = re.search(r"^(?:summary|totals): (\d+)", text, re.M)
        counts.append(int(m.group(1)))
    return counts[:3]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old-src", required=True)
    ap.add_argument("--runs", type=int, default=20)
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="piezoloop-cg-")
    lib = os.path.join(tmp, "callgrind_toggle.so")
    subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", lib,
                    os.path.join(HERE, "c", "callgrind_toggle.c")], check=True)
    res = {}
    for name, src, cache in (("other", a.old_src, "/tmp/nbc_stiff_rows_old"),
                             ("this", os.path.join(HERE, "..", "src"), None)):
        res[name] = instructions(src, cache, a.runs, lib, tmp, name)
    labels = ("kernel, 1e-4 s grid", "kernel, 1 s grid (steps)", "monte_carlo(workers=1)")
    for i, label in enumerate(labels):
        n_, o_ = res["this"][i], res["other"][i]
        print(f"{label:26s}: this {n_ / a.runs / 1e6:.3f} M instructions a run, other "
              f"{o_ / a.runs / 1e6:.3f} M (x{n_ / o_:.4f})")
    n_, o_ = res["this"], res["other"]
    print(f"{'the grid (difference)':26s}: this {(n_[0] - n_[1]) / a.runs / 1e6:.3f} M, "
          f"other {(o_[0] - o_[1]) / a.runs / 1e6:.3f} M "
          f"(x{(n_[0] - n_[1]) / (o_[0] - o_[1]):.4f})")
    print(f"{'around the kernel':26s}: this {(n_[2] - n_[0]) / a.runs / 1e6:.3f} M, "
          f"other {(o_[2] - o_[0]) / a.runs / 1e6:.3f} M")


if __name__ == "__main__":
    main()
