"""The grasp cases of ``docs/hand.md``, as Markdown tables (no timings).

    PYTHONPATH=src python benchmarks/hand_cases.py [--mc-runs 64] [--realistic-only]
    PYTHONPATH=src python benchmarks/hand_cases.py --models-only [--mc-runs 64] [--cal-runs 64]
    PYTHONPATH=src python benchmarks/hand_cases.py --models-only --mc-only   # 8.2 and 10 only
    PYTHONPATH=src python benchmarks/hand_cases.py --models-only --no-mc     # 7 and 9 only
    PYTHONPATH=src python benchmarks/hand_cases.py --bound [--mc-runs 64]    # 8.3 only
    PYTHONPATH=src python benchmarks/hand_cases.py --bound --realistic-only  # 8.3, realistic rows
    PYTHONPATH=src python benchmarks/hand_cases.py --bound-terms             # 8.3, each term's size
    PYTHONPATH=src python benchmarks/hand_cases.py --push-sweep              # 9, push edges

Every number in docs/hand.md sections 4-6 is printed by this script
(``--realistic-only``: section 6, the realistic digital condition;
``--models-only``: sections 7-9, wrong models, limits, profiles, pushes,
calibration, on the continuous and the realistic condition).
"""

import argparse

import numpy as np

import piezoloop as pl
import piezoloop.hand as H
from piezoloop.digital import DIGITAL_GAINS, REALISTIC

K0 = H.K_OB_DEFAULT


def row(name, **kw):
    m = H.grasp(**kw).metrics

    def worst(key, scale=1.0, fmt=".3g"):
        v = m[key]
        return "n/a" if any(x is None for x in v) else format(scale * max(v), fmt)
    return (f"| {name} | {worst('force_error_pct')} | {max(m['peak_force_mN']):.3f} | "
            f"{worst('settling_time_s', 1.0, '.3f')} | {worst('detection_delay_s', 1e3, '.2f')} | "
            f"{m['object_displacement_um']:.3g} | {'yes' if m['all_targets_met'] else 'no'} |")


