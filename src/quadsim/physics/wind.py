"""Wind: a constant, steps, 1-cosine gusts and Dryden turbulence.

Velocities are Earth-frame (z up) in m/s and are the velocity of the air: a
wind of (+1, 0, 0) blows towards +x.

The deterministic part (constant, steps, gusts) travels to compiled code as one
float64 event table, one row per event, evaluated by
:func:`deterministic_wind`. Turbulence is a stochastic state of six floats (two
per axis) advanced by :func:`dryden_step`, the exact discretisation of the
Dryden forming filters, with draws from :mod:`quadsim._jit.rng`: sample k of a run
depends only on (seed, k), not on the run's length or on other streams.

Dryden model (MIL-F-8785C) and its simplification here
------------------------------------------------------
The specification defines the longitudinal (u), lateral (v) and vertical (w)
components along the flight path, with spatial frequencies converted to time
frequencies through the airspeed V (Taylor's frozen-field hypothesis). Here
they are applied along the Earth x (u), y (v) and z (w) axes at a fixed,
user-given airspeed: adequate for a hovering or slowly manoeuvring vehicle,
where the flight path has no preferred direction and V is a nominal
relative-air speed, but not a rotation of the gust field into the wind frame.

With T = L / V, the one-sided power spectral densities in time frequency
omega (rad/s), each integrating over (0, inf) to sigma^2, are::

    Phi_u(omega) = sigma_u^2 (2 L_u / (pi V)) / (1 + (T_u omega)^2)
    Phi_v(omega) = sigma_v^2 (L_v / (pi V)) (1 + 3 (T_v omega)^2) / (1 + (T_v omega)^2)^2

and Phi_w has the form of Phi_v. The forming filters
H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + T_u s) and
H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) T_v s) / (1 + T_v s)^2 give
Phi = |H(j omega)|^2 when driven by white noise of unit one-sided PSD in
rad/s, i.e. of covariance E[n(t) n(t')] = pi delta(t - t'); the factor pi is
the difference between that convention and unit-intensity white noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral
from typing import ClassVar, NamedTuple

import numpy as np
from numba import njit

from quadsim._jit.rng import normal_pair, stream_key
from quadsim._util.declare import INT64_LIMIT, Declared, param
from quadsim._util.validation import require_float

#: Event-table kind codes (column 0 of :meth:`Wind.event_table`).
WIND_CONSTANT = 0
WIND_STEP = 1
WIND_GUST = 2
#: Columns of the event table.
EVENT_COLUMNS = ("kind", "t0", "duration", "ax", "ay", "az")
N_EVENT_COLUMNS = 6
#: Stream id of turbulence draws in :func:`quadsim._jit.rng.stream_key`.
TURBULENCE_STREAM = 0
#: Number of floats of the turbulence state (two per axis u, v, w).
N_DRYDEN_STATE = 6
#: rng pair counters used by :func:`dryden_initial` (0, 1, 2); step k uses
#: ``DRYDEN_FIRST_STEP_COUNTER + 3 k`` to ``DRYDEN_FIRST_STEP_COUNTER + 3 k + 2``.
DRYDEN_FIRST_STEP_COUNTER = 3

_AXES = ("x", "y", "z")
_DRYDEN_AXES = ("u", "v", "w")


# --- Description of the wind ---------------------------------------------------
# Each field is declared once (quadsim._util.declare.param): its unit, range and line of
# doc give the checks below, the scenario schema's [wind] table, its JSON Schema and docs.
@dataclass(frozen=True)
class WindStep(Declared):
    """A step in wind velocity: from ``time`` on, ``velocity`` is added.

    Parameters
    ----------
    time : float
        Time of the step (s); the step is active for t >= time.
    velocity : tuple of float
        Earth-frame velocity added (m/s), (x, y, z).

    Raises
    ------
    ValueError
        If a value is not finite; the message names it.
    """

    prefix: ClassVar[str] = "WindStep"

    time: float = param(doc="time of the step", unit="s", required=True)
    velocity: tuple[float, float, float] = param(
        doc="velocity added", unit="m/s", kind="vector", labels=_AXES, required=True
    )


@dataclass(frozen=True)
class WindGust(Declared):
    """A 1-cosine gust: v(t) = A/2 (1 - cos(2 pi (t - start) / duration)) during the gust.

    The gust is zero outside [start, start + duration] and peaks at A at
    mid-duration; velocity and its slope are continuous at both ends.

    Parameters
    ----------
    start : float
        Start time (s).
    duration : float
        Length of the gust (s), > 0.
    amplitude : tuple of float
        Earth-frame peak velocity A (m/s), (x, y, z).

    Raises
    ------
    ValueError
        If a value is not finite or ``duration`` is not positive; the message names it.
    """

    prefix: ClassVar[str] = "WindGust"

    start: float = param(doc="start of the gust", unit="s", required=True)
    duration: float = param(doc="length of the gust", unit="s", positive=True, required=True)
    amplitude: tuple[float, float, float] = param(
        doc="peak velocity A, at mid-gust", unit="m/s", kind="vector", labels=_AXES,
        required=True,
    )  # fmt: skip


@dataclass(frozen=True)
class DrydenTurbulence(Declared):
    """Dryden turbulence (MIL-F-8785C forms) along the Earth x, y, z axes.

    See the module docstring for the spectra and for the simplification of
    applying the flight-path components u, v, w along fixed Earth axes.

    Parameters
    ----------
    sigma : tuple of float
        Standard deviations (sigma_u, sigma_v, sigma_w) along x, y, z (m/s), >= 0;
        0 switches an axis off.
    length_scale : tuple of float
        Scale lengths (L_u, L_v, L_w) (m), > 0.
    airspeed : float
        Airspeed V converting scale lengths to correlation times T = L / V (m/s), > 0.
    seed : int
        Seed of the turbulence stream, 0 <= seed < 2^63 (the compiled loop
        carries it as a signed 64-bit integer).

    Raises
    ------
    ValueError
        If a value is out of range or not finite; the message names it.
    """

    prefix: ClassVar[str] = "DrydenTurbulence"

    sigma: tuple[float, float, float] = param(
        doc="standard deviations; 0 switches an axis off", unit="m/s", kind="vector",
        labels=_DRYDEN_AXES, low=0.0, required=True,
    )  # fmt: skip
    length_scale: tuple[float, float, float] = param(
        doc="scale lengths L", unit="m", kind="vector", labels=_DRYDEN_AXES, positive=True,
        required=True,
    )  # fmt: skip
    airspeed: float = param(
        doc="airspeed V; correlation times L / V", unit="m/s", positive=True, required=True
    )
    seed: int = param(
        0, doc="the same seed gives the same flight bit for bit", kind="integer", low=0,
        high=INT64_LIMIT, high_open=True,
    )  # fmt: skip

    @property
    def time_constants(self) -> tuple[float, float, float]:
        """Correlation times T = L / V of the three axes (s)."""
        return tuple(length / self.airspeed for length in self.length_scale)

    @property
    def key(self) -> np.uint64:
        """Key of the turbulence stream, ``rng.stream_key(seed, TURBULENCE_STREAM)``."""
        return np.uint64(stream_key(np.uint64(self.seed), TURBULENCE_STREAM))


@dataclass(frozen=True)
class Wind(Declared):
    """Total wind: a constant plus steps plus gusts plus optional turbulence.

    Parameters
    ----------
    constant : tuple of float
        Earth-frame constant wind (m/s), (x, y, z).
    steps : tuple of WindStep
        Velocity steps, added together.
    gusts : tuple of WindGust
        1-cosine gusts, added together.
    turbulence : DrydenTurbulence or None
        Stochastic part, or None for none.

    Raises
    ------
    ValueError
        For a non-finite constant or an entry of the wrong type; the message names it.
    """

    prefix: ClassVar[str] = "Wind"
    doc: ClassVar[str] = "air velocity in the Earth frame, z up"

    constant: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), doc="steady wind", unit="m/s", kind="vector", labels=_AXES
    )
    steps: tuple[WindStep, ...] = param(
        (), doc="a wind step, added from its time on", kind="tables", item=WindStep, name="step"
    )
    gusts: tuple[WindGust, ...] = param(
        (), doc="a 1 \N{MINUS SIGN} cos gust", kind="tables", item=WindGust, name="gust"
    )
    turbulence: DrydenTurbulence | None = param(
        None, doc="Dryden turbulence along the Earth x, y, z axes", kind="table",
        item=DrydenTurbulence,
    )  # fmt: skip

    def event_table(self) -> np.ndarray:
        """The deterministic part as rows [kind, t0, duration, ax, ay, az] for compiled code.

        Kinds are :data:`WIND_CONSTANT` (t0 and duration 0), :data:`WIND_STEP`
        (duration 0) and :data:`WIND_GUST`. A zero constant wind has no row.

        Returns
        -------
        numpy.ndarray
            float64, shape (n_events, 6); (0, 6) when there is no event.
        """
        rows = []
        if any(self.constant):
            rows.append((WIND_CONSTANT, 0.0, 0.0, *self.constant))
        rows.extend((WIND_STEP, s.time, 0.0, *s.velocity) for s in self.steps)
        rows.extend((WIND_GUST, g.start, g.duration, *g.amplitude) for g in self.gusts)
        return np.array(rows, dtype=np.float64).reshape(len(rows), N_EVENT_COLUMNS)

    @classmethod
    def from_event_table(
        cls, table: np.ndarray, turbulence: DrydenTurbulence | None = None
    ) -> Wind:
        """Rebuild a wind from :meth:`event_table` rows (constant rows are summed).

        Raises
        ------
        ValueError
            For a table of the wrong shape or an unknown kind code.
        """
        table = np.asarray(table, dtype=np.float64)
        if table.ndim != 2 or table.shape[1] != N_EVENT_COLUMNS:
            raise ValueError(f"event table must have shape (n, 6), got {table.shape}")
        constant = np.zeros(3)
        steps, gusts = [], []
        for i, (kind, t0, duration, *amplitude) in enumerate(table.tolist()):
            if kind == WIND_CONSTANT:
                constant += amplitude
            elif kind == WIND_STEP:
                steps.append(WindStep(t0, tuple(amplitude)))
            elif kind == WIND_GUST:
                gusts.append(WindGust(t0, duration, tuple(amplitude)))
            else:
                raise ValueError(f"event table row {i}: unknown kind {kind!r}")
        return cls(tuple(constant.tolist()), tuple(steps), tuple(gusts), turbulence)


# --- Deterministic wind, compiled ----------------------------------------------
@njit(cache=True, inline="always")
def deterministic_wind(events, t):
    """Sum of the event-table rows at time t: constant, steps and gusts (m/s).

    Parameters
    ----------
    events : numpy.ndarray
        Table of :meth:`Wind.event_table`, shape (n_events, 6).
    t : float
        Time (s).

    Returns
    -------
    tuple of float
        (wx, wy, wz), Earth frame.
    """
    wx = 0.0
    wy = 0.0
    wz = 0.0
    for i in range(events.shape[0]):
        kind = events[i, 0]
        t0 = events[i, 1]
        factor = 0.0
        if kind == WIND_CONSTANT:
            factor = 1.0
        elif kind == WIND_STEP:
            if t >= t0:
                factor = 1.0
        elif kind == WIND_GUST:
            duration = events[i, 2]
            if t0 <= t <= t0 + duration:
                factor = 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - t0) / duration))
        wx += factor * events[i, 3]
        wy += factor * events[i, 4]
        wz += factor * events[i, 5]
    return wx, wy, wz


# --- Dryden forming filters as linear systems ------------------------------------
class DrydenStateSpace(NamedTuple):
    """Continuous forming filters s' = a s + b n, y = c s, n unit-intensity white noise.

    Every axis is a cascade of two first-order lags with time constant T: the
    first state is sqrt-scaled white noise through 1/(1 + T s), the second is
    the first through 1/(1 + T s) again. The u output reads the first state
    only (the second is computed but unused); v and w combine both as
    sqrt(3) x1 + (1 - sqrt(3)) x2, the partial fractions of
    (1 + sqrt(3) T s) / (1 + T s)^2. States are in m/s and of order sigma, so
    the matrices stay well scaled for any T.

    Attributes
    ----------
    a : numpy.ndarray
        (3, 2, 2) state matrices (1/s).
    b : numpy.ndarray
        (3, 2) noise inputs (m/s per sqrt(s)); sigma enters here, so sigma = 0
        gives zero noise.
    c : numpy.ndarray
        (3, 2) outputs (dimensionless).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray


