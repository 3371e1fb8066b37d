"""Identification of the whole stage (issue 19) against the independent simulator of
``tests/stage_sim.py``: hysteresis, tau, two modes, one creep term, 10 nm noise, a 16-bit
ADC, at 20 kHz; the class choice of ``hysteresis="auto"``; records that cannot inform what
is asked."""

import math

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import _stage_kernels as SK
from piezoloop.excite import stage_excitation
from piezoloop.models import GeneralizedBoucWen, PrandtlIshlinskii
from piezoloop.params import PiezoloopError, PlantParams
from piezoloop.stage_identification import stage_output

from stage_sim import quantize, stage_response

TRUE = PlantParams(d_p=1.0773, A_bw=0.40648, B_bw=0.00833, G_bw=0.00833, tau=1e-3)
MODES = ((1000.0, 0.02), (3000.0, 0.04))
CREEP = ((0.03, 2.0),)
NOISE_UM = 0.01
DAC = (16, -150.0, 150.0)


@pytest.fixture(scope="module")
def experiment():
    t, u, segments = stage_excitation(rate=20_000.0)
    u = quantize(u, *DAC)
    y_clean = stage_response(t, u, hysteresis=("bouc-wen",) + tuple(TRUE[:4]), tau=TRUE.tau,
                             modes=MODES, creep=CREEP, adc_bits=None)
    return t, u, y_clean, segments


def record(experiment, seed):
    t, u, y_clean, _ = experiment
    y = y_clean + np.random.default_rng(seed).normal(0.0, NOISE_UM, y_clean.size)
    return t, u, quantize(y, 16, -100.0, 100.0)


class _Identified(dict):
    """``results[seed]``: the identification of that seed's record, fitted on first use (make
    test runs seed 1; seeds 2 and 3 run in the slow tier, tests/conftest.py)."""

    def __init__(self, experiment):
        super().__init__()
        self.experiment = experiment

    def __missing__(self, seed):
        self[seed] = pl.identify(*record(self.experiment, seed), modes=2, creep=1, seed=0)
        return self[seed]


@pytest.fixture(scope="module")
def results(experiment):
    return _Identified(experiment)


def test_fit_model_agrees_with_the_independent_simulator(experiment):
    """Two routes to the noise-free record: RK4 of the ODEs (tests) and the exact hold."""
    t, u, y_clean, _ = experiment
    y = stage_output(t, u, TRUE, TRUE.tau, MODES, CREEP)
    # µm, on a 110 µm record: 8 nm at most, in the ms after the 80 V step down (v taken
    # linear within a sample where h bends through 0), 1e-6 µm elsewhere
    assert np.max(np.abs(y - y_clean)) < NOISE_UM
    assert np.sqrt(np.mean((y - y_clean) ** 2)) < 1e-4


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_recovers_the_stage(results, seed):
    r = results[seed]
    for name in ("d_p", "A_bw", "B_bw", "G_bw", "tau"):
        assert getattr(r.params, name) == pytest.approx(getattr(TRUE, name), rel=0.01), name
    assert len(r.modes) == 2 and len(r.creep) == 1
    for m, (f, zeta) in zip(r.modes, MODES):
        assert m.f_hz == pytest.approx(f, rel=0.005)
        assert m.zeta == pytest.approx(zeta, rel=0.10)
    (c,) = r.creep
    assert c.gain == pytest.approx(CREEP[0][0], rel=0.10)
    assert c.time_constant_s == pytest.approx(CREEP[0][1], rel=0.20)
    assert abs(r.y_offset) < 0.01


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_residual_is_the_noise_and_errors_are_sized(results, seed):
    r = results[seed]
    lsb = 200.0 / (2 ** 16 - 1)
    noise = math.sqrt(NOISE_UM ** 2 + lsb ** 2 / 12)
    assert r.metrics["rmse_um"] == pytest.approx(noise, rel=0.05)
    assert r.validation_metrics["rmse_um"] == pytest.approx(noise, rel=0.10)
    # the truth within 5 standard errors (they assume white residuals, which these are)
    truth = dict(TRUE._asdict(), mode_1_f_hz=MODES[0][0], mode_1_zeta=MODES[0][1],
                 mode_2_f_hz=MODES[1][0], mode_2_zeta=MODES[1][1],
                 creep_1_gain=CREEP[0][0], creep_1_time_constant_s=CREEP[0][1])
    fitted = dict(r.params._asdict(), **{f"mode_{j + 1}_{k}": getattr(m, a)
                                         for j, m in enumerate(r.modes)
                                         for k, a in (("f_hz", "f_hz"), ("zeta", "zeta"))},
                  creep_1_gain=r.creep[0].gain, creep_1_time_constant_s=r.creep[0].time_constant_s)
    for name, value in truth.items():
        se = r.standard_errors[name]
        assert 0 < se and abs(fitted[name] - value) < 5 * se + 1e-12 * abs(value), name