HEADER = ("| case | max force error (%) | max peak (mN) | max settling (s) | "
          "max detection delay (ms) | object displacement (µm) | all targets |\n"
          "|---|---:|---:|---:|---:|---:|---|")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--mc-runs", type=int, default=64)
    ap.add_argument("--realistic-only", action="store_true")
    ap.add_argument("--models-only", action="store_true")
    ap.add_argument("--mc-only", action="store_true",
                    help="With --models-only: only the Monte Carlo tables (8.2) and 10.")
    ap.add_argument("--no-mc", action="store_true",
                    help="With --models-only: sections 7 and 9 only, no Monte Carlo.")
    ap.add_argument("--push-sweep", action="store_true",
                    help="Only the push against its rise time (docs/hand.md 9).")
    ap.add_argument("--bound", action="store_true",
                    help="Only the force interval's Monte Carlo table (docs/hand.md 8.3).")
    ap.add_argument("--bound-terms", action="store_true",
                    help="What each term of the realistic stage family (8.3) contributes.")
    ap.add_argument("--cal-runs", type=int, default=64,
                    help="Monte Carlo runs with calibrate() on each draw (4 s each).")
    args = ap.parse_args(argv)
    if args.push_sweep:
        push_sweep()
        return
    if args.bound_terms:
        bound_terms()
        return
    if args.bound:
        bound_mc(args.mc_runs, realistic_only=args.realistic_only)
        return
    if args.models_only and args.mc_only:
        models_mc(args.mc_runs, args.cal_runs)
        return
    if args.models_only:
        models(args.mc_runs, args.cal_runs, not args.no_mc)
        return
    if args.realistic_only:
        realistic(args.mc_runs)
        return
    print("## Default estimator (observer), gaps reshuffled with the stiffness\n")
    print(HEADER)
    print(row("k_ob x1, gaps 20/30/40"))
    print(row("k_ob x1/3, gaps 40/20/30", object_stiffness_mN_per_um=K0 / 3, gaps_um=(40, 20, 30)))
    print(row("k_ob x3, gaps 30/40/20", object_stiffness_mN_per_um=K0 * 3, gaps_um=(30, 40, 20)))
    print(row("k_ob x1, exact models, no gain calibration", calibrate=False))
    print(row("k_ob x1, support friction 0.5 mN", friction_mN=0.5))
    print(row("k_ob x1, force loop scaled by the felt stiffness", adapt_stiffness=True))
    print(row("object damping 1 mN s/µm, k_ob x1/3", object_damping=1.0,
              object_stiffness_mN_per_um=K0 / 3, gaps_um=(40, 20, 30)))
    print(row("object damping 1 mN s/µm, k_ob x3", object_damping=1.0,
              object_stiffness_mN_per_um=K0 * 3, gaps_um=(30, 40, 20)))
    print(row("object damping 1 mN s/µm, felt-stiffness scaling", object_damping=1.0,
              adapt_stiffness=True))
    print(row("F_d = 20 mN", force_mN=20.0))
    print(row("gaps 0/30/40 (one finger touching at rest)", gaps_um=(0, 30, 40)))
    print(row("gaps 0/30/40, noise 20 nm RMS", gaps_um=(0, 30, 40), noise_um=0.02))
    print(row("gaps 0/30/40, nominal models (model_spread 0.2)", gaps_um=(0, 30, 40),
              models="nominal"))
    print(row("gaps 0/30/40, nominal models, model_spread 0.05", gaps_um=(0, 30, 40),
              models="nominal", model_spread=0.05))
    print(row("k_ob x1, no centring loop", centering_gain=0.0))
    print(row("k_ob x1/3, no centring loop", centering_gain=0.0,
              object_stiffness_mN_per_um=K0 / 3, gaps_um=(40, 20, 30)))
    print(row("noise 20 nm RMS", noise_um=0.02))
    print(row("object damping 0 (elastic)", object_damping=0.0))
    print(row("object damping 1 mN s/µm (the issue's value)", object_damping=1.0))
    print(row("object mass 1e-8 mN s²/µm (10 mg), c_s 1e-4, dt 2e-5 s", object_mass=1e-8,
              support_damping=1e-4, dt=2e-5))
    print("\n## Sampled-data controller: 10 kHz, one sample of delay, 16-bit converter on 100 µm\n")
    print(HEADER)
    dig = dict(sampled=True, delay_samples=1, adc_step_um=100.0 / 2**16)
    print(row("sampled, k_ob x1", **dig))
    print(row("sampled, k_ob x1/3, gaps 40/20/30", object_stiffness_mN_per_um=K0 / 3,
              gaps_um=(40, 20, 30), **dig))
    print(row("sampled, k_ob x3, gaps 30/40/20", object_stiffness_mN_per_um=K0 * 3,
              gaps_um=(30, 40, 20), **dig))
    print(row("sampled, noise 20 nm RMS", noise_um=0.02, **dig))
    print(row("sampled, nominal models", models="nominal", **dig))
    print("\n## Estimators compared (k_hat stays the nominal 1/3.738 mN/µm)\n")
    print(HEADER)
    for est in ("observer", "stiffness", "both"):
        for f, gaps in ((1.0, (20, 30, 40)), (1 / 3, (40, 20, 30)), (3.0, (30, 40, 20))):
            print(row(f"{est}, k_ob x{f:.3g}", estimator=est,
                      object_stiffness_mN_per_um=K0 * f, gaps_um=gaps))
    for f, gaps in ((1 / 3, (40, 20, 30)), (3.0, (30, 40, 20))):
        print(row(f"stiffness, k_ob x{f:.3g}, k_hat = k_ob (known)", estimator="stiffness",
                  object_stiffness_mN_per_um=K0 * f, assumed_stiffness_mN_per_um=K0 * f,
                  gaps_um=gaps))
    print("\n## Model error: every finger's controller uses nominal set 1 (fingers at 0.9/1/1.1)\n")
    print(HEADER)
    for est in ("observer", "stiffness"):
        print(row(f"{est}, nominal models", estimator=est, models="nominal"))
    print(row("observer, nominal models, k_ob x1/3", models="nominal",
              object_stiffness_mN_per_um=K0 / 3, gaps_um=(40, 20, 30)))
    print(row("observer, nominal models, k_ob x3", models="nominal",
              object_stiffness_mN_per_um=K0 * 3, gaps_um=(30, 40, 20)))
    print(row("observer, nominal models, no gain calibration", models="nominal",
              calibrate=False))
    print(f"\n## Monte Carlo: {args.mc_runs} grasps, k_ob log-uniform in [1/3, 3] x nominal, "
          "fingers +-10 % (seed 0)\n")
    t = H.monte_carlo(args.mc_runs, seed=0)
    _mc_table(t)
    print("\n## The same Monte Carlo with every controller on the nominal model\n")
    _mc_table(H.monte_carlo(args.mc_runs, seed=0, models="nominal"))
    realistic(args.mc_runs)
    models(args.mc_runs, args.cal_runs)


