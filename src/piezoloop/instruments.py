"""Instruments: the stage as piezoloop talks to it, simulated or real.

One small protocol, :class:`Instrument`:

``write_voltage(u)``
    Set the voltage at the piezo, V (through the amplifier).
``read_position()``
    The sensor's reading now, µm.
``clock()``
    The instrument's time, s (a simulated instrument's sample clock; a real one's
    monotonic clock).
``play(u, sample_time) -> y``
    A buffered experiment: the voltages ``u`` (V) played at ``sample_time`` (s) by the
    instrument's own clock, the position (µm) recorded at the same instants; ``y[k]``
    is read at ``t_k`` before ``u[k]`` is applied, as the sampled loop reads.
``settings()``
    What the record's header states about the instrument (a flat dict).

Three of them:

* :class:`SimulatedInstrument` (the default, and what every test uses): the sampled
  plant of :mod:`piezoloop.digital` (:class:`~piezoloop.digital.SampledPlant`) with its
  sensor, amplifier, structural modes and creep;
* :class:`PIInstrument`: a PI piezo controller (E-727, E-709, E-712) through PIPython
  (``pip install piezoloop[pi]``): its wave generator plays ``u`` with the servo
  switched off (open loop, for identification), its data recorder records the sensor;
* :class:`DAQmxInstrument`: an NI card through ``nidaqmx`` (``pip install
  piezoloop[daqmx]``): hardware-timed finite buffered analogue output and input on one
  sample clock for ``play``; hardware-timed single point for a closed loop where the card
  supports it.

Neither library is imported until such an instrument is asked for; without it the
request is one :class:`~piezoloop.params.PiezoloopError` naming the extra to install.
What was and was not tried on real hardware: docs/deploy.md. Units: µm, V, s.
"""

import math
import time
from typing import Protocol, runtime_checkable

import numpy as np

from .params import PiezoloopError

EXTRAS = {"pi": ("pipython", "piezoloop[pi]"), "daqmx": ("nidaqmx", "piezoloop[daqmx]")}
"""Instrument kind -> (the library it needs, the extra that installs it)."""


@runtime_checkable
class Instrument(Protocol):
    """What piezoloop needs of a stage: see the module docstring."""

    def write_voltage(self, u): ...

    def read_position(self): ...

    def clock(self): ...

    def play(self, u, sample_time): ...

    def settings(self): ...


def _require(kind):
    """Import the library of instrument ``kind``; PiezoloopError naming the extra if absent."""
    import importlib

    module, extra = EXTRAS[kind]
    try:
        return importlib.import_module(module)
    except ImportError:
        raise PiezoloopError(f"the {kind} instrument needs the {module} package: "
                             f"pip install '{extra}'") from None


def _voltages(u):
    u = np.asarray(u, dtype=float)
    if u.ndim != 1 or u.size < 2:
        raise PiezoloopError(f"play needs a 1-D array of at least 2 voltages, got shape "
                             f"{u.shape}")
    if not np.all(np.isfinite(u)):
        raise PiezoloopError("play: the voltages must be finite numbers")
    return u


def _positive(name, value):
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise PiezoloopError(f"{name} must be a positive number, got {value!r}")
    return value


# ======================================================================================
# simulated
# ======================================================================================

