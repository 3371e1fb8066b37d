"""Benchmark of ``piezoloop.identify`` (issue 4): wall time per identification.

Plain script; prints each figure and its ratio to a baseline measured in the
same run. The baseline of one cost evaluation is the same simulation of
eq. (1) over the whole record by :func:`scipy.integrate.solve_ivp` (RK45,
rtol 1e-8, atol 1e-10 µm) with a Python right-hand side; the identification
figures are set against the issue's budget of 10 s and against the time the
same number of evaluations would take on the baseline.

Run: ``.venv/bin/python benchmarks/identify.py`` (add ``--quick`` for one set;
``--stage`` for the whole-stage figures of issue 19 only; ``--auto`` for the class
table of ``hysteresis="auto"``; ``--instrument`` for the trace of the gap between
``excite --stage --instrument simulated`` and ``identify``, one suspect at a time;
``--speed`` for the fits against their former settings in the same run).

``--speed``: the baseline is the same fit as it ran before this change, in the same
process and interleaved with the current one: OpenBLAS on its default threads
(``identify.__wrapped__``, without ``one_blas_thread``), the global stage on 10 000
samples with DE ``tol=1e-3``, the stage's joint fit with ``tr_solver="exact"``.

The stage figures (issue 19): a record of the independent simulator of
``tests/stage_sim.py`` (Table I set 1, modes (1000 Hz, 0.02) and (3000 Hz, 0.04),
creep (0.03, 2 s), 10 nm noise, 16-bit ADC and DAC, 20 kHz, 22.2 s); one cost
evaluation on the compiled passes against the same linear block by
``scipy.signal.lsim`` (baseline, same run), and ``identify(..., modes=2, creep=1)``
on three noise seeds against the issue's 10 s budget, with each parameter's
relative error.
"""

import math
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

from piezoloop import TABLE_I
from piezoloop.excite import excitation, simulate_response
from piezoloop.identification import SUBSTEPS, _Projection, identify, simulate_model

BUDGET_S = 10.0
NOISE_UM = 0.01


def best_of(f, repeat):
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def solve_ivp_response(t, u, p):
    """eq. (1) with u linear between samples, integrated by solve_ivp (baseline)."""
    dt = t[1] - t[0]
    u_dot = np.diff(u) / dt
    n = t.size - 1

    def rhs(s, z):
        k = min(int(s / dt), n - 1)
        ud = u_dot[k]
        uu = u[k] + ud * (s - t[k])
        x, h = z
        h_dot = p.A_bw * ud - p.B_bw * abs(ud) * h - p.G_bw * ud * abs(h)
        return (-x + p.d_p * uu - h) / p.tau, h_dot

    sol = solve_ivp(rhs, (t[0], t[-1]), [0.0, 0.0], t_eval=t, rtol=1e-8, atol=1e-10,
                    max_step=dt)
    return sol.y[0]


def numpy_projection(t, u, y, z):
    """The projection cost as it was before the compiled passes (baseline): g on the RK4
    plant kernel (1 substep), the lag by ``lfilter``, the solve by NumPy."""
    from scipy.signal import lfilter

    from piezoloop import _kernels as K

    dt = t[1] - t[0]
    x, g = np.empty_like(t), np.empty_like(t)
    K.plant_response(t, u, K.bouc_wen_record(0.0, 1.0, z[0], z[1], 1.0), 0.0, 0.0, 1, x, g)
    r = dt / math.exp(z[2])
    a = math.exp(-r)
    b0, b1 = 1.0 - (1.0 - a) / r, (1.0 - a) / r - a
    X = np.zeros((t.size, 4), order="F")
    X[:, 0] = lfilter((b0, b1), (1.0, -a), u)
    X[:, 1] = -lfilter((b0, b1), (1.0, -a), g)
    n_free = min(t.size, int(700.0 / r) + 1)
    X[:n_free, 2] = np.exp(-r * np.arange(n_free))
    X[:, 3] = 1.0
    norms = np.sqrt(np.einsum("ij,ij->j", X, X))
    Xs = X / norms
    c = np.linalg.solve(Xs.T @ Xs, Xs.T @ y)
    res = y - Xs @ c
    return float(res @ res)


