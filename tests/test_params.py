"""Parameter packs, Table I, validation (each error names its parameter), load_params."""

import math

import numpy as np
import pytest

from piezoloop import (
    TABLE_I, Disturbance, Gains, InitialConditions, PiezoloopError, PlantParams, Reference,
    load_params, make_scenario, run, simulate,
)
from piezoloop import _kernels as K

GOOD = TABLE_I[1]
BAD_NUMBERS = [math.nan, math.inf, -math.inf]


def test_table_i_is_as_printed():
    rows = {s: (p.d_p, p.A_bw, p.B_bw, p.G_bw, p.tau) for s, p in TABLE_I.items()}
    assert rows == {
        1: (1.0773, 0.40648, 0.00833, 0.00833, 1e-3),
        2: (1.6, 0.9, 0.008, 0.0, 1e-3),
        3: (10.0, 0.4297, 0.03438, -0.002865, 1e-3),
        4: (0.2, 0.2, -0.002, 0.04, 1e-3),
    }


def test_defaults_are_the_papers_section_v():
    g = Gains()
    assert (g.k_1, g.k_2, g.kappa_1, g.theta) == (20.0, 15.0, 500.0, 100.0)
    ic = InitialConditions()
    np.testing.assert_array_equal(ic.to_state(), [3.0, -2.0, 0.0, 0.0, 0.0, 0.0])
    r = Reference()
    assert (r.amplitude, r.frequency, r.offset, r.phase) == (80.0, 0.1, 0.0, 0.0)


def test_A_and_B_of_1b_come_from_tau():
    p = PlantParams(1.0, 0.5, 0.01, 0.0, tau=2e-3)
    assert p.A == -500.0 and p.B == 500.0
    assert p.record() == K.BoucWenPlant(1.0, 0.5, 0.01, 0.0, -500.0, 500.0)
    np.testing.assert_array_equal(p.to_array(), [1.0, 0.5, 0.01, 0.0, 2e-3])


@pytest.mark.parametrize("controller, used", [
    ("corrected", ("kappa_1", "theta", "kappa_I", "lambda_", "b_min", "h_sat")),
    ("published", ("k_1", "k_2", "kappa_1", "theta", "h_sat")),
])
def test_scenario_record_holds_each_value_under_its_name(controller, used):
    """Each gain of the law lands in its field of the loop record, a gain of another law
    is 0; the derived constants are the equations' (theta^2 / B, 2 theta, 2 pi f)."""
    names = ("k_1", "k_2", "kappa_1", "theta", "kappa_I", "lambda_", "b_min", "h_sat")
    given = {name: float(i + 1) for i, name in enumerate(names)}
    scen = make_scenario(2, controller, "paper", **given)
    P = scen.loop()
    p = TABLE_I[2]
    assert P.plant == (p.d_p, p.A_bw, p.B_bw, p.G_bw, -1.0 / p.tau, 1.0 / p.tau)
    assert tuple(P.model) == tuple(P.plant)
    got = {n: getattr(P.gains, n) for n in names if n != "theta"}
    got["theta"] = P.two_theta / 2.0
    assert got == {n: (given[n] if n in used else 0.0) for n in names}
    theta = given["theta"]
    assert P.theta2_B == P.gains.theta2_B == theta * theta / (1.0 / p.tau)
    assert P.dist == (30.0, 0.0, 0.0, 0.0, 0.0, 25.0, 1.0, 0.0)
    w = 2.0 * math.pi * 0.1
    assert P.ref == (0.0, 80.0, w, 0.0, 80.0 * w, -80.0 * w * w)


# --- validation ---------------------------------------------------------------------------

@pytest.mark.parametrize("field", PlantParams._fields)
@pytest.mark.parametrize("bad", BAD_NUMBERS)
def test_non_finite_plant_parameter_is_rejected_by_name(field, bad):
    p = GOOD._replace(**{field: bad})
    with pytest.raises(PiezoloopError, match=rf"\b{field}\b"):
        make_scenario(None, "corrected", params=p)
    with pytest.raises(PiezoloopError, match=rf"\b{field}\b"):
        make_scenario(1, "corrected", model=p)


@pytest.mark.parametrize("field", PlantParams._fields)
def test_non_numeric_plant_parameter_is_rejected_by_name(field):
    with pytest.raises(PiezoloopError, match=rf"\b{field}\b"):
        make_scenario(None, "corrected", params=GOOD._replace(**{field: "abc"}))


