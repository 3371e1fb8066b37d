"""Scenario files: parsing, errors naming table and key, CLI overrides, equivalence with simulate.

A scenario file is an independent path to a run: the same run through
``simulate(...)`` keywords must give the same trajectory bit for bit.
"""

import math
import tomllib

import numpy as np
import pytest

from piezoloop import Gains, InitialConditions, PlantParams, TABLE_I, simulate
from piezoloop.cli.common import GAIN_FLAGS
from piezoloop.io import save_columns
from piezoloop.params import PiezoloopError
from piezoloop import digital, models
from piezoloop.digital import BASELINE_KINDS, DIGITAL_GAINS, REALISTIC, Amplifier, Sensor
from piezoloop.scenario import (
    CONDITIONS, SAMPLED_DEFAULTS, TABLES, ScenarioFile, load_scenario, parse_scenario, template,
)
from piezoloop.signals import Constant, MultiSine, Sampled, Sine, Steps, Triangle
from piezoloop.api import CONTROLLERS
from cli_helpers import assert_one_error_line, call

GOOD_TOML = "d_p = 1.0773\nA_bw = 0.40648\nB_bw = 0.00833\nG_bw = 0.00833\n"






def write(path, text):
    path.write_text(text)
    return path


def parse(text, source="s.toml"):
    return parse_scenario(tomllib.loads(text), source)


# --- the template --------------------------------------------------------------------------

def test_printed_template_states_the_library_defaults(capsys, tmp_path):
    rc, out, err = call(capsys, "scenario", "--template")
    assert rc == 0, err
    assert out == template()
    sf = load_scenario(write(tmp_path / "t.toml", out))
    assert sf == ScenarioFile()
    assert sf.reference == Sine(80.0, 0.1) and sf.gains == Gains()
    assert sf.initial == InitialConditions() and sf.plant == TABLE_I[1]


def test_printed_template_runs(capsys, tmp_path):
    rc, out, _ = call(capsys, "scenario", "--template")
    path = write(tmp_path / "t.toml", out)
    rc, out, err = call(capsys, "simulate", "--scenario", str(path), "--t-end", "0.05",
                        "--save", str(tmp_path / "r.npz"))
    assert rc == 0, err
    with np.load(tmp_path / "r.npz") as z:
        assert z["t_s"][-1] == pytest.approx(0.05) and np.all(np.isfinite(z["y_um"]))


ROUND_TRIP = {
    "template": template(),
    "multisine and model": """
        [plant]
        kind = "bouc-wen"
        d_p = 1.2
        A_bw = 0.5
        B_bw = 0.01
        G_bw = 0.002
        [model]
        set = 2
        [reference]
        kind = "multisine"
        amplitudes = [40.0, 20.0]
        frequencies = [0.5, 3.0]
        """,
    "steps, disturbances": """
        [reference]
        kind = "steps"
        times = [1.0, 3.0]
        levels = [40.0, -20.0]
        rise_time = 0.05
        [disturbance]
        x = 30.0
        [disturbance.h]
        kind = "triangle"
        amplitude = 5.0
        frequency = 2.0
        """,
    "open loop, run options": """
        [controller]
        kind = "open-loop"
        u_amplitude = 70.0
        u_frequency = 0.2
        [run]
        solver = "adaptive"
        t_end = 3.0
        record_dt = 0.01
        rtol = 1e-6
        """,
    "sampled": """
        [reference]
        kind = "sampled"
        t = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
        values = [0.0, 1.0, 4.0, 9.0, 16.0, 25.0, 36.0]
        """,
}


@pytest.mark.parametrize("text", list(ROUND_TRIP.values()), ids=list(ROUND_TRIP))
def test_to_dict_round_trips(text):
    import tomli_w
    sf = parse(text)
    again = parse_scenario(tomllib.loads(tomli_w.dumps(sf.to_dict())))
    assert again == sf


def test_scenario_command_prints_the_filled_in_file(capsys, tmp_path):
    path = write(tmp_path / "s.toml", ROUND_TRIP["steps, disturbances"])
    rc, out, err = call(capsys, "scenario", str(path))
    assert rc == 0, err
    assert parse(out) == load_scenario(path)


