"""Reliability of the sampled-data loop, the baselines, the hand and their outputs (issue 17).

1. Bad values of the digital blocks and the scenario file are one ``PiezoloopError``
   naming the key (one ``error:`` line from the CLI), never an internal error; a huge
   delay is refused before its delay line is allocated; a baseline that cannot be
   tuned for the model is refused before the run.
2. The sampled loop and the hand refuse the options the continuous loop refuses
   (``bound``, ``metrics_from``, ``record_every``), with the continuous loop's checks.
3. Nothing is reported as measured when nothing was: fewer than two samples, a horizon
   that is not a whole number of samples, a metric window too short, a mode the ZOH
   cannot represent.
4. Outputs: a set of files is committed together or not at all; a destination that is
   a directory or a dangling link is refused before computing; ``--force`` writes
   through a symbolic link; an empty ``--out`` is refused; the scenario printed by
   ``piezoloop scenario FILE`` reads back.
"""

import json
import math
import os
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import _files, baselines, digital, sampled
from piezoloop.params import PiezoloopError
from cli_helpers import assert_one_error_line, call






def temporaries(directory):
    return sorted(p.name for p in Path(directory).rglob(f"*{_files.TEMP_SUFFIX}"))


@pytest.fixture
def in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture(autouse=True)
def no_traceback_env(monkeypatch):
    monkeypatch.delenv("PIEZOLOOP_TRACEBACK", raising=False)


# --- 1. bad values: one error naming the key --------------------------------------------------

@pytest.mark.parametrize("make, key", [
    (lambda: pl.Sensor(noise_um=0.01, seed=-1), "seed"),
    (lambda: pl.Sensor(seed=float("inf")), "seed"),
    (lambda: pl.Sensor(seed=1.5), "seed"),
    (lambda: pl.Sensor(bits=8, range_um=(-1.0, 0.0, 1.0)), "range_um"),
    (lambda: pl.Sensor(bits=8, range_um="ab"), "range_um"),
    (lambda: pl.Amplifier(u_min="a"), "u_min"),
    (lambda: pl.Amplifier(u_max=math.nan), "u_max"),
], ids=["seed -1", "seed inf", "seed 1.5", "range 3 entries", "range string", "u_min 'a'",
        "u_max nan"])
def test_bad_block_values_are_one_error_naming_the_key(make, key):
    with pytest.raises(PiezoloopError, match=key):
        make()


@pytest.mark.parametrize("body, key", [
    ("[sensor]\nseed = -1\n", "seed"),
    ("[sensor]\nbits = 8\nrange_um = [-1.0, 0.0, 1.0]\n", "range_um"),
    ("[amplifier]\nu_min = \"a\"\n", "u_min"),
    ("[amplifier]\nu_max = nan\n", "u_max"),
], ids=["seed -1", "range 3 entries", "u_min string", "u_max nan"])
def test_bad_scenario_blocks_are_one_error_line(capsys, in_tmp, body, key):
    (in_tmp / "s.toml").write_text("[run]\nsample_time = 1e-4\n" + body)
    for command in (["simulate", "--scenario", "s.toml"], ["scenario", "s.toml"]):
        line = assert_one_error_line(*call(capsys, *command))
        assert "s.toml" in line and key in line


def test_a_huge_delay_is_refused_with_the_bound_before_allocating(capsys, in_tmp):
    tracemalloc.start()
    try:
        for make in (lambda: sampled.simulate_sampled(sample_time=1e-4, delay_samples=10 ** 12),
                     lambda: pl.Controller(delay_samples=10 ** 12),
                     lambda: pl.Controller("pi", delay_samples=10 ** 12),
                     lambda: digital.SampledPlant(pl.TABLE_I[1], 1e-4, 10 ** 12)):
            with pytest.raises(PiezoloopError, match=r"delay_samples = 1,000,000,000,000 .*"
                                                     r"limit of 10,000.*GiB"):
                make()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50e6
    (in_tmp / "s.toml").write_text("[run]\nsample_time = 1e-4\ndelay_samples = 1000000000000\n")
    line = assert_one_error_line(*call(capsys, "simulate", "--scenario", "s.toml"))
    assert "[run]" in line and "delay_samples" in line
    assert digital.check_delay_samples(digital.MAX_DELAY_SAMPLES) == digital.MAX_DELAY_SAMPLES