class SimulatedInstrument:
    """The stage simulated by the sampled plant, with sensor, amplifier, modes and creep.

    Parameters
    ----------
    params : PlantParams or PrandtlIshlinskii, optional
        The true plant (default Table I set 1).
    sample_time : float
        Its sample clock, s: each :meth:`write_voltage` holds the voltage for one sample.
    sensor, amplifier : Sensor, Amplifier, optional
        Default: those of ``digital.REALISTIC`` (16-bit converters, 10 nm RMS noise,
        ±150 V, 10 V/ms).
    modes, creep : sequences, optional
        Default: ``digital.REALISTIC``'s (1 and 3 kHz, creep (0.03, 10 s)).
    delay_samples : int
        Samples between a write and the voltage reaching the piezo (default 0: a
        hardware-timed output is applied on its clock edge).
    initial : InitialConditions, optional
        The stage's state at t = 0 (``x``, ``h``, ``u``); default at rest (all 0), as
        a stage is before an experiment (the paper's ``InitialConditions()`` start at
        ``x = 3``, ``h = -2``).
    n_samples : int
        Length of the sensor noise sequence (its seed is the sensor's).

    Notes
    -----
    ``read_position`` is :meth:`SampledPlant.measure`, ``write_voltage`` is
    :meth:`SampledPlant.apply` (the stage advances one sample): a loop of
    ``write_voltage(ctrl.step(read_position()))`` is ``simulate``'s sampled loop, bit for
    bit. :meth:`play` at another ``sample_time`` than the instrument's is refused.

    The amplifier holds each level over a sample (a staircase, with steps of at most
    ``slew Ts`` and its DAC's codes): after :meth:`play`, :attr:`applied_voltage` holds
    the levels it applied, which :func:`record` writes as the record's ``u`` (the
    commanded voltages as ``u_command``). A slew-limited amplifier does not follow a
    fast command (the default 10 V/ms against a 2 V chirp at 4.5 kHz, which needs
    57 V/ms, or a 1 ms step of 80 V): a record of the commanded voltage then misstates
    the input, and the stage fit took the difference for the stage (tau 1.92 ms for
    1.0, a mode at 1615 Hz for 3000; docs/identification.md, "The instrument's record").
    """

    kind = "simulated"

    def __init__(self, params=None, sample_time=1e-4, *, sensor=None, amplifier=None,
                 modes=None, creep=None, delay_samples=0, initial=None,
                 n_samples=1_000_000):
        from . import digital
        from .params import InitialConditions, plant_from_set

        R = digital.REALISTIC
        self.params = params if params is not None else plant_from_set(1)
        self.sample_time = _positive("sample_time", sample_time)
        self.sensor = R["sensor"] if sensor is None else sensor
        self.amplifier = R["amplifier"] if amplifier is None else amplifier
        self.modes = tuple(R["modes"] if modes is None else modes)
        self.creep = tuple(R["creep"] if creep is None else creep)
        self.delay_samples = int(delay_samples)
        self.initial = initial if initial is not None else InitialConditions(x=0.0, h=0.0)
        self._n = int(n_samples)
        self.applied_voltage = None
        self._make()

    def _make(self):
        from .digital import SampledPlant

        self.plant = SampledPlant(self.params, self.sample_time, self.delay_samples,
                                  amplifier=self.amplifier, sensor=self.sensor,
                                  modes=self.modes, creep=self.creep, initial=self.initial,
                                  n_samples=self._n)

    def reset(self):
        """Back to rest at t = 0, the same noise sequence."""
        self._make()

    def write_voltage(self, u):
        """Command ``u`` (V); the stage advances one sample. Returns the level applied."""
        if self.plant.k >= self._n:
            raise PiezoloopError(f"the simulated instrument ran out of its {self._n} samples "
                                 f"of sensor noise; make it with a larger n_samples")
        return self.plant.apply(float(u))

    def read_position(self):
        """The ADC reading now, µm."""
        return float(self.plant.measure())

    def clock(self):
        """Simulated time, s (samples applied x sample_time)."""
        return self.plant.k * self.sample_time

    @property
    def position(self):
        """The true position now, µm (what no real instrument tells)."""
        return float(self.plant.position)

    def play(self, u, sample_time):
        """Play ``u`` (V) from rest; returns the ADC readings (µm) at the same instants."""
        u = _voltages(u)
        if abs(float(sample_time) - self.sample_time) > 1e-12 * self.sample_time:
            raise PiezoloopError(f"this simulated instrument samples at {self.sample_time:g} s,"
                                 f" not {sample_time:g} s: make it with that sample_time")
        self._n = max(self._n, u.size + 1)
        self.reset()
        y = np.empty(u.size)
        applied = np.empty(u.size)
        for k in range(u.size):
            y[k] = self.plant.measure()
            applied[k] = self.plant.apply(u[k])
        self.applied_voltage = applied
        return y

    def settings(self):
        s = {"instrument": "simulated", "sample_time_s": self.sample_time,
             "plant": repr(self.params), "delay_samples": self.delay_samples,
             "sensor": repr(self.sensor), "amplifier": repr(self.amplifier),
             "modes": repr(self.modes), "creep": repr(self.creep),
             "initial": repr(self.initial), "hold": "zoh"}
        return s