# --- every kind parses into the right object ---------------------------------------------------

@pytest.mark.parametrize("table, expected", [
    ('kind = "sine"\namplitude = 10.0\nfrequency = 2', Sine(10.0, 2.0)),
    ('kind = "multisine"\namplitudes = [40.0, 20.0]\nfrequencies = [0.5, 3.0]\noffset = 1',
     MultiSine((40.0, 20.0), (0.5, 3.0), offset=1.0)),
    ('kind = "triangle"\namplitude = 40\nfrequency = 0.5\nsmoothing = 0.1',
     Triangle(40.0, 0.5, smoothing=0.1)),
    ('kind = "steps"\ntimes = [1, 3]\nlevels = [40, -20]\nrise_time = 0.05\ninitial = 2',
     Steps((1.0, 3.0), (40.0, -20.0), 0.05, initial=2.0)),
    ('kind = "constant"\nvalue = 12.5', Constant(12.5)),
    ('kind = "sampled"\nt = [0, 1, 2, 3, 4, 5]\nvalues = [0, 1, 0, -1, 0, 1]',
     Sampled([0, 1, 2, 3, 4, 5], [0, 1, 0, -1, 0, 1])),
])
def test_reference_kinds_parse_into_signal_objects(table, expected):
    sf = parse("[reference]\n" + table)
    assert type(sf.reference) is type(expected) and sf.reference == expected
    assert sf.simulate_kwargs()["reference"] == expected


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_file_reference_is_read_relative_to_the_scenario(tmp_path, suffix):
    t = np.linspace(0.0, 4.0, 401)
    cols = {"time": t, "y_d_um": 30.0 * np.sin(2 * np.pi * 0.5 * t)}
    (tmp_path / "data").mkdir()
    save_columns(cols, tmp_path / "data" / f"ref{suffix}")
    path = write(tmp_path / "s.toml", f'[reference]\nkind = "file"\npath = "data/ref{suffix}"\n'
                                      'column = "y_d_um"\ntime_column = "time"\n')
    assert load_scenario(path).reference == Sampled(t, cols["y_d_um"])


def test_disturbance_tables_and_numbers():
    sf = parse('[disturbance]\nx = 30\n[disturbance.h]\nkind = "sine"\namplitude = 25\n'
               'frequency = 0.5\n')
    kw = sf.simulate_kwargs()
    assert kw["disturbance_x"] == 30.0 and kw["disturbance_h"] == Sine(25.0, 0.5)
    assert kw["disturbance"] == "none"
    assert parse('[disturbance]\nname = "paper"').simulate_kwargs()["disturbance"] == "paper"


def test_plant_tables(tmp_path):
    write(tmp_path / "p.toml", GOOD_TOML + "tau = 0.002\n")
    sf = load_scenario(write(tmp_path / "s.toml", '[plant]\nfile = "p.toml"\n[model]\nset = 3\n'))
    assert sf.plant == TABLE_I[1]._replace(tau=0.002) and sf.set_number is None
    assert sf.model == TABLE_I[3]
    kw = sf.simulate_kwargs()
    assert kw["params"] == sf.plant and "set" not in kw and kw["model"] == TABLE_I[3]
    sf = parse('[plant]\nd_p = 2.0\nA_bw = 0.5\nB_bw = 0.01\nG_bw = 0.0')
    assert sf.plant == PlantParams(2.0, 0.5, 0.01, 0.0) and sf.set_number is None


# --- errors: one line naming the file, the table and the key ------------------------------------

