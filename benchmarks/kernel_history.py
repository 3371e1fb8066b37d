"""Which change cost the ode5 kernel what: old source trees timed against plain C in one run.

Each tree (``git archive <rev> src``, exported under ``--root``) runs in child processes
of its own (``PYTHONPATH`` = its ``src``, a numba cache of its own), the paper's scenario
through ``pl.simulate(t_end=10.0, check_stability=False)`` (ode5, 1e-4 s, 10 s, every
step recorded: the kernel call plus the metrics and the Result), best of 15 per process,
in wall time and in the process's CPU time (``time.process_time``: less moved by the other
jobs on a shared machine, which wall time counts while this one waits).
The first round compiles every tree and is not counted; the rounds after it alternate the
trees, and the plain C loop of the same equations (``benchmarks/c_baseline.py``) is timed
in this process between every two children, so that the machine's load weighs on all alike.
Prints each tree's best times, their ratios to the C loop's best, and to the first tree.

Run: ``.venv/bin/python benchmarks/kernel_history.py 0da87ba b4941c3 HEAD .`` (the first
round compiles each tree cold: 10-200 s a tree, most for the IR-inlined trees before
b4941c3).
"""

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import c_baseline as CB  # noqa: E402

CHILD = r'''
import time, warnings
warnings.simplefilter("ignore")
import piezoloop as pl
f = lambda: pl.simulate(t_end=10.0, check_stability=False)
f()
wall = cpu = 1e9
for _ in range(15):
    w, c = time.perf_counter(), time.process_time()
    f()
    cpu = min(cpu, time.process_time() - c)
    wall = min(wall, time.perf_counter() - w)
print(wall, cpu)
'''


def export(rev, root):
    """``src`` of ``rev`` under ``root/<short rev>``; returns its path (``.``: this checkout's)."""
    if rev == ".":
        return "this tree", ROOT / "src"
    short = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", rev],
                           capture_output=True, text=True, check=True).stdout.strip()
    dest = root / short
    if not (dest / "src").is_dir():
        dest.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src"],
                                 capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return short, dest / "src"


def best(src, cache):
    env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=str(cache))
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True,
                         text=True, check=True)
    wall, cpu = out.stdout.split()[-2:]
    return float(wall), float(cpu)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("revs", nargs="+", help="commits to compare (the first is the reference; "
                    "'.' is this checkout, uncommitted edits included)")
    ap.add_argument("--root", type=Path, default=Path(tempfile.gettempdir()) / "pl_history",
                    help="where the trees and their numba caches go")
    ap.add_argument("--rounds", type=int, default=3, help="counted rounds (after the compile)")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f}", flush=True)
    import piezoloop as pl
    sc = pl.make_scenario(1, "corrected")
    c_run = CB.build()
    trees = [export(rev, args.root) for rev in args.revs]
    times = {short: [math.inf, math.inf] for short, _ in trees}
    t_c = [math.inf, math.inf]
    for rnd in range(args.rounds + 1):
        for short, src in trees:
            t0 = time.perf_counter()
            t = best(src, args.root / f"cache-{short.replace(' ', '-')}")
            if rnd:
                times[short] = [min(a, b) for a, b in zip(times[short], t)]
            else:
                print(f"  {short}: first round {time.perf_counter() - t0:.1f} s", flush=True)
            for _ in range(5):
                t_c = [min(a, b) for a, b in zip(t_c, _c_call(c_run, sc))]
    print(f"load average {os.getloadavg()[0]:.2f}")
    first = times[trees[0][0]]
    print(f"{'tree':10s} {'wall':>10s} {'/ C':>7s} {'/ ' + trees[0][0]:>9s}   "
          f"{'cpu':>10s} {'/ C':>7s} {'/ ' + trees[0][0]:>9s}")
    for short, _ in trees:
        (w, c), (w0, c0) = times[short], first
        print(f"{short:10s} {w * 1e3:7.2f} ms {w / t_c[0]:7.3f} {w / w0:9.3f}   "
              f"{c * 1e3:7.2f} ms {c / t_c[1]:7.3f} {c / c0:9.3f}")
    print(f"{'plain C':10s} {t_c[0] * 1e3:7.2f} ms {'':17s}   {t_c[1] * 1e3:7.2f} ms "
          "(cc -O2, ctypes call and arrays)")


def _c_call(c_run, sc):
    """Wall and CPU time of one C run as ``benchmarks/run.py`` times it (call plus arrays)."""
    w, c = time.perf_counter(), time.process_time()
    CB.run_ode5(c_run, sc)
    return time.perf_counter() - w, time.process_time() - c


if __name__ == "__main__":
    main()