def test_stage_file_is_a_scenario_file(results, tmp_path):
    """The stage file's [plant] and [stage] are read by the scenario loader as they stand."""
    from piezoloop.io import save_toml
    from piezoloop.scenario import load_scenario

    r = results[1]
    d = r.to_toml_dict()
    assert d["plant"]["kind"] == "bouc-wen"
    assert d["identification"]["standard_errors"]["mode_1_f_hz"] > 0
    path = tmp_path / "stage.toml"
    save_toml(dict(d, run={"sample_time": 1e-4, "t_end": 0.5}), path)
    kw = load_scenario(path).simulate_kwargs()
    assert np.ravel(kw["modes"]).tolist() == pytest.approx(np.ravel(r.modes).tolist(), rel=1e-12)
    assert np.ravel(kw["creep"]).tolist() == pytest.approx(np.ravel(r.creep).tolist(), rel=1e-12)
    assert kw["params"] == r.params


def _short(rate=10_000.0, **kw):
    opts = dict(rate=rate, hysteresis_s=8.0, mode_s=0.0, creep_s=0.0)
    opts.update(kw)
    t, u, _ = stage_excitation(**opts)
    return t, quantize(u, *DAC)


GBW = GeneralizedBoucWen(d_p=1.0773, A_bw=0.40648, B_bw=0.01, G_bw=0.006, beta_2=0.0015,
                         beta_3=-0.001, beta_4=-0.0005, beta_5=0.0005, beta_6=0.0003, tau=1e-3)
"""A bounded generalized set (``GBW.boundedness()``) whose betas move the loop by ~0.1 µm:
the Bouc-Wen fit of its record leaves 0.05 µm held out against the 0.01 µm noise."""


@pytest.mark.parametrize("truth", ["bouc-wen", "generalized-bouc-wen", "prandtl-ishlinskii"])
def test_auto_recognises_the_class(truth):
    t, u = _short()
    if truth == "bouc-wen":
        hyst = ("bouc-wen",) + tuple(TRUE[:4])
    elif truth == "generalized-bouc-wen":
        hyst = ("generalized-bouc-wen",) + tuple(GBW[:9])
    else:
        # a PI stage whose plays sit off the fit's threshold grid (i u_max / 10)
        hyst = ("prandtl-ishlinskii", (0.0, 13.0, 37.0, 71.0), (0.75, 0.25, 0.2, 0.15))
    y = stage_response(t, u, hysteresis=hyst, tau=1e-3, adc_bits=None)
    y = y + np.random.default_rng(5).normal(0.0, NOISE_UM, y.size)
    r = pl.identify(t, u, y, hysteresis="auto")
    assert r.hysteresis == truth
    rows = {c["hysteresis"]: c for c in r.candidates}
    assert set(rows) == {"bouc-wen", "generalized-bouc-wen", "prandtl-ishlinskii"}
    held = {k: c["validation_rmse_um"] for k, c in rows.items()}
    if truth == "bouc-wen":
        # nested: the generalized fit reaches the same noise floor, and the rule keeps the
        # smaller class because the larger one gains less than AUTO_TOLERANCE
        assert held["generalized-bouc-wen"] == pytest.approx(held["bouc-wen"], rel=0.01)
        assert held["bouc-wen"] < 0.8 * held["prandtl-ishlinskii"]
    elif truth == "generalized-bouc-wen":
        assert held["generalized-bouc-wen"] < 0.5 * held["bouc-wen"]
        assert held["generalized-bouc-wen"] == pytest.approx(NOISE_UM, rel=0.05)
        assert isinstance(r.params, GeneralizedBoucWen)
    else:
        assert held["prandtl-ishlinskii"] < 0.8 * min(held["bouc-wen"],
                                                       held["generalized-bouc-wen"])
    with pytest.raises(PiezoloopError, match="hysteresis must be one of"):
        pl.identify(t, u, y, hysteresis="preisach", creep=1)


