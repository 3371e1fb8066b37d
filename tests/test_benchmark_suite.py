"""The benchmark suite: rows for every controller x reference, the same table whatever
the workers, metrics on signals with known answers, GitHub-renderable markdown, CLI errors."""

import json
import math
import re

import numpy as np
import pytest

from piezoloop import benchmark_suite as S
from piezoloop.cli import main
from piezoloop.signals import Sine, Steps

FIELDS = ("controller", "reference", "condition", "plant", "max_abs_error_um", "rms_error_um",
          "max_abs_error_pct", "rms_error_pct", "hysteresis_ratio", "peak_voltage_V",
          "rms_voltage_V", "max_abs_error_pct_stroke", "rms_error_pct_stroke", "slew_limited_pct",
          "settling_time_s", "overshoot_pct", "diverged", "oscillating")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    assert main(["benchmark", "--out", str(out), "--quick", "--workers", "2"]) == 0
    return out


def test_quick_has_a_row_for_every_controller_and_reference(quick_run):
    doc = json.loads((quick_run / "results.json").read_text())
    rows = doc["rows"]
    refs = [c.name for c in S.references(quick=True)]
    seen = {(r["controller"], r["reference"], r["condition"]) for r in rows}
    for c in S.CONTROLLERS:
        for k, ref in enumerate(refs):
            conds = (("ideal", "realistic", "pi-plant") if k < S.N_SUITE_REFERENCES
                     else S.QUICK_FIELD_CONDITIONS)
            for cond in conds:
                assert (c, ref, cond) in seen
    assert all(r["status"] == "ok" for r in rows)      # every controller runs everywhere
    # the published law as printed: diverges where nothing limits it, and says when
    pub = [r for r in rows if r["controller"] == "published" and r["condition"] == "ideal"]
    assert pub and all(r["diverged"] and 0.0 < r["diverged_at_s"] for r in pub)
    # where the amplifier limits it, it sits at a limit instead (and the table says so)
    pub = [r for r in rows if r["controller"] == "published" and r["condition"] == "realistic"]
    assert all(r["diverged"] or r["saturated_pct"] > S.SATURATED_PCT for r in pub)
    for r in rows:
        if r["status"] == "ok":
            for f in FIELDS:
                assert f in r, (f, r)
            if not r["diverged"]:
                assert r["max_abs_error_um"] >= r["rms_error_um"] >= 0.0
                assert r["peak_voltage_V"] >= r["rms_voltage_V"] >= 0.0
    steps = [r for r in rows if r["reference"] == "steps" and r["status"] == "ok"
             and not r["diverged"]]
    assert steps and all(r["settling_time_s"] is not None for r in steps)
    # the 100 Hz triangle over 80 % of the stroke needs 4 A f / (d_p - A_bw) ~ 38 V/ms of a
    # 10 V/ms amplifier: the controllers that feed the reference forward run at the slew
    # limit most of the time (the PI, 6 Hz of bandwidth, never asks for it); at 1 Hz none does
    real = {(r["controller"], r["reference"]): r for r in rows if r["condition"] == "realistic"}
    for c in S.LAWS + ("feedforward", "feedforward-pi"):
        assert real[(c, "triangle 100 Hz 80 %")]["slew_limited_pct"] > 50.0
    for c in S.CONTROLLERS:
        if c != "published":
            assert real[(c, "triangle 1 Hz 80 %")]["slew_limited_pct"] < S.SATURATED_PCT
    # the -3 dB bandwidth of every controller that tracks (the published law sits at the rail)
    bw = {r["controller"]: r for r in doc["bandwidth"]}
    assert set(bw) == set(S.CONTROLLERS)
    assert bw["published"]["bandwidth_hz"] is None
    for c in S.CONTROLLERS:
        if c != "published":
            assert 0.0 < bw[c]["bandwidth_hz"] < 0.5 / 1e-4     # below Nyquist
            assert bw[c]["gain_1hz"] == pytest.approx(1.0, abs=0.05)
    assert bw["pi"]["bandwidth_hz"] < bw["pi-notch"]["bandwidth_hz"]   # the notch buys gain
    figs = sorted(p.name for p in quick_run.glob("*.png"))
    assert "error_vs_frequency.png" in figs
    assert len(figs) == 2 * len(refs) + 1