def stage_figures(quick):
    """Issue 19: the whole stage from one record."""
    from pathlib import Path

    from scipy.signal import lsim

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from stage_sim import quantize, stage_response

    from piezoloop.excite import stage_excitation
    from piezoloop.stage_identification import linear_block, stage_output

    p = TABLE_I[1]
    modes, creep = ((1000.0, 0.02), (3000.0, 0.04)), ((0.03, 2.0),)
    t, u, _ = stage_excitation(rate=20_000.0)
    u = quantize(u, 16, -150.0, 150.0)
    y_clean = stage_response(t, u, hysteresis=("bouc-wen",) + tuple(p[:4]), tau=p.tau,
                             modes=modes, creep=creep, adc_bits=None)
    print(f"stage record: {t.size} samples, {t[-1]:g} s at 20 kHz")
    stage_output(t, u, p, p.tau, modes, creep)
    t_eval = best_of(lambda: stage_output(t, u, p, p.tau, modes, creep), 5)
    A, B, C = linear_block(p.tau, modes, creep)
    v = np.ascontiguousarray(u * p.d_p)
    t0 = time.perf_counter()
    lsim((A, B, C, np.zeros((1, 1))), v, t, interp=True)
    t_lsim = time.perf_counter() - t0
    print(f"stage cost evaluation, compiled (hysteresis + FOH block): {1e3 * t_eval:8.2f} ms "
          f"(ratio to lsim's linear block alone {t_eval / t_lsim:.3f})")
    print(f"scipy.signal.lsim of the linear block (baseline):        {1e3 * t_lsim:8.2f} ms "
          "(ratio 1)")
    truth = dict(p._asdict(), mode_1_f_hz=1000.0, mode_1_zeta=0.02, mode_2_f_hz=3000.0,
                 mode_2_zeta=0.04, creep_1_gain=0.03, creep_1_time_constant_s=2.0)
    for seed in ((1,) if quick else (1, 2, 3)):
        y = quantize(y_clean + np.random.default_rng(seed).normal(0.0, NOISE_UM, t.size), 16,
                     -100.0, 100.0)
        t0 = time.perf_counter()
        r = identify(t, u, y, modes=2, creep=1)
        wall = time.perf_counter() - t0
        fitted = dict(r.params._asdict(), creep_1_gain=r.creep[0].gain,
                      creep_1_time_constant_s=r.creep[0].time_constant_s)
        for j, m in enumerate(r.modes):
            fitted[f"mode_{j + 1}_f_hz"], fitted[f"mode_{j + 1}_zeta"] = m.f_hz, m.zeta
        errs = "; ".join(f"{k} {100 * (fitted[k] / v - 1):+.3f} %" for k, v in truth.items())
        print(f"identify stage seed {seed}: {wall:6.2f} s wall (ratio to the {BUDGET_S:g} s "
              f"budget {wall / BUDGET_S:.2f}; start {r.stats['hysteresis_start_s']:.2f} s, "
              f"joint {r.stats['joint_s']:.2f} s / {r.stats['joint_nfev']} evals); "
              f"RMSE fit {r.metrics['rmse_um']:.5f} held-out "
              f"{r.validation_metrics['rmse_um']:.5f} µm")
        print(f"  errors: {errs}")
    # the same record with a generalized Bouc-Wen hysteresis (tests' GBW set)
    from piezoloop.models import GeneralizedBoucWen
    g = GeneralizedBoucWen(d_p=1.0773, A_bw=0.40648, B_bw=0.01, G_bw=0.006, beta_2=0.0015,
                           beta_3=-0.001, beta_4=-0.0005, beta_5=0.0005, beta_6=0.0003,
                           tau=1e-3)
    y_g = stage_response(t, u, hysteresis=("generalized-bouc-wen",) + tuple(g[:9]),
                         tau=g.tau, modes=modes, creep=creep, adc_bits=None)
    for seed in ((1,) if quick else (1, 2, 3)):
        y = quantize(y_g + np.random.default_rng(seed).normal(0.0, NOISE_UM, t.size), 16,
                     -100.0, 100.0)
        t0 = time.perf_counter()
        r = identify(t, u, y, modes=2, creep=1, hysteresis="generalized-bouc-wen")
        wall = time.perf_counter() - t0
        errs = "; ".join(f"{k} {100 * (getattr(r.params, k) / getattr(g, k) - 1):+.3f} % "
                         f"({abs(getattr(r.params, k) - getattr(g, k)) / r.standard_errors[k]:.1f}"
                         " se)" for k in g._fields if k != "n_bw")
        print(f"identify generalized stage seed {seed}: {wall:6.2f} s wall (ratio to the "
              f"{BUDGET_S:g} s budget {wall / BUDGET_S:.2f}; joint {r.stats['joint_s']:.2f} s / "
              f"{r.stats['joint_nfev']} evals); held-out RMSE "
              f"{r.validation_metrics['rmse_um']:.5f} µm")
        print(f"  errors: {errs}")
        print(f"  modes {[(round(m.f_hz, 3), round(m.zeta, 5)) for m in r.modes]}, creep "
              f"{[(round(c.gain, 6), round(c.time_constant_s, 5)) for c in r.creep]}")