class DrydenArrays(NamedTuple):
    """Exact discretisation of the forming filters at one step size, per axis u, v, w.

    Attributes
    ----------
    phi : numpy.ndarray
        (3, 2, 2) transitions exp(a dt).
    chol : numpy.ndarray
        (3, 2, 2) lower Cholesky factors of the step noise covariance Q_d.
    c : numpy.ndarray
        (3, 2) outputs, as in :class:`DrydenStateSpace`.
    p_inf_chol : numpy.ndarray
        (3, 2, 2) lower Cholesky factors of the stationary covariance P_inf,
        the solution of P = phi P phi^T + Q_d.
    """

    phi: np.ndarray
    chol: np.ndarray
    c: np.ndarray
    p_inf_chol: np.ndarray


def dryden_state_space(turbulence: DrydenTurbulence) -> DrydenStateSpace:
    """The continuous forming filters of ``turbulence`` (see :class:`DrydenStateSpace`).

    With unit-intensity white noise w, the input gains are sqrt(pi) H's gains
    (see the module docstring): x1' = (-x1 + beta T w) / T with
    beta = sigma sqrt(2 / T) for u (so H = sigma sqrt(2 T / pi) / (1 + T s)
    times sqrt(pi)) and beta = sigma / sqrt(T) for v and w.
    """
    a = np.zeros((3, 2, 2))
    b = np.zeros((3, 2))
    c = np.zeros((3, 2))
    sqrt3 = math.sqrt(3.0)
    for i, (sigma, tau) in enumerate(zip(turbulence.sigma, turbulence.time_constants, strict=True)):
        a[i] = [[-1.0 / tau, 0.0], [1.0 / tau, -1.0 / tau]]
        if i == 0:
            b[i, 0] = sigma * math.sqrt(2.0 / tau)
            c[i] = [1.0, 0.0]
        else:
            b[i, 0] = sigma / math.sqrt(tau)
            c[i] = [sqrt3, 1.0 - sqrt3]
    return DrydenStateSpace(a, b, c)