UNKNOWN_KEY = {
    "plant": "[plant]\nset = 1\ncolour = 3\n",
    "model": "[model]\nd_p = 1\nA_bw = 1\nB_bw = 0\nG_bw = 0\ncolour = 3\n",
    "controller": "[controller]\ncolour = 3\n",
    "reference": '[reference]\nkind = "sine"\namplitude = 1\nfrequency = 1\ncolour = 3\n',
    "disturbance": "[disturbance]\ncolour = 3\n",
    "disturbance.x": '[disturbance.x]\nkind = "constant"\nvalue = 1\ncolour = 3\n',
    "initial": "[initial]\ncolour = 3\n",
    "run": "[run]\ncolour = 3\n",
    "sensor": "[run]\nsample_time = 1e-4\n[sensor]\ncolour = 3\n",
    "amplifier": "[run]\nsample_time = 1e-4\n[amplifier]\ncolour = 3\n",
    "stage": "[run]\nsample_time = 1e-4\n[stage]\ncolour = 3\n",
    "identification": "[identification]\ncolour = 3\n",
}


@pytest.mark.parametrize("table", list(UNKNOWN_KEY))
def test_unknown_key_names_key_and_table(capsys, tmp_path, table):
    path = write(tmp_path / "scenario.toml", UNKNOWN_KEY[table])
    rc, out, err = call(capsys, "simulate", "--scenario", str(path))
    assert_one_error_line(rc, out, err)
    assert f"[{table}] unknown key 'colour' (known: " in err and str(path) in err


def test_every_table_has_an_unknown_key_test():
    assert set(TABLES) <= set(UNKNOWN_KEY)


def test_unknown_table_and_top_level_key(capsys, tmp_path):
    for text, what in (("[referense]\nkind = 1\n", "table 'referense'"),
                       ("t_end = 3\n", "top-level key 't_end'")):
        rc, out, err = call(capsys, "simulate", "--scenario",
                            str(write(tmp_path / "s.toml", text)))
        assert_one_error_line(rc, out, err)
        assert what in err and "known tables: plant" in err


@pytest.mark.parametrize("text, words", [
    ('[run]\nt_end = "ten"\n', ["[run]", "t_end", "a number", "a string"]),
    ("[plant]\nset = 1.5\n", ["[plant]", "set", "an integer"]),
    ('[reference]\nkind = "multisine"\namplitudes = [1, "a"]\nfrequencies = [1, 2]\n',
     ["[reference]", "amplitudes", "an array of numbers"]),
    ("[controller]\ntheta = true\n", ["[controller]", "theta", "a number", "a boolean"]),
    ("[initial]\nx = [1]\n", ["[initial]", "x", "a number", "an array"]),
    ("run = 3\n", ["[run]", "must be a table"]),
    ('[run]\nsolver = "rk45"\n', ["[run]", "solver", "'ode5'"]),
    ('[controller]\nkind = "pid"\n', ["[controller]", "kind", "'corrected'"]),
    ('[reference]\namplitude = 3\n', ["[reference]", "missing key 'kind'"]),
    ('[reference]\nkind = "sine"\namplitude = 3\n', ["[reference]", "missing key 'frequency'"]),
    ('[reference]\nkind = "sine"\namplitude = 3\nfrequency = -1\n', ["[reference]",
                                                                     "frequency", "> 0"]),
    ('[reference]\nkind = "steps"\ntimes = [1, 1.01]\nlevels = [1, 2]\nrise_time = 0.1\n',
     ["[reference]", "overlap"]),
    ("[controller]\ntheta = 0\n", ["[controller]", "theta"]),
    ("[plant]\nset = 7\n", ["[plant]", "set"]),
    ("[plant]\nd_p = 1\nA_bw = 1\nB_bw = 0\n", ["[plant]", "missing key 'G_bw'"]),
    ("[plant]\nd_p = 1\nA_bw = 1\nB_bw = 0\nG_bw = 0\ntau = 0\n", ["[plant]", "tau"]),
    ('[disturbance]\nname = "paper"\nx = 3\n', ["[disturbance]", "not both"]),
    ('[disturbance]\nname = "wind"\n', ["[disturbance]", "name", "'paper'"]),
    ("[run]\ndt = 0\n", ["[run]", "dt"]),
    ('[reference]\nkind = "file"\npath = "nope.csv"\ncolumn = "y"\n', ["[reference]",
                                                                       "nope.csv"]),
    ("[run]\nt_end = = 2\n", ["not valid TOML", "line 2"]),
])
def test_bad_values_give_one_error_line_naming_them(capsys, tmp_path, text, words):
    path = write(tmp_path / "scenario.toml", text)
    rc, out, err = call(capsys, "simulate", "--scenario", str(path))
    assert_one_error_line(rc, out, err)
    for word in words:
        assert word in err, (word, err)


