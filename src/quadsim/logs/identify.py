"""System identification from a flight log: ``quadsim identify LOG --vehicle NAME --out FILE``.

From the logged motor commands u_i (0-1), the accelerometer's specific force f (body axes),
the gyroscope's rates ω and the estimated velocity v, with the mass m given, ordinary least
squares fits what the rigid-body equations make linear (the seed's eqs. (16) and (24) with the
loads of :mod:`quadsim.logs.actuation`):

- **thrust and its curve**, from m f_z = T Σ (c u_i² + (1 − c) u_i) = α Σ u_i² + β Σ u_i:
  the full thrust of one rotor T = α + β (N) and PX4's curve factor c = α / T
  (``THR_MDL_FAC``); with c fixed when the commands do not span enough to show it;
- **roll and pitch effectiveness**, from ṗ − (Iy − Iz)/Ix q r = (T / Ix) Σ y_i f_i + b and
  q̇ − (Iz − Ix)/Iy r p = (T / Iy) (−Σ x_i f_i) + b: with T, the moments of inertia Ix and
  Iy at the vehicle's lever arms (f_i the thrust fractions, b a constant: a centre of gravity
  off the centre, a trim);
- **yaw effectiveness**, from ṙ − (Ix − Iy)/Iz p q = (T k / Iz) Σ s_i f_i + b: the reaction
  torque per thrust k over Iz; Iz is kept (the log cannot separate it from k), so k, and the
  torque factor k × thrust_factor, are fitted;
- **linear drag** on body x and y, from m f_x = −D_x v_x + b (body-axis velocity), and
  likewise y;
- **the motors' time constant**, the first-order lag of their thrust, by the least residual
  of the thrust fit over a grid of lags (:func:`_lag`), when the commands are logged fast
  enough to show it (:data:`MOTOR_RATE_FOR_LAG`); else kept.

Every side of every equation goes through the same zero-phase low-pass filter (a linear
filter keeps a linear relation; it removes the gyroscope's noise from its derivative, and what
resampling slow motor samples leaves), and the airborne stretches' first and last
:data:`EDGE` seconds are dropped. The uncertainties are least squares' own, s² (XᵀX)⁻¹, inflated
for the residuals' autocorrelation (:func:`_ols`), and carried into the ratios (an inertia is
the thrust over an effectiveness) to first order. A parameter whose
uncertainty exceeds :data:`DETERMINED` of its value, or whose regressor never moved, is
**not determined**: it keeps the base vehicle's value, and the result says why.

The fit uses the first :data:`FIT_FRACTION` of the airborne samples; the rest is held out:
the model replay (:mod:`quadsim.logs.model_replay`) on it, with the base vehicle and with
the fitted one, is the validation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from quadsim.logs.actuation import Actuation
from quadsim.logs.logged_flight import LoggedFlight, px4_quad_x
from quadsim.logs.thrust_curve import thrust_fraction
from quadsim.physics.vehicles import Vehicle

#: The share of the airborne samples the fit uses, from the start; the rest validates it.
FIT_FRACTION = 0.7
#: The zero-phase low-pass filter's cut-off (Hz): at most this, and at most a quarter of the
#: motor commands' own logging rate.
CUTOFF = 10.0
#: Seconds dropped at each end of an airborne stretch (the filter's transients).
EDGE = 0.5
#: A parameter is not determined when its uncertainty exceeds this fraction of its value.
DETERMINED = 0.25
#: The curve factor c is not determined when its uncertainty exceeds this (c is in [0, 1]).
CURVE_DETERMINED = 0.15
#: The motor commands' rate (Hz) from which their time constant is fitted: five samples or
#: more over the slowest lag the grid holds, :data:`LAG_GRID`'s last.
MOTOR_RATE_FOR_LAG = 50.0
LAG_GRID = np.geomspace(0.002, 0.1, 40)


@dataclass(frozen=True)
class Estimate:
    """One identified parameter.

    Attributes
    ----------
    name : str
        The vehicle file's key (``"vehicle.Ix"``, ``"actuator.time_constant"``, ...).
    value : float
        The value the vehicle file gets: the fitted one, or the base vehicle's when not
        determined.
    fitted : float
        The least-squares value (NaN when not fitted).
    std : float
        Its bootstrap standard deviation (NaN when not fitted).
    base : float
        The base vehicle's value.
    determined : bool
        Whether the log determines it.
    reason : str
        How it was found, or why the log cannot determine it.
    """

    name: str
    value: float
    fitted: float
    std: float
    base: float
    determined: bool
    reason: str


@dataclass(frozen=True)
class Identification:
    """What :func:`identify` found."""

    estimates: dict
    curve: float
    mass: float
    fit_span: tuple
    held_out: np.ndarray = field(repr=False)
    samples: int = 0

    def value(self, name: str) -> float:
        """The value the vehicle file gets for ``name``."""
        return self.estimates[name].value


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True in ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return list(zip(edges[::2], edges[1::2], strict=True))


@dataclass(frozen=True)
class _Signals:
    """The filtered sides of the fitted equations on the usable samples (one row each)."""

    t: np.ndarray
    specific_force: np.ndarray  # (n, 3) m/s²
    rates: np.ndarray  # (n, 3) rad/s
    angular_acceleration: np.ndarray  # (n, 3) rad/s²
    body_velocity: np.ndarray  # (n, 3) m/s
    commands: np.ndarray  # (n, 2): Σ u_i², Σ u_i (lagged)
    fractions: np.ndarray  # (n, 4) at the chosen curve (lagged)


def _lagged(values: np.ndarray, tau: float, dt: float) -> np.ndarray:
    """A first-order lag of time constant ``tau`` (s) of each column (started at rest)."""
    if tau <= 0.0:
        return values
    a = math.exp(-dt / tau)
    return signal.lfilter([1.0 - a], [1.0, -a], values, axis=0, zi=None)


def _signals(flight: LoggedFlight, usable: np.ndarray, curve: float, tau: float, cutoff: float):
    """:class:`_Signals` of the usable stretches, each filtered on its own, edges dropped."""
    dt = flight.dt
    b, a = signal.butter(2, cutoff, fs=1.0 / dt)
    edge = max(1, round(EDGE / dt))
    body_velocity = flight.body_velocity
    u = flight.motors[:, :4]
    pieces = []
    for start, stop in _runs(usable):
        if stop - start <= 2 * edge + 15:
            continue
        part = slice(start, stop)
        commands = _lagged(np.column_stack([np.sum(u[part] ** 2, axis=1),
                                            np.sum(u[part], axis=1)]), tau, dt)  # fmt: skip
        fractions = _lagged(thrust_fraction(u[part], curve), tau, dt)
        raw = np.column_stack([flight.specific_force[part], flight.gyro[part],
                               body_velocity[part], commands, fractions])  # fmt: skip
        smooth = signal.filtfilt(b, a, raw, axis=0)
        acceleration = np.gradient(smooth[:, 3:6], dt, axis=0)
        keep = slice(edge, stop - start - edge)
        pieces.append((flight.t[part][keep], smooth[keep], acceleration[keep]))
    if not pieces:
        raise ValueError("identify: no airborne stretch long enough to fit (the state, the "
                         "IMU and the motors logged throughout)")  # fmt: skip
    t = np.concatenate([p[0] for p in pieces])
    smooth = np.concatenate([p[1] for p in pieces])
    return _Signals(
        t=t, specific_force=smooth[:, 0:3], rates=smooth[:, 3:6],
        angular_acceleration=np.concatenate([p[2] for p in pieces]),
        body_velocity=smooth[:, 6:9], commands=smooth[:, 9:11], fractions=smooth[:, 11:15],
    )  # fmt: skip


def _ols(design: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Least squares: the coefficients, their covariance and the residual's mean square.

    The covariance is s² (XᵀX)⁻¹ inflated for the residual's autocorrelation ρ_k (the filter
    and the model's misfit make neighbouring residuals alike) by 1 + 2 Σ ρ_k over the lags up
    to the first that is not positive: the variance of a mean of correlated samples.
    """
    coefficients, *_ = np.linalg.lstsq(design, target, rcond=None)
    residual = target - design @ coefficients
    n, k = design.shape
    variance = float(residual @ residual) / max(n - k, 1)
    centred = residual - residual.mean()
    spectrum = np.fft.rfft(centred, 2 * n)
    correlation = np.fft.irfft(spectrum * np.conj(spectrum))[:n]
    correlation = correlation / correlation[0] if correlation[0] > 0 else correlation
    positive = np.flatnonzero(correlation[1:] <= 0.0)
    last = positive[0] if positive.size else n - 1
    inflation = 1.0 + 2.0 * float(np.sum(correlation[1 : last + 1]))
    covariance = variance * inflation * np.linalg.pinv(design.T @ design)
    return coefficients, covariance, float(np.mean(residual**2)), inflation


