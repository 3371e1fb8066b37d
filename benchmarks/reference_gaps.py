"""How far the library's loops sit from the independent references of ``tests/reference.py``.

Plain script (issue 16). Prints, for the digital REALISTIC loop of every kind (set 1,
``pl.simulate(**digital.REALISTIC)``), the largest gap between the library's record and
the reference loop of ``tests/test_digital_reference.py`` (``y`` and ``y_meas`` µm,
``u_cmd`` and ``u`` V) over 0.2 s and over the study's 10 s, and the relative gap of the
study's metrics (t >= 2 s); for the hand, the gap to the same-step reference and to
solve_ivp over the approach and first contact, and the whole grasp (detection, force loop,
centring, release, the sampled variant) against the same-step reference
(``tests/test_hand_reference.py``); the hand's other modes (estimators, grasp regulation,
profiles, pushes: ``tests/test_hand_reference_modes.py``), the amplifier's bandwidth path
(``tests/test_amplifier_reference.py``) and the coded published law's 10 s run against the
library's own rounding twins (``tests/test_coded_published_reference.py``). Not a
speed figure: the seconds printed are the reference's cost.

Run: ``PYTHONPATH=src:tests python benchmarks/reference_gaps.py [--long]`` (``--long``: the
10 s runs too, about a minute).
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))

import piezoloop as pl  # noqa: E402
from piezoloop import digital  # noqa: E402

import test_baselines_reference as TB  # noqa: E402
import test_digital_reference as TD  # noqa: E402
import test_hand_reference as TH  # noqa: E402
from piezoloop import benchmark_suite as BS  # noqa: E402
from piezoloop.integrate import DORMAND_PRINCE as DP  # noqa: E402

import reference as R  # noqa: E402


def loop_gaps(kind, t_end):
    r = pl.simulate(set=1, controller=kind, t_end=t_end, **digital.REALISTIC)
    t0 = time.perf_counter()
    rows = TD.reference_loop(r.scenario, r.t.size)
    cost = time.perf_counter() - t0
    gaps = {name: float(np.max(np.abs(lib - rows[:, j])))
            for name, lib, j in (("y", r.y, 1), ("y_meas", r.y_meas, 2), ("u_cmd", r.u_cmd, 3),
                                 ("u", r.u, 4))}
    rel = None
    if t_end >= 3.0:
        mine = TD.reference_metrics(rows, TD.y_d_of(rows), 2.0)
        rel = max(abs(r.metrics[k] - v) / abs(v) for k, v in mine.items() if v)
    return gaps, rel, cost


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--long", action="store_true", help="the 10 s runs too")
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.2f}")
    horizons = (0.2, 10.0) if args.long else (0.2,)
    for t_end in horizons:
        for kind in TD.KINDS:
            g, rel, cost = loop_gaps(kind, t_end)
            print(f"{kind:15s} {t_end:5.1f} s  y {g['y']:.2e} µm  y_meas {g['y_meas']:.2e} µm  "
                  f"u_cmd {g['u_cmd']:.2e} V  u {g['u']:.2e} V"
                  + (f"  metrics rel {rel:.2e}" if rel is not None else "")
                  + f"  (reference {cost:.1f} s)")
    r = pl.simulate(set=1, controller="corrected", t_end=0.05, **digital.REALISTIC)
    rows = TD.reference_loop(r.scenario, r.t.size, method="ivp")
    print(f"corrected, stage by solve_ivp, 50 ms: y {np.max(np.abs(r.y - rows[:, 1])):.2e} µm  "
          f"u_cmd {np.max(np.abs(r.u_cmd - rows[:, 3])):.2e} V")
    cases = BS.references(quick=True)
    i = [c.name for c in cases].index("sine 10 Hz")
    for kind in ("feedforward-pi", "corrected", "corrected-notch"):
        row = BS.run_task((kind, i, "realistic", 1), quick=True)
        r = BS.run_one(kind, cases[i], "realistic", 1)
        rows, mine = TB.reference_row(r, cases[i])
        rel = max(abs(row[k] - v) / abs(v) for k, v in mine.items() if v)
        print(f"quick row sine 10 Hz {kind:15s} y {np.max(np.abs(r.y - rows[:, 1])):.2e} µm  "
              f"u_cmd {np.max(np.abs(r.u_cmd - rows[:, 3])):.2e} V  row metrics rel {rel:.2e}")
    r = pl.hand.grasp(t_end=0.05)
    a, dt = TH._args(r), r.settings["dt"]
    k_det = TH._first_detection_step(r)
    noise = (np.random.default_rng(r.settings["seed"]).standard_normal((r.t.size, 3))
             * r.settings["noise_um"])
    z, ys, Fs = np.zeros(29), [], []
    for k in range(k_det + 1):
        _, yk, Fk = R.hand_approach_rhs(k * dt, z, *a, noise[k])
        ys.append(yk)
        Fs.append(Fk)
        z = R.explicit_rk_step(lambda t, zz: R.hand_approach_rhs(t, zz, *a, noise[k])[0],
                               k * dt, z, dt, DP.a, DP.b, DP.c)
    print(f"hand vs the same-step reference, to {k_det * dt * 1e3:.1f} ms: "
          f"y {np.max(np.abs(r.y[:k_det + 1] - ys)):.2e} µm, "
          f"force {np.max(np.abs(r.force[:k_det + 1] - Fs)):.2e} mN")
    for dt in (1e-4, 5e-5):
        free, c_um, c_mN = TH._gap_to_fine(dt)
        print(f"hand vs solve_ivp, dt {dt:g} s: free motion {free:.2e} µm, from the contact "
              f"{c_um:.2e} µm, {c_mN:.2e} mN")

    hand_grasp_gaps(args.long)
    if args.long:
        hand_fine_step_gap()
    hand_modes_gaps(args.long)
    amplifier_gaps()
    coded_published_twins()


HAND_CASES = (
    ("default, release at 0.4 s", dict(t_end=0.55, release_s=0.4)),
    ("k_ob x1/3, gaps 40/20/30", dict(object_stiffness_mN_per_um=1 / 3.738 / 3,
                                      gaps_um=(40, 20, 30), t_end=0.3)),
    ("gaps 0/30/40 (envelope detection)", dict(gaps_um=(0, 30, 40), t_end=0.1)),
    ("sampled, delay 1, 16-bit ADC", dict(sampled=True, delay_samples=1,
                                          adc_step_um=100 / 2 ** 16, t_end=0.5)),
)
HAND_LONG = (
    ("default grasp", dict()),
    ("sampled, delay 1, no ADC", dict(sampled=True, delay_samples=1)),
    ("sampled, delay 1, 16-bit ADC", dict(sampled=True, delay_samples=1,
                                          adc_step_um=100 / 2 ** 16)),
)

HAND_DIGITAL = (
    ("realistic digital (section 6)", dict()),
    ("realistic digital, k_ob x1/3, gaps 40/20/30", dict(
        object_stiffness_mN_per_um=1 / 3.738 / 3, gaps_um=(40, 20, 30))),
    ("realistic digital, gaps 0/30/40", dict(gaps_um=(0, 30, 40))),
)


def hand_grasp_gaps(long):
    """The whole grasp against ``reference.HandGraspReference`` (tests/test_hand_reference.py):
    the largest gap of each trajectory, whether every decision fell on the same sample, the
    metrics' largest relative gap (where the hold window exists)."""
    cases = ([(n, kw, TH.grasp_against_reference) for n, kw in HAND_CASES
              + (HAND_LONG if long else ())]
             + [(n, kw, TH.digital_against_reference) for n, kw in HAND_DIGITAL])
    for name, kw, against in cases:
        t0 = time.perf_counter()
        r, rec, ref = against(**kw)
        cost = time.perf_counter() - t0
        gaps = {k: np.abs(getattr(r, k) - rec[k]).max(axis=1) for k in TH.TRAJECTORIES}
        flip = np.nonzero(np.abs(r.y - rec["y"]).max(axis=1) > 1e-9)[0]
        upto = r.t.size if not flip.size else flip[0]
        same = (np.array_equal(r.mode, rec["mode"])
                and r.metrics["contact_detected_s"] == [d["t_det"] for d in ref.d])
        line = "  ".join(f"{k} {g[:upto].max():.1e}" for k, g in gaps.items())
        rel = ""
        s = r.settings
        if None not in (r.metrics["force_error_pct"] or [None]) and not flip.size:
            mine = R.grasp_metrics_reference(rec["t"], rec["force"], rec["object_xy"],
                                             [d["t_det"] for d in ref.d], ref.t_all,
                                             s["force_mN"], s["ramp_s"], s["release_s"],
                                             s["settle_window_s"])
            worst = 0.0
            for k, v in mine.items():
                a, b = np.ravel(r.metrics[k]).astype(float), np.ravel(v).astype(float)
                worst = max(worst, float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300))))
            rel = f"  metrics rel {worst:.1e}"
        where = (f"to {r.t[-1]:.2f} s" if not flip.size
                 else f"to the first code flip at {r.t[flip[0]]:.4f} s")
        print(f"hand grasp {name:36s} {where}: {line}; decisions "
              f"{'same samples' if same else 'DIFFER'}{rel}  (both {cost:.1f} s)")



