"""``piezoloop tune``: from a stage file (``identify --modes --creep --out``) to a scenario file."""

import click

from .common import check_output_path, fail, print_json


def read_stage_file(path):
    """(PlantParams, modes, creep) of a stage file's ``[plant]`` and ``[stage]`` tables."""
    import tomllib
    from pathlib import Path

    from ..params import PiezoloopError, PlantParams, validate_plant

    p = Path(path)
    if not p.is_file():
        fail(f"{p}: no such file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        fail(f"{p}: not a TOML file ({exc})")
    plant = data.get("plant")
    if not isinstance(plant, dict):
        fail(f"{p}: no [plant] table (write one with piezoloop identify --modes N --creep M "
             "--out FILE)")
    kind = plant.get("kind", "bouc-wen")
    if kind != "bouc-wen":
        fail(f"{p}: [plant] kind = {kind!r}: the corrected law needs a Bouc-Wen model of the "
             "stage (identify with --hysteresis bouc-wen)")
    try:
        fields = {k: float(plant[k]) for k in PlantParams._fields}
    except KeyError as exc:
        fail(f"{p}: [plant] misses {exc.args[0]}")
    except (TypeError, ValueError):
        fail(f"{p}: [plant] values must be numbers")
    try:
        params = validate_plant(PlantParams(**fields))
    except PiezoloopError as exc:
        fail(f"{p}: [plant] {exc}")
    stage = data.get("stage", {})
    if not isinstance(stage, dict):
        fail(f"{p}: [stage] must be a table")
    unknown = sorted(set(stage) - {"modes", "creep"})
    if unknown:
        fail(f"{p}: [stage] unknown key(s) {', '.join(unknown)} (modes, creep)")
    from ..digital import _creep, _modes
    try:
        return params, _modes(stage.get("modes", ())), _creep(stage.get("creep", ()))
    except PiezoloopError as exc:
        fail(f"{p}: [stage] {exc}")


@click.command()
@click.argument("stage_file", type=click.Path(dir_okay=False))
@click.option("--sample-time", type=float, required=True, help="Controller sample time Ts, s.")
@click.option("--delay-samples", type=click.IntRange(0, 100), default=1, show_default=True,
              help="Samples of computation delay.")
@click.option("--uncertainty", type=float, default=0.2, show_default=True,
              help="Relative spread of the corners the rule checks (0.2: +-20 %).")
@click.option("--condition", type=click.Choice(["realistic", "ideal"]), default="realistic",
              show_default=True,
              help="Sensor and amplifier written into the scenario: the realistic condition's "
                   "(16-bit ADC and DAC, 10 nm noise, +-150 V, 10 V/ms) or ideal ones.")
@click.option("--t-end", type=float, default=10.0, show_default=True,
              help="Horizon of the scenario, s.")
@click.option("--out", "out", type=click.Path(dir_okay=False), required=True,
              help="Scenario file to write (.toml), read by simulate --scenario.")
@click.option("--baselines", is_flag=True,
              help="Also tune the baselines (pi, pi-notch, feedforward-pi) by their own rule "
                   "and print each one's gain margin, phase margin and Ms on the stage.")
@click.option("--json", "as_json", is_flag=True, help="Print the tuning as JSON.")
@click.option("--force", is_flag=True, help="Overwrite --out.")
def tune(stage_file, sample_time, delay_samples, uncertainty, condition, t_end, out, baselines,
         as_json, force):
    """Tune the corrected law's digital gains for an identified stage; write a scenario.

    The rule: the largest bandwidth p (kappa_1 = 2p, kappa_I = p^2, lambda = theta =
    0.4 p) whose linearised sampled loop keeps Ms <= 1.35 on every corner of
    --uncertainty (docs/identification.md, "Tuning").
    """
    from ..digital import REALISTIC
    from ..io import save_toml
    from ..tuning import tune as run_tune

    out_path = check_output_path(out, force, (".toml",))
    params, modes, creep = read_stage_file(stage_file)
    sensor = REALISTIC["sensor"] if condition == "realistic" else None
    amplifier = REALISTIC["amplifier"] if condition == "realistic" else None
    result = run_tune({"params": params, "modes": modes, "creep": creep},
                      sample_time=sample_time, delay_samples=delay_samples, sensor=sensor,
                      amplifier=amplifier, uncertainty=uncertainty, baselines=baselines)
    save_toml(result.scenario_dict(t_end=t_end), out_path, overwrite=force)
    g = result.gains
    summary = {"p": result.p, "kappa_1": g.kappa_1, "kappa_I": g.kappa_I, "lambda": g.lambda_,
               "theta": g.theta, "margins": {k: v for k, v in result.margins.items()
                                              if k != "mode_gains"}}
    keys = ("crossover_hz", "gain_margin", "gain_margin_low", "phase_margin_deg",
            "peak_sensitivity", "stable")
    if baselines:
        summary["baselines"] = {
            k: (v if isinstance(v, str) else
                {"tuning": v["tuning"].summary(), "margins": {q: v["margins"][q] for q in keys}})
            for k, v in result.baselines.items()}
    if as_json:
        print_json(summary)
        return
    m = result.margins
    click.echo(f"p = {result.p:.4g} 1/s: kappa_1 = {g.kappa_1:.6g}, kappa_I = {g.kappa_I:.6g}, "
               f"lambda = {g.lambda_:.6g}, theta = {g.theta:.6g}")
    click.echo(f"worst Ms over {m['corners']} corners (+-{100 * uncertainty:g} %): "
               f"{m['worst_corner_peak_sensitivity']:.4g} (rule: <= {m['ms_max']:g}); nominal: "
               f"Ms {m['peak_sensitivity']:.4g}, gain margin {m['gain_margin']:.4g}, "
               f"phase margin {m['phase_margin_deg']:.3g} deg, crossover "
               f"{m['crossover_hz']:.4g} Hz")
    for kind, v in result.baselines.items():
        if isinstance(v, str):
            click.echo(f"baseline {kind}: {v}")
            continue
        b = v["margins"]
        click.echo(f"baseline {kind} (its own rule, f_c {v['tuning'].crossover_hz:.4g} Hz): "
                   f"Ms {b['peak_sensitivity']:.4g}, gain margin {b['gain_margin']:.4g}, "
                   f"phase margin {b['phase_margin_deg']:.3g} deg, crossover "
                   f"{b['crossover_hz']:.4g} Hz")
    click.echo(f"wrote {out_path}")
