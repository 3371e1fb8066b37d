"""Reliability of outputs and of the CLI's failure modes.

1. Data loss: atomic writes, no-overwrite at the moment of writing, the
   ``reproduce`` marker only in a directory that is really piezoloop's.
2. Failures end in one ``error:`` line and exit 2: read-only folders, a full
   disk, a file as parent, empty paths, bad seeds, non-finite JSON, set 4's
   open loop, coarse ``reproduce --dt``, a corrupt numba cache, the
   last-resort handler.
3. Ctrl-C and SIGTERM: one line, exit 130 / 143, no partial or temporary file.
4. Permissions: new files ``0o666 & ~umask``, a replaced file keeps its mode.
5. Set-up: the Makefile finds a suitable interpreter or says what to install.
6. Markdown tables parse into the same number of cells on every row.

Read-only folders and full disks are real where the kernel allows it (a
private mount namespace via ``unshare -m``: a read-only bind mount, a small
tmpfs); the same paths are also checked in-process by injecting the OSError
into the writer, which runs everywhere.
"""

import errno
import importlib
import json
import os
import re
import shutil
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import piezoloop
from piezoloop import _files, _numba_cache
from piezoloop import cli as cli_module
from piezoloop.cli import EXIT_INTERRUPTED, EXIT_TERMINATED, TRACEBACK_ENV, main
from piezoloop.reproduce import MARKER

SRC = Path(piezoloop.__file__).resolve().parents[1]
REPO = SRC.parent
GOOD_TOML = "d_p = 1.0773\nA_bw = 0.40648\nB_bw = 0.00833\nG_bw = 0.00833\n"
FAST_REPRODUCE = ["--dt", "2e-4"]  # coarser steps are refused as unstable (guard.py)