CONDITIONS = (("continuous", {}), ("realistic", dict(condition="realistic")))
LIMIT_KEYS = ("force_estimate_valid", "sensor_clipped", "amplifier_saturated_pct",
              "false_contact")


def _fmt(v, fmt=".3g"):
    return "n/a" if v is None else format(v, fmt)


def _limits_row(name, m):
    t = m["targets"]
    flags = " ".join(f"{k.split('_')[0]}:{'-' if v is None else ('y' if v else 'n')}"
                     for k, v in t.items())
    err = max((x for x in m["force_error_pct"] if x is not None), default=None)
    return (f"| {name} | {_fmt(err)}"
            f" | {m['object_displacement_um']:.3g} | {m['false_contact']} | "
            f"{m['force_estimate_valid']} | {m['sensor_clipped']} | "
            f"{[round(x, 2) for x in m['amplifier_saturated_pct']]} | {flags} |")


def models(mc_runs, cal_runs, mc=True):
    """docs/hand.md sections 7-9: wrong models, limits, profiles, pushes, calibration."""
    import time
    fingers = H.default_fingers()
    print("\n## Wrong models: one finger's true d_p off its model (the issue's cases)\n")
    print("| case | max force error (%) | object (µm) | false contact | estimate valid | "
          "sensor clipped | amplifier saturated (%) | targets |\n"
          "|---|---:|---:|---|---|---|---|---|")
    for fac in (0.9, 1.2):
        true = list(fingers)
        true[0] = fingers[0]._replace(d_p=fingers[0].d_p * fac)
        for cal in (True, "fit"):
            for reg in ("finger", "grasp"):
                m = H.grasp(fingers=true, models=fingers, calibrate=cal,
                            force_regulation=reg).metrics
                print(_limits_row(f"finger 0 d_p x{fac}, calibrate={cal}, regulation {reg}", m))
    m = H.grasp(actuator_compliance_um_per_mN=1.3 * 1.1, assumed_compliance_um_per_mN=1.3).metrics
    print(_limits_row("true compliance 10 % above the assumed", m))
    print("\n## Limits on the realistic condition\n")
    try:
        H.grasp(condition="realistic", force_mN=20.0)
        print("20 mN, gaps 20/30/40: ran (not refused)")
    except pl.PiezoloopError as exc:
        print(f"20 mN, gaps 20/30/40: refused before the run: {exc}")
    print()
    print("| case | max force error (%) | object (µm) | false contact | estimate valid | "
          "sensor clipped | amplifier saturated (%) | targets |\n"
          "|---|---:|---:|---|---|---|---|---|")
    print(_limits_row("realistic, 20 mN, gaps 5/5/5", H.grasp(condition="realistic", force_mN=20.0,
                                                               gaps_um=(5, 5, 5)).metrics))
    print(_limits_row("realistic, 5 mN, k_ob x1/3, gaps 40/20/30 (true object softer than "
                      "k_hat: reach not refused)",
                      H.grasp(condition="realistic", object_stiffness_mN_per_um=K0 / 3,
                              gaps_um=(40, 20, 30)).metrics))
    print(_limits_row("realistic, 8 mN, k_ob x1/3, gaps 40/20/30 (the sensor clips)",
                      H.grasp(condition="realistic", object_stiffness_mN_per_um=K0 / 3,
                              gaps_um=(40, 20, 30), force_mN=8.0).metrics))
    print("\n## Force loop gain on the grasp's stiffness (3.3): k_ob x1/3, gaps 40/20/30\n")
    print(f"| condition | gain on | k_est (mN/µm, k_ob {K0 / 3:.4f}) | max force error (%) | "
          "max settling (s) |\n|---|---|---:|---:|---:|")
    for name, kw in CONDITIONS:
        for norm in (False, True):
            m = H.grasp(object_stiffness_mN_per_um=K0 / 3, gaps_um=(40, 20, 30),
                        normalise_force_gain=norm, **kw).metrics
            k = m["stiffness_estimate_mN_per_um"]
            print(f"| {name} | {'k_est (K1)' if norm else 'k_hat'} | "
                  f"{'-' if k is None else format(k, '.4f')} | {max(m['force_error_pct']):.3g} | "
                  f"{max(m['settling_time_s']):.3f} |")
    print("\n## Force profile: Steps 1 -> 10 mN over 0.5 s from t = 0.3 s\n")
    prof = pl.signals.Steps(times=(0.3,), levels=(10.0,), rise_time=0.5, initial=1.0)
    print("| condition | largest error against the profile, 0.35-1.5 s (%) | force_error_pct "
          "(hold window) | targets |\n|---|---:|---:|---|")
    for name, kw in CONDITIONS:
        r = H.grasp(force_mN=prof, **kw)
        sel = (r.t >= 0.35) & (r.t <= 1.5)
        err = 100 * np.abs(r.force[sel] - r.force_cmd[sel]) / r.force_cmd[sel]
        print(f"| {name} | {err.max():.3g} | {max(r.metrics['force_error_pct']):.3g} | "
              f"{r.metrics['all_targets_met']} |")
    print("\n## Push on the object: 2 mN along x for 0.2 s from 0.8 s\n")
    print("| condition | regulation | push edges (ms) | object, 0.75-1.3 s (µm) | squeeze force "
          "error (%) | largest finger force change (%) | required change (2/3) P.e_i (%) | "
          "worst finger against its share (%) | push target |\n"
          "|---|---|---:|---:|---:|---:|---:|---:|---|")
    for name, kw in CONDITIONS:
        for reg in ("finger", "grasp"):
            for edge in (1e-3, 5e-2):
                push = pl.signals.Steps(times=(0.8, 1.0), levels=(2.0, 0.0), rise_time=edge)
                r = H.grasp(push_mN=push, force_regulation=reg, **kw)
                sel = (r.t >= 0.75) & (r.t <= 1.3)
                disp = np.hypot(*r.object_xy[sel].T).max()
                sq = 100 * np.abs(r.force[sel].mean(1) - 5.0).max() / 5.0
                ind = 100 * np.abs(r.force[sel] - 5.0).max() / 5.0
                m = r.metrics
                print(f"| {name} | {reg} | {edge * 1e3:g} | {disp:.3g} | {sq:.3g} | {ind:.3g} | "
                      f"{m['push_required_change_pct']:.3g} | "
                      f"{max(m['push_force_error_pct']):.3g} | "
                      f"{m['targets']['push_force_within_5pct']} |")
    s_k = K0 / (1 + K0 * H.S_A_DEFAULT)
    print(f"\nGrip stiffness against translation with the tips held: 1.5 k_s = "
          f"{1.5 * s_k:.3f} mN/µm, so a 2 mN step moves the object {2 / (1.5 * s_k):.2f} µm "
          "before any loop acts.")
    if mc:
        models_mc(mc_runs, cal_runs)


