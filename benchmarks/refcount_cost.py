"""What a reference count update costs on this machine, beside the arithmetic of a sample.

numba updates an array's reference count with a locked read-modify-write (``lock xadd``,
``lock sub``: its ``NRT_incref``/``NRT_decref``). ``_jit.borrowed`` exists because the
sampled driver's loop kept about a dozen of them a sample. This script times, in one C
program compiled here with ``cc -O2``, a dependent chain of floating-point arithmetic of
about a sample's length alone, and the same chain with ``--pairs`` increment/decrement
pairs on a counter per iteration (what numba emits), and prints the ns an iteration of
each and the ns a locked operation adds: the baseline is the chain alone, in the same run.

Run: ``python benchmarks/refcount_cost.py [--pairs 7] [--n 10000000]``.
"""

import argparse
import os
import subprocess
import tempfile

SOURCE = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
static double now(void) {
    struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec;
}
static long counts[4];
int main(int argc, char **argv) {
    long n = atol(argv[1]); int pairs = atoi(argv[2]); int reps = atoi(argv[3]);
    double best_plain = 1e30, best_locked = 1e30, s = 0.5, y = 0.25;
    for (int r = 0; r < reps; r++) {
        double t0 = now();
        for (long k = 0; k < n; k++)
            for (int j = 0; j < 20; j++) { s = s * 0.9999999 + 1e-9 * y; y = y * 0.9999998 + 1e-10 * s; }
        double t1 = now();
        for (long k = 0; k < n; k++) {
            for (int j = 0; j < 20; j++) { s = s * 0.9999999 + 1e-9 * y; y = y * 0.9999998 + 1e-10 * s; }
            for (int m = 0; m < pairs; m++) {
                __atomic_add_fetch(&counts[m & 3], 1, __ATOMIC_RELAXED);
                __atomic_sub_fetch(&counts[m & 3], 1, __ATOMIC_RELEASE);
            }
        }
        double t2 = now();
        if (t1 - t0 < best_plain) best_plain = t1 - t0;
        if (t2 - t1 < best_locked) best_locked = t2 - t1;
    }
    printf("%.4f %.4f %g\n", best_plain / n * 1e9, best_locked / n * 1e9, s + y);
    return 0;
}
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=7, help="increment/decrement pairs an iteration")
    ap.add_argument("--n", type=int, default=10_000_000, help="iterations")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="piezoloop-refcount-") as tmp:
        src, exe = os.path.join(tmp, "refcount.c"), os.path.join(tmp, "refcount")
        with open(src, "w") as f:
            f.write(SOURCE)
        subprocess.run([os.environ.get("CC", "cc"), "-O2", "-o", exe, src], check=True)
        out = subprocess.run([exe, str(args.n), str(args.pairs), str(args.repeat)],
                             check=True, capture_output=True, text=True).stdout.split()
    plain, locked = float(out[0]), float(out[1])
    ops = 2 * args.pairs
    print(f"load average {os.getloadavg()[0]:.2f}; best of {args.repeat} x {args.n:,} iterations")
    print(f"  the arithmetic chain alone (baseline)       {plain:8.2f} ns an iteration")
    print(f"  with {ops:2d} locked count updates             {locked:8.2f} ns an iteration"
          f"   x {locked / plain:.2f} of the baseline")
    print(f"  one locked update adds                      {(locked - plain) / ops:8.2f} ns")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