def expm(matrix: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with a Taylor series.

    The matrix is scaled by 2^-s until its 1-norm is at most 1/2, where 20
    Taylor terms leave a truncation error below 1e-25 relative, then squared s
    times. Meant for the small, well-conditioned matrices of this module
    (scipy is not a runtime dependency).

    Parameters
    ----------
    matrix : numpy.ndarray
        Square matrix.

    Returns
    -------
    numpy.ndarray
        exp(matrix).
    """
    matrix = np.asarray(matrix, dtype=np.float64)
    norm = np.abs(matrix).sum(axis=0).max() if matrix.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    scaled = matrix / 2.0**squarings
    result = np.eye(matrix.shape[0])
    term = np.eye(matrix.shape[0])
    for k in range(1, 21):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def _psd_cholesky_2x2(q: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of a symmetric positive semidefinite 2x2 matrix.

    Unlike ``numpy.linalg.cholesky`` it accepts singular matrices (an axis with
    sigma = 0 has Q_d = P_inf = 0): a zero pivot gives a zero column.
    """
    l00 = math.sqrt(q[0, 0]) if q[0, 0] > 0.0 else 0.0
    l10 = q[1, 0] / l00 if l00 > 0.0 else 0.0
    l11 = math.sqrt(max(q[1, 1] - l10 * l10, 0.0))
    return np.array([[l00, 0.0], [l10, l11]])


def _discrete_lyapunov_2x2(phi: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Solve P = phi P phi^T + q by vectorisation: (I - phi (x) phi) vec(P) = vec(q)."""
    p = np.linalg.solve(np.eye(4) - np.kron(phi, phi), q.reshape(4)).reshape(2, 2)
    return 0.5 * (p + p.T)


def dryden_discretisation(turbulence: DrydenTurbulence, dt: float) -> DrydenArrays:
    """Exact discretisation of the Dryden forming filters at step ``dt``.

    The step noise covariance Q_d = int_0^dt e^{a t} b b^T e^{a^T t} dt comes
    from Van Loan's method (IEEE TAC 23(3), 1978): with
    M = [[-a, b b^T], [0, a^T]] dt and E = exp(M), phi = E22^T and
    Q_d = phi E12. Sampling the continuous process every dt is then exact: the
    discrete series has the continuous autocovariance at the lags k dt, with
    no discretisation error.

    Parameters
    ----------
    turbulence : DrydenTurbulence
        The model.
    dt : float
        Step size (s), > 0.

    Returns
    -------
    DrydenArrays
        Transitions, noise and stationary Cholesky factors and outputs.

    Raises
    ------
    ValueError
        If ``dt`` is not positive and finite.
    """
    dt = require_float("dt", dt, positive=True)
    model = dryden_state_space(turbulence)
    phi = np.zeros((3, 2, 2))
    chol = np.zeros((3, 2, 2))
    p_inf_chol = np.zeros((3, 2, 2))
    for i in range(3):
        a = model.a[i]
        bbt = np.outer(model.b[i], model.b[i])
        van_loan = np.zeros((4, 4))
        van_loan[:2, :2] = -a
        van_loan[:2, 2:] = bbt
        van_loan[2:, 2:] = a.T
        e = expm(van_loan * dt)
        phi[i] = e[2:, 2:].T
        q = phi[i] @ e[:2, 2:]
        q = 0.5 * (q + q.T)
        chol[i] = _psd_cholesky_2x2(q)
        p_inf_chol[i] = _psd_cholesky_2x2(_discrete_lyapunov_2x2(phi[i], q))
    return DrydenArrays(phi, chol, model.c.copy(), p_inf_chol)


def dryden_psd(turbulence: DrydenTurbulence, omega) -> np.ndarray:
    """One-sided Dryden PSDs of the model (module docstring), ((m/s)^2 per rad/s).

    Parameters
    ----------
    turbulence : DrydenTurbulence
        The model.
    omega : array_like
        Time frequencies (rad/s), >= 0.

    Returns
    -------
    numpy.ndarray
        Shape (3, len(omega)): Phi_u, Phi_v, Phi_w.
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=np.float64))
    out = np.empty((3, omega.size))
    for i, (sigma, tau) in enumerate(zip(turbulence.sigma, turbulence.time_constants, strict=True)):
        x2 = (tau * omega) ** 2
        if i == 0:
            out[i] = sigma**2 * (2.0 * tau / math.pi) / (1.0 + x2)
        else:
            out[i] = sigma**2 * (tau / math.pi) * (1.0 + 3.0 * x2) / (1.0 + x2) ** 2
    return out