# ======================================================================================
# PI controllers through PIPython
# ======================================================================================

PI_SERVO_CYCLE_PARAM = 0x0E000200
"""Parameter ID of the servo update time (s) on the E-7xx controllers (``qSPA``)."""
PI_RECORD_POSITION = 2
"""Data recorder option: the current position of an axis (E-727 manual; ``qHDR`` lists
the options of other controllers)."""
PI_RECORD_VOLTAGE = 7
"""Data recorder option: the voltage of an output channel (E-727 manual, as above)."""
PI_WAVE_BUNCH = 50
"""Wave points per ``WAV_PNT`` command (PIPython's ``writewavepoints`` sends bunches too)."""


class PIInstrument:
    """A PI piezo controller (E-727, E-709, E-712) through PIPython.

    Parameters
    ----------
    connection : str
        The controller's USB serial number, or its IP address (TCP/IP).
    axis : str
        The axis whose sensor is recorded (``'1'`` on a single-axis E-709).
    channel : int
        The piezo output channel the wave generator drives (open loop).
    wavegen, wavetable : int
        The wave generator and its table.
    servo_cycle_s : float, optional
        The controller's servo update time, s; default: read with ``qSPA``.
    devname : str
        PIPython's device name (chooses the GCS library), e.g. ``'E-727'``.
    device : object, optional
        An already connected ``pipython.GCSDevice`` (then ``connection`` only labels it).

    Notes
    -----
    :meth:`play`: the servo of ``axis`` is switched off (``SVO``: open-loop
    identification), ``u`` is written to the wave table (``WCL``, ``WAV_PNT``), the
    table is connected to the generator (``WSL``) for one cycle (``WGC``) at a table
    rate of ``sample_time / servo_cycle`` servo cycles (``WTR``, no interpolation: a
    staircase), the data recorder records the axis's position and the channel's
    voltage at the same rate (``RTR``, ``DRC``), ``WGO`` starts both, ``qWGO`` is
    polled until the generator stops, and ``qDRR`` / ``bufdata`` read the record. The
    recorded voltage is in :attr:`last_voltage`. ``write_voltage`` is ``SVA`` and
    ``read_position`` ``qPOS``: a round trip over USB or TCP each, milliseconds, so
    a closed loop through them runs at most at a few hundred hertz; a 10 kHz loop
    belongs in the exported C on a real-time target (docs/deploy.md).
    """

    kind = "pi"

    def __init__(self, connection, *, axis="1", channel=1, wavegen=1, wavetable=1,
                 servo_cycle_s=None, devname="", device=None):
        self.connection = str(connection)
        self.axis = str(axis)
        self.channel = int(channel)
        self.wavegen = int(wavegen)
        self.wavetable = int(wavetable)
        if device is None:
            pipython = _require("pi")
            device = pipython.GCSDevice(devname)
            if _looks_like_ip(self.connection):
                device.ConnectTCPIP(ipaddress=self.connection)
            else:
                device.ConnectUSB(serialnum=self.connection)
        self.device = device
        self.idn = str(device.qIDN()).strip()
        if servo_cycle_s is None:
            values = device.qSPA(self.axis, PI_SERVO_CYCLE_PARAM)
            servo_cycle_s = values[self.axis][PI_SERVO_CYCLE_PARAM]
        self.servo_cycle_s = _positive("servo_cycle_s", servo_cycle_s)
        self.last_voltage = None
        self._t0 = time.monotonic()

    def write_voltage(self, u):
        """Open-loop voltage of the axis (``SVA``), V; the servo must be off."""
        self.device.SVA(self.axis, float(u))

    def read_position(self):
        """The axis's sensor position (``qPOS``), µm."""
        return float(self.device.qPOS(self.axis)[self.axis])

    def clock(self):
        """Host time since the connection, s (the controller has no readable clock)."""
        return time.monotonic() - self._t0

    def _table_rate(self, sample_time):
        rate = round(sample_time / self.servo_cycle_s)
        if rate < 1 or abs(rate * self.servo_cycle_s - sample_time) > 1e-9 + 1e-6 * sample_time:
            raise PiezoloopError(f"sample_time {sample_time:g} s is not a whole number of the "
                                 f"controller's servo cycles ({self.servo_cycle_s:g} s); use "
                                 f"a multiple, e.g. {max(rate, 1) * self.servo_cycle_s:g} s")
        return rate

    def play(self, u, sample_time, *, timeout_s=None, poll_s=0.05):
        """Play ``u`` (V) through the wave generator, servo off; returns positions (µm)."""
        u = _voltages(u)
        sample_time = _positive("sample_time", sample_time)
        rate = self._table_rate(sample_time)
        dev, g, table = self.device, self.wavegen, self.wavetable
        dev.SVO(self.axis, False)                      # open loop for identification
        dev.WCL(table)
        for first in range(0, u.size, PI_WAVE_BUNCH):
            chunk = [float(v) for v in u[first:first + PI_WAVE_BUNCH]]
            dev.WAV_PNT(table, first + 1, len(chunk), "X" if first == 0 else "&", chunk)
        dev.WSL(g, table)
        dev.WGC(g, 1)
        dev.WTR(g, rate, 0)                            # no interpolation: the staircase
        dev.RTR(rate)
        dev.DRC([1, 2], [self.axis, str(self.channel)], [PI_RECORD_POSITION,
                                                          PI_RECORD_VOLTAGE])
        dev.WGO(g, 1)                                  # start; the recorder starts with it
        limit = time.monotonic() + (timeout_s if timeout_s is not None
                                    else 2.0 * u.size * sample_time + 10.0)
        try:
            while dev.qWGO(g)[g] != 0:
                if time.monotonic() > limit:
                    raise PiezoloopError(f"the wave generator of {self.idn or 'the controller'}"
                                         f" did not stop within {limit:.0f} s")
                time.sleep(poll_s)
        finally:
            dev.WGO(g, 0)
        dev.qDRR([1, 2], 1, u.size)
        while dev.bufstate is not True:
            if time.monotonic() > limit:
                raise PiezoloopError("the data recorder's read did not finish in time")
            time.sleep(poll_s)
        data = dev.bufdata
        y = np.asarray(data[0], dtype=float)
        if y.size != u.size:
            raise PiezoloopError(f"the data recorder returned {y.size} samples for "
                                 f"{u.size} played")
        self.last_voltage = np.asarray(data[1], dtype=float)
        return y

    def settings(self):
        return {"instrument": "pi", "connection": self.connection, "idn": self.idn,
                "axis": self.axis, "channel": self.channel, "wavegen": self.wavegen,
                "wavetable": self.wavetable, "servo_cycle_s": self.servo_cycle_s,
                "servo": "off (open loop)", "record_options":
                f"{PI_RECORD_POSITION} (position), {PI_RECORD_VOLTAGE} (voltage)"}

    def close(self):
        self.device.CloseConnection()


