"""What every law unit declares: :class:`Law`, and the checks its gains share."""

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from ..params import Gains, PiezoloopError, real, to_pack


def gain_key(name):
    """TOML key of a gain field: the name without a trailing ``_`` (``lambda_`` -> ``lambda``)."""
    return name.rstrip("_")


@dataclass(frozen=True)
class Law:
    """A control law as a unit: its gains, their checks, its kernel and its parameters.

    Attributes
    ----------
    name : str
        The ``controller`` name (``simulate``, ``--controller``, ``[controller] kind``).
    law_id : int
        The kernels' ``law`` argument (``_kernels.LAW_*``).
    gains : type
        Frozen NamedTuple of the gains this law uses, and only those; its
        field names (``gain_key``) are the ``[controller]`` TOML keys.
    check : callable
        ``check(gains) -> gains``: fields as floats, ranges checked;
        PiezoloopError naming the gain.
    params : callable
        ``params(gains) -> _kernels.LawParams``: the law's parameters of the
        continuous loop's record (``_kernels.loop_record`` forms the derived
        constants); the ones the law does not use stay 0.
    kernel : callable
        The numba law unit in ``_kernels`` (``corrected_law``, ...), for the
        docs and the tests; the assembler ``_closed_loop`` calls it by ``law_id``.
    summary : str
        One line for help texts.
    """

    name: str
    law_id: int
    gains: type
    check: Callable
    params: Callable
    kernel: Callable
    summary: str

    @property
    def keys(self):
        """``[controller]`` keys of this law's gains (``lambda`` for ``lambda_``)."""
        return {gain_key(n): n for n in self.gains._fields}

    def validate(self, gains=None, **changes):
        """This law's gains from an instance, a mapping of its fields or None (defaults),
        with ``changes`` put in; checked.

        Raises
        ------
        PiezoloopError
            An unknown field (naming it and the law), a bad value (naming the gain).
        """
        if gains is None:
            gains = self.gains()
        if isinstance(gains, Mapping):
            unknown = [k for k in gains if k not in self.gains._fields]
            if unknown:
                raise PiezoloopError(
                    f"gains: {', '.join(map(repr, unknown))} not a gain of the {self.name} law "
                    f"({self.gains.__name__} has {', '.join(self.gains._fields)})")
        elif not isinstance(gains, self.gains):
            raise PiezoloopError(f"gains for the {self.name} law must be {self.gains.__name__}, "
                                 f"Gains or a mapping of fields, got {type(gains).__name__}")
        unknown = [k for k in changes if k not in self.gains._fields]
        if unknown:
            raise PiezoloopError(f"{', '.join(map(repr, unknown))} not a gain of the "
                                 f"{self.name} law ({', '.join(self.gains._fields)})")
        return self.check(to_pack("gains", gains, self.gains)._replace(**changes))

    def from_gains(self, gains, **extra):
        """This law's gains read off a :class:`~piezoloop.params.Gains` bag (the
        fields the law has), with ``extra`` for the fields a bag lacks."""
        vals = {n: getattr(gains, n) for n in self.gains._fields if n in Gains._fields}
        vals.update({k: v for k, v in extra.items() if k in self.gains._fields})
        return self.gains(**vals)

    def to_gains(self, gains, base=Gains()):
        """A :class:`~piezoloop.params.Gains` bag holding ``gains`` (this law's type) over ``base``."""
        return base._replace(**{n: v for n, v in zip(gains._fields, gains)
                                if n in Gains._fields})


def floats(g):
    """Every field of ``g`` as a float (PiezoloopError naming the field)."""
    return {name: real(name, value) for name, value in zip(g._fields, g)}


def positive(vals, *names, why=""):
    for name in names:
        if vals[name] <= 0.0:
            raise PiezoloopError(f"{name.rstrip('_')} must be > 0 (got {vals[name]}){why}")


def nonnegative(vals, *names, why=""):
    for name in names:
        if vals[name] < 0.0:
            raise PiezoloopError(f"{name} must be >= 0 (got {vals[name]}){why}")


def check_theta(vals):
    """The observer's theta > 0 (every law runs the observer (3)-(4))."""
    if vals["theta"] <= 0.0:
        raise PiezoloopError(f"theta must be > 0 (got {vals['theta']}): S of eq. (3) is "
                             "positive definite only for theta > 0")


def check_h_sat(vals):
    if vals["h_sat"] < 0.0:
        raise PiezoloopError(f"h_sat must be >= 0 (got {vals['h_sat']}); 0 disables it")
