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

``--record`` adds why the sampled controller's parameters stay a float64 pack while the
continuous loop's and the hand's became records (issue 16): the same trivial compiled
function called from Python with the controller's pack as an array and as a NamedTuple of as
many float fields. numba unboxes a NamedTuple field by field on every call from Python; an
array is one buffer.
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


def record_unboxing(kind, n, repeat):
    """Per-call time (s) of a trivial compiled step taking ``kind``'s pack as an array and as a
    NamedTuple of the same floats: ``{"array": t, "record": t, "fields": n}``."""
    from collections import namedtuple

    from numba import njit

    pack = np.ascontiguousarray(pl.Controller(kind, amplifier=digital.REALISTIC["amplifier"]).pack,
                                dtype=float)
    Rec = namedtuple("Rec", [f"f{i}" for i in range(pack.size)])
    rec = Rec(*(float(v) for v in pack))
    state = np.zeros(4)

    @njit
    def on_array(p, s, y):
        s[0] += p[3] * y + p[p.shape[0] - 1]
        return s[0]

    @njit
    def on_record(r, s, y):
        s[0] += r[3] * y + r[len(r) - 1]
        return s[0]

    ys = [float(v) for v in np.linspace(-1.0, 1.0, n)]
    on_array(pack, state, 0.0), on_record(rec, state, 0.0)     # compile
    return {"array": per_call(lambda y: on_array(pack, state, y), ys, repeat),
            "record": per_call(lambda y: on_record(rec, state, y), ys, repeat),
            "fields": pack.size}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000, help="calls per batch")
    ap.add_argument("--repeat", type=int, default=7, help="batches (the best is kept)")
    ap.add_argument("--record", action="store_true",
                    help="also: the controller's pack as an array against as a NamedTuple")
    args = ap.parse_args(argv)
    for kind in ("corrected", "pi-notch"):
        rows = measure(kind, args.n, args.repeat)
        base = rows["bare numba call kernel(state, pack, y, nan)"]
        print(f"{kind}:")
        for name, t in rows.items():
            print(f"  {name:<52} {t * 1e6:7.3f} us   x{t / base:5.2f} of the bare call")
    if args.record:
        for kind in ("corrected", "pi-notch"):
            r = record_unboxing(kind, args.n, args.repeat)
            print(f"{kind}'s pack ({r['fields']} floats) into a trivial compiled function:")
            print(f"  as a float64 array   {r['array'] * 1e6:7.3f} us")
            print(f"  as a NamedTuple      {r['record'] * 1e6:7.3f} us   "
                  f"x{r['record'] / r['array']:5.1f} of the array")


if __name__ == "__main__":
    main()
