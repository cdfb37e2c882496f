"""An imported flight log read back as arrays: :func:`read_logged_flight`.

``quadsim log`` writes a flight log as a run folder (:mod:`quadsim.logs.importing`): the
measured state in ``trajectory.csv``, the readings in ``sensors.csv``, the motors' commands in
``inputs.csv``, all on one clock and in quadsim's frames, and ``run.json``. The model replay
(:mod:`quadsim.logs.model_replay`) and the identification (:mod:`quadsim.logs.identify`) read
that folder through :class:`LoggedFlight`, so that they serve a ULog and a table alike.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadsim.io.run_folder import (
    RUN_FILE,
    SENSORS_FILE,
    TRAJECTORY_FILE,
    Trajectory,
    body_to_earth,
    read_json_object,
    read_table,
    read_trajectory,
)
from quadsim.logs.importing import INPUTS_FILE

#: The kind ``run.json`` gives an imported log.
LOG_KIND = "flight log"
#: A sample is airborne from this height above the flight's first altitude (m); the same rule
#: as the estimator replay's (:data:`quadsim.logs.estimate_replay.AIRBORNE_HEIGHT`).
AIRBORNE_HEIGHT = 0.3
#: PX4's rotors of a quadrotor "x" in its motor order, forward-right-down: front right,
#: back left, front left, back right, their positions as multiples of arm / √2 and the sign
#: of their moment coefficient (+ counter-clockwise seen from above), PX4's
#: ``ROMFS/px4fmu_common/init.d/airframes`` quad-x geometry (CA_ROTOR*_PX, _PY, _KM).
PX4_QUAD_X = ((1.0, 1.0, 1.0), (-1.0, -1.0, 1.0), (1.0, -1.0, -1.0), (-1.0, 1.0, -1.0))


@dataclass(frozen=True)
class LoggedFlight:
    """A flight log on its one clock, in quadsim's frames (north-west-up, forward-left-up).

    Attributes
    ----------
    folder : Path
        The run folder it was read from.
    t : numpy.ndarray
        (n,) the clock (s).
    position, velocity : numpy.ndarray
        (n, 3) the autopilot's estimate (m, m/s).
    euler : numpy.ndarray
        (n, 3) roll, pitch, yaw (rad), quadsim's convention.
    rates : numpy.ndarray
        (n, 3) the body rates the autopilot controls on (rad/s; filtered), else the
        gyroscope's readings.
    gyro : numpy.ndarray
        (n, 3) the gyroscope's readings (rad/s), else the autopilot's rates.
    specific_force : numpy.ndarray
        (n, 3) the accelerometer's readings (m/s², body axes), NaN without.
    motors : numpy.ndarray
        (n, k) the motors' commands (0-1), NaN where not logged.
    parameters : dict
        The autopilot's parameters kept by the import (``run.json``).
    rotors : numpy.ndarray or None
        (4, 3) each motor's body position x, y (m, forward-left) and the sign of its reaction
        torque about body z (+1 counter-clockwise torque on the body) from PX4's
        ``CA_ROTOR*`` parameters, or None when the log lacks them.
    document : dict
        The folder's ``run.json``.
    """

    folder: Path
    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    euler: np.ndarray
    rates: np.ndarray
    gyro: np.ndarray
    specific_force: np.ndarray
    motors: np.ndarray
    parameters: dict
    rotors: np.ndarray | None
    document: dict

    @property
    def dt(self) -> float:
        """The clock's period (s)."""
        return float(np.median(np.diff(self.t)))

    @functools.cached_property
    def body_velocity(self) -> np.ndarray:
        """(n, 3) the velocity on the body's axes (m/s), Rᵀ v (computed once)."""
        rotations = body_to_earth(angles=np.nan_to_num(self.euler))
        return np.einsum("nji,nj->ni", rotations, self.velocity)

    @property
    def motor_rate(self) -> float | None:
        """The motor commands' own logging rate (Hz) that ``quadsim log`` recorded, if any."""
        try:
            rate = self.document["quantities"]["motors"]["rate"]
        except (KeyError, TypeError):
            return None
        return float(rate) if rate else None

    @property
    def airborne(self) -> np.ndarray:
        """(n,) True where the vehicle is :data:`AIRBORNE_HEIGHT` above its first altitude."""
        z = self.position[:, 2]
        first = z[np.flatnonzero(np.isfinite(z))[0]]
        with np.errstate(invalid="ignore"):
            return z - first >= AIRBORNE_HEIGHT


