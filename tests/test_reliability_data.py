"""Reliability of the input side: tables people really have, fits that look wrong,
parameter files, and the argument types NumPy users pass.

Each test asserts a property of the reader or of the validation, not a
snapshot: values read equal values written, the line number of a bad row,
a memory bound, one ``error:`` line and exit status 2 for bad input.
"""

import json
import math
import tomllib
import tracemalloc
import warnings

import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

import piezoloop as pl
from piezoloop import TABLE_I, Gains, InitialConditions, PiezoloopError, PlantParams
from piezoloop.cli import main
from piezoloop.excite import excitation, simulate_response
from piezoloop.identification import IdentificationWarning, identify
from piezoloop.io import read_measurement, read_table, save_columns
from piezoloop.params import integer, load_params_file, real, to_pack

RNG_SEED = 20261214


def run_cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def assert_clean(rc, out, err):
    """exit 0 with a result, or exit 2 with one error: line (warning: lines before it)."""
    assert "Traceback" not in err
    if rc == 0:
        assert out.strip(), err
        return
    assert rc == 2, (rc, err)
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert lines and lines[-1].startswith("error: "), err
    assert all(ln.startswith("warning: ") for ln in lines[:-1]), err


# --- the table reader -----------------------------------------------------------------

VALUES = np.array([[0.0, -1.5, 2.25], [1e-4, 3.0e2, -4.125e-3], [2e-4, 7.0, 8.5]])


def _layout(delimiter=",", bom=False, quote=False, comments=False, blank=False, crlf=False,
            commented_header=False, pad=False, trailing=False):
    names = ["t", "u", "y"]
    head = [f'"{n}"' if quote else n for n in names]
    sep = {"ws": "   "}.get(delimiter, delimiter)
    lines = []
    if comments:
        lines += ["# recorded on the test bench", "#"]
    header = (", " if pad else sep).join(head) if delimiter == "," else sep.join(head)
    lines.append(("# " + header) if commented_header else header)
    for row in VALUES:
        cells = [repr(float(v)) for v in row]
        lines.append((", " if pad and delimiter == "," else sep).join(cells))
        if blank:
            lines.append("")
        if comments:
            lines.append("# a comment between rows")
    if trailing:
        lines = [ln if ln.startswith("#") or not ln else ln + sep + sep for ln in lines]
    text = ("\r\n" if crlf else "\n").join(lines) + "\n"
    return ("\ufeff" if bom else "") + text


LAYOUTS = {
    "comma": {}, "semicolon": dict(delimiter=";"), "tab": dict(delimiter="\t"),
    "whitespace": dict(delimiter="ws"), "bar": dict(delimiter="|"), "bom": dict(bom=True), "quoted": dict(quote=True),
    "comments": dict(comments=True), "blank": dict(blank=True), "crlf": dict(crlf=True),
    "comma-space": dict(pad=True), "numpy-savetxt-header": dict(commented_header=True),
    "excel": dict(delimiter=";", bom=True, quote=True, crlf=True),
    "trailing-empty-columns": dict(delimiter=";", trailing=True),
}


@pytest.mark.parametrize("layout", list(LAYOUTS.values()), ids=list(LAYOUTS))
def test_every_layout_reads_the_values_written(tmp_path, layout):
    path = tmp_path / "r.csv"
    path.write_text(_layout(**layout), encoding="utf-8", newline="")
    data = read_table(path)
    assert list(data) == ["t", "u", "y"]
    for j, name in enumerate(("t", "u", "y")):
        assert data[name].dtype == np.float64
        np.testing.assert_array_equal(data[name], VALUES[:, j])


def test_writer_and_reader_round_trip_bit_for_bit(tmp_path, rng):
    cols = {"t_s": np.arange(500) * 1e-4, "y_um": rng.normal(size=500) * 1e3,
            "u_V": rng.uniform(-100, 100, size=500)}
    for suffix in (".csv", ".npz"):
        path = tmp_path / f"r{suffix}"
        save_columns(cols, path)
        back = read_table(path, ["y_um", "t_s"])
        assert list(back) == ["y_um", "t_s"]
        for k in back:
            np.testing.assert_array_equal(back[k], cols[k])


