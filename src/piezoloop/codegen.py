"""C export of the sampled controllers: ``export_c(controller, directory)``.

The C is generated from the kernels' own source; no part of the law is kept by hand in C.
:mod:`piezoloop._c_translate` (a checked subset of Python to C99) translates at each
export the sample step (``_digital_kernels._controller_step`` or
``_baseline_kernels._baseline_step``), its packed arrays bound to C structs with named
fields (:data:`DIGITAL_FIELDS`, :data:`DIGITAL_STATE`, ...), and every function it
calls: the law units (``_kernels.corrected_law``, ``published_law``, the dither's
helpers), the exact hysteresis (``bw_jump``), the reference (``signal_eval``), the
amplifier model (``model_level``) and the compensator (``compensate``, ``directed_jump``),
comments and equation numbers included. An edit of a kernel reaches the C at the next
export. What is written by hand is the frame around them, in the package
(``piezoloop/c/piezoloop_controller.c.in``, ``.h.in``): the struct declarations, the
read-only parameter table, ``init`` and ``reset`` (the state ``controller_state`` makes),
and four scalar helpers with numba's semantics (``min``, ``max``, ``math.floor``, ``//``).

What holds the export to the kernels is ``tests/test_export_c.py``: it compiles the
exported file with ``cc`` and requires every command of a 10 s realistic run to have the
bits of :meth:`piezoloop.Controller.step` for every controller kind.

The constants are written as C99 hexadecimal floating literals (``float.hex``),
so the double build reads exactly the float64 values of the controller's pack.
Units: µm, V, s.
"""

import hashlib
import math
import re
from importlib import resources
from pathlib import Path

import numpy as np

from . import __version__
from . import _baseline_kernels as BK
from . import _digital_kernels as DK
from .params import PiezoloopError

HEADER = "piezoloop_controller.h"
SOURCE = "piezoloop_controller.c"