def models_mc(mc_runs, cal_runs):
    """docs/hand.md 8.2 and 10: the Monte Carlo tables and the calibration."""
    import time
    fingers = H.default_fingers()
    for name, kw in CONDITIONS:
        print(f"\n## Monte Carlo ({name}): {mc_runs} grasps, every finger's d_p, A_bw, B_bw, "
              "G_bw, tau within +-20 % of its model (nominal set 1), true compliance within "
              "+-10 % of the assumed, k_ob log-uniform in [1/3, 3] x nominal (seed 0)\n")
        for label, opts in (("nominal models, gain calibration", dict(models="nominal")),
                            ("nominal models, deficit fit", dict(models="nominal",
                                                                  calibrate="fit")),
                            ("exact models, compliance +-10 % only", dict())):
            t0 = time.perf_counter()
            t = H.monte_carlo(mc_runs, seed=0, finger_spread=0.2, compliance_spread=0.1,
                              **opts, **kw)
            print(f"### {label} ({time.perf_counter() - t0:.0f} s)\n")
            _mc_table2(t)
        t0 = time.perf_counter()
        t = H.monte_carlo(cal_runs, seed=0, finger_spread=0.2, compliance_spread=0.1,
                          models="nominal", calibrated=True, **kw)
        print(f"### identified in place: hand.calibrate on each draw, {cal_runs} runs "
              f"({time.perf_counter() - t0:.0f} s)\n")
        _mc_table2(t)
    cal = H.calibrate(fingers)
    print(f"\nhand.calibrate (default fingers): experiment {cal.experiment_s:g} s on the hand, "
          f"computing {cal.wall_s:.1f} s; s_a_hat {cal.compliance_um_per_mN:.5f} µm/mN "
          f"(true {H.S_A_DEFAULT}); largest relative parameter error "
          f"{max(abs(a / b - 1) for m, f in zip(cal.models, fingers) for a, b in zip(m, f)):.2e}")