@pytest.mark.parametrize("tau", [0.0, -1e-3, -0.0])
def test_tau_must_be_positive(tau):
    with pytest.raises(PiezoloopError, match=r"\btau\b"):
        make_scenario(None, "corrected", params=GOOD._replace(tau=tau))
    with pytest.raises(PiezoloopError, match=r"\btau\b"):
        simulate(set=None, params=GOOD._replace(tau=tau), t_end=0.01)


@pytest.mark.parametrize("theta", [0.0, -100.0, math.nan, math.inf])
@pytest.mark.parametrize("controller", ["published", "corrected", "open-loop"])
def test_theta_must_be_positive_and_finite(theta, controller):
    with pytest.raises(PiezoloopError, match=r"\btheta\b"):
        make_scenario(1, controller, theta=theta)


@pytest.mark.parametrize("field", Gains._fields)
def test_non_finite_gain_is_rejected_by_name(field):
    with pytest.raises(PiezoloopError, match=rf"\b{field.rstrip('_')}"):
        make_scenario(1, "corrected", **{field: math.nan})


def test_published_law_rejects_zero_A_bw_in_plant_model():
    with pytest.raises(PiezoloopError, match=r"\bA_bw\b"):
        make_scenario(None, "published", params=GOOD._replace(A_bw=0.0))
    # the divisor is the controller's model, not the true plant
    with pytest.raises(PiezoloopError, match=r"\bA_bw\b"):
        make_scenario(1, "published", model=GOOD._replace(A_bw=0.0))


@pytest.mark.parametrize("b_min", [0.0, -1e-2])
def test_corrected_law_rejects_non_positive_b_min(b_min):
    with pytest.raises(PiezoloopError, match=r"\bb_min\b"):
        make_scenario(1, "corrected", b_min=b_min)
    # b_min is no divisor of the published law
    make_scenario(1, "published", b_min=b_min)


@pytest.mark.parametrize("field, value", [("kappa_1", 0.0), ("lambda_", -1.0),
                                          ("kappa_I", -1.0), ("h_sat", -1.0)])
def test_other_gain_ranges_are_checked_by_name(field, value):
    with pytest.raises(PiezoloopError, match=rf"\b{field.rstrip('_')}"):
        make_scenario(1, "corrected", **{field: value})


@pytest.mark.parametrize("kw, match", [
    (dict(set=5), "set"), (dict(set=0), "set"), (dict(set="x"), "set"),
    (dict(controller="pid"), "controller"), (dict(disturbance="wind"), "disturbance"),
    (dict(t_end=0.0), "t_end"), (dict(t_end=-1.0), "t_end"), (dict(t_end=math.nan), "t_end"),
    (dict(dt=0.0), r"\bdt\b"), (dict(dt=-1e-4), r"\bdt\b"), (dict(dt=math.inf), r"\bdt\b"),
    (dict(solver="ode45"), "solver"), (dict(record_dt=-1.0), "record_dt"),
])
def test_simulate_rejects_bad_arguments_by_name(kw, match):
    args = dict(set=1, t_end=0.01)
    args.update(kw)
    with pytest.raises(PiezoloopError, match=match):
        simulate(**args)


@pytest.mark.parametrize("bad_kw", ["thetaa", "kappa1", "k1", "tend", "solver_options", "seed"])
def test_unknown_keyword_raises_type_error(bad_kw):
    with pytest.raises(TypeError, match=bad_kw):
        simulate(set=1, t_end=0.01, **{bad_kw: 1.0})
    with pytest.raises(TypeError):
        make_scenario(1, "corrected", **{bad_kw: 1.0})


def test_unknown_keyword_to_run_raises_type_error():
    scen = make_scenario(1, "corrected")
    with pytest.raises(TypeError):
        run(scen, t_end=0.01, tolerance=1e-3)


def test_piezoloop_error_is_a_value_error():
    assert issubclass(PiezoloopError, ValueError)


# --- load_params ------------------------------------------------------------------------

