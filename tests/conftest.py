"""Shared test configuration: a deterministic Hypothesis profile and kernel variants.

Every property test runs under the ``piezoloop`` profile: derandomized (the
examples are a function of the test's source, not of the clock), no example
database (no state carried between runs), no per-example deadline (numba's
first call compiles). ``HYPOTHESIS_PROFILE=thorough`` raises the example count
for a longer local run; it stays deterministic.
"""

import os
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from compile_times import CompileTimes


settings.register_profile(
    "piezoloop",
    derandomize=True,
    database=None,
    deadline=None,
    max_examples=40,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
settings.register_profile(
    "thorough",
    parent=settings.get_profile("piezoloop"),
    max_examples=400,
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "piezoloop"))


KERNEL_VARIANTS = ("compiled", "py_func")


@pytest.fixture(params=KERNEL_VARIANTS)
def kernel(request):
    """``kernel(f)``: the numba dispatcher ``f`` itself, or ``f.py_func``.

    Every kernel test takes this fixture, so it runs once compiled and once as
    plain Python (STYLE.md, "Kernels next to a readable reference").
    """
    if request.param == "compiled":
        return lambda func: func
    return lambda func: func.py_func


@pytest.fixture
def rng():
    """A seeded generator: tests draw randomness only from an explicit seed."""
    return np.random.default_rng(20210607)


@pytest.fixture
def no_class_warning():
    """Silence BoucWenClassWarning where a test uses set 4 on purpose."""
    from piezoloop import BoucWenClassWarning
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BoucWenClassWarning)
        yield


@pytest.fixture(autouse=True)
def _tracebacks_for_bugs(monkeypatch):
    """Through ``cli.main`` an unexpected exception raises instead of becoming the
    one-line ``error: internal error`` (PIEZOLOOP_TRACEBACK): tests see bugs."""
    monkeypatch.setenv("PIEZOLOOP_TRACEBACK", "1")


# --- the most expensive compilations of the run (numba's event API) -----------
# STYLE.md: "the test run prints the most expensive compilations". numba fires a
# "numba:compile" event around every compilation that the cache did not serve;
# nested compilations (a kernel compiling the functions it calls) are subtracted
# from the outer one, so each row is the time spent on that function itself
# (compile_times.CompileTimes, shared with the benchmarks' cold-compile children).

COMPILE_REPORT_ROWS = 10