# --- Turbulence, compiled --------------------------------------------------------
@njit(cache=True, inline="always")
def _axis_map(s0, s1, m, i):
    """``m[i] @ (s0, s1)`` for a (3, 2, 2) array ``m``, by scalar indexing."""
    return m[i, 0, 0] * s0 + m[i, 0, 1] * s1, m[i, 1, 0] * s0 + m[i, 1, 1] * s1


@njit(cache=True, inline="always")
def _axis_step(s0, s1, phi, chol, i, n0, n1):
    """One axis of s_{k+1} = phi s_k + chol n_k."""
    a0, a1 = _axis_map(s0, s1, phi, i)
    b0, b1 = _axis_map(n0, n1, chol, i)
    return a0 + b0, a1 + b1


@njit(cache=True, inline="always")
def dryden_initial(p_inf_chol, key):
    """A draw of the turbulence state from its stationary distribution.

    Starting in the stationary distribution means there is no start-up
    transient: the series is statistically the same at every sample.

    Parameters
    ----------
    p_inf_chol : numpy.ndarray
        (3, 2, 2) :attr:`DrydenArrays.p_inf_chol`.
    key : numpy.uint64
        Turbulence stream key (:attr:`DrydenTurbulence.key`).

    Returns
    -------
    tuple of float
        The 6-float state (u1, u2, v1, v2, w1, w2) (m/s); axis i uses the
        rng normal pair with counter i (counters 0, 1, 2).
    """
    n0, n1 = normal_pair(key, 0)
    u0, u1 = _axis_map(n0, n1, p_inf_chol, 0)
    n0, n1 = normal_pair(key, 1)
    v0, v1 = _axis_map(n0, n1, p_inf_chol, 1)
    n0, n1 = normal_pair(key, 2)
    w0, w1 = _axis_map(n0, n1, p_inf_chol, 2)
    return u0, u1, v0, v1, w0, w1