def test_generalized_samples_kernel():
    """Exact jumps of (G1) against RK4 in u of the model's NumPy rate, against the
    independent simulator's own (G1), and with zero betas against the Bouc-Wen kernel."""
    from stage_sim import _generalized_fine

    t, u = _short(rate=1_000.0)
    b = tuple(GBW[1:9])
    h = SK.generalized_bouc_wen_samples(u, *b, np.empty_like(u))
    h_py = SK.generalized_bouc_wen_samples.py_func(u, *b, np.empty_like(u))
    assert np.max(np.abs(h - h_py)) < 1e-12
    h_sim = _generalized_fine(u, 32, *b[:3], np.array(b[3:]))[::64]
    assert np.max(np.abs(h - h_sim)) < 1e-4 and np.max(np.abs(h)) > 10.0
    # RK4 in u of models.GeneralizedBoucWen.rate (dh/du = rate / u_dot), 50 steps a sample,
    # on the first 0.5 s
    m, n = 50, 500
    hh, ref = 0.0, [0.0]
    for k in range(n):
        du = (u[k + 1] - u[k]) / m

        def f(hv, uv):
            return float(GBW.rate(hv, uv, np.sign(du))) * np.sign(du) if du else 0.0

        for i in range(m):
            uv = u[k] + i * du
            k1 = f(hh, uv)
            k2 = f(hh + 0.5 * du * k1, uv + 0.5 * du)
            k3 = f(hh + 0.5 * du * k2, uv + 0.5 * du)
            k4 = f(hh + du * k3, uv + du)
            hh += du * (k1 + 2 * k2 + 2 * k3 + k4) / 6
        ref.append(hh)
    assert np.max(np.abs(h[:n + 1] - np.array(ref))) < 1e-4
    zero = SK.generalized_bouc_wen_samples(u, *b[:3], 0.0, 0.0, 0.0, 0.0, 0.0, np.empty_like(u))
    bw = SK.bouc_wen_samples(u, *b[:3], np.empty_like(u))
    assert np.max(np.abs(zero - bw)) < 1e-12


def test_recovers_a_generalized_stage():
    """The issue's stage record (two modes, creep, noise, converters) with a generalized
    Bouc-Wen hysteresis: every field within 1 % (measured: 0.7 % worst, beta_6, seed 1),
    the truth within 5 standard errors."""
    t, u, _ = stage_excitation(rate=20_000.0)
    u = quantize(u, *DAC)
    y = stage_response(t, u, hysteresis=("generalized-bouc-wen",) + tuple(GBW[:9]),
                       tau=GBW.tau, modes=MODES, creep=CREEP, adc_bits=None)
    y = quantize(y + np.random.default_rng(1).normal(0.0, NOISE_UM, y.size), 16, -100.0, 100.0)
    r = pl.identify(t, u, y, hysteresis="generalized-bouc-wen", modes=2, creep=1)
    assert r.hysteresis == "generalized-bouc-wen" and r.params.n_bw == 1.0
    for name in GBW._fields:
        if name == "n_bw":
            continue
        value = getattr(GBW, name)
        fitted = getattr(r.params, name)
        assert fitted == pytest.approx(value, rel=0.01), name
        assert abs(fitted - value) < 5 * r.standard_errors[name], name
    for m, (f, zeta) in zip(r.modes, MODES):
        assert m.f_hz == pytest.approx(f, rel=0.005)
        assert m.zeta == pytest.approx(zeta, rel=0.10)
    assert r.creep[0].gain == pytest.approx(CREEP[0][0], rel=0.10)
    assert r.creep[0].time_constant_s == pytest.approx(CREEP[0][1], rel=0.20)
    lsb = 200.0 / (2 ** 16 - 1)
    assert r.validation_metrics["rmse_um"] == pytest.approx(
        math.sqrt(NOISE_UM ** 2 + lsb ** 2 / 12), rel=0.05)
    # the stage file names the class and the scenario loader reads it back
    from piezoloop.models import KINDS
    d = r.to_toml_dict()["plant"]
    assert KINDS[d.pop("kind")](**d) == r.params