def _looks_like_ip(text):
    parts = text.split(".")
    return len(parts) == 4 and all(p.isdigit() and int(p) < 256 for p in parts)


# ======================================================================================
# NI cards through nidaqmx
# ======================================================================================

class DAQmxInstrument:
    """An NI card through ``nidaqmx``: one analogue output to the amplifier, one analogue
    input from the sensor electronics.

    Parameters
    ----------
    ao, ai : str
        Physical channels, e.g. ``"Dev1/ao0"``, ``"Dev1/ai0"``.
    amplifier_gain : float
        Volts at the piezo per volt of the card's output (e.g. 15 for a x15 amplifier).
    sensor_um_per_V : float
        The sensor electronics' scale, µm per volt of the card's input.
    sensor_offset_um : float
        Position (µm) at 0 V of the input.
    ao_range_V, ai_range_V : (float, float)
        The channels' ranges at the card, V.

    Notes
    -----
    :meth:`play` is hardware-timed and finite: an output task and an input task on
    ``sample_time`` (``cfg_samp_clk_timing``, ``AcquisitionType.FINITE``), the output
    started by the input's start trigger (``cfg_dig_edge_start_trig`` on
    ``/DevN/ai/StartTrigger``), so ``y[k]`` and ``u[k]`` share clock edges. Voltages
    beyond what ``ao_range_V`` gives through the amplifier are refused before anything
    is written. :meth:`start_single_point` switches both tasks to hardware-timed single
    point (``HW_TIMED_SINGLE_POINT``) for a closed loop: each ``read_position`` then
    waits for the card's next sample clock; a card without that mode raises its own
    DAQmx error, reported as a PiezoloopError. Without it, ``write_voltage`` and
    ``read_position`` are software-timed (on demand).
    """

    kind = "daqmx"

    def __init__(self, ao="Dev1/ao0", ai="Dev1/ai0", *, amplifier_gain=1.0,
                 sensor_um_per_V=1.0, sensor_offset_um=0.0, ao_range_V=(-10.0, 10.0),
                 ai_range_V=(-10.0, 10.0)):
        self.nidaqmx = _require("daqmx")
        self.ao, self.ai = str(ao), str(ai)
        self.amplifier_gain = _positive("amplifier_gain", amplifier_gain)
        self.sensor_um_per_V = float(sensor_um_per_V)
        if not (math.isfinite(self.sensor_um_per_V) and self.sensor_um_per_V != 0.0):
            raise PiezoloopError(f"sensor_um_per_V must be a non-zero number, "
                                 f"got {sensor_um_per_V!r}")
        self.sensor_offset_um = float(sensor_offset_um)
        self.ao_range_V = tuple(float(v) for v in ao_range_V)
        self.ai_range_V = tuple(float(v) for v in ai_range_V)
        self._ao_task = self._ai_task = None
        self._single_point = None
        self._t0 = time.monotonic()

    @property
    def device_name(self):
        """``Dev1`` of ``Dev1/ai0``."""
        return self.ai.split("/")[0]

    def _tasks(self):
        Task = self.nidaqmx.Task
        ao, ai = Task(), Task()
        ao.ao_channels.add_ao_voltage_chan(self.ao, min_val=self.ao_range_V[0],
                                           max_val=self.ao_range_V[1])
        ai.ai_channels.add_ai_voltage_chan(self.ai, min_val=self.ai_range_V[0],
                                           max_val=self.ai_range_V[1])
        return ao, ai

    def _on_demand(self):
        if self._ao_task is None:
            self._ao_task, self._ai_task = self._tasks()
        return self._ao_task, self._ai_task

    def _card_volts(self, u):
        v = np.asarray(u, dtype=float) / self.amplifier_gain
        lo, hi = self.ao_range_V
        if np.any(v < lo) or np.any(v > hi):
            raise PiezoloopError(f"voltages up to {np.max(np.abs(u)):g} V need "
                                 f"{np.max(np.abs(v)):g} V at {self.ao}, beyond its range "
                                 f"{lo:g} to {hi:g} V at amplifier_gain {self.amplifier_gain:g}")
        return v

    def _um(self, volts):
        return self.sensor_offset_um + self.sensor_um_per_V * np.asarray(volts, dtype=float)

    def start_single_point(self, sample_time):
        """Hardware-timed single point at ``sample_time`` for a closed loop (see Notes)."""
        from nidaqmx.constants import AcquisitionType

        sample_time = _positive("sample_time", sample_time)
        ao, ai = self._on_demand()
        rate = 1.0 / sample_time
        try:
            ai.timing.cfg_samp_clk_timing(rate,
                                          sample_mode=AcquisitionType.HW_TIMED_SINGLE_POINT,
                                          samps_per_chan=1)
            ao.timing.cfg_samp_clk_timing(rate, source=f"/{self.device_name}/ai/SampleClock",
                                          sample_mode=AcquisitionType.HW_TIMED_SINGLE_POINT,
                                          samps_per_chan=1)
            ao.start()
            ai.start()
        except self.nidaqmx.errors.DaqError as exc:
            raise PiezoloopError(f"{self.device_name} refused hardware-timed single point "
                                 f"at {rate:g} Hz: {exc}") from None
        self._single_point = sample_time

    def write_voltage(self, u):
        """The voltage at the piezo, V (``u / amplifier_gain`` at the card's output)."""
        ao, _ = self._on_demand()
        ao.write(float(self._card_volts(float(u))))

    def read_position(self):
        """The sensor's position, µm (in single-point mode: at the next sample clock)."""
        _, ai = self._on_demand()
        return float(self._um(ai.read()))

    def clock(self):
        """Host time since the instrument was made, s."""
        return time.monotonic() - self._t0

    def play(self, u, sample_time, *, timeout_s=None):
        """Play ``u`` (V at the piezo) hardware-timed and finite; returns positions (µm)."""
        from nidaqmx.constants import AcquisitionType

        u = _voltages(u)
        sample_time = _positive("sample_time", sample_time)
        volts = self._card_volts(u)
        n, rate = u.size, 1.0 / sample_time
        timeout = timeout_s if timeout_s is not None else 2.0 * n * sample_time + 10.0
        ao, ai = self._tasks()
        try:
            ai.timing.cfg_samp_clk_timing(rate, sample_mode=AcquisitionType.FINITE,
                                          samps_per_chan=n)
            ao.timing.cfg_samp_clk_timing(rate, sample_mode=AcquisitionType.FINITE,
                                          samps_per_chan=n)
            ao.triggers.start_trigger.cfg_dig_edge_start_trig(
                f"/{self.device_name}/ai/StartTrigger")
            ao.write(volts.tolist(), auto_start=False)
            ao.start()                                  # armed: waits for the trigger
            ai.start()
            data = ai.read(number_of_samples_per_channel=n, timeout=timeout)
            ao.wait_until_done(timeout=timeout)
        except self.nidaqmx.errors.DaqError as exc:
            raise PiezoloopError(f"{self.device_name}: {exc}") from None
        finally:
            ao.close()
            ai.close()
        y = self._um(data)
        if y.size != n:
            raise PiezoloopError(f"{self.ai} returned {y.size} samples for {n} played")
        return y

    def settings(self):
        return {"instrument": "daqmx", "ao": self.ao, "ai": self.ai,
                "amplifier_gain": self.amplifier_gain, "sensor_um_per_V": self.sensor_um_per_V,
                "sensor_offset_um": self.sensor_offset_um, "ao_range_V": repr(self.ao_range_V),
                "ai_range_V": repr(self.ai_range_V), "timing": "hardware, finite, one clock"}

    def close(self):
        for task in (self._ao_task, self._ai_task):
            if task is not None:
                task.close()
        self._ao_task = self._ai_task = None


