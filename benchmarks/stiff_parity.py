"""The error-controlled solvers of the continuous loop on two trees: bits, or how far apart.

Runs the 16 closed loops of Section V (sets 1-4 x corrected/published x no/paper
disturbances, 10 s, record 1e-4 s) with ``solver="stiff"`` (Rodas5P), ``rodas5``,
``rodas4`` and ``adaptive`` at rtol = atol = 1e-8, one run of the general path (a MultiSine
reference, the paper's disturbances, finite-difference Jacobian) and a ``monte_carlo`` of 8 plants
through ``integrate_stiff_rows`` (3 s: its max_abs_error_um and max_abs_u_V). ``--save FILE`` writes y (and the divergence times) to
an npz; ``--against FILE`` compares this tree's with a saved one (made on another tree:
``PYTHONPATH=<that tree>/src python benchmarks/stiff_parity.py --save main.npz``) and prints
max |y - y_other| per run, the divergence time change, and the largest of each.

    PYTHONPATH=src python benchmarks/stiff_parity.py --against /tmp/main_stiff.npz
"""

import argparse
import os
import time

import numpy as np

import piezoloop as pl
from piezoloop import signals as S
from piezoloop.api import make_scenario, run

SOLVERS = ("stiff", "rodas5", "rodas4", "adaptive")


def runs(quick=False):
    sets = (1, 2) if quick else (1, 2, 3, 4)
    for solver in SOLVERS:
        for controller in ("corrected", "published"):
            for s in sets:
                for d in ("none", "paper"):
                    sc = make_scenario(s, controller, d, warn=False)
                    r = run(sc, t_end=10.0, dt=1e-4, solver=solver, rtol=1e-8, atol=1e-8)
                    yield f"{solver}/{controller}/{s}/{d}", r
    r = pl.simulate(set=1, controller="corrected", t_end=2.0, solver="stiff", rtol=1e-8,
                    atol=1e-8, disturbance="paper",
                    reference=S.MultiSine(amplitudes=(40.0, 20.0), frequencies=(0.5, 3.0)),
                    record_dt=1e-4)
    yield "general/corrected/1/none", r


def _mc_errors(mc):
    return np.column_stack([np.asarray(mc[k], dtype=float)
                            for k in ("max_abs_error_um", "max_abs_u_V")])


def collect(quick):
    data = {}
    for key, r in runs(quick):
        data[key + "/y"] = np.asarray(r.y)
        data[key + "/t_stop"] = np.float64(r.divergence.time_s if r.diverged else np.nan)
        print(f"{key}: {r.t.size} samples, diverged={r.diverged}", flush=True)
    mc = pl.monte_carlo(n_runs=8, set=1, controller="corrected", t_end=3.0, seed=3)
    data["mc/max_abs_error_um"] = _mc_errors(mc)
    return data


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--save")
    ap.add_argument("--against")
    ap.add_argument("--quick", action="store_true", help="sets 1-2 only")
    a = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}")
    t0 = time.perf_counter()
    data = collect(a.quick)
    print(f"all runs: {time.perf_counter() - t0:.1f} s")
    if a.save:
        np.savez(a.save, **data)
    if a.against:
        with np.load(a.against) as f:
            other = {k: f[k] for k in f.files}
        worst = {}
        for key in sorted(k for k in data if k.endswith("/y")):
            run_key = key[:-2]
            y, y0 = data[key], other[key]
            t1, t2 = data[run_key + "/t_stop"], other[run_key + "/t_stop"]
            n = min(y.size, y0.size)
            dy = float(np.max(np.abs(y[:n] - y0[:n]))) if n else 0.0
            dt_rel = 0.0 if np.isnan(t1) and np.isnan(t2) else abs(t1 - t2) / t2
            fam = run_key.split("/")[0] + "/" + run_key.split("/")[1]
            worst[fam] = max(worst.get(fam, (0.0, 0.0)), (dy, dt_rel))
            print(f"{run_key}: max|y - y_other| = {dy:.3g} um over {n} samples "
                  f"({y.size} vs {y0.size}), divergence time rel. change {dt_rel:.3g}")
        mc = float(np.max(np.abs(data["mc/max_abs_error_um"] - other["mc/max_abs_error_um"])))
        print(f"monte_carlo(8) max_abs_error_um, max_abs_u_V: largest change {mc:.3g}")
        for fam, (dy, dt_rel) in sorted(worst.items()):
            print(f"largest {fam}: {dy:.3g} um, divergence time {dt_rel:.3g}")


if __name__ == "__main__":
    main()
