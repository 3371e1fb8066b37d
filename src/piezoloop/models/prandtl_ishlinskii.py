"""The Prandtl-Ishlinskii model: a weighted sum of play operators feeding (1b).

    p_i_dot = u_dot  if (u_dot > 0 and u - p_i >= r_i) or (u_dot < 0 and u - p_i <= -r_i)
              0      otherwise                                              (P1)
    v       = sum_i w_i p_i                                                 (P2)
    x_dot   = A x + B v,  A = -1/tau, B = 1/tau                             (1b)

(P1) is the rate form of the play operator ``p_i(t) = max(u - r_i, min(u + r_i,
p_i(t-)))`` (:func:`play_exact`), whose state p_i is the operator's output.
(P2) replaces the Bouc-Wen lumped input ``d_p u - h`` of (1b). Thresholds
r_i (V) >= 0, weights w_i (µm/V). See ``docs/models.md``.

References
----------
M. Brokate and J. Sprekels, *Hysteresis and Phase Transitions*, Springer 1996, Sect. 2.3.
M. Al Janaideh, M. Rakotondrabe et al., on PI models of piezoelectric actuators.
"""

from typing import NamedTuple

import numpy as np
from numba import njit

from .. import _digital_kernels as DK
from .. import _kernels as K
from .._kernels import ASSEMBLER, INLINE, L_M0, L_X, PK_N_OP


def play_exact(u, r, p0=0.0):
    """Outputs of the play operator of threshold ``r`` (V) on the sampled input ``u``.

    ``p[k] = max(u[k] - r, min(u[k] + r, p[k-1]))``, exact for an input
    monotone between samples. Returns an array like ``u``.
    """
    u = np.asarray(u, dtype=float)
    p = np.empty_like(u)
    prev = float(p0)
    for k, uk in enumerate(u):
        prev = max(uk - r, min(uk + r, prev))
        p[k] = prev
    return p


