"""Why set 3's realistic low-frequency rows are 5-8x set 1's, and what (4q) does (docs/digital.md
section 18).

    python benchmarks/set3_low_causes.py [--part shares|where|loop|shaping|corners|lines|all]

``shares``: corrected-notch and feedforward-pi on sets 3 and 1, realistic 0.1 Hz sine, 1 Hz
triangle, 0.1-20 Hz multi-sine, max |e| and RMS (µm) with one element of the realistic
condition removed at a time (the sensor's noise, the ADC's or the DAC's quantisation, the
creep, the modes), both converters' and the noise together, and the ideal condition (the
exact-model floor: the hysteresis model's own error at the reversals).
``where``: the error's power by band, where in the reference's period its max sits, the
DAC's code in µm of position (the model's slope times q), the DAC's level changes a second,
the observer's h_hat - h.
``loop``: |S(j w)| of both loops at 0.1-1 Hz (``benchmark_suite.predicted_loop``, the
realistic linear elements with creep) and the feedforward-pi without its integral (its
|S| and its rows).
``shaping``: the rows (and the 1 Hz sine) with (4q) ``Gains.dac_shaping`` off and on (zeros
of the DAC error's spectrum at the first mode), every other field the suite's; then every
baseline with its (4q) option off and on (``baselines.tune(..., dac_shaping=...)``, issue 20:
the same output stage for every controller; docs/baselines.md "4a, set 3's slow rows").
``corners``: set 3's 1 Hz triangle on the 32 ±20 % corners: the worst corner of
corrected-notch and feedforward-pi, where in the period, the error's lines at the odd
harmonics 1-19 Hz; the worst corner again with one knob of the suite's gains moved.
``lines``: the internal model's lines of a 1 Hz triangle (``digital.internal_model_lines``
replaced in this process by each candidate): the rule's verdict on sets 1 and 3's suite
gains (``tuning.notch_rule``, its 1 Hz line set the same lines) and the 1 Hz triangles' rows.
"""

import argparse
import dataclasses
import math
import os
import time
import warnings

import numpy as np

from piezoloop import TABLE_I, benchmark_suite as bs, digital
from piezoloop.digital import Amplifier, Sensor

R = digital.REALISTIC
REFS = bs.references()
ROWS = (0, 4, 5)                       # sine 0.1 Hz, triangle 1 Hz, multi-sine 0.1-20 Hz
CONTROLLERS = ("corrected-notch", "feedforward-pi")
BANDS_HZ = ((0, 2), (2, 50), (50, 300), (300, 700), (700, 1500), (1500, 5000))


def _quiet_sensor():
    S = R["sensor"]
    return Sensor(noise_um=0.0, bits=S.bits, range_um=S.range_um, seed=S.seed)


def _plain_amplifier():
    A = R["amplifier"]
    return Amplifier(u_min=A.u_min, u_max=A.u_max, slew_V_per_ms=A.slew_V_per_ms, bits=None)


def ablations():
    S = R["sensor"]
    return {
        "realistic": {},
        "no noise": dict(sensor=_quiet_sensor()),
        "no ADC quantisation": dict(sensor=Sensor(noise_um=S.noise_um, bits=None,
                                                  range_um=S.range_um, seed=S.seed)),
        "no DAC quantisation": dict(amplifier=_plain_amplifier()),
        "no creep": dict(creep=()),
        "no modes": dict(modes=()),
        "no noise, no DAC": dict(sensor=_quiet_sensor(), amplifier=_plain_amplifier()),
    }


def window(r):
    t = np.asarray(r.t)
    m = t >= bs.METRICS_FROM_S
    return t[m], (np.asarray(r.y) - np.asarray(r.y_d))[m], m


def err(r):
    _, e, _ = window(r)
    return np.max(np.abs(e)), math.sqrt(np.mean(e ** 2))


