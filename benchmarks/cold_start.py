"""Cold start: the first call of each loop kind in an empty numba cache, and the warm call after.

The blocks issue (16): a fresh clone's first ``pl.simulate()`` within 20 s, ``import
piezoloop`` within 0.3 s compiling nothing, and compile time watched like run time. Each
workload runs in a child process of its own with a fresh ``NUMBA_CACHE_DIR`` (nothing
compiled before it), so its "cold" figure is the whole first call: compilation and run.
"warm" is the best of 3 further calls in that process.

With ``--old-src DIR`` (the ``src`` of another checkout, e.g. ``git worktree add /tmp/old
0da87ba``) every workload is also run on that tree in the same way, alternately with this
one, and the ratio new / old is printed: the baseline measured in the same run.

Run: ``.venv/bin/python benchmarks/cold_start.py [--old-src /tmp/old/src] [--only ode5 hand]``
(about 2 minutes for this tree; an old tree with IR-inlined kernels takes 20 minutes more).

``--suite tests/test_a.py ...`` runs those test files instead, cold, in one pytest process
per tree (each tree's own ``tests/``, beside its ``src``: ``git archive main src tests | tar
-x -C /tmp/old``), and prints the compilations that the cache did not serve and their
seconds (the table of ``tests/conftest.py``'s plugin), the wall time, and new / old.
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "src"

WORKLOADS = {
    "import": "None",
    "ode5": "pl.simulate(t_end=1.0, check_stability=False)",
    "simulate": "pl.simulate(t_end=1.0)",
    "stiff": "pl.simulate(t_end=1.0, solver='stiff')",
    "adaptive": "pl.simulate(t_end=1.0, solver='adaptive')",
    "general": ("pl.simulate(t_end=1.0, check_stability=False, reference=pl.signals.MultiSine("
                "amplitudes=[40.0, 20.0], frequencies=[0.5, 3.0]))"),
    "sampled": "pl.simulate(set=1, t_end=1.0, **pl.digital.REALISTIC)",
    "hand": "pl.hand.grasp(t_end=0.5)",
    "monte_carlo": "pl.monte_carlo(n_runs=20, set=1, t_end=1.0, seed=0)",
    # every sampled-world kernel one process meets: the loop, a baseline, the digital
    # hand, the controller's step and the stage's (the sample steps' compile cost)
    "sampled_all": ("(pl.simulate(set=1, t_end=0.1, **pl.digital.REALISTIC), "
                    "pl.simulate(set=1, controller='pi', t_end=0.1, **pl.digital.REALISTIC), "
                    "pl.hand.grasp(t_end=0.1, condition='realistic'), "
                    "pl.Controller('corrected', sample_time=1e-4).step(1.0), "
                    "pl.digital.SampledPlant(pl.TABLE_I[1], 1e-4, 1, n_samples=10).apply(0.0))"),
}

CHILD = r'''
import time, timeit, warnings
warnings.simplefilter("ignore")
t0 = time.perf_counter()
import piezoloop as pl
t1 = time.perf_counter()
STMT
t2 = time.perf_counter()
warm = min(timeit.repeat(lambda: STMT, number=1, repeat=3))
print(t1 - t0, t2 - t1, warm)
'''


def run_child(src, stmt):
    """(import s, first call s, warm call s) in a fresh process and an empty numba cache."""
    cache = tempfile.mkdtemp(prefix="piezoloop-cold-")
    try:
        env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", CHILD.replace("STMT", stmt)], env=env,
                             capture_output=True, text=True)
        if out.returncode:
            raise RuntimeError(out.stderr[-2000:])
        return tuple(float(v) for v in out.stdout.split()[-3:])
    finally:
        shutil.rmtree(cache, ignore_errors=True)


def run_suite(src, files):
    """(compilations, their seconds, wall s, passed) of pytest on ``files`` of the tree of
    ``src``, in one process and an empty numba cache."""
    import time
    root = Path(src).resolve().parent
    cache = tempfile.mkdtemp(prefix="piezoloop-cold-")
    log = Path(cache) / "compile-log.tsv"
    try:
        # the plugin of tests/conftest.py writes one line per compilation there (a tree
        # whose conftest predates it writes nothing: only the totals are compared then)
        env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=cache,
                   PIEZOLOOP_COMPILE_LOG=str(log))
        env.pop("PIEZOLOOP_SLOW", None)
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                              *files], cwd=root, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        text = out.stdout + out.stderr
        m = re.search(r"(\d+) compilations, ([\d.]+) s in this process", text)
        passed = re.search(r"(\d+) passed", text)
        if m is None or out.returncode not in (0, 1):
            raise RuntimeError(text[-2000:])
        per = {}
        if log.exists():
            for line in log.read_text().splitlines():
                sec, name, _ = line.split("\t", 2)
                n, t = per.get(name, (0, 0.0))
                per[name] = (n + 1, t + float(sec))
        return (int(m.group(1)), float(m.group(2)), wall, int(passed.group(1)) if passed else 0,
                per)
    finally:
        shutil.rmtree(cache, ignore_errors=True)


def suite_main(files, old_src, old_first):
    print(f"cold pytest of {' '.join(files)} (load average {os.getloadavg()[0]:.2f})")
    print(f"{'tree':8s} {'compilations':>12s} {'compile s':>10s} {'wall s':>8s} {'passed':>7s}")
    order = ["old", "this"] if old_src and old_first else ["this", "old"] if old_src else ["this"]
    got = {}
    for tree in order:
        r = got[tree] = run_suite(SRC if tree == "this" else old_src, files)
        print(f"{tree:8s} {r[0]:12d} {r[1]:10.1f} {r[2]:8.1f} {r[3]:7d}  "
              f"(load average {os.getloadavg()[0]:.2f})", flush=True)
    if old_src:
        new, old = got["this"], got["old"]
        print(f"{'new/old':8s} {new[0] / old[0]:12.3f} {new[1] / old[1]:10.3f} "
              f"{new[2] / old[2]:8.3f}")
        if new[4] and old[4]:
            print("functions compiled a different number of times (this / old: count, own s)")
            for name in sorted(set(new[4]) | set(old[4])):
                a, b = new[4].get(name, (0, 0.0)), old[4].get(name, (0, 0.0))
                if a[0] != b[0]:
                    print(f"  {a[0]:3d} {a[1]:6.1f} s  / {b[0]:3d} {b[1]:6.1f} s  {name}")
            print("the largest changes of own seconds among the others (this / old)")
            same = [n for n in set(new[4]) & set(old[4]) if new[4][n][0] == old[4][n][0]]
            for name in sorted(same, key=lambda n: -abs(new[4][n][1] - old[4][n][1]))[:8]:
                a, b = new[4][name], old[4][name]
                print(f"  {a[0]:3d} {a[1]:6.1f} s  / {b[0]:3d} {b[1]:6.1f} s  {name}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old-src", type=Path, help="src folder of the tree to compare against")
    ap.add_argument("--only", nargs="+", choices=list(WORKLOADS), help="some workloads")
    ap.add_argument("--suite", nargs="+", metavar="TEST_FILE",
                    help="run these test files cold instead (paths relative to each tree)")
    ap.add_argument("--old-first", action="store_true", help="with --suite: the old tree first")
    args = ap.parse_args(argv)
    if args.suite:
        return suite_main(args.suite, args.old_src, args.old_first)
    names = args.only or list(WORKLOADS)
    print(f"{'workload':12s} {'first call':>11s} {'warm':>10s} {'import':>8s}"
          + ("   old first call   old warm  old import   first new/old   warm new/old"
             if args.old_src else ""), flush=True)
    for name in names:
        imp, cold, warm = run_child(SRC, WORKLOADS[name])
        line = f"{name:12s} {cold:10.2f}s {warm * 1e3:8.2f}ms {imp:7.3f}s"
        if args.old_src:
            o_imp, o_cold, o_warm = run_child(args.old_src, WORKLOADS[name])
            if name == "import":   # nothing but the import: compare that
                ratios = f"{imp / o_imp:13.3f}   {'-':>12s}"
            else:
                ratios = f"{cold / o_cold:13.3f}   {warm / o_warm:12.2f}"
            line += f"   {o_cold:13.2f}s {o_warm * 1e3:8.2f}ms {o_imp:10.3f}s   {ratios}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
