"""piezoloop.instruments: the simulated instrument, and the PI and NI adapters against their
libraries' own interfaces.

The adapters are tested against ``pipython`` and ``nidaqmx`` mocked at *their* boundary:
``mock.create_autospec`` of PIPython's ``GCS2Device`` (what ``GCSDevice`` becomes once
connected) and of nidaqmx's ``Task``, channel collections, ``Timing`` and ``StartTrigger``,
so a call whose signature those libraries do not have fails here. No test talks to
hardware (docs/deploy.md says what was and was not tried on it).
"""

import math
import subprocess
import sys
from unittest import mock

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import digital, instruments
from piezoloop.instruments import DAQmxInstrument, PIInstrument, SimulatedInstrument

from cli_helpers import assert_one_error_line, call

R = digital.REALISTIC


# --- the protocol and the simulated instrument ---------------------------------------------

def test_every_instrument_follows_the_protocol():
    for cls in (SimulatedInstrument, PIInstrument, DAQmxInstrument):
        for name in ("write_voltage", "read_position", "clock", "play", "settings"):
            assert callable(getattr(cls, name)), (cls, name)
    assert isinstance(SimulatedInstrument(n_samples=10), instruments.Instrument)


def test_a_loop_on_the_simulated_instrument_is_the_sampled_simulation():
    """write_voltage(ctrl.step(read_position())) at 10 kHz: simulate's commands, bit for bit."""
    n = 20001
    res = pl.simulate(controller="corrected", t_end=(n - 1) * R["sample_time"], **R)
    inst = SimulatedInstrument(pl.TABLE_I[1], R["sample_time"], delay_samples=1,
                               initial=pl.InitialConditions(), n_samples=n)
    ctrl = pl.Controller("corrected", model=pl.TABLE_I[1], sample_time=R["sample_time"],
                         amplifier=R["amplifier"], delay_samples=1)
    u = np.empty(n)
    for k in range(n):
        assert inst.clock() == pytest.approx(k * R["sample_time"], rel=1e-12, abs=1e-15)
        u[k] = ctrl.step(inst.read_position())
        inst.write_voltage(u[k])
    np.testing.assert_array_equal(u, res.u_cmd)


def test_simulated_play_of_a_voltage_step_settles_on_the_exact_bouc_wen_value():
    """From rest, a step to U: h = (A_bw / k)(1 - exp(-k U)), k = B_bw + G_bw, exactly
    (1a) along a monotone move; then x -> d_p U - h (1b), the modes having unit DC gain."""
    p = pl.TABLE_I[1]
    inst = SimulatedInstrument(p, 1e-4, sensor=digital.Sensor(), amplifier=digital.Amplifier(),
                               modes=R["modes"], creep=())
    U = 60.0
    y = inst.play(np.full(2000, U), 1e-4)        # 0.2 s = 200 tau
    k = p.B_bw + p.G_bw
    h = p.A_bw / k * -math.expm1(-k * U)
    assert y[0] == 0.0                            # at rest before the first sample
    assert y[-1] == pytest.approx(p.d_p * U - h, rel=1e-9)


def test_simulated_play_is_deterministic_and_reads_before_it_applies():
    inst = SimulatedInstrument(n_samples=10)
    u = np.linspace(0.0, 30.0, 500)
    y1 = inst.play(u, 1e-4)
    y2 = inst.play(u, 1e-4)
    np.testing.assert_array_equal(y1, y2)
    assert y1.shape == u.shape
    with pytest.raises(pl.PiezoloopError, match="samples at"):
        inst.play(u, 2e-4)
    with pytest.raises(pl.PiezoloopError, match="finite"):
        inst.play([0.0, math.nan], 1e-4)


# --- the libraries stay out of piezoloop ---------------------------------------------------

def test_importing_piezoloop_and_its_instruments_imports_neither_library():
    code = ("import sys, piezoloop, piezoloop.instruments, piezoloop.cli\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('pipython', 'nidaqmx')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("spec, module, extra", [("pi:0119000001", "pipython", "piezoloop[pi]"),
                                                 ("daqmx:Dev1/ao0,Dev1/ai0", "nidaqmx",
                                                  "piezoloop[daqmx]")])
