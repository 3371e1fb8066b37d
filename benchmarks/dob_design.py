"""The disturbance observer's bandwidth of ``corrected-notch`` (step (1d)) by the rule, and
the whole design re-derived with it in the loop.

    python benchmarks/dob_design.py [--set 1 2 3] [--joint | --noise]

For each set, ``tuning.dob_rule(TABLE_I[s], digital.NOTCH_GAINS_BY_SET[s])`` (with the
observer off in those gains first): each bandwidth of ``tuning.DOB_GRID_HZ`` checked by
``tuning.notch_rule`` (the linearised realistic loop, the observer's estimate one more state
of the controller, Ms <= 1.35 at the nominal slope and at r_hi, every line set of the
internal model), and the rule's choice, the largest crossover among those that pass
(docs/digital.md section 15). Prints one line per bandwidth, the choice, and whether it is
the suite's ``NOTCH_GAINS_BY_SET[s].dob_hz``.

``--joint``: instead, ``tuning.notch_design(TABLE_I[s], start)``, the rule applied to p,
lambda, theta, g and dob_hz together on ``tuning.NOTCH_GRID`` (a local search: each round
every design one grid step away in one or two knobs), from the suite's ``NOTCH_GAINS_BY_SET[s]`` with
``dob_rule``'s bandwidth; prints each round's design, the choice, and whether it is the
suite's ``NOTCH_GAINS_BY_SET[s]`` (docs/digital.md sections 15.1, 15.2).

``--noise``: the sensor noise's gain to the position of the suite's design and of the same
design with each rate g of ``tuning.NOTCH_GRID`` near it, on the linearised realistic loop at
the nominal slope (``analysis.loop``, the internal model on the 5 Hz harmonics): the peak of
``|T|``, ``T = L / (1 + L)``, and the RMS gain ``sqrt(mean |T|^2)`` over 0 to the Nyquist
frequency (white noise in, the position's RMS over the noise's; docs/digital.md 15.2).
"""

import argparse
import os
import time

import numpy as np

from piezoloop import TABLE_I, analysis, digital, tuning


def describe(g):
    return (f"p {0.5 * g.kappa_1:g}, lambda {g.lambda_:g}, theta {g.theta:g}, "
            f"g {g.internal_model_rate:g}, dob_hz {g.dob_hz:g}")


def figures(r):
    return (f"crossover {r['crossover_low_hz']:.2f} Hz, Ms {r['ms_nominal']:.3f} / "
            f"{r['ms_high']:.3f}")


def joint(s, start):
    t0 = time.perf_counter()
    res = tuning.notch_design(TABLE_I[s], start)
    print(f"set {s}: start {describe(start)}: {figures(res['start_result'])}")
    for g, fc in res["rounds"]:
        print(f"  round: {describe(g)}: crossover {fc:.2f} Hz")
    same = res["gains"] == digital.NOTCH_GAINS_BY_SET[s]
    print(f"  choice: {describe(res['gains'])}: {figures(res['result'])}; "
          f"{'converged' if res['converged'] else 'NOT converged'}, {res['evaluated']} "
          f"designs in {time.perf_counter() - t0:.1f} s; "
          f"{'the suite' if same else 'NOT the suite'}'s NOTCH_GAINS_BY_SET[{s}]", flush=True)


def noise_gain(s, g):
    """Peak |T| and RMS |T| over (0, Nyquist) of ``g``'s nominal loop on set ``s``."""
    import warnings

    r = digital.REALISTIC
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = analysis.loop(TABLE_I[s], g._replace(internal_model_hz=5.0), 1e-4, 1, r["modes"],
                          creep=r["creep"], controller="corrected-notch")
    return _t_figures(a.L)


def _t_figures(loop_tf):
    """(peak |T|, RMS |T|, the peak's frequency in Hz) of the loop ``loop_tf``: a uniform
    grid of 0.1 Hz to the Nyquist frequency (5 kHz), where the mean of |T|^2 is the gain of
    white noise; the peak is the grid's largest value."""
    import control

    w = 2 * np.pi * np.arange(0.05, 5000.0, 0.1)
    L = control.frequency_response(loop_tf, w).complex.ravel()
    T = np.abs(L / (1 + L))
    return float(T.max()), float(np.sqrt(np.mean(T ** 2))), float(w[T.argmax()] / 2 / np.pi)