def test_missing_scenario_file_and_bare_scenario_command(capsys, tmp_path):
    rc, out, err = call(capsys, "simulate", "--scenario", str(tmp_path / "none.toml"))
    assert_one_error_line(rc, out, err)
    assert "not found" in err
    assert_one_error_line(*call(capsys, "scenario"))


# --- runs ------------------------------------------------------------------------------------

def test_set_1_scenario_is_bit_for_bit_simulate_set_1(tmp_path):
    sf = load_scenario(write(tmp_path / "s.toml", "[plant]\nset = 1\n[run]\nt_end = 1.0\n"))
    a = sf.run()
    b = simulate(set=1, t_end=1.0)
    assert np.array_equal(a.y, b.y) and np.array_equal(a.u, b.u)


def test_command_line_options_override_the_file(capsys, tmp_path):
    path = write(tmp_path / "s.toml", "[controller]\nkappa_1 = 400.0\ntheta = 80.0\n"
                                      "[run]\nt_end = 3.0\n[initial]\nx = 1.0\n")
    out = tmp_path / "r.npz"
    rc, _, err = call(capsys, "simulate", "--scenario", str(path), "--t-end", "0.5",
                      "--kappa1", "600", "--x0", "2", "--save", str(out))
    assert rc == 0, err
    # the file's theta stays; t_end, kappa_1 and x come from the command line
    expected = simulate(set=1, t_end=0.5, kappa_1=600.0, theta=80.0,
                        initial=InitialConditions(x=2.0))
    with np.load(out) as z:
        assert np.array_equal(z["y_um"], expected.y) and np.array_equal(z["u_V"], expected.u)


def test_named_and_table_disturbances_agree(tmp_path):
    paper = parse('[disturbance]\nname = "paper"\n[run]\nt_end = 0.5\n').run()
    tables = parse(f'[disturbance]\nx = 30.0\n[disturbance.h]\nkind = "sine"\n'
                   f'amplitude = 25.0\nfrequency = {1 / (2 * math.pi)!r}\n'
                   '[run]\nt_end = 0.5\n').run()
    np.testing.assert_allclose(tables.y, paper.y, rtol=0, atol=1e-9)


def test_open_loop_amplitude_from_the_file():
    r = parse('[controller]\nkind = "open-loop"\nu_amplitude = 50.0\n[run]\nt_end = 0.2\n').run()
    assert r.scenario.u_amplitude == 50.0 and np.max(np.abs(r.u)) <= 50.0


# --- the CLI is generated from the blocks ---------------------------------------------------

def test_cli_choices_and_gain_flags_come_from_the_blocks():
    from piezoloop.cli import cli
    params = {p.name: p for p in cli.get_command(None, "simulate").params}
    from piezoloop.digital import SAMPLED_ONLY_LAW_KINDS
    assert list(params["controller"].type.choices) == (list(CONTROLLERS)
                                                       + list(SAMPLED_ONLY_LAW_KINDS)
                                                       + list(BASELINE_KINDS))
    assert params["sample_time"].opts == ["--sample-time"] and params["sample_time"].default == 0
    assert params["delay_samples"].default == SAMPLED_DEFAULTS["delay_samples"] == 1
    assert list(params["condition"].type.choices) == list(CONDITIONS) == ["realistic"]
    legacy = {"k_1": "--k1", "k_2": "--k2", "kappa_1": "--kappa1", "theta": "--theta",
              "kappa_I": "--kappa-i", "lambda_": "--lambda", "b_min": "--b-min",
              "h_sat": "--h-sat", "dither_V": "--dither-v", "dither_hz": "--dither-hz",
              "b_warn": "--b-warn"}
    assert {k: GAIN_FLAGS[k] for k in legacy} == legacy
    from piezoloop.params import INTERNAL_MODEL_FIELDS
    for name, value in Gains()._asdict().items():
        if name in INTERNAL_MODEL_FIELDS:       # the sampled laws' only: no continuous law's
            assert name not in params
            continue
        assert params[name].opts == [GAIN_FLAGS[name]] and params[name].default == value
        assert params[name].help