def test_same_table_for_one_and_two_workers(quick_run):
    doc = json.loads((quick_run / "results.json").read_text())
    one = S._json_safe(S.run_suite(quick=True, workers=1))
    assert one == doc["rows"]


def test_summary_tables_render_on_github(quick_run):
    text = (quick_run / "summary.md").read_text()
    assert "**" in text
    ncols = None
    for line in text.splitlines():
        if line.startswith("|"):
            n = len(re.findall(r"(?<!\\)\|", line))
            if re.match(r"^\|[-:|]+\|$", line):
                assert n == ncols
            ncols = n if not re.match(r"^\|[-:|]+\|$", line) else ncols
        else:
            ncols = None
    for case in S.references(quick=True):
        assert f"## {case.name}" in text


def test_hysteresis_ratio_of_a_known_loop():
    t = np.linspace(0.0, 1.0, 4001)
    y_d = 50.0 * np.sin(2 * np.pi * t)
    y_d_dot = 100.0 * np.pi * np.cos(2 * np.pi * t)
    y = y_d - 0.5 * np.sign(y_d_dot)          # branches 1 µm apart, y spans 101 µm
    assert S.hysteresis_ratio(y_d, y, y_d_dot) == pytest.approx(1.0 / 101.0, rel=1e-3)
    assert S.hysteresis_ratio(y_d, y_d, y_d_dot) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("phi", [0.01, 0.2, 0.7])
def test_hysteresis_ratio_of_an_ellipse_is_the_sine_of_its_lag(phi):
    """y = A sin(wt - phi) against y_d = A sin(wt): at y_d = A s the branches are
    2 A sin(phi) sqrt(1 - s^2) apart, widest at s = 0, and y spans 2 A: H = sin(phi)."""
    t = np.linspace(0.0, 1.0, 20001)
    w = 2 * np.pi
    y_d, y_d_dot = 30.0 * np.sin(w * t), 30.0 * w * np.cos(w * t)
    y = 30.0 * np.sin(w * t - phi)
    assert S.hysteresis_ratio(y_d, y, y_d_dot) == pytest.approx(np.sin(phi), rel=2e-3)


def test_field_references_are_sized_on_the_stroke():
    cases = {c.name: c for c in S.references()}
    half = S.FIELD_TRIANGLE_FRACTION * S.STROKE_UM / 2.0
    for f in (1.0, 10.0, 100.0):
        c = cases[f"triangle {f:g} Hz 80 %"]
        t = np.linspace(0.0, 1.0 / f, 4001)
        v, v_dot, _ = c.signal.evaluate(t)
        assert c.signal.amplitude == half and c.frequency_hz == f
        # the rounded corners stay inside the 80 % and the ramps run at 4 A f
        assert np.max(v) <= half + 1e-9 and np.min(v) >= -half - 1e-9
        assert np.max(v_dot) == pytest.approx(4.0 * half * f, rel=1e-9)
    for name, frac in (("steps 10 %", 0.1), ("steps 80 %", 0.8)):
        st = cases[name].signal
        levels = (st.initial,) + tuple(st.levels)
        sizes = {round(abs(b - a), 9) for a, b, t0 in zip(levels, levels[1:], st.times)
                 if t0 >= S.METRICS_FROM_S}
        assert sizes == {round(frac * S.STROKE_UM, 9)}
        assert max(abs(x) for x in levels) <= S.STROKE_UM / 2.0
    ms = cases["multi-sine 0.1-100 Hz"].signal
    assert min(ms.frequencies) == 0.1 and max(ms.frequencies) == 100.0
    assert sum(ms.amplitudes) <= half        # never beyond the triangles' 80 %
    # every reference of the full suite is in the quick one, under the same name
    assert [c.name for c in S.references(quick=True)] == list(cases)