@dataclass(frozen=True)
class _Fit:
    """The least-squares parameters (value, standard deviation) of the fitted equations."""

    full_thrust: tuple  # one rotor's thrust at full command (N)
    curve: tuple  # PX4's THR_MDL_FAC
    roll: tuple  # T / Ix (1/(kg m)): per metre of lever and unit fraction
    pitch: tuple  # T / Iy
    yaw: tuple  # T k / Iz (1/(kg m²))
    drag: tuple  # ((D_x, std), (D_y, std)) (N s/m)


def _fit(s: _Signals, mass: float, curve: float | None, act: Actuation, inertia: tuple) -> _Fit:
    """Fit every equation on ``s``; ``curve`` None fits the curve too."""
    target = mass * s.specific_force[:, 2]
    if curve is None:
        (alpha, beta), cov, *_ = _ols(s.commands, target)
        full = alpha + beta
        full_var = cov[0, 0] + cov[1, 1] + 2.0 * cov[0, 1]
        # c = α / (α + β): its gradient (β, −α) / T².
        grad = np.array([beta, -alpha]) / full**2
        fitted_curve = (alpha / full, math.sqrt(max(float(grad @ cov @ grad), 0.0)))
    else:
        total = np.sum(s.fractions, axis=1, keepdims=True)
        (full,), cov, *_ = _ols(total, target)
        full_var = cov[0, 0]
        fitted_curve = (curve, 0.0)
    lever = s.fractions @ act.lever_arms().T  # (n, 4): Σ f, Σ y f, −Σ x f, k Σ s f
    p, q, r = s.rates.T
    Ix, Iy, Iz = inertia
    gyroscopic = np.column_stack([(Iy - Iz) / Ix * q * r, (Iz - Ix) / Iy * r * p,
                                  (Ix - Iy) / Iz * p * q])  # fmt: skip
    wanted = s.angular_acceleration - gyroscopic
    ones = np.ones(s.t.size)
    gains = []
    for axis in range(3):
        # The yaw row's regressor per unit k: the sign sum alone (k is fitted within).
        regressor = lever[:, axis + 1] / (act.moment if axis == 2 else 1.0)
        coefficients, cov, *_ = _ols(np.column_stack([regressor, ones]), wanted[:, axis])
        gains.append((float(coefficients[0]), math.sqrt(cov[0, 0])))
    drag = []
    for axis in range(2):
        design = np.column_stack([-s.body_velocity[:, axis], ones])
        coefficients, cov, *_ = _ols(design, mass * s.specific_force[:, axis])
        drag.append((float(coefficients[0]), math.sqrt(cov[0, 0])))
    return _Fit((float(full), math.sqrt(max(full_var, 0.0))), fitted_curve, *gains, tuple(drag))