def test_a_missing_library_is_one_error_line_naming_the_extra(tmp_path, capsys, monkeypatch,
                                                              spec, module, extra):
    monkeypatch.setitem(sys.modules, module, None)     # import raises ImportError
    out = tmp_path / "exp.csv"
    line = assert_one_error_line(*call(capsys, "excite", "--instrument", spec, "--out", out))
    assert extra in line and module in line
    assert not out.exists()


# --- PI: PIPython's GCS2Device, autospecced ----------------------------------------------------

SERVO_CYCLE = 2e-5      # the E-727's 50 kHz servo loop


def _gcs_device(n_recorded=None, recorded=None):
    from pipython.pidevice.gcs2.gcs2device import GCS2Device

    dev = mock.create_autospec(GCS2Device, instance=True)
    dev.qIDN.return_value = "(c)2024 Physik Instrumente (PI), E-727, 0119000001, 1.0\n"
    dev.qSPA.return_value = {"1": {instruments.PI_SERVO_CYCLE_PARAM: SERVO_CYCLE}}
    dev.qWGO.side_effect = [{1: 1}, {1: 1}, {1: 0}]
    dev.bufstate = True
    dev.bufdata = recorded
    dev.qPOS.return_value = {"1": 12.5}
    return dev


@pytest.fixture
def pi_device(monkeypatch):
    """pipython.GCSDevice replaced by a factory of autospecced GCS2Devices."""
    import pipython

    made = []

    def factory(devname=""):
        dev = _gcs_device()
        made.append((devname, dev))
        return dev
    monkeypatch.setattr(pipython, "GCSDevice", factory)
    return made


def test_pi_connects_over_usb_or_tcp_and_reads_the_servo_cycle(pi_device):
    inst = PIInstrument("0119000001", devname="E-727")
    devname, dev = pi_device[-1]
    assert devname == "E-727"
    dev.ConnectUSB.assert_called_once_with(serialnum="0119000001")
    dev.qSPA.assert_called_once_with("1", instruments.PI_SERVO_CYCLE_PARAM)
    assert inst.servo_cycle_s == SERVO_CYCLE
    PIInstrument("192.168.0.12")
    pi_device[-1][1].ConnectTCPIP.assert_called_once_with(ipaddress="192.168.0.12")


def test_pi_play_programs_the_wave_generator_and_reads_the_recorder(pi_device):
    inst = PIInstrument("0119000001")
    dev = pi_device[-1][1]
    u = np.round(np.linspace(-10.0, 90.0, 173), 6)
    y_rec, u_rec = list(u * 0.7), list(u)
    dev.bufdata = [y_rec, u_rec]
    y = inst.play(u, 1e-4, poll_s=0.0)
    np.testing.assert_array_equal(y, y_rec)
    np.testing.assert_array_equal(inst.last_voltage, u_rec)
    dev.SVO.assert_called_once_with("1", False)          # open loop
    dev.WCL.assert_called_once_with(1)
    # the wave table, put back together from the WAV_PNT calls, is u
    table = np.full(u.size, np.nan)
    for i, c in enumerate(dev.WAV_PNT.call_args_list):
        t, first, n, append, points = c.args
        assert t == 1 and append == ("X" if i == 0 else "&") and n == len(points)
        table[first - 1:first - 1 + n] = points
    np.testing.assert_array_equal(table, u)
    rate = round(1e-4 / SERVO_CYCLE)
    dev.WTR.assert_called_once_with(1, rate, 0)
    dev.RTR.assert_called_once_with(rate)
    dev.WSL.assert_called_once_with(1, 1)
    dev.WGC.assert_called_once_with(1, 1)
    dev.DRC.assert_called_once_with([1, 2], ["1", "1"], [instruments.PI_RECORD_POSITION,
                                                         instruments.PI_RECORD_VOLTAGE])
    assert dev.WGO.call_args_list == [mock.call(1, 1), mock.call(1, 0)]
    dev.qDRR.assert_called_once_with([1, 2], 1, u.size)
    assert inst.settings()["servo"].startswith("off")


