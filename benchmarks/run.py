"""Performance benchmarks of piezoloop (issue 3), each against a baseline timed here.

Plain script: every figure is printed next to its baseline, measured in the
same run on the same machine, and their ratio. Baselines are in
``benchmarks/baselines.py`` (a plain-Python right-hand side checked against
``closed_loop_rhs``). Wall-clock times are the best of several repeats
(``time.perf_counter``), after a warm-up call that loads the cached kernels.

Targets (issue 3):
1. stiff single run (paper scenario, 10 s) at rtol = atol = 1e-8 on a
   1e-3 s output grid >= 10x faster than solve_ivp LSODA on the Python
   right-hand side at the same tolerance and grid, and no less accurate
   against a fine fixed-step reference (also shown: the 1e-4 s grid);
2. ode5 at 1e-4 s >= 250x faster than a pure-Python loop of the same scheme,
   and within 1.25x of a plain C loop of the same equations (``cc -O2``,
   ``benchmarks/c/corrected_ode5.c``, called through ctypes, checked against
   ``simulate``'s y before it is timed), through ``pl.simulate`` (issue 16; its stability
   check is kept per loop, so a loop's first run is shown too, and the kernel called as
   the C loop is: the loop record, record arrays, one call);
3. monte_carlo(1000 runs) <= 1.5 s wall on 2 cores (issue 16; 2 s in issue 3), >= 20x
   faster than a loop over LSODA, parallel efficiency >= 80 %;
4. one simulated hour at 1e-4 s with peak RSS <= 500 MB, with a progress bar;
5. ``piezoloop simulate --set 1 --json`` <= 2 s in a warm cache, and
   ``import piezoloop`` compiles nothing;
6. (info) the general kernel path (MultiSine reference, 10-play
   Prandtl-Ishlinskii plant) against the fast path, ode5 1e-4 s, 10 s;
7. (info) ``monte_carlo`` before and after the open-architecture refactor
   (``--old-src``: the ``src`` of a checkout of the commit before it, run
   alternately with this one in child processes, best of N);
8. the realistic sampled-data run (``digital.REALISTIC``, 10 kHz, 10 s, corrected law)
   through ``pl.simulate`` within 0.6x of ode5 at 1e-4 s through ``pl.simulate`` (issue
   16), interleaved; a baseline (``pi-notch``) on the same driver for information.

Run: ``.venv/bin/python benchmarks/run.py`` (``--quick`` for under a minute,
``--json`` for machine-readable rows on stdout, ``--markdown`` to add the
table of ``docs/performance.md``, ``--only 1 3`` for some targets (1-8),
``--old-src /tmp/old/src`` for target 7).
"""

import argparse
import importlib
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import baselines as B  # noqa: E402
import c_baseline as CB  # noqa: E402
import piezoloop as pl  # noqa: E402
from piezoloop.batch import monte_carlo  # noqa: E402


def best_of(f, repeat):
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t0)
    return best, out


ROWS = []


def row(target, figure, value, unit, baseline_name, baseline, ratio_goal, note="", ratio=None):
    """One table row; ``ratio`` defaults to baseline / value (how many times faster)."""
    if ratio is None:
        ratio = baseline / value if value else math.inf
    ROWS.append(dict(target=target, figure=figure, value=value, unit=unit,
                     baseline=baseline_name, baseline_value=baseline, ratio=ratio,
                     goal=ratio_goal, note=note))
    if not ARGS.json:
        print(f"  {figure:<46} {value:>10.4g} {unit:<4} | {baseline_name:<40} "
              f"{baseline:>10.4g} | x{ratio:>8.3g} (goal {ratio_goal}) {note}", flush=True)


def markdown_table(rows):
    """The rows as a Markdown table (the README's Performance section)."""
    from piezoloop.report import markdown_table as table
    headers = ["#", "figure", "value", "baseline (same run)", "baseline value", "ratio", "goal",
               "note"]
    cells = [[r["target"], r["figure"], f"{r['value']:.4g} {r['unit']}", r["baseline"],
              f"{r['baseline_value']:.4g}", f"{r['ratio']:.3g}", r["goal"], r["note"]]
             for r in rows]
    return table(cells, headers, align="---")


