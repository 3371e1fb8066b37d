"""The C export (piezoloop.codegen, ``piezoloop export c``): gcc's build has the bits of
``Controller.step``.

The C step is a template that carries the kernels' arithmetic (codegen's docstring says
why it is not translated from them); these tests are what hold the two together. Each
kind's 10 s realistic run (``digital.REALISTIC``: noise, 16-bit converters, one sample of
delay, modes, creep) gives the sequence (y measured, u applied) the controller saw; the
exported C, compiled by ``cc`` at ``-O2 -std=c99 -ffp-contract=off`` and at ``-O3
-march=native -ffp-contract=off``, replays it, and every command must have the float64
bits of ``Controller.step`` on the same sequence (which in turn equals the simulation's
own commands). A second replay puts faults in (NaN, inf, out-of-range measurements) and
leaves ``u_applied`` NaN on a third of the samples (the controller's own amplifier model).
"""

import math
import types
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import _baseline_kernels as BK
from piezoloop import _digital_kernels as DK
from piezoloop import codegen, digital
from piezoloop.codegen import CONST_FLAGS, NATIVE_FLAGS, STRICT_FLAGS, compile_c, export_c

from cli_helpers import assert_one_error_line, call

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="no C compiler")

R = digital.REALISTIC
KINDS = digital.LAW_KINDS + digital.BASELINE_KINDS
T_END = 10.0


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def _controller(kind, set_number=1, **options):
    if kind == "corrected-notch":       # the mode the realistic run notches: its first
        options = {"notch_hz": R["modes"][0][0], "notch_zeta": R["modes"][0][1], **options}
    return pl.Controller(kind, model=pl.TABLE_I[set_number], sample_time=R["sample_time"],
                         amplifier=R["amplifier"], delay_samples=R["delay_samples"], **options)


@pytest.fixture(scope="module")
def runs():
    """(y measured, u applied before each sample, commands, result) of a realistic run."""
    cache = {}

    def get(kind, set_number=1):
        key = (kind, set_number)
        if key not in cache:
            # set 2 under the paper's disturbances: the dither (C7) acts (docs/digital.md)
            res = pl.simulate(set=set_number, controller=kind, t_end=T_END,
                              disturbance="paper" if set_number == 2 else "none", **R)
            u_applied = np.concatenate([[0.0], res.u[:-1]])   # level over [t_{k-1}, t_k)
            cache[key] = res.y_meas.copy(), u_applied, res.u_cmd.copy(), res
        return cache[key]
    return get


def _python_commands(ctrl, y, u_applied):
    ctrl.reset()
    return np.array([ctrl.step(float(a), float(b)) for a, b in zip(y, u_applied)])


def _with_faults(y, u_applied):
    """The sequence with faults in y and u_applied NaN on every third sample."""
    y = y.copy()
    u_applied = u_applied.copy()
    n = y.size
    for frac, bad in ((0.11, math.nan), (0.23, math.inf), (0.37, -math.inf), (0.51, 1e7)):
        k = int(frac * n)
        y[k:k + 3] = bad
    u_applied[::3] = math.nan
    return y, u_applied


# --- the parameter struct names every slot ------------------------------------------------

@pytest.mark.parametrize("fields, n_fixed", [(codegen.DIGITAL_FIELDS, DK.N_CP_FIXED),
                                             (codegen.BASELINE_FIELDS, BK.N_BP_FIXED)])
def test_parameter_struct_names_every_pack_slot_once(fields, n_fixed):
    slots = [s for _, slot, n, _ in fields for s in range(slot, slot + n)]
    assert sorted(slots) == list(range(n_fixed))
    assert len({name for name, *_ in fields}) == len(fields)


@pytest.mark.parametrize("state, n_fixed, family", [
    (codegen.DIGITAL_STATE, DK.N_CS_FIXED + 1, "digital"),
    (codegen.BASELINE_STATE, BK.N_BS, "baseline")])