def test_feedforward_pi_on_set_4_is_refused_before_the_run_with_the_reason(capsys):
    """Set 4's loop runs away (h to 1.8e15 µm on the 80 µm loop): the compensator has no
    inverse to follow. Before: numpy warnings, then a LinAlgError from the loop analysis."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", pl.BoucWenClassWarning)
        with pytest.raises(PiezoloopError, match="no inverse compensator"):
            pl.simulate(4, "feedforward-pi", t_end=1.0, **digital.REALISTIC)
        with pytest.raises(PiezoloopError, match="no inverse compensator"):
            baselines.tune("feedforward-pi", pl.TABLE_I[4])
    rc, out, err = call(capsys, "simulate", "--set", "4", "--controller", "feedforward-pi",
                        "--condition", "realistic", "--t-end", "1")
    lines = err.splitlines()
    assert rc == 2 and lines[-1].startswith("error: ") and "no inverse compensator" in lines[-1]
    assert all(x.startswith("warning: ") and "RuntimeWarning" not in x for x in lines[:-1])
    assert "Traceback" not in err and "internal error" not in err


# --- 2. the continuous loop's checks in the sampled loop and the hand -------------------------

SAMPLED_RUNS = {
    "corrected": lambda **kw: sampled.simulate_sampled(1, "corrected", t_end=0.01,
                                                       sample_time=1e-4, **kw),
    "pi": lambda **kw: pl.simulate(1, "pi", t_end=0.01, sample_time=1e-4, **kw),
    "corners": lambda **kw: sampled.corners(1, t_end=0.01, sample_time=1e-4, workers=1,
                                            fields=("tau",), **kw),
}


@pytest.mark.parametrize("run", SAMPLED_RUNS, ids=list(SAMPLED_RUNS))
@pytest.mark.parametrize("option", [dict(bound=-1.0), dict(bound=0.0), dict(bound=math.nan),
                                    dict(bound="1e6"), dict(metrics_from=math.nan),
                                    dict(metrics_from=math.inf)],
                         ids=["bound -1", "bound 0", "bound nan", "bound str",
                              "metrics_from nan", "metrics_from inf"])
def test_the_sampled_loop_refuses_what_the_continuous_loop_refuses(run, option):
    (key,) = option
    with pytest.raises(PiezoloopError, match=key):
        SAMPLED_RUNS[run](**option)


@pytest.mark.parametrize("option", [dict(bound=math.nan), dict(bound=-1.0),
                                    dict(metrics_from=math.nan)],
                         ids=["bound nan", "bound -1", "metrics_from nan"])
def test_the_continuous_loop_refuses_them_too(option):
    (key,) = option
    with pytest.raises(PiezoloopError, match=key):
        pl.simulate(t_end=0.01, **option)


@pytest.mark.parametrize("record_every", [1.7, 2.0, 0, True, "2"])
def test_the_hand_refuses_a_record_interval_that_is_no_count(record_every):
    with pytest.raises(PiezoloopError, match="record_every"):
        pl.hand.grasp(t_end=0.01, record_every=record_every)


# --- 3. nothing reported as measured when nothing was -----------------------------------------

@pytest.mark.parametrize("argv, words", [
    (["--sample-time", "20", "--t-end", "10"], ["t_end = 10 s", "sample_time = 20 s",
                                                "fewer than 2 samples"]),
    (["--sample-time", "3e-4", "--t-end", "1"], ["t_end = 1 s", "sample_time = 0.0003 s",
                                                 "whole number of samples"]),
], ids=["one sample", "not whole"])
def test_a_horizon_of_too_few_or_partial_samples_is_refused_naming_both(capsys, argv, words):
    line = assert_one_error_line(*call(capsys, "simulate", *argv))
    for w in words:
        assert w in line, line
    with pytest.raises(PiezoloopError, match="fewer than 2 samples"):
        sampled.simulate_sampled(t_end=10.0, sample_time=20.0)
    with pytest.raises(PiezoloopError, match="whole number of samples"):
        pl.simulate(1, "pi", t_end=1.0, sample_time=3e-4)


def test_a_run_shorter_than_the_metric_window_reports_none(capsys):
    """1 s of run, the window from 2 s: no error, no limit cycle was measured (was
    oscillating: false, limit_cycle_um: 0.0)."""
    r = sampled.simulate_sampled(1, "corrected", t_end=1.0, sample_time=1e-4)
    m = r.metrics
    assert not r.diverged
    for key in ("max_abs_error_um", "rms_error_um", "limit_cycle_um", "limit_cycle_hz",
                "oscillating"):
        assert m[key] is None, key
    rc, out, err = call(capsys, "simulate", "--sample-time", "1e-4", "--t-end", "1", "--json")
    assert rc == 0 and "warning" not in err, err
    doc = json.loads(out)
    assert doc["oscillating"] is None and doc["limit_cycle_um"] is None


def test_a_metric_window_of_too_few_samples_measures_no_limit_cycle():
    t = np.arange(2 ** 14) * 1e-4
    line = 0.01 * np.sin(2 * np.pi * 500.0 * t)
    assert digital.limit_cycle(t, line, 0.0)[0] == pytest.approx(0.01, rel=0.16)
    n = digital.LIMIT_CYCLE_MIN_SAMPLES
    assert digital.limit_cycle(t, line, t[-n + 1]) == (None, None)   # n - 1 samples
    assert digital.limit_cycle(t, line, t[-n])[0] is not None         # n samples
    slow = np.arange(1000) * 1e-2      # Nyquist 50 Hz: no line above 200 Hz exists
    assert digital.limit_cycle(slow, np.sin(slow), 0.0) == (None, None)


def test_a_mode_far_above_the_sampling_frequency_is_refused():
    """A 1e15 Hz mode changed the stage's DC gain by 3 % through the ZOH in float64."""
    with pytest.raises(PiezoloopError, match=r"f_hz = 1e\+15 Hz .*100 x the sampling"):
        sampled.simulate_sampled(t_end=0.01, sample_time=1e-4, modes=[(1e15, 0.02)])
    with pytest.raises(PiezoloopError, match="bandwidth_hz"):
        sampled.simulate_sampled(t_end=0.01, sample_time=1e-4,
                                 sensor=pl.Sensor(bandwidth_hz=1e9))
    with pytest.raises(PiezoloopError, match="f_hz"):
        digital.SampledPlant(pl.TABLE_I[1], 1e-4, modes=[(1e15, 0.02)])
    # at the bound the ZOH keeps the DC gain
    f = digital.FAST_DYNAMICS_FACTOR / 1e-4
    digital.check_fast_dynamics([(f, 0.02)], None, 1e-4)
    sys = digital.linear_plant(1e-3, [(f, 0.02)])
    Phi, Gam = digital.zoh(sys, 1e-4)
    dc = np.asarray(sys.C)[0] @ np.linalg.solve(np.eye(Phi.shape[0]) - Phi, Gam[:, 0])
    assert dc == pytest.approx(1.0, rel=1e-7)