def bench_single(quick):
    """1. One adaptive run of the paper scenario, recording at 1e-4 s."""
    print("1. single run, adaptive (set 1, corrected, 10 s, record 1e-4 s)") if not ARGS.json else None
    sc = pl.make_scenario(1, "corrected")
    ref = pl.simulate(t_end=10.0, dt=2e-5, record_dt=1e-4)          # fine fixed-step reference
    rep = 3 if quick else 7
    for tol in (1e-6, 1e-8):
        pl.simulate(t_end=10.0, solver="stiff", rtol=tol, atol=tol)   # warm
        t_ours, r = best_of(lambda: pl.simulate(t_end=10.0, solver="stiff", rtol=tol, atol=tol), rep)
        t_ls, ls = best_of(lambda: B.lsoda_run(sc, rtol=tol, atol=tol), 2 if quick else 3)
        err_ours = float(np.max(np.abs(r.y - ref.y)))
        err_ls = float(np.max(np.abs(ls["y"] - ref.y)))
        row(1, f"stiff rtol=atol={tol:g} ({r.stats['steps']} steps)", t_ours, "s",
            f"LSODA, Python rhs, t_eval ({ls['nfev']} evals)", t_ls, ">= 10",
            f"max|y-y_ref| {err_ours:.1e} um vs LSODA {err_ls:.1e} um; "
            f"{r.stats['rhs_evaluations']} evals")
    # the target: rtol = atol = 1e-8 on a 1e-3 s output grid
    ref3 = pl.simulate(t_end=10.0, dt=2e-5, record_dt=1e-3)
    run3 = lambda: pl.simulate(t_end=10.0, solver="stiff", rtol=1e-8, atol=1e-8,  # noqa: E731
                               record_dt=1e-3)
    run3()
    t_3, r3 = best_of(run3, rep)
    t_ls3, ls3 = best_of(lambda: B.lsoda_run(sc, rtol=1e-8, atol=1e-8, record_dt=1e-3),
                         2 if quick else 3)
    e3, e3_ls = (float(np.max(np.abs(y - ref3.y))) for y in (r3.y, ls3["y"]))
    row(1, f"stiff 1e-8, record 1e-3 s ({r3.stats['steps']} steps)", t_3, "s",
        f"LSODA 1e-8, Python rhs, t_eval 1e-3 ({ls3['nfev']} evals)", t_ls3, ">= 10",
        f"max|y-y_ref| {e3:.1e} um vs LSODA {e3_ls:.1e} um (no less accurate: {e3 <= e3_ls}); "
        f"{r3.stats['rhs_evaluations']} evals, {r3.stats['jacobians']} Jacobians, "
        f"{r3.stats['rejected']} rejected")
    # the methods solver="stiff" is not: Rodas4 (what it was) and Rodas5 (Di Marzo)
    for method in ("rodas4", "rodas5"):
        run_m = lambda: pl.simulate(t_end=10.0, solver=method, rtol=1e-8,  # noqa: E731
                                    atol=1e-8, record_dt=1e-3)
        run_m()
        t_m, r_m = best_of(run_m, rep)
        e_m = float(np.max(np.abs(r_m.y - ref3.y)))
        row(1, f"{method} 1e-8, record 1e-3 s ({r_m.stats['steps']} steps)", t_m, "s",
            "LSODA 1e-8, Python rhs, t_eval 1e-3", t_ls3, "(info)",
            f"max|y-y_ref| {e_m:.1e} um; {r_m.stats['rhs_evaluations']} evals, "
            f"{r_m.stats['rejected']} rejected")
    t_ls0, _ = best_of(lambda: __import__("scipy.integrate").integrate.solve_ivp(
        B.python_rhs, (0, 10.0), sc.initial.to_state(), method="LSODA", rtol=1e-8, atol=1e-8,
        args=(B.model_constants(sc),)), 3)
    t_ours0, _ = best_of(lambda: pl.simulate(t_end=10.0, solver="stiff", record_dt=0.01), rep)
    row(1, "stiff rtol=atol=1e-8, record 1e-2 s", t_ours0, "s",
        "LSODA rtol=atol=1e-8, no t_eval", t_ls0, "(info)", "without the 1e-4 s record")
    t_ad, r_ad = best_of(lambda: pl.simulate(t_end=10.0, solver="adaptive"), rep)
    row(1, f"explicit adaptive DOPRI5 1e-8 ({r_ad.stats['steps']} steps)", t_ad, "s",
        "LSODA rtol=atol=1e-8, t_eval", t_ls, "(info)",
        f"max|y-y_ref| {np.max(np.abs(r_ad.y - ref.y)):.1e} um")


