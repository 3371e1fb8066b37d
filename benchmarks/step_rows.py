"""Where a step row's max |e| sits (docs/digital.md section 14): per edge of a ``Steps``
reference, the max |e| on the ramp, in the 5 ms after its corner and later, where the edge's
peak is, and how much of the edge the amplifier's slew limit sets; for each controller its
worst run of the row (the worst of the 32 corners on ``corners``).

    python benchmarks/step_rows.py SET CONDITION [REFERENCE_INDEX] [CONTROLLERS]
    python benchmarks/step_rows.py 1 corners 6 corrected-notch,feedforward-pi

REFERENCE_INDEX indexes ``benchmark_suite.references()`` (6: the suite's steps, 11 and 12:
the field's 10 % and 80 % steps); CONDITION is one of the suite's.
"""

import os
import sys
import time

import numpy as np

from piezoloop import benchmark_suite as bs, digital


def worst_run(controller, case, condition, set_no):
    plants = (list(digital.corner_plants(bs.TABLE_I[set_no])) if condition == "corners"
              else [None])
    worst = None
    for j, p in enumerate(plants):
        r = bs.run_one(controller, case, condition, set_no, params=p)
        m = np.asarray(r.t) >= bs.METRICS_FROM_S
        e = np.max(np.abs((np.asarray(r.y) - np.asarray(r.y_d))[m]))
        if worst is None or e > worst[0]:
            worst = (e, j, r)
    return worst


def main(argv):
    set_no, condition = int(argv[0]), argv[1]
    ref = int(argv[2]) if len(argv) > 2 else 6
    controllers = argv[3].split(",") if len(argv) > 3 else ["corrected-notch", "feedforward-pi"]
    case = bs.references()[ref]
    st = case.signal
    print(f"load {os.getloadavg()[0]:.2f}; {case.name}, {condition}, set {set_no}")
    for c in controllers:
        t0 = time.perf_counter()
        emax, j, r = worst_run(c, case, condition, set_no)
        t = np.asarray(r.t)
        m = t >= bs.METRICS_FROM_S
        tt, u = t[m], np.asarray(r.u)[m]
        e = (np.asarray(r.y) - np.asarray(r.y_d))[m]
        slew_step = r.scenario.amplifier.slew_V_per_ms * 1e3 * float(np.median(np.diff(tt)))
        clamped = np.r_[np.abs(np.diff(u)) >= slew_step * (1 - 1e-6), False]
        print(f"{c}: max|e| {emax:.4g} µm (run {j}; {time.perf_counter() - t0:.1f} s)")
        for t_e in (x for x in st.times if x >= bs.METRICS_FROM_S):
            w = (tt >= t_e) & (tt < t_e + 0.4)
            ramp = w & (tt < t_e + st.rise_time)
            corner = w & ~ramp & (tt < t_e + st.rise_time + 0.005)
            late = w & (tt >= t_e + st.rise_time + 0.005)
            ip = int(np.argmax(np.abs(e) * w))
            print(f"   edge {t_e} s: ramp {np.max(np.abs(e[ramp])):.4g}, corner+5 ms "
                  f"{np.max(np.abs(e[corner])):.4g}, later {np.max(np.abs(e[late])):.4g} µm; "
                  f"peak at +{(tt[ip] - t_e) * 1e3:.1f} ms; slew-limited "
                  f"{np.sum(clamped & w) * 1e3 * np.median(np.diff(tt)):.1f} ms; "
                  f"u {u[ramp][0]:.1f} V at the ramp's start")


if __name__ == "__main__":
    main(sys.argv[1:])