def test_pi_refuses_a_sample_time_off_the_servo_cycle_and_a_short_record(pi_device):
    inst = PIInstrument("0119000001")
    dev = pi_device[-1][1]
    with pytest.raises(pl.PiezoloopError, match="servo cycles"):
        inst.play(np.zeros(10), 1.5e-5)
    dev.WCL.assert_not_called()
    dev.bufdata = [[0.0] * 5, [0.0] * 5]
    with pytest.raises(pl.PiezoloopError, match="5 samples for 10"):
        inst.play(np.zeros(10), 1e-4, poll_s=0.0)


def test_pi_stops_the_generator_when_it_does_not_finish(pi_device):
    inst = PIInstrument("0119000001")
    dev = pi_device[-1][1]
    dev.qWGO.side_effect = None
    dev.qWGO.return_value = {1: 1}
    with pytest.raises(pl.PiezoloopError, match="did not stop"):
        inst.play(np.zeros(10), 1e-4, timeout_s=0.0, poll_s=0.0)
    assert dev.WGO.call_args_list[-1] == mock.call(1, 0)


def test_pi_single_values_go_through_sva_and_qpos(pi_device):
    inst = PIInstrument("0119000001", axis="1")
    dev = pi_device[-1][1]
    inst.write_voltage(12.0)
    dev.SVA.assert_called_once_with("1", 12.0)
    assert inst.read_position() == 12.5


# --- NI: nidaqmx's Task and its parts, autospecced ----------------------------------------------

def _task(read=None):
    from nidaqmx.task import Task, Timing
    from nidaqmx.task.collections import AIChannelCollection, AOChannelCollection
    from nidaqmx.task.triggering import StartTrigger, Triggers

    task = mock.create_autospec(Task, instance=True)
    task.ao_channels = mock.create_autospec(AOChannelCollection, instance=True)
    task.ai_channels = mock.create_autospec(AIChannelCollection, instance=True)
    task.timing = mock.create_autospec(Timing, instance=True)
    task.triggers = mock.create_autospec(Triggers, instance=True)
    task.triggers.start_trigger = mock.create_autospec(StartTrigger, instance=True)
    task.read.return_value = read
    return task


@pytest.fixture
def daq_tasks(monkeypatch):
    """nidaqmx.Task replaced by a factory of autospecced tasks; the list of those made."""
    import nidaqmx

    made = []

    def factory(new_task_name="", **kw):
        t = _task(read=getattr(made, "read", None))
        made.append(t)
        return t
    made = _Made()
    monkeypatch.setattr(nidaqmx, "Task", factory)
    return made


class _Made(list):
    """The tasks made; ``read`` is what their ``read()`` returns."""

    read = None


def test_daqmx_play_is_finite_hardware_timed_on_one_clock(daq_tasks):
    from nidaqmx.constants import AcquisitionType

    inst = DAQmxInstrument("Dev2/ao1", "Dev2/ai3", amplifier_gain=15.0, sensor_um_per_V=10.0,
                           sensor_offset_um=-2.0)
    u = np.linspace(0.0, 120.0, 64)
    sensor_volts = list(np.linspace(0.1, 5.0, 64))
    daq_tasks.read = sensor_volts
    y = inst.play(u, 1e-4)
    ao, ai = daq_tasks[-2:]
    ao.ao_channels.add_ao_voltage_chan.assert_called_once_with("Dev2/ao1", min_val=-10.0,
                                                               max_val=10.0)
    ai.ai_channels.add_ai_voltage_chan.assert_called_once_with("Dev2/ai3", min_val=-10.0,
                                                               max_val=10.0)
    for task in (ao, ai):
        task.timing.cfg_samp_clk_timing.assert_called_once_with(
            pytest.approx(1e4), sample_mode=AcquisitionType.FINITE, samps_per_chan=64)
        task.close.assert_called_once_with()
    ao.triggers.start_trigger.cfg_dig_edge_start_trig.assert_called_once_with(
        "/Dev2/ai/StartTrigger")
    (written,), kw = ao.write.call_args
    assert kw == {"auto_start": False}
    np.testing.assert_allclose(written, u / 15.0, rtol=0, atol=0)
    ai.read.assert_called_once_with(number_of_samples_per_channel=64, timeout=mock.ANY)
    np.testing.assert_allclose(y, -2.0 + 10.0 * np.asarray(sensor_volts), rtol=1e-15)
    assert ao.start.call_count == 1 and ai.start.call_count == 1


