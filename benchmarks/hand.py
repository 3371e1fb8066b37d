"""Time the default 2 s grasp (``piezoloop.hand.grasp``) against the same kernel as plain Python.

The baseline is the very same code with numba switched off
(``NUMBA_DISABLE_JIT=1`` in a child process, so every kernel runs as its
``.py_func``): it times the interpreter, not a different model, and the
child checks that it reproduces the compiled run's metrics. Both are timed in
this one run on this machine. Usage::

    PYTHONPATH=src python benchmarks/hand.py [--baseline-t-end 0.2]

The plain-Python horizon is shorter (default 0.2 s of the 2 s) and its time is
scaled to 2 s; it says so when it prints.

With ``--old-src DIR`` (the ``src`` of another checkout, e.g. ``git archive main | tar -x
-C /tmp/main``) it times instead the default 2 s grasp and the realistic digital one on
both trees, each in child processes of its own (its own numba cache, compiled in a first
round that is not timed), in alternating rounds, and prints the best of each and the
ratio new / old: the baseline measured in the same run, as wall time and as the process's
CPU time (all its threads; steadier than the wall time on a shared machine)::

    PYTHONPATH=src python benchmarks/hand.py --old-src /tmp/main/src [--rounds 3]

With ``--compile`` (and ``--old-src``) it measures instead the cold compile cost of the
hand's kernels on both trees: per round and tree a child process with an empty numba cache
runs what the test suite runs of the hand (a continuous, a ``sampled=True`` and a realistic
``grasp(t_end=0.01)``) and times every compilation numba reports (its ``numba:compile``
events, nested ones subtracted, as ``tests/conftest.py`` does, but by the thread's CPU time,
steadier than the clock on a shared machine). It prints, per ``_hand_kernels`` function,
the best seconds and the number of compilations on each tree, their sum, all compilations
and the child's CPU time, with the ratio new / old::

    git archive main src | tar -x -C /tmp/old_hand16
    PYTHONPATH=src python benchmarks/hand.py --compile --old-src /tmp/old_hand16/src
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "src"
TESTS = SRC.parent / "tests"

TIMER = r"""
import json, sys, time
import piezoloop.hand as H
repeat = int(sys.argv[1])
out = {}
for name, kw in (("grasp", {}), ("grasp realistic", {"condition": "realistic"})):
    H.grasp(**kw)   # compile, or load the cache
    wall = cpu = float("inf")
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        H.grasp(**kw)
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    out[name + " wall"] = wall
    out[name + " CPU"] = cpu
print(json.dumps(out))
"""

CHILD = r"""
import json, sys, time
import piezoloop.hand as H
t_end = float(sys.argv[1])
t0 = time.perf_counter()
r = H.grasp(t_end=t_end, release_s=10.0)
print(json.dumps({"seconds": time.perf_counter() - t0,
                  "y_end": r.y[-1].tolist(), "F_end": r.force[-1].tolist()}))
"""


COMPILE_CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])   # tests/: compile_times, the test plugin's listener
from compile_times import CompileTimes
times = CompileTimes(clock=time.thread_time).register()
own, count = times.own, times.count
c0 = time.process_time()
import piezoloop.hand as H
H.grasp(t_end=0.01)
H.grasp(t_end=0.01, sampled=True)
H.grasp(t_end=0.01, condition="realistic")
print(json.dumps({"own": own, "count": count, "cpu": time.process_time() - c0}))
"""


