"""The result of one simulated flight: named channels, status, CSV output."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from . import layout
from .files import atomic_open

#: Motor-speed column names, in rotor order.
MOTOR_NAMES = ("w1", "w2", "w3", "w4")
#: Column order of :meth:`SimulationResult.table` and of ``trajectory.csv``.
CSV_COLUMNS = ("t", *layout.STATE_NAMES, *layout.INPUT_NAMES, *MOTOR_NAMES, *layout.SETPOINT_NAMES)

#: Values of :attr:`SimulationResult.status`.
STATUS_SUCCESS = "success"
STATUS_NONFINITE = "nonfinite"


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


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Time histories of one flight.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times (s), shape (n,).
    states : numpy.ndarray
        State at each sample, shape (n, 12), columns :data:`quadsim.layout.STATE_NAMES`.
    inputs : numpy.ndarray
        U1 (N), U2, U3, U4 (N m) computed at each sample, shape (n, 4).
    motor_speed_sq : numpy.ndarray
        Squared rotor speeds w_i^2 = (M^-1 U)_i that realise the inputs
        (rad^2/s^2), shape (n, 4). Negative where the request is infeasible.
    setpoints : numpy.ndarray
        z (m), phi, theta, psi (rad) desired, shape (n, 4).
    status : str
        ``"success"``, or ``"nonfinite"`` when the state or the inputs stopped
        being finite; the arrays then end at the last valid sample.
    message : str
        What happened, in words: on failure the time and the state concerned;
        on success any infeasible rotor-speed requests.
    preset : str
        Name of the configuration flown.
    """

    t: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    motor_speed_sq: np.ndarray
    setpoints: np.ndarray
    status: str
    message: str
    preset: str

    @property
    def success(self) -> bool:
        """True if the flight ran to its end."""
        return self.status == STATUS_SUCCESS

    @property
    def motor_speeds(self) -> np.ndarray:
        """Rotor speeds w_i = sqrt(w_i^2) (rad/s), shape (n, 4).

        Where w_i^2 < 0 the value is -sqrt(|w_i^2|): the seed's actuator is
        ideal, so the request is logged rather than clipped, and its sign shows
        it could not be met (see :attr:`motor_infeasibility`).
        """
        return np.sign(self.motor_speed_sq) * np.sqrt(np.abs(self.motor_speed_sq))

    @property
    def motor_infeasibility(self) -> tuple[MotorInfeasibility, ...]:
        """One entry per rotor that was asked for w^2 < 0 at some sample."""
        return find_motor_infeasibility(self.t, self.motor_speed_sq)

    def __getitem__(self, name: str) -> np.ndarray:
        """Return the channel called ``name`` (any of :data:`CSV_COLUMNS`)."""
        if name == "t":
            return self.t
        if name in layout.STATE_NAMES:
            return self.states[:, layout.STATE_NAMES.index(name)]
        if name in layout.INPUT_NAMES:
            return self.inputs[:, layout.INPUT_NAMES.index(name)]
        if name in MOTOR_NAMES:
            return self.motor_speeds[:, MOTOR_NAMES.index(name)]
        if name in layout.SETPOINT_NAMES:
            return self.setpoints[:, layout.SETPOINT_NAMES.index(name)]
        raise KeyError(f"unknown channel {name!r}; channels are {', '.join(CSV_COLUMNS)}")

    def table(self) -> np.ndarray:
        """All channels side by side, shape (n, len(CSV_COLUMNS))."""
        return np.column_stack(
            (self.t, self.states, self.inputs, self.motor_speeds, self.setpoints)
        )

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write :data:`CSV_COLUMNS`, one row per sample, atomically.

        Floats are written in their shortest round-trip form, so reading the
        file back gives the same float64 values bit for bit.
        """
        rows = self.table().tolist()
        with atomic_open(path, "w") as handle:
            handle.write(",".join(CSV_COLUMNS) + "\n")
            handle.write("\n".join(",".join(map(repr, row)) for row in rows))
            handle.write("\n")

    def to_pandas(self):
        """Return the channels as a ``pandas.DataFrame`` indexed by time (pandas optional)."""
        try:
            import pandas as pd
        except ImportError as error:  # pragma: no cover - depends on the environment
            raise ImportError("to_pandas() needs pandas: pip install pandas") from error
        frame = pd.DataFrame(self.table(), columns=list(CSV_COLUMNS))
        return frame.set_index("t")