# (C field, pack slot, slots, comment): the parameter struct of each family, in the
# order of the pack (tests/test_export_c.py checks every slot is named once).
DIGITAL_FIELDS = (
    ("d_p", DK.CP_D_P, 1, "model (1b): piezoelectric coefficient, um/V"),
    ("A_bw", DK.CP_A_BW, 1, "model (1a): Bouc-Wen A, um/V"),
    ("B_bw", DK.CP_B_BW, 1, "model (1a): Bouc-Wen B, 1/V"),
    ("G_bw", DK.CP_G_BW, 1, "model (1a): Bouc-Wen Gamma, 1/V"),
    ("A", DK.CP_A, 1, "model (1b): A = -1/tau, 1/s"),
    ("B", DK.CP_B, 1, "model (1b): B = 1/tau, 1/s"),
    ("kappa_1", DK.CP_KAPPA_1, 1, "outer-loop gain (C3) / (8), 1/s"),
    ("kappa_I", DK.CP_KAPPA_I, 1, "integral gain (C3), 1/s^2"),
    ("lambda_d", DK.CP_LAMBDA_D, 1, "inner rate (C4), pole-matched (1 - e^(-lambda Ts))/Ts, 1/s"),
    ("theta2_B", DK.CP_THETA2_B, 1, "observer (4): theta^2 / B"),
    ("b_min", DK.CP_B_MIN, 1, "floor of the input gain (C5), um/V"),
    ("h_sat", DK.CP_H_SAT, 1, "Remark 1: saturation of h_hat, um (0: off)"),
    ("Ts", DK.CP_TS, 1, "sample time, s"),
    ("delay", DK.CP_DELAY, 1, "samples between a command and its application"),
    ("u_min", DK.CP_U_MIN, 1, "amplifier model: lower limit, V"),
    ("u_max", DK.CP_U_MAX, 1, "amplifier model: upper limit, V"),
    ("slew", DK.CP_SLEW, 1, "slew clamp of u_dot, V/s"),
    ("dac_q", DK.CP_DAC_Q, 1, "DAC step, V (0: none)"),
    ("phi", DK.CP_PHI, 4, "observer (4): ZOH transition over Ts, row-major 2 x 2"),
    ("gam", DK.CP_GAM, 4, "observer (4): ZOH input matrix for (u, y), row-major 2 x 2"),
    ("dither_amp", DK.CP_DITHER_AMP, 1, "dither (C7): U_d f_d, V/s"),
    ("dither_w", DK.CP_DITHER_W, 1, "dither (C7): f_d, Hz"),
    ("dither_lo", DK.CP_DITHER_LO, 1, "dither (C7): band of |h_hat|, um (lo >= hi: off)"),
    ("dither_hi", DK.CP_DITHER_HI, 1, "dither (C7): band of |h_hat|, um"),
    ("b_warn", DK.CP_B_WARN, 1, "dither (C7): slope where it starts, um/V"),
    ("b_warn_inv", DK.CP_B_WARN_INV, 1, "dither (C7): 1 / b_warn"),
    ("step_clamp", DK.CP_STEP_CLAMP, 1, "amplifier model: largest level step per sample, V"),
    ("obs_command", DK.CP_OBS_COMMAND, 1, "ablation: 1 feeds the observer the command"),
    ("no_freeze", DK.CP_NO_FREEZE, 1, "ablation: 1 never freezes xi at a limit"),
    ("law", DK.CP_LAW, 1, "0 the corrected law, 1 the published (8), (21)"),
    ("k_1", DK.CP_K_1, 1, "published law (21): k_1, um^0.5/s"),
    ("k_2", DK.CP_K_2, 1, "published law (21): k_2, 1/s"),
    ("y_min", DK.CP_Y_MIN, 1, "a measurement below it is a fault, um"),
    ("y_max", DK.CP_Y_MAX, 1, "a measurement above it is a fault, um"),
    ("preview", DK.CP_PREVIEW, 1, "1: the law at t + delay Ts on the predicted state (2p)"),
    ("pred_a", DK.CP_PRED_A, 1, "prediction (2p): e^(A Ts) of (1b)"),
    ("pred_b", DK.CP_PRED_B, 1, "prediction (2p): (e^(A Ts) - 1) B / A of (1b)"),
    ("preview_t", DK.CP_PREVIEW_T, 1, "prediction (2p): the reference's preview, s"),
    ("notch", DK.CP_NOTCH, 1, "1: the innovation through the notch (1n)"),
    ("nb0", DK.CP_NB0, 1, "innovation notch (1n): biquad b_0"),
    ("nb1", DK.CP_NB1, 1, "innovation notch (1n): biquad b_1"),
    ("nb2", DK.CP_NB2, 1, "innovation notch (1n): biquad b_2"),
    ("na1", DK.CP_NA1, 1, "innovation notch (1n): biquad a_1"),
    ("na2", DK.CP_NA2, 1, "innovation notch (1n): biquad a_2"),
    ("midpoint", DK.CP_MIDPOINT, 1, "1: the command held at mid-sample (4m)"),
    ("rot", DK.CP_ROT, 1, "1: one sine reference, its phase by rotation (3r)"),
    ("rot_c", DK.CP_ROT_C, 1, "rotation (3r): cos(w Ts)"),
    ("rot_s", DK.CP_ROT_S, 1, "rotation (3r): sin(w Ts)"),
    ("inv_Ts", DK.CP_INV_TS, 1, "1 / Ts, 1/s"),
    ("rot_pc", DK.CP_ROT_PC, 1, "rotation (3r) to the preview: cos(w preview_t)"),
    ("rot_ps", DK.CP_ROT_PS, 1, "rotation (3r) to the preview: sin(w preview_t)"),
    ("dob_a", DK.CP_DOB_A, 1, "disturbance observer (1d): 1 - exp(-w_d Ts) (0: off)"),
    ("dob_ib", DK.CP_DOB_IB, 1, "disturbance observer (1d): 1 / pred_b"),
    ("dob_xi", DK.CP_DOB_XI, 1, "disturbance observer (1d): B / kappa_I"),
    ("dac_inv_q", DK.CP_DAC_INV_Q, 1, "DAC model (model_level): 1 / dac_q, 1/V (0: none)"),
    ("dac_n_max", DK.CP_DAC_N_MAX, 1, "DAC model (model_level): the top code"),
    ("ff", DK.CP_FF, 1, "1: the two-degree-of-freedom feedforward (3f)"),
    ("obs_mid_y", DK.CP_OBS_MID_Y, 1, "1: the observer holds (y_prev + y) / 2 (1y)"),
    ("gov", DK.CP_GOV, 1, "governor (3g): fraction of the slew limit (0: off)"),
    ("slew_hold", DK.CP_SLEW_HOLD, 1, "1: observer (1d), model (3i) held after a slew clamp (4h)"),
    ("pr", DK.CP_PR, 1, "pre-reversal (3v): fraction of the edge just ended (0: off)"),
    ("pr_t", DK.CP_PR_T, 1, "pre-reversal (3v): its duration, s"),
    ("pr_emin", DK.CP_PR_EMIN, 1, "pre-reversal (3v): least error, a fraction of the move"),
    ("ns_on", DK.CP_NS_ON, 1, "1: the command requantised, its DAC error fed back (4q)"),
    ("ns", DK.CP_NS, DK.NS_MAX, "DAC noise shaping (4q): taps c_1, c_2 of NTF"),
    ("im_n", DK.CP_IM_N, 1, "internal model (3i): lines in use (0: off)"),
    ("im_g", DK.CP_IM_G, 1, "internal model (3i): input gain 2 g Ts"),
    ("im", DK.CP_IM, 3 * DK.IM_MAX, "internal model (3i): per line cos(w Ts), sin(w Ts), w"),
)
DIGITAL_INITIAL = (("init_x_hat", DK.CS_X_HAT, "x_hat at reset, um"),
                   ("init_h_hat", DK.CS_H_HAT, "h_hat at reset, um"),
                   ("init_u", DK.CS_U, "voltage at reset, V"))

