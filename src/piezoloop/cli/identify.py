"""``piezoloop excite`` and ``piezoloop identify``: from a recording to a parameter file."""

from pathlib import Path

import click

from .common import check_output_path, fail, print_json
from ..excite import DEFAULTS, STAGE_DEFAULTS

PLOT_NAMES = ("identify_loops.png", "identify_time.png", "identify_residuals.png")


def _parse_columns(text):
    """``t=time,u=volt,y=pos`` -> {"t": "time", ...}; PiezoloopError on bad syntax."""
    if text is None:
        return None
    mapping = {}
    for item in text.split(","):
        key, sep, name = item.partition("=")
        key, name = key.strip(), name.strip()
        if not sep or not key or not name:
            fail(f"--columns: expected KEY=NAME pairs such as t=time,u=volt,y=pos, got {item!r}")
        if key not in ("t", "u", "y"):
            fail(f"--columns: unknown key {key!r}; use t, u, y")
        mapping[key] = name
    return mapping


@click.command()
@click.option("--out", "out", type=click.Path(dir_okay=False), required=True,
              help="File to write (.csv or .npz): columns t (s), u (V)[, y (µm)].")
@click.option("--duration", type=float, default=DEFAULTS["duration"], show_default=True,
              help="Record length, s.")
@click.option("--rate", type=float, default=DEFAULTS["rate"], show_default=True,
              help="Sample rate, Hz.")
@click.option("--u-max", type=float, default=DEFAULTS["u_max"], show_default=True,
              help="Peak voltage at the start of the decay, V.")
@click.option("--u-min", type=float, default=DEFAULTS["u_min"], show_default=True,
              help="Peak voltage at the end of the decay, V.")
@click.option("--f-min", type=float, default=DEFAULTS["f_min"], show_default=True,
              help="Lowest sine frequency, Hz.")
@click.option("--f-max", type=float, default=DEFAULTS["f_max"], show_default=True,
              help="Highest sine frequency, Hz.")
@click.option("--n-freq", type=int, default=DEFAULTS["n_freq"], show_default=True,
              help="Number of log-spaced sines.")
@click.option("--simulate", is_flag=True,
              help="Also write the simulated response y of --set / --params.")
@click.option("--set", "set_number", type=int, default=None,
              help="With --simulate: Table I set, 1 to 4 (default 1).")
@click.option("--params", "params_file", type=click.Path(dir_okay=False), default=None,
              help="With --simulate: TOML plant instead of --set (its h0 and y_offset, µm, "
                   "if any, are the initial h and the sensor offset).")
@click.option("--noise-um", type=float, default=0.0, show_default=True,
              help="With --simulate: RMS sensor noise added to y, µm (needs --seed).")
@click.option("--seed", type=click.IntRange(min=0), default=None,
              help="Seed of the sensor noise (an integer >= 0).")
@click.option("--instrument", default=None,
              help="Play the experiment on an instrument and record y: simulated (the "
                   "sampled plant of --set/--params with the realistic sensor, amplifier, "
                   "modes and creep), pi:SERIAL (or pi:IP; needs piezoloop[pi]), "
                   "daqmx:Dev1/ao0,Dev1/ai0 (needs piezoloop[daqmx]).")
@click.option("--instrument-option", "instrument_options", multiple=True, metavar="KEY=VALUE",
              help="A setting of the instrument (repeatable), e.g. amplifier_gain=15, "
                   "sensor_um_per_V=10 (daqmx), axis=A (pi); see docs/deploy.md.")
@click.option("--stage", "stage", is_flag=True,
              help="The whole-stage experiment: the multi-sine (--duration), then a small "
                   "chirp for the modes and held steps for creep (piezoloop identify --modes, "
                   "--creep).")
@click.option("--mode-seconds", type=float, default=STAGE_DEFAULTS["mode_s"], show_default=True,
              help="With --stage: length of the mode chirp, s (0: none).")