def hand_fine_step_gap():
    """The library's step error over the grasp: against the reference with 4 Dormand-Prince
    steps per step (the decisions per step), the default grasp released at 0.4 s."""
    r = pl.hand.grasp(t_end=0.55, release_s=0.4)
    s = r.settings
    noise = np.random.default_rng(s["seed"]).standard_normal((r.t.size, 3)) * s["noise_um"]
    for n in (2, 4):
        ref = R.HandGraspReference(s, pl.Gains())
        rec = ref.run(noise, r.t.size - 1, (DP.a, DP.b, DP.c), substeps=n)
        same = (np.array_equal(r.mode, rec["mode"])
                and r.metrics["contact_detected_s"] == [d["t_det"] for d in ref.d])
        gy = np.abs(r.y - rec["y"]).max(axis=1)
        free = r.t < min(r.metrics["contact_time_s"])
        at = {T: gy[r.t <= T + 1e-12].max() for T in (0.0436, 0.1, 0.2, 0.55)}
        print(f"hand grasp vs the reference at dt/{n}, to 0.55 s: decisions "
              f"{'same samples' if same else 'DIFFER'}; free motion {gy[free].max():.1e} µm; "
              + ", ".join(f"to {T:g} s {g:.1e} µm" for T, g in at.items())
              + f"; force {np.abs(r.force - rec['force']).max():.1e} mN, "
              f"object {np.abs(r.object_xy - rec['object_xy']).max():.1e} µm")


