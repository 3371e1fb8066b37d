"""What a cheap command costs: ``piezoloop --help``, ``--version``, ``cite``, ``simulate --help``.

Each call runs in a fresh process (``python -m piezoloop ...``), best of ``--repeat``; the
floor is ``python -c pass`` in the same interpreter. With ``--old-src DIR`` (the ``src`` of
another checkout, e.g. ``git archive af404c4 src | tar -x -C /tmp/old``, the tree before the
``cli/`` package) every call also runs on that tree, alternately with this one, and the ratio
new / old is printed: the baseline measured in the same run. Nothing here compiles (the
commands timed load no kernel), so the numba cache plays no part.

Run: ``.venv/bin/python benchmarks/cli_start.py [--old-src /tmp/old/src] [--repeat 7]``
"""

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "src"
CALLS = {"--help": ["--help"], "--version": ["--version"], "cite": ["cite"],
         "simulate --help": ["simulate", "--help"]}


def once(src, argv):
    env = dict(os.environ, PYTHONPATH=str(src))
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *argv], env=env, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old-src", type=Path, help="src folder of the tree to compare against")
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args(argv)
    trees = {"this": SRC} | ({"old": args.old_src} if args.old_src else {})
    floor = min(once(SRC, ["-c", "pass"]) for _ in range(args.repeat))
    print(f"python -c pass: {1e3 * floor:.0f} ms (the floor)")
    print(f"{'call':18s}" + "".join(f"{name + ' (ms)':>12s}" for name in trees)
          + ("   new / old" if args.old_src else ""))
    for label, call in CALLS.items():
        best = {name: float("inf") for name in trees}
        for _ in range(args.repeat):       # alternate the trees: a busy moment hits both
            for name, src in trees.items():
                best[name] = min(best[name], once(src, ["-m", "piezoloop", *call]))
        row = f"{label:18s}" + "".join(f"{1e3 * best[n]:12.0f}" for n in trees)
        if args.old_src:
            row += f"   {best['this'] / best['old']:.2f}"
        print(row)


if __name__ == "__main__":
    main()
