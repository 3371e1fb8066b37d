"""piezoloop: model, observe and control hysteretic piezoelectric actuators.

Implements Flores & Rakotondrabe, "Robust Nonlinear Control for a
Piezoelectric Actuator in a Robotic Hand Using Only Position Measurements",
IEEE Control Systems Letters 6, 2022 (eqs. (1)-(21)). Units: µm, V, s.

``import piezoloop`` loads nothing else (PEP 562): each public name below is
imported from its module at first use, and every submodule is reachable as an
attribute (``piezoloop.digital``, ``piezoloop.hand``), so the command line's
``--help`` and a script that needs one corner do not pay for numba and scipy.
"""

import importlib

__version__ = "0.2.0"
"""The release, in semantic versioning; pyproject.toml and ``piezoloop --version`` read it here."""

_EXPORTS = {
    "params": ("DISTURBANCES", "TABLE_I", "BoucWenClassWarning", "Disturbance", "Gains",
               "InitialConditions", "PiezoloopError", "PlantParams", "Reference",
               "boundedness_class", "load_params"),
    "laws": ("LAWS", "CorrectedGains", "OpenLoopGains", "PublishedAsCodedGains",
             "PublishedGains"),
    "api": ("Result", "Scenario", "make_scenario", "run", "simulate"),
    "identification": ("IdentificationResult", "IdentificationWarning", "identify"),
    "stage_identification": ("StageIdentification",),
    "tuning": ("Tuning", "tune"),
    "batch": ("monte_carlo", "run_long"),
    "scenario": ("ScenarioFile", "load_scenario"),
    "codegen": ("export_c",),
    "digital": ("DIGITAL_GAINS", "Amplifier", "Creep", "Mode", "Sensor"),
    "sampled": ("Controller", "SampledController", "SampledResult"),
}
_HOME = {name: module for module, names in _EXPORTS.items() for name in names}
_SUBMODULES = ("analysis", "digital", "hand", "instruments", "laws", "letters", "result",
               "sampled", "signals", "solvers")

__all__ = sorted(_HOME) + list(_SUBMODULES)


def __getattr__(name):
    """The public name ``name`` from its module, or the submodule ``name``, imported now."""
    module = _HOME.get(name)
    if module is not None:
        value = getattr(importlib.import_module(f".{module}", __name__), name)
        globals()[name] = value
        return value
    try:
        return importlib.import_module(f".{name}", __name__)
    except ModuleNotFoundError as exc:
        if exc.name != f"{__name__}.{name}":
            raise
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