def test_unknown_keyword_is_refused_by_the_library():
    with pytest.raises(PiezoloopError, match="colour"):
        parse("[run]\ncolour = 1\n")


def test_params_file_h0_and_y_offset_reach_the_run(tmp_path):
    write(tmp_path / "p.toml", GOOD_TOML + "h0 = 1.5\ny_offset = 2.0\n")
    sf = load_scenario(write(tmp_path / "s.toml", '[plant]\nfile = "p.toml"\n[run]\nt_end = 0.3\n'))
    assert sf.initial.h == 1.5 and sf.y_offset == 2.0
    assert parse_scenario(tomllib.loads(__import__("tomli_w").dumps(sf.to_dict()))) == sf
    from piezoloop.api import make_scenario, run, with_sensor_offset
    expected = run(with_sensor_offset(make_scenario(params=TABLE_I[1],
                                                    initial=InitialConditions(h=1.5)), 2.0),
                   t_end=0.3)
    assert np.array_equal(sf.run().y, expected.y)
    # [initial] h wins over the file's h0
    sf = load_scenario(write(tmp_path / "s.toml", '[plant]\nfile = "p.toml"\n[initial]\nh = 0.5\n'))
    assert sf.initial.h == 0.5


# --- any plant model, any reference: the scenario is simulate() bit for bit -------------------

def same_run(a, b):
    assert np.array_equal(a.t, b.t) and np.array_equal(a.y, b.y) and np.array_equal(a.u, b.u)


PI_PLANT = models.PrandtlIshlinskii(thresholds=(0.0, 10.0, 35.0), weights=(0.6, 0.3, 0.2))
GBW_PLANT = models.GeneralizedBoucWen(d_p=1.0773, A_bw=0.40648, B_bw=0.00833, G_bw=0.00833,
                                      n_bw=1.2)


@pytest.mark.parametrize("plant, table", [
    (PI_PLANT, '[plant]\nkind = "prandtl-ishlinskii"\nthresholds = [0.0, 10.0, 35.0]\n'
               'weights = [0.6, 0.3, 0.2]\n'),
    (GBW_PLANT, '[plant]\nkind = "generalized-bouc-wen"\nd_p = 1.0773\nA_bw = 0.40648\n'
                'B_bw = 0.00833\nG_bw = 0.00833\nn_bw = 1.2\n'),
], ids=["prandtl-ishlinskii", "generalized-bouc-wen"])
def test_other_plant_models_run_as_simulate_params(plant, table):
    sf = parse(table + "[run]\nt_end = 0.3\n")
    assert sf.plant == plant and sf.set_number is None
    same_run(sf.run(), simulate(params=plant, t_end=0.3))
    import tomli_w
    assert parse_scenario(tomllib.loads(tomli_w.dumps(sf.to_dict()))) == sf


def test_model_table_stays_bouc_wen():
    with pytest.raises(PiezoloopError, match=r"\[model\].*bouc-wen"):
        parse('[model]\nkind = "prandtl-ishlinskii"\nthresholds = [0.0]\nweights = [1.0]\n')


@pytest.mark.parametrize("table, signal", [
    ('kind = "multisine"\namplitudes = [40.0, 20.0]\nfrequencies = [0.5, 3.0]\n',
     MultiSine((40.0, 20.0), (0.5, 3.0))),
    ('kind = "triangle"\namplitude = 40.0\nfrequency = 0.5\nsmoothing = 0.05\n',
     Triangle(40.0, 0.5, smoothing=0.05)),
    ('kind = "steps"\ntimes = [0.1, 0.2]\nlevels = [40.0, -20.0]\nrise_time = 0.05\n',
     Steps((0.1, 0.2), (40.0, -20.0), rise_time=0.05)),
], ids=["multisine", "triangle", "steps"])
def test_signal_references_run_as_simulate(table, signal):
    sf = parse("[reference]\n" + table + "[run]\nt_end = 0.3\n")
    assert sf.reference == signal
    same_run(sf.run(), simulate(reference=signal, t_end=0.3))