def push_sweep():
    """docs/hand.md 9: a 2 mN push for 0.2 s along x, its edges swept, force_regulation
    "grasp" with the default centring rate (200 1/s)."""
    print("\n## A 2 mN push for 0.2 s against its rise time (regulation grasp)\n")
    print("| condition | push edges (ms) | object (µm) | squeeze force error (%) | "
          "worst finger against its share (%) | push target |\n|---|---:|---:|---:|---:|---|")
    for name, kw in CONDITIONS:
        for rise in (1e-3, 5e-3, 10e-3, 20e-3, 30e-3, 40e-3, 50e-3):
            P = pl.signals.Steps(times=(0.8, 1.0), levels=(2.0, 0.0), rise_time=rise)
            m = H.grasp(push_mN=P, force_regulation="grasp", **kw).metrics
            print(f"| {name} | {1e3 * rise:.0f} | {m['object_displacement_um']:.3g} | "
                  f"{m['squeeze_force_error_pct']:.3g} | {max(m['push_force_error_pct']):.3g} | "
                  f"{m['targets']['push_force_within_5pct'] and m['targets']['object_within_1um']} |",
                  flush=True)


def bound_mc(mc_runs, realistic_only=False):
    """docs/hand.md 8.3: what the readings alone prove about the force, and the detector,
    on the issue's Monte Carlo (+-20 % models, +-10 % compliance); ``realistic_only``:
    the realistic condition's rows alone (its stage family: held levels, creep, modes)."""
    import time
    print(f"\n## The force interval from the readings alone (8.3): {mc_runs} grasps, seed 0, "
          "every finger +-20 % off its model, compliance +-10 %\n")
    print("| condition, models | false contacts | max delay (ms) | max free z (D2) | "
          "max free excess (E2) | max free CUSUM (E3) | max force error (%) | "
          "true force inside the interval | max bound (%) | median / max half-width (%) | "
          "median / max half-width, compliance known (%) | wall (s) |\n"
          "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    notes = []
    for name, opts in (("continuous, nominal, gain calibration", dict(models="nominal")),
                       ("continuous, nominal, deficit fit", dict(models="nominal",
                                                                 calibrate="fit")),
                       ("continuous, exact models", dict()),
                       ("realistic, nominal, gain calibration",
                        dict(models="nominal", condition="realistic")),
                       ("realistic, exact models", dict(condition="realistic"))):
        if realistic_only and "condition" not in opts:
            continue
        t0 = time.perf_counter()
        t = H.monte_carlo(mc_runs, seed=0, finger_spread=0.2, compliance_spread=0.1,
                          interval=True, **opts)
        wall = time.perf_counter() - t0
        cols = (f"{int(t['force_inside_interval'].sum())} / {t.size} | "
                f"{np.max(t['force_bound_pct']):.3g} | "
                f"{np.median(t['force_half_width_pct']):.3g} / "
                f"{np.max(t['force_half_width_pct']):.3g} | "
                f"{np.median(t['force_model_half_width_pct']):.3g} / "
                f"{np.max(t['force_model_half_width_pct']):.3g}")
        print(f"| {name} | {int(t['false_contact'].sum())} / {t.size} | "
              f"{1e3 * np.nanmax(t['max_detection_delay_s']):.2g} | "
              f"{np.max(t['max_free_statistic']):.3g} | {np.max(t['max_free_excess']):.3g} | "
              f"{np.max(t['max_free_cusum']):.3g} | {np.nanmax(t['max_force_error_pct']):.3g} | "
              f"{cols} | {wall:.0f} |", flush=True)
        clipped = ~t["all_estimates_valid"]
        if clipped.any():
            # a clipped reading bounds the force from above only (8.3): its run's interval
            # says so; the others, apart
            ok = ~clipped
            notes.append(f"{name}: {int(clipped.sum())} / {t.size} runs with a clipped "
                         f"reading (largest half-width "
                         f"{np.max(t['force_half_width_pct'][clipped]):.3g} %); "
                         f"the other {int(ok.sum())}: true force inside "
                         f"{int(t['force_inside_interval'][ok].sum())} / {int(ok.sum())}, "
                         f"max bound {np.max(t['force_bound_pct'][ok]):.3g} %, median / max "
                         f"half-width {np.median(t['force_half_width_pct'][ok]):.3g} / "
                         f"{np.max(t['force_half_width_pct'][ok]):.3g} %, compliance known "
                         f"{np.median(t['force_model_half_width_pct'][ok]):.3g} / "
                         f"{np.max(t['force_model_half_width_pct'][ok]):.3g} %")
    print()
    for line in notes:
        print(line)


def bound_terms():
    """docs/hand.md 8.3: the size of each term the realistic condition adds to the force
    interval's stage family, on the default realistic grasp with exact models and a
    noise-free, unquantised sensor (so the family at the true factors is the plant):
    the free elongation's largest miss over the approach and at the hold when a term
    is left out, in µm and over ``s_a F_d``."""
    import math
    sens = pl.Sensor(noise_um=0.0, bits=None, range_um=(-100.0, 100.0))
    r = H.grasp(condition="realistic", sensor=sens)
    s = r.settings
    fi = H.force_interval(r, model_spread=0.0, compliance_spread=0.0)
    ks = np.searchsorted(r.t, fi.t - 1e-12)
    budget = s["actuator_compliance_um_per_mN"] * s["force_mN"]
    variants = (("the whole family (held levels, creep, modes)", {}),
                ("creep left out", dict(creep=[])),
                ("modes left out (quasi-static)", dict(modes=[])),
                ("creep and modes left out", dict(creep=[], modes=[])))
    print("\n## The realistic stage family's terms (8.3): default grasp, exact models, "
          "noise-free unquantised sensor\n")
    print("| family | max miss over the approach (µm) | max miss at the hold (µm) | "
          "at the hold / s_a F_d (%) |\n|---|---:|---:|---:|")
    rows = [(name, H._DigitalStageFamily({**s, **change}).elongation)
            for name, change in variants]
    # the continuous certificate's family as it stands: levels linear between records,
    # no creep, no modes
    rows.append(("the continuous family (linear between samples, no creep, no modes)",
                 lambda u, md: H._lag_elongation(u, md, s["sample_time"])))
    for name, family in rows:
        app, hold = 0.0, 0.0
        for i in range(3):
            md = s["models"][i]
            share = md["B_bw"] / (md["B_bw"] + md["G_bw"])
            x = family(np.ascontiguousarray(r.u[:, i]), md)(np.ones(4), share, r.t.size)
            n = int(np.argmax(r.force[:, i] > 0.0))
            app = max(app, float(np.max(np.abs(x[:n] - r.y[:n, i]))))
            x_true = r.y[ks, i] + s["actuator_compliance_um_per_mN"] * r.force[ks, i]
            hold = max(hold, float(np.max(np.abs(x[ks] - x_true))))
        print(f"| {name} | {app:.3g} | {hold:.3g} | {100 * hold / budget:.3g} |")
    q = 200.0 / 2 ** 16
    noise = REALISTIC["sensor"].noise_um
    print(f"\nreading bound (B4'): 3 x {noise:g} + q/2 = {3 * noise + q / 2:.4g} µm "
          f"(q = {q:.4g} µm); fit weight (B3'): sqrt(noise^2 + q^2/12) = "
          f"{math.sqrt(noise ** 2 + q ** 2 / 12):.5g} µm (noise alone {noise:g})")


def _mc_table2(t):
    ratio = t["assumed_compliance_um_per_mN"] / t["compliance_um_per_mN"]
    print("| quantity | median | worst |\n|---|---:|---:|")
    for name in ("max_force_error_pct", "max_scaled_force_error_pct",
                 "max_grasp_force_error_pct", "max_settling_time_s",
                 "max_detection_delay_s", "max_free_statistic", "max_free_excess",
                 "max_free_cusum", "object_displacement_um"):
        v = t[name]
        print(f"| {name} | {np.nanmedian(v):.4g} | {np.nanmax(v):.4g} |")
    bound = 100 * (np.abs(ratio - 1) + 0.02 * ratio)
    print(f"| 100 abs(rho - 1), rho = s_a_hat / s_a (%) | "
          f"{np.median(100 * np.abs(ratio - 1)):.4g} | {np.max(100 * np.abs(ratio - 1)):.4g} |")
    print(f"| bound 100 (abs(rho - 1) + 0.02 rho) (%) | {np.median(bound):.4g} | "
          f"{np.max(bound):.4g} |")
    within = t["max_force_error_pct"] <= bound
    print(f"| runs within their bound | {int(within.sum())} / {t.size} | |")
    print(f"| runs with a false contact | {int(t['false_contact'].sum())} / {t.size} | |")
    n_valid = int(t["all_estimates_valid"].sum())
    print(f"| runs with every estimate valid | {n_valid} / {t.size} | |")
    n_cons = int(t["all_models_consistent"].sum())
    print(f"| runs with every model consistent with its approach | {n_cons} / {t.size} | |")
    print(f"| runs meeting all targets | {int(t['all_targets_met'].sum())} / {t.size} | |")
    print()


def realistic(mc_runs):
    """docs/hand.md section 6: the grasp on piezoloop.digital.REALISTIC."""
    R = dict(condition="realistic")
    print("\n## Realistic digital condition (piezoloop.digital.REALISTIC), default gains "
          "DIGITAL_GAINS\n")
    print(HEADER)
    print(row("realistic, k_ob x1, gaps 20/30/40", **R))
    print(row("realistic, k_ob x1/3, gaps 40/20/30", object_stiffness_mN_per_um=K0 / 3,
              gaps_um=(40, 20, 30), **R))
    print(row("realistic, k_ob x3, gaps 30/40/20", object_stiffness_mN_per_um=K0 * 3,
              gaps_um=(30, 40, 20), **R))
    print(row("realistic, noise seed 7", seed=7, **R))
    print(row("realistic, gaps 0/30/40 (one finger touching at rest)", gaps_um=(0, 30, 40), **R))
    print(row("realistic, sensor noise 20 nm RMS",
              sensor=pl.Sensor(noise_um=0.02, bits=16, range_um=(-100.0, 100.0)), **R))
    print(row("realistic, no modes, no creep (digital loop only)", modes=(), creep=(), **R))
    print(row("realistic, creep left out of the free-motion model", model_creep=False, **R))
    print(row("realistic, threshold 0.02 µm (the continuous floor)", threshold_um=0.02, **R))
    print(row("realistic, nominal models", models="nominal", **R))
    print(row("realistic, nominal models, k_ob x1/3", models="nominal",
              object_stiffness_mN_per_um=K0 / 3, gaps_um=(40, 20, 30), **R))
    print(row("realistic, object damping 1 mN s/µm", object_damping=1.0, **R))
    slow_i = DIGITAL_GAINS._replace(kappa_I=62500.0)
    for f, gaps in ((1.0, (20, 30, 40)), (1 / 3, (40, 20, 30)), (3.0, (30, 40, 20))):
        print(row(f"realistic, kappa_I 62,500, k_ob x{f:.3g}", gains=slow_i,
                  object_stiffness_mN_per_um=K0 * f, gaps_um=gaps, **R))
    print(row("realistic, kappa_I 62,500, object damping 1 mN s/µm", gains=slow_i,
              object_damping=1.0, **R))
    r = H.grasp(object_stiffness_mN_per_um=K0 / 3, gaps_um=(40, 20, 30), **R)
    print(f"\nk_ob x1/3, gaps 40/20/30: largest |u| {np.abs(r.u).max():.1f} V "
          f"(limit {REALISTIC['amplifier'].u_max:g} V), largest reading {r.y.max():.2f} µm "
          f"(ADC range {REALISTIC['sensor'].range_um[1]:g} µm)")
    print("\n### Force loop against the first mode (hand.force_loop)\n")
    print("| k_ob | force crossover (Hz) | phase margin (°) | gain margin | "
          "\\|L\\| at 1 kHz | position loop crossover (Hz) | position \\|L\\| at 1 kHz | "
          "position Ms |\n|---|---:|---:|---:|---:|---:|---:|---:|")
    for f in (1 / 3, 1.0, 3.0):
        a = H.force_loop(K0 * f)
        p = a.position
        print(f"| x{f:.3g} | {a.crossover_hz:.3g} | {a.phase_margin_deg:.1f} | "
              f"{a.gain_margin:.3g} | {a.gain_at_first_mode:.2g} | {p.crossover_hz:.3g} | "
              f"{p.mode_gains[1000.0]:.3f} | {p.peak_sensitivity:.3f} |")
    print(f"\n### Monte Carlo on the realistic condition: {mc_runs} grasps, k_ob log-uniform "
          "in [1/3, 3] x nominal, fingers +-10 %, a noise seed per run (seed 0)\n")
    _mc_table(H.monte_carlo(mc_runs, seed=0, **R))


def _mc_table(t):
    print("| quantity | median | worst |\n|---|---:|---:|")
    for name in ("max_force_error_pct", "max_peak_force_mN", "max_settling_time_s",
                 "max_detection_delay_s", "object_displacement_um"):
        v = t[name]
        print(f"| {name} | {np.nanmedian(v):.4g} | {np.nanmax(v):.4g} |")
    print(f"| runs meeting all targets | {int(t['all_targets_met'].sum())} / {t.size} | |")


if __name__ == "__main__":
    main()