def call(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def assert_one_error_line(rc, out, err, status=2):
    assert rc == status, (rc, out, err)
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and len(lines[0]) > len("error: ")
    assert "Traceback" not in err and "Traceback" not in out
    return lines[0]


def temporaries(directory):
    return sorted(p.name for p in Path(directory).rglob(f"*{_files.TEMP_SUFFIX}"))


def cli_subprocess(args, cwd, env=None, timeout=600, **kw):
    full_env = dict(os.environ, PYTHONPATH=str(SRC), **(env or {}))
    full_env.pop(TRACEBACK_ENV, None)
    return subprocess.run([sys.executable, "-m", "piezoloop", *map(str, args)], cwd=cwd,
                          env=full_env, capture_output=True, text=True, timeout=timeout, **kw)


@pytest.fixture
def in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture(autouse=True)
def no_traceback_env(monkeypatch):
    monkeypatch.delenv(TRACEBACK_ENV, raising=False)


def _can_unshare(tmp_path):
    if shutil.which("unshare") is None:
        return False
    target = tmp_path / "probe_mount"
    target.mkdir()
    proc = subprocess.run(["unshare", "-m", "sh", "-c",
                           f"mount -t tmpfs -o size=64k tmpfs '{target}'"],
                          capture_output=True)
    target.rmdir()
    return proc.returncode == 0


@pytest.fixture
def unshare(tmp_path):
    """``unshare(setup, args, after)``: the CLI in a private mount namespace.

    ``setup`` runs first (mounts), then ``piezoloop args`` (its stdout and
    stderr are returned), then ``after`` (checks that need the mounts, which
    vanish with the namespace; they report through files).
    """
    if not _can_unshare(tmp_path):
        pytest.skip("no private mount namespace here (unshare -m needs CAP_SYS_ADMIN)")

    def run(setup, args, after="true"):
        env = dict(os.environ, PYTHONPATH=str(SRC))
        env.pop(TRACEBACK_ENV, None)
        cmd = " ".join([sys.executable, "-m", "piezoloop", *(f"'{a}'" for a in args)])
        script = f"{setup} || exit 99; {cmd}; rc=$?; {{ {after}; }} >/dev/null 2>&1; exit $rc"
        return subprocess.run(["unshare", "-m", "sh", "-c", script], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=600)
    return run


# --- 1. data loss -------------------------------------------------------------------------

def test_full_disk_keeps_the_previous_file(unshare, tmp_path):
    disk = tmp_path / "disk"
    disk.mkdir()
    previous = np.random.default_rng(1).bytes(300_000)
    (tmp_path / "prev").write_bytes(previous)
    # 1 s at 1e-4 s is ~2 MB of CSV; the 600 kB disk holds the old 300 kB file, not both
    proc = unshare(f"mount -t tmpfs -o size=600k tmpfs '{disk}' && "
                   f"cp '{tmp_path}/prev' '{disk}/run.csv'",
                   ["simulate", "--t-end", "1", "--save", f"{disk}/run.csv", "--force"],
                   after=f"cp '{disk}/run.csv' '{tmp_path}/after.csv'; "
                         f"ls -A '{disk}' > '{tmp_path}/listing.txt'")
    line = assert_one_error_line(proc.returncode, proc.stdout, proc.stderr)
    assert "No space left" in line and "run.csv" in line
    assert (tmp_path / "after.csv").read_bytes() == previous
    assert (tmp_path / "listing.txt").read_text().split() == ["run.csv"]


def test_enospc_while_writing_keeps_the_previous_file(capsys, in_tmp, monkeypatch):
    previous = b"t_s,y_um\n0,1\n" * 1000
    (in_tmp / "run.csv").write_bytes(previous)

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(_files.os, "fsync", full)
    rc, out, err = call(capsys, "simulate", "--t-end", "0.05", "--save", "run.csv", "--force")
    line = assert_one_error_line(rc, out, err)
    assert "No space left" in line and "run.csv" in line and ".tmp" not in line
    assert (in_tmp / "run.csv").read_bytes() == previous
    assert temporaries(in_tmp) == []


@pytest.fixture
def marked_dir(tmp_path):
    """A directory of an earlier reproduce: the marker and recognisable figure bytes."""
    out = tmp_path / "results"
    out.mkdir()
    (out / MARKER).write_text("written by piezoloop reproduce\n")
    previous = {}
    for name in ("fig4.png", "fig5.png", "fig9_published.png", "summary.md", "metrics.json"):
        previous[name] = f"previous {name}".encode() * 100
        (out / name).write_bytes(previous[name])
    return out, previous


def test_reproduce_failing_mid_figures_keeps_every_previous_file(capsys, marked_dir,
                                                                 monkeypatch):
    out, previous = marked_dir
    import matplotlib.figure

    real = matplotlib.figure.Figure.savefig
    calls = []

    def savefig(self, fh, *a, **kw):
        calls.append(1)
        if len(calls) == 3:  # half a PNG, then the disk is full
            fh.write(b"\x89PNG half")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(self, fh, *a, **kw)
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    rc, out_, err = call(capsys, "reproduce", "--out", out, *FAST_REPRODUCE)
    assert_one_error_line(rc, out_, err)
    for name, data in previous.items():
        assert (out / name).read_bytes() == data, name
    assert temporaries(out) == []
    assert not (out / "fig6.png").exists()  # nothing new was moved in either


@pytest.mark.parametrize("bad", [["--dt", "1"], ["--dt", "0"], ["--dt", "3e-4"],
                                 ["--params", "missing.toml"], ["--solver", "rk45"]],
                         ids=["dt-coarse", "dt-zero", "dt-not-dividing", "params-missing",
                              "solver"])
def test_failed_reproduce_does_not_mark_a_user_folder(capsys, in_tmp, bad):
    mine = in_tmp / "mydir"
    mine.mkdir()
    (mine / "summary.md").write_text("my own notes\n")
    assert_one_error_line(*call(capsys, "reproduce", "--out", mine, *bad))
    assert not (mine / MARKER).exists()
    assert sorted(p.name for p in mine.iterdir()) == ["summary.md"]
    # the next, valid run still refuses the user's summary.md without --force
    line = assert_one_error_line(*call(capsys, "reproduce", "--out", mine, *FAST_REPRODUCE))
    assert "--force" in line and "summary.md" in line
    assert (mine / "summary.md").read_text() == "my own notes\n"
    assert not (mine / MARKER).exists()


def test_failed_reproduce_creates_nothing(capsys, in_tmp):
    assert_one_error_line(*call(capsys, "reproduce", "--out", "new/results", "--dt", "1"))
    assert not (in_tmp / "new").exists()


def test_save_race_exactly_one_writer_wins(capsys, in_tmp, monkeypatch):
    """A second simulate writes same.csv while the first is still computing."""
    sim = importlib.import_module("piezoloop.api")

    real_run = sim.run
    state = {"rival_rc": None}

    def run(*a, **kw):
        if state["rival_rc"] is None:
            state["rival_rc"] = "running"
            state["rival_rc"] = main(["simulate", "--t-end", "0.02", "--save", "same.csv"])
        return real_run(*a, **kw)
    monkeypatch.setattr(sim, "run", run)
    rc, out, err = call(capsys, "simulate", "--t-end", "0.01", "--save", "same.csv")
    assert state["rival_rc"] == 0
    line = assert_one_error_line(rc, out, "\n".join(l for l in err.splitlines()
                                                    if l.startswith("error")))
    assert "same.csv exists" in line and "--force" in line
    rows = np.loadtxt(in_tmp / "same.csv", delimiter=",", skiprows=1)
    assert rows.shape[0] == 201  # the rival's 0.02 s, not the loser's 0.01 s
    assert temporaries(in_tmp) == []


def test_save_race_between_two_processes(tmp_path):
    """The issue's case: two runs started 0.5 s apart, each computing for ~1 s."""
    env = dict(os.environ, PYTHONPATH=str(SRC))
    env.pop(TRACEBACK_ENV, None)
    cmd = [sys.executable, "-m", "piezoloop", "simulate", "--solver", "adaptive", "--dt", "0.1",
           "--t-end", "200", "--save", "same.csv"]
    first = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
    time.sleep(0.5)
    second = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)
    outcomes = [(p.wait(timeout=600), p.stderr.read()) for p in (first, second)]
    for p in (first, second):
        p.stderr.close()
    assert sorted(rc for rc, _ in outcomes) == [0, 2], outcomes
    loser_err = next(err for rc, err in outcomes if rc == 2)
    line = assert_one_error_line(2, "", loser_err)
    assert "same.csv exists" in line and "--force" in line
    assert np.loadtxt(tmp_path / "same.csv", delimiter=",", skiprows=1).shape == (2001, 10)
    assert temporaries(tmp_path) == []