def write(tmp_path, text, name="p.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_load_params_reads_a_full_file(tmp_path):
    p = load_params(write(tmp_path, "d_p = 1.6\nA_bw = 0.9\nB_bw = 0.008\nG_bw = 0\ntau = 2e-3\n"))
    assert p == PlantParams(1.6, 0.9, 0.008, 0.0, 2e-3)
    assert all(isinstance(v, float) for v in p)


def test_load_params_defaults_tau_and_ignores_tables(tmp_path):
    p = load_params(write(tmp_path, "d_p = 1\nA_bw = 0.5\nB_bw = 0.01\nG_bw = 0.01\n"
                                    "[fit]\nrms = 0.3\n"))
    assert p == PlantParams(1.0, 0.5, 0.01, 0.01, 1e-3)


@pytest.mark.parametrize("missing", ["d_p", "A_bw", "B_bw", "G_bw"])
def test_load_params_missing_key(tmp_path, missing):
    vals = {"d_p": 1.0, "A_bw": 0.5, "B_bw": 0.01, "G_bw": 0.0}
    del vals[missing]
    text = "".join(f"{k} = {v}\n" for k, v in vals.items())
    with pytest.raises(PiezoloopError, match=rf"miss.*\b{missing}\b"):
        load_params(write(tmp_path, text))


def test_load_params_unknown_key(tmp_path):
    with pytest.raises(PiezoloopError, match=r"unknown.*\bdp\b"):
        load_params(write(tmp_path, "d_p = 1\nA_bw = 0.5\nB_bw = 0.01\nG_bw = 0\ndp = 3\n"))


@pytest.mark.parametrize("text", ["d_p = = 1\n", "d_p = 1\nA_bw\n", "[unclosed\n", "d_p = 1\nd_p = 2\n"])
def test_load_params_bad_toml(tmp_path, text):
    with pytest.raises(PiezoloopError, match="TOML"):
        load_params(write(tmp_path, text))


def test_load_params_missing_file(tmp_path):
    with pytest.raises(PiezoloopError, match="not found"):
        load_params(tmp_path / "nope.toml")


@pytest.mark.parametrize("line, name", [('A_bw = "big"', "A_bw"), ("tau = 0.0", "tau"),
                                        ("tau = -1.0", "tau"), ("B_bw = nan", "B_bw"),
                                        ("G_bw = inf", "G_bw")])
def test_load_params_bad_values_name_the_parameter(tmp_path, line, name):
    base = {"d_p": "1", "A_bw": "0.5", "B_bw": "0.01", "G_bw": "0.0"}
    key = line.split("=")[0].strip()
    base[key] = line.split("=", 1)[1].strip()
    text = "".join(f"{k} = {v}\n" for k, v in base.items())
    with pytest.raises(PiezoloopError, match=rf"\b{name}\b"):
        load_params(write(tmp_path, text))


def test_load_params_rejects_binary_garbage(tmp_path):
    path = tmp_path / "p.toml"
    path.write_bytes(b"\xff\xfe\x00d_p")
    with pytest.raises(PiezoloopError):
        load_params(path)


# --- every pack is validated, not only plant and gains -------------------------------------

NON_FINITE_PACKS = {
    "initial x": dict(initial=InitialConditions(x=math.nan)),
    "initial h_hat": dict(initial=InitialConditions(h_hat=math.inf)),
    "initial u": dict(initial=InitialConditions(u=-math.inf)),
    "reference amplitude": dict(reference=Reference(amplitude=math.inf)),
    "reference frequency": dict(reference=Reference(frequency=math.nan)),
    "disturbance x_offset": dict(disturbance=Disturbance(x_offset=math.nan)),
    "disturbance h_omega": dict(disturbance=Disturbance(h_omega=math.inf)),
    "open-loop u_amplitude": dict(controller="open-loop", u_amplitude=math.nan),
}


@pytest.mark.parametrize("kw", list(NON_FINITE_PACKS.values()), ids=list(NON_FINITE_PACKS))
def test_non_finite_initial_reference_disturbance_are_rejected(kw):
    args = dict(set=1, t_end=0.01)
    args.update(kw)
    with pytest.raises(PiezoloopError):
        simulate(**args)


# --- the public entry points document every parameter --------------------------------------

@pytest.mark.parametrize("func", [simulate, make_scenario, run], ids=lambda f: f.__name__)
def test_public_entry_points_document_every_parameter(func):
    import inspect
    doc = inspect.getdoc(func)
    assert "Parameters" in doc
    params_section = doc.split("Parameters", 1)[1]
    for name, par in inspect.signature(func).parameters.items():
        shown = f"**{name}" if par.kind is inspect.Parameter.VAR_KEYWORD else name
        assert shown in params_section, f"{func.__name__}: parameter {name!r} undocumented"


@pytest.mark.parametrize("number", [1.7, 3.5])
def test_non_integral_set_number_is_rejected(number):
    with pytest.raises(PiezoloopError, match="set"):
        simulate(set=number, t_end=0.01)