def test_daqmx_refuses_voltages_beyond_the_card_before_writing(daq_tasks):
    inst = DAQmxInstrument(amplifier_gain=10.0)
    with pytest.raises(pl.PiezoloopError, match="beyond its range"):
        inst.play(np.array([0.0, 150.0]), 1e-4)
    assert list(daq_tasks) == []


def test_daqmx_single_point_and_its_refusal(daq_tasks):
    import nidaqmx
    from nidaqmx.constants import AcquisitionType

    inst = DAQmxInstrument(sensor_um_per_V=2.0)
    inst.start_single_point(1e-4)
    ao, ai = daq_tasks
    ai.timing.cfg_samp_clk_timing.assert_called_once_with(
        pytest.approx(1e4), sample_mode=AcquisitionType.HW_TIMED_SINGLE_POINT, samps_per_chan=1)
    ao.timing.cfg_samp_clk_timing.assert_called_once_with(
        pytest.approx(1e4), source="/Dev1/ai/SampleClock",
        sample_mode=AcquisitionType.HW_TIMED_SINGLE_POINT, samps_per_chan=1)
    ai.read.return_value = 1.5
    assert inst.read_position() == 3.0
    inst.write_voltage(4.0)
    ao.write.assert_called_once_with(4.0)
    inst.close()
    ao.close.assert_called_once_with()
    ai.close.assert_called_once_with()
    # a card without the mode: its DaqError becomes one PiezoloopError
    other = DAQmxInstrument()
    _, ai2 = other._on_demand()
    ai2.timing.cfg_samp_clk_timing.side_effect = nidaqmx.errors.DaqError(
        "Specified property is not supported by the device", -200452)
    with pytest.raises(pl.PiezoloopError, match="refused hardware-timed single point"):
        other.start_single_point(1e-4)


# --- the command line ---------------------------------------------------------------------------

def test_excite_on_the_simulated_instrument_writes_the_record_identify_reads(tmp_path, capsys):
    out = tmp_path / "exp.csv"
    rc, stdout, err = call(capsys, "excite", "--instrument", "simulated", "--duration", "1",
                           "--out", out)
    assert rc == 0, err
    text = out.read_text().splitlines()
    header = [line for line in text if line.startswith("#")]
    assert "# instrument = simulated" in header
    assert any(line.startswith("# sensor = Sensor(noise_um=0.01, bits=16") for line in header)
    assert any(line.startswith("# experiment = duration=1, rate=10000") for line in header)
    from piezoloop.excite import excitation
    from piezoloop.io import read_measurement

    t, u, y = read_measurement(out, None)
    t_ref, u_ref = excitation(duration=1.0)
    np.testing.assert_array_equal(read_measurement(out, {"u": "u_command"})[1], u_ref)
    np.testing.assert_array_equal(t, t_ref)
    inst = SimulatedInstrument(pl.TABLE_I[1], 1e-4, n_samples=t.size + 1)
    np.testing.assert_array_equal(y, inst.play(u_ref, 1e-4))
    # u is what the amplifier applied: the commanded voltage on the DAC's codes
    np.testing.assert_array_equal(u, inst.applied_voltage)
    q = R["amplifier"].quantum_V
    assert np.max(np.abs(u - u_ref)) <= 0.5 * q + 1e-12
    assert "# hold = zoh" in header
    assert instruments.record_hold(out) == "zoh"