def test_exclusive_write_has_one_winner_among_threads(tmp_path):
    target = tmp_path / "same.csv"
    n = 8
    barrier = threading.Barrier(n)
    outcome = [None] * n

    def writer(i):
        def write(fh):
            barrier.wait()  # every writer has its temporary before any moves it in
            fh.write(f"writer {i}\n".encode())
        try:
            _files.write_atomic(target, write, overwrite=False)
            outcome[i] = "won"
        except _files.OutputExistsError:
            outcome[i] = "refused"
    threads = [threading.Thread(target=writer, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert outcome.count("won") == 1 and outcome.count("refused") == n - 1
    assert target.read_text() == f"writer {outcome.index('won')}\n"
    assert temporaries(tmp_path) == []


def test_exclusive_write_without_hard_links(tmp_path, monkeypatch):
    """File systems without hard links (FAT, some network mounts): same promise."""
    def no_link(src, dst):
        raise OSError(errno.EPERM, os.strerror(errno.EPERM), src)
    monkeypatch.setattr(_files.os, "link", no_link)
    target = tmp_path / "t.txt"
    _files.write_atomic(target, lambda fh: fh.write(b"first"))
    with pytest.raises(_files.OutputExistsError):
        _files.write_atomic(target, lambda fh: fh.write(b"second"))
    assert target.read_bytes() == b"first" and temporaries(tmp_path) == []


def test_hand_failing_mid_write_keeps_every_previous_file(capsys, in_tmp, monkeypatch):
    from piezoloop.cli.hand import OUTPUT_NAMES
    out = in_tmp / "grasp"
    out.mkdir()
    previous = {name: f"previous {name}".encode() for name in OUTPUT_NAMES}
    for name, data in previous.items():
        (out / name).write_bytes(data)
    calls = []
    real_fsync = _files.os.fsync

    def fsync(fd):
        calls.append(fd)
        if len(calls) == 4:  # metrics, summary, one figure written; the next: disk full
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_fsync(fd)
    monkeypatch.setattr(_files.os, "fsync", fsync)
    line = assert_one_error_line(*call(capsys, "hand", "--out", out, "--force"))
    assert "No space left" in line
    assert {n: (out / n).read_bytes() for n in OUTPUT_NAMES} == previous
    assert temporaries(in_tmp) == []


def test_force_replaces_atomically_with_the_new_content(capsys, in_tmp):
    (in_tmp / "r.csv").write_text("old\n")
    rc, _, err = call(capsys, "simulate", "--t-end", "0.01", "--save", "r.csv", "--force")
    assert rc == 0, err
    assert np.loadtxt(in_tmp / "r.csv", delimiter=",", skiprows=1).shape[0] == 101
    assert temporaries(in_tmp) == []


# --- 2. one error line, exit 2 --------------------------------------------------------------

def _read_only(directory):
    return f"mount --bind '{directory}' '{directory}' && mount -o remount,ro,bind '{directory}'"


@pytest.mark.parametrize("command", ["simulate", "reproduce", "excite", "identify", "hand"])
def test_read_only_folder_is_refused_before_computing(unshare, tmp_path, command):
    ro = tmp_path / "ro"
    ro.mkdir()
    (tmp_path / "data.csv").write_text("t,u,y\n0,0,0\n")
    args = {"simulate": ["simulate", "--save", f"{ro}/run.csv"],
            "reproduce": ["reproduce", "--out", f"{ro}/results"],
            "excite": ["excite", "--out", f"{ro}/exc.csv"],
            "identify": ["identify", f"{tmp_path}/data.csv", "--out", f"{ro}/p.toml"],
            "hand": ["hand", "--out", f"{ro}/grasp"]}[command]
    proc = unshare(_read_only(ro), args)
    line = assert_one_error_line(proc.returncode, proc.stdout, proc.stderr)
    assert "Read-only file system" in line and str(ro) in line
    assert list(ro.iterdir()) == []


def _deny_writes_in(monkeypatch, directory, err=errno.EACCES):
    real_open = os.open
    directory = str(Path(directory).resolve())

    def guarded(path, flags, *a, **kw):
        if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT) and \
                str(Path(path).resolve().parent).startswith(directory):
            raise OSError(err, os.strerror(err), str(path))
        return real_open(path, flags, *a, **kw)
    monkeypatch.setattr(_files.os, "open", guarded)


@pytest.mark.parametrize("command", ["simulate", "reproduce", "excite", "identify", "hand"])
def test_unwritable_folder_is_refused_before_computing(capsys, in_tmp, monkeypatch, command):
    """Same as above, everywhere: the writer's os.open raises PermissionError."""
    locked = in_tmp / "locked"
    locked.mkdir()
    (in_tmp / "data.csv").write_text("t,u,y\n0,0,0\n")
    _deny_writes_in(monkeypatch, locked)

    def must_not_run(*a, **kw):
        raise AssertionError("computed before checking the output")
    monkeypatch.setattr(importlib.import_module("piezoloop.api"), "run", must_not_run)
    monkeypatch.setattr(importlib.import_module("piezoloop.identification"), "identify", must_not_run)
    monkeypatch.setattr(importlib.import_module("piezoloop.hand"), "grasp", must_not_run)
    args = {"simulate": ["simulate", "--save", locked / "run.csv"],
            "reproduce": ["reproduce", "--out", locked / "results"],
            "excite": ["excite", "--out", locked / "exc.csv"],
            "identify": ["identify", "data.csv", "--out", locked / "p.toml"],
            "hand": ["hand", "--out", locked / "grasp"]}[command]
    line = assert_one_error_line(*call(capsys, *args))
    assert "Permission denied" in line and "locked" in line
    assert list(locked.iterdir()) == []


@pytest.mark.parametrize("args", [
    ["simulate", "--save", "afile/run.csv"],
    ["simulate", "--save", ""],
    ["simulate", "--save", " "],
    ["excite", "--out", ""],
    ["excite", "--out", "afile/e.csv"],
    ["identify", "data.csv", "--out", ""],
    ["identify", "data.csv", "--plot", ""],
    ["reproduce", "--out", ""],
    ["reproduce", "--out", "afile/results"],
    ["excite", "--out", "e.csv", "--simulate", "--noise-um", "0.1", "--seed", "-1"],
    ["identify", "data.csv", "--seed", "-3"],
], ids=["save-under-file", "save-empty", "save-blank", "excite-empty", "excite-under-file",
        "identify-empty", "identify-plot-empty", "reproduce-empty", "reproduce-under-file", "excite-negative-seed",
        "identify-negative-seed"])
def test_bad_output_paths_and_seeds_are_one_error_line(capsys, in_tmp, args):
    (in_tmp / "afile").write_text("a file, not a folder")
    (in_tmp / "data.csv").write_text("t,u,y\n0,0,0\n")
    before = sorted(p.name for p in in_tmp.iterdir())
    assert_one_error_line(*call(capsys, *args))
    assert sorted(p.name for p in in_tmp.iterdir()) == before
    assert (in_tmp / "afile").read_text() == "a file, not a folder"


def test_tiny_tau_gives_valid_json_or_one_clear_error(capsys, in_tmp):
    """The issue's case; the issue allows either outcome (null + warning, or a refusal)."""
    (in_tmp / "tiny.toml").write_text(GOOD_TOML + "tau = 1e-300\n")
    rc, out, err = call(capsys, "simulate", "--params", "tiny.toml", "--t-end", "0.1", "--json")
    if rc == 0:
        m = json.loads(out)  # strict JSON: no Infinity, no NaN
        assert all(v is None or not isinstance(v, float) or np.isfinite(v) for v in m.values())
        assert all(line.startswith("warning: ") for line in err.splitlines())
    else:
        line = assert_one_error_line(rc, out, err)
        assert "internal error" not in line


def test_non_finite_metrics_give_valid_json_with_a_warning(capsys, monkeypatch):
    sim = importlib.import_module("piezoloop.api")
    real_run = sim.run

    def run(*a, **kw):
        result = real_run(*a, **kw)
        result.metrics.update(max_abs_udot_V_per_s=float("inf"), rms_error_um=float("nan"))
        return result
    monkeypatch.setattr(sim, "run", run)
    rc, out, err = call(capsys, "simulate", "--t-end", "0.01", "--json")
    assert rc == 0, err
    m = json.loads(out)  # strict JSON: no Infinity, no NaN
    assert m["max_abs_udot_V_per_s"] is None and m["rms_error_um"] is None
    warned = [line for line in err.splitlines() if "not a finite number" in line]
    assert len(warned) == 2 and all(line.startswith("warning: ") for line in warned)
    assert any("max_abs_udot_V_per_s" in line for line in warned)


def test_json_safe_replaces_every_non_finite_value():
    from piezoloop.io import NonFiniteWarning, json_text
    obj = {"a": float("inf"), "b": [1.0, float("nan"), np.float64(-np.inf)], "c": 2}
    with pytest.warns(NonFiniteWarning):
        assert json.loads(json_text(obj)) == {"a": None, "b": [1.0, None, None], "c": 2}


def test_open_loop_of_set_4_is_a_normal_diverged_result(capsys):
    rc, out, err = call(capsys, "simulate", "--set", "4", "--controller", "open-loop",
                        "--t-end", "10", "--json")
    assert rc == 0, err
    m = json.loads(out)
    assert m["set"] == 4 and m["controller"] == "open-loop" and m["diverged"] is True
    assert "Traceback" not in err
    assert all(line.startswith("warning: ") for line in err.splitlines())
    assert any("diverges before its output reaches" in line for line in err.splitlines())


def test_open_loop_divergence_is_an_error_where_not_handled():
    from piezoloop.params import PiezoloopError
    from piezoloop.reproduce import OpenLoopDiverged
    assert issubclass(OpenLoopDiverged, PiezoloopError)


def test_arithmetic_overflow_from_the_options_is_one_error_line(capsys, in_tmp):
    line = assert_one_error_line(*call(capsys, "excite", "--out", "e.csv", "--duration",
                                       "1e308", "--rate", "1e10"))
    assert not (in_tmp / "e.csv").exists()
    assert "Traceback" not in line


@pytest.mark.parametrize("exc", [OverflowError("math range error"),
                                 FloatingPointError("overflow encountered"),
                                 ZeroDivisionError("float division by zero"),
                                 OSError(errno.EIO, "Input/output error")])
def test_arithmetic_and_os_errors_are_one_error_line(capsys, in_tmp, monkeypatch, exc):
    def boom(*a, **kw):
        raise exc
    monkeypatch.setattr(importlib.import_module("piezoloop.api"), "run", boom)
    line = assert_one_error_line(*call(capsys, "simulate", "--save", "r.csv"))
    assert type(exc).__name__ in line or exc.args[-1] in line
    assert not (in_tmp / "r.csv").exists() and temporaries(in_tmp) == []


def test_unexpected_exception_is_one_internal_error_line(capsys, monkeypatch):
    def bug(*a, **kw):
        raise RuntimeError("a bug")
    monkeypatch.setattr(importlib.import_module("piezoloop.api"), "run", bug)
    line = assert_one_error_line(*call(capsys, "simulate"))
    assert line.startswith("error: internal error: RuntimeError: a bug") and "report" in line
    # for debugging (and for tests that want to see bugs) the traceback comes through
    monkeypatch.setenv(TRACEBACK_ENV, "1")
    with pytest.raises(RuntimeError, match="a bug"):
        main(["simulate"])


def test_library_calls_still_raise(tmp_path):
    """The handlers live in cli.main only: the library raises as before."""
    from piezoloop.io import save_columns
    with pytest.raises(NotADirectoryError):
        (tmp_path / "f").write_text("x")
        save_columns({"t": [0.0]}, tmp_path / "f" / "x.csv")


def test_published_evidence_of_a_run_that_diverged_at_once():
    """The cause of ``reproduce --dt 1``'s IndexError: a one-sample run."""
    from piezoloop.control import published_failure_evidence
    r = piezoloop.simulate(set=1, controller="published", t_end=1.0, dt=1.0, solver="stiff")
    assert len(r.t) <= 2
    ev = published_failure_evidence(r)
    assert ev["set"] == 1 and ev["assumption4_ratio_first_100ms"] is None


@pytest.mark.parametrize("garble", ["truncate", "garble-code"])
def test_corrupt_numba_cache_recovers_by_itself(tmp_path, garble):
    import numba.core.caching as caching
    import piezoloop._kernels as kernels

    piezoloop.simulate(t_end=0.01)  # the in-tree cache holds every kernel simulate loads
    source_dirs = _numba_cache.cache_dirs()
    cache_root = tmp_path / "numba_cache"
    sub = cache_root / caching._CacheLocator.get_suitable_cache_subpath(kernels.__file__)
    sub.mkdir(parents=True)
    if not any(f for d in source_dirs for f in d.glob("*.nbi")):
        pytest.skip("numba keeps no cache files here to corrupt")
    stamps = {}
    for d in source_dirs:
        for f in list(d.glob("*.nbi")) + list(d.glob("*.nbc")):
            data, m = f.read_bytes(), f.stat().st_size // 2
            if garble == "truncate":  # an interrupted write: every file cut in half
                data = data[:m]
            elif f.suffix == ".nbc":  # flipped bits in the compiled code, index intact
                data = data[:m] + b"\xff" * 64 + data[m + 64:]
            (sub / f.name).write_bytes(data)
        # the stamp of the kernels' sources (_numba_cache.drop_if_sources_changed) is
        # intact: the files were cut after it was written, so the import keeps them. The
        # kernels of subpackages (models/, laws/, letters/, ...) have their own folders and
        # stamps; copied into one folder here, the stamps are merged (each names the
        # modules it vouches for)
        if (d / _numba_cache.STAMP).is_file():
            stamps.update(json.loads((d / _numba_cache.STAMP).read_text()))
    (sub / _numba_cache.STAMP).write_text(json.dumps(stamps))
    env = {"NUMBA_CACHE_DIR": str(cache_root)}
    proc = cli_subprocess(["simulate", "--t-end", "0.01", "--json"], tmp_path, env)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["set"] == 1
    assert "Traceback" not in proc.stderr
    assert "compile cache was unreadable" in proc.stderr, proc.stderr
    assert all(line.startswith("warning: ") for line in proc.stderr.splitlines())
    again = cli_subprocess(["simulate", "--t-end", "0.01", "--json"], tmp_path, env)
    assert again.returncode == 0 and "cache" not in again.stderr, again.stderr
    assert json.loads(again.stdout) == json.loads(proc.stdout)


# --- 3. Ctrl-C and SIGTERM ----------------------------------------------------------------

def test_ctrl_c_is_one_line_exit_130_and_leaves_no_file(capsys, in_tmp, monkeypatch):
    import matplotlib.figure

    def interrupted(self, *a, **kw):
        raise KeyboardInterrupt
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", interrupted)
    rc, out, err = call(capsys, "reproduce", "--out", "res", *FAST_REPRODUCE)
    assert_one_error_line(rc, out, err, status=EXIT_INTERRUPTED)
    assert temporaries(in_tmp) == []
    assert not (in_tmp / "res").exists()  # the directory it had created is gone again


def test_sigterm_during_reproduce_keeps_previous_figures(marked_dir):
    out, previous = marked_dir
    env = dict(os.environ, PYTHONPATH=str(SRC))
    env.pop(TRACEBACK_ENV, None)
    proc = subprocess.Popen([sys.executable, "-m", "piezoloop", "reproduce", "--out", str(out),
                             *FAST_REPRODUCE], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 600
        while not temporaries(out):  # the figures are being written: now
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.002)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert_one_error_line(proc.returncode, "", stderr, status=EXIT_TERMINATED)
    assert "SIGTERM" in stderr
    for name, data in previous.items():
        assert (out / name).read_bytes() == data, name
    assert temporaries(out) == []


@pytest.mark.parametrize("signal_exc,status,words", [
    (cli_module.Terminated, EXIT_TERMINATED, "terminated by SIGTERM"),
    (KeyboardInterrupt, EXIT_INTERRUPTED, "interrupted"),
])
def test_a_signal_inside_an_extensions_import_is_the_signal(monkeypatch, capsys, signal_exc,
                                                             status, words):
    """pybind11's modules (matplotlib's, imported while a figure is written) raise
    ``ImportError("initialization failed")`` from the exception that interrupted their
    initialisation: a SIGTERM there was an internal error with exit status 2 (a fresh
    clone's make test, test_sigterm_during_reproduce_keeps_previous_figures)."""
    def interrupted_import(argv):
        try:
            raise signal_exc()
        except BaseException as exc:  # noqa: B902 -- as pybind11's PYBIND11_MODULE does
            raise ImportError("initialization failed") from exc

    monkeypatch.setattr(cli_module, "_invoke_recovering_cache", interrupted_import)
    assert main(["simulate"]) == status
    err = capsys.readouterr().err
    assert err.startswith(f"error: {words}") and len(err.strip().splitlines()) == 1


def test_an_error_in_the_clean_up_after_a_signal_is_its_own(monkeypatch, capsys):
    """Only ``raise ... from`` makes an error the signal's: one raised while handling it (its
    ``__context__``), by a clean-up that failed, is reported as itself."""
    monkeypatch.delenv(TRACEBACK_ENV, raising=False)

    def failing_clean_up(argv):
        try:
            raise cli_module.Terminated()
        except BaseException:  # noqa: B902
            raise ValueError("the clean-up failed")

    monkeypatch.setattr(cli_module, "_invoke_recovering_cache", failing_clean_up)
    assert main(["simulate"]) == 2
    assert "internal error: ValueError: the clean-up failed" in capsys.readouterr().err


def test_main_restores_the_sigterm_handler(capsys):
    before = signal.getsignal(signal.SIGTERM)
    main(["--version"])
    assert signal.getsignal(signal.SIGTERM) == before


# --- 4. permissions ---------------------------------------------------------------------

@pytest.fixture
def umask():
    old = os.umask(0o022)
    os.umask(old)

    def set_(mask):
        os.umask(mask)
    yield set_
    os.umask(old)


def mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


def test_new_files_follow_the_umask_and_replaced_files_keep_their_mode(capsys, in_tmp, umask):
    umask(0o002)
    assert call(capsys, "simulate", "--t-end", "0.01", "--save", "new.csv")[0] == 0
    assert mode(in_tmp / "new.csv") == 0o664
    assert call(capsys, "excite", "--out", "exc.npz", "--duration", "1")[0] == 0
    assert mode(in_tmp / "exc.npz") == 0o664
    # --force keeps a shared file shared, and a private file private, whatever the umask
    umask(0o077)
    assert call(capsys, "simulate", "--t-end", "0.01", "--save", "new.csv", "--force")[0] == 0
    assert mode(in_tmp / "new.csv") == 0o664
    os.chmod(in_tmp / "exc.npz", 0o640)
    umask(0o000)
    assert call(capsys, "excite", "--out", "exc.npz", "--duration", "1", "--force")[0] == 0
    assert mode(in_tmp / "exc.npz") == 0o640
    umask(0o022)
    assert call(capsys, "simulate", "--t-end", "0.01", "--save", "other.npz")[0] == 0
    assert mode(in_tmp / "other.npz") == 0o644


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                    reason="only root may hand a file to another owner")
def test_force_keeps_owner_and_group_of_a_shared_file(capsys, in_tmp):
    (in_tmp / "shared.csv").write_text("old\n")
    os.chown(in_tmp / "shared.csv", 65534, 65534)  # nobody's
    os.chmod(in_tmp / "shared.csv", 0o664)
    assert call(capsys, "simulate", "--t-end", "0.01", "--save", "shared.csv", "--force")[0] == 0
    st = os.stat(in_tmp / "shared.csv")
    assert (st.st_uid, st.st_gid, stat.S_IMODE(st.st_mode)) == (65534, 65534, 0o664)