def test_bad_records_name_what_is_missing():
    t, u = _short()
    y = stage_response(t, u, hysteresis=("bouc-wen",) + tuple(TRUE[:4]), tau=1e-3,
                       modes=MODES[:1], adc_bits=None)
    with pytest.raises(PiezoloopError, match="creep=1 needs a creep segment"):
        pl.identify(t, u, y, creep=1)
    with pytest.raises(PiezoloopError, match="modes=1 needs a small-signal segment"):
        pl.identify(t, u, y, modes=1)
    # a clipped sensor
    with pytest.raises(PiezoloopError, match="clipped"):
        pl.identify(t, u, np.minimum(y, 0.9 * y.max()), modes=0, creep=0, hysteresis="auto")
    # a mode segment too short
    t2, u2 = _short(mode_s=0.1)
    y2 = stage_response(t2, u2, hysteresis=("bouc-wen",) + tuple(TRUE[:4]), tau=1e-3,
                        modes=MODES[:1], adc_bits=None)
    with pytest.raises(PiezoloopError, match="too short for modes=1"):
        pl.identify(t2, u2, y2, modes=1)


def test_a_mode_above_the_nyquist_frequency_is_refused():
    # 5 kHz sampling: the 3 kHz mode is above Nyquist (2.5 kHz), only 1 kHz shows
    t, u = _short(rate=5_000.0, mode_s=2.0)
    y = stage_response(t, u, hysteresis=("bouc-wen",) + tuple(TRUE[:4]), tau=1e-3,
                       modes=MODES, adc_bits=None)
    y = y + np.random.default_rng(2).normal(0.0, NOISE_UM, y.size)
    with pytest.raises(PiezoloopError, match="modes=2.*Nyquist frequency 2500 Hz"):
        pl.identify(t, u, y, modes=2)


def test_bouc_wen_samples_kernel():
    """Exact jumps against many RK4 substeps of the project's simulator and its py_func."""
    from piezoloop import _kernels as K

    t, u = _short(rate=2_000.0)
    h = SK.bouc_wen_samples(u, TRUE.A_bw, TRUE.B_bw, TRUE.G_bw, np.empty_like(u))
    h_py = SK.bouc_wen_samples.py_func(u, TRUE.A_bw, TRUE.B_bw, TRUE.G_bw, np.empty_like(u))
    x, h_rk = np.empty_like(t), np.empty_like(t)
    K.plant_response(t, u, K.bouc_wen_record(*TRUE), 0.0, 0.0, 64, x, h_rk)
    assert np.max(np.abs(h - h_py)) < 1e-12
    assert np.max(np.abs(h - h_rk)) < 1e-6


def test_dlti_kernel_matches_scipy():
    from scipy.signal import dlsim

    from piezoloop.stage_identification import discretise

    Phi, Gam, C, D = discretise(1e-3, MODES, CREEP, 1e-4)
    v = np.random.default_rng(0).normal(size=2000)
    out = np.empty_like(v)
    SK.dlti_response(Phi, Gam, C, D, v, out)
    _, ref, _ = dlsim((Phi, Gam[:, None], C[None, :], np.array([[D]]), 1e-4), v)
    assert np.max(np.abs(out - ref[:, 0])) < 1e-9


def test_controller_tuned_from_the_identified_stage_on_the_true_stage(results):
    """The issue's closed-loop target: tune on the identified stage (seed 1), run on the true
    one in the sampled loop at 10 kHz with the realistic sensor and amplifier."""
    from piezoloop.digital import REALISTIC

    r = results[1]
    tu = pl.tune(r, sample_time=1e-4, delay_samples=1, sensor=REALISTIC["sensor"],
                 amplifier=REALISTIC["amplifier"], uncertainty=0.2, baselines=False)
    assert tu.margins["worst_corner_peak_sensitivity"] <= 1.35
    run = pl.simulate(params=TRUE, model=r.params, modes=MODES, creep=CREEP, sample_time=1e-4,
                      delay_samples=1, sensor=REALISTIC["sensor"],
                      amplifier=REALISTIC["amplifier"], gains=tu.gains, t_end=10.0)
    assert run.metrics["max_abs_error_um"] < 0.02
    assert run.metrics["rms_error_um"] < 0.003


