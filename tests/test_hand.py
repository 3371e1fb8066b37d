"""The three-finger grasp (``piezoloop.hand``): physics, targets, Monte Carlo, CLI.

No timings here (``benchmarks/hand.py``). The grasp targets are the issue's:
true force within 2 % of F_d after settling, peak at most 20 % above F_d,
object within 1 µm of the centre, contact detected within 5 ms.
"""

import json
import math

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import _hand_kernels as HK
from piezoloop import hand as H
from piezoloop.cli import main

K0 = H.K_OB_DEFAULT


@pytest.fixture(scope="module")
def default():
    return H.grasp()


def assert_targets(m, F_d=5.0):
    assert not m["diverged"]
    assert max(m["force_error_pct"]) <= 2.0, m["force_error_pct"]
    assert max(m["peak_force_mN"]) <= 1.2 * F_d, m["peak_force_mN"]
    assert m["object_displacement_um"] <= 1.0, m["object_displacement_um"]
    for d in m["detection_delay_s"]:
        assert 0.0 <= d <= 5e-3, m["detection_delay_s"]
    assert all(s is not None and s < 0.5 for s in m["settling_time_s"]), m["settling_time_s"]
    assert m["all_targets_met"]


def test_free_fingers_track_exactly_like_the_single_finger_law():
    """Object out of reach: each finger is ``simulate`` of its own stage, bit for bit."""
    ref = pl.Reference(amplitude=10.0, frequency=2.0, offset=5.0)
    r = H.grasp(gaps_um=(1e3, 1e3, 1e3), reference=ref, t_end=0.5, noise_um=0.0)
    assert r.force.max() == 0.0 and np.abs(r.object_xy).max() == 0.0
    for i, stage in enumerate(H.default_fingers()):
        s = pl.simulate(params=stage, reference=ref, t_end=0.5, dither_V=0.0,
                        initial=pl.InitialConditions(0.0, 0.0, 0.0, 0.0, 0.0))
        np.testing.assert_allclose(r.y[:, i], s.y, rtol=0, atol=1e-12)
        np.testing.assert_allclose(r.u[:, i], s.u, rtol=0, atol=1e-12)


def test_contact_force_is_zero_before_contact_and_never_negative(default):
    F, m = default.force, default.metrics
    assert F.min() >= 0.0
    for i, gap in enumerate(H.GAPS_DEFAULT):
        before = default.t < m["contact_time_s"][i]
        assert np.all(F[before, i] == 0.0)
        # contact begins where the tip reaches the object's surface, the gap less
        # the object's own displacement toward the finger (one step at 500 µm/s)
        k = int(np.argmax(F[:, i] > 0))
        phi = math.radians(H.ANGLES_DEG[i])
        pe = default.object_xy[k] @ np.array([math.cos(phi), math.sin(phi)])
        assert abs(default.y[k - 1, i] - (gap - pe)) < 500.0 * 1e-4 + 0.03


def test_contact_force_never_negative_when_a_damped_object_is_released():
    """With object damping the Kelvin-Voigt force could pull while separating: it doesn't."""
    r = H.grasp(object_damping=0.05, release_s=0.5, ramp_s=0.005, t_end=0.8)
    assert r.force.min() >= 0.0
    assert np.all(r.force[r.t > 0.6] == 0.0)


def test_static_force_is_the_contact_law(default):
    """Holding still: F = k_ob (y - g + p.e) to the noise (the s_a deflection included)."""
    k = int(np.searchsorted(default.t, 1.4))
    for i, gap in enumerate(H.GAPS_DEFAULT):
        phi = math.radians(H.ANGLES_DEG[i])
        pe = default.object_xy[k] @ np.array([math.cos(phi), math.sin(phi)])
        law = K0 * (default.y[k, i] - gap + pe)
        assert abs(default.force[k, i] - law) < 0.01


def test_default_grasp_meets_the_targets(default):
    assert_targets(default.metrics)


@pytest.mark.parametrize("factor, gaps", [(1.0 / 3.0, (40.0, 20.0, 30.0)),
                                          (3.0, (30.0, 40.0, 20.0))])
