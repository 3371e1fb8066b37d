"""Targets of the digital-controller issue: each figure, its target and pass/fail.

Plain script. The realistic condition is ``piezoloop.digital.REALISTIC``
(Ts = 1e-4 s, one sample of delay, 10 nm RMS noise, 16-bit ADC over ±100 µm,
16-bit DAC over ±150 V, ±150 V, 10 V/ms, modes (1 kHz, 0.02) and
(3 kHz, 0.02), creep (0.03, 10 s)); set 1, the paper's reference
80 sin(0.2 pi t) µm and initial conditions, 10 s, metrics over t >= 2 s,
the default digital gains unless said otherwise. Wall-clock times are the
best of several repeats after a warm-up; the continuous ode5 baseline is
timed in the same process.

Run: ``.venv/bin/python benchmarks/digital.py`` (targets),
``--verify`` (the independent study's claims: the paper's gains at 10, 5
and 2.5 kHz, and what each safeguard of the law buys), ``--design`` (the
gain table of docs/digital.md), ``--json`` (rows on stdout), ``--kernels
[--old-src OTHER/src]`` (the compiled driver alone, interleaved with another
version's in one process: is a change slower?).
"""

import argparse
import json
import math
import sys
import time
import warnings

import numpy as np

import piezoloop as pl
from piezoloop import Gains, TABLE_I, analysis, digital, sampled, signals
from piezoloop import _digital_kernels as DK

SET1 = TABLE_I[1]
R = digital.REALISTIC
ROWS = []


def best_of(f, repeat=5):
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t0)
    return best, out


def row(name, value, target, ok, unit="µm", note=""):
    ROWS.append(dict(target=name, value=value, bound=target, passed=bool(ok), unit=unit,
                     note=note))
    flag = "PASS" if ok else "FAIL"
    print(f"{flag}  {name:<58} {value:>12.4g} {unit:<5} (target {target}) {note}", flush=True)


def worst(rows):
    errs = [r["max_abs_error_um"] if r["max_abs_error_um"] is not None else math.inf
            for r in rows]
    return max(errs), sum(r["oscillating"] for r in rows)


def sim(**kw):
    opts = dict(warn=False)
    opts.update(kw)
    return sampled.simulate_sampled(1, **opts)


def targets():
    m = sim(sample_time=1e-4, delay_samples=0).metrics
    row("ideal sampling 10 kHz: max |e|", m["max_abs_error_um"], "<= 0.001",
        m["max_abs_error_um"] <= 1e-3)
    m = sim(**R).metrics
    row("realistic, nominal: max |e|", m["max_abs_error_um"], "<= 0.02",
        m["max_abs_error_um"] <= 0.02)
    row("realistic, nominal: RMS e (t >= 2 s)", m["rms_error_um"], "<= 0.003",
        m["rms_error_um"] <= 0.003)
    for Ts in (1e-4, 2e-4):
        w, n_osc = worst(sampled.corners(1, **dict(R, sample_time=Ts)))
        row(f"realistic, 32 corners ±20 %, Ts = {Ts:g} s: worst max |e|", w, "<= 0.02",
            w <= 0.02 and n_osc == 0, note=f"{n_osc} of 32 oscillate")
    worst_mode, n_osc = 0.0, 0
    for f in np.linspace(500.0, 2000.0, 16):
        for zeta in (0.01, 0.02):
            m = sim(**dict(R, modes=((float(f), zeta),))).metrics
            worst_mode = max(worst_mode, m["max_abs_error_um"] or math.inf)
            n_osc += m["oscillating"]
    row("realistic, one mode 0.5-2 kHz (16 x zeta 0.01, 0.02): worst", worst_mode, "<= 0.02",
        worst_mode <= 0.02 and n_osc == 0, note=f"{n_osc} of 32 oscillate")
    m = sim(disturbance="paper", sample_time=1e-4, delay_samples=0).metrics
    row("paper's disturbances, ideal sampling 10 kHz: max |e|", m["max_abs_error_um"],
        "<= 0.005", m["max_abs_error_um"] <= 5e-3)