def compare_compile(old_src, rounds):
    """Cold compile seconds (thread CPU) of the hand's kernels on this tree and ``old_src``."""
    trees = {"new": SRC, "old": Path(old_src)}
    best = {k: {} for k in trees}
    counts = {k: {} for k in trees}
    for _ in range(rounds):
        for k, src in trees.items():
            cache = tempfile.mkdtemp(prefix=f"piezoloop-hand-compile-{k}-")
            try:
                env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=cache)
                out = subprocess.run([sys.executable, "-c", COMPILE_CHILD, str(TESTS)],
                                     env=env,
                                     capture_output=True, text=True, check=True)
            finally:
                shutil.rmtree(cache, ignore_errors=True)
            got = json.loads(out.stdout.strip().splitlines()[-1])
            rows = {n: v for n, v in got["own"].items() if "._hand_kernels." in n}
            rows["sum of _hand_kernels"] = sum(rows.values())
            rows["all compilations"] = sum(got["own"].values())
            rows["child process CPU"] = got["cpu"]
            for n, v in rows.items():
                best[k][n] = min(best[k].get(n, float("inf")), v)
            for n, c in got["count"].items():
                counts[k][n] = c
    print(f"load average {os.getloadavg()[0]:.2f} (1 min); best of {rounds} rounds, "
          "thread CPU seconds, empty numba cache")
    print("| compilation | this tree (s) | count | old tree (s) | count | new / old |")
    print("|---|---:|---:|---:|---:|---:|")
    names = sorted(set(best["new"]) | set(best["old"]),
                   key=lambda n: (n in ("sum of _hand_kernels", "all compilations",
                                        "child process CPU"), -best["old"].get(n, 0.0)))
    for n in names:
        a, b = best["new"].get(n, 0.0), best["old"].get(n, 0.0)
        short = n.replace("piezoloop._hand_kernels.", "")
        print(f"| {short} | {a:.1f} | {counts['new'].get(n, '')} | {b:.1f} | "
              f"{counts['old'].get(n, '')} | {a / b if b else float('nan'):.2f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="Compiled runs (best is kept).")
    ap.add_argument("--baseline-t-end", type=float, default=0.2,
                    help="Simulated seconds of the plain-Python run.")
    ap.add_argument("--old-src", type=Path,
                    help="src folder of another tree: time both trees' grasps instead")
    ap.add_argument("--rounds", type=int, default=3,
                    help="With --old-src: alternating timed rounds per tree.")
    ap.add_argument("--compile", action="store_true",
                    help="With --old-src: the cold compile cost of the hand's kernels instead.")
    args = ap.parse_args(argv)
    if args.compile:
        if not args.old_src:
            ap.error("--compile needs --old-src (the baseline tree, measured in the same run)")
        compare_compile(args.old_src, args.rounds)
        return
    if args.old_src:
        compare_trees(args.old_src, args.repeat, args.rounds)
        return
    import piezoloop.hand as H

    H.grasp()  # compile (or load the cache)
    best = min(_timed(H.grasp) for _ in range(args.repeat))
    short = H.grasp(t_end=args.baseline_t_end, release_s=10.0)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", CHILD, str(args.baseline_t_end)], env=env,
                         capture_output=True, text=True, check=True)
    child = json.loads(out.stdout.strip().splitlines()[-1])
    same = (max(abs(a - b) for a, b in zip(child["y_end"], short.y[-1].tolist())) < 1e-9
            and max(abs(a - b) for a, b in zip(child["F_end"], short.force[-1].tolist())) < 1e-9)
    scaled = child["seconds"] * 2.0 / args.baseline_t_end
    print("| run | 2 s grasp (wall, s) | ratio |")
    print("|---|---:|---:|")
    print(f"| piezoloop.hand.grasp, numba (best of {args.repeat}) | {best:.4f} | 1 |")
    print(f"| same kernels as plain Python (NUMBA_DISABLE_JIT, {args.baseline_t_end:g} s "
          f"timed, scaled to 2 s) | {scaled:.2f} | {scaled / best:.0f} |")
    print(f"plain-Python run reproduces the compiled one: {same}")
    print(f"target (under 1 s for 2 s): {'met' if best < 1.0 else 'NOT met'}")


def compare_trees(old_src, repeat, rounds):
    """Best wall time of each grasp on this tree and on ``old_src``, alternating rounds."""
    trees = {"new": SRC, "old": Path(old_src)}
    caches = {k: tempfile.mkdtemp(prefix=f"piezoloop-hand-{k}-") for k in trees}
    best = {k: {} for k in trees}
    try:
        for rnd in range(rounds + 1):    # round 0 compiles into each tree's cache
            for k, src in trees.items():
                env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=caches[k])
                out = subprocess.run([sys.executable, "-c", TIMER, str(repeat)], env=env,
                                     capture_output=True, text=True, check=True)
                if rnd == 0:
                    continue
                for name, sec in json.loads(out.stdout.strip().splitlines()[-1]).items():
                    best[k][name] = min(best[k].get(name, float("inf")), sec)
    finally:
        for c in caches.values():
            shutil.rmtree(c, ignore_errors=True)
    print(f"load average {os.getloadavg()[0]:.2f} (1 min); best of {rounds} rounds x {repeat}")
    print("| run | this tree (s) | old tree (s) | new / old |")
    print("|---|---:|---:|---:|")
    for name in best["new"]:
        n, o = best["new"][name], best["old"][name]
        print(f"| {name}, 2 s | {n:.4f} | {o:.4f} | {n / o:.3f} |")


def _timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
