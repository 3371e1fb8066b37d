"""Run-time reliability: validated options, solver-vs-loop divergence, memory, interrupts.

Each test names the promise it shows (``guard.py``):

* tolerances that float64 cannot deliver, or that are not finite positive
  numbers, are refused wherever they enter (run, monte_carlo, run_long, CLI);
* a fixed step beyond the method's stability limit, computed from the
  tableau's stability polynomial R(z) and the loop's eigenvalues, is refused,
  and a fixed-step blow-up the stiff solver does not share is reported as
  ``kind="solver"``, never as the loop diverging; the published law still
  diverges as a loop;
* a recording interval above the horizon is refused;
* records and tables above the memory limit are refused before allocating;
* chunked fixed-step runs equal one-call runs bit for bit;
* SIGINT and SIGTERM stop a long run promptly (generous bound, no timing
  assertion on speed).
"""

import math
import os
import re
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import _kernels as K
from piezoloop import guard
from piezoloop.batch import monte_carlo, run_long
from piezoloop.cli import main
from piezoloop.integrate import CLASSIC_RK4, DORMAND_PRINCE, EULER, FIXED_SOLVERS, HEUN
from piezoloop.reproduce import refuse_solver_failure

SRC = str(Path(pl.__file__).resolve().parents[1])
BAD_RTOL = [-1.0, 0.0, math.nan, math.inf, 1e-20, "1e-8", True]
BAD_ATOL = [-1e-8, 0.0, math.nan, -math.inf, 1e-30]


def cli(capsys, *args):
    rc = main(list(args))
    out, err = capsys.readouterr()
    return rc, out, err


def assert_one_error_line(rc, err, *words):
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: "), err
    for w in words:
        assert w in lines[0], (w, lines[0])


# --- tolerances ----------------------------------------------------------------------------

@pytest.mark.parametrize("solver", ["ode5", "adaptive", "stiff"])
@pytest.mark.parametrize("name,value", [("rtol", v) for v in BAD_RTOL]
                         + [("atol", v) for v in BAD_ATOL])
def test_simulate_refuses_bad_tolerances(solver, name, value):
    with pytest.raises(pl.PiezoloopError, match=name):
        pl.simulate(t_end=0.1, dt=1e-3 if solver != "ode5" else 1e-4, solver=solver,
                    **{name: value})


@pytest.mark.parametrize("name,value", [("rtol", -1.0), ("rtol", 1e-20), ("atol", math.nan),
                                        ("atol", 0.0)])
def test_monte_carlo_and_run_long_refuse_bad_tolerances(name, value):
    with pytest.raises(pl.PiezoloopError, match=name):
        monte_carlo(n_runs=2, t_end=0.1, workers=1, **{name: value})
    for solver in ("ode5", "stiff"):
        with pytest.raises(pl.PiezoloopError, match=name):
            run_long(t_end=0.1, solver=solver, progress=False, **{name: value})


@pytest.mark.parametrize("option,value", [("--rtol", "-1"), ("--rtol", "0"), ("--rtol", "nan"),
                                          ("--rtol", "1e-20"), ("--atol", "-1e-8"),
                                          ("--atol", "inf"), ("--atol", "1e-30")])
def test_cli_refuses_bad_tolerances(capsys, option, value):
    rc, out, err = cli(capsys, "simulate", "--json", option, value)
    assert_one_error_line(rc, err, option)
    assert out == ""


def test_tolerance_floor_is_deliverable():
    """At rtol = atol = RTOL_MIN the stiff solver still finishes without a step collapse."""
    r = pl.simulate(t_end=0.05, dt=1e-3, solver="stiff", rtol=guard.RTOL_MIN,
                    atol=guard.ATOL_MIN)
    assert not r.diverged and r.t[-1] == pytest.approx(0.05)


# --- stability data of the tableaux --------------------------------------------------------