def _lag(flight: LoggedFlight, rows: np.ndarray, curve: float, cutoff: float, mass: float):
    """The motors' time constant (s) and its standard deviation: the least mean square of the
    thrust fit, m f_z against T Σ f_i lagged, over :data:`LAG_GRID`, refined by a parabola in
    log τ through the least and its neighbours; the deviation where the parabola rises by the
    mean square over the residual's effective number of samples (a Δχ² of 1)."""

    def mean_square(tau: float) -> tuple[float, float, int]:
        s = _signals(flight, rows, curve, tau, cutoff)
        total = np.sum(s.fractions, axis=1, keepdims=True)
        _, _, ms, inflation = _ols(total, mass * s.specific_force[:, 2])
        return ms, inflation, s.t.size

    values = [mean_square(tau) for tau in LAG_GRID]
    squares = np.array([v[0] for v in values])
    best = int(np.clip(np.argmin(squares), 1, LAG_GRID.size - 2))
    x = np.log(LAG_GRID[best - 1 : best + 2])
    a, b, _ = np.polyfit(x, squares[best - 1 : best + 2], 2)
    if a <= 0.0:  # no minimum inside the grid: the least grid point, its step as the spread
        tau = float(LAG_GRID[int(np.argmin(squares))])
        return tau, tau * float(LAG_GRID[1] / LAG_GRID[0] - 1.0)
    x0 = float(np.clip(-b / (2.0 * a), x[0], x[-1]))
    ms, inflation, n = values[best]
    spread_log = math.sqrt(ms * inflation / (n * a))
    return math.exp(x0), math.exp(x0) * spread_log