def auto_table():
    """The class table of ``hysteresis="auto"`` on the records of
    ``tests/test_stage_identification.py::test_auto_recognises_the_class``."""
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from stage_sim import quantize, stage_response

    from piezoloop.excite import stage_excitation

    t, u, _ = stage_excitation(rate=10_000.0, hysteresis_s=8.0, mode_s=0.0, creep_s=0.0)
    u = quantize(u, 16, -150.0, 150.0)
    stages = {
        "bouc-wen": ("bouc-wen",) + tuple(TABLE_I[1][:4]),
        "generalized-bouc-wen": ("generalized-bouc-wen", 1.0773, 0.40648, 0.01, 0.006, 0.0015,
                                 -0.001, -0.0005, 0.0005, 0.0003),
        "prandtl-ishlinskii": ("prandtl-ishlinskii", (0.0, 13.0, 37.0, 71.0),
                               (0.75, 0.25, 0.2, 0.15)),
    }
    print("| true stage | class fitted | parameters | fit RMSE µm | held-out RMSE µm | "
          "held-out R^2 | chosen |")
    for name, hyst in stages.items():
        y = stage_response(t, u, hysteresis=hyst, tau=1e-3, adc_bits=None)
        y = y + np.random.default_rng(5).normal(0.0, NOISE_UM, y.size)
        t0 = time.perf_counter()
        r = identify(t, u, y, hysteresis="auto")
        wall = time.perf_counter() - t0
        best = min(c["validation_rmse_um"] for c in r.candidates)
        for c in r.candidates:
            held = c["validation_rmse_um"]
            chosen = "yes" if c["hysteresis"] == r.hysteresis else ""
            print(f"| {name} | {c['hysteresis']} | {c['parameters']} | {c['fit_rmse_um']:.7g} | "
                  f"{held:.7g} (ratio to the best {held / best:.5f}) | "
                  f"{c['validation_r2']:.8g} | {chosen} |")
        print(f"  auto on the {name} stage: {wall:.2f} s wall")