BASELINE_FIELDS = (
    ("use_ff", BK.BP_USE_FF, 1, "1: the inverse compensator (feedforward)"),
    ("use_pi", BK.BP_USE_PI, 1, "1: the PI"),
    ("use_notch", BK.BP_USE_NOTCH, 1, "1: the notch after the PI"),
    ("anti_windup", BK.BP_ANTI_WINDUP, 1, "1: conditional integration"),
    ("d_p", BK.BP_D_P, 1, "compensator model (1b): d_p, um/V"),
    ("A_bw", BK.BP_A_BW, 1, "compensator model (1a): A_bw, um/V"),
    ("B_bw", BK.BP_B_BW, 1, "compensator model (1a): B_bw, 1/V"),
    ("G_bw", BK.BP_G_BW, 1, "compensator model (1a): Gamma_bw, 1/V"),
    ("tau", BK.BP_TAU, 1, "compensator model (1b): tau, s"),
    ("kp", BK.BP_KP, 1, "PI: K_p"),
    ("ki", BK.BP_KI, 1, "PI: K_i, 1/s"),
    ("nb0", BK.BP_NB0, 1, "notch biquad b_0"),
    ("nb1", BK.BP_NB1, 1, "notch biquad b_1"),
    ("nb2", BK.BP_NB2, 1, "notch biquad b_2"),
    ("na1", BK.BP_NA1, 1, "notch biquad a_1"),
    ("na2", BK.BP_NA2, 1, "notch biquad a_2"),
    ("Ts", BK.BP_TS, 1, "sample time, s"),
    ("delay", BK.BP_DELAY, 1, "samples of delay the feedforward previews"),
    ("lead", BK.BP_LEAD, 1, "1: w = y_d + tau y_d_dot"),
    ("u_min", BK.BP_U_MIN, 1, "amplifier model: lower limit, V"),
    ("u_max", BK.BP_U_MAX, 1, "amplifier model: upper limit, V"),
    ("dac_q", BK.BP_DAC_Q, 1, "DAC step, V (0: none)"),
    ("step_clamp", BK.BP_STEP_CLAMP, 1, "amplifier model: largest level step per sample, V"),
    ("y_min", BK.BP_Y_MIN, 1, "a measurement below it is a fault, um"),
    ("y_max", BK.BP_Y_MAX, 1, "a measurement above it is a fault, um"),
    ("rot", BK.BP_ROT, 1, "1: one sine reference, its phase by rotation (1r)"),
    ("rot_c", BK.BP_ROT_C, 1, "rotation (1r): cos(w Ts)"),
    ("rot_s", BK.BP_ROT_S, 1, "rotation (1r): sin(w Ts)"),
    ("rot_pc", BK.BP_ROT_PC, 1, "rotation (1r) to the feedforward's preview: cos(w delay Ts)"),
    ("rot_ps", BK.BP_ROT_PS, 1, "rotation (1r) to the feedforward's preview: sin(w delay Ts)"),
    ("ns_on", BK.BP_NS_ON, 1, "1: the command requantised, its DAC error fed back (4q)"),
    ("ns", BK.BP_NS, DK.NS_MAX, "DAC noise shaping (4q): taps c_1, c_2 of NTF"),
)
BASELINE_INITIAL = (("init_h_hat", BK.BS_H_FF, "compensator's h at reset, um"),
                    ("init_u", BK.BS_U, "voltage at reset, V"))

DIGITAL_STRUCTURE = ("delay", "obs_command", "no_freeze", "law", "preview", "notch",
                     "midpoint", "rot", "im_n", "ff", "slew_hold")