# ======================================================================================
# from a command-line spec
# ======================================================================================

def from_spec(spec, sample_time, **options):
    """The instrument of ``--instrument SPEC``: ``simulated``, ``pi:SERIAL`` (or
    ``pi:IP``), ``daqmx:Dev1/ao0,Dev1/ai0``; ``options`` go to its constructor.

    Raises
    ------
    PiezoloopError
        A malformed spec, an unknown option, or a missing library (naming its extra).
    """
    import inspect

    kind, _, rest = str(spec).partition(":")
    kind = kind.strip().lower()
    if kind == "simulated":
        if rest:
            raise PiezoloopError(f"--instrument simulated takes nothing after it, got {spec!r}")
        cls, args = SimulatedInstrument, ()
        options = {"sample_time": sample_time, **options}
    elif kind == "pi":
        if not rest.strip():
            raise PiezoloopError("--instrument pi:SERIAL needs the controller's USB serial "
                                 "number or IP address, e.g. pi:0119012345")
        cls, args = PIInstrument, (rest.strip(),)
    elif kind == "daqmx":
        chans = [c.strip() for c in rest.split(",")]
        if len(chans) != 2 or not all(chans):
            raise PiezoloopError("--instrument daqmx:AO,AI needs an output and an input "
                                 "channel, e.g. daqmx:Dev1/ao0,Dev1/ai0")
        cls, args = DAQmxInstrument, tuple(chans)
    else:
        raise PiezoloopError(f"--instrument: unknown instrument {spec!r}; use simulated, "
                             "pi:SERIAL or daqmx:Dev1/ao0,Dev1/ai0")
    known = set(inspect.signature(cls.__init__).parameters) - {"self", "device"}
    unknown = sorted(set(options) - known)
    if unknown:
        raise PiezoloopError(f"--instrument-option: {', '.join(unknown)} unknown for the "
                             f"{kind} instrument; known: {', '.join(sorted(known))}")
    if kind in EXTRAS:
        _require(kind)
    return cls(*args, **options)