@njit(cache=True, inline="always")
def dryden_step(state, phi, chol, key, k):
    """Advance the turbulence state by one exact-discretisation step.

    Parameters
    ----------
    state : tuple of float
        The 6-float state at step k.
    phi, chol : numpy.ndarray
        (3, 2, 2) :attr:`DrydenArrays.phi` and :attr:`DrydenArrays.chol`.
    key : numpy.uint64
        Turbulence stream key.
    k : int
        Index of the step, >= 0 (from state k to state k + 1). Axis i uses the
        rng normal pair with counter 3 + 3 k + i, so the draws of step k are a
        pure function of (key, k) and never reuse those of :func:`dryden_initial`.

    Returns
    -------
    tuple of float
        The state at step k + 1.
    """
    base = DRYDEN_FIRST_STEP_COUNTER + 3 * k
    n0, n1 = normal_pair(key, base)
    u0, u1 = _axis_step(state[0], state[1], phi, chol, 0, n0, n1)
    n0, n1 = normal_pair(key, base + 1)
    v0, v1 = _axis_step(state[2], state[3], phi, chol, 1, n0, n1)
    n0, n1 = normal_pair(key, base + 2)
    w0, w1 = _axis_step(state[4], state[5], phi, chol, 2, n0, n1)
    return u0, u1, v0, v1, w0, w1