@pytest.mark.parametrize("tab", list(FIXED_SOLVERS.values()), ids=lambda t: t.name)
def test_stability_polynomial_matches_exp_to_the_order(tab):
    """R(z) = exp(z) + O(z^(p+1)): the first p + 1 coefficients are 1/k!."""
    gamma = tab.stability_polynomial
    assert len(gamma) == tab.b.shape[0] + 1
    np.testing.assert_allclose(gamma[:tab.order + 1],
                               [1 / math.factorial(k) for k in range(tab.order + 1)],
                               rtol=1e-13)


@pytest.mark.parametrize("tab,boundary", [(EULER, 2.0), (HEUN, 2.0), (CLASSIC_RK4, 2.7853),
                                          (DORMAND_PRINCE, 3.3066)], ids=lambda x: str(x)[:12])
def test_real_stability_boundaries(tab, boundary):
    r = tab.real_stability_boundary
    assert r == pytest.approx(boundary, abs=1e-4)
    assert abs(tab.stability_function(-r)) == pytest.approx(1.0, abs=1e-6)
    assert abs(tab.stability_function(-0.99 * r)) <= 1.0 < abs(tab.stability_function(-1.01 * r))


def test_step_limit_closed_forms():
    """Euler on lambda = -a + ib: |1 + dt lambda| <= 1 iff dt <= 2a / (a^2 + b^2)."""
    a, b = 345.0, 263.0
    assert EULER.step_limit([-a + 1j * b])[0] == pytest.approx(2 * a / (a * a + b * b), rel=1e-9)
    lim = DORMAND_PRINCE.step_limit([-5000.0, 18.0, 0.0])
    assert lim[0] == pytest.approx(DORMAND_PRINCE.real_stability_boundary / 5000.0, rel=1e-9)
    assert lim[1] == lim[2] == math.inf    # growing and neutral modes are the system's own


def test_step_limit_predicts_the_fixed_kernel_on_a_linear_loop():
    """Open loop at u = 0 is linear (h frozen): Euler inside the limit decays, outside grows."""
    sc = pl.make_scenario(1, "open-loop", u_amplitude=0.0, warn=False)
    limit, lam = guard.fixed_step_limit(sc, "ode1")
    assert lam.real < 0 and limit == pytest.approx(2.0 / abs(lam), rel=1e-6)
    tab = FIXED_SOLVERS["ode1"]
    final = []
    for factor in (0.95, 1.05):
        n = 1000
        rec = np.empty(n + 1), np.empty((n + 1, 6)), np.empty((n + 1, K.N_OUT))
        K.integrate_fixed(sc.initial.to_state(), 0.0, factor * limit, n, 1, *tab.stages,
                          sc.loop(), sc.law, math.inf, *rec, np.empty(6), 0)
        final.append(np.max(np.abs(rec[1][-1])))
    assert final[0] < 10.0 and final[1] > 1e6



@pytest.mark.parametrize("solver", ["ode5", "ode4", "ode1"])
def test_kept_step_limit_is_the_computed_one_and_follows_the_loop(solver):
    """The kept limit equals a fresh computation; another gain, plant, initial state,
    horizon or bound is another loop and gets its own (a different limit where it moves)."""
    sc = pl.make_scenario(1, "corrected")
    guard._STEP_LIMITS.clear()
    first = guard.fixed_step_limit(sc, solver, 10.0, 1e6)
    assert len(guard._STEP_LIMITS) == 1
    assert guard.fixed_step_limit(sc, solver, 10.0, 1e6) == first
    assert guard._fixed_step_limit(sc, solver, 10.0, 1e6) == first
    stiffer = pl.make_scenario(1, "corrected", lambda_=2 * sc.gains.lambda_)
    moved = guard.fixed_step_limit(stiffer, solver, 10.0, 1e6)
    assert moved == guard._fixed_step_limit(stiffer, solver, 10.0, 1e6)
    assert moved[0] < first[0]               # a faster inner loop: a smaller limit
    other = [pl.make_scenario(2, "corrected"),
             pl.make_scenario(1, "corrected", initial=pl.InitialConditions(x=1.0))]
    for s in other:
        assert guard.fixed_step_limit(s, solver, 10.0, 1e6) == guard._fixed_step_limit(
            s, solver, 10.0, 1e6)
    guard.fixed_step_limit(sc, solver, 0.02, 1e6)
    guard.fixed_step_limit(sc, solver, 10.0, 1e3)
    assert len(guard._STEP_LIMITS) == 6