def test_errors_in_percent_of_the_stroke():
    """A constant 0.8 µm error on a 10 µm sine: 0.5 % of the 160 µm stroke, max and RMS
    alike, against 4 % of the reference's 20 µm range."""
    from types import SimpleNamespace
    case = S.Case("s", Sine(10.0, 1.0), 3.0, "sine", 1.0)
    t = np.arange(0.0, 3.0, 1e-4)
    y_d = case.signal.evaluate(t)[0]
    r = SimpleNamespace(t=t, y=y_d + 0.8, y_d=y_d, u=np.zeros_like(t), metrics={},
                        divergence=None)
    m = S.row_metrics(case, r)
    assert m["max_abs_error_pct_stroke"] == pytest.approx(0.5, rel=1e-9)
    assert m["rms_error_pct_stroke"] == pytest.approx(0.5, rel=1e-9)
    assert m["max_abs_error_pct"] == pytest.approx(4.0, rel=1e-6)
    # a translated y_d-loop has no width: the hysteresis ratio is 0
    assert m["hysteresis_ratio"] == pytest.approx(0.0, abs=1e-12)


def test_tracking_gain_of_a_known_sinusoid():
    """Amplitude 0.5, lag 0.3 rad, an offset and a window of 7.3 periods: the fit returns
    0.5 exp(-0.3 j) exactly (no leakage, no offset bias)."""
    t = np.arange(0.0, 7.3 / 13.0, 1e-4)
    w = 2 * np.pi * 13.0
    y_d = 2.0 * np.sin(w * t)
    y = 1.0 * np.sin(w * t - 0.3) + 5.0
    assert S.tracking_gain(t, y_d, y, 13.0) == pytest.approx(0.5 * np.exp(-0.3j), abs=1e-12)


def test_minus_3db_of_a_first_order_closed_loop():
    """Continuous first order 1 / (1 + j f / f_c): -3 dB at f_c (to within the bisection);
    and a discrete loop L = k / (z - 1) through :func:`complementary_gain`: T = k / (z - 1 + k),
    whose |T| = M g0 (M = 10^(-3/20), g0 its 1 Hz gain) at
    cos(w Ts) = (1 + (1 - k)^2 - k^2 / (M g0)^2) / (2 (1 - k))."""
    import control
    f_c = 37.0
    f3, g0, _ = S.minus_3db_hz(lambda f: 1.0 / (1.0 + 1j * f / f_c), S.BANDWIDTH_GRID_HZ)
    # the 1 Hz value is itself below 1: the threshold is 3 dB under it, just above f_c
    exact = f_c * np.sqrt((1.0 + (1.0 / f_c) ** 2) / S.MINUS_3DB ** 2 - 1.0)
    assert f3 == pytest.approx(exact, rel=2e-3) and g0 < 1.0
    Ts, k = 1e-4, 0.05
    L = control.tf([k], [1.0, -1.0], Ts)
    ft, g0, _ = S.minus_3db_hz(lambda f: S.complementary_gain(L, f, Ts), S.BANDWIDTH_GRID_HZ,
                               refine=20)
    assert g0 == pytest.approx(1.0, abs=1e-4)
    c = (1.0 + (1.0 - k) ** 2 - k ** 2 / (S.MINUS_3DB * g0) ** 2) / (2.0 * (1.0 - k))
    assert ft == pytest.approx(np.arccos(c) / (2 * np.pi * Ts), rel=1e-6)
    # never falling 3 dB on the grid: NaN, not the grid's end
    assert np.isnan(S.minus_3db_hz(lambda f: 1.0, S.BANDWIDTH_GRID_HZ)[0])


def test_measured_bandwidth_agrees_with_the_linear_loop():
    """Two paths: stepped sines in the sampled loop (hysteresis, noise, converters, slew)
    and T = L / (1 + L) of the linearised loop, for the controllers whose reference enters
    through the error only (their Y/Y_d is T): within BANDWIDTH_AGREE."""
    rows = S.bandwidth_table(1, controllers=S.TRACKING_IS_T, quick=True)
    for r in rows:
        assert r["t_is_tracking"]
        assert r["bandwidth_hz"] == pytest.approx(r["t_bandwidth_hz"], rel=S.BANDWIDTH_AGREE)