@njit(cache=True, inline="always")
def dryden_output(state, c):
    """Turbulence velocity (gu, gv, gw) along Earth x, y, z (m/s) from the 6-float state.

    Parameters
    ----------
    state : tuple of float
        The 6-float state.
    c : numpy.ndarray
        (3, 2) :attr:`DrydenArrays.c`.
    """
    return (
        c[0, 0] * state[0] + c[0, 1] * state[1],
        c[1, 0] * state[2] + c[1, 1] * state[3],
        c[2, 0] * state[4] + c[2, 1] * state[5],
    )


@njit(cache=True)
def dryden_fill(phi, chol, p_inf_chol, c, key, out):
    """Fill ``out`` (n, 3) with turbulence samples 0 .. n - 1, sample k at time k dt.

    Sample 0 is the stationary draw of :func:`dryden_initial`; sample k + 1
    follows from sample k by :func:`dryden_step` with step index k.
    """
    state = dryden_initial(p_inf_chol, key)
    n = out.shape[0]
    for k in range(n):
        gu, gv, gw = dryden_output(state, c)
        out[k, 0] = gu
        out[k, 1] = gv
        out[k, 2] = gw
        state = dryden_step(state, phi, chol, key, k)


def dryden_series(turbulence: DrydenTurbulence, dt: float, n: int) -> np.ndarray:
    """Turbulence velocity at t = 0, dt, ..., (n - 1) dt (m/s).

    Parameters
    ----------
    turbulence : DrydenTurbulence
        The model and its seed.
    dt : float
        Sample interval (s), > 0.
    n : int
        Number of samples, >= 0.

    Returns
    -------
    numpy.ndarray
        Shape (n, 3): gu, gv, gw along Earth x, y, z. Sample k depends only on
        (seed, k, the model, dt), not on ``n``.
    """
    if isinstance(n, bool) or not isinstance(n, Integral) or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    arrays = dryden_discretisation(turbulence, dt)
    out = np.empty((int(n), 3))
    dryden_fill(arrays.phi, arrays.chol, arrays.p_inf_chol, arrays.c, turbulence.key, out)
    return out