# --- solver failure against loop divergence ------------------------------------------------

def _suggested_dt(message):
    return float(re.search(r"use dt <= ([0-9.e-]+) s", message).group(1))


@pytest.mark.parametrize("dt", [1e-3, 2e-3, 0.01])
def test_fixed_step_beyond_the_stability_limit_is_refused_and_the_advice_works(dt):
    with pytest.raises(pl.PiezoloopError, match="stability limit") as exc:
        pl.simulate(t_end=1.0, dt=dt)
    msg = str(exc.value)
    assert f"dt = {dt:g} s" in msg
    safe = _suggested_dt(msg)
    assert safe < dt
    r = pl.simulate(t_end=1.0, dt=safe)
    assert not r.diverged


def test_unchecked_unstable_step_is_a_solver_failure_not_a_loop_divergence():
    with pytest.warns(guard.SolverFailureWarning, match="stability limit"):
        r = pl.simulate(t_end=1.0, dt=1e-3, check_stability=False)
    assert r.diverged and r.divergence.kind == "solver"
    assert r.metrics["divergence_kind"] == "solver"
    assert "dt = 0.001 s" in r.divergence.reason and "stiff" in r.divergence.reason


def test_blow_up_the_pre_check_lets_through_is_still_labelled_solver():
    """Set 2 with the paper's disturbances at dt = 5e-4: stable at the start, blows up at 5 s."""
    with pytest.warns(guard.SolverFailureWarning):
        r = pl.simulate(2, "corrected", "paper", t_end=10.0, dt=5e-4)
    assert r.diverged and r.divergence.kind == "solver"
    stiff = pl.simulate(2, "corrected", "paper", t_end=10.0, dt=1e-3, solver="stiff", rtol=1e-6,
                        atol=1e-6)
    assert not stiff.diverged


@pytest.mark.parametrize("set_number", [1, 2, 3, 4])
def test_published_law_still_diverges_as_a_loop(set_number, recwarn):
    r = pl.simulate(set_number, "published", t_end=2.0, warn=False)
    assert r.diverged and r.divergence.kind == "loop"
    assert r.divergence.reason == "state beyond bound"
    assert r.metrics["divergence_kind"] == "loop"
    assert not [w for w in recwarn if issubclass(w.category, guard.SolverFailureWarning)]


def test_run_long_refuses_or_labels_an_unstable_step():
    with pytest.raises(pl.PiezoloopError, match="stability limit"):
        run_long(t_end=1.0, dt=1e-3, progress=False)
    with pytest.warns(guard.SolverFailureWarning):
        r = run_long(t_end=1.0, dt=1e-3, progress=False, check_stability=False)
    assert r.divergence.kind == "solver"
    r = run_long(controller="published", t_end=2.0, progress=False)
    assert r.divergence.kind == "loop"


def test_monte_carlo_labels_an_exhausted_step_budget_as_the_solver():
    tab = monte_carlo(n_runs=2, t_end=1.0, max_steps=5, workers=1)
    assert tab["diverged"].all() and (tab["divergence_kind"] == "solver").all()
    tab = monte_carlo(n_runs=2, controller="published", t_end=2.0, workers=1)
    assert tab["diverged"].all() and (tab["divergence_kind"] == "loop").all()
    ok = monte_carlo(n_runs=2, t_end=0.5, workers=1)
    assert (~ok["diverged"]).all() and (ok["divergence_kind"] == "").all()


def test_cli_refuses_an_unstable_step(capsys):
    rc, out, err = cli(capsys, "simulate", "--json", "--dt", "1e-3")
    assert_one_error_line(rc, err, "stability limit", "dt = 0.001 s")


def test_reproduce_at_an_unstable_step_writes_no_summary(capsys, tmp_path):
    rc, out, err = cli(capsys, "reproduce", "--out", str(tmp_path / "r"), "--dt", "0.01")
    assert_one_error_line(rc, err, "stability limit")
    assert not (tmp_path / "r" / "summary.md").exists()


