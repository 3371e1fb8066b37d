"""LLVM's CPU model for piezoloop's kernels: the host's against ``generic`` (issue 16).

``_jit`` asks numba for LLVM's ``generic`` scheduling model with the host's instruction set
(docs/performance.md, "The CPU model LLVM tunes for"). Each model runs in child processes of
its own with an empty numba cache of its own, and the models alternate round after round so
that the shared machine's load falls on both. Printed per model and round: the CPU seconds
of the first calls (their compilation) of ode5, the stiff solver and the sampled realistic
loop on Section V's set 1, the best of five warm runs of each (wall), then the ns per step
of the numba loop ``Controller.step`` runs (``export_c.numba_ns`` over ``export_c``'s 10 s
realistic replay, best of five) for four kinds, and whether the records (the commands) are
the same bits as the first model's::

    python benchmarks/cpu_model.py [--rounds 2] [--models host,generic,x86-64-v3]

``host`` is numba's own default (``PIEZOLOOP_NUMBA_CPU=host``); any other name is passed to
LLVM (``PIEZOLOOP_NUMBA_CPU=<name>``).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src")

CHILD = r"""
import hashlib, json, sys, time
import piezoloop as pl
from numba.core.registry import cpu_target
runs = {"ode5": lambda: pl.simulate(set=1, t_end=10.0),
        "stiff": lambda: pl.simulate(set=1, t_end=10.0, solver="stiff"),
        "sampled": lambda: pl.simulate(set=1, t_end=10.0, **pl.digital.REALISTIC)}
out = {}
for name, f in runs.items():
    c = time.process_time(); r = f(); first = time.process_time() - c
    best = float("inf")
    for _ in range(5):
        w = time.perf_counter(); f(); best = min(best, time.perf_counter() - w)
    out[name] = [first, best, hashlib.sha256(r.y.tobytes()).hexdigest()]
sys.path.insert(0, BENCH)
import numpy as np
import export_c as E
for kind in STEP_KINDS:
    y, ua = E.sequence(kind)
    ctrl, u = E.controller(kind), np.empty_like(y)
    E.numba_ns(ctrl, y[:10], ua[:10], u[:10], 0)                  # compile or load
    best = min(E.numba_ns(ctrl, y, ua, u, 0)[0] for _ in range(5)) / y.size
    out["step " + kind] = [None, best, hashlib.sha256(u.tobytes()).hexdigest()]
out["model"] = cpu_target.target_context.codegen().magic_tuple()[1]
print(json.dumps(out))
"""
STEP_KINDS = ("corrected", "corrected-notch", "pi", "feedforward-pi")
BENCH = os.path.dirname(os.path.abspath(__file__))
ROWS = ("ode5", "stiff", "sampled") + tuple("step " + k for k in STEP_KINDS)


def run_model(model):
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "PIEZOLOOP_NUMBA_CPU")}
    env["PIEZOLOOP_NUMBA_CPU"] = model
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    with tempfile.TemporaryDirectory() as cache:
        env["NUMBA_CACHE_DIR"] = cache
        code = f"BENCH = {BENCH!r}; STEP_KINDS = {STEP_KINDS!r}\n" + CHILD
        p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--models", default="host,generic")
    a = ap.parse_args(argv)
    models = a.models.split(",")
    print(f"load average {os.getloadavg()[0]:.2f}; models {models}; first model of the "
          "list is the baseline of the ratios")
    res = {m: [] for m in models}
    for r in range(a.rounds):
        for m in (models if r % 2 == 0 else models[::-1]):
            got = run_model(m)
            res[m].append(got)
            print(f"round {r + 1} {m:>10} (LLVM model {got['model']}): " + ", ".join(
                f"{k} first call {got[k][0]:.1f} CPU s, run {got[k][1]:.4f} s"
                for k in ROWS[:3]) + ", " + ", ".join(
                f"{k} {got[k][1]:.1f} ns" for k in ROWS[3:]), flush=True)
    base = models[0]
    for m in models:
        for k in ROWS:
            run = min(g[k][1] for g in res[m])
            b_run = min(g[k][1] for g in res[base])
            same = all(g[k][2] == res[base][0][k][2] for g in res[m])
            if k in ROWS[:3]:
                first = min(g[k][0] for g in res[m])
                b_first = min(g[k][0] for g in res[base])
                what = (f"first call {first:6.1f} CPU s (x{first / b_first:.2f}), "
                        f"run {run:.4f} s")
            else:
                what = f"{run:6.1f} ns a step"
            print(f"{m:>10} {k:>26}: {what} (x{run / b_run:.2f} {base}), "
                  f"same bits as {base}: {same}")


if __name__ == "__main__":
    main()