def test_the_state_struct_names_every_state_slot_once(state, n_fixed, family):
    slots = [slot + i for _, slot, n, _ in state for i in range(n or 1)]   # im: 2 IM_MAX
    assert sorted(slots) == list(range(n_fixed))
    header = codegen._keep(codegen._template(codegen.HEADER + ".in"), family)
    for name, _, _, ctype in state:
        assert re.search(rf"\b{'int64_t' if ctype == 'int64_t' else 'piezoloop_real'} "
                         rf"(\w+, )?{name}\b", header), name


@pytest.mark.parametrize("value", [0.0, -0.0, 1.0, 1e-4, math.pi, -1e300, 5e-324, 2.0 ** 52 + 1])
def test_c_literals_are_exact(value):
    lit = codegen.c_literal(value)
    body = re.fullmatch(r"PL_C\((.*)\)", lit).group(1)
    back = float.fromhex(body)
    assert _bits([back])[0] == _bits([value])[0]


def test_c_literals_of_non_finite_values():
    assert codegen.c_literal(math.inf) == "PL_C(INFINITY)"
    assert codegen.c_literal(-math.inf) == "PL_C(-INFINITY)"
    assert codegen.c_literal(math.nan) == "PL_C(NAN)"


# --- bit for bit ----------------------------------------------------------------------------

@pytest.mark.parametrize("flags", [STRICT_FLAGS, NATIVE_FLAGS, CONST_FLAGS],
                         ids=["O2", "O3-native", "O2-const-params"])
@pytest.mark.parametrize("kind, set_number", [(k, 1) for k in KINDS] + [("corrected", 2)])
def test_c_step_has_the_bits_of_controller_step(tmp_path, runs, kind, set_number, flags):
    y, u_applied, u_cmd, res = runs(kind, set_number)
    if kind == "corrected":
        assert res.divergence is None and res.t.size == round(T_END / R["sample_time"]) + 1
    if set_number == 2:
        assert res.metrics["dither_s"] > 1.0          # the dither (C7) is in the replay
    ctrl = _controller(kind, set_number)
    reference = _python_commands(ctrl, y, u_applied)
    # the replay is the closed loop: Controller.step gives the simulation's commands
    np.testing.assert_array_equal(_bits(reference), _bits(u_cmd))
    export_c(ctrl, tmp_path)
    lib = compile_c(tmp_path, flags)
    np.testing.assert_array_equal(_bits(lib.steps(y, u_applied)), _bits(reference))
    # faults and the controller's own amplifier model (u_applied NaN)
    y_f, ua_f = _with_faults(y, u_applied)
    reference = _python_commands(ctrl, y_f, ua_f)
    assert ctrl.faults >= 12
    lib.reset()
    np.testing.assert_array_equal(_bits(lib.steps(y_f, ua_f)), _bits(reference))
    assert np.all(np.isfinite(reference))


def test_c_step_has_the_bits_of_a_baseline_with_the_dac_shaping(tmp_path, runs):
    """The baselines' (4q) option (``dac_shaping``: corrected-notch's output stage, the
    same ``dac_shape`` leaf) replayed on the realistic run, with faults: the C's commands
    are Controller.step's, bit for bit, and every one is a DAC code. The feedforward-pi
    (PI, notch and compensator: every block the shaping follows; pi-notch's loop with it
    is tests/test_digital_reference.py's)."""
    kind = "feedforward-pi"
    y, u_applied, _, _ = runs(kind)
    ctrl = _controller(kind, dac_shaping=True)
    assert ctrl.pack[BK.BP_NS_ON] == 1.0
    y_f, ua_f = _with_faults(y, u_applied)
    reference = _python_commands(ctrl, y_f, ua_f)
    amp = R["amplifier"]
    codes = (reference - amp.u_min) / amp.quantum_V
    assert np.array_equal(codes, np.round(codes))
    export_c(ctrl, tmp_path)
    lib = compile_c(tmp_path)
    np.testing.assert_array_equal(_bits(lib.steps(y_f, ua_f)), _bits(reference))