def instrument_trace():
    """``excite --stage --instrument simulated`` (20 kHz) -> ``identify(modes=2, creep=1)``,
    each suspect of the gap apart: the input the record holds (commanded or applied by the
    slew-limited amplifier), how the fit takes it between samples (``hold``), the
    amplifier's slew limit, the creep. Truth: set 1, modes (1000, 0.02), (3000, 0.02),
    creep (0.03, 10 s) (``digital.REALISTIC``)."""
    import warnings

    from piezoloop import digital
    from piezoloop.excite import stage_excitation
    from piezoloop.instruments import SimulatedInstrument

    R = digital.REALISTIC
    p = TABLE_I[1]
    t, u_plain, _ = stage_excitation(rate=20_000.0)
    u_slew = stage_excitation(rate=20_000.0, slew_V_per_ms=10.0)[1]
    dt = t[1] - t[0]
    no_slew = digital.Amplifier(u_min=-150.0, u_max=150.0, bits=16)
    cases = [("slew 10 V/ms, creep", None, None, "commanded", "linear"),
             ("slew 10 V/ms, creep", None, None, "applied", "linear"),
             ("slew 10 V/ms, creep", None, None, "commanded", "zoh"),
             ("no slew limit, creep", no_slew, None, "commanded", "linear"),
             ("no slew limit, no creep", no_slew, (), "commanded", "linear"),
             ("no slew limit, creep", no_slew, None, "commanded", "zoh"),
             ("slew 10 V/ms, creep", None, None, "applied", "zoh"),
             ("slew 10 V/ms, creep, experiment --slew-V-per-ms 10", None, None, "commanded",
              "zoh"),
             ("slew 10 V/ms, creep, experiment --slew-V-per-ms 10", None, None, "commanded",
              "linear")]
    print("| instrument | u in the record | hold | tau ms | G_bw | f_1 Hz | zeta_1 | f_2 Hz | "
          "zeta_2 | creep (g, T s) | fit RMSE µm | wall s |")
    played = {}
    for label, amp, creep, which, hold in cases:
        key = (label, which)
        u = u_slew if "experiment" in label else u_plain
        if key not in played:
            inst = SimulatedInstrument(p, dt, amplifier=amp, creep=creep, n_samples=t.size + 1)
            y = inst.play(u, dt)
            played[key] = (y, u if which == "commanded" else inst.applied_voltage,
                           np.max(np.abs(inst.applied_voltage - u)))
        y, uu, gap = played[key]
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = identify(t, uu, y, modes=2, creep=1, hold=hold)
        except Exception as exc:                      # a failed fit is a row of the table
            print(f"| {label} (max |applied - commanded| {gap:.3g} V) | {which} | {hold} | "
                  f"error: {str(exc)[:90]} |")
            continue
        wall = time.perf_counter() - t0
        m = [(f"{x.f_hz:.1f}", f"{x.zeta:.4f}") for x in r.modes]
        c = r.creep[0]
        print(f"| {label} (max |applied - commanded| {gap:.3g} V) | {which} | {hold} | "
              f"{1e3 * r.params.tau:.4f} | {r.params.G_bw:.5f} | {m[0][0]} | {m[0][1]} | "
              f"{m[1][0]} | {m[1][1]} | ({c.gain:.4f}, {c.time_constant_s:.2f}) | "
              f"{r.metrics['rmse_um']:.4f} | {wall:.1f} |")
    print(f"truth: tau {1e3 * p.tau:g} ms, G_bw {p.G_bw:g}, modes {R['modes']}, "
          f"creep {R['creep']}; noise {R['sensor'].noise_um} µm")