# --- 4. outputs -------------------------------------------------------------------------------

def _fail_moving(monkeypatch, nth):
    """Moving the ``nth`` staged file into place (``os.replace`` or, for a file that is
    new, ``os.link``) fails with EIO; the other moves, and the backups' links, work."""
    moves = []

    def failing(real):
        def move(src, dst, *args, **kwargs):
            if (str(src).endswith(_files.TEMP_SUFFIX)
                    and not str(dst).endswith(_files.TEMP_SUFFIX)):
                moves.append(dst)
                if len(moves) == nth:
                    raise OSError(5, os.strerror(5))
            return real(src, dst, *args, **kwargs)
        return move
    monkeypatch.setattr(_files.os, "replace", failing(os.replace))
    monkeypatch.setattr(_files.os, "link", failing(os.link))
    return moves


@pytest.mark.parametrize("hard_links", [True, False], ids=["links", "no hard links"])
@pytest.mark.parametrize("overwrite", [True, False], ids=["force", "new set"])
def test_a_set_is_committed_together_or_not_at_all(tmp_path, monkeypatch, hard_links,
                                                   overwrite):
    if not hard_links:
        def no_link(src, dst):
            raise OSError(1, os.strerror(1))
        monkeypatch.setattr(_files.os, "link", no_link)
    names = ["a.json", "b.md", "c.png", "d.png"]
    previous = {n: f"old {n}".encode() for n in names}
    if overwrite:
        for n, data in previous.items():
            (tmp_path / n).write_bytes(data)
            os.chmod(tmp_path / n, 0o640)
    inodes = {n: (tmp_path / n).stat().st_ino for n in names} if overwrite else {}
    _fail_moving(monkeypatch, 3)
    with pytest.raises(OSError), _files.StagedFiles() as staged:
        for n in names:
            staged.add(tmp_path / n, lambda fh, n=n: fh.write(f"new {n}".encode()),
                       overwrite=overwrite)
        staged.commit()
    if overwrite:
        assert {n: (tmp_path / n).read_bytes() for n in names} == previous
        assert all(stat_mode(tmp_path / n) == 0o640 for n in names)
        if hard_links:   # the very files, not copies
            assert {n: (tmp_path / n).stat().st_ino for n in names} == inodes
    else:
        assert sorted(os.listdir(tmp_path)) == []
    assert temporaries(tmp_path) == []