def test_step_metrics_of_a_first_order_response():
    tau = 0.01
    steps = Steps(times=(0.0, 1.0), levels=(10.0, -10.0), rise_time=1e-9)
    t = np.linspace(0.0, 2.0, 200001)
    y = np.where(t < 1.0, 10.0 * (1 - np.exp(-t / tau)),
                 10.0 - 20.0 * (1 - np.exp(-(t - 1.0) / tau)))
    settle, over = S.step_metrics(t, y, steps)
    assert settle == pytest.approx(tau * math.log(100.0), rel=1e-3)
    assert over == 0.0


def test_cli_refuses_to_overwrite_and_bad_scheduler(tmp_path, capsys):
    (tmp_path / "summary.md").write_text("mine")
    assert main(["benchmark", "--out", str(tmp_path), "--quick"]) == 2
    assert "exists" in capsys.readouterr().err
    assert (tmp_path / "summary.md").read_text() == "mine"
    assert main(["benchmark", "--out", str(tmp_path / "new"), "--quick",
                 "--scheduler", "bogus"]) == 2
    assert capsys.readouterr().err.startswith("error: scheduler")


def test_dask_cluster_gives_the_same_table(quick_run):
    distributed = pytest.importorskip("dask.distributed")
    doc = json.loads((quick_run / "results.json").read_text())
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        rows = S.run_suite(quick=True, scheduler=cluster.scheduler_address)
    assert S._json_safe(rows) == doc["rows"]


def test_worst_over_corners_keeps_the_earliest_divergence():
    ok = {"diverged": False, "max_abs_error_um": 1.0, "oscillating": False}
    div = {"diverged": True, "max_abs_error_um": None, "oscillating": True, "diverged_at_s": 0.7}
    div2 = dict(div, diverged_at_s=0.4)
    w = S._worst([ok, div, div2])
    assert w["diverged"] and w["diverged_at_s"] == 0.4 and w["corners_diverged"] == 2
    assert w["max_abs_error_um"] is None
    w = S._worst([div, ok])
    assert w["diverged_at_s"] == 0.7 and w["corners_diverged"] == 1
    assert S._worst([ok, ok])["max_abs_error_um"] == 1.0


@pytest.mark.parametrize("signal", [Sine(80.0, 0.1), Sine(40.0, 10.0)], ids=["0.1Hz", "10Hz"])
def test_ideal_condition_is_the_continuous_law_to_first_order(signal):
    """The ideal condition runs the digital corrected law at 100 kHz, not its continuous
    form. How far apart: the continuous law (ode5, same gains) is exact on the nominal model,
    so the gap to it is the digital law's whole error; it falls as Ts^1 (ZOH of y and u,
    Euler step of u, pole-matched inner loop: all first order), slope within ±0.15."""
    from piezoloop import digital, simulate

    t_end = 2.0
    cont = simulate(1, t_end=t_end, dt=1e-5, gains=digital.DIGITAL_GAINS, reference=signal,
                    initial=S.REST, warn=False)
    late = cont.t >= 1.0
    assert np.max(np.abs(cont.y - cont.y_d)[late]) < 1e-9
    sample_times = (1e-4, 5e-5, 2e-5, S.IDEAL["sample_time"])
    gaps = []
    for Ts in sample_times:
        r = simulate(1, t_end=t_end, sample_time=Ts, delay_samples=0, reference=signal,
                     initial=S.REST, warn=False)
        k = int(round(Ts / 1e-5))
        gaps.append(np.max(np.abs(r.y - cont.y[::k])[r.t >= 1.0]))
    slope = np.polyfit(np.log(sample_times), np.log(gaps), 1)[0]
    assert abs(slope - 1.0) < 0.15
    # at 100 kHz the gap is the ideal row's error: 1/Ts^1 below the 10 kHz one
    assert gaps[-1] < gaps[0] * (sample_times[-1] / sample_times[0]) ** 0.85


def _marg(corrected, best):
    return {"corrected_um": corrected, "best_baseline_um": best,
            "ratio": best / corrected if corrected else 0.0}