@pytest.fixture(scope="module")
def reproduced_umask_002(tmp_path_factory):
    out = tmp_path_factory.mktemp("rel") / "results"
    old = os.umask(0o002)
    try:
        assert main(["reproduce", "--out", str(out), *FAST_REPRODUCE]) == 0
    finally:
        os.umask(old)
    return out


def test_reproduce_outputs_follow_the_umask(reproduced_umask_002):
    files = sorted(reproduced_umask_002.iterdir())
    assert len(files) == 19  # 11 figures, 5 of the coded law, metrics.json, summary.md, the marker
    assert {p.name: mode(p) for p in files} == {p.name: 0o664 for p in files}
    assert temporaries(reproduced_umask_002) == []


# --- 5. set-up -------------------------------------------------------------------------

@pytest.fixture
def fake_pythons(tmp_path):
    """A copy of the Makefile and a PATH of fake interpreters: ``make(**{name: rc})``."""
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    proj = tmp_path / "proj"
    proj.mkdir()
    shutil.copy(REPO / "Makefile", proj)
    shutil.copy(REPO / "pyproject.toml", proj)
    bindir = tmp_path / "bin"
    bindir.mkdir()
    for tool in ("sh", "make", "echo", "rm", "touch"):
        if shutil.which(tool):
            (bindir / tool).symlink_to(shutil.which(tool))

    def make(*args, **interpreters):
        for name, rc in interpreters.items():
            exe = bindir / name.replace("_", ".")
            # the exit status answers the Makefile's "is this a suitable Python?" probe
            exe.write_text(f"#!/bin/sh\nexit {rc}\n")
            exe.chmod(0o755)
        return subprocess.run(["make", ".venv/bin/python", *args], cwd=proj,
                              env={"PATH": str(bindir)}, capture_output=True, text=True)
    return make