def identify(flight: LoggedFlight, base: Vehicle, *, mass: float | None = None,
             rotors: np.ndarray | None = None) -> Identification:  # fmt: skip
    """Fit what the log determines of the vehicle ``base`` (module docstring).

    Parameters
    ----------
    flight : LoggedFlight
        The log (:func:`quadsim.logs.logged_flight.read_logged_flight`).
    base : Vehicle
        The vehicle the fit starts from: its frame and arm length, the values the log does
        not determine, the inertia ratios of the gyroscopic terms.
    mass : float, optional
        The vehicle's mass (kg); default the base vehicle's.
    rotors : numpy.ndarray, optional
        The log's rotors (4, 3) (:func:`quadsim.logs.logged_flight.rotor_geometry`); default
        the log's own, else PX4's quad "x".

    Raises
    ------
    ValueError
        In one line: a log without four motors' commands or an accelerometer, no airborne
        stretch to fit, or a mass that is not positive.
    """
    if flight.motors.shape[1] < 4 or not np.isfinite(flight.motors[:, :4]).any():
        raise ValueError("identify: the log has no motor commands (actuator_motors or "
                         "actuator_outputs) for four motors")  # fmt: skip
    rotor_count = flight.parameters.get("CA_ROTOR_COUNT")
    if rotor_count is not None and rotor_count != 4:
        raise ValueError(f"identify: the log's vehicle has {rotor_count} rotors (CA_ROTOR_COUNT); "
                         "quadsim's vehicles have four")  # fmt: skip
    if not np.isfinite(flight.specific_force).any():
        raise ValueError("identify: the log has no accelerometer readings")
    params = base.params
    given_mass = mass is not None
    mass = params.mass if mass is None else float(mass)
    if not (math.isfinite(mass) and mass > 0.0):
        raise ValueError(f"identify: --mass must be positive, got {mass:g}")
    if rotors is None:
        rotors = flight.rotors if flight.rotors is not None else px4_quad_x(params.arm_length)
    log_curve = float(flight.parameters.get("THR_MDL_FAC", 0.0))
    act = Actuation.of_vehicle(base, rotors, log_curve)
    usable = flight.airborne.copy()
    for values in (flight.motors[:, :4], flight.specific_force, flight.gyro, flight.euler,
                   flight.velocity):  # fmt: skip
        usable &= np.all(np.isfinite(values), axis=1)
    airborne = np.flatnonzero(usable)
    if airborne.size < 2:
        raise ValueError("identify: the log has no airborne samples with the state, the IMU "
                         "and the motors")  # fmt: skip
    split = airborne[int(FIT_FRACTION * (airborne.size - 1))]
    fit_mask = usable & (np.arange(usable.size) <= split)
    held_out = usable & (np.arange(usable.size) > split)
    motor_rate = flight.motor_rate
    cutoff = min(CUTOFF, motor_rate / 4.0) if motor_rate else CUTOFF
    inertia = (params.Ix, params.Iy, params.Iz)
    base_tau = base.number("actuator", "time_constant")

    # The motors' lag first (it changes every regressor), then everything at that lag.
    lag_seen = motor_rate is not None and motor_rate >= MOTOR_RATE_FOR_LAG
    tau, tau_std = base_tau, math.nan
    if lag_seen:
        tau, tau_std = _lag(flight, fit_mask, log_curve, cutoff, mass)
    s = _signals(flight, fit_mask, log_curve, tau, cutoff)
    free = _fit(s, mass, None, act, inertia)
    curve_value, curve_std = free.curve
    curve_seen = curve_std <= CURVE_DETERMINED and 0.0 <= curve_value <= 1.0
    curve = curve_value if curve_seen else log_curve
    if not curve_seen:  # the thrust and the rest again, at the log's curve
        s = _signals(flight, fit_mask, curve, tau, cutoff)
        free = _fit(s, mass, curve, act, inertia)
    return _estimates(
        flight, base, free, mass=mass, given_mass=given_mass, curve=curve,
        curve_seen=curve_seen, curve_std=curve_std, log_curve=log_curve, tau=tau, tau_std=tau_std,
        lag_seen=lag_seen, motor_rate=motor_rate, held_out=held_out,
        fit_span=(float(s.t[0]), float(s.t[-1])), samples=s.t.size,
    )  # fmt: skip