VARIANTS = {
    "observer-fed-the-command": dict(observer_input="command"),
    "no-freeze-no-slew-clamp": dict(freeze_integral=False, clamp_slew=False),
    "h_sat-b_min": dict(h_sat=20.0, b_min=0.2),
    "delay-0": dict(delay_samples=0),
    "delay-3": dict(delay_samples=3),
    "initial-state": dict(initial=pl.InitialConditions(x_hat=1.0, h_hat=-2.0, u=3.0)),
    "measurement-range": dict(measurement_range_um=(-90.0, 90.0)),
    "triangle": dict(reference=pl.signals.Triangle(60.0, 0.5, offset=5.0)),
    "steps": dict(reference=pl.signals.Steps((0.5, 3.0, 6.0), (20.0, -40.0, 10.0), 0.2)),
    "multisine": dict(reference=pl.signals.MultiSine((50.0, 10.0), (0.1, 2.0), (0.0, 1.0))),
}


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_c_step_has_the_bits_of_every_variant_of_the_corrected_law(tmp_path, runs, variant):
    """Every option of the corrected law, replayed on the corrected run's sequence."""
    y, u_applied, _, _ = runs("corrected")
    options = dict(VARIANTS[variant])
    if "delay_samples" in options:
        ctrl = pl.Controller("corrected", model=pl.TABLE_I[1], sample_time=R["sample_time"],
                             amplifier=R["amplifier"], **options)
    else:
        ctrl = _controller("corrected", **options)
    y_f, ua_f = _with_faults(y, u_applied)
    reference = _python_commands(ctrl, y_f, ua_f)
    export_c(ctrl, tmp_path)
    lib = compile_c(tmp_path)
    np.testing.assert_array_equal(_bits(lib.steps(y_f, ua_f)), _bits(reference))


NOTCH_VARIANTS = {
    # the benchmark suite's gains of set 1 (benchmarks/export_c.py's corrected-notch:suite):
    # the disturbance observer (1d) and the observer's mean measurement (1y)
    "suite-gains-set-1": digital.NOTCH_GAINS_BY_SET[1],
    "two-dof": {"two_dof": 1.0},                                        # (3f)
    "internal-model": {"internal_model_rate": 20.0, "internal_model_hz": 10.0},   # (3i)
}


@pytest.mark.parametrize("variant, flags",
                         [(v, STRICT_FLAGS) for v in NOTCH_VARIANTS]
                         + [(v, NATIVE_FLAGS) for v in ("suite-gains-set-1", "internal-model")],
                         ids=lambda v: "O2" if v == STRICT_FLAGS else
                         "O3-native" if v == NATIVE_FLAGS else v)
def test_c_step_has_the_bits_of_every_option_of_the_notch_law(tmp_path, runs, variant, flags):
    """corrected-notch's own options, the suite's gains among them, replayed (with faults)
    on the notch run's sequence; at -O3 -march=native too for the suite's gains and the
    internal model, whose rotation gcc's vectoriser once fused into an FMA."""
    y, u_applied, _, _ = runs("corrected-notch")
    ctrl = _controller("corrected-notch", gains=NOTCH_VARIANTS[variant])
    pack = ctrl.pack
    active = {"suite-gains-set-1": pack[DK.CP_DOB_A] != 0.0 and pack[DK.CP_OBS_MID_Y] == 1.0,
              "two-dof": pack[DK.CP_FF] == 1.0,
              "internal-model": pack[DK.CP_IM_N] >= 1.0}
    assert active[variant]                        # the option is in the replayed step
    y_f, ua_f = _with_faults(y, u_applied)
    reference = _python_commands(ctrl, y_f, ua_f)
    export_c(ctrl, tmp_path)
    lib = compile_c(tmp_path, flags)
    np.testing.assert_array_equal(_bits(lib.steps(y_f, ua_f)), _bits(reference))