@click.option("--mode-amplitude", type=float, default=STAGE_DEFAULTS["mode_amplitude"],
              show_default=True, help="With --stage: chirp amplitude, V.")
@click.option("--mode-level", type=float, default=STAGE_DEFAULTS["mode_level"],
              show_default=True, help="With --stage: operating voltage of the chirp, V.")
@click.option("--mode-f-max", type=float, default=None,
              help="With --stage: highest chirp frequency, Hz [default: 0.9 x Nyquist].")
@click.option("--creep-seconds", type=float, default=STAGE_DEFAULTS["creep_s"],
              show_default=True, help="With --stage: total length of the held steps, s (0: none).")
@click.option("--creep-level", type=float, default=STAGE_DEFAULTS["creep_level"],
              show_default=True, help="With --stage: voltage of the first held step, V.")
@click.option("--slew-V-per-ms", "slew_V_per_ms", type=float, default=None,
              help="With --stage: the amplifier's slew limit, V/ms; the chirp and the steps "
                   "stay under it, so the commanded voltage is the applied one.")
@click.option("--force", is_flag=True, help="Overwrite --out if it exists.")
def excite(out, duration, rate, u_max, u_min, f_min, f_max, n_freq, simulate, set_number,
           params_file, noise_um, seed, instrument, instrument_options, stage, mode_seconds,
           mode_amplitude, mode_level, mode_f_max, creep_seconds, creep_level, slew_V_per_ms,
           force):
    """Write an identification experiment: a decaying multi-sine voltage.

    With --stage, a small-signal chirp (the modes) and held steps (creep)
    follow; each segment and what it informs is printed. With --simulate,
    also the response of a known plant, so identification can be tried
    without hardware. With --instrument, the voltage is played on the
    instrument and its sensor recorded (the record identify reads, with the
    instrument's settings in the file's header).
    """
    from .common import resolve_plant
    from ..excite import excitation, simulate_response, stage_excitation
    from ..io import save_columns
    from ..params import load_params_file

    if instrument is not None:
        experiment = dict(duration=duration, rate=rate, u_max=u_max, u_min=u_min, f_min=f_min,
                          f_max=f_max, n_freq=n_freq)
        signal = segments = None
        if stage:           # the whole-stage experiment, played on the instrument
            t, u, segments = stage_excitation(
                rate=rate, hysteresis_s=duration, mode_s=mode_seconds,
                mode_amplitude=mode_amplitude, mode_level=mode_level, mode_f_max=mode_f_max,
                creep_s=creep_seconds, creep_level=creep_level, u_max=u_max, u_min=u_min,
                f_min=f_min, f_max=f_max, n_freq=n_freq, slew_V_per_ms=slew_V_per_ms)
            signal = (t, u)
            experiment.update(stage=1, mode_seconds=mode_seconds,
                              mode_amplitude=mode_amplitude, mode_level=mode_level,
                              creep_seconds=creep_seconds, creep_level=creep_level)
        _excite_on_instrument(out, experiment, simulate, set_number, params_file, noise_um,
                              seed, instrument, instrument_options, force, signal)
        for sgm in segments or ():
            click.echo(f"  {sgm['name']:<10} {sgm['start_s']:8.4g} - {sgm['end_s']:8.4g} s: "
                       f"informs {sgm['informs']}")
        return
    if instrument_options:
        fail("--instrument-option only makes sense with --instrument")
    source = click.get_current_context().get_parameter_source
    stage_flags = [f"--{n.replace('_', '-')}" for n in (
        "mode_seconds", "mode_amplitude", "mode_level", "mode_f_max", "creep_seconds",
        "creep_level", "slew_V_per_ms") if source(n) == click.core.ParameterSource.COMMANDLINE]
    if stage_flags and not stage:
        fail(f"{', '.join(stage_flags)} only make sense with --stage")
    if stage and simulate:
        fail("--simulate with --stage is not supported yet (the stage's modes and creep have "
             "no simulator behind excite); play the experiment on the stage")
    if stage:
        path = check_output_path(out, force, (".csv", ".npz"))
        t, u, segments = stage_excitation(
            rate=rate, hysteresis_s=duration, mode_s=mode_seconds, mode_amplitude=mode_amplitude,
            mode_level=mode_level, mode_f_max=mode_f_max, creep_s=creep_seconds,
            creep_level=creep_level, u_max=u_max, u_min=u_min, f_min=f_min, f_max=f_max,
            n_freq=n_freq, slew_V_per_ms=slew_V_per_ms)
        save_columns({"t": t, "u": u}, path, overwrite=force)
        click.echo(f"wrote {path} ({t.size} samples, {t[-1]:.6g} s; columns t, u)")
        for sgm in segments:
            click.echo(f"  {sgm['name']:<10} {sgm['start_s']:8.4g} - {sgm['end_s']:8.4g} s: "
                       f"informs {sgm['informs']}")
        return

    if not simulate:
        given = [flag for flag, value in (("--set", set_number), ("--params", params_file),
                                          ("--seed", seed)) if value is not None]
        if noise_um:
            given.append("--noise-um")
        if given:
            fail(f"{', '.join(given)} only make sense with --simulate")
    path = check_output_path(out, force, (".csv", ".npz"))
    t, u = excitation(duration=duration, rate=rate, u_max=u_max, u_min=u_min, f_min=f_min,
                      f_max=f_max, n_freq=n_freq)
    columns = {"t": t, "u": u}
    if simulate:
        _, plant = resolve_plant(set_number, params_file)
        h0, y_offset = 0.0, 0.0
        if params_file is not None:
            # the file's recording state: h(0) of the plant and the sensor offset (1c)
            recorded = load_params_file(params_file)
            h0 = recorded.h0 or 0.0
            y_offset = recorded.y_offset or 0.0
        columns["y"] = simulate_response(t, u, plant, noise_um=noise_um, seed=seed,
                                         h0=h0) + y_offset
    save_columns(columns, path, overwrite=force)
    what = "t, u, y" if simulate else "t, u"
    click.echo(f"wrote {path} ({t.size} samples, {t[-1]:.6g} s; columns {what})")


