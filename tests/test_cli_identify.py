"""CLI: ``piezoloop excite`` and ``piezoloop identify`` in-process, plus one subprocess run."""

import json
import shutil
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from piezoloop import TABLE_I, load_params
from piezoloop.cli import main
from piezoloop.io import save_columns

SHORT = ["--duration", "3", "--rate", "2000"]


def run_cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def assert_one_line_error(rc, err, fragment):
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert fragment in lines[0], lines[0]
    assert "Traceback" not in err


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    """A short simulated experiment of set 3 (3 s at 2 kHz, 10 nm noise).

    Set 3 lies inside the bounded class; set 1 sits on its edge B_bw = G_bw,
    so a fit of set 1 lands on either side of it.
    """
    path = tmp_path_factory.mktemp("rec") / "exp.csv"
    assert main(["excite", "--out", str(path), "--simulate", "--set", "3", "--noise-um", "0.01",
                 "--seed", "5", *SHORT]) == 0
    return path


def test_excite_writes_t_u_y(record):
    with open(record) as fh:
        assert fh.readline().strip() == "t,u,y"
    data = np.loadtxt(record, delimiter=",", skiprows=1)
    assert data.shape == (6001, 3)
    assert data[0, 1] == 0.0 and np.max(np.abs(data[:, 1])) <= 100.0


def test_excite_without_simulate_writes_t_u(tmp_path, capsys):
    path = tmp_path / "u.npz"
    rc, out, _ = run_cli(capsys, "excite", "--out", path, *SHORT)
    assert rc == 0 and "columns t, u" in out
    with np.load(path) as npz:
        assert sorted(npz.files) == ["t", "u"]


@pytest.mark.parametrize("argv, fragment", [
    (["--set", "1"], "only make sense with --simulate"),
    (["--simulate", "--noise-um", "0.01"], "seed"),
    (["--simulate", "--set", "7"], "set must be one of"),
    (["--u-min", "200"], "u_min"),
    (["--rate", "100"], "too low"),
])
def test_excite_bad_options(tmp_path, capsys, argv, fragment):
    rc, _, err = run_cli(capsys, "excite", "--out", tmp_path / "x.csv", *SHORT, *argv)
    assert_one_line_error(rc, err, fragment)
    assert not (tmp_path / "x.csv").exists()


def test_excite_never_overwrites_without_force(record, capsys):
    before = record.read_bytes()
    rc, _, err = run_cli(capsys, "excite", "--out", record, *SHORT)
    assert_one_line_error(rc, err, "--force")
    assert record.read_bytes() == before


def test_identify_json_toml_plots_and_simulate(record, tmp_path, capsys):
    toml_path = tmp_path / "p.toml"
    plots = tmp_path / "figs"
    rc, out, err = run_cli(capsys, "identify", record, "--json", "--out", toml_path,
                           "--plot", plots)
    assert rc == 0, err
    res = json.loads(out)
    p = load_params(toml_path)
    truth = TABLE_I[3]
    for k in ("d_p", "A_bw", "B_bw", "G_bw", "tau"):
        assert res[k] == pytest.approx(getattr(truth, k), rel=0.01)
        assert getattr(p, k) == res[k]
    assert res["validation"]["nrmse"] < 1e-3
    assert res["boundedness"]["bounded"] is True
    data = tomllib.loads(toml_path.read_text())
    assert set(data["standard_errors"]) >= {"d_p", "A_bw", "B_bw", "G_bw", "tau"}
    assert sorted(f.name for f in plots.iterdir()) == [
        "identify_loops.png", "identify_residuals.png", "identify_time.png"]
    # the parameter file drives simulate --params
    rc, out, err = run_cli(capsys, "simulate", "--params", toml_path, "--json")
    assert rc == 0, err
    assert json.loads(out)["max_abs_error_um"] <= 0.01
    # a second run must not overwrite the TOML or the figures
    before = toml_path.read_bytes()
    rc, _, err = run_cli(capsys, "identify", record, "--out", toml_path)
    assert_one_line_error(rc, err, "--force")
    assert toml_path.read_bytes() == before
    rc, _, err = run_cli(capsys, "identify", record, "--plot", plots)
    assert_one_line_error(rc, err, "--force")


def test_identify_table_output_and_column_mapping(record, tmp_path, capsys):
    data = np.loadtxt(record, delimiter=",", skiprows=1)
    path = tmp_path / "renamed.npz"
    save_columns({"time": data[:, 0], "volt": data[:, 1], "pos": data[:, 2]}, path)
    rc, out, err = run_cli(capsys, "identify", path, "--columns", "t=time,u=volt,y=pos",
                           "--validate", "0")
    assert rc == 0, err
    assert "d_p" in out and "tau" in out and "bounded Bouc-Wen class" in out
    assert "validation" not in out