def test_the_timed_blocks_replay_what_the_plain_loop_does(tmp_path, runs):
    """benchmarks/export_c.py times the replay in blocks: the same commands, bit for bit,
    as one loop over the sequence (and as Controller.step), a time for each block."""
    y, u_applied, commands, _ = runs("corrected")
    export_c(_controller("corrected"), tmp_path)
    lib = compile_c(tmp_path)
    lib.reset()
    out, ns = lib.time_blocks(y, u_applied, block=777)
    assert ns.shape == (-(-y.size // 777),) and np.all(ns > 0.0)
    lib.reset()
    np.testing.assert_array_equal(_bits(out), _bits(lib.steps(y, u_applied)))
    np.testing.assert_array_equal(_bits(out), _bits(commands))


def test_a_build_without_a_directory_leaves_nothing_behind(tmp_path, monkeypatch, runs):
    """compile_c's own temporary build is removed once the library is loaded (it was left
    in the temporary folder, one per build), and the loaded library still runs; a build
    that fails is removed too, and a given build_dir is kept."""
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    y, u_applied, commands, _ = runs("corrected")
    export_c(_controller("corrected"), tmp_path / "export")
    lib = compile_c(tmp_path / "export")
    assert list(scratch.iterdir()) == []
    np.testing.assert_array_equal(_bits(lib.steps(y[:2000], u_applied[:2000])),
                                  _bits(commands[:2000]))
    with pytest.raises(pl.PiezoloopError, match="failed"):
        compile_c(tmp_path / "export", ("-O2", "-std=c99", "-fno-such-flag"))
    assert list(scratch.iterdir()) == []
    compile_c(tmp_path / "export", build_dir=tmp_path / "kept")
    assert any(p.suffix == ".so" for p in (tmp_path / "kept").iterdir())


def test_two_exports_built_in_one_folder_each_run_their_own_code(tmp_path, runs):
    """The library's name is of its sources and flags: two kinds built into one build_dir
    with the same flags are two libraries (named by the flags alone, the second load
    returned the first library, and the corrected law's commands were the PI's)."""
    y, u_applied, commands, _ = runs("corrected")
    pi = tmp_path / "pi"
    corrected = tmp_path / "corrected"
    export_c(_controller("pi"), pi)
    export_c(_controller("corrected"), corrected)
    first = compile_c(pi, build_dir=tmp_path / "build")
    second = compile_c(corrected, build_dir=tmp_path / "build")
    assert first.library._handle != second.library._handle
    np.testing.assert_array_equal(_bits(second.steps(y[:2000], u_applied[:2000])),
                                  _bits(commands[:2000]))
    again = compile_c(corrected, build_dir=tmp_path / "build")    # the same inputs: the same
    assert again.library._handle == second.library._handle        # library, loaded once


def test_contraction_changes_the_commands_by_far_less_than_a_dac_step(tmp_path, runs):
    """With a*b + c contracted into FMA (-ffp-contract=fast, where the CPU has FMA) the
    bits may differ; over the 10 s run the commands stay within 1e-9 V of
    Controller.step's (measured 1.1e-13 V here), against a DAC step of 4.6e-3 V."""
    y, u_applied, u_cmd, _ = runs("corrected")
    ctrl = _controller("corrected")
    export_c(ctrl, tmp_path)
    lib = compile_c(tmp_path, ("-O3", "-march=native", "-ffp-contract=fast"))
    diff = np.max(np.abs(lib.steps(y, u_applied) - u_cmd))
    print(f"max |u_fma - u| = {diff:.3g} V over {y.size} samples")
    assert diff < 1e-9
    assert diff < 1e-6 * R["amplifier"].quantum_V


def test_single_precision_build_tracks_as_the_double_one(tmp_path, runs):
    """The float build in the realistic closed loop: its tracking error over [2, 10] s is
    within 2 % of the double build's (measured 6.866 nm against 6.836 nm max, 1.440 nm
    against 1.437 nm RMS; docs/deploy.md), and it is not the same computation."""
    _, _, _, res = runs("corrected")
    ctrl = _controller("corrected")
    export_c(ctrl, tmp_path)
    n = res.t.size
    errors = {}
    for single in (False, True):
        lib = compile_c(tmp_path, single=single)
        stage = digital.SampledPlant(pl.TABLE_I[1], R["sample_time"], R["delay_samples"],
                                     amplifier=R["amplifier"], sensor=R["sensor"],
                                     modes=R["modes"], creep=R["creep"], n_samples=n)
        err = np.empty(n)
        u = np.empty(n)
        for k in range(n):
            err[k] = stage.position - res.y_d[k]
            u[k] = lib.step(stage.measure(), stage.applied)
            stage.apply(u[k])
        errors[single] = err[res.t >= 2.0], u
    double_err, u_double = errors[False]
    single_err, u_single = errors[True]
    # the double build in the loop is the simulation itself
    np.testing.assert_array_equal(_bits(u_double), _bits(res.u_cmd))
    assert not np.array_equal(u_single, u_double)
    max_d, max_s = np.max(np.abs(double_err)), np.max(np.abs(single_err))
    rms_d, rms_s = np.sqrt(np.mean(double_err ** 2)), np.sqrt(np.mean(single_err ** 2))
    print(f"max |e|: double {max_d * 1e3:.4f} nm, float {max_s * 1e3:.4f} nm; "
          f"rms: double {rms_d * 1e3:.4f} nm, float {rms_s * 1e3:.4f} nm")
    assert max_s <= 1.02 * max_d and rms_s <= 1.02 * rms_d


@pytest.mark.parametrize("const", [False, True], ids=["params", "const-params"])
@pytest.mark.parametrize("single", [False, True], ids=["double", "float"])
@pytest.mark.parametrize("kind", ["corrected", "feedforward-pi"])
def test_the_export_compiles_as_pedantic_c99_without_a_warning(tmp_path, kind, single, const):
    export_c(_controller(kind), tmp_path)
    flags = ("-O2", "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wshadow",
             "-Wundef") + (("-Wdouble-promotion",) if single else ()) + (
                 ("-DPIEZOLOOP_CONST_PARAMS",) if const else ())
    compile_c(tmp_path, flags, single=single)


def test_the_export_is_c99_with_the_interface_of_the_issue(tmp_path):
    h, c = export_c(_controller("corrected"), tmp_path)
    header, source = h.read_text(), c.read_text()
    assert "typedef struct piezoloop_controller piezoloop_controller;" in header
    assert "struct piezoloop_controller {" in header
    assert "void piezoloop_controller_init(piezoloop_controller *c);" in header
    assert re.search(r"piezoloop_real piezoloop_controller_step\(piezoloop_controller \*c, "
                     r"piezoloop_real y_um,\s+piezoloop_real u_applied_V\);", header)
    assert "typedef double piezoloop_real;" in header
    for banned in ("malloc", "calloc", "free(", "static piezoloop_controller"):
        assert banned not in source
    # no variable: every `static` is a function, or the one read-only parameter table
    statics = [line for line in re.findall(r"^\s*static .*", source, re.M) if "(" not in line]
    assert statics == ["static const piezoloop_params piezoloop_params_table = {"]
    assert "extern" not in source
    # only the family's code: the baseline's compensator is not in the law's export
    assert "compensate" not in source and "@" not in source + header


@pytest.mark.parametrize("kind, structure", [("corrected", codegen.DIGITAL_STRUCTURE),
                                             ("feedforward-pi", codegen.BASELINE_STRUCTURE)])
def test_the_structure_is_read_from_the_table_and_the_numbers_from_the_struct(tmp_path, kind,
                                                                              structure):
    _, c = export_c(_controller(kind), tmp_path)
    step = c.read_text().split("piezoloop_controller_step(piezoloop_controller *pl_state")[1]
    read = set(re.findall(r"PL_FIXED->(\w+)", step))
    assert read and read <= set(structure)
    assert not any(re.search(rf"pl_p->{name}\b", step) for name in structure)
    # the gains and the model stay in c->p: changeable at run time
    for name in ("kappa_1", "d_p") if kind == "corrected" else ("kp", "d_p"):
        assert re.search(rf"pl_p->{name}\b", step) and f"PL_FIXED->{name}" not in step


def test_export_refuses_what_is_not_a_controller(tmp_path):
    with pytest.raises(pl.PiezoloopError, match="Controller"):
        export_c(object(), tmp_path)


def test_export_keeps_existing_files_without_overwrite(tmp_path):
    (tmp_path / codegen.SOURCE).write_text("mine")
    with pytest.raises(Exception, match="exists"):
        export_c(_controller("pi"), tmp_path)
    assert (tmp_path / codegen.SOURCE).read_text() == "mine"
    assert not (tmp_path / codegen.HEADER).exists()


# --- the command line -------------------------------------------------------------------------

SCENARIO = """
[plant]
set = 1
[controller]
kind = "{kind}"
[run]
t_end = 1.0
sample_time = 1e-4
delay_samples = 2
[amplifier]
u_min = -150.0
u_max = 150.0
slew_V_per_ms = 10.0
bits = 16
[sensor]
noise_um = 0.01
bits = 16
range_um = [-100.0, 100.0]
[stage]
modes = [[1000.0, 0.02], [3000.0, 0.02]]
creep = [[0.03, 10.0]]
[reference]
kind = "triangle"
amplitude = 50.0
frequency = 1.0
"""


@pytest.mark.parametrize("kind", ["corrected", "feedforward-pi"])
def test_cli_export_of_a_scenario_replays_its_simulation(tmp_path, capsys, kind):
    """``export c --scenario`` then cc: the commands of ``ScenarioFile.run()``, bit for bit."""
    scenario = tmp_path / "run.toml"
    scenario.write_text(SCENARIO.format(kind=kind))
    out = tmp_path / "target"
    rc, stdout, err = call(capsys, "export", "c", "--scenario", scenario, "--out", out)
    assert rc == 0, err
    assert "wrote" in stdout
    res = pl.load_scenario(scenario).run()
    lib = compile_c(out)
    u_applied = np.concatenate([[0.0], res.u[:-1]])
    np.testing.assert_array_equal(_bits(lib.steps(res.y_meas, u_applied)), _bits(res.u_cmd))


def test_cli_export_refuses_bad_input_in_one_line(tmp_path, capsys):
    continuous = tmp_path / "cont.toml"
    continuous.write_text("[plant]\nset = 1\n[controller]\nkind = \"corrected\"\n")
    line = assert_one_error_line(*call(capsys, "export", "c", "--scenario", continuous,
                                       "--out", tmp_path / "o"))
    assert "sample_time" in line
    assert not (tmp_path / "o").exists()
    assert_one_error_line(*call(capsys, "export", "c", "--scenario", tmp_path / "missing.toml",
                                "--out", tmp_path / "o"))
    sampled = tmp_path / "run.toml"
    sampled.write_text(SCENARIO.format(kind="pi"))
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / codegen.HEADER).write_text("mine")
    line = assert_one_error_line(*call(capsys, "export", "c", "--scenario", sampled,
                                       "--out", tmp_path / "o"))
    assert "--force" in line
    assert (tmp_path / "o" / codegen.HEADER).read_text() == "mine"
    rc, _, err = call(capsys, "export", "c", "--scenario", sampled, "--out", tmp_path / "o",
                      "--force")
    assert rc == 0, err
    assert "pi" in (tmp_path / "o" / codegen.HEADER).read_text()
    (tmp_path / "afile").write_text("")
    assert_one_error_line(*call(capsys, "export", "c", "--scenario", sampled,
                                "--out", tmp_path / "afile"))


def test_the_main_c_of_the_docs_compiles_against_an_export(tmp_path):
    """docs/deploy.md's minimal main.c, as printed, is C99 that compiles with the export."""
    import subprocess

    text = (Path(__file__).resolve().parents[1] / "docs" / "deploy.md").read_text()
    (main_c,) = re.findall(r"```c\n(.*?)```", text, re.S)
    export_c(_controller("corrected"), tmp_path)
    (tmp_path / "main.c").write_text(main_c)
    cc = shutil.which("cc") or shutil.which("gcc")
    for name in ("main.c", codegen.SOURCE):
        proc = subprocess.run([cc, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror",
                               "-c", name], cwd=tmp_path, capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr


EXAMPLES = sorted(p for p in (Path(__file__).resolve().parents[1] / "examples"
                              / "scenarios").glob("*.toml") if "sample_time" in p.read_text())


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_every_sampled_example_scenario_exports_to_its_simulation(tmp_path, path):
    sf = pl.load_scenario(path).replace(t_end=2.0)
    res = sf.run()
    export_c(codegen.controller_from_scenario(sf), tmp_path)
    lib = compile_c(tmp_path)
    u_applied = np.concatenate([[0.0], res.u[:-1]])
    np.testing.assert_array_equal(_bits(lib.steps(res.y_meas, u_applied)), _bits(res.u_cmd))


# --- the feedforward's Newton: one evaluation a sample, the same equation solved ------------

def _old_compensate(w, h_ff, u_prev, d_p, A_bw, B_bw, G_bw):
    """The compensator's iteration before its second-order guess: Newton from du = 0,
    stopped on the evaluated residual (the reference the new one is held to)."""
    r = w - (d_p * u_prev - h_ff)
    if r == 0.0:
        return u_prev
    s = 1.0 if r > 0.0 else -1.0
    du = 0.0
    for _ in range(BK.NEWTON_ITERATIONS):
        h = DK.bw_jump.py_func(h_ff, du, A_bw, B_bw, G_bw)
        g = d_p * (u_prev + du) - h - w
        if abs(g) <= BK.NEWTON_TOL_UM * max(1.0, abs(w)):
            break
        slope = max(d_p - A_bw + s * B_bw * h + G_bw * abs(h), 1e-9)
        du_new = du - g / slope
        du = 0.5 * du if du_new * s < 0.0 else du_new
    return u_prev + du


def _counting_compensate():
    """compensate's Python source with its moves (directed_jump, model_jump) counted."""
    calls = [0]

    def jump(*args):
        calls[0] += 1
        return DK.model_jump.py_func(*args)

    def directed(*args):
        calls[0] += 1
        return BK.directed_jump.py_func(*args)
    f = BK.compensate.py_func
    env = dict(f.__globals__, model_jump=jump, directed_jump=directed, sgn=BK.sgn.py_func)
    return types.FunctionType(f.__code__, env, f.__name__), calls


def _in_python(kernel):
    """An INLINE jump kernel's Python source, calling sgn and model_jump in Python too."""
    f = kernel.py_func
    return types.FunctionType(f.__code__, dict(f.__globals__, sgn=BK.sgn.py_func,
                                               model_jump=DK.model_jump.py_func))


def _jump_cases(p, seed, n=3000):
    """(h, du) of model moves: h on the loop and near 0, h = 0, du of +-0, a DAC step,
    the short path's edge and beyond."""
    rng = np.random.default_rng(seed)
    h_max = p.A_bw / (p.B_bw + abs(p.G_bw))
    for _ in range(n):
        h = float(rng.uniform(-0.9, 0.9) * min(h_max, 60.0)) * float(rng.choice([1.0, 1e-6]))
        du = float(rng.choice([0.0, -0.0, 1e-9, 4.6e-3, 0.02, 0.3, 5.0])) * float(
            rng.choice([1.0, -1.0])) * float(rng.uniform(0.5, 1.0))
        if rng.uniform() < 0.02:
            h = 0.0
        yield h, du


@pytest.mark.parametrize("set_number", [1, 2, 3])
def test_directed_jump_is_model_jump_within_rounding_in_either_direction(set_number):
    """directed_jump(h, du, s) (the series summed in du) is model_jump(h, du) within a few
    ulps of the move on its short path (the direction given right), and model_jump's bits
    elsewhere (the direction given wrong, h = 0, longer moves, crossings); du = 0 gives h
    itself."""
    p = pl.TABLE_I[set_number]
    directed = _in_python(BK.directed_jump)
    short = inexact = 0
    for h, du in _jump_cases(p, 20 + set_number):
        for s in (1.0, -1.0):
            want = DK.model_jump.py_func(h, du, p.A_bw, p.B_bw, p.G_bw)
            got = directed(h, du, s, p.A_bw, p.B_bw, p.G_bw)
            sigma = math.copysign(1.0, h) if h != 0.0 else 0.0
            kappa = s * (p.B_bw + s * sigma * p.G_bw)
            if h != 0.0 and du * s >= 0.0 and abs(kappa * du) <= DK.MODEL_SERIES_SHORT:
                short += 1
                inexact += got != want
                # model_jump is within 3 ulps of the exact move; the polynomial in du too
                bound = 8.0 * np.finfo(float).eps * abs(want - h) + np.spacing(abs(want))
                assert abs(got - want) <= bound, (h, du, s, got, want)
                if du == 0.0:
                    assert _bits(got) == _bits(h)
            else:
                assert _bits(got) == _bits(want), (h, du, s, got, want)
    assert short > 1000 and inexact > 0      # the short path was taken, and it is not a copy


@pytest.mark.parametrize("set_number", [1, 2, 3])
def test_compensate_solves_its_equation_with_one_evaluation_a_sample(set_number):
    """On moves of a sample's size (|w - v_prev| <= 0.01 µm: the realistic run's 99th
    percentile is 0.0068 µm for the feedforward, 0.022 µm with the PI) from states across
    the hysteresis loop, compensate evaluates the move once
    and its u solves d_p u - bw_jump(h_ff, u - u_prev) = w within the tolerance (checked
    with bw_jump's expm1, not the series it iterates on), as the old iteration from 0
    does (which made 2-3 evaluations); on larger moves it still solves it."""
    p = pl.TABLE_I[set_number]
    comp, calls = _counting_compensate()
    rng = np.random.default_rng(set_number)
    h_max = p.A_bw / (p.B_bw + abs(p.G_bw))       # |h| stays below A / (B + |G|)
    for size, max_calls in ((0.01, 1), (5.0, BK.NEWTON_ITERATIONS)):
        for _ in range(400):
            h_ff = float(rng.uniform(-0.9, 0.9) * min(h_max, 60.0))
            u_prev = float(rng.uniform(-150.0, 150.0))
            w = p.d_p * u_prev - h_ff + float(rng.uniform(-size, size))
            calls[0] = 0
            args = (w, h_ff, u_prev, p.d_p, p.A_bw, p.B_bw, p.G_bw)
            u = comp(*args)
            assert calls[0] <= max_calls, (args, calls[0])
            g = p.d_p * u - DK.bw_jump.py_func(h_ff, u - u_prev, p.A_bw, p.B_bw, p.G_bw) - w
            tol = BK.NEWTON_TOL_UM * max(1.0, abs(w))
            assert abs(g) <= 2.0 * tol, (args, g)
            assert abs(u - _old_compensate(*args)) <= 4.0 * tol / (p.d_p - p.A_bw) + 1e-13


def test_controller_dac_model_is_the_plants_dac_but_at_code_midpoints():
    """model_level (the controller's DAC model: a product with 1/q, the top code from the
    pack) gives amp_level's level (the plant's: the division) on every command but those
    within a few ulps of a code's midpoint, where it is at most one code off; its n_max is
    quantise's. Pure Python (py_func): no compilation."""
    amp = digital.Amplifier(u_min=-150.0, u_max=150.0, slew_V_per_ms=10.0, bits=16)
    lo, hi, q, step = amp.u_min, amp.u_max, amp.quantum_V, amp.slew_V_per_s * 1e-4
    inv_q, n_max = DK.dac_model_constants(lo, hi, q)
    assert n_max == 65535.0 and inv_q == 1.0 / q
    assert DK.dac_model_constants(lo, hi, 0.0) == (0.0, 0.0)
    rng = np.random.default_rng(22)
    cmds = list(rng.uniform(-160.0, 160.0, 4000))
    mids = lo + (rng.integers(0, 65536, 500) + 0.5) * q     # code midpoints, and ulps off
    cmds += [m + j * math.ulp(m) for m in mids for j in (-3, 0, 3)]
    cmds += [lo, hi, hi - q, -1e19, 1e19, math.inf, -math.inf]
    off = 0
    for u in cmds:
        prev = float(np.clip(u, lo, hi)) + rng.uniform(-1.0, 1.0)
        a = DK.amp_level.py_func(u, prev, lo, hi, q, step)
        b = DK.model_level.py_func(u, prev, lo, hi, q, inv_q, n_max, step)
        if a != b:
            x = (min(max(u, lo), hi) - lo) / q + 0.5
            assert abs(x - round(x)) < 1e-9 and abs(a - b) <= q * (1 + 1e-12)
            off += 1
    assert off < 0.2 * len(mids)
    # without a DAC, the clip and the slew only
    assert DK.model_level.py_func(200.0, 149.0, lo, hi, 0.0, 0.0, 0.0, 0.5) == 149.5