def test_makefile_takes_the_first_suitable_interpreter(fake_pythons):
    # python3.13 is a broken shim (pyenv prints "command not found", exit 127)
    proc = fake_pythons(python3_13=127, python3_12=0, python3_11=0, python3=0)
    assert proc.returncode == 0, proc.stderr
    assert "python3.12 -m venv .venv" in proc.stdout
    proc = fake_pythons(python3_13=127, python3_12=127, python3_11=127, python3=0)
    assert "python3 -m venv .venv" in proc.stdout


def test_makefile_without_a_suitable_interpreter_says_what_to_install(fake_pythons):
    proc = fake_pythons(python3=1)  # too old or without venv
    assert proc.returncode != 0
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and "3.11, 3.12 or 3.13" in errors[0] and "PYTHON=" in errors[0]


def test_makefile_honours_python_override(fake_pythons, tmp_path):
    proc = fake_pythons(f"PYTHON={tmp_path}/bin/mypython", python3_12=0, mypython=0)
    assert proc.returncode == 0, proc.stderr
    assert f"{tmp_path}/bin/mypython -m venv .venv" in proc.stdout


# --- 6. Markdown tables -------------------------------------------------------------------

def gfm_cells(line):
    """Cells of one GitHub table row: split on every ``|`` not escaped by a backslash."""
    line = line.strip()
    assert line.startswith("|") and line.endswith("|") and not line.endswith("\\|"), line
    return re.split(r"(?<!\\)\|", line[1:-1])