def stat_mode(path):
    return os.stat(path).st_mode & 0o777


def test_a_signal_while_committing_moves_the_set_back(tmp_path, monkeypatch):
    for n in "abc":
        (tmp_path / n).write_text(f"old {n}")
    real = os.replace
    count = []

    def replace(src, dst):
        if str(src).endswith(_files.TEMP_SUFFIX) and not str(dst).endswith(_files.TEMP_SUFFIX):
            count.append(dst)
            if len(count) == 3:
                raise KeyboardInterrupt
        return real(src, dst)
    monkeypatch.setattr(_files.os, "replace", replace)
    with pytest.raises(KeyboardInterrupt), _files.StagedFiles() as staged:
        for n in "abc":
            staged.add(tmp_path / n, lambda fh, n=n: fh.write(b"new"), overwrite=True)
        staged.commit()
    assert {n: (tmp_path / n).read_text() for n in "abc"} == {n: f"old {n}" for n in "abc"}
    assert temporaries(tmp_path) == []


def test_a_failed_force_run_of_hand_keeps_the_previous_set(capsys, in_tmp, monkeypatch):
    from piezoloop.cli.hand import OUTPUT_NAMES
    out = in_tmp / "grasp"
    out.mkdir()
    previous = {n: f"previous {n}".encode() for n in OUTPUT_NAMES}
    for n, data in previous.items():
        (out / n).write_bytes(data)
    _fail_moving(monkeypatch, 4)          # metrics, summary, one figure in; the next fails
    line = assert_one_error_line(*call(capsys, "hand", "--out", out, "--force"))
    assert "hand_" in line or "Input/output error" in line
    assert {n: (out / n).read_bytes() for n in OUTPUT_NAMES} == previous
    assert temporaries(in_tmp) == []


def _must_not_run(*args, **kwargs):
    raise AssertionError("computed although an output was bound to fail")


def test_a_directory_among_the_outputs_is_refused_before_computing(capsys, in_tmp,
                                                                   monkeypatch):
    from piezoloop import benchmark_suite
    from piezoloop.cli.hand import OUTPUT_NAMES
    monkeypatch.setattr(pl.hand, "grasp", _must_not_run)
    monkeypatch.setattr(benchmark_suite, "run_suite", _must_not_run)
    hand_out, bench_out = in_tmp / "grasp", in_tmp / "bench"
    hand_out.mkdir()
    bench_out.mkdir()
    for n in OUTPUT_NAMES:
        (hand_out / n).write_text("previous")
    (hand_out / "hand_forces.png").unlink()
    (hand_out / "hand_forces.png").mkdir()
    (bench_out / "results.json").write_text("previous")
    (bench_out / "tracking_steps.png").mkdir()
    line = assert_one_error_line(*call(capsys, "hand", "--out", hand_out, "--force"))
    assert "hand_forces.png is a directory" in line
    line = assert_one_error_line(*call(capsys, "benchmark", "--out", bench_out, "--quick",
                                       "--force"))
    assert "tracking_steps.png is a directory" in line
    # a figure of an earlier run is an existing output too, found before the suite runs
    (bench_out / "tracking_steps.png").rmdir()
    (bench_out / "results.json").unlink()
    (bench_out / "loops_steps.png").write_text("previous")
    line = assert_one_error_line(*call(capsys, "benchmark", "--out", bench_out, "--quick"))
    assert "loops_steps.png exists" in line and "--force" in line
    assert (bench_out / "loops_steps.png").read_text() == "previous"