def test_reproduce_never_summarises_a_solver_failure():
    with pytest.warns(guard.SolverFailureWarning):
        bad = pl.simulate(t_end=1.0, dt=1e-3, check_stability=False)
    with pytest.raises(pl.PiezoloopError, match="solver failure says nothing about the loop"):
        refuse_solver_failure(bad, "corrected set 1 disturbance none")
    loop = pl.simulate(controller="published", t_end=2.0)
    assert refuse_solver_failure(loop, "published set 1") is loop


# --- recording interval ---------------------------------------------------------------------

@pytest.mark.parametrize("solver,kw", [("adaptive", dict(dt=20.0)), ("stiff", dict(dt=20.0)),
                                       ("stiff", dict(record_dt=11.0)),
                                       ("ode5", dict(record_dt=12.0))])
def test_recording_interval_above_the_horizon_is_refused(solver, kw):
    with pytest.raises(pl.PiezoloopError, match="exceeds t_end"):
        pl.simulate(t_end=10.0, solver=solver, **kw)


def test_recording_interval_above_the_horizon_is_refused_in_batch():
    with pytest.raises(pl.PiezoloopError, match="exceeds t_end"):
        monte_carlo(n_runs=2, t_end=1.0, record_dt=2.0)
    with pytest.raises(pl.PiezoloopError, match="exceeds t_end"):
        run_long(t_end=1.0, record_dt=2.0, progress=False)


@pytest.mark.parametrize("solver", ["adaptive", "stiff"])
def test_cli_refuses_a_recording_interval_above_the_horizon(capsys, solver):
    rc, out, err = cli(capsys, "simulate", "--json", "--solver", solver, "--t-end", "1",
                       "--dt", "2")
    assert_one_error_line(rc, err, "exceeds t_end")


def test_recording_interval_equal_to_the_horizon_records_both_ends():
    r = pl.simulate(t_end=0.5, dt=0.5, solver="stiff")
    assert len(r.t) == 2 and r.t[-1] == pytest.approx(0.5)
    assert r.metrics["max_abs_u_V"] == max(abs(r.u[0]), abs(r.u[1])) and abs(r.u[1]) > 0


# --- memory ---------------------------------------------------------------------------------

def _peak_bytes(f):
    tracemalloc.start()
    try:
        f()
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    return peak


def test_simulate_refuses_a_record_above_the_limit_before_allocating():
    def call():
        with pytest.raises(pl.PiezoloopError) as exc:
            pl.simulate(t_end=1e4, dt=1e-4)
        msg = str(exc.value)
        assert "8.94 GiB" in msg and "record_dt" in msg and "run_long" in msg
    assert _peak_bytes(call) < 20 * 2**20


def test_run_long_and_monte_carlo_refuse_before_allocating():
    def long():
        with pytest.raises(pl.PiezoloopError, match="GiB"):
            run_long(t_end=1e9, progress=False)

    def many():
        with pytest.raises(pl.PiezoloopError, match=r"GiB.*fewer runs"):
            monte_carlo(n_runs=10**9)
    assert _peak_bytes(long) < 20 * 2**20
    assert _peak_bytes(many) < 20 * 2**20


def test_memory_limit_argument_and_environment(monkeypatch):
    """20 s at 1e-4 s records 2e5 rows (19.2 MB); the message's record_dt fits the limit."""
    with pytest.raises(pl.PiezoloopError, match="memory_limit") as exc:
        pl.simulate(t_end=20.0, memory_limit="10MB")
    fit = float(re.search(r"record_dt >= ([0-9.e-]+) s fits", str(exc.value)).group(1))
    r = pl.simulate(t_end=20.0, memory_limit="10MB", record_dt=fit)
    assert not r.diverged and guard.record_bytes(len(r.t)) <= 10e6
    monkeypatch.setenv(guard.MEMORY_LIMIT_ENV, "10MB")
    with pytest.raises(pl.PiezoloopError, match=guard.MEMORY_LIMIT_ENV):
        pl.simulate(t_end=20.0)
    with pytest.raises(pl.PiezoloopError, match=guard.MEMORY_LIMIT_ENV):
        monte_carlo(n_runs=10**6, t_end=1.0)
    monkeypatch.setenv(guard.MEMORY_LIMIT_ENV, "lots")
    with pytest.raises(pl.PiezoloopError, match="size in bytes"):
        pl.simulate(t_end=1.0)