def bench_fixed(quick):
    """2. Fixed-step ode5 at 1e-4 s, 10 s, recording every step."""
    print("2. fixed-step ode5, 1e-4 s, 10 s, record every step") if not ARGS.json else None
    sc = pl.make_scenario(1, "corrected")
    pl.simulate(t_end=0.1)
    t_ours, _ = best_of(lambda: pl.simulate(t_end=10.0), 5 if quick else 11)
    horizon = 0.05 if quick else 0.2
    scale = 10.0 / horizon
    # the same kernels run by the Python interpreter: the very same loop and arithmetic
    code = ("import time, piezoloop as pl\n"
            "t = time.perf_counter()\n"
            f"r = pl.simulate(t_end={horizon})\n"
            "print(time.perf_counter() - t, repr(float(r.y[-1])))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=dict(os.environ, NUMBA_DISABLE_JIT="1")).stdout.split()
    same = float(out[1]) == float(pl.simulate(t_end=horizon).y[-1])
    t_interp = float(out[0])
    t_np, _ = best_of(lambda: B.python_ode5_numpy(sc, horizon), 1)
    t_list, _ = best_of(lambda: B.python_ode5(sc, horizon), 1)
    # plain C, same equations, cc -O2, through ctypes in this process
    c_run = CB.build()
    ct, cz, co, _ = CB.run_ode5(c_run, sc, t_end=10.0, bound=importlib.import_module(
        "piezoloop.api").DIVERGENCE_BOUND)
    r10 = pl.simulate(t_end=10.0)
    c_dev = float(np.max(np.abs(cz[:, 0] - r10.y)))
    if not (ct.size == r10.t.size and c_dev < 1e-9):
        raise SystemExit(f"the C loop does not reproduce simulate's y ({c_dev:.1e} um)")
    # the same loop called as the C one is: its record, record arrays and the kernel call
    # (simulate adds the step-stability check, the metrics and the Result around it)
    guard = importlib.import_module("piezoloop.guard")
    K = importlib.import_module("piezoloop._kernels")
    tab = importlib.import_module("piezoloop.integrate").DORMAND_PRINCE

    def kernel_call():
        n = 100_000
        rec = np.empty(n + 1), np.empty((n + 1, K.N_STATE)), np.empty((n + 1, K.N_OUT))
        z_end = np.empty(K.N_STATE)
        guard.integrate_fixed_chunked(sc.initial.to_state(), 0.0, 1e-4, n, 1, *tab.stages,
                                      sc.loop(), sc.law, 1e6, *rec, z_end)
        return rec

    same_kernel = np.array_equal(kernel_call()[2][:, K.O_Y], r10.y)
    def first_simulate():
        # the stability check as a loop's first run pays it (guard keeps it per loop)
        guard._STEP_LIMITS.clear()
        return pl.simulate(t_end=10.0)

    # interleaved, so that other jobs on the cores weigh on both alike; CPU time
    # (time.process_time) beside wall time, which counts the waits of a shared machine
    c_loops, t_c, t_kernel, t_first = [], math.inf, math.inf, math.inf
    cpu = {"c": math.inf, "simulate": math.inf}
    for _ in range(7 if quick else 21):
        c0 = time.process_time()
        t_c = min(t_c, best_of(lambda: c_loops.append(CB.run_ode5(c_run, sc)[3]), 1)[0])
        c1 = time.process_time()
        t_ours = min(t_ours, best_of(lambda: pl.simulate(t_end=10.0), 1)[0])
        c2 = time.process_time()
        cpu["c"], cpu["simulate"] = min(cpu["c"], c1 - c0), min(cpu["simulate"], c2 - c1)
        t_kernel = min(t_kernel, best_of(kernel_call, 1)[0])
        t_first = min(t_first, best_of(first_simulate, 1)[0])
    row(2, "piezoloop ode5 kernel call (600k evals)", t_kernel, "s",
        "plain C ode5, cc -O2, ctypes call + arrays", t_c, "(info)",
        f"max|y_C - y| {c_dev:.0e} um; y = simulate's bits: {same_kernel}; C loop alone "
        f"{min(c_loops):.4g} s", ratio=t_kernel / t_c)
    row(2, "piezoloop ode5 (simulate, 600k evals)", t_ours, "s",
        "plain C ode5, cc -O2, ctypes call + arrays", t_c, "<= 1.25",
        "the kernel call plus the step-stability check (kept per loop), the metrics and "
        "the Result", ratio=t_ours / t_c)
    row(2, "the same, CPU time (process_time)", cpu["simulate"], "s",
        "plain C ode5, CPU time", cpu["c"], "(info)", "less moved by other jobs than wall",
        ratio=cpu["simulate"] / cpu["c"])
    row(2, "piezoloop ode5 (simulate, a loop's first run)", t_first, "s",
        "plain C ode5, cc -O2, ctypes call + arrays", t_c, "(info)",
        "the stability check computed (probe, 11 Jacobians, eigenvalues)", ratio=t_first / t_c)
    row(2, "piezoloop ode5 (simulate, 600k evals)", t_ours, "s",
        f"same kernels in CPython, NUMBA_DISABLE_JIT ({horizon:g} s x{scale:g})",
        t_interp * scale, ">= 250", f"same y bits: {same}")
    row(2, "piezoloop ode5 (simulate, 600k evals)", t_ours, "s",
        f"hand-written Python ode5, NumPy stages ({horizon:g} s x{scale:g})", t_np * scale,
        "(info)")
    row(2, "piezoloop ode5 (simulate, 600k evals)", t_ours, "s",
        f"hand-written Python ode5, lists ({horizon:g} s x{scale:g})", t_list * scale, "(info)")


def bench_batch(quick):
    """3. monte_carlo(n_runs=1000, spread=0.2), threads on every core, vs LSODA loop."""
    print("3. monte_carlo(n_runs=1000, set=1, corrected, spread=0.2, seed=0, t_end=10)") if not ARGS.json else None
    n_runs = 200 if quick else 1000
    monte_carlo(n_runs=4, workers=1)                                   # warm
    cores = len(os.sched_getaffinity(0))
    c0 = time.process_time()
    t_par, tab = best_of(lambda: monte_carlo(n_runs=n_runs, seed=0), 1 if quick else 2)
    cpu_par = (time.process_time() - c0) / (1 if quick else 2)   # every thread's CPU time
    t_one, tab1 = best_of(lambda: monte_carlo(n_runs=n_runs, seed=0, workers=1), 1)
    same = all(np.array_equal(tab[f], tab1[f], equal_nan=tab.dtype[f].kind == "f")
               for f in tab.dtype.names)
    sc = pl.make_scenario(1, "corrected")
    n_ls = 3 if quick else 20
    plants = pl.batch.draw_plants(sc.plant, n_ls, 0.2, seed=0)
    t0 = time.perf_counter()
    for p in plants:
        B.lsoda_run(pl.batch.make_scenario(params=pl.PlantParams(*p), model=sc.model, warn=False),
                    rtol=1e-6, atol=1e-6)
    t_ls = (time.perf_counter() - t0) / n_ls * n_runs
    row(3, f"monte_carlo {n_runs} runs, {cores} threads", t_par, "s",
        f"loop of LSODA 1e-6 + t_eval 1e-4, {n_ls} runs scaled x{n_runs / n_ls:g}", t_ls, ">= 20",
        f"same table as 1 thread: {same}")
    eff = t_one / (cores * t_par) * 100
    row(3, f"parallel efficiency on {cores} cores", eff, "%", "goal", 80.0, ">= 1 (value/goal)",
        f"1 thread {t_one:.3f} s", ratio=eff / 80.0)
    row(3, f"monte_carlo {n_runs} runs wall", t_par, "s", "budget (issue 16: 1.5 s for 1000)",
        1.5 * n_runs / 1000, ">= 1 (budget/value)")
    row(3, f"monte_carlo {n_runs} runs, CPU time / {cores} cores", cpu_par / cores, "s",
        "budget (issue 16: 1.5 s for 1000)", 1.5 * n_runs / 1000, "(info)",
        "the wall time on idle cores, had the threads no waits (process_time, all threads)",
        ratio=1.5 * n_runs / 1000 / (cpu_par / cores))


def bench_long(quick):
    """4. One simulated hour at 1e-4 s, record every 1e-2 s, in a child process."""
    print("4. long run: 3600 s at 1e-4 s (36 M steps), record 1e-2 s, progress bar") if not ARGS.json else None
    t_end = 360.0 if quick else 3600.0
    code = ("import resource, time, piezoloop as pl\n"
            "pl.run_long(t_end=0.2, progress=False)\n"
            "t = time.perf_counter()\n"
            f"r = pl.run_long(t_end={t_end}, dt=1e-4, record_dt=1e-2, progress=True)\n"
            "el = time.perf_counter() - t\n"
            "rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024\n"
            "print(el, rss, r.stats['steps'], r.t.size, r.metrics['max_abs_error_um'])\n")
    out = subprocess.run([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                         check=True)
    el, rss, steps, n_rec, err = out.stdout.split()
    pl.simulate(t_end=0.1, record_dt=1e-2)
    t_10, _ = best_of(lambda: pl.simulate(t_end=10.0, record_dt=1e-2), 3)
    row(4, f"run_long {t_end:g} s ({int(steps) / 1e6:g} M steps) peak RSS", float(rss), "MB",
        "budget", 500.0, ">= 1 (budget/value)", f"{n_rec} rows recorded", ratio=500.0 / float(rss))
    row(4, f"run_long {t_end:g} s wall", float(el), "s",
        f"simulate ode5 10 s x{t_end / 10:g} (one call)", t_10 * t_end / 10, "~1 (info)",
        f"{float(el) / int(steps) * 1e9:.0f} ns/step")


def bench_startup(quick):
    """5. Warm-cache CLI run end to end, and what ``import piezoloop`` costs."""
    print("5. start-up (warm cache)") if not ARGS.json else None
    exe = [sys.executable, "-m", "piezoloop", "simulate", "--set", "1", "--json"]
    subprocess.run(exe, stdout=subprocess.DEVNULL, check=True)       # warm the cache
    t_cli, _ = best_of(lambda: subprocess.run(exe, stdout=subprocess.DEVNULL, check=True), 3)
    t_imp, _ = best_of(lambda: subprocess.run([sys.executable, "-c", "import piezoloop"],
                                              check=True), 3)
    t_py, _ = best_of(lambda: subprocess.run([sys.executable, "-c", "pass"], check=True), 3)
    code = ("import piezoloop, piezoloop._kernels as K\n"
            "from numba.core.dispatcher import Dispatcher\n"
            "print(sum(bool(f.signatures) for f in vars(K).values() if isinstance(f, Dispatcher)))")
    n_compiled = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                check=True).stdout.strip()
    row(5, "piezoloop simulate --set 1 --json", t_cli, "s", "budget", 2.0, ">= 1 (budget/value)",
        f"kernels compiled by import: {n_compiled}")
    row(5, "python -c 'import piezoloop'", t_imp, "s", "python -c pass", t_py, "(info)")


def bench_general(quick):
    """6. The general kernel path against the fast path, ode5 1e-4 s, 10 s."""
    print("6. general kernel path vs fast path (ode5 1e-4 s, 10 s, record every step)") if not ARGS.json else None
    from piezoloop import models as M, signals as S
    rep = 3 if quick else 7
    ms = S.MultiSine(amplitudes=(40.0, 20.0, 10.0), frequencies=(0.5, 3.0, 12.0))
    pi = M.PrandtlIshlinskii.approximating(pl.TABLE_I[1], n_operators=10, u_max=120.0)
    cases = [("one sine as a bare pack (general path)",
              dict(reference=S.MultiSine(amplitudes=(80.0,), frequencies=(0.1,)))),
             ("3-tone MultiSine reference", dict(reference=ms)),
             ("10-play Prandtl-Ishlinskii plant", dict(params=pi, model=pl.TABLE_I[1]))]
    pl.simulate(t_end=0.1)
    t_fast, _ = best_of(lambda: pl.simulate(t_end=10.0), rep)
    for name, kw in cases:
        r = pl.simulate(t_end=0.1, **kw)
        t_gen, r = best_of(lambda: pl.simulate(t_end=10.0, **kw), rep)
        row(6, name, t_gen, "s", "fast path: Bouc-Wen, paper sine", t_fast, "(info)",
            f"fast path used: {r.scenario.fast}", ratio=t_gen / t_fast)


def bench_refactor(quick):
    """7. monte_carlo before/after the refactor, alternating child processes."""
    if not ARGS.old_src:
        print("7. skipped (no --old-src)") if not ARGS.json else None
        return
    print(f"7. before/after the refactor: {ARGS.old_src} vs this checkout") if not ARGS.json else None
    cases = {"monte_carlo 100 runs, 1 thread (stiff rows, no record)":
             "from piezoloop.batch import monte_carlo as mc\nf = lambda: mc(n_runs=100, workers=1)\n",
             "stiff 1e-6, record 1e-4 s (one run)":
             "import piezoloop as pl\nf = lambda: pl.simulate(solver='stiff', rtol=1e-6, atol=1e-6)\n",
             "ode5 1e-4 s, 10 s (one run)":
             "import piezoloop as pl\nf = lambda: pl.simulate(t_end=10.0)\n"}
    srcs = {"old": str(Path(ARGS.old_src).resolve()), "new": str(HERE.parent / "src")}
    old_rev = subprocess.run(["git", "-C", srcs["old"], "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True).stdout.strip() or ARGS.old_src
    for name, setup in cases.items():
        code = (setup + "import time\nf()\nb = 1e9\nfor _ in range(5):\n"
                "    t = time.perf_counter(); f(); b = min(b, time.perf_counter() - t)\nprint(b)\n")
        best = {"old": math.inf, "new": math.inf}
        for _ in range(2 if quick else 4):
            for k, src in srcs.items():
                out = subprocess.run([sys.executable, "-c", code], capture_output=True,
                                     text=True, check=True,
                                     env=dict(os.environ, PYTHONPATH=src)).stdout
                best[k] = min(best[k], float(out.split()[-1]))
        row(7, name, best["new"], "s", f"the same at {old_rev}",
            best["old"], "(info)", "ratio = after / before; best of 5 x rounds, alternating",
            ratio=best["new"] / best["old"])


def bench_sampled(quick):
    """8. The realistic sampled-data run against ode5, both through pl.simulate, 10 s."""
    print("8. sampled-data loop, realistic condition, 10 kHz, 10 s") if not ARGS.json else None
    R = pl.digital.REALISTIC

    def sampled(kind="corrected"):
        return pl.simulate(1, kind, t_end=10.0, warn=False, **R)

    def ode5():
        return pl.simulate(t_end=10.0)

    for f in (sampled, ode5, lambda: sampled("pi-notch")):   # compile or load the cache
        f()
    t_s = t_o = t_b = math.inf
    for _ in range(5 if quick else 11):     # interleaved: the load weighs on both alike
        t_s = min(t_s, best_of(sampled, 1)[0])
        t_o = min(t_o, best_of(ode5, 1)[0])
        t_b = min(t_b, best_of(lambda: sampled("pi-notch"), 1)[0])
    row(8, "sampled realistic, corrected (simulate, 100k samples)", t_s, "s",
        "ode5 1e-4 s (simulate, 600k evals)", t_o, "<= 0.6", ratio=t_s / t_o)
    row(8, "sampled realistic, pi-notch (simulate, 100k samples)", t_b, "s",
        "ode5 1e-4 s (simulate, 600k evals)", t_o, "(info)", "the same driver, another step",
        ratio=t_b / t_o)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter baselines, under a minute")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    ap.add_argument("--only", nargs="*", type=int, help="targets to run (1-8)")
    ap.add_argument("--markdown", action="store_true", help="also print a Markdown table")
    ap.add_argument("--old-src", help="src of a checkout before the refactor, for target 7")
    ARGS = ap.parse_args()
    if not ARGS.json:
        print(f"piezoloop {pl.__version__} on {os.cpu_count()} cores; "
              f"load average {os.getloadavg()[0]:.2f}")
    for k, bench in enumerate((bench_single, bench_fixed, bench_batch, bench_long,
                               bench_startup, bench_general, bench_refactor, bench_sampled),
                              start=1):
        if not ARGS.only or k in ARGS.only:
            bench(ARGS.quick)
    if ARGS.json:
        print(json.dumps(ROWS, indent=1))
    elif ARGS.markdown:
        print()
        print(markdown_table(ROWS))