def test_cli_excite_stage_and_identify_stage(tmp_path, capsys):
    from cli_helpers import assert_one_error_line, call
    from piezoloop.io import save_columns

    exp = tmp_path / "exp.csv"
    rc, out, err = call(capsys, "excite", "--stage", "--rate", "5000", "--duration", "4",
                        "--mode-seconds", "1", "--creep-seconds", "2", "--out", exp)
    assert rc == 0, err
    for name in ("hysteresis", "modes", "creep"):
        assert any(line.split()[0] == name and "informs" in line for line in out.splitlines())
    data = np.genfromtxt(exp, delimiter=",", names=True)
    t, u = data["t"], data["u"]
    assert t.size == 5000 * (4 + 0.2 + 1 + 2) + 1
    # a record without holds: creep=1 is one error line naming the missing segment
    y = stage_response(t[:20001], u[:20001], hysteresis=("bouc-wen",) + tuple(TRUE[:4]),
                       tau=1e-3, adc_bits=None)
    rec = tmp_path / "rec.csv"
    save_columns({"t": t[:20001], "u": u[:20001], "y": y}, rec)
    line = assert_one_error_line(*call(capsys, "identify", rec, "--creep", "1"))
    assert "creep segment" in line
    assert_one_error_line(*call(capsys, "excite", "--creep-seconds", "3", "--out",
                                tmp_path / "x.csv"))


def test_cli_identifies_a_generalized_stage_into_a_scenario_file(tmp_path, capsys):
    """piezoloop identify --hysteresis generalized-bouc-wen: the stage file's [plant] is the
    fitted generalized model, and the scenario loader takes it as the plant."""
    from cli_helpers import call
    from piezoloop.io import save_columns
    from piezoloop.scenario import load_scenario

    t, u = _short()
    y = stage_response(t, u, hysteresis=("generalized-bouc-wen",) + tuple(GBW[:9]), tau=1e-3,
                       adc_bits=None)
    y = y + np.random.default_rng(3).normal(0.0, NOISE_UM, y.size)
    rec, out = tmp_path / "rec.csv", tmp_path / "stage.toml"
    save_columns({"t": t, "u": u, "y": y}, rec)
    rc, text, err = call(capsys, "identify", rec, "--hysteresis", "generalized-bouc-wen",
                         "--out", out)
    assert rc == 0, err
    assert "beta_6" in text
    p = load_scenario(out).simulate_kwargs()["params"]
    assert isinstance(p, GeneralizedBoucWen)
    for name in ("d_p", "A_bw", "B_bw", "beta_2", "tau"):
        assert getattr(p, name) == pytest.approx(getattr(GBW, name), rel=0.01), name


def test_held_input_model_agrees_with_the_independent_simulator_and_the_instrument():
    """hold="zoh": the fit's model of a staircase input (zero-order hold of the linear block,
    D = 0) against the independent simulator's RK4 under held levels and against the
    project's sampled plant (``SimulatedInstrument``, ideal converters); the linear-hold
    model of the same record is microns away, the mismatch the hold removes."""
    from piezoloop import digital
    from piezoloop.instruments import SimulatedInstrument

    t, u, _ = stage_excitation(rate=10_000.0, hysteresis_s=4.0, mode_s=1.0, creep_s=2.0)
    y_fit = stage_output(t, u, TRUE, TRUE.tau, MODES, CREEP, hold="zoh")
    y_sim = stage_response(t, u, hysteresis=("bouc-wen",) + tuple(TRUE[:4]), tau=TRUE.tau,
                           modes=MODES, creep=CREEP, adc_bits=None, hold="zoh")
    inst = SimulatedInstrument(TRUE, 1e-4, sensor=pl.Sensor(), amplifier=digital.Amplifier(),
                               modes=MODES, creep=CREEP, n_samples=t.size + 1)
    y_inst = inst.play(u, 1e-4)
    np.testing.assert_array_equal(inst.applied_voltage, u)
    assert np.max(np.abs(y_fit - y_sim)) < 1e-4          # µm, on a 110 µm record
    assert np.max(np.abs(y_fit - y_inst)) < 1e-9
    assert np.max(np.abs(stage_output(t, u, TRUE, TRUE.tau, MODES, CREEP) - y_sim)) > 1.0