def test_cli_refuses_a_record_above_the_limit(capsys):
    rc, out, err = cli(capsys, "simulate", "--json", "--t-end", "1e4")
    assert_one_error_line(rc, err, "GiB", "memory limit")


# --- chunked runs are the one-call run, bit for bit -----------------------------------------

def _fixed(sc, n_steps, every, chunk_steps, solver="ode5", dt=1e-4):
    tab = FIXED_SOLVERS[solver]
    n_rec = n_steps // every + 1
    rec = [np.full(n_rec, np.nan), np.full((n_rec, K.N_STATE), np.nan),
           np.full((n_rec, K.N_OUT), np.nan), np.empty(K.N_STATE)]
    args = (sc.initial.to_state(), 0.0, dt, n_steps, every, *tab.stages, sc.loop(),
            sc.law, 1e6, *rec)
    if chunk_steps is None:
        head = K.integrate_fixed(*args, 0)
    else:
        head = guard.integrate_fixed_chunked(*args, chunk_steps=chunk_steps)[:3]
    n = head[0]
    return head, [a[:n] for a in rec[:3]] + [rec[3]]


@pytest.mark.parametrize("controller,disturbance", [("corrected", "paper"),
                                                    ("published", "none")])
@pytest.mark.parametrize("n_steps,every,chunk", [(3000, 1, 7), (3001, 7, 5), (3001, 7, 64),
                                                 (2000, 300, 299), (7000, 10, 1000),
                                                 (7000, 1, 1)])
def test_chunked_fixed_driver_gives_the_bits_of_one_call(controller, disturbance, n_steps,
                                                         every, chunk):
    sc = pl.make_scenario(1, controller, disturbance)
    head, one = _fixed(sc, n_steps, every, None)
    head_c, chunked = _fixed(sc, n_steps, every, chunk)
    assert head_c == head
    for a, b in zip(one, chunked):
        assert np.array_equal(a, b)


def test_simulate_in_many_chunks_equals_one_call(monkeypatch):
    one = pl.simulate(1, "corrected", "paper", t_end=1.0, record_dt=1e-3)
    monkeypatch.setattr(guard, "FIXED_CHUNK_EVALUATIONS", 6 * 37)   # 37 steps a call
    many = pl.simulate(1, "corrected", "paper", t_end=1.0, record_dt=1e-3)
    for name in ("t", "y", "y_d", "u", "u_dot", "x", "h", "x_hat", "h_hat", "h_d", "xi"):
        assert np.array_equal(getattr(one, name), getattr(many, name)), name
    assert one.metrics == many.metrics


def test_run_long_fixed_step_equals_simulate_bit_for_bit():
    kw = dict(set=1, controller="corrected", disturbance="paper", t_end=1.2, dt=1e-4,
              record_dt=1e-3)
    one = pl.simulate(**kw)
    long = run_long(**kw, chunk_s=0.25, progress=False)
    assert long.stats["chunks"] == 5
    for name in ("t", "y", "u", "x", "h", "x_hat", "h_hat", "xi"):
        assert np.array_equal(getattr(one, name), getattr(long, name)), name


# --- interrupts -----------------------------------------------------------------------------

