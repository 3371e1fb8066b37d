"""The laws as units (``piezoloop.laws`` and the kernel law units in ``_kernels``).

* the assembled right-hand side gives the bits pinned before the laws were
  split (``tests/data/law_rhs.npz``, made by ``tests/data/make_law_rhs.py``);
* the corrected law's gradient, computed in lockstep with its value, against
  central differences of the independent NumPy law in ``tests/reference.py``,
  at seeded states covering both signs of u_dot and h_hat, with and without
  the dither (C7); the stiff driver's Jacobian assembled from it against
  differences of the right-hand side;
* each law's gain type holds only its gains and refuses unknown or bad ones,
  in Python, scenario files and the CLI;
* the CLI's and the scenario files' choices and keys come from ``LAWS``.
"""

import math
from pathlib import Path

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import _kernels as K
from piezoloop import laws
from piezoloop.laws import LAWS, CorrectedGains, OpenLoopGains, PublishedGains
from piezoloop.params import Gains, PiezoloopError

import reference as R

DATA = Path(__file__).resolve().parent / "data"


def _scenario_of(key):
    parts = key.split("/")
    return pl.make_scenario(int(parts[0]), parts[1], parts[2], h_sat=float(parts[3]),
                            u_amplitude=40.0 if parts[1] == "open-loop" else None, warn=False)


def test_assembled_rhs_keeps_the_bits_pinned_before_the_split():
    with np.load(DATA / "law_rhs.npz") as f:
        data = {k: f[k] for k in f.files}
    keys = sorted({k.rsplit("/", 1)[0] for k in data})
    assert len(keys) == 50
    for key in keys:
        sc = _scenario_of(key)
        P = sc.loop()
        dz, out = np.empty(6), np.empty(K.N_OUT)
        for t, z, dz_pin, out_pin in zip(data[key + "/t"], data[key + "/z"], data[key + "/dz"],
                                         data[key + "/out"]):
            K.closed_loop_rhs(t, z, P, sc.law, dz, out)
            assert np.array_equal(dz, dz_pin), key
            assert np.array_equal(out, out_pin, equal_nan=True), key