SECTION_15_1 = {
    1: dict(kappa_1=3000.0, kappa_I=2250000.0, lambda_=500.0, theta=100.0,
            internal_model_rate=10.0, dob_hz=60.0),
    2: {},
    3: dict(kappa_1=3500.0, kappa_I=3062500.0, lambda_=500.0, theta=300.0,
            internal_model_rate=10.0, dob_hz=60.0),
}
"""Sets 1 and 3's suite gains of docs/digital.md 15.1, at the old grid's edge (15.2 replaced
them; set 2's are the suite's)."""


def noise(s):
    import warnings

    from piezoloop import baselines as B

    for kind in ("pi-notch", "feedforward-pi"):
        t = B.tune(kind, TABLE_I[s])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            a = B.loop_analysis(t, TABLE_I[s])
        peak, rms, f = _t_figures(a.L)
        print(f"set {s}: {kind} (f_c {t.crossover_hz:g} Hz): |T| peak {peak:.3f} at {f:.1f} "
              f"Hz, RMS gain {rms:.4f}", flush=True)
    g0 = digital.NOTCH_GAINS_BY_SET[s]
    old = g0._replace(**SECTION_15_1[s])
    peak, rms, f = noise_gain(s, old)
    print(f"set {s}: section 15.1's {describe(old)}: |T| peak {peak:.3f} at {f:.1f} Hz, RMS "
          f"gain {rms:.4f}", flush=True)
    grid = tuning.NOTCH_GRID["internal_model_rate"]
    for rate in grid:
        g = g0._replace(internal_model_rate=rate)
        peak, rms, f = noise_gain(s, g)
        rule = tuning.notch_rule(TABLE_I[s], g)
        print(f"set {s}: {describe(g)}: |T| peak {peak:.3f} at {f:.1f} Hz, RMS gain {rms:.4f}; "
              f"rule: {figures(rule)} {'pass' if rule['passed'] else 'over'}", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--joint", action="store_true",
                    help="re-derive p, lambda, theta, g and dob_hz together")
    ap.add_argument("--noise", action="store_true",
                    help="the noise gain |T| of the suite's design at each rate g")
    args = ap.parse_args()
    print(f"load {os.getloadavg()[0]:.2f}")
    for s in args.set:
        if args.noise:
            noise(s)
            continue
        if args.joint:
            g0 = digital.NOTCH_GAINS_BY_SET[s]._replace(dob_hz=0.0)
            joint(s, tuning.dob_rule(TABLE_I[s], g0)["gains"])
            continue
        t0 = time.perf_counter()
        g = digital.NOTCH_GAINS_BY_SET[s]._replace(dob_hz=0.0)
        res = tuning.dob_rule(TABLE_I[s], g)
        base = tuning.notch_rule(TABLE_I[s], g)
        print(f"set {s}: r_hi {base['slope_ratio']:.3f}; without the observer crossover "
              f"{base['crossover_hz']:.1f} Hz, Ms {base['ms_nominal']:.3f} / "
              f"{base['ms_high']:.3f}")
        for c in res["candidates"]:
            print(f"  f_d {c['dob_hz']:6.1f} Hz  crossover {c['crossover_hz']:6.1f} Hz  "
                  f"(slowest {c['crossover_low_hz']:6.1f})  Ms {c['ms_nominal']:.3f} / "
                  f"{c['ms_high']:.3f}  {'pass' if c['passed'] else 'over'}")
        same = res["dob_hz"] == digital.NOTCH_GAINS_BY_SET[s].dob_hz
        print(f"  choice: {res['dob_hz']:g} Hz ({'the suite' if same else 'NOT the suite'}'s "
              f"{digital.NOTCH_GAINS_BY_SET[s].dob_hz:g}); {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
