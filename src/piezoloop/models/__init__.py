"""Hysteresis models of the plant: one module each, one frozen NamedTuple each.

Every model offers the same small interface (no base class; compose, don't
inherit):

``kind``           its name in :data:`KINDS` and in TOML files
``n_states``       states of the model in the plant block of the state vector
``state_names``    their names (``Result.block("plant")`` columns after ``x``)
``kernel_pack()``  float64 parameters in the kernels' ``PK_*`` layout
``rate(...)``      the NumPy rate law (the kernels' is in ``_kernels.py``)
``branch_slopes``  dv/du of the lumped input v on the rising and falling branch
``boundedness()``  whether the model's state stays bounded for bounded input
``initial_state``  the model's state vector at rest
``check()``        the model's own conditions beyond finiteness: a message or None

and, compiled in its own module and registered there with
``_kernels.register_plant(cls, rate, advance)``, its plant block ``rate`` (the
continuous loop) and, where the sampled-data loop runs it, ``advance`` over a held
voltage, with ``sampled_part`` (the model's part of ``digital.plant_record``). A model
whose recorded states hold no ``h`` gives ``recorded_h(states, u, model)`` for
``Result.h``. Adding a model is its module and one line of :data:`KINDS`.

Field names are the TOML keys. Units: µm, V, s. Equations: ``docs/models.md``.
"""

from .bouc_wen import BoucWen
from .dahl import Dahl
from .generalized_bouc_wen import GeneralizedBoucWen
from .prandtl_ishlinskii import PrandtlIshlinskii, play_exact

KINDS = {"bouc-wen": BoucWen, "generalized-bouc-wen": GeneralizedBoucWen,
         "prandtl-ishlinskii": PrandtlIshlinskii, "dahl": Dahl}
"""Model name (TOML ``model = ...``) -> class."""

KERNEL_KIND = {name: code for code, name in enumerate(KINDS)}
"""Model name -> the kernels' kind code: its position in :data:`KINDS` (the dispatch of
``_kernels.plant_rate`` is generated in that order; ``_kernels.KIND_*`` name the first three)."""


def is_model(obj):
    """Whether ``obj`` is an instance of one of the :data:`KINDS`."""
    return isinstance(obj, tuple(KINDS.values()))


def from_dict(kind, data):
    """A model of ``kind`` from a dict of its fields (TOML keys); unknown keys raise TypeError."""
    try:
        cls = KINDS[kind]
    except KeyError:
        raise ValueError(f"model must be one of {', '.join(KINDS)}, got {kind!r}") from None
    unknown = sorted(set(data) - set(cls._fields))
    if unknown:
        raise TypeError(f"unknown key(s) for {kind}: {', '.join(unknown)}")
    return cls(**data)


__all__ = ["BoucWen", "GeneralizedBoucWen", "PrandtlIshlinskii", "Dahl", "KINDS", "KERNEL_KIND",
           "is_model", "from_dict", "play_exact"]


def validate(model):
    """Check a model's parameters (finite, then the model's own ``check()``); returns it.

    Raises :class:`piezoloop.PiezoloopError` naming the field.
    """
    import math

    from ..params import PiezoloopError, validate_plant

    if type(model) is BoucWen:
        return validate_plant(model)
    if not is_model(model):
        raise PiezoloopError(f"params must be a model of piezoloop.models "
                             f"({', '.join(c.__name__ for c in KINDS.values())}), got {model!r}")
    fields = {}
    for name, value in zip(model._fields, model):
        values = value if isinstance(value, (tuple, list)) else (value,)
        try:
            values = tuple(float(v) for v in values)
        except (TypeError, ValueError):
            raise PiezoloopError(f"{name} must be numbers, got {value!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise PiezoloopError(f"{name} must be finite, got {value!r}")
        fields[name] = values if isinstance(value, (tuple, list)) else values[0]
    model = type(model)(**fields)
    problem = model.check()
    if problem:
        raise PiezoloopError(problem)
    return model


def warn_if_unbounded(model, stacklevel=3):
    """Warn (BoucWenClassWarning) when ``model.boundedness()`` says unbounded."""
    import warnings

    from ..params import BoucWenClassWarning

    cls = model.boundedness()
    if not cls["bounded"]:
        warnings.warn(cls["warning"], BoucWenClassWarning, stacklevel=stacklevel)
    return cls