def test_file_reference_runs_as_simulate(tmp_path):
    t = np.linspace(0.0, 0.5, 51)
    save_columns({"t_s": t, "y_d_um": 30.0 * np.sin(4.0 * t)}, tmp_path / "ref.csv")
    sf = load_scenario(write(tmp_path / "s.toml", '[reference]\nkind = "file"\npath = "ref.csv"\n'
                                                  'column = "y_d_um"\n[run]\nt_end = 0.3\n'))
    same_run(sf.run(), simulate(reference=Sampled.from_file(tmp_path / "ref.csv", "y_d_um"),
                                t_end=0.3))


def test_signal_disturbances_run_as_simulate():
    sf = parse('[disturbance]\nx = 5.0\n[disturbance.h]\nkind = "triangle"\namplitude = 5.0\n'
               'frequency = 2.0\n[run]\nt_end = 0.3\n')
    same_run(sf.run(), simulate(disturbance_x=5.0, disturbance_h=Triangle(5.0, 2.0), t_end=0.3))


# --- the sampled-data loop --------------------------------------------------------------------

REALISTIC_TOML = """
[run]
t_end = 0.3
sample_time = 1e-4
delay_samples = 1
[sensor]
noise_um = 0.01
bits = 16
range_um = [-100.0, 100.0]
seed = 0
[amplifier]
u_min = -150.0
u_max = 150.0
slew_V_per_ms = 10.0
bits = 16
[stage]
modes = [[1000.0, 0.02], [3000.0, 0.02]]
creep = [[0.03, 10.0]]
"""