if __name__ == "__main__":
    main()


def hand_modes_gaps(long):
    """The hand's other modes (``tests/test_hand_reference_modes.py``) against
    ``reference.HandModesReference`` on the same step; with ``long`` also every mode at once
    against the reference at dt/2 and dt/4 (the library's step error)."""
    import math
    import test_hand_reference_modes as TM
    from piezoloop.signals import Steps
    prof = (0.24,), (8.0,), 0.05, 5.0
    prof_ramp = (0.12,), (8.0,), 0.15, 5.0
    push = (0.24, 0.30), (2.0, 0.0), 0.02
    cases = [
        ("estimator stiffness", dict(estimator="stiffness")),
        ("estimator both", dict(estimator="both")),
        ("stiffness, k known, k_ob x1/3", dict(estimator="stiffness",
                                              object_stiffness_mN_per_um=1 / 3.738 / 3,
                                              assumed_stiffness_mN_per_um=1 / 3.738 / 3,
                                              gaps_um=(40, 20, 30))),
        ("grasp regulation, 2 mN push 20 ms edges", dict(
            force_regulation="grasp", push_mN=pl.signals.Steps(push[0], push[1], push[2]),
            push_direction_deg=30.0, push_dir_deg=30.0,
            push=lambda t: R.quintic_steps(*push)(t)[0])),
        ("2 mN 1 ms step push along -90 deg, finger", dict(
            push_mN=2.0, push_start_s=0.25, push_duration_s=0.04, push_direction_deg=-90.0,
            push_dir_deg=-90.0,
            push=lambda t: R.quintic_steps((0.25, 0.29), (2.0, 0.0), 1e-3)(t)[0])),
        ("profile 5 -> 8 mN across the ramp's end", dict(force_mN=Steps(*prof_ramp),
                                                        profile=R.quintic_steps(*prof_ramp))),
    ]
    for name, kw in cases:
        t0 = time.perf_counter()
        r, rec, ref = TM.modes_against_reference(**kw, **TM.SHORT)
        cost = time.perf_counter() - t0
        same = (np.array_equal(r.mode, rec["mode"])
                and r.metrics["contact_detected_s"] == [d["t_det"] for d in ref.d])
        line = ", ".join(f"{k} {np.abs(getattr(r, k) - rec[k]).max():.1e}"
                         for k in TM.TRAJECTORIES)
        print(f"hand mode {name:40s} 0.48 s: {line}; decisions "
              f"{'same samples' if same else 'DIFFER'}  (both {cost:.1f} s)")
    for name, kw in TM.DIGITAL_CASES.items():
        r, rec, ref = TM.digital_modes_against_reference(**kw, **TM.SHORT)
        same = (np.array_equal(r.mode, rec["mode"])
                and r.metrics["contact_detected_s"] == [d["t_det"] for d in ref.d])
        line = ", ".join(f"{k} {np.abs(getattr(r, k) - rec[k]).max():.1e}"
                         for k in TM.TRAJECTORIES)
        print(f"hand mode realistic digital {name:26s} 0.48 s: {line}; decisions "
              f"{'same samples' if same else 'DIFFER'}")
    if not long:
        return
    kw = dict(estimator="both", force_regulation="grasp", force_mN=Steps(*prof),
              push_mN=pl.signals.Steps(*push), profile=R.quintic_steps(*prof),
              push=lambda t: R.quintic_steps(*push)(t)[0], **TM.SHORT)
    ys = {}
    for n in (2, 4):
        r, rec, ref = TM.modes_against_reference(substeps=n, **kw)
        ys[n] = rec["y"]
        free = r.t < min(r.metrics["contact_time_s"])
        print(f"hand, every mode, vs the reference at dt/{n}: free motion "
              f"{np.abs(r.y - rec['y'])[free].max():.1e} µm, y {np.abs(r.y - rec['y']).max():.1e}"
              f" µm, force {np.abs(r.force - rec['force']).max():.1e} mN, object "
              f"{np.abs(r.object_xy - rec['object_xy']).max():.1e} µm")
    x = np.abs(ys[2] - ys[4]).max() / np.abs(r.y - ys[4]).max()
    print(f"  dt/2 against dt/4: {x:.3f} of the library's gap, order p = "
          f"{-math.log2(x / (1 - x)):.2f}")