def _option_value(text):
    """A KEY=VALUE value as a number where it reads as one, else the text."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def _excite_on_instrument(out, experiment, simulate, set_number, params_file, noise_um, seed,
                          spec, instrument_options, force, signal=None):
    from .common import resolve_plant
    from ..excite import excitation
    from ..instruments import from_spec, record, save_record

    given = [flag for flag, value in (("--simulate", simulate), ("--noise-um", noise_um),
                                      ("--seed", seed)) if value]
    if given:
        fail(f"{', '.join(given)} do not go with --instrument (the instrument's sensor "
             "gives y; a simulated one has the realistic sensor and its seed)")
    options = {}
    for item in instrument_options:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            fail(f"--instrument-option: expected KEY=VALUE, got {item!r}")
        options[key.strip()] = _option_value(value.strip())
    is_simulated = spec.strip().lower() == "simulated"
    if not is_simulated and (set_number is not None or params_file is not None):
        fail("--set and --params choose the simulated instrument's plant; a real one has "
             "its own")
    path = check_output_path(out, force, (".csv", ".npz"))
    t, u = excitation(**experiment) if signal is None else signal
    sample_time = 1.0 / experiment["rate"]
    if is_simulated:
        _, plant = resolve_plant(set_number, params_file)
        options.setdefault("params", plant)
        options.setdefault("n_samples", t.size + 1)
    inst = from_spec(spec, sample_time, **options)
    try:
        columns, settings = record(inst, u, sample_time, t)
    finally:
        close = getattr(inst, "close", None)
        if close is not None:
            close()
    settings = {"experiment": ", ".join(f"{k}={v:g}" for k, v in experiment.items()),
                **settings}
    save_record(columns, settings, path, overwrite=force)
    click.echo(f"wrote {path} ({t.size} samples, {t[-1]:.6g} s on {settings['instrument']}; "
               "columns t, u, y)")


@click.command()
@click.argument("data", type=click.Path(dir_okay=False))
@click.option("--columns", "columns", default=None,
              help="Map t, u, y to the file's column names, e.g. t=time,u=volt,y=pos.")
@click.option("--validate", type=float, default=0.2, show_default=True,
              help="Fraction of the record, at its end, held out for validation (0 = none).")
@click.option("--validate-file", type=click.Path(dir_okay=False), default=None,
              help="A second record to validate on (same columns); the whole DATA is fitted.")
@click.option("--fit-h0", is_flag=True, help="Also fit the initial hysteresis state h0, µm.")
@click.option("--no-offset", is_flag=True, help="Do not fit a sensor offset (y_offset = 0).")
@click.option("--bounded", is_flag=True,
              help="Constrain the fit to the bounded Bouc-Wen class (A_bw > 0, "
                   "B_bw + G_bw > 0, B_bw >= G_bw).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the global stage (differential evolution), an integer >= 0.")
@click.option("--out", "out", type=click.Path(dir_okay=False), default=None,
              help="Write the identified parameters as TOML (read by simulate --params).")
@click.option("--plot", "plot_dir", type=click.Path(file_okay=False), default=None,
              help="Directory for measured-vs-model loops, time series and residuals.")
@click.option("--maxiter", type=int, default=200, show_default=True,
              help="Budget of the global stage: most generations of differential evolution.")
@click.option("--popsize", type=int, default=10, show_default=True,
              help="Population of the global stage, per searched parameter.")
@click.option("--modes", type=click.IntRange(0, 10), default=0, show_default=True,
              help="Structural modes to identify (needs a chirp segment: excite --stage).")
@click.option("--creep", type=click.IntRange(0, 5), default=0, show_default=True,
              help="Creep terms to identify (needs a held step: excite --stage).")
@click.option("--hysteresis", type=click.Choice(["bouc-wen", "prandtl-ishlinskii",
                                                 "generalized-bouc-wen", "auto"]),
              default="bouc-wen", show_default=True,
              help="Hysteresis class (generalized-bouc-wen: (G1) with n_bw = 1); auto fits "
                   "each and keeps the smallest class that no larger one beats by 2 % on "
                   "held-out data.")
@click.option("--hold", type=click.Choice(["linear", "zoh"]), default=None,
              help="How u moved between samples: linear, or zoh (each level held over its "
                   "sample, a DAC's staircase; fitted by the stage fit) [default: the "
                   "record's '# hold' header line, else linear].")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON.")
@click.option("--force", is_flag=True, help="Overwrite --out and the --plot files.")
def identify(data, columns, validate, validate_file, fit_h0, no_offset, bounded, seed, maxiter,
             popsize, out, plot_dir, modes, creep, hysteresis, hold, as_json, force):
    """Identify d_p, A_bw, B_bw, G_bw and tau of the plant from a recording of (t, u, y).

    DATA: .csv/.tsv/.txt/.dat with a header (comma, semicolon, tab, bar or
    whitespace; UTF-8, an Excel byte-order mark, quoted names and # comments
    accepted; decimal points only) or .npz. Fits that look wrong (a parameter
    at a search bound, a record starting mid-loop, swapped columns) print
    warning: lines and are listed under "warnings" in --out and --json.
    """
    import warnings
    from ..identification import IdentificationWarning
    from ..identification import identify as run_identify
    from ..io import read_measurement, save_toml

    mapping = _parse_columns(columns)
    out_path = check_output_path(out, force, (".toml",)) if out is not None else None
    plot_paths = _plot_paths(plot_dir, force) if plot_dir is not None else None
    t, u, y = read_measurement(data, mapping)
    if hold is None:
        from ..instruments import record_hold
        hold = record_hold(data) or "linear"
    validation_data = read_measurement(validate_file, mapping) if validate_file else None
    source = click.get_current_context().get_parameter_source("validate")
    if validation_data is not None and source == click.core.ParameterSource.COMMANDLINE:
        fail("give either --validate or --validate-file, not both")
    if modes or creep or hysteresis != "bouc-wen" or hold != "linear":
        given = [f for f, v in (("--validate-file", validate_file), ("--fit-h0", fit_h0),
                                ("--no-offset", no_offset), ("--bounded", bounded),
                                ("--plot", plot_dir)) if v]
        if given:
            fail(f"{', '.join(given)} do not apply to the stage fit (--modes, --creep, "
                 "--hysteresis, --hold zoh) yet")
        with warnings.catch_warnings():
            warnings.simplefilter("always", IdentificationWarning)
            result = run_identify(t, u, y, seed=seed, validate=validate, modes=modes,
                                  creep=creep, hysteresis=hysteresis, hold=hold)
        if out_path is not None:
            save_toml(result.to_toml_dict(), out_path, overwrite=force)
        if as_json:
            from ..identification import _json_safe
            print_json(_json_safe(dict(result.to_toml_dict(), stats=result.stats,
                                       candidates=list(result.candidates))))
            return
        _print_stage_summary(result)
        if out_path is not None:
            click.echo(f"wrote {out_path}")
        return
    with warnings.catch_warnings():
        # every run prints its own warnings (not once per session)
        warnings.simplefilter("always", IdentificationWarning)
        result = _identify_with_progress(run_identify, t, u, y, seed, validate, validation_data,
                                         fit_h0, no_offset, bounded, maxiter, popsize, as_json)
    if out_path is not None:
        save_toml(result.to_toml_dict(), out_path, overwrite=force)
    if plot_paths is not None:
        _save_plots(result, plot_paths, force)
    if result.boundedness["warning"]:
        click.echo(f"warning: {result.boundedness['warning']}", err=True)
    if as_json:
        print_json(result.to_json_dict())
        return
    _print_summary(result)
    for p in ([out_path] if out_path else []) + (list(plot_paths) if plot_paths else []):
        click.echo(f"wrote {p}")


def _identify_with_progress(run_identify, t, u, y, seed, validate, validation_data, fit_h0,
                            no_offset, bounded, maxiter, popsize, quiet):
    return _with_progress(lambda cb: run_identify(
        t, u, y, seed=seed, validate=0.0 if validation_data else validate,
        validation_data=validation_data, fit_h0=fit_h0, fit_offset=not no_offset,
        bounded=bounded, maxiter=maxiter, popsize=popsize, callback=cb), quiet=quiet)


def _plot_paths(plot_dir, force):
    if not plot_dir.strip():
        fail("--plot: empty directory name; give a path such as plots/")
    directory = Path(plot_dir)
    if directory.exists() and not directory.is_dir():
        fail(f"{directory} is not a directory")
    if not directory.exists():
        # created only once the fit has succeeded (_save_plots): a run that fails
        # leaves no empty folder behind
        if not directory.parent.is_dir():
            fail(f"directory {directory.parent} does not exist")
        return [directory / name for name in PLOT_NAMES]
    return [check_output_path(directory / name, force) for name in PLOT_NAMES]


def _with_progress(work, quiet):
    """Run ``work(callback)`` under a rich progress bar on stderr."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    if quiet or not console.is_terminal:
        return work(None)
    with Progress(TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(),
                  console=console, transient=True) as progress:
        tasks = {"global": progress.add_task("global search (differential evolution)", total=1.0),
                 "local": progress.add_task("local refinement (least squares)", total=1.0)}

        def callback(stage, fraction):
            progress.update(tasks[stage], completed=fraction)
        return work(callback)


