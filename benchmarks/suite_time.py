"""Wall time of ``piezoloop benchmark`` for this tree against a baseline commit, run
alternately on the same machine (the figure and its ratio to the baseline's, in one run).

    python benchmarks/suite_time.py [--base 6c862b9] [--rounds 2] [--full] [--workers 2]

The baseline is ``git archive`` of ``--base`` unpacked into a temporary folder and run with
``PYTHONPATH`` on its ``src``; each round runs the baseline and this tree once each (the
order alternates), with their own numba cache folders warmed by a first untimed run.
Prints each run's wall time and the load average before and after it, the ratio per round,
and whether the two trees' rows (``results.json``) are the same bit for bit (they are not
where the base's gains or lines differ on purpose: against 6c862b9 the 1 Hz triangles'
corrected-notch rows of sets 1 and 3, which gained the internal model's 5-9 Hz lines).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(src, out, args, cache):
    env = dict(os.environ, PYTHONPATH=src, NUMBA_CACHE_DIR=cache)
    cmd = [sys.executable, "-m", "piezoloop", "benchmark", "--out", out, *args]
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0, load0, os.getloadavg()[0]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="6c862b9", help="baseline commit")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--full", action="store_true", help="the full suite, not --quick")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    tmp = tempfile.mkdtemp(prefix="suite_time_")
    base = os.path.join(tmp, "base")
    os.makedirs(base)
    arch = subprocess.run(["git", "-C", HERE, "archive", a.base], check=True,
                          capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", base], input=arch, check=True)
    trees = {"base": os.path.join(base, "src"), "this": os.path.join(HERE, "src")}
    args = ([] if a.full else ["--quick"]) + ["--workers", str(a.workers)]
    caches = {k: os.path.join(tmp, f"nbc_{k}") for k in trees}
    for k, src in trees.items():      # warm each tree's numba cache (not timed)
        run(src, os.path.join(tmp, f"warm_{k}"), ["--quick", "--workers", str(a.workers)],
            caches[k])
    print(f"piezoloop benchmark {' '.join(args)}: this tree against {a.base}")
    for i in range(a.rounds):
        order = ("base", "this") if i % 2 == 0 else ("this", "base")
        t = {}
        for k in order:
            out = os.path.join(tmp, f"{k}_{i}")
            t[k], l0, l1 = run(trees[k], out, args, caches[k])
            print(f"round {i + 1} {k}: {t[k]:6.1f} s (load {l0:.1f} -> {l1:.1f})", flush=True)
        rows = [json.load(open(os.path.join(tmp, f"{k}_{i}", "results.json")))["rows"]
                for k in ("base", "this")]
        print(f"round {i + 1}: this / base = {t['this'] / t['base']:.2f}; rows the same: "
              f"{rows[0] == rows[1]}", flush=True)


if __name__ == "__main__":
    main()