class PrandtlIshlinskii(NamedTuple):
    """A Prandtl-Ishlinskii hysteresis (P1)-(P2) feeding (1b).

    Parameters
    ----------
    thresholds : tuple of float
        Play thresholds r_i >= 0 (V).
    weights : tuple of float
        Weights w_i (µm/V).
    tau : float
        Time constant of (1b), s.
    """

    thresholds: tuple
    weights: tuple
    tau: float = 1e-3

    kind = "prandtl-ishlinskii"

    @property
    def n_states(self):
        """One state per play operator: its output p_i (V)."""
        return len(self.thresholds)

    @property
    def state_names(self):
        return tuple(f"p_{i + 1}" for i in range(self.n_states))

    def kernel_pack(self):
        """``[A, B, n, r_1..r_n, w_1..w_n]`` (PK_* layout)."""
        return np.concatenate([[-1.0 / self.tau, 1.0 / self.tau, float(self.n_states)],
                               np.asarray(self.thresholds, dtype=float),
                               np.asarray(self.weights, dtype=float)])

    def rate(self, p, u, u_dot):
        """p_dot of (P1) for every operator (V/s), NumPy; ``p`` has one entry per operator."""
        p = np.asarray(p, dtype=float)
        r = np.asarray(self.thresholds, dtype=float)
        d = u - p
        moving = ((u_dot > 0) & (d >= r)) | ((u_dot < 0) & (d <= -r))
        return np.where(moving, u_dot, 0.0)

    def output(self, p):
        """v = sum w_i p_i (µm), for ``p`` of shape (..., n)."""
        return np.asarray(p, dtype=float) @ np.asarray(self.weights, dtype=float)

    def response(self, u, p0=None):
        """(v, p) for the sampled input ``u`` (V) by the exact play operators."""
        p0 = np.zeros(self.n_states) if p0 is None else p0
        p = np.column_stack([play_exact(u, r, a) for r, a in zip(self.thresholds, p0)])
        return self.output(p), p

    def branch_slopes(self, p, u):
        """dv/du on the rising and falling branch at (u, p): the weights of the dragged plays."""
        p = np.asarray(p, dtype=float)
        r = np.asarray(self.thresholds, dtype=float)
        w = np.asarray(self.weights, dtype=float)
        return float(w[u - p >= r].sum()), float(w[u - p <= -r].sum())

    def boundedness(self):
        """Always bounded: |p_i| <= max(|p_i(0)|, sup |u| + r_i), so |v| <= sum |w_i| (...)."""
        return {"bounded": True, "h_bound": None, "violations": [], "warning": None}

    def initial_state(self, h0=0.0):
        """All plays at rest at 0 (the demagnetised state); ``h0`` is not representable."""
        return np.zeros(self.n_states)

    def check(self):
        """The model's own conditions (after ``models.validate``'s finiteness): a message
        or None."""
        if not self.tau > 0.0:
            return f"tau must be > 0 (got {self.tau})"
        if len(self.thresholds) != len(self.weights) or not self.thresholds:
            return "thresholds and weights need the same, nonzero, length"
        if min(self.thresholds) < 0.0:
            return "thresholds must be >= 0 (V)"
        return None

    def recorded_h(self, states, u, model):
        """``Result.h``: ``d_p u - v`` with the controller model's ``d_p``, what ``h_hat``
        estimates (``states``: the plays, one row per record)."""
        return model.d_p * u - self.output(states)

    def sampled_part(self, initial, model, n_linear):
        """The sampled plant's part of this model (``digital.plant_record``): ``(fields, own,
        h, ps_extra)``: fields of the record to set, the thresholds and weights (the record's
        own part, ``mat[o_own:]``),
        the reported ``h`` (``d_p u - v``) and the plays' initial outputs, moved from 0 onto
        the initial voltage (``|u - p_i| <= r_i``)."""
        r = np.asarray(self.thresholds, dtype=float)
        w = np.asarray(self.weights, dtype=float)
        plays = np.clip(0.0, initial.u - r, initial.u + r)
        return ({"d_p": model.d_p, "n_op": r.size}, np.concatenate([r, w]),
                model.d_p * initial.u - float(plays @ w), plays)

    @classmethod
    def approximating(cls, params, n_operators=10, u_max=120.0, amplitudes=None,
                      frequency=0.1, samples_per_period=2000, *, method="minimax"):
        """A PI model fitted to the loops of the hysteresis model ``params`` up to ``u_max`` (V).

        Parameters
        ----------
        params : BoucWen or PrandtlIshlinskii
            The model whose loops are fitted (a PI model is fitted through
            :meth:`response`: a recovery check).
        n_operators : int
            Number of plays n.
        u_max : float
            Largest amplitude (V); the thresholds are ``r_i = u_max i / n``.
        amplitudes : sequence of float, optional
            Amplitudes a (V) of the fitted loops, default :data:`FIT_AMPLITUDES`
            times ``u_max`` (15 ... 120 V for ``u_max = 120``).
        frequency : float
            Frequency of the fitted sines (Hz); the models are rate independent.
        samples_per_period : int
            Samples of each period.
        method : {"minimax", "nnls"}
            ``"minimax"`` minimises the worst error relative to each loop's range
            (a linear programme, :func:`scipy.optimize.linprog`, HiGHS);
            ``"nnls"`` the sum of squares of the same relative errors
            (:func:`scipy.optimize.nnls`).

        Returns
        -------
        PrandtlIshlinskii

        Notes
        -----
        Each loop is the second period of ``a sin(2 pi f t)`` from rest (the
        plays and h at 0): the steady loop, whose range ``R_a`` (µm) normalises
        its rows. The weights w >= 0 solve

            minimax:  min_w max_{a,k} |sum_i w_i p_i(u_a[k]) - v_a[k]| / R_a
            nnls:     min_w sum_{a,k} (sum_i w_i p_i(u_a[k]) - v_a[k])^2 / R_a^2

        with p_i the exact play outputs (:func:`play_exact`) and v = d_p u - h
        of the Bouc-Wen response. Thresholds stay uniform: on set 1 denser
        small thresholds or 4x more plays lower the worst error by < 0.1
        point (``docs/models.md``), because the floor is the PI class's
        congruent branches, not the resolution.
        """
        from scipy.optimize import linprog, nnls

        if method not in ("minimax", "nnls"):
            raise ValueError(f"method must be 'minimax' or 'nnls', got {method!r}")
        if int(n_operators) != n_operators or n_operators < 1:
            raise ValueError(f"n_operators must be a positive integer, got {n_operators!r}")
        if not u_max > 0.0:
            raise ValueError(f"u_max must be > 0 (V), got {u_max!r}")
        n_operators = int(n_operators)
        if amplitudes is None:
            amplitudes = u_max * FIT_AMPLITUDES
        thresholds = u_max * np.arange(n_operators) / n_operators
        rows, target = [], []
        for a in amplitudes:
            u, v = model_loop(params, a, frequency, samples_per_period)
            plays = np.column_stack([play_exact(u, r) for r in thresholds])
            steady = slice(u.size // 2, None)
            scale = 1.0 / np.ptp(v[steady])
            rows.append(scale * plays[steady])
            target.append(scale * v[steady])
        X, y = np.vstack(rows), np.concatenate(target)
        if method == "nnls":
            w, _ = nnls(X, y)
        else:
            # min t subject to -t <= X w - y <= t, w >= 0, t >= 0
            m, n = X.shape
            ones = np.ones((m, 1))
            res = linprog(np.r_[np.zeros(n), 1.0],
                          A_ub=np.block([[X, -ones], [-X, -ones]]), b_ub=np.r_[y, -y],
                          bounds=[(0.0, None)] * (n + 1), method="highs")
            if res.status != 0:
                raise RuntimeError(f"PI weight fit failed: {res.message}")
            w = np.maximum(res.x[:n], 0.0)
        return cls(thresholds=tuple(float(r) for r in thresholds),
                   weights=tuple(float(x) for x in w), tau=float(params.tau))


FIT_AMPLITUDES = np.array([1 / 8, 1 / 4, 3 / 8, 1 / 2, 2 / 3, 5 / 6, 1.0])
"""Default loop amplitudes of :meth:`PrandtlIshlinskii.approximating`, as fractions of ``u_max``."""


@njit(**INLINE)
def play_rate(p, u, u_dot, r):
    """Rate of one play operator of threshold ``r`` (V), V/s.

    ``p_dot = u_dot`` while the play is dragged (``u_dot > 0`` and
    ``u - p >= r``, or ``u_dot < 0`` and ``u - p <= -r``), else 0. The right-hand
    side jumps where the play engages; see ``docs/models.md`` for what the
    integrators make of it (an error of at most ``|u_dot| dt`` per switch).
    """
    d = u - p
    if (u_dot > 0.0 and d >= r) or (u_dot < 0.0 and d <= -r):
        return u_dot
    return 0.0


@njit(**ASSEMBLER)
def prandtl_ishlinskii_plant(z, u, u_dot, delta_x, delta_h, pk, lay, dz):
    """(P1), (P2) and (1b) of the state ``z`` into ``dz``; returns ``v = sum w_i p_i`` (µm).

    ``pk = [A, B, n, r_1..r_n, w_1..w_n]``; ``delta_h`` has no state here (refused by
    the wrappers)."""
    m0 = lay[L_M0]
    n = int(pk[PK_N_OP])
    # (1) every play (P1), the weighted sum (P2)
    v = 0.0
    for i in range(n):
        p = z[m0 + i]
        dz[m0 + i] = play_rate(p, u, u_dot, pk[3 + i])
        v += pk[3 + n + i] * p
    # (2) eq. (1b)
    dz[lay[L_X]] = K.stage_1b(z[lay[L_X]], v, delta_x, pk)
    return v


K.register_plant(PrandtlIshlinskii, prandtl_ishlinskii_plant, DK._plant_advance_pi)


def bouc_wen_loop(params, amplitude, frequency=0.1, samples_per_period=2000, periods=2):
    """(u, v = d_p u - h) of a Bouc-Wen set driven by ``amplitude sin(2 pi f t)`` from rest."""
    from .. import _kernels as K

    n = periods * samples_per_period
    t = np.linspace(0.0, periods / frequency, n + 1)
    u = amplitude * np.sin(2.0 * np.pi * frequency * t)
    out_x, out_h = np.empty(n + 1), np.empty(n + 1)
    K.plant_response(t, u, params.record(), 0.0, 0.0, 4, out_x, out_h)
    return u, params.d_p * u - out_h


def model_loop(params, amplitude, frequency=0.1, samples_per_period=2000, periods=2):
    """(u, v) of ``params`` driven by ``amplitude sin(2 pi f t)`` from rest.

    Parameters
    ----------
    params : BoucWen or PrandtlIshlinskii
    amplitude : float
        Voltage amplitude a (V).
    frequency : float
        f (Hz).
    samples_per_period, periods : int
        Sampling and length of the record.

    Returns
    -------
    u : ndarray
        Voltages (V), ``periods * samples_per_period + 1`` samples.
    v : ndarray
        Lumped input (µm): ``d_p u - h`` for Bouc-Wen, ``sum w_i p_i`` for PI.
    """
    if isinstance(params, PrandtlIshlinskii):
        n = periods * samples_per_period
        t = np.linspace(0.0, periods / frequency, n + 1)
        u = amplitude * np.sin(2.0 * np.pi * frequency * t)
        return u, params.response(u)[0]
    if not hasattr(params, "to_array"):
        raise TypeError(f"params must be a BoucWen or a PrandtlIshlinskii, got {type(params).__name__}")
    return bouc_wen_loop(params, amplitude, frequency, samples_per_period, periods)



def loop_error(model, params, amplitude, frequency=0.1, samples_per_period=2000, period=2):
    """Worst |v_model - v_params| over one period of ``amplitude sin(2 pi f t)`` from rest.

    Parameters
    ----------
    model, params : BoucWen or PrandtlIshlinskii
        The approximation and the model it approximates.
    amplitude : float
        Voltage amplitude (V).
    frequency : float
        Hz.
    samples_per_period : int
    period : {1, 2}
        2: the steady loop (the second period); 1: the first period (the
        initial loading curve and the first reversal).

    Returns
    -------
    float
        The worst error relative to the range (max - min) of ``params``'s
        steady loop: a fraction, not %.
    """
    u, v_ref = model_loop(params, amplitude, frequency, samples_per_period)
    _, v = model_loop(model, amplitude, frequency, samples_per_period)
    steady = slice(u.size // 2, None)
    part = steady if period == 2 else slice(0, u.size // 2 + 1)
    return float(np.max(np.abs(v - v_ref)[part]) / np.ptp(v_ref[steady]))


# Last step of the import: drop this module's cached kernels if its sources changed.
from .. import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