BASELINE_STRUCTURE = ("use_ff", "use_pi", "use_notch", "anti_windup", "delay", "lead", "rot",
                      "u_min", "u_max", "dac_q", "step_clamp", "ns_on")
"""The fields that are the kind's structure, not its numbers: the options it was built
with (which law, which blocks, the delay, a one-sine reference). The step reads them
from the constant table, not from ``c->p``, so gcc folds them and drops the paths of
the options not taken at every build (as ``-DPIEZOLOOP_CONST_PARAMS`` does for every
constant): 13-36 % fewer instructions a step for every kind, the feedforward's step 45.8
against 60.0 ns, the printed law as coded's 46.2 against 51.7 at -O2 (docs/deploy.md,
"The cost"). The baselines' amplifier model (``u_min``, ``u_max``, ``dac_q``,
``step_clamp``: the converter and the amplifier the controller was exported for) is
compiled in too: gcc folds the DAC model's constants (``1 / q``, the top code) that the
compensator's step forms from them, which took a division off the feedforward-PI's
loop-carried chain and another off the shared divider (its step 50.9 against 56.8 ns for
main's export, with the DAC model by a product). The digital law's stays in ``c->p``
(compiled in, its steps were no faster: 55.5 against 55.0 ns for corrected-notch).
``obs_mid_y`` (``Gains.observer_mid_y``, the notch's (1y) switch) stays there too: compiled
in, it took 0.4-2 % of the instructions off every digital kind but the default notch's step
was 2.4 ns slower in four runs of four (55.1 against 52.7 ns; code layout). The gains, the
model and the reference stay in ``c->p``, changeable at run time."""

_BLOCK = re.compile(r"/\*@BEGIN (\w+)@\*/\n(.*?)/\*@END \1@\*/\n", re.S)


def c_literal(value):
    """``value`` as an exact C99 literal of type double: hexadecimal (``0x1.8p+3``),
    ``INFINITY``, ``-INFINITY`` or ``NAN`` (from ``<math.h>``), wrapped in ``PL_C``."""
    value = float(value)
    if math.isnan(value):
        return "PL_C(NAN)"
    if math.isinf(value):
        return "PL_C(INFINITY)" if value > 0 else "PL_C(-INFINITY)"
    return f"PL_C({value.hex()})"


def _family(controller):
    from .baselines import BaselineController
    from .digital import LawController

    # the two classes of the protocol sampled.SampledController; ``family`` names the step
    if isinstance(controller, (LawController, BaselineController)):
        return controller.family
    raise PiezoloopError(f"export_c takes a piezoloop.Controller, got {controller!r}")


def _template(name):
    return resources.files("piezoloop").joinpath("c", name).read_text(encoding="utf-8")


def _keep(text, family):
    """The template with the other family's blocks removed and its own unwrapped."""
    return _BLOCK.sub(lambda m: m.group(2) if m.group(1) == family else "", text)


def _width(fields):
    return max(len(f"{name}[{n}]" if n > 1 else name) for name, _, n, _ in fields)


def translated_functions(family):
    """The kernels translated into the export of ``family`` ("digital" or "baseline"),
    callees before callers: the law units and the exact hysteresis."""
    from . import _kernels as K

    common = [K.sgn, DK._bw_segment, DK.bw_jump, DK.model_jump, DK.slew_limit,
              DK.model_level, DK.dac_shape, DK.signal_eval, DK.sine_phase]
    if family == "digital":
        return [K.sgn, K._h_seen, K._dither_weight_partials, K.dither_wave_partials,
                K.published_law, K.corrected_law, DK._bw_segment, DK.bw_jump,
                DK.model_jump, DK.slew_limit, DK.model_level, DK.dac_shape, DK.signal_eval,
                DK.sine_phase, DK.two_dof_rate, DK.observer_measurement,
                DK.feasible_reference]
    return common + [BK.directed_jump, BK.compensate]