def test_tally_counts_a_tie_by_the_difference_not_by_the_baselines_size():
    # the baseline under 1 nm but the corrected law 4x worse: a loss, not a tie (the old
    # sentence counted it as a tie); a loss by 0.5 nm on 0.1 µm and by 4 % are ties
    marg = [_marg(0.004, 0.0008), _marg(0.1005, 0.1), _marg(0.104, 0.1),
            _marg(0.2, 0.1), _marg(0.05, 0.1)]
    assert S.tally(marg) == (1, 2, 2)


def test_tally_of_a_diverged_corrected_law_is_a_loss():
    assert S.tally([{"corrected_um": None, "best_baseline_um": 0.1, "ratio": 0.0}]) == (0, 0, 1)


def test_loop_table_analyses_the_gains_the_rows_run_with():
    """Each controller's loop-table entry (and the bandwidth table's linear loop) carries
    the gains of its rows: corrected-notch the set's NOTCH_GAINS_BY_SET (not the kind's
    default NOTCH_GAINS), the baselines the tuning ``simulate`` derives in the realistic
    condition. Checked against what a realistic row's scenario holds, on sets 1 and 2
    (whose corrected-notch gains differ from each other and from the default)."""
    from piezoloop import digital

    case = S.Case("sine 10 Hz", Sine(40.0, 10.0), 0.01, "sine", 10.0)
    assert digital.NOTCH_GAINS_BY_SET[2] != digital.NOTCH_GAINS_BY_SET[1]
    for set_no in (1, 2):
        table = {r["controller"]: r for r in S.loop_table(set_no)}
        assert set(table) == set(S.LAWS) | {"pi", "pi-notch", "feedforward-pi"}
        for c, entry in table.items():
            g = S.run_one(c, case, "realistic", set_no, metrics_from=0.0).scenario.gains
            assert entry["gains"] == (g._asdict() if c in S.LAWS else g.summary()), (c, set_no)
        assert table["corrected-notch"]["gains"] != digital.NOTCH_GAINS._asdict()
    # the linear loop behind the bandwidth table's T is the loop table's loop
    from piezoloop import analysis
    R = digital.REALISTIC
    L = S.predicted_loop("corrected-notch", 1)
    ref = analysis.loop(S.TABLE_I[1], digital.NOTCH_GAINS_BY_SET[1], R["sample_time"],
                        R["delay_samples"], R["modes"], creep=R["creep"],
                        controller="corrected-notch").L
    z = np.exp(2j * math.pi * np.array([1.0, 50.0, 300.0]) * R["sample_time"])
    np.testing.assert_allclose([complex(L(x)) for x in z], [complex(ref(x)) for x in z])


def test_a_law_whose_gains_break_the_rule_does_not_contend():
    """The corrected law's DIGITAL_GAINS break the baselines' rule on set 2 (Ms 1.95 at its
    highest corner slope, 6.02) and meet it on sets 1 and 3; corrected-notch's per-set gains
    meet it everywhere. A set 2 row where the corrected law has the lowest error is not
    piezoloop's: the margin takes corrected-notch's."""
    assert [S.meets_rule("corrected", n) for n in (1, 2, 3)] == [True, False, True]
    assert all(S.meets_rule("corrected-notch", n) for n in (1, 2, 3))
    rows = [{"controller": c, "reference": "sine 1 Hz", "condition": "realistic", "plant": p,
             "status": "ok", "diverged": False, "max_abs_error_um": e}
            for p in ("set 1", "set 2")
            for c, e in (("corrected", 0.005), ("corrected-notch", 0.011), ("pi", 8.8),
                         ("feedforward-pi", 0.0063), ("published", 200.0))]
    m = {r["plant"]: r for r in S.margins(rows)}
    assert m["set 1"]["law"] == "corrected" and m["set 1"]["ratio"] > 1.0
    assert m["set 2"]["law"] == "corrected-notch" and m["set 2"]["corrected_um"] == 0.011
    assert S.tally([m["set 2"]]) == (0, 0, 1)
