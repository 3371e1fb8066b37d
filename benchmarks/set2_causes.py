"""Where set 2's corrected-notch rows are lost, measured (docs/digital.md section 16).

    python benchmarks/set2_causes.py [--part corners|span|noise|all]

``corners``: the suite's 0.1 Hz sine on the 32 ±20 % corners: the worst corners of
corrected-notch and pi-notch, when and where (y_d, u, the plant's h) the error peaks, the h
at the law's last command reversal before it, and the snap-through that h predicts (the
plant's exact jump (1a) from it, in 1 mV moves back from the extreme, until v turns);
the worst corner with other designs of the law (the error is structural, not the joint
design's) and with the dither (C7) in the band of ``tuning.dither_rule``.
``span``: the guess of section 15.1: the rule's linearised loop at operating points along
the branch (``analysis.loop(t_op=)``), and the realistic rows with theta alone moved, with
the observer's error h_hat - h in the ideal condition.
``noise``: the realistic 0.1 and 1 Hz sines with the sensor's noise or the creep removed.
"""

import argparse
import math
import os
import warnings

import numpy as np

from piezoloop import TABLE_I, analysis, benchmark_suite as bs, digital, tuning
from piezoloop.digital import Sensor
from piezoloop._digital_kernels import bw_jump

G = digital.NOTCH_GAINS_BY_SET[2]
REFS = bs.references()


def err(r):
    t = np.asarray(r.t)
    m = t >= bs.METRICS_FROM_S
    e = (np.asarray(r.y) - np.asarray(r.y_d))
    i = int(np.argmax(np.abs(e) * m))
    return abs(e[i]), i, e, m


def corners():
    nominal = TABLE_I[2]
    plants = digital.corner_plants(nominal)
    for c in ("corrected-notch", "pi-notch"):
        runs = []
        for j, p in enumerate(plants):
            r = bs.run_one(c, REFS[0], "corners", 2, params=p)
            runs.append((err(r)[0], j, r))
        worst = max(runs, key=lambda x: x[0])
        for e_max, j, r in (worst, runs[12])[:1 + (worst[1] != 12)]:
            reversal(c, e_max, j, r, runs, plants, nominal)
    b_warn, h_star = tuning.dither_rule(nominal)
    print(f"dither_rule: b_warn {b_warn:.4f} µm/V (box slope zero at |h| {h_star:.2f} µm)")
    variants = {
        "suite (joint design)": G, "dob_hz 0": G._replace(dob_hz=0.0),
        "theta 50": G._replace(theta=50.0),
        "section 15 (1250, 80, 50, f_d 10)": G._replace(kappa_1=2500.0, kappa_I=1562500.0,
                                                          theta=50.0),
        "section 10 (1250, 80, 50)": G._replace(kappa_1=2500.0, kappa_I=1562500.0, theta=50.0,
                                                  dob_hz=0.0),
        "dither (C7) 0.05 V 500 Hz, b_warn rule": G._replace(b_warn=b_warn),
        "dither 0.025 V 2 kHz, b_warn rule": G._replace(b_warn=b_warn, dither_V=0.025,
                                                         dither_hz=2000.0),
    }
    for name, g in variants.items():
        cells = []
        for jj in (14, 15, 11):
            r = bs.run_one("corrected-notch", REFS[0], "corners", 2, params=plants[jj], gains=g)
            cells.append(f"corner {jj} {err(r)[0]:.3g}")
        r = bs.run_one("corrected-notch", REFS[0], "realistic", 2, gains=g)
        print(f"  {name:40s} " + ", ".join(cells) + f"; realistic (nominal) {err(r)[0]:.3g} µm",
              flush=True)