def test_softer_and_stiffer_objects_meet_the_targets_without_retuning(factor, gaps):
    assert_targets(H.grasp(object_stiffness_mN_per_um=K0 * factor, gaps_um=gaps).metrics)


@pytest.mark.parametrize("factor, gaps", [(1.0, (20.0, 30.0, 40.0)), (3.0, (30.0, 40.0, 20.0))])
def test_sampled_loop_with_delay_and_converter_meets_the_targets(factor, gaps):
    """Controller at 10 kHz on held samples, one sample of delay, a 16-bit converter
    over 100 µm: the same targets (docs/hand.md 4)."""
    r = H.grasp(sampled=True, delay_samples=1, adc_step_um=100.0 / 2**16,
                object_stiffness_mN_per_um=K0 * factor, gaps_um=gaps)
    assert_targets(r.metrics)
    # the controller saw quantised samples: every recorded y is on the converter's grid
    steps = r.y / (100.0 / 2**16)
    assert np.abs(steps - np.round(steps)).max() < 1e-6


def test_the_issues_object_damping_meets_the_targets_too():
    """c_ob = 1 mN s/µm (the issue's value, read as written): same gains, same targets."""
    assert_targets(H.grasp(object_damping=1.0).metrics)


def test_stiffness_estimate_needs_the_true_stiffness():
    """estimator='stiffness' regulates k_hat (y - g_hat): a 3x stiffer object gets 3 F_d."""
    known = H.grasp(estimator="stiffness").metrics
    assert_targets(known)
    wrong = H.grasp(estimator="stiffness", object_stiffness_mN_per_um=3 * K0).metrics
    for e in wrong["force_error_pct"]:
        assert e == pytest.approx(200.0, abs=10.0)


def _random_hand(rng):
    """A :class:`HK.Hand` of seeded values in [0.5, 2] (fingers as in a real run): the
    deficit fit, the adapted stiffness and the shared force on, a massless object."""
    def u():
        return float(rng.uniform(0.5, 2.0))

    stage = HK.LawModel(1.0773, 0.40648, 0.00833, 0.00833, -1e3, 1e3)
    model = HK.LawModel(1.0, 0.4, 0.008, 0.009, -1e3, 1e3)
    fingers = []
    for gap, e_x, e_y in ((1.0, 0.0, 1.0), (2.0, -0.8, -0.5), (3.0, 0.8, -0.5)):
        theta = u()
        fingers.append(HK.Finger(stage, model, theta * theta / model.B, 2.0 * theta, 1e-3, gap,
                                 e_x, e_y, 500.0))
    return HK.Hand(
        fingers=tuple(fingers), gains=HK.HandGains(u(), u(), u(), u()),
        obj=HK.HandObject.make(u(), u(), u(), 0.0, u(), u()),
        est=HK.Estimator.make(HK.EST_OBSERVER, 1, u(), u(), u(), 1, 1),
        force=HK.ForceLoop.make(u(), u(), u(), u(), u(), u(), 1, u(), u()),
        det=HK.Detection.make(u(), 2, u(), u(), u(), u(), u()),
        samp=HK.Sampling(1, 1, 0.0), track=HK.Tracking.make(None), push_ex=u(), push_ey=u())