def speed():
    pl.simulate(1, warn=False)
    sim(**R)
    t_ode5, _ = best_of(lambda: pl.simulate(1, warn=False))
    t_dig, _ = best_of(lambda: sim(**R))
    row("realistic 10 s run / continuous ode5 10 s run", t_dig / t_ode5, "<= 2", t_dig / t_ode5 <= 2,
        unit="x", note=f"({t_dig * 1e3:.1f} ms against {t_ode5 * 1e3:.1f} ms)")

    def cold():
        digital._zoh_cached.cache_clear()
        return sim(**R)
    t_cold, _ = best_of(cold)
    row("  the same with the ZOH discretisation recomputed", t_cold / t_ode5, "(info)", True,
        unit="x", note=f"({t_cold * 1e3:.1f} ms)")
    ctrl = pl.Controller("corrected", model=SET1, sample_time=1e-4, amplifier=R["amplifier"])
    step = ctrl.step
    ys = 3.0 + np.random.default_rng(0).standard_normal(20000) * 0.01
    per = []
    for _ in range(5):
        ctrl.reset()
        t0 = time.perf_counter_ns()
        for y in ys:
            step(y)
        per.append((time.perf_counter_ns() - t0) / ys.size)
    per_call = float(np.median(per))
    row("ctrl.step() from Python, per call (median of 5 x 20,000)", per_call / 1e3, "<= 2",
        per_call <= 2000, unit="µs")
    u = np.full(ys.size, math.nan)
    out = np.empty(ys.size)
    DK.controller_steps(ctrl.state, ctrl.pack, ys, u, out)
    t, _ = best_of(lambda: DK.controller_steps(ctrl.state, ctrl.pack, ys, u, out), 7)
    row("compiled step in a compiled loop, per call", t / ys.size * 1e9, "<= 100",
        t / ys.size * 1e9 <= 100, unit="ns")
    t, rows = best_of(lambda: sampled.corners(1, **R), 3)
    row("32-corner study (10 s each), wall", t, "a few s", t <= 5.0, unit="s")


def verify():
    """The independent study's claims, with this package's discretisation."""
    paper = Gains()
    for Ts in (1e-4, 2e-4, 4e-4):
        w, n_osc = worst(sampled.corners(1, **dict(R, sample_time=Ts), gains=paper))
        print(f"paper's gains, realistic, 32 corners, Ts = {Ts:g}: worst max |e| {w:.4g} µm, "
              f"{n_osc} of 32 oscillate")
        w, n_osc = worst(sampled.corners(1, **dict(R, sample_time=Ts)))
        print(f"digital gains, realistic, 32 corners, Ts = {Ts:g}: worst max |e| {w:.4g} µm, "
              f"{n_osc} of 32 oscillate")
    a = analysis.loop(SET1, paper, 1e-4, 1, R["modes"])
    print(f"paper's gains, 10 kHz, nominal: |L| at the modes {a.mode_gains}, "
          f"gain margin {a.gain_margin:.3g}, Ms {a.peak_sensitivity:.3g}")
    a = analysis.loop(SET1, None, 1e-4, 1, R["modes"])
    print(f"digital gains, 10 kHz, nominal: |L| at the modes {a.mode_gains}, "
          f"gain margin {a.gain_margin:.3g}, Ms {a.peak_sensitivity:.3g}")
    for gains, label in ((paper, "paper's gains"), (None, "digital gains")):
        base = dict(R, gains=gains) if gains else dict(R)
        hold = signals.Steps((0.0,), (40.0,), rise_time=0.5, initial=3.0)
        for opt, text in (({}, "as designed"),
                          ({"observer_input": "command"}, "observer fed the command")):
            m = sim(**base, **opt).metrics
            mh = sim(**base, **opt, reference=hold).metrics
            print(f"{label}, realistic, nominal, {text}: max |e| {m['max_abs_error_um']:.4g} "
                  f"µm, RMS {m['rms_error_um']:.4g}; holding 40 µm (minor loops from the "
                  f"noise only): max |e| {mh['max_abs_error_um']:.4g} µm")
    # saturation: a +-90 V amplifier cannot reach the reference's peaks (set 1 needs 94 V)
    amp = digital.Amplifier(u_min=-90.0, u_max=90.0, slew_V_per_ms=10.0, bits=16)
    for opt, text in (({}, "integral frozen at the limit"),
                      ({"freeze_integral": False}, "integral not frozen"),
                      ({"observer_input": "command"}, "observer fed the command")):
        r = sim(**dict(R, amplifier=amp), **opt)
        sat = np.abs(r.u_cmd) >= 90.0
        after = (~sat) & (np.arange(sat.size) > 20000)
        e = np.abs(r.error)
        print(f"±90 V amplifier, {text}: max |e| away from saturation "
              f"{np.max(e[after]) if after.any() else math.nan:.4g} µm "
              f"({sat.mean() * 100:.1f} % of samples saturated)")
    for slew in (2.0, 0.1):
        for opt, text in (({}, "u_dot clamped to the slew rate"),
                          ({"clamp_slew": False}, "no slew clamp")):
            amp = digital.Amplifier(u_min=-150.0, u_max=150.0, slew_V_per_ms=slew, bits=16)
            r = sim(**dict(R, amplifier=amp), **opt)
            e = np.abs(r.error)
            early = e[(r.t > 0.2) & (r.t < 2.0)].max()
            print(f"{slew:g} V/ms amplifier, {text}: max |e| {r.metrics['max_abs_error_um']:.4g} "
                  f"µm (t >= 2 s), {early:.4g} µm over 0.2-2 s (the start-up transient), "
                  f"oscillating {r.metrics['oscillating']}")