def markdown_tables(text):
    tables, current = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            current.append(line)
        elif current:
            tables.append(current)
            current = []
    return tables


def test_summary_tables_have_the_same_columns_on_every_row(reproduced_umask_002):
    text = (reproduced_umask_002 / "summary.md").read_text()
    tables = markdown_tables(text)
    assert len(tables) == 4   # the runs, the evidence, the open loop, the linearised loops
    from piezoloop.report import METRIC_COLUMNS
    for table in tables:
        width = len(gfm_cells(table[0]))
        assert all(len(gfm_cells(row)) == width for row in table), table
        assert set("".join(gfm_cells(table[1]))) <= set("-: ")
    assert len(gfm_cells(tables[0][0])) == len(METRIC_COLUMNS) + 1
    assert "max \\|e\\| (µm)" in tables[0][0]
    # an independent GFM parser renders the intended header cells, pipes included
    parsed = parsed_tables(text)
    assert len(parsed) == len(tables)
    assert parsed[0][0] == [h for _, h, _ in METRIC_COLUMNS] + ["paper reports"]
    for table, raw in zip(parsed, tables):
        assert len(table) == len(raw) - 1  # every source row became a table row
        assert all(len(row) == len(table[0]) for row in table)


def parsed_tables(text):
    """Cell texts of every table, as markdown-it-py (rich's dependency) parses GFM."""
    from markdown_it import MarkdownIt
    tables, in_cell = [], False
    for tok in MarkdownIt("commonmark").enable("table").parse(text):
        if tok.type == "table_open":
            tables.append([])
        elif tok.type == "tr_open":
            tables[-1].append([])
        elif tok.type in ("th_open", "td_open"):
            in_cell = True
            tables[-1][-1].append("")
        elif tok.type in ("th_close", "td_close"):
            in_cell = False
        elif tok.type == "inline" and in_cell:
            tables[-1][-1][-1] = tok.content
    return tables


