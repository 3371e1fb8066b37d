"""``piezoloop hand``: three fingers close on an object, hold a grasp force, release."""

import tomllib
from pathlib import Path

import click

from .common import fail

OUTPUT_NAMES = ("metrics.json", "summary.md", "hand_positions.png", "hand_forces.png",
                "hand_object.png", "hand_frames.png")

SCENARIO_KEYS = ("object_stiffness_mN_per_um", "object_damping", "gaps_um", "fingers",
                 "force_mN", "models", "actuator_compliance_um_per_mN",
                 "assumed_stiffness_mN_per_um", "object_mass", "support_damping",
                 "friction_mN", "approach_speed_um_per_s", "touch_force_mN", "ramp_s",
                 "release_s", "t_end", "dt", "estimator", "force_gain", "threshold_um",
                 "debounce", "baseline_s", "noise_um", "seed", "settle_window_s",
                 "calibrate", "centering_gain", "sampled", "delay_samples", "adc_step_um",
                 "omega_approach", "omega_force", "condition", "model_creep",
                 "assumed_compliance_um_per_mN", "push_mN", "push_direction_deg",
                 "push_start_s", "push_duration_s", "force_regulation", "detection_sigmas",
                 "normalise_force_gain", "adapt_stiffness", "model_spread", "record_every")
"""Keys a scenario file may set: keywords of :func:`piezoloop.hand.grasp`."""


def _read_toml(path, what):
    """The TOML table of ``path``; one ``error:`` line naming ``what`` file otherwise."""
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        fail(f"{what} file not found: {path}")
    except (OSError, UnicodeDecodeError) as exc:
        fail(f"cannot read {what} file {path}: {exc}")
    except tomllib.TOMLDecodeError as exc:
        fail(f"{what} file {path} is not valid TOML: {exc}")


def load_scenario(path):
    """Read a TOML scenario; finger files are resolved against its folder."""
    path = Path(path)
    data = _read_toml(path, "scenario")
    unknown = sorted(set(data) - set(SCENARIO_KEYS))
    if unknown:
        fail(f"scenario file {path} has unknown key(s): {', '.join(unknown)}")
    for key in ("fingers", "models"):
        value = data.get(key)
        if isinstance(value, list):
            data[key] = [str(path.parent / v) if isinstance(v, str) else v for v in value]
    for key in ("force_mN", "push_mN"):
        # a table is a signal of piezoloop.signals (kind = "steps", "sampled", "file", ...)
        if isinstance(data.get(key), dict):
            data[key] = _signal(data[key], str(path), key, path.parent)
    return data


def _signal(table, source, key, base_dir):
    from ..params import PiezoloopError
    from ..scenario import _Reader, parse_signal
    try:
        return parse_signal(_Reader(source, key, table), base_dir)
    except PiezoloopError as exc:
        fail(str(exc))


def _signal_file(path, key):
    """A signal from a TOML file holding one signal table (``kind = ...``)."""
    path = Path(path)
    return _signal(_read_toml(path, key), str(path), key, path.parent)


def _push(text):
    """``MN[,START_S,DURATION_S,DIRECTION_DEG]`` -> keywords of grasp."""
    parts = text.split(",")
    if not 1 <= len(parts) <= 4:
        fail(f"--push: give MN[,START_S,DURATION_S,DIRECTION_DEG], got {text!r}")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        fail(f"--push: give numbers MN[,START_S,DURATION_S,DIRECTION_DEG], got {text!r}")
    names = ("push_mN", "push_start_s", "push_duration_s", "push_direction_deg")
    return dict(zip(names, vals))


@click.command()
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True,
              help="Directory for metrics.json, summary.md and the hand_*.png figures.")
@click.option("--scenario", "scenario_file", type=click.Path(dir_okay=False), default=None,
              help="TOML file with keywords of piezoloop.hand.grasp (default: the default grasp).")
@click.option("--condition", type=click.Choice(["realistic"]), default=None,
              help="Run the fingers on the digital loop of piezoloop.digital.REALISTIC "
                   "(10 kHz, delay, sensor noise, converters, amplifier limits, modes, creep).")
@click.option("--models", "model_files", multiple=True, type=click.Path(dir_okay=False),
              help="Three TOML parameter files (one --models each, finger 0, 1, 2): what "
                   "each finger's controller believes, apart from the true fingers.")
@click.option("--push", "push", default=None, metavar="MN[,START_S,DURATION_S,DIR_DEG]",
              help="A step push on the object: mN, start (s, default 0.8), duration "
                   "(s, default 0.2), direction (degrees from x, default 0).")