def shares():
    print("max |e| / RMS (µm): " + ", ".join(REFS[k].name for k in ROWS))
    for s in (3, 1):
        g = digital.NOTCH_GAINS_BY_SET[s]
        runs = [("corrected-notch, (4q) off", "corrected-notch", dict(gains=g._replace(
            dac_shaping=0.0)))]
        if g.dac_shaping:
            runs.append(("corrected-notch (4q)", "corrected-notch", {}))
        runs.append(("feedforward-pi", "feedforward-pi", {}))
        for label, c, kw in runs:
            for name, extra in ablations().items():
                cells = [f"{e:.4f} / {q:.4f}" for e, q in
                         (err(bs.run_one(c, REFS[k], "realistic", s, **kw, **extra))
                          for k in ROWS)]
                print(f"  set {s} {label:26s} {name:20s} " + " | ".join(cells), flush=True)
            cells = [f"{err(bs.run_one(c, REFS[k], 'ideal', s, **kw))[0]:.2g}" for k in ROWS]
            print(f"  set {s} {label:26s} {'ideal condition':20s} " + " | ".join(cells))


def where():
    q = R["amplifier"].quantum_V
    for s in (3, 1):
        m_ = TABLE_I[s]
        b_lo, b_hi = m_.d_p - m_.A_bw - abs(m_.B_bw) * 60, m_.d_p - m_.A_bw + abs(m_.B_bw) * 60
        print(f"set {s}: DAC code {q * 1e3:.3f} mV = {q * (m_.d_p - m_.A_bw):.4f} µm at the "
              f"slope about h = 0 (d_p - A_bw {m_.d_p - m_.A_bw:.3f} µm/V)")
        for c in CONTROLLERS:
            for k in ROWS:
                r = bs.run_one(c, REFS[k], "realistic", s)
                t, e, m = window(r)
                n = e.size
                P = np.abs(np.fft.rfft(e)) ** 2
                f = np.fft.rfftfreq(n, R["sample_time"])
                band = " ".join(f"{lo}-{hi} Hz {100 * P[(f >= lo) & (f < hi)].sum() / P.sum():.0f}%"
                                for lo, hi in BANDS_HZ)
                i = int(np.argmax(np.abs(e)))
                u = np.asarray(r.u)[m]
                y_d = np.asarray(r.y_d)[m]
                period = 1.0 / REFS[k].frequency_hz if REFS[k].frequency_hz > 0 else math.nan
                phase = (t[i] % period) / period if period == period else math.nan
                changes = np.count_nonzero(np.diff(u)) / (n * R["sample_time"])
                dh = (np.asarray(r.h_hat) - np.asarray(r.h))[m]
                print(f"  {c:16s} {REFS[k].name:22s} max {abs(e[i]):.4f} at t {t[i]:.4f} s "
                      f"(phase {phase:.3f} of the period), y_d {y_d[i]:.2f} µm; level changes "
                      f"{changes:.0f}/s; h_hat - h rms {math.sqrt(np.mean(dh ** 2)):.3f} µm, "
                      f"max {np.max(np.abs(dh)):.3f}", flush=True)
                print(f"      power: {band}")