def reversal(c, e_max, j, r, runs, plants, nominal):
    """Where one corner's error peaks, and the snap-through its last reversal predicts."""
    _, i, _, _ = err(r)
    u, h, t = np.asarray(r.u), np.asarray(r.h), np.asarray(r.t)
    p = plants[j]
    signs = format(j, f"0{len(digital.CORNER_FIELDS)}b").replace("0", "-").replace("1", "+")
    print(f"{c}: corner {j} ({' '.join(digital.CORNER_FIELDS)} {signs}) {e_max:.4g} µm at "
          f"t {t[i]:.4f} s, y_d {r.y_d[i]:.2f}, u {u[i]:.2f} V, h {h[i]:.2f} µm; "
          f"median of 32 {np.median([x[0] for x in runs]):.3g}")
    # the last extremum of u (smoothed over 5 ms) before the peak: the command's reversal
    w = 50
    us = np.convolve(u, np.ones(w) / w, "same")
    lo = max(i - 20000, w)
    seg = us[lo:i]
    k = lo + int(np.argmin(seg) if r.y_d[i] < 0 else np.argmax(seg))
    h0 = h[k]
    d = 1e-3 if r.y_d[i] < 0 else -1e-3      # the move back from the extreme, 1 mV steps
    hh, v = h0, 0.0
    for _ in range(200000):                  # the plant's exact jump (1a) until v turns
        h_new = bw_jump.py_func(hh, d, p.A_bw, p.B_bw, p.G_bw)
        dv = math.copysign(1.0, d) * (p.d_p * d - (h_new - hh))
        hh = h_new
        if dv >= 0.0:
            break
        v += dv
    print(f"   command reversal at t {t[k]:.4f} s, u {u[k]:.2f} V, h {h0:.2f} µm; moving back "
          f"v first moves the wrong way by {abs(v):.3f} µm (until h {hh:.2f} µm)")


def span():
    R = digital.REALISTIC
    m = TABLE_I[2]
    warnings.simplefilter("ignore")
    for name, g in (("suite (theta 300)", G), ("theta 50", G._replace(theta=50.0))):
        for t_op in (0.05, 0.3, 0.5, 0.9):
            a = analysis.loop(m, g, 1e-4, 1, R["modes"], creep=R["creep"],
                              controller="corrected-notch", t_op=t_op)
            print(f"{name}: t_op {t_op}: model slope {a.branch_slope:.3f} µm/V, crossover "
                  f"{a.crossover_hz:.1f} Hz, Ms {a.peak_sensitivity:.3f}")
    print("realistic max |e| (µm): sine 0.1, 1, 10 Hz, triangle 1 Hz, steps, steps 80 %")
    s15 = G._replace(kappa_1=2500.0, kappa_I=1562500.0, theta=50.0)
    for name, g in (("suite (joint, theta 300)", G), ("joint, theta 50", G._replace(theta=50.0)),
                    ("joint, theta 100", G._replace(theta=100.0)), ("section 15 (theta 50)", s15),
                    ("section 15, theta 300", s15._replace(theta=300.0)),
                    ("joint, dob_hz 0", G._replace(dob_hz=0.0))):
        cells = [f"{err(bs.run_one('corrected-notch', REFS[k], 'realistic', 2, gains=g))[0]:.3g}"
                 for k in (0, 1, 2, 4, 6, 12)]
        r = bs.run_one("corrected-notch", REFS[2], "ideal", 2, gains=g)
        m_ = np.asarray(r.t) >= bs.METRICS_FROM_S
        dh = (np.asarray(r.h_hat) - np.asarray(r.h))[m_]
        print(f"  {name:26s} " + " ".join(cells) + f"; ideal 10 Hz: max|e| {err(r)[0]:.3g}, "
              f"rms(h_hat - h) {np.sqrt(np.mean(dh ** 2)):.3g} µm", flush=True)


def noise():
    S = digital.REALISTIC["sensor"]
    quiet = Sensor(noise_um=0.0, bits=S.bits, range_um=S.range_um, seed=S.seed)
    for c in ("corrected-notch", "feedforward-pi"):
        for name, extra in (("realistic", {}), ("no noise", dict(sensor=quiet)),
                            ("no creep", dict(creep=()))):
            cells = []
            for k in (0, 1):
                r = bs.run_one(c, REFS[k], "realistic", 2, **extra)
                e_max, i, e, m = err(r)
                rms = np.sqrt(np.mean(e[m] ** 2))
                cells.append(f"{REFS[k].name} {e_max:.3g} (rms {rms:.3g}) at y_d {r.y_d[i]:.1f}")
            print(f"{c:16s} {name:10s} " + " | ".join(cells), flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", default="all", choices=("corners", "span", "noise", "all"))
    a = ap.parse_args(argv)
    print(f"load {os.getloadavg()[0]:.2f}")
    for part in (("corners", "span", "noise") if a.part == "all" else (a.part,)):
        globals()[part]()


if __name__ == "__main__":
    main()