DIGITAL_STATE = (("x_hat", DK.CS_X_HAT, 1, "real"), ("h_hat", DK.CS_H_HAT, 1, "real"),
                 ("u", DK.CS_U, 1, "real"), ("xi", DK.CS_XI, 1, "real"),
                 ("k", DK.CS_K, 1, "int64_t"), ("y_prev", DK.CS_Y_PREV, 1, "real"),
                 ("u_applied", DK.CS_U_APPLIED, 1, "real"),
                 ("u_next", DK.CS_U_NEXT, 1, "real"), ("sat", DK.CS_SAT, 1, "real"),
                 ("u_dot", DK.CS_U_DOT, 1, "real"), ("y_d", DK.CS_Y_D, 1, "real"),
                 ("h_d", DK.CS_H_D, 1, "real"), ("faults", DK.CS_FAULTS, 1, "int64_t"),
                 ("n1", DK.CS_N1, 1, "real"), ("n2", DK.CS_N2, 1, "real"),
                 ("sn", DK.CS_SIN, 1, "real"), ("cn", DK.CS_COS, 1, "real"),
                 ("rot_k", DK.CS_ROT_K, 1, "real"), ("rot_left", DK.CS_ROT_LEFT, 1, "real"),
                 ("j_h0", DK.CS_J_H0, 1, "real"), ("j_du", DK.CS_J_DU, 1, "real"),
                 ("j_h1", DK.CS_J_H1, 1, "real"),
                 ("dob", DK.CS_DOB, 1, "real"), ("ff_h", DK.CS_FF_H, 1, "real"),
                 ("gov_r", DK.CS_GOV_R, 1, "real"), ("slewed", DK.CS_SLEWED, 1, "real"),
                 ("pr_rest", DK.CS_PR_REST, 1, "real"), ("pr_moving", DK.CS_PR_MOVING, 1, "real"),
                 ("pr_t0", DK.CS_PR_T0, 1, "real"), ("pr_amp", DK.CS_PR_AMP, 1, "real"),
                 ("pr_emax", DK.CS_PR_EMAX, 1, "real"),
                 ("ns_e", DK.CS_NS, DK.NS_MAX, "real"),
                 ("im", DK.CS_IM, 2 * DK.IM_MAX, "real"),
                 ("buf", DK.CS_BUF, None, "real"))
"""The state struct of the digital law: (field, CS_* slot, slots or None for the rest,
C type); the sample counter and the fault count are integers in C."""
BASELINE_STATE = (("k", BK.BS_K, 1, "int64_t"), ("xi", BK.BS_XI, 1, "real"),
                  ("h_ff", BK.BS_H_FF, 1, "real"), ("level", BK.BS_LEVEL, 1, "real"),
                  ("n1", BK.BS_N1, 1, "real"), ("n2", BK.BS_N2, 1, "real"),
                  ("y_d", BK.BS_Y_D, 1, "real"), ("w", BK.BS_W, 1, "real"),
                  ("c", BK.BS_C, 1, "real"), ("u", BK.BS_U, 1, "real"),
                  ("u_dot", BK.BS_U_DOT, 1, "real"), ("sat", BK.BS_SAT, 1, "real"),
                  ("faults", BK.BS_FAULTS, 1, "int64_t"),
                  ("sn", BK.BS_SIN, 1, "real"), ("cn", BK.BS_COS, 1, "real"),
                  ("rot_k", BK.BS_ROT_K, 1, "real"), ("rot_left", BK.BS_ROT_LEFT, 1, "real"),
                  ("ns_e", BK.BS_NS, DK.NS_MAX, "real"))
"""The state struct of the baselines (BS_* slots)."""


def translated_step(family):
    """The step kernel of ``family`` with its arrays bound to the C structs."""
    from ._c_translate import Binding

    if family == "digital":
        kernel, state, fields, ref, fixed = (DK._controller_step, DIGITAL_STATE,
                                             DIGITAL_FIELDS, DK.CP_REF, DIGITAL_STRUCTURE)
    else:
        kernel, state, fields, ref, fixed = (BK._baseline_step, BASELINE_STATE,
                                             BASELINE_FIELDS, BK.BP_REF, BASELINE_STRUCTURE)
    params = [(name, slot, n, "real") for name, slot, n, _ in fields] + [
        ("ref", ref, None, "real")]
    bindings = {"cs": Binding("pl_state", state),
                "cp": Binding("pl_p", params, fixed=fixed, fixed_ptr="PL_FIXED")}
    public = ("piezoloop_controller_step", ["piezoloop_controller *pl_state"],
              ["    const piezoloop_params *pl_p = PL_PARAMS(pl_state);"], "piezoloop_real")
    return kernel, bindings, public


