"""Control laws as units (``docs/architecture.md``, "Laws").

Each law is one module holding its gain type (a frozen NamedTuple with only
the gains it uses, units in its docstring, field names = TOML keys), its
checks, its parameters of the loop record (``Law.params``) and its kernel unit in
``_kernels`` (the one assembler ``_kernels._closed_loop`` composes plant,
observer and law). :data:`LAWS` is the registry from which
``simulate.CONTROLLERS``, the CLI's ``--controller`` choices and gain flags
and the ``[controller]`` keys of scenario files are generated.
"""

from ._law import Law, gain_key
from .corrected import CORRECTED, CorrectedGains
from .open_loop import OPEN_LOOP, OpenLoopGains
from .published import PUBLISHED, PublishedGains
from .published_as_coded import PUBLISHED_AS_CODED, PublishedAsCodedGains

LAWS = {law.name: law for law in (OPEN_LOOP, PUBLISHED, CORRECTED, PUBLISHED_AS_CODED)}
"""Every continuous-time law by its ``controller`` name."""


def gain_fields():
    """Every gain field of every law, first appearance first, with the laws that have it.

    A field two laws share (``kappa_1``, ``theta``, ``h_sat``) has one
    meaning and one default; ``tests/test_laws.py`` checks so. The one
    exception in meaning: ``published-as-coded`` reads ``kappa_1`` in the
    coded sign of (8), ``(A - kappa_1)`` (same default, 500 1/s).
    """
    out = {}
    for law in LAWS.values():
        for name in law.gains._fields:
            out.setdefault(name, []).append(law.name)
    return {name: tuple(laws) for name, laws in out.items()}


def law(name):
    """The :class:`Law` called ``name``; PiezoloopError listing the names otherwise."""
    from ..params import PiezoloopError
    try:
        return LAWS[name]
    except (KeyError, TypeError):
        raise PiezoloopError(f"controller must be one of {', '.join(LAWS)}, "
                             f"got {name!r}") from None


__all__ = ["LAWS", "Law", "CORRECTED", "PUBLISHED", "PUBLISHED_AS_CODED", "OPEN_LOOP",
           "CorrectedGains", "PublishedGains", "PublishedAsCodedGains", "OpenLoopGains",
           "gain_key", "gain_fields", "law"]