DESIGN = [
    ("paper's", Gains()),
    ("p 250, lambda 1000, theta 100", Gains(kappa_1=500.0, kappa_I=62500.0, lambda_=1000.0)),
    ("p 500, lambda 1000, theta 200", Gains(kappa_1=1000.0, kappa_I=250000.0, lambda_=1000.0,
                                            theta=200.0)),
    ("p 750, lambda 2000, theta 400", Gains(kappa_1=1500.0, kappa_I=562500.0, lambda_=2000.0,
                                            theta=400.0)),
    ("p 750, lambda 300, theta 400", Gains(kappa_1=1500.0, kappa_I=562500.0, lambda_=300.0,
                                           theta=400.0)),
    ("p 750, lambda 300, theta 300 (default)", digital.DIGITAL_GAINS),
    ("p 750, lambda 300, theta 600", Gains(kappa_1=1500.0, kappa_I=562500.0, lambda_=300.0,
                                           theta=600.0)),
    ("p 1000, lambda 300, theta 400", Gains(kappa_1=2000.0, kappa_I=1e6, lambda_=300.0,
                                            theta=400.0)),
]


def design():
    """Loop figures and simulated worst cases of the candidate gains (docs/digital.md)."""
    singles = [((f, 0.01),) for f in (500, 550, 600, 700, 850, 1000, 1200, 1500, 2000)]
    print("| gains | Ms, realistic modes, 32 corners | Ms, one mode 0.5-2 kHz, zeta 0.01 "
          "| worst max \\|e\\| 32 corners 10 kHz | same 5 kHz | one mode, worst |")
    print("|---|---:|---:|---:|---:|---:|")
    for label, g in DESIGN:
        ms_c = max(analysis.loop(SET1, g, 1e-4, 1, R["modes"], plant=p).peak_sensitivity
                   for p in digital.corner_plants(SET1))
        sing = [analysis.loop(SET1, g, 1e-4, 1, m) for m in singles]
        ms_s = max(a.peak_sensitivity if a.stable else math.inf for a in sing)
        w1, o1 = worst(sampled.corners(1, **R, gains=g))
        w2, o2 = worst(sampled.corners(1, **dict(R, sample_time=2e-4), gains=g))
        wm = max(sim(**dict(R, modes=m), gains=g).metrics["max_abs_error_um"] or math.inf
                 for m in singles)
        print(f"| {label} | {ms_c:.2f} | {ms_s:.2f} | {w1:.4f} ({o1} osc.) | "
              f"{w2:.4f} ({o2} osc.) | {wm:.4f} |", flush=True)


def _record(dk, n):
    """An empty sampled record of ``n`` samples in the layout of ``dk`` (a
    ``_digital_kernels`` module): ``(N_REC, n)`` where it has ``new_record``, else the
    ``(n, N_REC)`` of the trees before."""
    return dk.new_record(n) if hasattr(dk, "new_record") else np.empty((n, dk.N_REC))