@click.option("--force-profile", "force_profile", type=click.Path(dir_okay=False), default=None,
              help="TOML file with one signal table (kind = \"steps\", ...; mN against s): "
                   "the grasp force as a profile.")
@click.option("--regulation", type=click.Choice(["finger", "grasp"]), default=None,
              help="Each finger regulates its own force estimate, or every finger the "
                   "grasp's mean (holds the object against pushes).")
@click.option("--normalise-force-gain/--no-normalise-force-gain", "normalise_force_gain",
              default=None,
              help="Divide the force loop's gain by the grasp's own stiffness estimate "
                   "(default) or keep the assumed stiffness throughout (docs/hand.md 3.3).")
@click.option("--model-spread", "model_spread", type=float, default=None, metavar="S",
              help="Stated relative error of every model parameter, in [0, 1): a deficit "
                   "beyond what it can explain confirms a contact (docs/hand.md 3.2; "
                   "default 0.05 for the fingers' own models, 0.2 with --models).")
@click.option("--force", is_flag=True, help="Overwrite existing output files.")
def hand(out_dir, scenario_file, condition, model_files, push, force_profile, regulation,
         normalise_force_gain, model_spread, force):
    """Grasp an object with three piezoelectric fingers (docs/hand.md).

    Units: µm, V, s, mN.
    """
    from ..hand import figures, grasp, summary_markdown

    from .._files import StagedFiles, check_destinations, check_output_folder, output_dir
    from ..io import json_text

    if not out_dir.strip():
        fail("--out: empty directory name; give a path such as grasp/")
    options = load_scenario(scenario_file) if scenario_file else {}
    if condition is not None:
        options["condition"] = condition
    if model_files:
        if len(model_files) != 3:
            fail(f"--models: give three parameter files (one per finger), got "
                 f"{len(model_files)}")
        options["models"] = list(model_files)
    if push is not None:
        options.update(_push(push))
    if force_profile is not None:
        options["force_mN"] = _signal_file(force_profile, "--force-profile")
    if regulation is not None:
        options["force_regulation"] = regulation
    if normalise_force_gain is not None:
        options["normalise_force_gain"] = normalise_force_gain
    if model_spread is not None:
        options["model_spread"] = model_spread
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        fail(f"{out} exists and is not a directory")
    clash = [n for n in OUTPUT_NAMES if (out / n).exists()]
    if clash and not force:
        fail(f"{out} already holds {', '.join(clash)}; use --force to overwrite them")
    # every destination before any computing: a directory or a dangling link among
    # them would otherwise fail the set at the end
    check_destinations([out / n for n in OUTPUT_NAMES], force)
    if not out.parent.exists():
        fail(f"directory {out.parent} does not exist")
    check_output_folder(out)  # before the grasp: an unwritable --out fails at once
    from ..params import PiezoloopError
    try:
        result = grasp(**options)
    except PiezoloopError:
        raise
    except (TypeError, ValueError) as exc:
        fail(f"bad scenario: {exc}")
    # every file to a synced temporary first, then all moved in (piezoloop._files)
    metrics = (json_text(result.metrics) + "\n").encode("utf-8")
    summary = summary_markdown(result).encode("utf-8")
    import matplotlib.pyplot as plt
    with output_dir(out), StagedFiles() as staged:
        staged.add(out / "metrics.json", lambda fh: fh.write(metrics), overwrite=force)
        staged.add(out / "summary.md", lambda fh: fh.write(summary), overwrite=force)
        for name, fig in figures(result).items():
            try:
                staged.add(out / name, lambda fh, fig=fig: fig.savefig(fh, dpi=110, format="png"),
                           overwrite=force)
            finally:
                plt.close(fig)
        staged.commit()
    click.echo(f"wrote {', '.join(OUTPUT_NAMES)} to {out}")
    m = result.metrics
    failed = [k for k, v in m["targets"].items() if v is False]
    skipped = [k for k, v in m["targets"].items() if v is None]
    click.echo("targets met: " + ("all" if m["all_targets_met"] else
                                  (", ".join(failed) + " not met" if failed else "")
                                  + ("; " if failed and skipped else "")
                                  + (", ".join(skipped) + " not evaluated" if skipped else "")))
    bad = [str(i) for i, ok in enumerate(m.get("force_estimate_valid", [])) if not ok]
    if bad:
        click.echo(f"force estimate NOT valid on finger(s) {', '.join(bad)} "
                   f"(sensor clipped: {m['sensor_clipped']})")