@pytest.mark.parametrize("text, line, fragment", [
    ("t,u,y\n0,1,2\n1,2,3\n2,3\n3,4,5\n", 4, "2 value(s)"),
    ("# header next\nt;u;y\n0;1;2\n\n1;x;3\n", 5, "column 2 ('u')"),
    ("t\tu\ty\n0\t1\t2\n1\t\t3\n", 3, "empty cell"),
    ("t,u,y\n0,1,2\n1,2,3,4\n", 3, "4 value(s)"),
])
def test_bad_row_error_names_file_line_and_column(tmp_path, text, line, fragment):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(PiezoloopError) as info:
        read_table(path)
    msg = str(info.value)
    assert str(path) in msg and f"line {line}" in msg and fragment in msg, msg


def test_identify_cli_reports_a_short_row_as_one_error_line(tmp_path, capsys):
    path = tmp_path / "bench.csv"
    rows = "".join(f"{k * 1e-3!r};{math.sin(k / 10)!r};{math.cos(k / 10)!r}\n"
                   for k in range(400))
    path.write_text("\ufeff\"t\";\"u\";\"y\"\n" + rows + "0.5;1.0\n", encoding="utf-8")
    rc, out, err = run_cli(capsys, "identify", path)
    assert rc == 2 and out == ""
    assert err.strip().splitlines() == [err.strip()]
    assert err.startswith(f"error: {path}, line 402: 2 value(s)"), err


def test_bad_row_deep_in_a_large_file_names_its_line(tmp_path):
    path = tmp_path / "big.csv"
    n = 200_000      # several blocks of READ_BLOCK_BYTES
    data = np.column_stack([np.arange(n) * 1e-4, np.sin(np.arange(n)), np.cos(np.arange(n))])
    with open(path, "w") as fh:
        fh.write("t,u,y\n")
        np.savetxt(fh, data[:150_000], delimiter=",", fmt="%.17g")
        fh.write("1.0,2.0\n")
        np.savetxt(fh, data[150_000:], delimiter=",", fmt="%.17g")
    with pytest.raises(PiezoloopError, match=r"line 150002\b"):
        read_table(path)


@pytest.mark.parametrize("text, fragment", [
    ("", "no header"), ("# only a comment\n\n", "no header"), ("t,u,y\n", "no data rows"),
    ("0,1,2\n3,4,5\n", "header"), ("t;u;y\n0,5;1,0;2,5\n", "decimal comma"),
    ("t,u,t\n0,1,2\n", "more than once"),
])
def test_unusable_text_files_give_one_clear_error(tmp_path, text, fragment):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(PiezoloopError, match=fragment):
        read_table(path)


def test_windows_1252_is_read_and_utf16_is_refused_by_name(tmp_path):
    cp1252 = tmp_path / "excel.csv"
    cp1252.write_bytes("t;u;y_\xb5m\r\n0;1;2\r\n".encode("cp1252"))
    back = {k: v.tolist() for k, v in read_table(cp1252).items()}
    assert back == {"t": [0.0], "u": [1.0], "y_\xb5m": [2.0]}
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"t,u,y\n\x81\x8d\x8f\n")      # bytes neither codec maps
    with pytest.raises(PiezoloopError, match="UTF-8"):
        read_table(binary)
    utf16 = tmp_path / "utf16.csv"
    utf16.write_bytes("t,u,y\n0,1,2\n".encode("utf-16"))
    with pytest.raises(PiezoloopError, match="UTF-16"):
        read_table(utf16)