def speed_figures(quick, repeat=2):
    """Wall times of the five-parameter fits (sets 1-3) and of the stage fit, each against
    its former settings (module docstring) in the same run, interleaved."""
    import os
    from pathlib import Path

    from threadpoolctl import threadpool_limits

    from piezoloop import stage_identification as S

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from stage_sim import quantize, stage_response

    from piezoloop.excite import stage_excitation

    p = TABLE_I[1]
    # (1) one discretisation of the stage's linear block (expm of an 8 x 8 matrix)
    modes, creep = ((1000.0, 0.02), (3000.0, 0.04)), ((0.03, 2.0),)
    def median_of(f, repeat):
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            f()
            times.append(time.perf_counter() - t0)
        return float(np.median(times))

    S.discretise(p.tau, modes, creep, 5e-5)
    print(f"load average {os.getloadavg()[0]:.1f}")
    for _ in range(repeat):
        t_many = median_of(lambda: S.discretise(p.tau, modes, creep, 5e-5), 200)
        with threadpool_limits(limits=1, user_api="blas"):
            t_one = median_of(lambda: S.discretise(p.tau, modes, creep, 5e-5), 200)
        print(f"stage block discretisation (expm), median of 200, BLAS on 1 thread: "
              f"{1e3 * t_one:7.3f} ms (ratio {t_one / t_many:.3f}); on its default threads "
              f"(baseline): {1e3 * t_many:7.3f} ms")
    # the standard errors' J^T J on the stage fit's Jacobian shape (403 001 x 13)
    J = np.random.default_rng(0).normal(size=(403_001, 13))
    for _ in range(repeat):
        t_many = median_of(lambda: J.T @ J, 20)
        with threadpool_limits(limits=1, user_api="blas"):
            t_one = median_of(lambda: J.T @ J, 20)
        print(f"J^T J of a 403 001 x 13 Jacobian, median of 20, BLAS on 1 thread: "
              f"{1e3 * t_one:7.2f} ms (ratio {t_one / t_many:.3f}); default threads "
              f"(baseline): {1e3 * t_many:7.2f} ms")
    del J

    # (2) the five-parameter fits
    t, u = excitation()
    ys = {s: simulate_response(t, u, TABLE_I[s], noise_um=NOISE_UM, seed=100 + s)
          for s in (1, 2, 3)}
    identify(t, u, ys[1])
    old = dict(global_samples=10_000, tol=1e-3)
    for _ in range(repeat):
        for s in ((1,) if quick else (1, 2, 3)):
            t0 = time.perf_counter()
            r_old = identify.__wrapped__(t, u, ys[s], **old)
            w_old = time.perf_counter() - t0
            t0 = time.perf_counter()
            r = identify(t, u, ys[s])
            w = time.perf_counter() - t0
            err = max(abs(getattr(r.params, k) - getattr(TABLE_I[s], k))
                      / (abs(getattr(TABLE_I[s], k)) or abs(TABLE_I[s].B_bw))
                      for k in r.params._fields)
            err_old = max(abs(getattr(r_old.params, k) - getattr(TABLE_I[s], k))
                          / (abs(getattr(TABLE_I[s], k)) or abs(TABLE_I[s].B_bw))
                          for k in r.params._fields)
            print(f"identify set {s}: {w:5.2f} s (ratio to the former settings {w / w_old:.2f}; "
                  f"to the 1 s target {w:.2f}); former settings (baseline) {w_old:5.2f} s; "
                  f"DE evals {r.stats['global']['nfev']} vs {r_old.stats['global']['nfev']}, "
                  f"local {r.stats['local']['nfev']} vs {r_old.stats['local']['nfev']}; max rel. "
                  f"error {err:.1e} vs {err_old:.1e}; load {os.getloadavg()[0]:.1f}", flush=True)

    # (3) the whole stage (the record of --stage, seed 1)
    ts, us, _ = stage_excitation(rate=20_000.0)
    us = quantize(us, 16, -150.0, 150.0)
    yc = stage_response(ts, us, hysteresis=("bouc-wen",) + tuple(p[:4]), tau=p.tau,
                        modes=modes, creep=creep, adc_bits=None)
    y = quantize(yc + np.random.default_rng(1).normal(0.0, NOISE_UM, ts.size), 16, -100.0,
                 100.0)
    identify(ts, us, y, modes=2, creep=1)
    for _ in range(repeat):
        S.JOINT_TR_SOLVER = "exact"
        t0 = time.perf_counter()
        r_old = identify.__wrapped__(ts, us, y, modes=2, creep=1)
        w_old = time.perf_counter() - t0
        t0 = time.perf_counter()
        identify(ts, us, y, modes=2, creep=1)
        w_exact = time.perf_counter() - t0
        S.JOINT_TR_SOLVER = "lsmr"
        t0 = time.perf_counter()
        r = identify(ts, us, y, modes=2, creep=1)
        w = time.perf_counter() - t0
        print(f"  the BLAS threads alone: 1 thread, tr_solver exact {w_exact:5.2f} s (ratio to "
              f"the baseline {w_exact / w_old:.2f})")
        print(f"identify stage (modes=2, creep=1): {w:5.2f} s (ratio to the former settings "
              f"{w / w_old:.2f}; to the {BUDGET_S:g} s budget {w / BUDGET_S:.2f}; start "
              f"{r.stats['hysteresis_start_s']:.2f} s, joint {r.stats['joint_s']:.2f} s / "
              f"{r.stats['joint_nfev']} evals); former settings (baseline) {w_old:5.2f} s (start "
              f"{r_old.stats['hysteresis_start_s']:.2f} s, joint {r_old.stats['joint_s']:.2f} s "
              f"/ {r_old.stats['joint_nfev']} evals); tau {r.params.tau:.6e} vs "
              f"{r_old.params.tau:.6e} s, f_2 {r.modes[1].f_hz:.3f} vs {r_old.modes[1].f_hz:.3f} "
              f"Hz; load {os.getloadavg()[0]:.1f}", flush=True)