def _kernel_job(pkg, kind, kw, t_end):
    """(compiled driver, its arguments) of one run in ``pkg``: the one driver's entry
    (``sampled._kernel_job``) where the package has it, else the two drivers of before
    (``_digital_kernels.simulate_sampled``, ``_baseline_kernels.simulate_baseline``) on
    the packs their builders made."""
    D = pkg.digital
    opts = {**dict(D.REALISTIC), **kw}
    if hasattr(pkg, "sampled"):
        sc = pkg.sampled.make_sampled_scenario(1, kind, **opts, warn=False)
        entry, args, _ = pkg.sampled._kernel_job(sc, None, t_end, None, 1e6)
        return entry, args
    if kind not in pkg.baselines.KINDS:
        sc = D.make_sampled_scenario(1, kind, **opts, warn=False)
        args, _ = D._kernel_job(sc, None, t_end, None, 1e6)
        return pkg._digital_kernels.simulate_sampled, args
    B = pkg.baselines
    Ts, d = opts["sample_time"], opts["delay_samples"]
    sens, amp = opts["sensor"] or D.IDEAL_SENSOR, opts["amplifier"] or D.IDEAL_AMPLIFIER
    set1 = pkg.TABLE_I[1]
    tuning = B.tune(kind, set1, sample_time=Ts, modes=opts["modes"] or B.DESIGN_CONDITION["modes"])
    n = int(round(t_end / Ts)) + 1
    plant = getattr(D, "plant_record", None) or D.plant_pack   # an older tree: the flat pack
    pp, ps = plant(set1, Ts, d, amp, sens, D._modes(opts["modes"]), D._creep(opts["creep"]),
                   pkg.Disturbance(), pkg.InitialConditions())
    cp = B.controller_pack(tuning, set1, d, None if amp is D.IDEAL_AMPLIFIER else amp, None)
    args = (n, B.controller_state(), cp, ps, pp, sens.noise(n), 1e6,
            _record(pkg._digital_kernels, n))
    return pkg._baseline_kernels.simulate_baseline, args


def _kernel_jobs(pkg):
    """The compiled driver of ``pkg`` (a piezoloop package) on three Bouc-Wen runs of the
    corrected law, one of a baseline, and the Prandtl-Ishlinskii plant where the package
    has it."""
    D = pkg.digital
    cases = [("realistic 10 s", "corrected", {}, 10.0),
             ("realistic + amplifier 5 kHz, 10 s", "corrected",
              dict(amplifier=D.Amplifier(-150, 150, 10.0, 16, bandwidth_hz=5000.0)), 10.0),
             ("ideal 100 kHz, 2 s", "corrected",
              dict(sample_time=1e-5, delay_samples=0, sensor=None, amplifier=None, modes=(),
                   creep=()), 2.0),
             ("pi-notch realistic 10 s", "pi-notch", {}, 10.0)]
    if hasattr(D, "true_plant"):
        cases.append(("PI plant (10 plays), realistic 10 s", "corrected",
                      dict(params=pkg.models.PrandtlIshlinskii.approximating(pkg.TABLE_I[1]),
                           model=pkg.TABLE_I[1]), 10.0))
    out = {}
    for name, kind, kw, t_end in cases:
        f, args = _kernel_job(pkg, kind, kw, t_end)
        out[name] = (f, args, args[1].copy(), args[3].copy())
    return out


def kernels(old_src=None, repeat=20):
    """Wall time of the compiled sampled-data driver, best of ``repeat``; with ``old_src``
    (another checkout's ``src``) the same runs of that version, interleaved in one process
    (its package is imported as ``piezoloop_old``)."""
    import importlib
    import os
    import shutil
    import tempfile

    versions = {"this": pl}
    if old_src:
        tmp = tempfile.mkdtemp(prefix="piezoloop_old_")
        shutil.copytree(os.path.join(old_src, "piezoloop"), os.path.join(tmp, "piezoloop_old"),
                        ignore=shutil.ignore_patterns("__pycache__"))
        sys.path.insert(0, tmp)
        versions["old"] = importlib.import_module("piezoloop_old")
    jobs = {v: _kernel_jobs(p) for v, p in versions.items()}
    best = {}
    for v in jobs:
        for name, (f, a, _, _) in jobs[v].items():
            f(*a)                                    # compile or load from the cache
    for _ in range(repeat):
        for name in jobs["this"]:
            for v in jobs:
                if name not in jobs[v]:
                    continue
                f, a, c0, p0 = jobs[v][name]
                a[1][:] = c0
                a[3][:] = p0
                t0 = time.perf_counter()
                f(*a)
                dt = time.perf_counter() - t0
                best[(v, name)] = min(best.get((v, name), math.inf), dt)
    for name in jobs["this"]:
        t = best[("this", name)] * 1e3
        line = f"{name:<40} {t:8.2f} ms"
        if ("old", name) in best:
            o = best[("old", name)] * 1e3
            line += f"   old {o:8.2f} ms   this/old {t / o:.3f}"
        print(line, flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--verify", action="store_true")
    ap.add_argument("--design", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--kernels", action="store_true",
                    help="time the compiled driver only (best of --repeat)")
    ap.add_argument("--old-src", help="with --kernels: another checkout's src/ to compare")
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    if args.kernels:
        kernels(args.old_src, args.repeat)
    elif args.verify:
        verify()
    elif args.design:
        design()
    else:
        targets()
        speed()
        if args.json:
            json.dump(ROWS, sys.stdout, indent=1)
        return 0 if all(r["passed"] for r in ROWS) else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