def amplifier_gaps():
    """The amplifier's bandwidth (``tests/test_amplifier_reference.py``): SampledPlant and the
    closed loop at 10/20/40 substeps against ``reference.LaggedStageReference``."""
    import test_amplifier_reference as TA
    cmds = TA._commands()
    ic = pl.InitialConditions()
    for name, amp, modes, creep in (
            ("2 kHz, 10 V/ms, 16-bit DAC, modes, creep", TA.AMP, TA.MODES, TA.CREEP),
            ("2 kHz, no slew limit, no DAC", pl.Amplifier(u_min=-150.0, u_max=150.0,
                                                          bandwidth_hz=2000.0), (), ())):
        ref = TA._reference_open_loop(amp, modes, creep, cmds, ic)
        lib = {n: TA._library_open_loop(amp, modes, creep, cmds, n) for n in (10, 20, 40)}
        g = {n: np.abs(lib[n][:, 1] - ref[:, 1]).max() for n in lib}
        rich = (4.0 * lib[40][:, 1] - lib[20][:, 1]) / 3.0
        print(f"amplifier {name}: SampledPlant y gap at 10/20/40 substeps "
              f"{g[10]:.2e} / {g[20]:.2e} / {g[40]:.2e} µm (ratios {g[10] / g[20]:.3f}, "
              f"{g[20] / g[40]:.3f}); Richardson 20/40 {np.abs(rich - ref[:, 1]).max():.1e} µm")
    for name, amp, dist, modes, creep in (
            ("staircase, delta_x 500 µm/s at 500 Hz + delta_h 200 µm/s at 300 Hz",
             TA.STAIRCASE, TA.FAST, (), ()),
            ("2 kHz amplifier + delta_h 200 µm/s at 300 Hz, modes, creep",
             TA.AMP, TA.DELTA_H, TA.MODES, TA.CREEP)):
        g = TA._substep_gaps(amp, dist, modes, creep)
        print(f"disturbance {name}: y gap at 10/20/40 substeps {g[None]:.2e} / {g[20]:.2e} / "
              f"{g[40]:.2e} µm (ratios {g[None] / g[20]:.3f}, {g[20] / g[40]:.3f})")
    kw = dict(digital.REALISTIC)
    kw["amplifier"] = pl.Amplifier(u_min=-150.0, u_max=150.0, slew_V_per_ms=10.0,
                                   bandwidth_hz=2000.0)
    kw["sensor"] = pl.Sensor(noise_um=0.01, seed=0)
    for n in (10, 20, 40):
        r = pl.simulate(set=1, controller="corrected", t_end=0.03, substeps=n, **kw)
        rows = TA._reference_loop(r.scenario, r.t.size)
        print(f"amplifier closed loop, no converters, {n} substeps, 30 ms: y "
              f"{np.abs(r.y - rows[:, 1]).max():.2e} µm, u {np.abs(r.u - rows[:, 4]).max():.2e} V")
    kw = dict(digital.REALISTIC)
    kw["amplifier"] = pl.Amplifier(u_min=-150.0, u_max=150.0, slew_V_per_ms=10.0, bits=16,
                                   bandwidth_hz=2000.0)
    r = pl.simulate(set=1, controller="corrected", t_end=0.03, **kw)
    rows = TA._reference_loop(r.scenario, r.t.size)
    print(f"amplifier closed loop, realistic converters, 10 substeps, 30 ms: y "
          f"{np.abs(r.y - rows[:, 1]).max():.2e} µm, y_meas "
          f"{np.abs(r.y_meas - rows[:, 2]).max():.1e} µm, u {np.abs(r.u - rows[:, 4]).max():.1e} V")