def rotor_geometry(parameters: dict) -> np.ndarray | None:
    """The four rotors' positions (m, forward-left) and reaction-torque signs from PX4's
    control-allocation parameters ``CA_ROTOR{i}_PX``, ``_PY``, ``_KM`` (forward-right-down),
    or None when the log does not have all of them or does not have four rotors.

    PX4's moment coefficient KM is positive for a counter-clockwise rotor, whose reaction
    torque on the body is clockwise seen from above: + about PX4's down axis, − about
    quadsim's up axis.
    """
    if parameters.get("CA_ROTOR_COUNT") != 4:
        return None
    names = [f"CA_ROTOR{i}_{axis}" for i in range(4) for axis in ("PX", "PY", "KM")]
    if any(name not in parameters for name in names):
        return None
    rows = []
    for i in range(4):
        px, py, km = (float(parameters[f"CA_ROTOR{i}_{axis}"]) for axis in ("PX", "PY", "KM"))
        rows.append((px, -py, -math.copysign(1.0, km)))
    return np.array(rows)


def px4_quad_x(arm_length: float) -> np.ndarray:
    """:func:`rotor_geometry`'s rows for PX4's quad "x" (:data:`PX4_QUAD_X`) of arm
    ``arm_length`` (m), for a log without ``CA_ROTOR*`` parameters (PX4 before 1.13)."""
    half = arm_length / math.sqrt(2.0)
    return np.array([(x * half, -y * half, -km) for x, y, km in PX4_QUAD_X])


def read_logged_flight(folder: str | Path) -> LoggedFlight:
    """Read the run folder of an imported flight log.

    Raises
    ------
    ValueError
        For a folder that is not an imported log (``run.json`` of kind ``"flight log"``),
        or that lacks the attitude, the position or the velocity.
    """
    folder = Path(folder)
    try:
        document = read_json_object(folder / RUN_FILE)
    except ValueError:
        document = None
    if not isinstance(document, dict) or document.get("kind") != LOG_KIND:
        raise ValueError(f"{str(folder)!r}: not an imported flight log (make one with quadsim log)")
    trajectory = read_trajectory(folder / TRAJECTORY_FILE)
    empty = Trajectory(("t",), np.zeros((0, 1)))
    sensors = read_table(folder / SENSORS_FILE) if (folder / SENSORS_FILE).exists() else empty
    inputs = read_table(folder / INPUTS_FILE) if (folder / INPUTS_FILE).exists() else empty
    for columns in (("phi", "theta", "psi"), ("x", "y", "z"), ("vx", "vy", "vz")):
        values = trajectory.stacked(columns)
        if values is None or not np.isfinite(values).any():
            raise ValueError(f"{str(folder)!r}: the log has no {', '.join(columns)}")
    n = len(trajectory)

    def stacked(table: Trajectory, columns) -> np.ndarray:
        """The columns side by side, NaN for those the table lacks (all of them written on
        the trajectory's clock)."""
        return np.column_stack([table[c] if c in table else np.full(n, np.nan) for c in columns])

    gyro = stacked(sensors, ("gyro_x", "gyro_y", "gyro_z"))
    rates = stacked(trajectory, ("p", "q", "r"))
    if not np.isfinite(rates).any():
        rates = gyro
    if not np.isfinite(gyro).any():
        gyro = rates
    motors = sorted((c for c in inputs.columns if c.startswith("motor_")), key=lambda c: int(c[6:]))
    parameters = dict(document.get("parameters") or {})
    return LoggedFlight(
        folder=folder,
        t=trajectory["t"],
        position=stacked(trajectory, ("x", "y", "z")),
        velocity=stacked(trajectory, ("vx", "vy", "vz")),
        euler=stacked(trajectory, ("phi", "theta", "psi")),
        rates=rates,
        gyro=gyro,
        specific_force=stacked(sensors, ("accel_x", "accel_y", "accel_z")),
        motors=stacked(inputs, motors) if motors else np.full((n, 0), np.nan),
        parameters=parameters,
        rotors=rotor_geometry(parameters),
        document=document,
    )