def _law_states(rng, n, set_number):
    """(t, z) with h_hat of both signs; for set 2 half of them where the dither acts."""
    z = rng.normal(0.0, [20.0, 5.0, 20.0, 5.0, 20.0, 0.01], size=(n, 6))
    if set_number == 2:
        z[: n // 2, 3] = rng.choice([-1.0, 1.0], size=n // 2) * rng.uniform(76.0, 87.0, n // 2)
    return rng.uniform(0.0, 10.0, size=n), z


@pytest.mark.parametrize("set_number, h_sat", [(1, 0.0), (1, 3.0), (2, 0.0), (3, 0.0)])
def test_corrected_law_gradient_matches_differences_of_the_reference_law(set_number, h_sat,
                                                                         rng):
    sc = pl.make_scenario(set_number, "corrected", h_sat=h_sat, warn=False)
    P = sc.loop()
    g, model, ref = sc.gains, sc.model, sc.reference

    def ref_u_dot(t, v):
        y, x_hat, h_hat, u, xi = v
        if h_sat > 0.0:
            h_hat = float(np.clip(h_hat, -h_sat, h_sat))
        return R.corrected_law(t, y, x_hat, h_hat, u, xi, g, ref, model)[0]

    law = K.corrected_law
    m, gq = P.model, P.gains
    signs, dithered, used = set(), 0, 0
    t_all, z_all = _law_states(rng, 400, set_number)
    for t, z in zip(t_all, z_all):
        v = np.array([z[K.Z_X], z[K.Z_X_HAT], z[K.Z_H_HAT], z[K.Z_U], z[K.Z_XI]])
        s, c = math.sin(P.ref.w * t + P.ref.phase), math.cos(P.ref.w * t + P.ref.phase)
        x_d, x_d_dot, x_d_ddot, x_d_dddot = K._reference.py_func(t, s, c, P.ref)
        u_dot, h_d, grad = law(t, *v, x_d, x_d_dot, x_d_ddot, x_d_dddot, m, gq)
        assert u_dot == ref_u_dot(t, v) or math.isclose(u_dot, ref_u_dot(t, v), rel_tol=1e-12)
        # central differences (steps 1e-7 relative, 1e-8 s); a kink inside the step shows
        # as one-sided differences that disagree: such points are skipped
        fd = np.empty(6)
        straddles = False
        for j in range(6):
            step = 1e-7 * max(1.0, abs(v[j])) if j < 5 else 1e-8
            e = np.zeros(5)
            if j < 5:
                e[j] = step
                up, down = ref_u_dot(t, v + e), ref_u_dot(t, v - e)
            else:
                up, down = ref_u_dot(t + step, v), ref_u_dot(t - step, v)
            fwd, bwd = (up - u_dot) / step, (u_dot - down) / step
            straddles |= abs(fwd - bwd) > 1e-4 * (1.0 + abs(fwd) + abs(bwd))
            fd[j] = (up - down) / (2.0 * step)
        if straddles:
            continue
        used += 1
        scale = 1.0 + np.abs(fd).max()
        np.testing.assert_allclose(np.array(grad), fd, rtol=0, atol=2e-6 * scale)
        signs.add((np.sign(u_dot), np.sign(z[K.Z_H_HAT])))
        dithered += K.dither_weight(min(max(z[K.Z_H_HAT], -h_sat), h_sat) if h_sat else
                                    z[K.Z_H_HAT], m, gq) > 0.0
    assert used >= 300
    assert {(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)} <= signs
    if set_number == 2:
        assert dithered >= 50     # the dither's partials were exercised
    # the law unit's value is what the assembler uses: same bits as _law_xd
    t, z = t_all[0], z_all[0]
    x_d, x_d_dot, x_d_ddot, _ = K._reference.py_func(t, 0.3, 0.9, P.ref)
    args = (t, z[0], z[2], z[3], z[4], z[5], x_d, x_d_dot, x_d_ddot)
    assert K._law_xd(*args, P, K.LAW_CORRECTED)[2] == law(*args, 0.0, m, gq)[0]


def test_exact_jacobian_includes_the_dither(rng):
    """``_jacobian_corrected`` where the dither acts (set 2, |h_hat| ~ 80 µm) against
    central differences of the assembled right-hand side."""
    sc = pl.make_scenario(2, "corrected", "paper", warn=False)
    P = sc.loop()
    assert P.gains.dither_lo < P.gains.dither_hi

    def f(t, z):
        row = np.empty((1, 6))
        K._rhs_row(t, z, P, K.LAW_CORRECTED, row, 0)
        return row[0].copy()

    checked = 0
    t_all, z_all = _law_states(rng, 80, 2)
    for t, z in zip(t_all[:40], z_all[:40]):
        assert K.dither_weight(z[K.Z_H_HAT], P.model, P.gains) > 0.0     # where the dither acts
        J, f_t = np.empty((6, 6)), np.empty(6)
        K._jacobian_corrected(t, z, P, J, f_t)
        J_c = np.empty((6, 6))
        steps = 1e-6 * np.maximum(1.0, np.abs(z))
        one_sided = []
        for j in range(6):
            e = np.zeros(6)
            e[j] = steps[j]
            up, down, mid = f(t, z + e), f(t, z - e), f(t, z)
            J_c[:, j] = (up - down) / (2.0 * steps[j])
            one_sided.append(np.abs((up - mid) - (mid - down)).max() / steps[j])
        f_t_c = (f(t + 1e-8, z) - f(t - 1e-8, z)) / 2e-8   # the dither is fast in t
        row_scale = 1.0 + np.abs(J_c).max(axis=1, keepdims=True)
        if max(one_sided) > 1e-3 * row_scale.max():
            continue            # a kink inside the step
        checked += 1
        assert np.max(np.abs(J - J_c) / row_scale) < 1e-5
        assert np.max(np.abs(f_t - f_t_c)) < 1e-5 * (1.0 + np.abs(f_t_c).max())
    assert checked >= 30


# --- gain types ----------------------------------------------------------------------------

def test_each_gain_type_holds_only_its_laws_gains():
    assert set(PublishedGains._fields) == {"k_1", "k_2", "kappa_1", "theta", "h_sat"}
    assert "k_1" not in CorrectedGains._fields and "kappa_I" not in PublishedGains._fields
    assert set(OpenLoopGains._fields) == {"u_amplitude", "u_frequency", "theta"}
    # a field two laws share has one default, the Gains bag's
    for name, owners in laws.gain_fields().items():
        defaults = {LAWS[o].gains._field_defaults[name] for o in owners}
        assert len(defaults) == 1, name
        if name in Gains._fields:
            assert defaults == {Gains._field_defaults[name]}, name


@pytest.mark.parametrize("law, bad, name", [
    ("published", {"kappa_I": 1.0}, "kappa_I"), ("corrected", {"k_1": 3.0}, "k_1"),
    ("open-loop", {"kappa_1": 3.0}, "kappa_1"),
])
def test_a_gain_of_another_law_is_refused(law, bad, name):
    with pytest.raises(PiezoloopError, match=f"{name}.*{law}"):
        LAWS[law].validate(bad)
    with pytest.raises(PiezoloopError, match=name):
        LAWS[law].validate(None, **bad)


@pytest.mark.parametrize("law, bad, name", [
    ("corrected", {"b_min": 0.0}, "b_min"), ("corrected", {"lambda_": -1.0}, "lambda"),
    ("published", {"theta": 0.0}, "theta"), ("published", {"k_1": math.inf}, "k_1"),
    ("open-loop", {"u_frequency": math.nan}, "u_frequency"), ("corrected", {"h_sat": -1.0}, "h_sat"),
])
def test_bad_gain_values_are_refused(law, bad, name):
    with pytest.raises(PiezoloopError, match=name):
        LAWS[law].validate(bad)


def test_a_law_gain_type_runs_like_the_gains_bag():
    a = pl.simulate(t_end=0.05, gains=CorrectedGains(kappa_1=600.0, lambda_=4000.0))
    b = pl.simulate(t_end=0.05, kappa_1=600.0, lambda_=4000.0)
    assert np.array_equal(a.y, b.y) and np.array_equal(a.u, b.u)
    c = pl.simulate(controller="open-loop", t_end=0.05, gains=OpenLoopGains(u_amplitude=40.0))
    d = pl.simulate(controller="open-loop", t_end=0.05, u_amplitude=40.0)
    assert np.array_equal(c.y, d.y) and np.max(np.abs(c.u)) > 0.0
    assert c.scenario.law_gains == OpenLoopGains(u_amplitude=40.0)
    assert a.scenario.law_gains == CorrectedGains(kappa_1=600.0, lambda_=4000.0)
    with pytest.raises(PiezoloopError, match="PublishedGains"):
        pl.make_scenario(1, "corrected", gains=PublishedGains())


def test_scenario_file_refuses_a_gain_of_another_law():
    from piezoloop.scenario import parse_scenario
    with pytest.raises(PiezoloopError, match=r"\[controller\].*'kappa_I'.*'published'"):
        parse_scenario({"controller": {"kind": "published", "kappa_I": 1.0}})
    with pytest.raises(PiezoloopError, match=r"\[controller\].*'u_frequency'.*'corrected'"):
        parse_scenario({"controller": {"kind": "corrected", "u_frequency": 1.0}})


# --- generated from the registry --------------------------------------------------------------

def test_cli_and_scenario_keys_are_generated_from_the_registry():
    from piezoloop.cli import cli
    from piezoloop.cli.common import GAIN_FLAGS
    from piezoloop.scenario import BASELINE_KINDS, ScenarioFile, parse_scenario
    from piezoloop.api import CONTROLLERS
    params = {p.name: p for p in cli.get_command(None, "simulate").params}
    from piezoloop.digital import SAMPLED_ONLY_LAW_KINDS
    assert list(params["controller"].type.choices) == (list(LAWS) + list(SAMPLED_ONLY_LAW_KINDS)
                                                       + list(BASELINE_KINDS))
    assert CONTROLLERS == {name: law.law_id for name, law in LAWS.items()}
    for law in LAWS.values():
        for name in law.gains._fields:
            p = params[name]
            assert p.opts == [GAIN_FLAGS[name]] and law.name in p.help
            default = getattr(ScenarioFile, name, law.gains._field_defaults[name]) \
                if name in ("u_amplitude", "u_frequency") else law.gains._field_defaults[name]
            assert p.default == default
        # every key of the law is accepted in [controller] and lands in the run
        table = {"kind": law.name, **{k: 1.5 * (law.gains._field_defaults[n] or 1.0)
                                      for k, n in law.keys.items()}}
        sf = parse_scenario({"controller": table})
        own = pl.make_scenario(**{k: v for k, v in sf.simulate_kwargs().items()
                                  if k not in ("t_end", "dt", "solver", "record_dt", "rtol",
                                               "atol")}).law_gains
        assert own == law.gains(**{n: 1.5 * (law.gains._field_defaults[n] or 1.0)
                                   for n in law.gains._fields})


def test_cli_refuses_a_gain_flag_of_another_law(capsys):
    from piezoloop.cli import main
    rc = main(["simulate", "--controller", "published", "--kappa-i", "5", "--t-end", "0.01"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert err[0].startswith("error: ") and "--kappa-i" in err[0] and "published" in err[0]