def test_kernel_compiled_equals_python():
    rng = np.random.default_rng(4)
    r = H.grasp(t_end=0.01)
    hand = _random_hand(rng)
    dsc = np.zeros((3, HK.N_D))
    dsc[:, HK.D_MODE] = [0, 1, 2]
    z = rng.uniform(-3, 3, HK.N_Z)
    noise = rng.normal(0, 0.01, 3)
    d1, d2 = np.empty(HK.N_Z), np.empty(HK.N_Z)
    o1, o2 = np.empty((3, HK.N_O)), np.empty((3, HK.N_O))
    hold = rng.uniform(-1, 1, (3, 2))
    fsig = pl.signals.Steps(times=(0.2,), levels=(3.0,), rise_time=0.3, initial=1.0).kernel_pack()
    psig = pl.signals.Sine(amplitude=0.5, frequency=3.0).kernel_pack()
    HK.hand_rhs(0.3, z, hand, dsc, 0.1, noise, hold, False, d1, o1, fsig, psig)
    HK.hand_rhs.py_func(0.3, z, hand, dsc, 0.1, noise, hold, False, d2, o2, fsig, psig)
    np.testing.assert_allclose(d1, d2, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(o1, o2, rtol=1e-13, atol=1e-12)
    assert r.t.size == 101


def test_the_records_hold_the_derived_constants_of_the_equations(monkeypatch):
    """What grasp hands the kernels (captured on its way to the run): each finger's true
    stage and its model (here nominal set 1) with A = -1/tau, B = 1/tau, theta^2 / B and
    2 theta of its observer on the model, the model's tau back from A, its direction a unit
    vector at its angle; the object's 1 + k_ob s_a of (H3'); Holt's gains of a double pole
    exp(-dt / tau_b) (level 1 - rho^2, trend (1 - rho)^2)."""
    seen = []
    run = H._run
    monkeypatch.setattr(H, "_run", lambda hand, *a: seen.append(hand) or run(hand, *a))
    H.grasp(t_end=0.01, models="nominal", baseline_s=2e-3, dt=1e-4)
    (hand,) = seen
    stages = H.default_fingers()
    model = pl.TABLE_I[1]
    g = pl.Gains()
    for i, f in enumerate(hand.fingers):
        for rec, st in ((f.stage, stages[i]), (f.model, model)):
            assert (rec.d_p, rec.A_bw, rec.B_bw, rec.G_bw) == (st.d_p, st.A_bw, st.B_bw, st.G_bw)
            assert rec.A == pytest.approx(-1.0 / st.tau, rel=1e-15)
            assert rec.B == pytest.approx(1.0 / st.tau, rel=1e-15)
        assert f.theta2_B == pytest.approx(g.theta ** 2 * model.tau, rel=1e-14)
        assert f.two_theta == 2.0 * g.theta and f.tau == pytest.approx(model.tau, rel=1e-14)
        assert math.hypot(f.e_x, f.e_y) == pytest.approx(1.0, rel=1e-15)
        assert math.degrees(math.atan2(f.e_y, f.e_x)) % 360 == pytest.approx(H.ANGLES_DEG[i])
        assert f.gap == H.GAPS_DEFAULT[i]
    assert hand.gains == (g.kappa_1, g.kappa_I, g.lambda_, g.b_min)
    assert hand.obj.one_k_s_a == pytest.approx(1.0 + K0 * H.S_A_DEFAULT, rel=1e-15)
    rho = math.exp(-0.05)
    assert hand.det.holt_a == pytest.approx(1.0 - rho ** 2, rel=1e-14)
    assert hand.det.holt_b == pytest.approx((1.0 - rho) ** 2, rel=1e-14)
    assert hand.force.T_end == pytest.approx(hand.force.T_ramp + hand.force.T_release)


def test_monte_carlo_is_seeded_and_worker_independent():
    a = H.monte_carlo(4, seed=5, workers=1, t_end=0.8, release_s=0.6)
    b = H.monte_carlo(4, seed=5, workers=3, t_end=0.8, release_s=0.6)
    for name in a.dtype.names:
        np.testing.assert_array_equal(a[name], b[name])
    c = H.monte_carlo(4, seed=6, workers=2, t_end=0.8, release_s=0.6)
    assert not np.array_equal(a["object_stiffness_mN_per_um"], c["object_stiffness_mN_per_um"])
    ratio = a["object_stiffness_mN_per_um"] / K0
    assert np.all((ratio >= 1 / 3) & (ratio <= 3))
    assert a["all_targets_met"].all()


@pytest.mark.parametrize("bad, match", [
    (dict(object_stiffness_mN_per_um=-1.0), "object_stiffness"),
    (dict(gaps_um=(1.0, 2.0)), "three"),
    (dict(gaps_um=(1.0, -2.0, 3.0)), "gap"),
    (dict(estimator="magic"), "estimator"),
    (dict(force_mN=0.0), "force_mN"),
    (dict(object_damping=1e-7), "object_damping"),
    (dict(fingers=[1, 2]), "three"),
    (dict(adc_step_um=0.001), "sampled"),
    (dict(sampled=True, delay_samples=2), "delay_samples"),
])
def test_bad_input_raises_a_piezoloop_error(bad, match):
    with pytest.raises(pl.PiezoloopError, match=match):
        H.grasp(**bad)


def test_unknown_keyword_raises():
    with pytest.raises(TypeError):
        H.grasp(stiffnes=1.0)


def test_cli_writes_refuses_to_overwrite_and_forces(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["hand", "--out", str(out)]) == 0
    for name in ("metrics.json", "summary.md", "hand_positions.png", "hand_forces.png",
                 "hand_object.png", "hand_frames.png"):
        assert (out / name).stat().st_size > 0
    m = json.loads((out / "metrics.json").read_text())
    for key in ("force_error_pct", "peak_force_mN", "contact_time_s", "contact_detected_s",
                "settling_time_s", "object_displacement_um"):
        assert key in m
    assert len(m["force_error_pct"]) == 3
    before = (out / "metrics.json").read_text()
    capsys.readouterr()
    assert main(["hand", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "--force" in err[0]
    assert (out / "metrics.json").read_text() == before
    assert main(["hand", "--out", str(out), "--force"]) == 0


@pytest.mark.parametrize("text, match", [
    ("object_stiffness_mN_per_um = -1\n", "object_stiffness"),
    ("stiffness = 1\n", "unknown key"),
    ("gaps_um = [1, 2]\n", "three"),
    ("this is not toml\n", "TOML"),
    ("seed = -3\n", "seed"),
    ('estimator = "magic"\n', "estimator"),
])
def test_cli_bad_scenario_is_one_error_line(tmp_path, capsys, text, match):
    scen = tmp_path / "s.toml"
    scen.write_text(text)
    assert main(["hand", "--out", str(tmp_path / "o"), "--scenario", str(scen)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and match in err[0]
    assert not (tmp_path / "o").exists()


def test_cli_scenario_with_finger_files(tmp_path):
    (tmp_path / "f.toml").write_text("d_p = 1.0773\nA_bw = 0.40648\nB_bw = 0.00833\n"
                                     "G_bw = 0.00833\n")
    scen = tmp_path / "s.toml"
    scen.write_text('fingers = ["f.toml", "f.toml", 1]\nforce_mN = 4.0\n')
    assert main(["hand", "--out", str(tmp_path / "o"), "--scenario", str(scen)]) == 0
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["force_mN"] == 4.0 and m["all_targets_met"]


def test_centring_loop_holds_the_free_object():
    """No support friction: forces alone leave the object where the transients push it;
    the centring loop (object displacement from position data) brings it back."""
    soft = dict(object_stiffness_mN_per_um=K0 / 3, gaps_um=(40.0, 20.0, 30.0))
    off = H.grasp(centering_gain=0.0, **soft)
    on = H.grasp(**soft)
    assert off.metrics["object_displacement_um"] > 2.0
    assert on.metrics["object_displacement_um"] < 1.0
    k = int(np.searchsorted(on.t, 1.4))
    assert np.hypot(*on.object_xy[k]) < 0.3 < np.hypot(*off.object_xy[k])


def test_gain_calibration_absorbs_a_ten_percent_model_error():
    """Controllers on the nominal model, fingers at 0.9/1/1.1: the free-motion model's
    gain, calibrated on the free approach, keeps the force estimate within 2 %."""
    raw = H.grasp(models="nominal", calibrate=False).metrics
    cal = H.grasp(models="nominal").metrics
    assert max(raw["force_error_pct"]) > 2.0 and not raw["all_targets_met"]
    assert_targets(cal)


# --- the grasp on the realistic digital condition (piezoloop.digital.REALISTIC) --------

REALISTIC_CASES = [(1.0, (20.0, 30.0, 40.0)), (1.0 / 3.0, (40.0, 20.0, 30.0)),
                   (3.0, (30.0, 40.0, 20.0))]


@pytest.fixture(scope="module")
def realistic():
    return {f: H.grasp(condition="realistic", object_stiffness_mN_per_um=K0 * f, gaps_um=g)
            for f, g in REALISTIC_CASES}


@pytest.mark.parametrize("factor", [f for f, _ in REALISTIC_CASES])
def test_realistic_condition_meets_the_targets_without_retuning(realistic, factor):
    """10 kHz, one sample of delay, 10 nm noise, 16-bit converters, ±150 V at 10 V/ms,
    modes at 1 and 3 kHz, creep: k_ob x1, x1/3, x3 with the gaps reshuffled, same gains."""
    assert_targets(realistic[factor].metrics)


def test_realistic_condition_runs_the_digital_blocks(realistic):
    """The converters, amplifier and settings of digital.REALISTIC act on the run."""
    from piezoloop.digital import REALISTIC
    r = realistic[1.0 / 3.0]
    sens, amp = REALISTIC["sensor"], REALISTIC["amplifier"]
    assert r.settings["sample_time"] == REALISTIC["sample_time"]
    assert r.settings["modes"] == [list(m) for m in REALISTIC["modes"]]
    # ADC: every reading on the 16-bit grid over the sensor's range
    lo, q = sens.range_um[0], sens.quantum_um
    codes = (r.y - lo) / q
    assert np.abs(codes - np.round(codes)).max() < 1e-6
    # DAC, limits and slew: the applied staircase
    assert np.abs(r.u).max() <= amp.u_max
    steps = np.diff(r.u, axis=0)
    assert np.abs(steps).max() <= amp.slew_V_per_s * REALISTIC["sample_time"] + 1e-9
    # DAC grid wherever the slew limit did not cut the step (it cuts off the grid)
    free = np.abs(steps) < amp.slew_V_per_s * REALISTIC["sample_time"] - 1e-9
    lev = (r.u[1:][free] - amp.u_min) / amp.quantum_V
    assert free.mean() > 0.9 and np.abs(lev - np.round(lev)).max() < 1e-6
    # the softest object with the largest gap needs most of the range (docs/hand.md 6.4)
    assert 100.0 < np.abs(r.u).max() < amp.u_max
    assert r.y.max() < sens.range_um[1]


def test_digital_grasp_reuses_the_digital_loop_bit_for_bit():
    """Object out of reach: each finger is the digital plant and the digital law of
    piezoloop.digital (SampledPlant, Controller) driven by the hand's approach reference."""
    from piezoloop import _digital_kernels as DK
    from piezoloop import digital as D
    R = D.REALISTIC
    n, seed = 400, 3
    r = H.grasp(condition="realistic", gaps_um=(1e3, 1e3, 1e3), t_end=(n - 1) * 1e-4,
                seed=seed)
    noise = np.random.default_rng(seed).standard_normal((n, 3)) * R["sensor"].noise_um
    rest = pl.InitialConditions(0.0, 0.0, 0.0, 0.0, 0.0)
    Ts, w_v, v_a = R["sample_time"], 300.0, 500.0
    for i, stage in enumerate(H.default_fingers()):
        plant = D.SampledPlant(stage, Ts, 1, R["amplifier"], R["sensor"], R["modes"],
                               R["creep"], initial=rest, n_samples=n)
        ctrl = D.LawController(model=stage, sample_time=Ts, amplifier=R["amplifier"],
                            delay_samples=1, initial=rest, reference=H._QuadraticPiece())
        rr = rr_dot = 0.0
        y, u = np.empty(n), np.empty(n)
        for k in range(n):
            x = plant.position
            y[k] = DK.quantise.py_func(x + noise[k, i], *plant.pp.adc)
            r_ddot = w_v * (v_a - rr_dot)
            o = DK.CP_REF
            ctrl.pack[o + 4] = ctrl.state[DK.CS_K] * Ts
            ctrl.pack[o + 5] = ctrl.pack[o + 4] + Ts
            ctrl.pack[o + 6:o + 9] = 0.5 * r_ddot, rr_dot, rr
            u[k] = plant.applied
            plant.apply(ctrl.step(y[k], plant.applied))
            rr += Ts * rr_dot + 0.5 * Ts * Ts * r_ddot
            rr_dot += Ts * r_ddot
        np.testing.assert_array_equal(r.y[:, i], y)
        np.testing.assert_array_equal(r.u[:, i], u)


def test_realistic_threshold_comes_from_the_sensor_noise():
    """The contact threshold is 6 sigma of the reading (noise and ADC step): no false
    contact; the continuous default's 20 nm floor would fire on 10 nm noise."""
    from piezoloop.digital import REALISTIC
    sens = REALISTIC["sensor"]
    r = H.grasp(condition="realistic", t_end=0.5, release_s=0.4)
    sigma = math.sqrt(sens.noise_um ** 2 + sens.quantum_um ** 2 / 12.0)
    assert r.settings["threshold_um"] == pytest.approx(6.0 * sigma)
    assert all(d >= 0.0 for d in r.metrics["detection_delay_s"])
    # the 20 nm floor alone now fires no more: the deficit fit's statistic (6 sigma)
    # must confirm; with both lowered, noise alone makes a detection before the contact
    low = H.grasp(condition="realistic", threshold_um=0.02, t_end=0.5, release_s=0.4)
    assert not any(low.metrics["false_contact"])
    lower = H.grasp(condition="realistic", threshold_um=0.02, detection_sigmas=2.0, t_end=0.5,
                    release_s=0.4)
    assert min(lower.metrics["detection_delay_s"]) < 0.0 and any(lower.metrics["false_contact"])


def test_force_loop_bandwidth_sits_below_the_first_mode():
    """Linearised force loop (hand.force_loop): crossover at most K_F k_ob / k_hat, at
    least 30x below the 1 kHz mode, |L| there < 1 %, phase margin > 45°; the finger's
    digital position loop with the modes is stable with |L| < 0.3 at the mode."""
    for f in (1.0 / 3.0, 1.0, 3.0):
        a = H.force_loop(K0 * f)
        assert a.first_mode_hz == 1000.0
        assert a.crossover_hz <= 60.0 * f / (2 * math.pi) * 1.01
        assert a.crossover_hz < a.first_mode_hz / 30.0
        assert a.gain_at_first_mode < 0.01 and a.phase_margin_deg > 45.0
        assert a.position.spectral_radius < 1.0 and a.position.mode_gains[1000.0] < 0.3


def test_realistic_monte_carlo_is_seeded_and_worker_independent():
    opts = dict(condition="realistic", t_end=1.0, release_s=0.8)
    a = H.monte_carlo(4, seed=2, workers=1, **opts)
    b = H.monte_carlo(4, seed=2, workers=2, **opts)
    for name in a.dtype.names:
        np.testing.assert_array_equal(a[name], b[name])
    assert len(set(a["noise_seed"])) == 4
    assert a["all_targets_met"].all()


@pytest.mark.parametrize("bad, match", [
    (dict(condition="lab"), "condition"),
    (dict(sensor=pl.Sensor(noise_um=0.01)), "digital loop"),
    (dict(condition="realistic", sampled=True), "sampled"),
    (dict(condition="realistic", noise_um=0.01), "noise_um"),
    (dict(condition="realistic", dt=2e-5), "dt"),
    (dict(condition="realistic", sensor=pl.Sensor(bandwidth_hz=1e3)), "bandwidth"),
])
def test_bad_digital_input_raises_a_piezoloop_error(bad, match):
    with pytest.raises(pl.PiezoloopError, match=match):
        H.grasp(**bad)


def test_cli_realistic_condition(tmp_path):
    out = tmp_path / "r"
    assert main(["hand", "--out", str(out), "--condition", "realistic"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["all_targets_met"]
    assert "Digital loop" in (out / "summary.md").read_text()


@pytest.mark.parametrize("fn", [H.grasp, H.force_loop, H.force_interval])
def test_docstring_names_every_keyword(fn):
    import inspect
    import re
    documented = set()
    for line in fn.__doc__.splitlines():
        m = re.match(r"^    ([A-Za-z_][\w, ]*) :", line)
        if m:
            documented |= {n.strip() for n in m.group(1).split(",")}
    assert set(inspect.signature(fn).parameters) <= documented


@pytest.mark.parametrize("n_runs", [1.7, 0, True, "3"])
def test_monte_carlo_refuses_a_non_integral_run_count(n_runs):
    with pytest.raises(pl.PiezoloopError, match="n_runs"):
        H.monte_carlo(n_runs=n_runs)