def test_excite_on_the_simulated_instrument_then_identify_recovers_its_stage(tmp_path, capsys):
    """The chain of the issue: ``piezoloop excite --stage --instrument simulated`` at 20 kHz
    (set 1, the realistic sensor, 16-bit DAC, 10 V/ms amplifier, modes (1, 3 kHz, zeta 0.02),
    creep (0.03, 10 s)), then ``piezoloop identify rec.csv --modes 2 --creep 1``: the
    record holds the levels the slew-limited amplifier applied and says they were held
    (``# hold = zoh``); every parameter within the issue's tolerances, the residual the
    sensor's noise."""
    import tomllib

    from cli_helpers import call
    from piezoloop.digital import REALISTIC

    rec, out = tmp_path / "rec.csv", tmp_path / "stage.toml"
    rc, _, err = call(capsys, "excite", "--stage", "--instrument", "simulated", "--rate",
                      "20000", "--out", rec)
    assert rc == 0, err
    rc, _, err = call(capsys, "identify", rec, "--modes", "2", "--creep", "1", "--out", out)
    assert rc == 0, err
    d = tomllib.loads(out.read_text())
    truth = pl.TABLE_I[1]
    for name in ("d_p", "A_bw", "B_bw", "G_bw", "tau"):
        assert d["plant"][name] == pytest.approx(getattr(truth, name), rel=0.01), name
    for (f, zeta), (f_true, zeta_true) in zip(d["stage"]["modes"], REALISTIC["modes"]):
        assert f == pytest.approx(f_true, rel=0.005)
        assert zeta == pytest.approx(zeta_true, rel=0.10)
    ((g, T),) = d["stage"]["creep"]
    (g_true, T_true), = REALISTIC["creep"]
    assert g == pytest.approx(g_true, rel=0.10)
    assert T == pytest.approx(T_true, rel=0.20)
    sensor = REALISTIC["sensor"]
    noise = math.sqrt(sensor.noise_um ** 2 + sensor.quantum_um ** 2 / 12)
    assert d["identification"]["fit"]["rmse_um"] == pytest.approx(noise, rel=0.05)
    assert d["identification"]["validation"]["rmse_um"] == pytest.approx(noise, rel=0.05)


def test_a_slew_limited_experiment_is_played_as_commanded():
    """stage_excitation(slew_V_per_ms=10): the chirp's amplitude and the steps' rise stay
    under the amplifier's limit, so the realistic (10 V/ms) instrument applies what was
    commanded, to a quantum of its DAC; without the option it lags by tens of volts. A
    multi-sine that is itself too fast is refused, naming its segment."""
    from piezoloop.digital import REALISTIC
    from piezoloop.instruments import SimulatedInstrument

    kw = dict(rate=20_000.0, hysteresis_s=2.0, mode_s=1.0, creep_s=1.0)
    amp = REALISTIC["amplifier"]
    for slew, lag in ((10.0, 0.5 * amp.quantum_V), (None, 10.0)):
        t, u, _ = stage_excitation(slew_V_per_ms=slew, **kw)
        inst = SimulatedInstrument(pl.TABLE_I[1], 5e-5, n_samples=t.size + 1)
        inst.play(u, 5e-5)
        gap = np.max(np.abs(inst.applied_voltage - u))
        if slew is None:
            assert gap > lag
        else:
            assert np.max(np.abs(np.diff(u))) / 5e-5 <= 1e3 * slew
            assert gap <= lag + 1e-12
    with pytest.raises(PiezoloopError, match="hysteresis segment moves at .* V/ms"):
        stage_excitation(slew_V_per_ms=1.0, **kw)