def test_reading_keeps_memory_near_the_size_of_the_columns(tmp_path, rng):
    """A ~20 MB file: tracemalloc's peak stays below 3x the float64 columns."""
    path = tmp_path / "big.csv"
    n = 600_000
    columns = (np.arange(n) * 1e-4, rng.normal(size=n), rng.normal(size=n))
    # as np.savetxt(fmt="%.17g") writes it, in half its time (it formats row by row)
    path.write_text("t,u,y\n" + "\n".join(map("{:.17g},{:.17g},{:.17g}".format,
                                              *(c.tolist() for c in columns))) + "\n")
    assert path.stat().st_size > 20e6
    tracemalloc.start()
    try:
        data = read_table(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    arrays = sum(a.nbytes for a in data.values())
    assert arrays == n * 3 * 8
    assert peak < 3 * arrays, (peak, arrays)
    # one column read: the other two are never stored
    tracemalloc.start()
    try:
        only = read_table(path, ["u"])
        _, peak_one = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    np.testing.assert_array_equal(only["u"], data["u"])
    assert peak_one < peak


def test_truncated_or_corrupt_npz_and_missing_column_name_the_file(tmp_path):
    good = tmp_path / "good.npz"
    save_columns({"t": np.arange(300.0), "u": np.ones(300), "y": np.zeros(300)}, good)
    raw = good.read_bytes()
    cases = {"truncated.npz": raw[: len(raw) // 2], "empty.npz": b"",
             "flipped.npz": raw[:200] + bytes(b ^ 0xFF for b in raw[200:400]) + raw[400:]}
    for name, content in cases.items():
        path = tmp_path / name
        path.write_bytes(content)
        with pytest.raises(PiezoloopError, match=name):
            read_measurement(path)
    np.savez(tmp_path / "objects.npz", t=np.array([{"a": 1}], dtype=object))
    with pytest.raises(PiezoloopError, match=r"objects\.npz.*pickled"):
        read_table(tmp_path / "objects.npz")
    np.savez(tmp_path / "cols.npz", t=np.arange(3.0), u=np.ones(3))
    with pytest.raises(PiezoloopError, match=r"cols\.npz.*missing column.*'y'"):
        read_measurement(tmp_path / "cols.npz")


def test_non_finite_value_names_its_file_line(tmp_path):
    path = tmp_path / "nan.csv"
    path.write_text("# bench\nt,u,y\n0,1,2\n\n1,nan,3\n")
    with pytest.raises(PiezoloopError, match=r"'u'.*line 5"):
        read_measurement(path)


# --- identification that fits but is wrong ----------------------------------------------

@pytest.fixture(scope="module")
def short_record():
    """4 s at 2 kHz of set 1 with 10 nm noise (seeded)."""
    t, u = excitation(duration=4.0, rate=2000.0, f_min=0.5, f_max=10.0)
    y = simulate_response(t, u, TABLE_I[1], noise_um=0.01, seed=RNG_SEED)
    return t, u, y


def _identify(*record, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = identify(*record, seed=0, maxiter=60, **kw)
    issued = [str(w.message) for w in caught if issubclass(w.category, IdentificationWarning)]
    assert list(r.warnings) == issued
    return r


def test_clean_record_gives_no_warning(short_record):
    assert _identify(*short_record).warnings == ()
    # noise-free: freeing h0 halves the tiny residual, which is not a mid-loop start
    t, u, _ = short_record
    for s in (2, 3):
        assert _identify(t, u, simulate_response(t, u, TABLE_I[s])).warnings == ()


def test_record_starting_mid_loop_warns_and_fit_h0_fixes_it(short_record):
    t, u, y = short_record
    k = 1200                           # 0.6 s in: h is far from 0 there
    rec = (t[k:] - t[k], u[k:], y[k:])
    r = _identify(*rec)
    assert r.metrics["r2"] > 0.99      # a good-looking fit ...
    assert any("--fit-h0" in w and "mid-loop" in w for w in r.warnings), r.warnings
    fixed = _identify(*rec, fit_h0=True)
    assert not any("mid-loop" in w for w in fixed.warnings)
    true_g = TABLE_I[1].G_bw
    assert abs(fixed.params.G_bw - true_g) < abs(r.params.G_bw - true_g)


def test_swapped_columns_warn(short_record):
    t, u, y = short_record
    r = _identify(t, y, u)
    assert r.metrics["r2"] > 0.99
    assert any("swapped" in w for w in r.warnings), r.warnings


def test_leading_hysteresis_is_not_taken_for_swapped_columns():
    """Set 4 under a triangle: y leads u (its lag test alone would say swapped)."""
    from scipy.signal import sawtooth
    t = np.arange(0.0, 5.0, 1e-3)
    u = 80.0 * sawtooth(2 * np.pi * 0.5 * t, 0.5)
    y = simulate_response(t, u, TABLE_I[4], noise_um=0.5, seed=RNG_SEED)
    from piezoloop.identification import input_lag
    assert input_lag(u, y) < 0
    assert not any("swapped" in w for w in _identify(t, u, y).warnings)
    assert any("swapped" in w for w in _identify(t, y, u).warnings)


def test_parameter_at_a_search_bound_is_named(short_record):
    """A lag far below half a sample interval: tau ends at its lower bound, named."""
    t, u, _ = short_record
    y = simulate_response(t, u, TABLE_I[1]._replace(tau=1e-5), substeps=200)
    r = _identify(t, u, y)
    assert any(w.startswith("tau = ") and "lower bound" in w for w in r.warnings), r.warnings


def test_warnings_reach_the_cli_toml_and_json(short_record, tmp_path, capsys):
    t, u, y = short_record
    path = tmp_path / "swapped.csv"
    save_columns({"t": t, "u": y, "y": u}, path)
    toml_path = tmp_path / "p.toml"
    rc, out, err = run_cli(capsys, "identify", path, "--json", "--out", toml_path,
                           "--maxiter", "60")
    assert rc == 0, err
    printed = [ln[len("warning: "):] for ln in err.splitlines() if ln.startswith("warning: ")]
    assert any("swapped" in w for w in printed)
    # the boundedness class has its own line and its own [boundedness] table
    printed = [w for w in printed if not w.startswith("Bouc-Wen set outside")]
    assert json.loads(out)["warnings"] == printed
    written = tomllib.loads(toml_path.read_text())
    assert written["warnings"] == printed
    # h0 was not fitted: the file does not claim a value (simulate would take it)
    assert "h0" not in written and "y_offset" in written
    pl.load_params(toml_path)              # the list does not stop simulate --params


# --- parameter files: h0 and y_offset are honoured ---------------------------------------

def test_params_file_h0_and_y_offset_round_trip_into_simulate(short_record, tmp_path,
                                                              capsys):
    t, u, y = short_record
    k = 1200
    data = tmp_path / "mid.csv"
    save_columns({"t": t[k:] - t[k], "u": u[k:], "y": y[k:] + 4.0}, data)
    toml_path = tmp_path / "p.toml"
    rc, out, err = run_cli(capsys, "identify", data, "--fit-h0", "--out", toml_path, "--json",
                           "--maxiter", "60")
    assert rc == 0, err
    res = json.loads(out)
    rec = load_params_file(toml_path)
    assert rec.h0 == res["h0"] and rec.y_offset == res["y_offset"]
    assert rec.y_offset == pytest.approx(4.0, abs=0.05)

    def simulate_json(*extra):
        rc, out, err = run_cli(capsys, "simulate", *extra, "--t-end", "0.01", "--dt", "1e-4",
                               "--controller", "open-loop", "--u-amplitude", "0", "--save",
                               tmp_path / f"s{len(extra)}.npz", "--force", "--json")
        assert rc == 0, err
        with np.load(tmp_path / f"s{len(extra)}.npz") as npz:
            return {k: npz[k] for k in npz.files}

    with_file = simulate_json("--params", toml_path)
    # h0 is the plant's initial h; y_offset shifts every reading of the sensor
    assert with_file["h_um"][0] == rec.h0
    plain = tmp_path / "plain.toml"
    plain.write_text("".join(f"{k} = {getattr(rec.plant, k)!r}\n" for k in PlantParams._fields))
    without = simulate_json("--params", plain, "--h0", repr(rec.h0))
    np.testing.assert_allclose(with_file["y_um"] - without["y_um"], rec.y_offset, atol=1e-9)
    np.testing.assert_allclose(with_file["h_um"], without["h_um"], atol=1e-9)
    # --h0 on the command line wins over the file's
    over = simulate_json("--params", toml_path, "--h0", "0.5")
    assert over["h_um"][0] == 0.5


def test_excite_simulate_uses_the_files_h0_and_y_offset(tmp_path, capsys):
    plant = "d_p = 1.6\nA_bw = 0.9\nB_bw = 0.008\nG_bw = 0.0\ntau = 0.001\n"
    runs = {}
    for name, extra in (("plain", ""), ("state", "h0 = -3.0\ny_offset = 2.5\n")):
        params = tmp_path / f"{name}.toml"
        params.write_text(plant + extra)
        out = tmp_path / f"{name}.npz"
        rc, _, err = run_cli(capsys, "excite", "--out", out, "--simulate", "--params", params,
                             "--duration", "1", "--rate", "2000")
        assert rc == 0, err
        runs[name] = read_table(out)
    t, u = runs["plain"]["t"], runs["plain"]["u"]
    expected = simulate_response(t, u, PlantParams(1.6, 0.9, 0.008, 0.0), h0=-3.0) + 2.5
    np.testing.assert_array_equal(runs["state"]["y"], expected)
    assert runs["state"]["y"][0] == 2.5 and runs["plain"]["y"][0] == 0.0


def test_sensor_offset_in_the_closed_loop_is_the_plant_seen_shifted():
    """x recorded in the sensor's frame, minus y_offset, is the true plant's response.

    Independent path: the recorded voltage replayed open loop on the original
    plant (``excite.simulate_response``, u linear between samples) from the
    recorded initial state.
    """
    from piezoloop.api import with_sensor_offset
    c = 5.0
    scenario = pl.make_scenario(1, "corrected")
    r = pl.run(with_sensor_offset(scenario, c), t_end=1.0, dt=1e-4)
    assert not r.diverged and r.x[0] == scenario.initial.x + c
    x_true = simulate_response(r.t, r.u, scenario.plant, h0=r.h[0], x0=r.x[0] - c)
    assert np.max(np.abs(x_true - (r.x - c))) < 0.02          # against c = 5 µm
    assert r.metrics["disturbance"] == "none"
    assert with_sensor_offset(scenario, 0.0) is scenario


def test_params_file_without_fitted_h0_keeps_the_default_initial_state(tmp_path):
    r_dict = {"d_p": 1.0, "A_bw": 0.5, "B_bw": 0.01, "G_bw": 0.0, "warnings": ["x"],
              "fit": {"r2": 1.0}}
    path = tmp_path / "p.toml"
    import tomli_w
    path.write_text(tomli_w.dumps(r_dict))
    rec = load_params_file(path)
    assert rec.h0 is None and rec.y_offset is None and rec.plant.tau == 1e-3


@pytest.mark.parametrize("line, fragment", [
    ("h0 = true", "h0"), ('y_offset = "3"', "y_offset"), ("h0 = nan", "h0"),
    ("warnings = 3", "warnings"), ("d_p = 1e400", "d_p"),
])
def test_params_file_bad_state_values_are_refused_by_name(tmp_path, line, fragment):
    path = tmp_path / "p.toml"
    path.write_text("d_p = 1.0\nA_bw = 0.5\nB_bw = 0.01\nG_bw = 0.0\n" + line + "\n")
    if line.startswith("d_p"):
        path.write_text("A_bw = 0.5\nB_bw = 0.01\nG_bw = 0.0\n" + line + "\n")
    with pytest.raises(PiezoloopError, match=fragment):
        load_params_file(path)


# --- API types: what NumPy users pass ----------------------------------------------------

def test_numpy_scalars_and_mappings_give_the_same_run():
    base = pl.simulate(set=1, t_end=0.02, params=TABLE_I[1], gains=Gains(theta=120.0),
                       initial=InitialConditions(x=1.0), k_1=20.0)
    other = pl.simulate(set=np.int64(1), t_end=0.02, params=dict(TABLE_I[1]._asdict()),
                        gains={"theta": np.float32(120.0)},
                        initial={"x": np.int64(1)}, k_1=np.float64(20.0))
    for k in ("y", "u", "h", "x_hat"):
        np.testing.assert_array_equal(getattr(base, k), getattr(other, k))
    assert other.scenario.gains.theta == 120.0 and type(other.scenario.gains.theta) is float
    run = pl.simulate(t_end=np.float64(0.02), dt=np.float64(1e-4), record_dt=np.float64(2e-4))
    plain = pl.simulate(t_end=0.02, dt=1e-4, record_dt=2e-4)
    np.testing.assert_array_equal(run.y, plain.y)
    for bad in (True, "0.02", None):
        with pytest.raises(PiezoloopError, match="t_end"):
            pl.simulate(t_end=bad)


def test_mapping_with_an_unknown_key_names_it():
    with pytest.raises(PiezoloopError, match="'thetaa'"):
        pl.simulate(t_end=0.01, gains={"thetaa": 1.0})
    with pytest.raises(PiezoloopError, match="'dp'"):
        pl.make_scenario(params={"dp": 1.0, "A_bw": 1.0, "B_bw": 0.0, "G_bw": 0.0})
    with pytest.raises(TypeError, match="initial"):
        pl.make_scenario(initial=[1.0, 2.0])


@pytest.mark.parametrize("kw, name", [
    (dict(n_runs=1.7), "n_runs"), (dict(n_runs=2.0), "n_runs"), (dict(n_runs=True), "n_runs"),
    (dict(n_runs="3"), "n_runs"), (dict(workers=0), "workers"), (dict(workers=1.5), "workers"),
    (dict(chunk_size=0), "chunk_size"), (dict(chunk_size=-2), "chunk_size"),
    (dict(t_end=np.nan), "t_end"), (dict(spread=True), "spread"),
])
def test_bad_batch_arguments_are_refused_by_name(kw, name):
    args = dict(n_runs=2, t_end=0.01, workers=1)
    args.update(kw)
    with pytest.raises(PiezoloopError, match=rf"\b{name}\b"):
        pl.monte_carlo(**args)


def test_monte_carlo_accepts_numpy_integers():
    a = pl.monte_carlo(n_runs=2, t_end=0.01, workers=1, seed=3)
    b = pl.monte_carlo(n_runs=np.int64(2), t_end=np.float32(0.01), workers=np.int32(1),
                       chunk_size=np.int64(1), seed=np.int64(3))
    for k in ("max_abs_u_V", "d_p", "steps"):
        np.testing.assert_array_equal(a[k], b[k])


@pytest.mark.parametrize("kw, name", [
    (dict(t_end=0.0), "t_end"), (dict(chunk_s=math.inf), "chunk_s"), (dict(dt="1e-4"), "dt"),
    (dict(progress="no"), "progress"),
])
def test_bad_run_long_arguments_are_refused_by_name(kw, name):
    args = dict(t_end=0.01, progress=False)
    args.update(kw)
    with pytest.raises(PiezoloopError, match=rf"\b{name}\b"):
        pl.run_long(**args)


def test_the_validation_helpers():
    assert real("x", np.float32(1.5)) == 1.5 and type(real("x", np.int64(4))) is float
    assert real("x", np.array(2.0)) == 2.0
    assert integer("n", np.int64(4)) == 4 and type(integer("n", np.uint8(4))) is int
    for bad in (True, np.bool_(True), "1", None, [1.0], np.array([1.0, 2.0])):
        with pytest.raises(PiezoloopError, match=r"\bx\b"):
            real("x", bad)
    for bad in (1.7, 2.0, True, "3", None):
        with pytest.raises(PiezoloopError, match=r"\bn\b"):
            integer("n", bad)
    with pytest.raises(PiezoloopError, match=r"\bx\b"):
        real("x", math.inf)
    assert to_pack("g", {"theta": 5.0}, Gains) == Gains(theta=5.0)
    with pytest.raises(PiezoloopError, match="'nope'"):
        to_pack("g", {"nope": 1}, Gains)
    with pytest.raises(TypeError, match=r"\bg\b"):
        to_pack("g", (1.0, 2.0), Gains)


def test_identify_and_excite_accept_numpy_scalars(short_record):
    t, u = excitation(duration=np.float32(1.0), rate=np.int64(1000), n_freq=np.int64(3),
                      f_max=np.float64(10.0))
    t2, u2 = excitation(duration=1.0, rate=1000.0, n_freq=3, f_max=10.0)
    np.testing.assert_array_equal(u, u2)
    with pytest.raises(PiezoloopError, match="n_freq"):
        excitation(n_freq=2.5)
    with pytest.raises(PiezoloopError, match="validate"):
        identify(*short_record, validate=True)
    with pytest.raises(PiezoloopError, match="workers"):
        identify(*short_record, workers=0)


# --- property: random files through the CLI give clean outcomes only ---------------------

KEYS = ["d_p", "A_bw", "B_bw", "G_bw", "tau", "h0", "y_offset", "warnings", "dp", "tau ",
        "x"]
TOML_VALUES = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False, width=64),
    st.sampled_from([0.0, -1.0, 1e308, -1e308, 1e-320, 1.0773, 0.40648, 0.00833, 1e-3]),
    st.integers(min_value=-10**30, max_value=10**30),
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from(["nan", "inf", "-inf", "[1.0, 2.0]", "{a = 1}", "1979-05-27"]),
)


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if v in ("nan", "inf", "-inf", "[1.0, 2.0]", "{a = 1}", "1979-05-27"):
        return v
    return json.dumps(v)


@settings(max_examples=25)
@given(entries=st.dictionaries(st.sampled_from(KEYS), TOML_VALUES, max_size=9),
       base=st.booleans(), garbage=st.sampled_from(["", "[fit]\nr2 = 1.0\n", "= 3\n",
                                                    "d_p = 1\nd_p = 2\n", "\x00"]))
@example(entries={"tau": 0.001, "h0": -2.0, "y_offset": 3.0}, base=True, garbage="")
def test_random_params_files_through_simulate_are_clean(tmp_path_factory, capsys, entries,
                                                        base, garbage):
    path = tmp_path_factory.mktemp("p") / "p.toml"
    lines = []
    if base:
        lines += ["d_p = 1.0773", "A_bw = 0.40648", "B_bw = 0.00833", "G_bw = 0.00833"]
        entries = {k: v for k, v in entries.items() if k not in ("d_p", "A_bw", "B_bw", "G_bw")}
    lines += [f'"{k}" = {_toml_value(v)}' if " " in k else f"{k} = {_toml_value(v)}"
              for k, v in entries.items()]
    path.write_text("\n".join(lines) + "\n" + garbage)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        rc, out, err = run_cli(capsys, "simulate", "--params", path, "--t-end", "0.01",
                               "--dt", "1e-4", "--json")
    assert_clean(rc, out, err)


CELLS = st.one_of(
    st.floats(min_value=-1e3, max_value=1e3, allow_nan=False).map(repr),
    st.sampled_from(["", "x", "nan", "1,5", '"2"', "1e", "--1", " 3 ", "inf", "0x10"]),
)


@settings(max_examples=25)
@given(delimiter=st.sampled_from([",", ";", "\t", " ", "|"]), bom=st.booleans(),
       quote=st.booleans(), comment=st.booleans(),
       names=st.sampled_from([["t", "u", "y"], ["time", "u", "y"], ["t", "u"], ["t", "t", "y"],
                              ["t", "u", "y", "extra"], []]),
       n_rows=st.sampled_from([0, 1, 5, 300]),
       damage=st.lists(st.tuples(st.integers(0, 299), st.integers(0, 3), CELLS), max_size=3),
       short=st.lists(st.integers(0, 299), max_size=1))
@example(delimiter=";", bom=True, quote=True, comment=True, names=["t", "u", "y"], n_rows=300,
         damage=[], short=[])
def test_random_csv_layouts_through_identify_are_clean(tmp_path_factory, capsys, delimiter,
                                                       bom, quote, comment, names, n_rows,
                                                       damage, short):
    t = np.arange(n_rows) * 1e-3
    u = 50.0 * np.sin(2 * np.pi * 5.0 * t)
    y = 1.07 * u - 0.3 * np.cos(2 * np.pi * 5.0 * t)
    cols = {"t": t, "u": u, "y": y, "time": t, "extra": t}
    rows = [[repr(float(cols[n][i])) for n in names] for i in range(n_rows)]
    for i, j, cell in damage:
        if i < n_rows and j < len(names):
            rows[i][j] = cell
    for i in short:
        if i < n_rows and rows[i]:
            rows[i] = rows[i][:-1]
    head = [f'"{n}"' if quote else n for n in names]
    lines = (["# from the bench"] if comment else []) + [delimiter.join(head)]
    lines += [delimiter.join(r) for r in rows]
    path = tmp_path_factory.mktemp("c") / "r.csv"
    path.write_text(("\ufeff" if bom else "") + "\n".join(lines) + "\n", encoding="utf-8")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        rc, out, err = run_cli(capsys, "identify", path, "--json", "--validate", "0",
                               "--maxiter", "2", "--popsize", "3")
    assert_clean(rc, out, err)
