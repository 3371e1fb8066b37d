"""LLVM's CPU model for piezoloop's kernels: the host's against ``generic`` (issue 16).

``_jit`` asks numba for LLVM's ``generic`` scheduling model with the host's instruction set
(docs/performance.md, "The CPU model LLVM tunes for"). Each model runs in child processes of
its own with an empty numba cache of its own, and the models alternate round after round so
that the shared machine's load falls on both. Printed per model and round: the CPU seconds
of the first calls (their compilation) of ode5, the stiff solver and the sampled realistic
loop on Section V's set 1, the best of five warm runs of each (wall), and whether the
records are the same bits as the other model's::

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
import hashlib, json, time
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
out["model"] = cpu_target.target_context.codegen().magic_tuple()[1]
print(json.dumps(out))
"""


def run_model(model):
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "PIEZOLOOP_NUMBA_CPU")}
    env["PIEZOLOOP_NUMBA_CPU"] = model
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    with tempfile.TemporaryDirectory() as cache:
        env["NUMBA_CACHE_DIR"] = cache
        p = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True,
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
                for k in ("ode5", "stiff", "sampled")), flush=True)
    base = models[0]
    for m in models:
        for k in ("ode5", "stiff", "sampled"):
            first = min(g[k][0] for g in res[m])
            run = min(g[k][1] for g in res[m])
            b_first = min(g[k][0] for g in res[base])
            b_run = min(g[k][1] for g in res[base])
            same = all(g[k][2] == res[base][0][k][2] for g in res[m])
            print(f"{m:>10} {k:>8}: first call {first:6.1f} CPU s (x{first / b_first:.2f}), "
                  f"run {run:.4f} s (x{run / b_run:.2f} {base}), same bits as {base}: {same}")


if __name__ == "__main__":
    main()