def main(argv):
    quick = "--quick" in argv
    if "--speed" in argv:
        speed_figures(quick)
        return
    if "--instrument" in argv:
        instrument_trace()
        return
    if "--auto" in argv:
        auto_table()
        return
    if "--stage" in argv:
        stage_figures(quick)
        return
    t, u = excitation()
    p = TABLE_I[1]
    print(f"record: {t.size} samples, {t[-1]:g} s at {1 / (t[1] - t[0]):g} Hz")

    # (1) one cost evaluation: compiled simulator against solve_ivp, on the
    #     first 1 s of the record (solve_ivp takes about 80 s on all 10 s)
    n1 = int(round(1.0 / (t[1] - t[0]))) + 1
    t1, u1 = t[:n1], u[:n1]
    simulate_model(t1, u1, p)  # compile / load cache
    y_fast = simulate_model(t1, u1, p, substeps=SUBSTEPS)
    t_fast1 = best_of(lambda: simulate_model(t1, u1, p, substeps=SUBSTEPS), 20)
    t0 = time.perf_counter()
    y_ivp = solve_ivp_response(t1, u1, p)
    t_ivp1 = time.perf_counter() - t0
    print(f"cost evaluation on 1 s, compiled RK4 x{SUBSTEPS}: {1e3 * t_fast1:9.3f} ms "
          f"(ratio to solve_ivp {t_fast1 / t_ivp1:.2e})")
    print(f"cost evaluation on 1 s, solve_ivp RK45 (baseline): {1e3 * t_ivp1:9.1f} ms (ratio 1)")
    print(f"  max |y_compiled - y_solve_ivp| = {np.max(np.abs(y_fast - y_ivp)):.2e} µm")
    t_fast = best_of(lambda: simulate_model(t, u, p, substeps=SUBSTEPS), 10)
    t_ivp = t_ivp1 * (t.size - 1) / (n1 - 1)
    print(f"cost evaluation on 10 s, compiled: {1e3 * t_fast:9.3f} ms "
          f"(ratio to solve_ivp scaled from 1 s, {t_ivp:.0f} s: {t_fast / t_ivp:.2e})")

    # (2) one global-stage evaluation (variable projection on 10 000 samples): the
    #     compiled passes against the former route (RK4 plant kernel for g, two lfilter
    #     calls, NumPy normal equations), same run
    tg = np.linspace(t[0], t[-1], 10_000)
    ug = np.interp(tg, t, u)
    yg = np.interp(tg, t, simulate_model(t, u, p))
    proj = _Projection(tg, ug, yg, True, False)
    z = np.array([p.B_bw, p.G_bw, math.log(p.tau)])
    proj(z)
    t_proj = best_of(lambda: proj(z), 50)
    t_old = best_of(lambda: numpy_projection(tg, ug, yg, z), 50)
    print(f"global-stage evaluation (projection), compiled: {1e3 * t_proj:9.3f} ms "
          f"(ratio to the NumPy/SciPy route {t_proj / t_old:.2f}; to solve_ivp "
          f"{t_proj / t_ivp:.2e})")
    print(f"global-stage evaluation, NumPy/SciPy route (baseline): {1e3 * t_old:9.3f} ms "
          "(ratio 1)")
    # (2b) one local-stage evaluation on all 100 000 samples: the exact-h first-order-hold
    #      pass against the RK4 simulator (2 substeps) it replaced, same run
    from piezoloop import _stage_kernels as SK
    out = np.empty_like(t)
    dt = t[1] - t[0]
    SK.bouc_wen_lag_response(u, p.d_p, p.A_bw, p.B_bw, p.G_bw, p.tau / dt, 0.0, 0.0, out)
    t_foh = best_of(lambda: SK.bouc_wen_lag_response(u, p.d_p, p.A_bw, p.B_bw, p.G_bw,
                                                     p.tau / dt, 0.0, 0.0, out), 20)
    t_rk4 = best_of(lambda: simulate_model(t, u, p, substeps=SUBSTEPS), 20)
    print(f"local-stage evaluation, exact h + FOH lag: {1e3 * t_foh:9.3f} ms "
          f"(ratio to RK4 x{SUBSTEPS} {t_foh / t_rk4:.2f}; max difference "
          f"{np.max(np.abs(out - simulate_model(t, u, p, substeps=64))):.1e} µm to RK4 x64)")
    print(f"local-stage evaluation, RK4 x{SUBSTEPS} (baseline): {1e3 * t_rk4:9.3f} ms (ratio 1)")

    # (3) whole identifications (the first one also with the Jacobian on one thread)
    y1 = simulate_response(t, u, TABLE_I[1], noise_um=NOISE_UM, seed=101)
    t0 = time.perf_counter()
    identify(t, u, y1, seed=0, workers=1)
    wall_1 = time.perf_counter() - t0
    t0 = time.perf_counter()
    identify(t, u, y1, seed=0, workers=2)
    wall_2 = time.perf_counter() - t0
    print(f"identify set 1 on 1 thread (baseline): {wall_1:6.2f} s; on 2 threads: {wall_2:6.2f} s "
          f"(ratio {wall_2 / wall_1:.2f})")
    for s in ((1,) if quick else (1, 2, 3)):
        y = simulate_response(t, u, TABLE_I[s], noise_um=NOISE_UM, seed=100 + s)
        t0 = time.perf_counter()
        r = identify(t, u, y, seed=0)
        wall = time.perf_counter() - t0
        g, loc = r.stats["global"], r.stats["local"]
        est = (g["nfev"] + loc["nfev"]) * t_ivp
        err = max(abs(getattr(r.params, k) - getattr(TABLE_I[s], k))
                  / (abs(getattr(TABLE_I[s], k)) or abs(TABLE_I[s].B_bw))
                  for k in r.params._fields)
        print(f"identify set {s}: {wall:6.2f} s wall (ratio to the {BUDGET_S:g} s budget "
              f"{wall / BUDGET_S:.2f}; to the same evaluations on solve_ivp, ~{est:.0f} s: "
              f"{wall / est:.1e}); global {g['wall_s']:.2f} s / {g['nfev']} evals, "
              f"local {loc['wall_s']:.2f} s / {loc['nfev']} evals; max rel. error {err:.1e}; "
              f"validation NRMSE {100 * r.validation_metrics['nrmse']:.4f} %")


if __name__ == "__main__":
    main(sys.argv[1:])