def _save_plots(result, paths, force):
    from ..identification import figures
    from ..plots import save

    paths[0].parent.mkdir(exist_ok=True)
    for fig, path in zip(figures(result), paths):
        save(fig, path, overwrite=force)


def _print_summary(result):
    from rich.console import Console
    from rich.table import Table

    table = Table(title="piezoloop identify")
    table.add_column("parameter")
    table.add_column("value", justify="right")
    table.add_column("std. error", justify="right")
    table.add_column("unit")
    units = {"d_p": "µm/V", "A_bw": "µm/V", "B_bw": "1/V", "G_bw": "1/V", "tau": "s",
             "y_offset": "µm", "h0": "µm"}
    values = dict(result.params._asdict(), y_offset=result.y_offset, h0=result.h0)
    for name, value in values.items():
        se = result.standard_errors.get(name)
        table.add_row(name, f"{value:.6g}", "fixed" if se is None else f"{se:.2g}", units[name])
    fit = Table(title="fit quality")
    for col in ("part", "samples", "RMSE (µm)", "NRMSE", "R^2"):
        fit.add_column(col, justify="right")
    for part, m in (("fit", result.metrics), ("validation", result.validation_metrics)):
        if m is not None:
            nrmse = "-" if m["nrmse"] is None else f"{100 * m['nrmse']:.4g} %"
            r2 = "-" if m["r2"] is None else f"{m['r2']:.8f}"
            fit.add_row(part, str(m["n_samples"]), f"{m['rmse_um']:.4g}", nrmse, r2)
    console = Console()
    console.print(table)
    console.print(fit)
    b = result.boundedness
    if b["bounded"]:
        console.print(f"bounded Bouc-Wen class: |h| <= {b['h_bound']:.4g} µm")
    else:
        console.print("outside the bounded Bouc-Wen class (" + ", ".join(b["violations"]) + ")")
    console.print(f"wall time {result.stats['wall_s']:.2f} s "
                  f"({result.stats['global']['nfev']} + {result.stats['local']['nfev']} "
                  "simulations)")


