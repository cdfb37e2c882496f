"""The result of one simulated flight: named channels, status, CSV output."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from quadsim._jit import layout
from quadsim._jit.status import Status
from quadsim._util.files import atomic_open

#: Motor-speed column names, in rotor order.
MOTOR_NAMES = ("w1", "w2", "w3", "w4")
#: The columns of the seed reproduction's ``trajectory.csv``.
SEED_CSV_COLUMNS = (
    "t",
    *layout.STATE_NAMES,
    *layout.INPUT_NAMES,
    *MOTOR_NAMES,
    *layout.SETPOINT_NAMES,
)
#: Quaternion column names, scalar first.
QUATERNION_NAMES = ("qw", "qx", "qy", "qz")
#: Further columns of the extended model.
EXTRA_CSV_COLUMNS = (
    *QUATERNION_NAMES,
    "U1_applied", "U2_applied", "U3_applied", "U4_applied",
    "w1_sq", "w2_sq", "w3_sq", "w4_sq",
    "wind_x", "wind_y", "wind_z",
    "saturated",
)  # fmt: skip
#: Every column of :meth:`SimulationResult.table` that every flight has.
CSV_COLUMNS = SEED_CSV_COLUMNS + EXTRA_CSV_COLUMNS
#: The position reference of a tracking flight (m), after :data:`CSV_COLUMNS`.
REFERENCE_CSV_COLUMNS = ("x_ref", "y_ref", "z_ref")

#: Log column of each named channel other than t and the setpoints.
_LOG_COLUMN = (
    *((name, i) for i, name in enumerate(layout.STATE_NAMES)),
    *((name, layout.LOG_U + i) for i, name in enumerate(layout.INPUT_NAMES)),
    *((name, layout.LOG_W + i) for i, name in enumerate(MOTOR_NAMES)),
    *((f"U{i + 1}_applied", layout.LOG_U_APPLIED + i) for i in range(4)),
    *((f"w{i + 1}_sq", layout.LOG_W_SQ + i) for i in range(4)),
    *((f"wind_{axis}", layout.LOG_WIND + i) for i, axis in enumerate("xyz")),
    ("saturated", layout.LOG_SATURATED),
)

#: Rows of ``trajectory.csv`` turned into text at a time.
_CSV_BLOCK = 4096
#: Values of :attr:`SimulationResult.status`: labels of :class:`quadsim._jit.status.Status`.
STATUS_SUCCESS = Status.SUCCESS.label
STATUS_NONFINITE = Status.NONFINITE.label
STATUS_GIMBAL_LOCK = Status.GIMBAL_LOCK.label
STATUS_LANDED = Status.LANDED.label
STATUS_CRASHED = Status.CRASHED.label


@dataclass(frozen=True)
class MotorInfeasibility:
    """Where the controller asked one rotor for a negative squared speed.

    Attributes
    ----------
    motor : int
        Rotor number, 1 to 4.
    samples : int
        Number of samples with w^2 < 0.
    first_time : float
        Time of the first such sample (s).
    """

    motor: int
    samples: int
    first_time: float


@dataclass(frozen=True)
class Saturation:
    """When and for how long the rotor allocation had to cut the request.

    Attributes
    ----------
    samples : int
        Number of samples flown with a saturated allocation.
    duration : float
        Their total duration (s), samples times the step.
    first_time : float
        Time of the first saturated sample (s); NaN if none.
    intervals : int
        Number of separate saturated stretches.
    """

    samples: int
    duration: float
    first_time: float
    intervals: int


def find_motor_infeasibility(t: np.ndarray, motor_speed_sq: np.ndarray):
    """Return a :class:`MotorInfeasibility` for each rotor asked for w^2 < 0.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times (s), shape (n,).
    motor_speed_sq : numpy.ndarray
        Squared rotor speeds (rad^2/s^2), shape (n, rotors).
    """
    found = []
    for i in range(motor_speed_sq.shape[1]):
        negative = np.flatnonzero(motor_speed_sq[:, i] < 0.0)
        if negative.size:
            found.append(MotorInfeasibility(i + 1, int(negative.size), float(t[negative[0]])))
    return tuple(found)


def find_saturation(t: np.ndarray, saturated: np.ndarray) -> Saturation:
    """Summarise a per-sample saturation flag."""
    flags = np.asarray(saturated, dtype=bool)
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    starts = np.flatnonzero(flags & ~np.concatenate(([False], flags[:-1])))
    return Saturation(
        samples=int(flags.sum()),
        duration=float(flags.sum()) * dt,
        first_time=float(t[starts[0]]) if starts.size else float("nan"),
        intervals=int(starts.size),
    )


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Time histories of one flight.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times (s), shape (n,).
    log : numpy.ndarray
        Everything logged per sample, shape (n, layout.N_LOG); read it through
        the properties or by channel name (``result["z"]``).
    setpoints : numpy.ndarray
        z (m), phi, theta, psi (rad) desired, shape (n, 4); zero in open loop.
    status : str
        The :attr:`~quadsim._jit.status.Status.label` of how the flight ended
        (:class:`~quadsim._jit.status.Status` says what each means): ``"success"``,
        or ``"nonfinite"``, ``"gimbal_lock"``, ``"landed"``, ``"crashed"``, when
        the arrays end at the last valid sample.
    message : str
        What happened, in words: on failure the time and the state concerned;
        on success infeasible rotor-speed requests and saturation.
    preset : str
        Name of the configuration flown.
    attitude : str
        The body flown, "euler" or "quaternion".
    record_every : int
        The arrays hold every this many samples flown, from sample 0 (1: all).
    samples : int or None
        Samples flown validly (None: those of ``t``).
    accumulated : numpy.ndarray or None
        With ``record_every > 1``: the step-metric accumulators of every sample
        flown (:mod:`quadsim.engine.accumulators`, N_ACCUMULATOR_SINGLE rows), from
        which :func:`quadsim.analysis.measure.fly` measures the flight; else None.
    reference : numpy.ndarray or None
        A tracking flight's position reference (x, y, z) at the logged samples
        (m), shape (n, 3): the rows of the trajectory's reference table the
        controller read. None for the other controllers.
    touchdown : tuple of float or None
        ``(time, speed)`` of the touchdown that ended a ``"landed"`` or
        ``"crashed"`` flight: when (s) and how fast it was descending (m/s,
        to 1e-9 m/s). None for any other end.
    sensors : dict of numpy.ndarray or None
        The onboard sensors' readings (``[sensors.imu]`` and the like), by column:
        ``t`` (s), then ``accel_x`` .. ``accel_z`` (m/s²), ``gyro_x`` .. (rad/s),
        ``baro_z`` (m), ``mag_x`` .. (µT), ``gps_x`` .. (m), ``gps_v_x`` .. (m/s),
        ``mocap_x`` .. (m), ``mocap_q_w`` .. ``mocap_q_z``, ``range`` (m), of the sensors
        fitted, one row per sample of the fastest (NaN where a sensor did not sample;
        :mod:`quadsim.physics.sensors`). None when none is fitted.
    estimate : dict of numpy.ndarray or None
        A flight on an estimator's estimate (``[estimator]``): at each IMU sample, by
        column (:data:`quadsim.engine.estimating.ESTIMATE_COLUMNS`), the time, the
        estimate, its error against the truth (truth - estimate: position, velocity and
        the attitude's rotation vector) and that error's covariance. None on the truth.
    """

    t: np.ndarray
    log: np.ndarray
    setpoints: np.ndarray
    status: str
    message: str
    preset: str
    attitude: str = "euler"
    record_every: int = 1
    samples: int | None = None
    accumulated: np.ndarray | None = None
    reference: np.ndarray | None = None
    touchdown: tuple[float, float] | None = None
    sensors: dict | None = None
    estimate: dict | None = None

    @property
    def columns(self) -> tuple[str, ...]:
        """Every channel this flight has: :data:`CSV_COLUMNS`, then for a tracking
        flight :data:`REFERENCE_CSV_COLUMNS`; the default of :meth:`to_csv`."""
        if self.reference is None:
            return CSV_COLUMNS
        return CSV_COLUMNS + REFERENCE_CSV_COLUMNS

    @property
    def success(self) -> bool:
        """True if the flight ran to its end."""
        return self.status == STATUS_SUCCESS

    @property
    def states(self) -> np.ndarray:
        """The state in Euler-angle form, shape (n, 12), columns layout.STATE_NAMES.

        For the quaternion body the angles are derived from the quaternion,
        roll and yaw kept continuous.
        """
        return self.log[:, : layout.N_STATE]

    @property
    def inputs(self) -> np.ndarray:
        """U1 (N), U2, U3, U4 (N m) as the controller commanded them, shape (n, 4)."""
        return self.log[:, layout.LOG_U : layout.LOG_U + 4]

    @property
    def applied_inputs(self) -> np.ndarray:
        """U1..U4 the actuator produced, shape (n, 4): equal to ``inputs`` when ideal."""
        return self.log[:, layout.LOG_U_APPLIED : layout.LOG_U_APPLIED + 4]

    @property
    def motor_speed_sq(self) -> np.ndarray:
        """Squared rotor speeds w_i^2 = (M^-1 U)_i requested (rad^2/s^2), shape (n, 4).

        Negative where the request is infeasible for rotors that spin one way.
        """
        return self.log[:, layout.LOG_W_SQ : layout.LOG_W_SQ + 4]

    @property
    def motor_speeds(self) -> np.ndarray:
        """Rotor speeds (rad/s), shape (n, 4).

        With the rotor actuator, the rotors' actual speeds. With the seed's
        ideal actuator, sqrt(w_i^2) of the request, and -sqrt(|w_i^2|) where
        w_i^2 < 0: the request is logged rather than clipped, and its sign
        shows it could not be met (see :attr:`motor_infeasibility`).
        """
        return self.log[:, layout.LOG_W : layout.LOG_W + 4]

    @property
    def quaternion(self) -> np.ndarray:
        """Attitude quaternion (qw, qx, qy, qz), body to Earth, shape (n, 4).

        The quaternion body's own; for the Euler-angle body, computed here from
        the angles (kept out of the time loop, which does not need it).
        """
        if self.attitude == "euler":
            from quadsim.engine.kernels import quaternions_of_euler_angles

            return quaternions_of_euler_angles(np.ascontiguousarray(self.states))
        return self.log[:, layout.LOG_QUATERNION : layout.LOG_QUATERNION + 4]

    @property
    def wind(self) -> np.ndarray:
        """Wind velocity in the Earth frame (m/s), shape (n, 3)."""
        return self.log[:, layout.LOG_WIND : layout.LOG_WIND + 3]

    @property
    def saturated(self) -> np.ndarray:
        """True where the rotor allocation had to cut the request, shape (n,)."""
        return self.log[:, layout.LOG_SATURATED] != 0.0

    @property
    def motor_infeasibility(self) -> tuple[MotorInfeasibility, ...]:
        """One entry per rotor that was asked for w^2 < 0 at some sample."""
        return find_motor_infeasibility(self.t, self.motor_speed_sq)

    @property
    def saturation(self) -> Saturation:
        """When and how long the rotors saturated."""
        return find_saturation(self.t, self.saturated)

    def __getitem__(self, name: str) -> np.ndarray:
        """Return the channel called ``name`` (any of :data:`CSV_COLUMNS`)."""
        if name == "t":
            return self.t
        if name in layout.SETPOINT_NAMES:
            return self.setpoints[:, layout.SETPOINT_NAMES.index(name)]
        if name in QUATERNION_NAMES:
            return self.quaternion[:, QUATERNION_NAMES.index(name)]
        if name in REFERENCE_CSV_COLUMNS and self.reference is not None:
            return self.reference[:, REFERENCE_CSV_COLUMNS.index(name)]
        for channel, column in _LOG_COLUMN:
            if channel == name:
                return self.log[:, column]
        raise KeyError(f"unknown channel {name!r}; channels are {', '.join(self.columns)}")

    def table(self, columns: tuple[str, ...] | None = None) -> np.ndarray:
        """The named channels side by side, shape (n, len(columns)); default :attr:`columns`."""
        columns = self.columns if columns is None else columns
        # The Euler-angle body's quaternion is computed on request: do it once.
        quaternion = self.quaternion if set(columns) & set(QUATERNION_NAMES) else None

        def column(name: str) -> np.ndarray:
            if name in QUATERNION_NAMES:
                return quaternion[:, QUATERNION_NAMES.index(name)]
            return self[name]

        return np.column_stack([column(name) for name in columns])

    def to_csv(self, path: str | os.PathLike, columns: tuple[str, ...] | None = None) -> None:
        """Write ``columns`` (default all, :attr:`columns`), one row per sample, atomically.

        Floats are written in their shortest round-trip form, so reading the
        file back gives the same float64 values bit for bit.
        """
        columns = self.columns if columns is None else columns
        table = self.table(columns)
        with atomic_open(path, "w") as handle:
            handle.write(",".join(columns) + "\n")
            if not table.shape[0]:
                handle.write("\n")
            # In blocks of rows: a row's text is some 40 times its floats' bytes.
            for start in range(0, table.shape[0], _CSV_BLOCK):
                rows = table[start : start + _CSV_BLOCK].tolist()
                handle.write("\n".join(",".join(map(repr, row)) for row in rows))
                handle.write("\n")

    def to_pandas(self):
        """Return every channel as a ``pandas.DataFrame`` indexed by time (pandas optional)."""
        try:
            import pandas as pd
        except ImportError as error:  # pragma: no cover - depends on the environment
            raise ImportError("to_pandas() needs pandas: pip install pandas") from error
        frame = pd.DataFrame(self.table(), columns=list(self.columns))
        return frame.set_index("t")