def _estimates(flight, base, free, *, mass, given_mass, curve, curve_seen, curve_std, log_curve,
               tau, tau_std, lag_seen, motor_rate, held_out, fit_span, samples):  # fmt: skip
    """The :class:`Identification` of a fit."""
    params = base.params
    max_speed = base.number("actuator", "max_speed")
    estimates = {}

    def add(name, fitted, std, base_value, why_not=None, how=""):
        determined = (why_not is None and math.isfinite(fitted) and fitted > 0.0
                      and std <= DETERMINED * abs(fitted))  # fmt: skip
        if why_not is None and not determined:
            why_not = (f"fitted {fitted:.4g} ± {std:.2g}: more uncertain than {DETERMINED:.0%} "
                       "of its value (too little excitation in the log)")  # fmt: skip
        estimates[name] = Estimate(
            name=name, value=fitted if determined else base_value, fitted=fitted, std=std,
            base=base_value, determined=determined, reason=how if determined else why_not,
        )  # fmt: skip

    full, full_std = free.full_thrust
    if given_mass:
        add("vehicle.mass", mass, 0.0, params.mass, how="given to quadsim identify (--mass)")
    else:
        add(
            "vehicle.mass",
            math.nan,
            math.nan,
            params.mass,
            why_not="the base vehicle's, which the thrust was fitted with (give --mass)",
        )
    add("vehicle.thrust_factor", full / max_speed**2, full_std / max_speed**2,
        params.thrust_factor,
        how=f"full thrust per rotor {full:.4g} ± {full_std:.2g} N from m f_z, over "
            f"actuator.max_speed² = {max_speed:g}²")  # fmt: skip
    thrust = estimates["vehicle.thrust_factor"].value * max_speed**2
    # A ratio's standard deviation by the first-order propagation of its parts' relative ones.
    relative_thrust = full_std / full
    for (gain, gain_std), key, name in ((free.roll, "Ix", "roll"), (free.pitch, "Iy", "pitch")):
        moment = thrust / gain if gain > 0 else math.nan
        add(f"vehicle.{key}", moment, moment * math.hypot(relative_thrust, gain_std / gain),
            getattr(params, key),
            why_not=None if gain > 0 else f"its effectiveness T/{key} fits {gain:.3g} ± "
                    f"{gain_std:.2g}, not positive: no {name} excitation",
            how=f"effectiveness T/{key} = {gain:.4g} ± {gain_std:.2g} 1/(kg m) at the "
                f"vehicle's lever arms")  # fmt: skip
    # T k / Iz = the yaw effectiveness: k = it × Iz / T, and the torque factor d = k b.
    yaw, yaw_std = free.yaw
    b = estimates["vehicle.thrust_factor"].value
    torque = yaw * params.Iz / thrust * b
    add("vehicle.torque_factor", torque, abs(torque) * math.hypot(relative_thrust, yaw_std / yaw),
        params.torque_factor,
        why_not=None if torque > 0 else f"its effectiveness T k/Iz fits {yaw:.3g} ± "
                f"{yaw_std:.2g}, not positive: no yaw excitation, or the rotors' spin wrong",
        how=f"yaw effectiveness T k/Iz = {yaw:.4g} ± {yaw_std:.2g} 1/(kg m²) with Iz kept at "
            f"{params.Iz:.4g} kg m²")  # fmt: skip
    base_tau = base.number("actuator", "time_constant")
    if lag_seen:
        add("actuator.time_constant", tau, tau_std, base_tau,
            how=f"the least mean square of the thrust fit over lags from {LAG_GRID[0]:g} to "
                f"{LAG_GRID[-1]:g} s, refined by a parabola")  # fmt: skip
    else:
        shown = f"{motor_rate:.3g} Hz" if motor_rate else "an unknown rate"
        add("actuator.time_constant", math.nan, math.nan, base_tau,
            why_not=f"the motor commands are logged at {shown}, below {MOTOR_RATE_FOR_LAG:g} Hz: "
                    "a lag of some milliseconds cannot be seen between their samples")  # fmt: skip
    base_drag = base.number("aerodynamics", "linear_drag")
    for axis, (drag, drag_std) in enumerate(free.drag):
        add(
            f"aerodynamics.linear_drag[{axis}]",
            drag,
            drag_std,
            base_drag[axis],
            how="from m f against the body-axis velocity",
        )
    if curve_seen:
        how = f"fitted {curve:.3g} ± {curve_std:.2g} from m f_z against Σu² and Σu"
    else:
        how = (f"kept at the log's THR_MDL_FAC {log_curve:g}: the commands do not show the "
               f"curve (its fit is uncertain by ± {curve_std:.2g})")  # fmt: skip
    estimates["actuator.thrust_curve"] = Estimate(
        name="actuator.thrust_curve", value=curve, fitted=curve if curve_seen else math.nan,
        std=curve_std, base=log_curve, determined=curve_seen, reason=how,
    )  # fmt: skip
    return Identification(estimates=estimates, curve=curve, mass=mass, fit_span=fit_span,
                          held_out=held_out, samples=samples)  # fmt: skip
