"""Model options beyond the seed: body, integrator, frame, rates, actuator,
aerodynamics, wind and sensors. Every option has the seed's behaviour as its
default, so ``ModelOptions()`` is the seed's model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from quadsim._jit import layout
from quadsim._util.declare import INT64_LIMIT, Declared, param
from quadsim._util.validation import require_choice, require_float, require_floats
from quadsim.control import registry
from quadsim.control.config import (  # noqa: F401  (re-exported: configured through options)
    ANTI_WINDUP,
    CascadeController,
    GeometricController,
    PIDChannel,
    PIDController,
)
from quadsim.control.estimation.config import Estimator
from quadsim.control.lqr import LQRController
from quadsim.physics.mixer import FRAMES
from quadsim.physics.params import SCRIPT_MAX_ROTOR_SPEED, SCRIPT_ROTOR_INERTIA
from quadsim.physics.sensor_config import (
    SENSORS,
    Barometer,
    Gps,
    Imu,
    Magnetometer,
    MotionCapture,
    Rangefinder,
)
from quadsim.physics.wind import Wind
from quadsim.sim import registries

#: Attitude representations.
ATTITUDES = ("euler", "quaternion")
#: Integrators of the compiled loop, and the adaptive validation reference (their
#: records: :data:`quadsim.sim.registries.INTEGRATORS`).
INTEGRATORS = tuple(record.name for record in registries.INTEGRATORS)
INTEGRATOR_CODES = tuple((r.name, r.code) for r in registries.INTEGRATORS if r.compiled)
#: Actuator models (:data:`quadsim.sim.registries.ACTUATORS`).
ACTUATORS = tuple(record.name for record in registries.ACTUATORS)
#: What an open-loop table holds, and its layout.OPEN_LOOP_* code: U1 (N) and U2..U4 (N m);
#: rotor speeds (rad/s); U1 and the body rates p, q, r (rad/s); U1 and the Euler angles (rad).
OPEN_LOOP_CODES = {
    "inputs": layout.OPEN_LOOP_INPUTS,
    "rotor_speeds": layout.OPEN_LOOP_ROTOR_SPEEDS,
    "thrust_rates": layout.OPEN_LOOP_THRUST_RATES,
    "attitude_thrust": layout.OPEN_LOOP_ATTITUDE_THRUST,
}
OPEN_LOOP_KINDS = tuple(OPEN_LOOP_CODES)
#: Default pitch at which the Euler-angle body stops, short of the singularity (deg).
DEFAULT_GIMBAL_LIMIT_DEG = 89.0


_choice = require_choice


@dataclass(frozen=True)
class Actuator(Declared):
    """How U1..U4 reach the body.

    Parameters
    ----------
    model : {"ideal", "rotors"}
        ``ideal`` (the seed's): U1..U4 act as commanded, whatever rotor speeds
        they need. ``rotors``: the request is allocated to rotors within
        [min_speed, max_speed] (thrust first, then roll and pitch, then yaw;
        see :mod:`quadsim.physics.actuators`), optionally through a first-order lag.
    min_speed, max_speed : float
        Rotor speed limits (rad/s); default 0 and 1000 (the author's script).
    time_constant : float
        First-order motor time constant (s); 0 means the rotors follow at once.
    """

    prefix: ClassVar[str] = "actuator"

    model: str = param(
        "ideal", kind="choice", choices=ACTUATORS,
        doc="`ideal` (the seed's): U1..U4 act as commanded. `rotors`: allocated to rotors "
        "within the limits below, through a lag",
    )  # fmt: skip
    min_speed: float = param(0.0, doc="lowest rotor speed (`rotors` only)", unit="rad/s",
                             nonnegative=True, library="actuator.min_speed")  # fmt: skip
    max_speed: float = param(
        SCRIPT_MAX_ROTOR_SPEED, unit="rad/s", positive=True,
        doc="highest rotor speed (`rotors` only); must reach the vehicle's hover speed, "
        "sqrt(m g / Σ b)",
        type_doc="float > `min_speed`",
        default_doc=f"{SCRIPT_MAX_ROTOR_SPEED} (the script's motor limit)",
        library="actuator.max_speed",
    )  # fmt: skip
    time_constant: float = param(
        0.0, doc="first-order motor lag (`rotors` only); 0: the rotors follow at once",
        unit="s", nonnegative=True, library="actuator.time_constant",
    )  # fmt: skip

    def validate(self) -> None:
        if self.max_speed <= self.min_speed:
            raise ValueError(
                f"actuator.max_speed ({self.max_speed}) must exceed actuator.min_speed "
                f"({self.min_speed})"
            )


_XYZ = ("x", "y", "z")


@dataclass(frozen=True)
class Aerodynamics(Declared):
    """Translational drag and rotational damping (all zero: the seed's "no drag").

    Parameters
    ----------
    linear_drag : tuple of float
        Per body axis x, y, z (N s/m): force -k v_i on the air-relative velocity.
    quadratic_drag : tuple of float
        Per body axis (N s^2/m^2): force -k |v| v_i.
    rotational_damping : tuple of float
        About body x, y, z (N m s/rad): torque -k omega_i.
    """

    prefix: ClassVar[str] = "aerodynamics"
    doc: ClassVar[str] = "drag and rotational damping (all zero by default)"

    linear_drag: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), kind="vector", labels=_XYZ, low=0.0, unit="N s/m",
        doc="force \N{MINUS SIGN}k v on the air-relative velocity, per body axis",
    )  # fmt: skip
    quadratic_drag: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), kind="vector", labels=_XYZ, low=0.0, unit="N s²/m²",
        doc="force \N{MINUS SIGN}k \\|v\\| v, per body axis",
    )  # fmt: skip
    rotational_damping: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), kind="vector", labels=_XYZ, low=0.0, unit="N m s/rad",
        doc="torque \N{MINUS SIGN}k ω, per body axis",
    )  # fmt: skip

    @property
    def enabled(self) -> bool:
        """True if any coefficient is non-zero."""
        return any(self.linear_drag + self.quadratic_drag + self.rotational_damping)


#: Default touchdown speed limit (m/s): a landing descends no faster (a typical
#: multirotor landing-gear limit is 0.5-1 m/s; PX4 lands at 0.7 m/s by default).
DEFAULT_TOUCHDOWN_SPEED = 1.0
#: Default Coulomb friction coefficient of the ground (rubber feet on concrete ~0.6-0.8).
DEFAULT_GROUND_FRICTION = 0.6


@dataclass(frozen=True)
class Ground(Declared):
    """The ground plane at z = 0 (:mod:`quadsim.physics.ground`).

    Parameters
    ----------
    enabled : bool
        Whether the plane is there (the seed report has none: off by default here;
        scenario files turn it on for the library's vehicles).
    touchdown_speed : float
        Highest descent speed of a landing (m/s); touching down faster is a crash.
    friction : float
        Coulomb friction coefficient mu (-) of the sliding vehicle.
    """

    prefix: ClassVar[str] = "ground"
    doc: ClassVar[str] = "the ground plane at z = 0: contact, friction, landing and crashing"

    enabled: bool = param(
        False, kind="boolean",
        doc="a ground plane at z = 0: the vehicle rests on it until its thrust exceeds its "
        "weight, slides on it with friction, and a touchdown ends the flight as `landed` or "
        "`crashed` (docs/model.md)",
        default_doc="true for a library vehicle (`vehicle.preset`), false for the seed's "
        "presets, whose flights have no ground",
    )  # fmt: skip
    touchdown_speed: float = param(
        DEFAULT_TOUCHDOWN_SPEED, unit="m/s", positive=True,
        doc="highest descent speed of a landing; touching down faster is a crash",
    )  # fmt: skip
    friction: float = param(DEFAULT_GROUND_FRICTION, nonnegative=True,
                            doc="Coulomb friction coefficient of the sliding vehicle")  # fmt: skip


#: The unit of each state (``layout.STATE_NAMES``): position, velocity, Euler angles, body rates.
STATE_UNITS = dict(
    zip(layout.STATE_NAMES, ("m",) * 3 + ("m/s",) * 3 + ("rad",) * 3 + ("rad/s",) * 3, strict=True)
)


@dataclass(frozen=True)
class Sensors(Declared):
    """Noise and bias on what the controller sees; the true state is still logged.

    Parameters
    ----------
    noise : tuple of float
        Standard deviation of Gaussian noise on each of the 12 states
        (order :data:`quadsim._jit.layout.STATE_NAMES`; SI units, rad).
    bias : tuple of float
        Constant offset of each measured state.
    seed : int
        Seed of the noise: the same seed gives the same flight bit for bit.
    """

    prefix: ClassVar[str] = "sensors"
    doc: ClassVar[str] = (
        "noise and bias on what the controller sees, and the onboard sensors (their readings "
        "are outputs: sensors.csv)"
    )

    noise: tuple[float, ...] = param(
        (0.0,) * layout.N_STATE, doc="standard deviations of Gaussian noise, by state",
        kind="labelled", labels=layout.STATE_NAMES, units=STATE_UNITS, low=0.0,
        entry="standard deviation of the noise on {label}",
        row=dict(description="standard deviation of Gaussian noise",
                 unit="the state's (m, m/s, rad, rad/s)", default_doc="every state 0",
                 type_doc="table: state name → float ≥ 0"),
    )  # fmt: skip
    bias: tuple[float, ...] = param(
        (0.0,) * layout.N_STATE, doc="constant offsets, by state", kind="labelled",
        labels=layout.STATE_NAMES, units=STATE_UNITS, entry="constant offset on {label}",
        row=dict(description="constant offset", unit="the state's", default_doc="every state 0",
                 type_doc="table: state name → float"),
    )  # fmt: skip
    seed: int = param(
        0, doc="seed of the noise (of the state and of every onboard sensor, each its own "
        "stream)", kind="integer", low=0, high=INT64_LIMIT, high_open=True,
    )  # fmt: skip
    imu: Imu | None = param(
        None, kind="table", item=Imu, kernel=False,
        doc="an IMU (accelerometer and gyroscope); left out, none is fitted",
    )  # fmt: skip
    barometer: Barometer | None = param(
        None, kind="table", item=Barometer, kernel=False,
        doc="a barometric altimeter; left out, none",
    )  # fmt: skip
    magnetometer: Magnetometer | None = param(
        None, kind="table", item=Magnetometer, kernel=False,
        doc="a magnetometer; left out, none",
    )  # fmt: skip
    gps: Gps | None = param(
        None, kind="table", item=Gps, kernel=False, doc="a GPS receiver; left out, none"
    )
    mocap: MotionCapture | None = param(
        None, kind="table", item=MotionCapture, kernel=False,
        doc="motion capture; left out, none",
    )  # fmt: skip
    rangefinder: Rangefinder | None = param(
        None, kind="table", item=Rangefinder, kernel=False,
        doc="a downward rangefinder; left out, none",
    )  # fmt: skip

    @property
    def enabled(self) -> bool:
        """True if any noise or bias is non-zero."""
        return any(self.noise) or any(self.bias)

    @property
    def fitted(self) -> dict:
        """The onboard sensors fitted, by their key (:data:`SENSORS` order)."""
        return {name: getattr(self, name) for name, _ in SENSORS if getattr(self, name) is not None}


@dataclass(frozen=True)
class OpenLoop:
    """Inputs held from given times on, for ``controller = "none"``.

    Parameters
    ----------
    kind : {"inputs", "rotor_speeds", "thrust_rates", "attitude_thrust"}
        What each row holds: U1 (N) and U2..U4 (N m); rotor speeds w1..w4 (rad/s);
        U1 and the body rates p, q, r (rad/s), held by a rate loop with the
        derivative gains; or U1 and phi, theta, psi (rad), held by the seed's
        attitude PD (:mod:`quadsim.control.controllers`).
    table : tuple of tuple of float
        Rows (t, v1, v2, v3, v4), t increasing from 0; each row holds from its
        time until the next row's. One row at t = 0 is a constant input.
    """

    kind: str = "inputs"
    table: tuple[tuple[float, float, float, float, float], ...] = ((0.0, 0.0, 0.0, 0.0, 0.0),)

    def __post_init__(self) -> None:
        _choice("open_loop.kind", self.kind, OPEN_LOOP_KINDS)
        if len(self.table) == 0:
            raise ValueError("open_loop.table must have at least one row")
        labels = ("t", "v1", "v2", "v3", "v4")
        rows = tuple(
            require_floats(f"open_loop.table[{i}]", row, labels) for i, row in enumerate(self.table)
        )
        if rows[0][0] != 0.0:
            raise ValueError(f"open_loop.table must start at t = 0, got t = {rows[0][0]}")
        for i in range(1, len(rows)):
            if rows[i][0] <= rows[i - 1][0]:
                raise ValueError(
                    f"open_loop.table times must increase; row {i} has t = {rows[i][0]}"
                )
        if self.kind == "rotor_speeds":
            for i, row in enumerate(rows):
                if min(row[1:]) < 0.0:
                    raise ValueError(
                        f"open_loop.table[{i}]: rotor speeds must be >= 0, got {row[1:]}"
                    )
        object.__setattr__(self, "table", rows)

    def scaled(self, mass: float, inertia: tuple[float, float, float], hover: float) -> OpenLoop:
        """The inputs for a vehicle ``mass`` times as heavy, with ``inertia`` times the
        moments of inertia and ``hover`` times the hover speed: U1 times the mass ratio,
        U2..U4 times the inertia ratios, rotor speeds times the hover ratio; rates and
        angles stay."""
        if self.kind == "rotor_speeds":
            factors = (hover,) * 4
        elif self.kind == "inputs":
            factors = (mass, *inertia)
        else:
            factors = (mass, 1.0, 1.0, 1.0)
        rows = tuple((row[0], *(v * k for v, k in zip(row[1:], factors, strict=True)))
                     for row in self.table)  # fmt: skip
        return OpenLoop(kind=self.kind, table=rows)

    def as_array(self) -> np.ndarray:
        """The table as an (m, 5) array for the kernel."""
        return np.array(self.table, dtype=float)

    @classmethod
    def constant(cls, kind: str, values) -> OpenLoop:
        """A constant input (U1..U4 or rotor speeds) from t = 0 on."""
        return cls(kind=kind, table=((0.0, *values),))


@dataclass(frozen=True)
class ModelOptions:
    """Everything about the model beyond the vehicle, the gains and the manoeuvre.

    The defaults are the seed's model: Euler angles, explicit Euler, "+" frame,
    control at every plant step, the seed's PD controller, an ideal actuator,
    no gyroscopic torque, no drag, no wind, perfect sensors.

    Parameters
    ----------
    attitude : {"euler", "quaternion"}
        Attitude representation of the rigid body.
    integrator : {"euler", "semi-implicit", "rk4", "reference"}
        Time-stepping rule; ``reference`` is scipy's adaptive DOP853 at
        rtol 1e-10, for validation only (slow; needs scipy).
    frame : {"+", "x"}
        Rotor layout (:mod:`quadsim.physics.mixer`).
    control_rate : float or None
        Controller rate (Hz); None runs it at every plant step. Must divide
        the plant rate 1/dt into a whole number of steps.
    controller : {"seed-pd", "pid", "cascade", "geometric", "lqr", "none"}
        The seed's PD loops, PID loops (``pid``), cascaded position control
        (``cascade``) or the geometric SE(3) controller (``geometric``) following
        ``trajectory``, the LQR about hover (``lqr``), or an open-loop table
        (``open_loop``), or a controller registered by
        :func:`quadsim.control.registry.register`; :func:`quadsim.control.registry.records`
        has them all.
    pid, cascade, geometric, lqr : PIDController, CascadeController, GeometricController, \
LQRController
        Parameters of those controllers.
    custom : object or None
        The configuration of a registered controller (an instance of its record's
        ``config``); None: its defaults.
    trajectory : object or None
        What the tracking controllers follow: anything with
        ``reference_table(t) -> (n, 10)`` (:mod:`quadsim.control.trajectories`).
    controller_mass : float or None
        The mass the controllers assume (kg); None: the vehicle's. A different
        value studies a mass error.
    open_loop : OpenLoop or None
        The inputs for ``controller = "none"``.
    actuator : Actuator
        Ideal (the seed's) or speed-limited, lagging rotors.
    gyroscopic : bool
        Include the rotors' gyroscopic torque (needs rotor speeds).
    rotor_inertia : float
        J_R (kg m^2), default the author's script's 6.5e-5.
    aerodynamics : Aerodynamics
        Drag and rotational damping.
    wind : Wind
        Constant wind, steps, gusts and Dryden turbulence; acts through drag.
    sensors : Sensors
        Noise and bias on what the controller sees, and the onboard sensors.
    estimator : Estimator
        What the controllers fly on: the truth (default) or an estimate from the onboard
        sensors (:mod:`quadsim.control.estimation.config`).
    gimbal_limit_deg : float
        |pitch| at which the Euler-angle body stops with status "gimbal_lock" (deg).
    ground : Ground
        The ground plane (off by default: the seed's flights have none).
    """

    attitude: str = "euler"
    integrator: str = "euler"
    frame: str = "+"
    control_rate: float | None = None
    controller: str = "seed-pd"
    open_loop: OpenLoop | None = None
    pid: PIDController = field(default_factory=PIDController)
    cascade: CascadeController = field(default_factory=CascadeController)
    geometric: GeometricController = field(default_factory=GeometricController)
    lqr: LQRController = field(default_factory=LQRController)
    custom: object | None = None
    trajectory: object | None = None
    controller_mass: float | None = None
    actuator: Actuator = field(default_factory=Actuator)
    gyroscopic: bool = False
    rotor_inertia: float = SCRIPT_ROTOR_INERTIA
    aerodynamics: Aerodynamics = field(default_factory=Aerodynamics)
    wind: Wind = field(default_factory=Wind)
    sensors: Sensors = field(default_factory=Sensors)
    estimator: Estimator = field(default_factory=Estimator)
    gimbal_limit_deg: float = DEFAULT_GIMBAL_LIMIT_DEG
    ground: Ground = field(default_factory=Ground)

    def __post_init__(self) -> None:
        _choice("attitude", self.attitude, ATTITUDES)
        _choice("integrator", self.integrator, INTEGRATORS)
        _choice("frame", self.frame, FRAMES)
        record = registry.controller(self.controller)
        if self.control_rate is not None:
            object.__setattr__(
                self,
                "control_rate",
                require_float("control_rate", self.control_rate, positive=True),
            )
        if registries.integrator(self.integrator).deterministic_only and (
            self.wind.turbulence is not None or self.sensors.enabled
        ):
            raise ValueError(
                "integrator 'reference' is deterministic: it takes neither wind.turbulence "
                "nor sensors"
            )
        flies_on_estimate = self.estimator.type != "truth"
        if registries.integrator(self.integrator).deterministic_only and flies_on_estimate:
            raise ValueError(
                "integrator 'reference' flies on the truth: it takes no estimator "
                '(estimator.type = "truth")'
            )
        if flies_on_estimate and self.sensors.enabled:
            raise ValueError(
                "sensors.noise and sensors.bias act on the true state; a flight on an estimator "
                "takes its errors from the onboard sensors ([sensors.imu] and the like): "
                "leave them out"
            )
        if registries.integrator(self.integrator).deterministic_only and self.ground.enabled:
            raise ValueError(
                "integrator 'reference' has no ground contact: set ground.enabled = false"
            )
        if self.controller == "none" and self.open_loop is None:
            raise ValueError('controller = "none" needs an open_loop table of inputs')
        if self.controller != "none" and self.open_loop is not None:
            raise ValueError('open_loop is only used with controller = "none"')
        if record.tracks_trajectory and self.trajectory is None:
            raise ValueError(f'controller = "{self.controller}" needs a trajectory to follow')
        if self.trajectory is not None and not hasattr(self.trajectory, "reference_table"):
            raise ValueError(f"trajectory must have reference_table(t), got {self.trajectory!r}")
        if self.controller_mass is not None:
            require_float("controller_mass", self.controller_mass, positive=True)
        if not isinstance(self.gyroscopic, bool):
            raise ValueError(f"gyroscopic must be true or false, got {self.gyroscopic!r}")
        require_float("rotor_inertia", self.rotor_inertia, nonnegative=True)
        limit = require_float("gimbal_limit_deg", self.gimbal_limit_deg, positive=True)
        if limit >= 90.0:
            raise ValueError(f"gimbal_limit_deg must be below 90, got {limit}")
        parts = (
            ("actuator", Actuator), ("aerodynamics", Aerodynamics), ("wind", Wind),
            ("sensors", Sensors), ("lqr", LQRController), ("ground", Ground),
            ("estimator", Estimator),
        )  # fmt: skip
        for name, kind in parts:
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name} must be a {kind.__name__}, got {getattr(self, name)!r}")
        if self.custom is not None and (
            record.code != layout.CONTROLLER_LAW or type(self.custom) is not record.config
        ):
            raise ValueError(
                f"custom is the configuration of the registered controller that flies "
                f"({record.config.__name__ if record.config else 'none'} for "
                f"{self.controller!r}), got {self.custom!r}"
            )

    def require_truth(self, what: str) -> None:
        """Raise ``ValueError`` if the controllers fly on an estimator: ``what`` (the stepper,
        the environments) flies on the truth only."""
        if self.estimator.type != "truth":
            raise ValueError(
                f"estimator.type = {self.estimator.type!r}: {what} fly on the truth only; a "
                "flight on an estimator is flown by quadsim.simulate, fly_batch and sweeps"
            )

    def configuration(self, record=None):
        """The configuration of controller ``record`` (default: the one that flies), or None.

        A built-in controller's is its field (``pid``, ``cascade``, ...); a registered
        one's is ``custom``, or its configuration's defaults.
        """
        record = registry.controller(self.controller) if record is None else record
        if record.config is None:
            return None
        if record.code != layout.CONTROLLER_LAW:
            return getattr(self, record.table)
        return self.custom if self.custom is not None else record.config()

    def control_decimation(self, dt: float) -> int:
        """Plant steps per control step at plant step ``dt`` (s)."""
        if self.control_rate is None:
            return 1
        # A rate so low (5e-324 Hz) that rate * dt underflows, or that the steps pass what a
        # float counts exactly, divides the plant rate into no whole number of steps either.
        product = self.control_rate * dt
        steps = 1.0 / product if product > 0.0 else math.inf
        whole = round(steps) if steps < 2.0**53 else 0
        if whole < 1 or abs(steps - whole) > 1e-9 * max(1.0, steps):
            raise ValueError(
                f"control_rate {self.control_rate:g} Hz must divide the plant rate {1.0 / dt:g} Hz "
                "into a whole number of steps"
            )
        return whole

    def controller_array(self, vehicle_par: np.ndarray) -> np.ndarray:
        """The controller array: the assumed mass (layout.CTRL_MASS), then the flying controller's
        block from layout.CTRL_BLOCK.

        Parameters
        ----------
        vehicle_par : numpy.ndarray
            The vehicle's parameters in the kernel layout (:meth:`VehicleParams.to_array`).

        Raises
        ------
        ValueError
            If the chosen controller's constants cannot be made (an LQR without
            a stabilising gain for its weights).
        """
        par = np.array(vehicle_par, dtype=float)
        if self.controller_mass is not None:
            par[layout.PAR_MASS] = self.controller_mass
            par[layout.PAR_INV_MASS] = 1.0 / self.controller_mass
        values = np.zeros(layout.N_CTRL)
        values[layout.CTRL_MASS] = par[layout.PAR_MASS]
        # Only the flying controller's block is packed: one controller reads the array.
        record = registry.controller(self.controller)
        if record.config is not None:
            block = record.packed(self.configuration(record), tuple(par.tolist()))
            values[layout.CTRL_BLOCK : layout.CTRL_BLOCK + len(block)] = block
        return values

    def integrator_code(self) -> int:
        """The compiled loop's code of the integrator.

        The ``reference`` flies the same model with its own stepping
        (:mod:`quadsim.sim.reference`); the arrays it shares with the compiled loop
        carry explicit Euler's code.
        """
        return registries.integrator(self.integrator).code

    def physics_array(self) -> np.ndarray:
        """Further physical constants in the kernel layout (layout.PHYS_*)."""
        phys = np.zeros(layout.N_PHYS)
        phys[layout.PHYS_ROTOR_INERTIA] = self.rotor_inertia
        phys[layout.PHYS_DRAG_LIN : layout.PHYS_DRAG_LIN + 3] = self.aerodynamics.linear_drag
        phys[layout.PHYS_DRAG_QUAD : layout.PHYS_DRAG_QUAD + 3] = self.aerodynamics.quadratic_drag
        phys[layout.PHYS_ROT_DAMP : layout.PHYS_ROT_DAMP + 3] = self.aerodynamics.rotational_damping
        phys[layout.PHYS_MOTOR_TAU] = self.actuator.time_constant
        phys[layout.PHYS_MOTOR_MIN] = self.actuator.min_speed
        phys[layout.PHYS_MOTOR_MAX] = self.actuator.max_speed
        phys[layout.PHYS_GIMBAL_LIMIT] = math.radians(self.gimbal_limit_deg)
        phys[layout.PHYS_TOUCHDOWN_SPEED] = self.ground.touchdown_speed
        phys[layout.PHYS_GROUND_FRICTION] = self.ground.friction
        return phys