def test_excite_stage_on_the_simulated_instrument_plays_the_whole_stage_experiment(tmp_path,
                                                                                 capsys):
    """--stage with --instrument: the instrument plays stage_excitation's voltage (the
    multi-sine, the chirp, the held steps) and the record is its response."""
    out = tmp_path / "stage.csv"
    rc, stdout, err = call(capsys, "excite", "--stage", "--instrument", "simulated",
                           "--duration", "1", "--mode-seconds", "0.2", "--creep-seconds", "0.4",
                           "--out", out)
    assert rc == 0, err
    assert "informs" in stdout and "creep" in stdout
    from piezoloop.excite import stage_excitation
    from piezoloop.io import read_measurement

    t, u, y = read_measurement(out, None)
    t_ref, u_ref, _ = stage_excitation(rate=1e4, hysteresis_s=1.0, mode_s=0.2, creep_s=0.4)
    np.testing.assert_array_equal(read_measurement(out, {"u": "u_command"})[1], u_ref)
    inst = SimulatedInstrument(pl.TABLE_I[1], 1e-4, n_samples=t.size + 1)
    np.testing.assert_array_equal(y, inst.play(u_ref, 1e-4))
    np.testing.assert_array_equal(u, inst.applied_voltage)
    # the 10 V/ms amplifier takes 8 ms for the 1 ms step of 80 V: the applied level lags
    # the command by up to 70 V there, by a quantum of the DAC where it can follow
    slew_step = R["amplifier"].slew_V_per_s * 1e-4
    assert np.max(np.abs(np.diff(u))) <= slew_step * (1 + 1e-9) + R["amplifier"].quantum_V
    assert np.max(np.abs(u - u_ref)) > 10.0
    assert any(line.startswith("# experiment = ") and "stage=1" in line
               for line in out.read_text().splitlines())


def test_excite_instrument_options_and_bad_specs_are_one_error_line(tmp_path, capsys):
    out = tmp_path / "exp.csv"
    for argv in (["--instrument", "scope:1"],
                 ["--instrument", "simulated", "--simulate"],
                 ["--instrument", "simulated", "--instrument-option", "bogus=1"],
                 ["--instrument", "simulated", "--instrument-option", "novalue"],
                 ["--instrument", "daqmx:Dev1/ao0"],
                 ["--instrument", "pi:"],
                 ["--instrument", "pi:0119000001", "--set", "2"],
                 ["--instrument-option", "axis=1"]):
        assert_one_error_line(*call(capsys, "excite", *argv, "--out", out))
        assert not out.exists()
    rc, _, err = call(capsys, "excite", "--instrument", "simulated", "--duration", "0.5",
                      "--instrument-option", "delay_samples=2", "--out", out)
    assert rc == 0, err
    assert "# delay_samples = 2" in out.read_text()


def test_a_record_of_the_simulated_instrument_identifies_its_plant(tmp_path, capsys):
    """excite --instrument simulated, then identify: set 1 recovered through the realistic
    sensor, converters, amplifier, modes and creep (which the model lacks: tau takes them;
    measured errors 0.11 %, 0.28 %, 0.33 %, 0.14 %, 6.9 %)."""
    out = tmp_path / "exp.npz"
    rc, _, err = call(capsys, "excite", "--instrument", "simulated", "--duration", "4",
                      "--out", out)
    assert rc == 0, err
    from piezoloop.io import read_measurement

    t, u, y = read_measurement(out, None)
    fit = pl.identify(t, u, y, seed=0, validate=0.2, maxiter=20).params
    true = pl.TABLE_I[1]
    for name, tol in (("d_p", 0.005), ("A_bw", 0.01), ("B_bw", 0.02), ("G_bw", 0.02),
                      ("tau", 0.10)):
        assert getattr(fit, name) == pytest.approx(getattr(true, name), rel=tol), name
