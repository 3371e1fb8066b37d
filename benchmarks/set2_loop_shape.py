"""Why the fair rule holds ``corrected-notch`` to 12.5 Hz on Table I set 2 (docs/digital.md
section 13): the law's and feedforward-pi's linearised loops at the highest corner slope
ratio, and the rule's figures with one knob of the law's design moved at a time.

    python benchmarks/set2_loop_shape.py [--set 2]

The loop at the ratio r is r L exactly (``analysis.loop(slope_ratio=r)``, section 10), so
each design is linearised once (``analysis.loop`` at the nominal plant, realistic elements
with creep) and its Ms at r from ``analysis.peak_sensitivity`` of r L, the closed loop's
stability from ``control.feedback`` of r P. Prints the frequency of the smallest
``|1 + r L|``, ``|L|`` and arg L there and at 5-1000 Hz, then one line per knob.
"""

import argparse
import math
import warnings

import numpy as np

from piezoloop import TABLE_I, analysis, baselines, digital


def ms_at(a, r):
    import control

    poles = np.asarray(control.feedback(r * a.P, a.K, sign=1).poles())
    if not np.max(np.abs(poles)) < 1.0:
        return math.inf
    return analysis.peak_sensitivity(r * a.L, 1e-4, poles)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", type=int, default=2, choices=(1, 2, 3))
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    R = digital.REALISTIC
    m = TABLE_I[args.set]
    g = digital.NOTCH_GAINS_BY_SET[args.set]
    r = baselines.slope_ratios(m, "feedforward-pi")[1]
    law = analysis.loop(m, g, 1e-4, 1, R["modes"], creep=R["creep"], controller="corrected-notch")
    t = baselines.tune("feedforward-pi", m, sample_time=1e-4, modes=R["modes"])
    ff = baselines.loop_analysis(t, m, delay_samples=1, modes=R["modes"], creep=R["creep"])
    f = np.geomspace(0.1, 4999.0, 4000)
    w = 2 * math.pi * f
    print(f"set {args.set}: highest corner slope ratio r = {r:.3f}; gains {g}")
    for name, a in (("corrected-notch", law), ("feedforward-pi", ff)):
        Lw = analysis._frequency_response(a.L, 1e-4)(w)
        S = np.abs(1.0 / (1.0 + r * Lw))
        k = int(np.argmax(S))
        print(f"{name}: crossover {a.crossover_hz:.1f} Hz, Ms at r {ms_at(a, r):.3f} "
              f"(grid {S[k]:.3f} at {f[k]:.0f} Hz: |L| {abs(Lw[k]):.4f}, "
              f"arg L {np.degrees(np.angle(Lw[k])):.0f} deg)")
        for fz in (5.0, 12.5, 40.0, 100.0, 200.0, 300.0, 1000.0):
            j = int(np.argmin(np.abs(f - fz)))
            print(f"    {fz:7.1f} Hz: |L| {abs(Lw[j]):8.4f}, arg L {np.degrees(np.angle(Lw[j])):7.1f}")
    print("one knob at a time (kappa_1 without kappa_I and back): crossover (Hz), Ms nominal, "
          "Ms at r")
    for knob, factors in (("kappa_1", (0.7, 1.4)), ("kappa_I", (0.5, 2.0)),
                          ("lambda_", (0.5, 2.0)), ("theta", (0.5, 2.0)), ("b_min", (30., 50.))):
        for x in factors:
            gk = g._replace(**{knob: getattr(g, knob) * x})
            a = analysis.loop(m, gk, 1e-4, 1, R["modes"], creep=R["creep"],
                              controller="corrected-notch")
            print(f"  {knob} x{x:g}: {a.crossover_hz:6.1f} {ms_at(a, 1.0):6.3f} {ms_at(a, r):6.3f}",
                  flush=True)


if __name__ == "__main__":
    main()