SNIPPET = r"""
import signal, sys, time
import piezoloop as pl
from piezoloop.batch import monte_carlo, run_long

def on_term(*args):
    print("stopped", time.time(), file=sys.stderr, flush=True)
    sys.exit(143)

signal.signal(signal.SIGTERM, on_term)
sc = pl.make_scenario(1)
{warm}  # the call's kernels loaded before the signal: LLVM does not stop mid-compile
print("running", flush=True)
try:
    {call}
except KeyboardInterrupt:
    print("stopped", time.time(), file=sys.stderr, flush=True)
    sys.exit(130)
print("finished", flush=True)
"""
# (the run, the same call on a short horizon that loads its kernels first): each case loads
# only its own (a case loading every path compiled, on a cold cache, the kernels the other
# worker was compiling at the same time)
LONG_CALLS = {
    "ode5": ("pl.run(sc, t_end=5000.0, record_dt=1e-2)", "pl.run(sc, t_end=0.01)"),
    "stiff": ("pl.run(sc, t_end=1e6, dt=10.0, solver='stiff')",
              "pl.run(sc, t_end=20.0, dt=10.0, solver='stiff')"),
    "adaptive": ("pl.run(sc, t_end=1e5, dt=10.0, solver='adaptive')",
                 "pl.run(sc, t_end=20.0, dt=10.0, solver='adaptive')"),
    "run_long": ("run_long(t_end=1e5, progress=False)", "run_long(t_end=0.01, progress=False)"),
    "monte_carlo": ("monte_carlo(n_runs=10**6, t_end=10.0)", "monte_carlo(n_runs=2, t_end=0.01)"),
    "sampled": ("pl.simulate(set=1, t_end=200.0, **pl.digital.REALISTIC)",
                "pl.simulate(set=1, t_end=0.01, **pl.digital.REALISTIC)"),
    "hand": ("pl.hand.grasp(t_end=300.0, record_every=100)", "pl.hand.grasp(t_end=0.01)"),
}


def _interrupt(cmd, sig, ready=None, settle=0.5, wait=10):
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    try:
        if ready is not None:
            assert proc.stdout.readline().strip() == ready
        time.sleep(settle)
        assert proc.poll() is None, "the run ended before the signal"
        sent = time.time()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=wait)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out, err, sent


@pytest.mark.parametrize("what,sig,code",
                         [(w, signal.SIGINT, 130) for w in LONG_CALLS]
                         + [(w, signal.SIGTERM, 143) for w in ("ode5", "stiff")],
                         ids=[f"{w}-SIGINT" for w in LONG_CALLS]
                         + ["ode5-SIGTERM", "stiff-SIGTERM"])
def test_a_signal_stops_a_long_run(what, sig, code):
    """Exits with 130 (SIGINT) or 143 (SIGTERM) within 10 s; the run alone would take minutes."""
    call, warm = LONG_CALLS[what]
    rc, out, err, sent = _interrupt(
        [sys.executable, "-c", SNIPPET.format(call=call, warm=warm)], sig, ready="running")
    assert rc == code, err
    assert "finished" not in out
    stopped = [float(line.split()[1]) for line in err.splitlines() if line.startswith("stopped")]
    assert len(stopped) == 1 and stopped[0] >= sent


@pytest.mark.parametrize("argv,warm", [
    ("['simulate', '--solver', 'stiff', '--t-end', '1e6', '--dt', '10']",
     LONG_CALLS["stiff"][1]),
    ("['benchmark', '--out', {out!r}, '--quick']", LONG_CALLS["sampled"][1]),
], ids=["simulate", "benchmark"])
def test_ctrl_c_stops_the_command_line(argv, warm, tmp_path):
    """``piezoloop simulate`` and ``benchmark`` (cli.main, as the console script calls it) stop
    on SIGINT; the benchmark leaves no partial output."""
    out_dir = tmp_path / "bench"
    call = ("from piezoloop.cli import main; "
            f"sys.exit(main({argv.format(out=str(out_dir))}))")
    # the benchmark compiles kernels of its own after "running" (a compile in LLVM does not
    # see the signal until it returns): what is checked is that it stops, cleanly
    rc, out, err, _ = _interrupt([sys.executable, "-c", SNIPPET.format(call=call, warm=warm)],
                                 signal.SIGINT, ready="running", wait=120)
    assert not out_dir.exists() or not any(out_dir.iterdir())
    # the exit status of an interrupt is cli.main's business (130 once it maps click's Abort)
    assert rc in (1, 130) and err.strip().splitlines()[-1].startswith("error: "), err
