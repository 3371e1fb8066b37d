"""Per-call cost of the sampled plant from Python (``digital.SampledPlant``), this tree
against another checkout's, interleaved in one process.

``SampledPlant.apply``/``measure``/``position`` call the compiled entries
``_digital_kernels.plant_apply``/``plant_measure``/``plant_position`` with the plant's
parameters, a ``Plant`` record here (numba unboxes it at every call) and a flat array in a
tree before issue 16's plant record. Each figure is the best of ``--repeat`` rounds of
``--calls`` calls (ns a call); the ratio is to the other tree's, measured in the same run.

Run: ``.venv/bin/python benchmarks/sampled_plant_calls.py --old-src OTHER/src``
(without ``--old-src``: this tree alone).
"""

import argparse
import importlib
import math
import os
import shutil
import sys
import tempfile
import time

import piezoloop as pl


def plant(pkg):
    """The realistic condition's plant (``digital.REALISTIC``, Table I set 1)."""
    R = dict(pkg.digital.REALISTIC)
    Ts, d = R.pop("sample_time"), R.pop("delay_samples")
    return pkg.digital.SampledPlant(pkg.TABLE_I[1], Ts, d, n_samples=10**7, **R)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--old-src", help="another checkout's src/ to compare")
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--calls", type=int, default=20000)
    a = ap.parse_args()
    print(f"load average {os.getloadavg()}")
    versions = {"this": pl}
    if a.old_src:
        tmp = tempfile.mkdtemp(prefix="piezoloop_old_")
        shutil.copytree(os.path.join(a.old_src, "piezoloop"), os.path.join(tmp, "piezoloop_old"),
                        ignore=shutil.ignore_patterns("__pycache__"))
        sys.path.insert(0, tmp)
        versions["old"] = importlib.import_module("piezoloop_old")
    plants = {v: plant(p) for v, p in versions.items()}
    calls = {"apply(u)": lambda p: p.apply(1.0), "measure()": lambda p: p.measure(),
             "position": lambda p: p.position}
    for p in plants.values():          # compile or load from the cache
        for f in calls.values():
            f(p)
    best = {}
    for _ in range(a.repeat):
        for name, f in calls.items():
            for v, p in plants.items():
                t0 = time.perf_counter()
                for _ in range(a.calls):
                    f(p)
                dt = (time.perf_counter() - t0) / a.calls
                best[(v, name)] = min(best.get((v, name), math.inf), dt)
    for name in calls:
        t = best[("this", name)] * 1e9
        line = f"SampledPlant.{name:<12} {t:8.0f} ns a call"
        if ("old", name) in best:
            o = best[("old", name)] * 1e9
            line += f"   old {o:8.0f} ns   this/old {t / o:.2f}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