def record(instrument, u, sample_time, t=None):
    """Play ``u`` on ``instrument``; returns the columns ``t``, ``u``, ``y`` of a record
    ``identify`` reads, and the settings for its header. ``t`` (s): the samples' times
    (default ``k * sample_time``).

    An instrument that knows the voltage it applied (``applied_voltage`` after ``play``:
    :class:`SimulatedInstrument`, whose amplifier quantises and slew-limits) gives it as
    ``u``, and the commanded voltage as ``u_command``: the fit needs what reached the
    piezo. A settings entry ``hold`` (``"zoh"``: each level held over its sample) tells
    ``piezoloop identify`` how ``u`` moved between samples (:func:`record_hold`)."""
    y = instrument.play(u, sample_time)
    u = np.asarray(u, dtype=float)
    if t is None:
        t = np.arange(u.size) * sample_time
    applied = getattr(instrument, "applied_voltage", None)
    if applied is not None and np.shape(applied) == u.shape:
        return ({"t": t, "u": np.asarray(applied, dtype=float), "u_command": u, "y": y},
                instrument.settings())
    return {"t": t, "u": u, "y": y}, instrument.settings()


def record_hold(path):
    """The ``hold`` a record's header states (``"zoh"``, ``"linear"``), or None.

    Reads the ``# hold = ...`` line of a ``.csv`` written by :func:`save_record` (the
    header's comment lines only) or the ``settings`` entry of an ``.npz``.
    """
    import json
    from pathlib import Path

    path = Path(path)
    try:
        if path.suffix.lower() == ".npz":
            with np.load(path, allow_pickle=False) as data:
                if "settings" not in data.files:
                    return None
                value = json.loads(str(data["settings"])).get("hold")
        else:
            value = None
            with open(path, encoding="utf-8", errors="replace") as fh:
                for line in fh:
                    if not line.startswith("#"):
                        break
                    key, sep, rest = line[1:].partition("=")
                    if sep and key.strip() == "hold":
                        value = rest.strip()
    except (OSError, ValueError):
        return None
    return value if value in ("linear", "zoh") else None


def save_record(columns, settings, path, *, overwrite=False):
    """Write a record: ``.csv`` with ``# key = value`` header lines (``identify`` skips
    ``#`` comments), or ``.npz`` with a ``settings`` entry (JSON)."""
    import json
    from pathlib import Path

    from ._files import write_atomic

    path = Path(path)
    names = list(columns)
    if path.suffix.lower() == ".npz":
        arrays = {k: np.asarray(v, dtype=float) for k, v in columns.items()}
        arrays["settings"] = np.array(json.dumps(settings))

        def write(fh):
            np.savez(fh, **arrays)
    elif path.suffix.lower() == ".csv":
        data = np.column_stack([np.asarray(columns[k], dtype=float) for k in names])
        head = "".join(f"# {k} = {str(v).replace(chr(10), ' ')}\n" for k, v in settings.items())

        def write(fh):
            fh.write(head.encode("utf-8"))
            np.savetxt(fh, data, delimiter=",", header=",".join(names), comments="",
                       fmt="%.17g")
    else:
        raise PiezoloopError(f"{path}: unsupported file type {path.suffix}; use .csv or .npz")
    write_atomic(path, write, overwrite=overwrite)
