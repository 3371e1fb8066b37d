"""``Controller.step`` from Python against a bare numba call of the same step (issue 16:
within 1 µs).

For a digital law (``corrected``, the realistic condition's amplifier) and a baseline
(``pi-notch``): the time per call of

* the bare compiled step called from Python, ``kernel(state, pack, y, nan)``: the baseline,
  the least a Python caller can pay for the step;
* ``ctrl.step(y)``: what a user's Python loop pays (the closure ``digital.fast_step``);
* ``type(ctrl).step(ctrl, y)``: the documented method, which checks its arguments;
* the step inside one compiled loop, ``ctrl.steps(ys)`` per sample: the step's own cost.

Each figure is the best of ``--repeat`` batches of ``--n`` calls, measured in this run, with
its ratio to the bare call of the same run. Run: ``python benchmarks/controller_step.py``.
"""

import argparse
import math
import time

import numpy as np

import piezoloop as pl
from piezoloop import digital


def per_call(f, ys, repeat):
    """Best time per call (s) of ``f(y)`` over the values ``ys``."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for y in ys:
            f(y)
        best = min(best, (time.perf_counter() - t0) / len(ys))
    return best


def measure(kind, n, repeat):
    amp = digital.REALISTIC["amplifier"]
    ctrl = pl.Controller(kind, amplifier=amp)
    ys = [float(v) for v in 0.5 * np.sin(np.linspace(0.0, 6.0, n))]
    kernel, state, pack, nan = ctrl.kernel, ctrl.state, ctrl.pack, math.nan
    method = type(ctrl).step
    rows = {}
    for _ in range(2):     # the first pass warms up (compilation, cache load)
        ctrl.reset()
        rows["bare numba call kernel(state, pack, y, nan)"] = per_call(
            lambda y: kernel(state, pack, y, nan), ys, repeat)
        ctrl.reset()
        rows["ctrl.step(y)"] = per_call(ctrl.step, ys, repeat)
        ctrl.reset()
        rows["type(ctrl).step(ctrl, y) (checks its arguments)"] = per_call(
            lambda y: method(ctrl, y), ys, repeat)
        arr = np.array(ys)
        best = math.inf
        for _ in range(repeat):
            ctrl.reset()
            t0 = time.perf_counter()
            ctrl.steps(arr)
            best = min(best, (time.perf_counter() - t0) / n)
        rows["inside one compiled loop, ctrl.steps(ys) / n"] = best
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000, help="calls per batch")
    ap.add_argument("--repeat", type=int, default=7, help="batches (the best is kept)")
    args = ap.parse_args(argv)
    for kind in ("corrected", "pi-notch"):
        rows = measure(kind, args.n, args.repeat)
        base = rows["bare numba call kernel(state, pack, y, nan)"]
        print(f"{kind}:")
        for name, t in rows.items():
            print(f"  {name:<52} {t * 1e6:7.3f} us   x{t / base:5.2f} of the bare call")


if __name__ == "__main__":
    main()
