"""The realistic sampled-data run against ode5, both through ``pl.simulate`` (issue 16: the
sampled run within 0.6x of ode5), on this tree and, with ``--old-src``, on another.

Each tree runs in a child process of its own (its ``src`` first on ``PYTHONPATH``), the
trees alternately ``--rounds`` times; in each child the sampled run (``digital.REALISTIC``,
corrected law, 10 s) and ode5 (1e-4 s, 10 s) are timed in turn, best of ``--repeat``, after
a warm-up call each. Printed per tree: both times and their ratio, the baseline (ode5)
measured in the same process.

Run: ``python benchmarks/sampled_vs_ode5.py [--old-src /path/to/other/src]``.
"""

import argparse
import os
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "src"

CHILD = r'''
import math, time, warnings
warnings.simplefilter("ignore")
import piezoloop as pl
R = pl.digital.REALISTIC
sampled = lambda: pl.simulate(1, t_end=10.0, warn=False, **R)
ode5 = lambda: pl.simulate(t_end=10.0)
sampled(); ode5()
ts = to = math.inf
for _ in range(REPEAT):
    t = time.perf_counter(); sampled(); ts = min(ts, time.perf_counter() - t)
    t = time.perf_counter(); ode5(); to = min(to, time.perf_counter() - t)
print(ts, to)
'''


def child(src, repeat):
    env = dict(os.environ, PYTHONPATH=str(src))
    out = subprocess.run([sys.executable, "-c", CHILD.replace("REPEAT", str(repeat))],
                         capture_output=True, text=True, check=True, env=env).stdout
    ts, to = map(float, out.split()[-2:])
    return ts, to


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old-src", help="another checkout's src/ to time alternately")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=11)
    args = ap.parse_args(argv)
    trees = {"this": SRC}
    if args.old_src:
        trees["old"] = Path(args.old_src)
    for r in range(args.rounds):
        for name, src in trees.items():
            ts, to = child(src, args.repeat)
            print(f"round {r + 1} {name:<5} sampled {ts * 1e3:7.1f} ms   ode5 {to * 1e3:7.1f} ms"
                  f"   sampled/ode5 {ts / to:.3f} (goal <= 0.6)", flush=True)


if __name__ == "__main__":
    main()