def test_hand_summary_tables_have_the_same_columns_on_every_row(capsys, tmp_path):
    assert call(capsys, "hand", "--out", tmp_path / "grasp")[0] == 0
    text = (tmp_path / "grasp" / "summary.md").read_text()
    raw, parsed = markdown_tables(text), parsed_tables(text)
    assert len(raw) == len(parsed) == 2
    for table, source in zip(parsed, raw):
        width = len(gfm_cells(source[0]))
        assert all(len(gfm_cells(row)) == width for row in source)
        assert len(table) == len(source) - 1 and all(len(r) == width for r in table)


def test_markdown_table_escapes_pipes_and_line_breaks():
    from piezoloop.report import markdown_table
    rows = [{"a": "x | y", "b": "two\nlines"}, {"a": "|", "b": None}]
    text = markdown_table(rows, [("a", "max |e|", "{}"), ("b", "b", "{}")])
    lines = text.splitlines()
    assert len(lines) == 4
    assert [len(gfm_cells(line)) for line in lines] == [2, 2, 2, 2]
    assert gfm_cells(lines[2])[0].strip() == "x \\| y"
    table = markdown_table([["1", "a|b"]], ["n", "note"], align="---")
    assert [len(gfm_cells(line)) for line in table.splitlines()] == [2, 2, 2]