SLOW_TESTS = {
    # (test id: warm seconds on this 2-core machine, pytest --durations, 2026-12-24); each
    # a second case of a property another case already checks in every run
    "test_stage_identification.py::test_auto_recognises_the_class[prandtl-ishlinskii]",  # 11
    "test_reliability_io.py::test_corrupt_numba_cache_recovers_by_itself[garble-code]",  # 11
    "test_reliability_io.py::test_reproduce_outputs_follow_the_umask",                   # 7
    "test_stage_tuning.py::test_loop_ms_with_modes_and_creep_is_the_peak_of_the_sensitivity"
    "[5e-05-creep1]",                                                                    # 5
    "test_stage_tuning.py::test_loop_ms_with_modes_and_creep_is_the_peak_of_the_sensitivity"
    "[0.0001-creep2]",                                                                   # 5
    "test_benchmark_suite.py::test_dask_cluster_gives_the_same_table",                   # 6
    "test_benchmark_suite.py::test_same_table_for_one_and_two_workers",                  # 7
    "test_reproduce.py::test_second_run_reuses_own_directory",                           # 8
    "test_reproduce.py::test_stiff_on_a_coarse_grid_measures_the_same_open_loops",       # 7
    "test_reliability_run.py::test_ctrl_c_stops_the_command_line[benchmark]",            # 5
    "test_reliability_run.py::test_a_signal_stops_a_long_run[monte_carlo-SIGINT]",       # 5
    "test_reliability_run.py::test_a_signal_stops_a_long_run[adaptive-SIGINT]",          # 4
    "test_reliability_run.py::test_a_signal_stops_a_long_run[run_long-SIGINT]",          # 4
    "test_reliability_run.py::test_a_signal_stops_a_long_run[stiff-SIGTERM]",            # 3
    "test_reliability_run.py::test_a_signal_stops_a_long_run[ode5-SIGTERM]",             # 4
    "test_reliability_run.py::test_a_signal_stops_a_long_run[stiff-SIGINT]",             # 4
    "test_reliability_io.py::test_corrupt_numba_cache_recovers_by_itself[truncate]",     # 12
    "test_stage_tuning.py::test_cli_tune_writes_a_scenario_that_simulate_runs",          # 16
    # (2026-12-25, this slower machine: AMD EPYC Zen 1, a fresh clone's pytest 11:14;
    # warm seconds, each's cover in every run after the #)
    "test_stage_identification.py::test_controller_tuned_from_the_identified_stage_on_the"
    "_true_stage",                            # 31 # test_stage_tuning's miniature of the path
    "test_stage_identification.py::test_recovers_a_generalized_stage",  # 15 # the CLI's case
    "test_stage_identification.py::test_excite_on_the_simulated_instrument_then_identify"
    "_recovers_its_stage",                    # 13 # seed 1's recovery; the instrument's hold
    "test_stage_identification.py::test_recovers_the_stage[2]",         # 5 (each seed's fit)
    "test_stage_identification.py::test_recovers_the_stage[3]",         # 5 # seed 1
    "test_stage_identification.py::test_residual_is_the_noise_and_errors_are_sized[2]",
    "test_stage_identification.py::test_residual_is_the_noise_and_errors_are_sized[3]",
    "test_stage_identification.py::test_auto_recognises_the_class[generalized-bouc-wen]",  # 3
    "test_hand_reference_modes.py::test_stiffness_and_both_estimators_equal_the_reference"
    "[both]",                                                           # 7 # [stiffness]
    "test_hand_reference_modes.py::test_realistic_digital_modes_equal_the_reference[both]",
    "test_hand_reference_modes.py::test_realistic_digital_modes_equal_the_reference"
    "[stiffness]",            # 3 each # the modes' shared block on the continuous hand, and
    "test_hand_reference_modes.py::test_realistic_digital_modes_equal_the_reference"
    "[profile]",              # the digital hand with [grasp regulation, push]
    "test_hand_reference_modes.py::test_realistic_digital_calibration_and_object_equal_the"
    "_reference[felt stiffness]",                                       # 3 # [deficit fit]
    "test_hand_reference_modes.py::test_realistic_digital_calibration_and_object_equal_the"
    "_reference[massive object, friction, push]",                       # 3 # [deficit fit]
    "test_hand_reference_modes.py::test_step_push_under_finger_regulation_equals_the"
    "_reference",                             # 6 # the grasp-regulated push
    "test_hand_reference_modes.py::test_stiffness_estimator_with_the_true_stiffness_on_a"
    "_softer_object",                         # 6 # the default object
    "test_hand_reference.py::test_softer_object_stiffness_estimate_equals_the_reference",  # 4
    "test_hand_reference_wholes.py::test_tracking_with_contact_equals_the_reference[True]",
    "test_hand_reference_wholes.py::test_elastic_contact_on_the_realistic_digital_grasp"
    "_equals_the_reference",                  # 5 # the continuous hand's elastic contact
    "test_digital_reference.py::test_realistic_study_metrics_equal_the_reference[None]",
    # 15 # every kind's realistic loop against the reference loop, on 0.05-0.2 s
    "test_corrected_notch.py::test_the_suites_set_1_and_3_gains_are_interior_in_lambda_and_g"
    "[3]",                                                              # 6 # [1]
    "test_kernels.py::test_integrate_adaptive_dense_output_matches_solve_ivp[py_func]",  # 6
    "test_plant.py::test_bouc_wen_state_stays_within_its_bound[py_func]",                # 5
    "test_integrate.py::test_fixed_step_convergence_order[py_func-ode4]",  # 2 # [compiled-*]
    "test_integrate.py::test_fixed_step_convergence_order[py_func-ode5]",  # 2
    "test_fast_paths.py::test_rodas4_coefficients_have_their_order[True-3.0]",  # 3 # [False-4]
    "test_cli_identify.py::test_console_script_subprocess",  # 8 # test_cli's console script
    "test_benchmark_suite.py::test_quick_has_a_row_for_every_controller_and_reference",
    "test_benchmark_suite.py::test_summary_tables_render_on_github",  # 37 for the quick run
    # they share # test_baselines_reference's rows against their reference, the suite's parts
    "test_reliability_io.py::test_summary_tables_have_the_same_columns_on_every_row",  # 13
    # (a second reproduce run, umask 002) # the hand's tables; test_reproduce's run
    "test_hand_reference_wholes.py::test_monte_carlo_rows_equal_the_reference_grasps_of_their"
    "_draws[None]",                           # 14 # test_hand_models' seeded Monte Carlo runs
    "test_import_graph.py::test_each_loop_module_imports_alone_in_a_fresh_interpreter[api]",
    "test_import_graph.py::test_each_loop_module_imports_alone_in_a_fresh_interpreter"
    "[result]",               # 2-3 each # the graph's test; [sampled], [digital] alone
    "test_import_graph.py::test_each_loop_module_imports_alone_in_a_fresh_interpreter"
    "[analysis]",
    "test_import_graph.py::test_each_loop_module_imports_alone_in_a_fresh_interpreter"
    "[baselines]",
    "test_gbw_sampled.py::test_the_jump_is_g1_integrated_in_u[0.7-2e-08]",  # 3 # [1.0], [2.0]
    "test_gbw_sampled.py::test_the_jump_is_g1_integrated_in_u[1.5-2e-08]",  # 3
    "test_solvers.py::test_dopri_meets_its_tolerance_and_lands_on_every_output_time[0.0001]",
    "test_corrected_notch.py::test_the_suites_gains_meet_the_baselines_rule[3]",  # 3 # [1], [2]
    "test_export_c.py::test_every_sampled_example_scenario_exports_to_its_simulation"
    "[corrected-notch]",      # 2 each # the -O2 bits of every kind; the CLI's export
    "test_export_c.py::test_every_sampled_example_scenario_exports_to_its_simulation"
    "[corrected-preview]",
}
SLOW_PATTERNS = (
    # the C export's -O3 -march=native and constant-parameter builds of every kind but the
    # corrected law (the -O2 build of every kind runs in make test): 18 cases, 24 s
    ("test_export_c.py::test_c_step_has_the_bits_of_controller_step[", "-O3-native]"),
    ("test_export_c.py::test_c_step_has_the_bits_of_controller_step[", "-O2-const-params]"),
)
SLOW_KEEP = ("test_export_c.py::test_c_step_has_the_bits_of_controller_step[corrected-1-",)
"""Tests that ``make test`` skips to stay within 10 minutes from a fresh clone, and that
``.ci/run`` runs afterwards with ``PIEZOLOOP_SLOW=1 pytest -m slow`` (CI has 90 minutes):
every one runs in CI, none is dropped."""