def loop():
    from piezoloop import baselines

    f_grid = (0.1, 0.2, 0.5, 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loops = {c: bs.predicted_loop(c, 3) for c in CONTROLLERS}
        tu = bs.baseline_tuning("feedforward-pi", 3)
        no_i = dataclasses.replace(tu, ki=0.0)
        loops["feedforward-pi, ki = 0"] = baselines.loop_analysis(
            no_i, TABLE_I[3], modes=R["modes"], creep=R["creep"]).L
    print(f"set 3 |S(j w)| at {', '.join(f'{f:g}' for f in f_grid)} Hz "
          f"(feedforward-pi: kp {tu.kp:.3g}, ki {tu.ki:.4g} 1/s)")
    for name, L in loops.items():
        cells = []
        for f in f_grid:
            z = np.exp(1j * 2.0 * math.pi * f * R["sample_time"])
            Lz = complex(np.asarray(L(z)).ravel()[0])
            cells.append(f"{abs(1.0 / (1.0 + Lz)):.3g}")
        print(f"  {name:24s} " + "  ".join(cells))
    cells = []
    for k in ROWS:
        cells.append("%.4f / %.4f" % err(bs.run_one("feedforward-pi", REFS[k], "realistic", 3,
                                                     tuning=no_i)))
    print("  feedforward-pi, ki = 0, rows max / RMS: " + " | ".join(cells))


def shaping():
    from piezoloop import baselines

    g = digital.NOTCH_GAINS_BY_SET[3]
    Ts, f_m = R["sample_time"], R["modes"][0][0]
    rows = (0, 1) + ROWS[1:]
    print("corrected-notch, max |e| / RMS (µm), realistic: " + ", ".join(
        REFS[k].name for k in rows) + "; the mode's band 700-1500 Hz share of the 0.1 Hz row")
    for s in (3, 1):
        g = digital.NOTCH_GAINS_BY_SET[s]
        for name, on in (("off", 0.0), ("(4q): zeros at the first mode", 1.0)):
            cells, share = [], ""
            for k in rows:
                r = bs.run_one("corrected-notch", REFS[k], "realistic", s,
                               gains=g._replace(dac_shaping=on))
                cells.append("%.4f / %.4f" % err(r))
                if k == 0:
                    _, e, _ = window(r)
                    P = np.abs(np.fft.rfft(e)) ** 2
                    f = np.fft.rfftfreq(e.size, Ts)
                    share = f"{100 * P[(f >= 700) & (f < 1500)].sum() / P.sum():.0f}%"
            print(f"  set {s} {name:34s} " + " | ".join(cells) + f"; mode band {share}",
                  flush=True)
    for s in (3, 1):
        for kind in bs.BASELINE_KINDS:
            for on in (False, True):
                tu = baselines.tune(kind, TABLE_I[s], sample_time=Ts, modes=R["modes"],
                                    dac_shaping=on)
                cells = [err(bs.run_one(kind, REFS[k], "realistic", s, tuning=tu))
                         for k in rows]
                print(f"  set {s} {kind + (' (4q)' if on else ''):34s} " + " | ".join(
                    "%.4f / %.4f" % x for x in cells), flush=True)
    print(f"  |NTF| of (4q) at 0 / 1 / 3 / 5 kHz: " + " / ".join(
        f"{abs(1 - 2 * math.cos(2 * math.pi * f_m * Ts) * z + z * z):.3f}"
        for z in (np.exp(-2j * math.pi * f * Ts) for f in (0.0, 1000.0, 3000.0, 5000.0))))


def corners(set_no=3, k=4, variants=True):
    plants = digital.corner_plants(TABLE_I[set_no])
    g = digital.NOTCH_GAINS_BY_SET[set_no]

    def worst(c, **kw):
        runs = []
        for j, p in enumerate(plants):
            t, e, _ = window(bs.run_one(c, REFS[k], "corners", set_no, params=p, **kw))
            runs.append((np.max(np.abs(e)), j, t, e))
        e_max, j, t, e = max(runs, key=lambda x: x[0])
        E = 2.0 * np.abs(np.fft.rfft(e)) / e.size
        f = np.fft.rfftfreq(e.size, R["sample_time"])
        lines = " ".join(f"{h}: {E[np.argmin(np.abs(f - h))]:.4f}" for h in range(1, 20, 2))
        i = int(np.argmax(np.abs(e)))
        signs = format(j, f"0{len(digital.CORNER_FIELDS)}b").replace("0", "-").replace("1", "+")
        return (f"worst corner {j} ({' '.join(digital.CORNER_FIELDS)} {signs}) {e_max:.4f} µm "
                f"at phase {t[i] % 1.0:.3f}, median {np.median([x[0] for x in runs]):.4f}; "
                f"lines (Hz: µm) {lines}")

    print(f"set {set_no} corners, {REFS[k].name}")
    library = digital.internal_model_lines
    digital.internal_model_lines = _lines_before(library)
    try:
        print(f"  corrected-notch, lines 5, 7, 9 Hz (before) {worst('corrected-notch')}",
              flush=True)
        for name, gg in (("g 0", g._replace(internal_model_rate=0.0)),
                         ("theta 300", g._replace(theta=300.0))):
            print(f"  corrected-notch, lines 5, 7, 9 Hz, {name:9s} "
                  f"{worst('corrected-notch', gains=gg)}", flush=True)
    finally:
        digital.internal_model_lines = library
    for c in CONTROLLERS:
        print(f"  {c:16s} {worst(c)}", flush=True)
    if not variants:
        return
    for name, gg in (("g 10", g._replace(internal_model_rate=10.0)),
                     ("g 0", g._replace(internal_model_rate=0.0)),
                     ("dob_hz 60", g._replace(dob_hz=60.0)),
                     ("theta 300", g._replace(theta=300.0))):
        print(f"  corrected-notch, {name:10s} {worst('corrected-notch', gains=gg)}", flush=True)


def _lines_before(library):
    """The lines before section 18: a 1-5 Hz fundamental's odd harmonics from 5 Hz."""
    def fn(ref, f0_hz=0.0, f_max_hz=None, f_min_hz=None):
        saved = digital.INTERNAL_MODEL_ODD_FROM_HZ
        digital.INTERNAL_MODEL_ODD_FROM_HZ = math.inf
        try:
            return library(ref, f0_hz, f_max_hz, f_min_hz)
        finally:
            digital.INTERNAL_MODEL_ODD_FROM_HZ = saved
    return fn


def _triangle_lines(n, step):
    """``digital.internal_model_lines`` with a 1-5 Hz fundamental's lines ``k f0``, k = 1,
    1 + step, ... (n of them); the others as the library's."""
    from piezoloop import _digital_kernels as DK
    library = digital.internal_model_lines

    def lines(ref, f0_hz=0.0, f_max_hz=None, f_min_hz=None):
        f0 = f0_hz
        if f0 <= 0.0 and ref[0] == DK.SIG_PPOLY and ref[1] > 0.0:
            f0 = 1.0 / float(ref[1])
        if 1.0 <= f0 < digital.INTERNAL_MODEL_MIN_HZ and (f0_hz > 0.0 or ref[0] == DK.SIG_PPOLY):
            w0 = 2.0 * math.pi * f0
            return tuple(k * w0 for k in range(1, 100, step))[:n]
        return library(ref, f0_hz, f_max_hz, f_min_hz)
    return lines


def lines():
    from piezoloop import tuning

    library = digital.internal_model_lines
    candidates = (("5, 7, 9 (before)", None), ("3, 5, 7", "357"), ("1, 3, 5", (3, 2)),
                  ("1, 3, 5, 7 (the library's)", library), ("1, 3, ..., 9", (5, 2)),
                  ("1, 2, ..., 5", (5, 1)), ("1, 2, ..., 8", (8, 1)))
    print("1 Hz triangle's lines: rule on the suite's gains (crossover, Ms nominal / r_hi) and "
          "max |e| (µm) corners / realistic, triangle 1 Hz | triangle 1 Hz 80 %")
    for name, how in candidates:
        if how is None:
            fn = _lines_before(library)
        elif how == "357":
            base = _triangle_lines(4, 2)

            def fn(ref, f0_hz=0.0, f_max_hz=None, f_min_hz=None, base=base):
                out = base(ref, f0_hz, f_max_hz, f_min_hz)
                return out[1:] if len(out) == 4 and abs(out[0] - 2 * math.pi) < 1e-9 else out
        elif how is library:
            fn = library
        else:
            fn = _triangle_lines(*how)
        digital.internal_model_lines = fn
        try:
            got = [round(w / (2 * math.pi), 2) for w in fn(digital._signal_pack(REFS[4].signal))]
            print(f"  {name} -> {got}")
            for s in (1, 3):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    v = tuning.notch_rule(TABLE_I[s], digital.NOTCH_GAINS_BY_SET[s])
                cells = []
                for k in (4, 7):
                    a = bs.run_task(("corrected-notch", k, "corners", s))["max_abs_error_um"]
                    b = bs.run_task(("corrected-notch", k, "realistic", s))["max_abs_error_um"]
                    cells.append(f"{a:.4f} / {b:.4f}")
                print(f"    set {s}: {v['crossover_low_hz']:.2f} Hz, Ms {v['ms_nominal']:.4f} / "
                      f"{v['ms_high']:.4f} {'passes' if v['passed'] else 'fails'}; "
                      + " | ".join(cells), flush=True)
        finally:
            digital.internal_model_lines = library


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parts = ("shares", "where", "loop", "shaping", "corners", "lines")
    ap.add_argument("--part", default="all", choices=parts + ("all",))
    a = ap.parse_args(argv)
    print(f"load {os.getloadavg()[0]:.2f}")
    t0 = time.perf_counter()
    for part in (parts if a.part == "all" else (a.part,)):
        globals()[part]()
    print(f"{time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