def same_sampled(a, b):
    for name in ("t", "y", "y_meas", "u_cmd", "u", "h", "x_hat", "h_hat"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_realistic_scenario_is_simulate_realistic_bit_for_bit():
    sf = parse(REALISTIC_TOML)
    assert {k: getattr(sf, k) for k in REALISTIC} == REALISTIC
    assert sf.gains == DIGITAL_GAINS            # the sampled loop's defaults
    same_sampled(sf.run(), simulate(t_end=0.3, **digital.REALISTIC))
    import tomli_w
    assert parse_scenario(tomllib.loads(tomli_w.dumps(sf.to_dict()))) == sf


def test_baseline_scenario_is_simulate_of_the_baseline_bit_for_bit():
    sf = parse('[controller]\nkind = "pi-notch"\n' + REALISTIC_TOML)
    same_sampled(sf.run(), simulate(controller="pi-notch", t_end=0.3, **digital.REALISTIC))


def test_condition_realistic_is_digital_realistic(capsys, tmp_path):
    out = tmp_path / "m.json"
    rc, text, err = call(capsys, "simulate", "--condition", "realistic", "--t-end", "0.3",
                         "--json")
    assert rc == 0, err
    import json
    m = json.loads(text)
    expected = simulate(t_end=0.3, **digital.REALISTIC).metrics
    assert m["sample_time_s"] == REALISTIC["sample_time"]
    assert m["max_abs_u_V"] == expected["max_abs_u_V"]


def test_cli_sample_time_beats_the_file(capsys, tmp_path):
    import json
    path = write(tmp_path / "s.toml", REALISTIC_TOML)
    rc, text, err = call(capsys, "simulate", "--scenario", str(path), "--sample-time", "2e-4",
                         "--json")
    assert rc == 0, err
    m = json.loads(text)
    expected = simulate(t_end=0.3, **{**digital.REALISTIC, "sample_time": 2e-4}).metrics
    assert m["sample_time_s"] == 2e-4 and m["max_abs_u_V"] == expected["max_abs_u_V"]
    # a continuous file switched to the sampled loop takes the digital default gains
    sf = parse("[run]\nt_end = 0.3\n")
    from piezoloop.cli.common import apply_options
    switched = apply_options(sf, {"sample_time": 1e-4}, {"sample_time"})
    assert switched.gains == DIGITAL_GAINS and switched.sample_time == 1e-4


@pytest.mark.parametrize("text, words", [
    ("[run]\nsample_time = 1e-4\n[sensor]\nnoise = 1.0\n", ["[sensor]", "'noise'"]),
    ("[run]\nsample_time = 1e-4\n[amplifier]\numax = 1.0\n", ["[amplifier]", "'umax'"]),
    ("[run]\nsample_time = 1e-4\n[stage]\nmode = [[1e3, 0.1]]\n", ["[stage]", "'mode'"]),
    ("[run]\nsample_time = 1e-4\n[sensor]\nbits = 16\n", ["[sensor]", "range_um"]),
    ("[run]\nsample_time = 1e-4\n[sensor]\nbits = 1.5\nrange_um = [0, 1]\n",
     ["[sensor]", "bits", "an integer"]),
    ("[run]\nsample_time = 1e-4\n[amplifier]\nu_min = 5.0\nu_max = 1.0\n",
     ["[amplifier]", "u_min < u_max"]),
    ("[run]\nsample_time = 1e-4\n[stage]\nmodes = [1000.0, 0.02]\n",
     ["[stage]", "modes", "[f_hz, zeta]"]),
    ("[run]\nsample_time = 1e-4\n[stage]\ncreep = [[0.03, -1.0]]\n",
     ["[stage]", "time_constant_s"]),
    ("[sensor]\nnoise_um = 0.1\n", ["[sensor]", "sample_time > 0"]),
    ("[stage]\nmodes = [[1e3, 0.1]]\n", ["[stage]", "sample_time > 0"]),
    ("[run]\nsample_time = -1e-4\n", ["[run]", "sample_time", ">= 0"]),
    ("[run]\nsample_time = 1e-4\ndelay_samples = 0.5\n", ["[run]", "delay_samples"]),
    ('[controller]\nkind = "pi"\n', ["[controller]", "'pi'", "sample_time > 0"]),
    ('[controller]\nkind = "open-loop"\n[run]\nsample_time = 1e-4\n',
     ["[controller]", "kind", "'pi-notch'", "'published'"]),
    ('[controller]\nkind = "pi"\ntheta = 3.0\n[run]\nsample_time = 1e-4\n',
     ["[controller]", "theta", "'pi'"]),
])
def test_sampled_tables_give_one_error_line_naming_key_and_table(capsys, tmp_path, text, words):
    path = write(tmp_path / "scenario.toml", text)
    rc, out, err = call(capsys, "simulate", "--scenario", str(path))
    assert_one_error_line(rc, out, err)
    for word in words:
        assert word in err, (word, err)


def test_template_shows_the_sampled_tables_commented_out():
    text = template()
    for table in ("sensor", "amplifier", "stage"):
        assert f"\n# [{table}]" in text and f"\n[{table}]" not in text
    assert "# sample_time = " in text and "# delay_samples = " in text
    for f in ("noise_um", "range_um", "slew_V_per_ms", "modes", "creep"):
        assert f"#   {f} = " in text


def test_published_law_in_a_sampled_scenario_is_the_digital_port(tmp_path):
    """``kind = "published"`` with ``sample_time > 0``: the paper's gains (not DIGITAL_GAINS)
    and the same run as ``simulate(controller="published", sample_time=...)``."""
    path = write(tmp_path / "pub.toml", '[controller]\nkind = "published"\n'
                 '[run]\nt_end = 0.2\nsample_time = 1e-4\n')
    sf = load_scenario(path)
    assert sf.gains == Gains()
    r = sf.run()
    ref = simulate(1, "published", t_end=0.2, sample_time=1e-4)
    assert np.array_equal(r.y, ref.y, equal_nan=True)
    assert np.array_equal(r.u, ref.u, equal_nan=True)