def _not_called(family, pack):
    """Kernels with a loop that this export's step never runs: the compensator's Newton
    without the feedforward (``pi``, ``pi-notch``). gcc inlines it into the step (one call
    site), where its registers slowed the PI's path by 6 ns of 42 (benchmarks/export_c.py,
    docs/deploy.md); kept out of line, the PI step is as before. The feedforward kinds let
    gcc inline it (3 ns faster than out of line). Since the structure is compiled in
    (:data:`BASELINE_STRUCTURE`) gcc drops the PI step's call at -O2 anyway; this keeps
    the PI's step lean where the compiler does not fold the flags (-O0, other compilers)."""
    if family == "baseline" and pack[BK.BP_USE_FF] == 0.0:
        return ("compensate",)
    return ()


def render(controller):
    """``{file name: text}`` of the exported controller (:func:`export_c` writes them)."""
    from ._c_translate import translate

    family = _family(controller)
    if family == "digital":
        fields, initial, n_fixed = DIGITAL_FIELDS, DIGITAL_INITIAL, DK.N_CP_FIXED
        kernel = "piezoloop._digital_kernels._controller_step"
    else:
        fields, initial, n_fixed = BASELINE_FIELDS, BASELINE_INITIAL, BK.N_BP_FIXED
        kernel = "piezoloop._baseline_kernels._baseline_step"
    pack = np.asarray(controller.pack, dtype=float)
    ref = pack[n_fixed:]
    state = np.asarray(controller.state, dtype=float)
    # the reset state as the Python side forms it (reset() writes controller_state's)
    controller.reset()
    state0 = np.asarray(controller.state, dtype=float).copy()
    controller.state[:] = state
    decl, vals = [], []
    structure = DIGITAL_STRUCTURE if family == "digital" else BASELINE_STRUCTURE
    for name, slot, n, comment in fields:
        spec = f"{name}[{n}]" if n > 1 else name
        if name in structure:
            comment += "; structure: compiled in, the step reads the table's"
        decl.append(f"    piezoloop_real {spec};  /* {comment} */")
        lits = [c_literal(v) for v in pack[slot:slot + n]]
        body = ", ".join(lits)
        shown = ", ".join(repr(float(v)) for v in pack[slot:slot + n])
        vals.append(f"    {{{body}}},  /* {name} = {{{shown}}} */" if n > 1
                    else f"    {body},  /* {name} = {shown} */")
    for name, slot, comment in initial:
        decl.append(f"    piezoloop_real {name};  /* {comment} */")
        vals.append(f"    {c_literal(state0[slot])},  /* {name} = {float(state0[slot])!r} */")
    ref_lines = []
    lits = [c_literal(v) for v in ref]
    for i in range(0, len(lits), 3):
        ref_lines.append("        " + ", ".join(lits[i:i + 3]) + ",")
    subs = {
        "KIND": controller.kind, "VERSION": __version__, "KERNEL": kernel,
        "SAMPLE_TIME": repr(float(controller.sample_time)),
        "DELAY": str(int(controller.delay_samples)), "N_REF": str(ref.size),
        "PARAM_FIELDS": "\n".join(decl), "PARAM_VALUES": "\n".join(vals),
        "REF_VALUES": "\n".join(ref_lines),
        "TRANSLATED": translate(translated_functions(family), [translated_step(family)],
                                noinline=_not_called(family, pack)),
        "NEWTON_ITERATIONS": str(int(BK.NEWTON_ITERATIONS)),
        "NEWTON_TOL_UM": float(BK.NEWTON_TOL_UM).hex(),
    }
    out = {}
    for target in (HEADER, SOURCE):
        text = _keep(_template(target + ".in"), family)
        for key, value in subs.items():
            text = text.replace(f"@{key}@", value)
        out[target] = text
    return out


def export_c(controller, directory, *, overwrite=False):
    """Write ``controller`` as C99: ``piezoloop_controller.h`` and ``.c`` in ``directory``.

    Parameters
    ----------
    controller : piezoloop.Controller
        Any kind (the corrected law, the published ones, the baselines), with its
        model, gains, reference, amplifier model, delay and initial conditions.
    directory : str or Path
        Created if missing.
    overwrite : bool
        Replace existing files; otherwise an existing file is an error and nothing
        is written.

    Returns
    -------
    tuple of Path
        The header and the source written.

    Notes
    -----
    The C interface (docs/deploy.md): ``piezoloop_controller`` (defined in the header,
    the caller allocates it), ``piezoloop_controller_init(c)``,
    ``piezoloop_controller_reset(c)`` and ``double piezoloop_controller_step(c, y_um,
    u_applied_V)`` (NaN for ``u_applied_V``: the controller's own amplifier model, as
    :meth:`Controller.step`). ``-DPIEZOLOOP_SINGLE`` builds it in float. The state the
    controller has now (after some steps) is not exported: the C starts from reset.
    """
    from ._files import StagedFiles, output_dir

    files = render(controller)
    directory = Path(directory)
    with output_dir(directory):
        with StagedFiles() as staged:
            for name, text in files.items():
                data = text.encode("utf-8")
                staged.add(directory / name, lambda fh, data=data: fh.write(data),
                           overwrite=overwrite)
            staged.commit()
    return tuple(directory / name for name in files)