def _print_stage_summary(result):
    from rich.console import Console
    from rich.table import Table

    console = Console()
    if result.candidates:
        auto = Table(title="hysteresis classes (held-out part)")
        for col in ("class", "parameters", "fit RMSE (µm)", "held-out RMSE (µm)", "R^2"):
            auto.add_column(col, justify="right")
        for c in result.candidates:
            mark = " *" if c["hysteresis"] == result.hysteresis else ""
            auto.add_row(c["hysteresis"] + mark, str(c["parameters"]), f"{c['fit_rmse_um']:.4g}",
                         f"{c['validation_rmse_um']:.4g}", f"{c['validation_r2']:.8f}")
        console.print(auto)
    table = Table(title=f"piezoloop identify: the stage ({result.hysteresis})")
    for col in ("parameter", "value", "std. error"):
        table.add_column(col, justify="right" if col != "parameter" else "left")
    values = dict(result.params._asdict()) if hasattr(result.params, "_asdict") else {}
    flat = {}
    for k, v in values.items():
        if isinstance(v, tuple):
            for i, x in enumerate(v):
                flat[f"{k}_{i + 1}"] = x
        else:
            flat[k] = v
    for j, m in enumerate(result.modes):
        flat[f"mode_{j + 1}_f_hz"], flat[f"mode_{j + 1}_zeta"] = m.f_hz, m.zeta
    for i, c in enumerate(result.creep):
        flat[f"creep_{i + 1}_gain"] = c.gain
        flat[f"creep_{i + 1}_time_constant_s"] = c.time_constant_s
    flat["y_offset"] = result.y_offset
    for name, value in flat.items():
        key = {"weights": "w"}.get(name.rsplit("_", 1)[0], None)
        se = result.standard_errors.get(f"w_{name.rsplit('_', 1)[1]}" if key else name)
        table.add_row(name, f"{value:.6g}", "-" if se is None else f"{se:.2g}")
    console.print(table)
    for part, m in (("fit", result.metrics), ("held out", result.validation_metrics)):
        if m is not None:
            console.print(f"{part}: {m['n_samples']} samples, RMSE {m['rmse_um']:.4g} µm, "
                          f"NRMSE {100 * m['nrmse']:.4g} %, R^2 {m['r2']:.8f}")
    console.print(f"wall time {result.stats['wall_s']:.2f} s")