def test_identify_validate_file(record, tmp_path, capsys):
    other = tmp_path / "other.csv"
    rc, _, _ = run_cli(capsys, "excite", "--out", other, "--simulate", "--set", "3",
                       "--noise-um", "0.01", "--seed", "6", "--duration", "1", "--rate", "2000")
    assert rc == 0
    rc, out, err = run_cli(capsys, "identify", record, "--validate-file", other, "--json")
    assert rc == 0, err
    res = json.loads(out)
    assert res["validation"]["n_samples"] == 2001 and res["fit"]["n_samples"] == 6001
    rc, _, err = run_cli(capsys, "identify", record, "--validate-file", other,
                         "--validate", "0.3")
    assert_one_line_error(rc, err, "not both")


def _write(path, t, u, y, names=("t", "u", "y")):
    save_columns(dict(zip(names, (t, u, y))), path)
    return path


@pytest.mark.parametrize("case, fragment", [
    ("missing", "missing column"),
    ("nan", "non-finite"),
    ("time", "strictly increasing"),
    ("few", "too few samples"),
    ("monotone", "never reverses"),
    ("columns", "--columns"),
    ("absent", "not found"),
])
def test_identify_unusable_files(tmp_path, capsys, case, fragment):
    t = np.linspace(0.0, 1.0, 1001)
    u = 50.0 * np.sin(2 * np.pi * 3 * t)
    y = u.copy()
    extra = []
    path = tmp_path / "bad.csv"
    if case == "missing":
        _write(path, t, u, y, names=("t", "u", "pos"))
    elif case == "nan":
        y[10] = np.nan
        _write(path, t, u, y)
    elif case == "time":
        t[500] = t[499]
        _write(path, t, u, y)
    elif case == "few":
        _write(path, t[:20], u[:20], y[:20])
    elif case == "monotone":
        _write(path, t, t * 10.0, y)
    elif case == "columns":
        _write(path, t, u, y)
        extra = ["--columns", "t"]
    elif case == "absent":
        path = tmp_path / "nope.csv"
    rc, _, err = run_cli(capsys, "identify", path, *extra)
    assert_one_line_error(rc, err, fragment)
    # with --plot to a new folder: the same error, and no empty folder left behind
    plots = tmp_path / "figs"
    rc, _, err = run_cli(capsys, "identify", path, *extra, "--plot", plots)
    assert_one_line_error(rc, err, fragment)
    assert not plots.exists()


def test_console_script_subprocess(record, tmp_path):
    exe = shutil.which("piezoloop", path=str(__import__("pathlib").Path(sys.executable).parent))
    assert exe is not None
    out_path = tmp_path / "p.toml"
    proc = subprocess.run([exe, "identify", str(record), "--out", str(out_path), "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["d_p"] == pytest.approx(TABLE_I[3].d_p, rel=0.01)
    proc = subprocess.run([exe, "identify", str(record), "--out", str(out_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: ") and len(proc.stderr.strip().splitlines()) == 1


def test_identify_bounded_flag_on_set_1(tmp_path, capsys):
    """Set 1 sits on B_bw = G_bw: the free fit may warn, --bounded never does."""
    path = tmp_path / "s1.csv"
    rc, _, _ = run_cli(capsys, "excite", "--out", path, "--simulate", "--set", "1",
                       "--noise-um", "0.01", "--seed", "5", *SHORT)
    assert rc == 0
    rc, out, err = run_cli(capsys, "identify", path, "--json")
    assert rc == 0
    free = json.loads(out)
    assert ("warning: Bouc-Wen set outside the bounded class" in err) == (
        not free["boundedness"]["bounded"])
    rc, out, err = run_cli(capsys, "identify", path, "--json", "--bounded")
    assert rc == 0 and "warning" not in err
    res = json.loads(out)
    assert res["boundedness"]["bounded"] is True
    assert res["B_bw"] >= res["G_bw"]


def test_identify_constant_output_warns_and_reports(tmp_path, capsys):
    t = np.linspace(0.0, 2.0, 4001)
    path = _write(tmp_path / "flat.csv", t, 50.0 * np.sin(2 * np.pi * 2 * t), np.zeros_like(t))
    rc, out, err = run_cli(capsys, "identify", path)
    assert rc == 0
    assert err.startswith("warning: the identified model explains little of y")
    assert "fit quality" in out
    rc, out, err = run_cli(capsys, "identify", path, "--json")
    assert rc == 0 and json.loads(out)["fit"]["r2"] is None


def test_excite_simulate_with_params_file(tmp_path, capsys):
    params = tmp_path / "plant.toml"
    params.write_text("d_p = 1.6\nA_bw = 0.9\nB_bw = 0.008\nG_bw = 0.0\ntau = 0.001\n")
    out = tmp_path / "e.npz"
    rc, _, err = run_cli(capsys, "excite", "--out", out, "--simulate", "--params", params,
                         *SHORT)
    assert rc == 0, err
    with np.load(out) as npz:
        assert sorted(npz.files) == ["t", "u", "y"]
    rc, _, err = run_cli(capsys, "excite", "--out", tmp_path / "f.csv", "--simulate",
                         "--params", params, "--set", "2", *SHORT)
    assert_one_line_error(rc, err, "not both")