def coded_published_twins():
    """published-as-coded over 10 s: the reference against the library's rounding twins
    (``tests/test_coded_published_reference.py``)."""
    import test_coded_published_reference as TC
    kw = dict(digital.REALISTIC)
    lib = pl.simulate(set=1, controller="published-as-coded", t_end=10.0, **kw)
    ic = lib.scenario.initial
    twins = [pl.simulate(set=1, controller="published-as-coded", t_end=10.0,
                         initial=ic._replace(h_hat=ic.h_hat + d), **kw) for d in TC.NUDGES]
    rows = TD.reference_loop(lib.scenario, lib.t.size)
    mine = TD.reference_metrics(rows, TD.y_d_of(rows), 2.0)
    part = [TC._first_parting(lib.y, tw.y) for tw in twins]
    spread = [np.abs(lib.y - tw.y).max() for tw in twins]
    print(f"published-as-coded 10 s: reference parts at sample "
          f"{TC._first_parting(lib.y, rows[:, 1])} (twins {min(part)}-{max(part)}), y gap "
          f"{np.abs(lib.y - rows[:, 1]).max():.4f} µm (twins {min(spread):.4f}-{max(spread):.4f})")
    for key in TC.METRICS:
        ens = np.array([lib.metrics[key]] + [tw.metrics[key] for tw in twins])
        print(f"  {key:18s} reference {mine[key]:.6g}, library {lib.metrics[key]:.6g} (rel "
              f"{abs(mine[key] / lib.metrics[key] - 1):.1e}), twins {ens.mean():.6g} +- "
              f"{ens.std(ddof=1):.2g}: {(mine[key] - ens.mean()) / ens.std(ddof=1):+.2f} sigma")