STRICT_FLAGS = ("-O2", "-std=c99", "-ffp-contract=off")
"""The flags of the bit-for-bit build: no contraction of a*b + c into a fused multiply-add
(numba compiles without it), so the double build has the bits of the Python step."""
NATIVE_FLAGS = ("-O3", "-march=native", "-ffp-contract=off")
"""The build for this CPU with the same bits: its vector units allowed, still no contraction."""
CONST_FLAGS = STRICT_FLAGS + ("-DPIEZOLOOP_CONST_PARAMS",)
""":data:`STRICT_FLAGS` with the step reading the read-only parameter table: the compiler
folds the constants (the same bits, about 10 % faster; run-time changes of ``c->p`` then
have no effect)."""


class CompiledController:
    """An exported controller compiled into a shared library and driven through ctypes.

    Made by :func:`compile_c`; for checking an export against :class:`Controller` and
    for timing it, not for a real-time loop (a ctypes call costs a microsecond).

    Attributes
    ----------
    library : ctypes.CDLL
    single : bool
        Whether it is the float build (``-DPIEZOLOOP_SINGLE``).
    """

    def __init__(self, library, single):
        import ctypes

        self.library = library
        self.single = single
        real = ctypes.c_float if single else ctypes.c_double
        self._real = real
        self._dtype = np.float32 if single else np.float64
        lib = library
        lib.piezoloop_harness_sizeof.restype = ctypes.c_size_t
        self._mem = ctypes.create_string_buffer(lib.piezoloop_harness_sizeof())
        ptr = ctypes.c_void_p
        lib.piezoloop_controller_init.argtypes = [ptr]
        lib.piezoloop_controller_reset.argtypes = [ptr]
        lib.piezoloop_controller_step.argtypes = [ptr, real, real]
        lib.piezoloop_controller_step.restype = real
        arr = ctypes.c_void_p
        lib.piezoloop_harness_steps.argtypes = [ptr, ctypes.c_long, arr, arr, arr]
        lib.piezoloop_harness_time_ns.argtypes = [ptr, ctypes.c_long, arr, arr, arr]
        lib.piezoloop_harness_time_ns.restype = ctypes.c_double
        lib.piezoloop_harness_time_blocks.argtypes = [ptr, ctypes.c_long, arr, arr, arr,
                                                      ctypes.c_long, arr]
        lib.piezoloop_controller_init(self._mem)

    def reset(self):
        """``piezoloop_controller_reset``."""
        self.library.piezoloop_controller_reset(self._mem)

    def step(self, y, u_applied=math.nan):
        """``piezoloop_controller_step(c, y, u_applied)``: the command, V."""
        return float(self.library.piezoloop_controller_step(self._mem, y, u_applied))

    def _arrays(self, y, u_applied):
        y = np.ascontiguousarray(y, dtype=self._dtype)
        ua = np.ascontiguousarray(np.broadcast_to(u_applied, y.shape), dtype=self._dtype)
        return y, ua, np.empty_like(y)

    def steps(self, y, u_applied=math.nan):
        """The commands (V) of a loop over ``y`` (µm) and ``u_applied`` (V) in C."""
        y, ua, out = self._arrays(y, u_applied)
        self.library.piezoloop_harness_steps(self._mem, y.size, y.ctypes.data, ua.ctypes.data,
                                             out.ctypes.data)
        return out.astype(float)

    def time_steps(self, y, u_applied=math.nan):
        """(commands, wall time of the C loop in ns) of :meth:`steps`."""
        y, ua, out = self._arrays(y, u_applied)
        ns = self.library.piezoloop_harness_time_ns(self._mem, y.size, y.ctypes.data,
                                                    ua.ctypes.data, out.ctypes.data)
        return out.astype(float), float(ns)

    def time_blocks(self, y, u_applied=math.nan, block=2000):
        """(commands, wall time in ns of each block of ``block`` samples) of the same loop."""
        y, ua, out = self._arrays(y, u_applied)
        ns = np.empty(-(-y.size // block))
        self.library.piezoloop_harness_time_blocks(self._mem, y.size, y.ctypes.data,
                                                   ua.ctypes.data, out.ctypes.data, block,
                                                   ns.ctypes.data)
        return out.astype(float), ns


def compile_c(directory, flags=STRICT_FLAGS, *, single=False, cc=None, build_dir=None):
    """Compile an export of :func:`export_c` (with a small ctypes harness) and load it.

    Parameters
    ----------
    directory : str or Path
        Where ``piezoloop_controller.h`` and ``.c`` are.
    flags : sequence of str
        Compiler flags (default :data:`STRICT_FLAGS`).
    single : bool
        The float build (``-DPIEZOLOOP_SINGLE``).
    cc : str, optional
        The compiler; default ``$CC``, else ``cc`` on PATH.
    build_dir : str or Path, optional
        Where the library goes and stays (made if missing). Default: a new temporary
        directory, removed once the library is loaded (a loaded library needs no file on
        POSIX systems; where it does, as on Windows, the directory is left).

    Returns
    -------
    CompiledController
    """
    import ctypes
    import os
    import shutil
    import subprocess
    import tempfile

    cc = cc or os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise PiezoloopError("no C compiler: set CC or put cc on PATH")
    directory = Path(directory)
    temporary = build_dir is None
    build = Path(tempfile.mkdtemp(prefix="piezoloop-c-")) if temporary else Path(build_dir)
    build.mkdir(parents=True, exist_ok=True)
    harness = build / "piezoloop_harness.c"
    harness.write_text(_template("piezoloop_harness.c"), encoding="utf-8")
    # named by what it is built from: the dynamic loader hands back a library already loaded
    # under the same path, so a name of the flags alone gave a second export built into the
    # same build_dir the first one's code
    digest = hashlib.sha256(repr((cc, tuple(flags), single)).encode())
    for path in (directory / HEADER, directory / SOURCE, harness):
        digest.update(path.read_bytes() if path.exists() else b"")   # else cc says so
    lib = build / f"piezoloop_controller_{digest.hexdigest()[:16]}.so"
    cmd = [cc, *flags, *(["-DPIEZOLOOP_SINGLE"] if single else []), "-Wall", "-Wextra",
           "-fPIC", "-shared", f"-I{directory}", "-o", str(lib),
           str(directory / SOURCE), str(harness), "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise PiezoloopError(f"{' '.join(cmd)} failed: {proc.stderr.strip()}")
        return CompiledController(ctypes.CDLL(str(lib)), single)
    finally:
        if temporary:       # before, one folder was left behind per call
            shutil.rmtree(build, ignore_errors=True)


def controller_from_scenario(scenario):
    """The :class:`~piezoloop.Controller` a sampled-data scenario file runs.

    Parameters
    ----------
    scenario : piezoloop.ScenarioFile
        With ``sample_time > 0`` and a controller kind of the sampled loop.

    Returns
    -------
    Controller or BaselineController
        Built as :func:`piezoloop.simulate` builds it for that file: the model (or the
        plant), the gains (the laws) or the tuning rule on the file's modes (the
        baselines), the reference, the amplifier model, the delay and the initial
        conditions; so the export's commands are the simulation's (tests/test_export_c.py).

    Raises
    ------
    PiezoloopError
        A continuous-time scenario (``sample_time = 0``), or one that does not check.
    """
    from .baselines import DESIGN_CONDITION
    from .digital import BASELINE_KINDS, _sampled_blocks, notch_of
    from .sampled import Controller

    if not scenario.sampled:
        raise PiezoloopError("the C export is of the sampled controller: the scenario needs "
                             "[run] sample_time > 0 (e.g. 1e-4)")
    scenario.check()
    _, _, model, _, _ = _sampled_blocks(scenario.set_number if scenario.set_number else 1,
                                        None if scenario.set_number else scenario.plant,
                                        scenario.model, "none", None, scenario.amplifier)
    common = dict(model=model, sample_time=scenario.sample_time, reference=scenario.reference,
                  amplifier=scenario.amplifier, delay_samples=scenario.delay_samples,
                  initial=scenario.initial)
    if scenario.controller in BASELINE_KINDS:
        return Controller(scenario.controller, modes=scenario.modes or DESIGN_CONDITION["modes"],
                          **common)
    notch = notch_of(scenario.controller, scenario.modes)
    if notch is not None:                 # corrected-notch: the scenario's first mode
        common.update(notch_hz=notch[0], notch_zeta=notch[1])
    return Controller(scenario.controller, gains=scenario.gains, **common)
