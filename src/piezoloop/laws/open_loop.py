"""Open loop: the voltage is a signal, u(t) = u_amplitude sin(2 pi u_frequency t).

No feedback: the law sets u and u_dot from time alone (``_kernels.open_loop_law``
on the fast path, which evaluates the sine in closed form; any other voltage
signal of :mod:`piezoloop.signals` runs on the general path as a signal pack,
``simulate(controller="open-loop", voltage=...)``). The observer (3)-(4)
still runs, so ``theta`` is a gain of this law too.
"""

from typing import NamedTuple

from .. import _kernels as K
from ..signals import Sine
from ._law import Law, check_theta, floats


class OpenLoopGains(NamedTuple):
    """The open loop's voltage sine and the observer's gain.

    Parameters
    ----------
    u_amplitude : float
        Amplitude of the voltage sine, V; the CLI and scenario files default to the
        amplitude whose output peaks at 80 µm.
    u_frequency : float
        Frequency of the voltage sine, Hz.
    theta : float
        Observer parameter of (3)-(4), 1/s.
    """

    u_amplitude: float = 0.0
    u_frequency: float = 0.1
    theta: float = 100.0

    def voltage(self):
        """The voltage as a :class:`~piezoloop.signals.Sine` (V)."""
        return Sine(amplitude=self.u_amplitude, frequency=self.u_frequency)


def check(g):
    """Fields as floats; theta > 0."""
    vals = floats(g)
    check_theta(vals)
    return OpenLoopGains(**vals)


def params(g):
    """The open loop's parameters of the loop record (``_kernels.LawParams``): the voltage
    sine and theta."""
    return K.LawParams(u_amp=g.u_amplitude, u_freq=g.u_frequency, theta=g.theta)


OPEN_LOOP = Law(name="open-loop", law_id=K.LAW_OPEN_LOOP, gains=OpenLoopGains, check=check,
                params=params, kernel=K.open_loop_law,
                summary="a voltage signal, no feedback (the observer still runs)")