def test_benchmark_refuses_an_empty_out(capsys, in_tmp, monkeypatch):
    from piezoloop import benchmark_suite
    monkeypatch.setattr(benchmark_suite, "run_suite", _must_not_run)
    for empty in ("", "  "):
        line = assert_one_error_line(*call(capsys, "benchmark", "--out", empty, "--quick"))
        assert "--out" in line and "empty" in line
    assert os.listdir(in_tmp) == []


def test_force_writes_through_a_symbolic_link(tmp_path):
    shared = tmp_path / "shared"
    shared.mkdir()
    (shared / "results.json").write_text("old")
    os.chmod(shared / "results.json", 0o640)
    link = tmp_path / "results.json"
    link.symlink_to(shared / "results.json")
    _files.write_atomic(link, lambda fh: fh.write(b"new"), overwrite=True)
    assert link.is_symlink() and link.read_text() == "new"
    assert (shared / "results.json").read_text() == "new"
    assert stat_mode(shared / "results.json") == 0o640
    with pytest.raises(_files.OutputExistsError, match="--force"):
        _files.write_atomic(link, lambda fh: fh.write(b"newer"))
    dangling = tmp_path / "dangling.json"
    dangling.symlink_to(tmp_path / "nowhere.json")
    with pytest.raises(PiezoloopError, match="symbolic link to .*nowhere.json"):
        _files.write_atomic(dangling, lambda fh: fh.write(b"new"), overwrite=True)
    assert not (tmp_path / "nowhere.json").exists()
    assert temporaries(tmp_path) == []


def test_the_printed_scenario_reads_back(capsys, in_tmp):
    """``u_min = -inf`` (no lower limit, the default) is TOML's -inf: printed and read."""
    (in_tmp / "s.toml").write_text("[run]\nsample_time = 1e-4\nt_end = 1.0\n"
                                   "[amplifier]\nu_max = 150.0\n")
    rc, out, err = call(capsys, "scenario", "s.toml")
    assert rc == 0, err
    assert "u_min = -inf" in out
    (in_tmp / "back.toml").write_text(out)
    rc, again, err = call(capsys, "scenario", "back.toml")
    assert rc == 0 and again == out, err
    read = pl.load_scenario(in_tmp / "back.toml")
    assert read.amplifier == pl.Amplifier(u_max=150.0)
    (in_tmp / "nan.toml").write_text("[run]\nsample_time = 1e-4\n[amplifier]\nu_min = nan\n")
    line = assert_one_error_line(*call(capsys, "scenario", "nan.toml"))
    assert "[amplifier]" in line and "u_min" in line


def test_a_grasp_above_the_memory_limit_is_refused_before_allocating(monkeypatch):
    """A 100 s grasp recording every step needs 0.61 GiB (the noise and the record of
    ``_hand_kernels.N_Z`` states and ``N_O`` outputs per finger): refused under a 50 MB limit,
    with the figure; recording every 100th step fits."""
    from piezoloop import _hand_kernels as HK
    monkeypatch.setenv("PIEZOLOOP_MEMORY_LIMIT", "50MB")
    n = 1_000_001
    gib = 8 * (3 * n + n * (1 + HK.N_Z + 3 * HK.N_O)) / 2 ** 30
    with pytest.raises(pl.PiezoloopError, match=rf"needs {gib:.3g} GiB, above the memory limit"):
        pl.hand.grasp(t_end=100.0)
    r = pl.hand.grasp(t_end=20.0, record_every=100)
    assert not r.metrics["diverged"]