SAMPLED_GROUP = ("test_digital.py", "test_hand.py", "test_hand_models.py",
                 "test_hand_reference.py", "test_hand_reference_modes.py",
                 "test_hand_reference_wholes.py", "test_reliability_sampled.py")
"""The sampled loop's first file and the files that run the realistic (digital) grasp: one
``xdist_group`` (make test's ``--dist loadgroup``), so one worker compiles
``_controller_step`` and ``integrate_hand_digital``. Under ``loadfile`` both workers
compiled the hand's kernel at once (docs/hand.md "The cold suite's ..."); with the hand's
files alone in a group, the two largest groups, that one and ``test_digital.py``, started
together and both compiled ``_controller_step`` (2x, 56.8 s, a fresh clone). xdist hands out
the largest groups first. Every other file is a group of its own, which is ``--dist
loadfile`` for it: a file's module fixtures are computed once."""


def pytest_collection_modifyitems(config, items):
    slow_run = os.environ.get("PIEZOLOOP_SLOW") == "1"
    skip = pytest.mark.skip(reason="slow: PIEZOLOOP_SLOW=1 runs it (.ci/run does)")
    for item in items:
        nodeid = item.nodeid.split("tests/", 1)[-1]
        path = nodeid.split("::", 1)[0]
        item.add_marker(pytest.mark.xdist_group("sampled" if path in SAMPLED_GROUP else path))
        patterned = (any(nodeid.startswith(a) and nodeid.endswith(b) for a, b in SLOW_PATTERNS)
                     and not nodeid.startswith(SLOW_KEEP))
        if nodeid in SLOW_TESTS or patterned or item.get_closest_marker("slow") is not None:
            item.add_marker(pytest.mark.slow)
            if not slow_run:
                item.add_marker(skip)


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: run only with PIEZOLOOP_SLOW=1 (.ci/run does)")

    config._piezoloop_compile_times = CompileTimes().register()


# Under pytest-xdist (make test's two workers) each worker compiles for itself: a worker
# hands its table to the controller at its end, which adds them up for the report.

def pytest_sessionfinish(session):
    times = getattr(session.config, "_piezoloop_compile_times", None)
    output = getattr(session.config, "workeroutput", None)
    if times is not None and output is not None:     # an xdist worker
        output["piezoloop_compiles"] = {"own": dict(times.own), "count": dict(times.count)}


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    times = getattr(node.config, "_piezoloop_compile_times", None)
    got = getattr(node, "workeroutput", {}).get("piezoloop_compiles")
    if times is None or not got:
        return
    for name, spent in got["own"].items():
        times.own[name] = times.own.get(name, 0.0) + spent
        times.count[name] = times.count.get(name, 0) + got["count"][name]
    times.workers += 1


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    times = getattr(config, "_piezoloop_compile_times", None)
    if times is None:
        return
    total = sum(times.own.values())
    n = sum(times.count.values())
    tr = terminalreporter
    tr.section("numba compilations (not served by the cache)")
    where = (f"over {times.workers} test workers" if times.workers
             else "in this process")
    tr.write_line(f"{n} compilations, {total:.1f} s {where}")
    rows = sorted(times.own.items(), key=lambda kv: -kv[1])[:COMPILE_REPORT_ROWS]
    for name, spent in rows:
        tr.write_line(f"{spent:8.1f} s  {times.count[name]:3d}x  {name}")
