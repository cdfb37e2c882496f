"""Step manoeuvres: what is flown, for how long and at which step size.

The seed's manoeuvre (``shared/seed/script-facts.md``): every state starts at
zero; at sample index 999 of a zero-based loop (index 1000 of the script's
one-based loop), i.e. at t = 0.999 s with h = 1 ms, the altitude setpoint steps
to 1 m and the roll, pitch and yaw setpoints to 1 rad together; the run ends at
t = 10 s (10001 samples).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quadsim._jit import layout
from quadsim._jit.layout import CHANNEL_STATE_INDEX, CHANNELS  # noqa: F401  (re-exported)
from quadsim._util.validation import require_float, require_floats


@dataclass(frozen=True)
class StepScenario:
    """Setpoint steps flown from an initial state with a fixed step size.

    Parameters
    ----------
    amplitudes : tuple of float
        Step sizes of the z (m), phi, theta and psi (rad) setpoints; each
        setpoint is 0 before ``step_time`` and its amplitude from then on.
    step_time : float
        Time of the step (s); the first sample at or after it carries the new
        setpoints. Default 0.999 s, the seed's.
    duration : float
        Final time (s); samples run from 0 to ``duration`` inclusive.
    dt : float
        Step size of the plant and of the controller (s). Default 1 ms.
    initial_state : tuple of float
        The 12-element state at t = 0 in the order of
        :data:`quadsim._jit.layout.STATE_NAMES` (SI units, rad).
    initial_quaternion : tuple of float, optional
        The initial attitude as a quaternion (qw, qx, qy, qz), scalar first,
        body to Earth; normalised here. Give either it or non-zero Euler
        angles in ``initial_state``, not both.

    Raises
    ------
    ValueError
        For a non-finite or non-positive ``dt`` or ``duration``, a step time
        outside the run, or an initial state of the wrong length.
    """

    amplitudes: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    step_time: float = 0.999
    duration: float = 10.0
    dt: float = 0.001
    initial_state: tuple[float, ...] = field(default=(0.0,) * layout.N_STATE)
    initial_quaternion: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        amplitudes = require_floats("amplitudes", self.amplitudes, layout.SETPOINT_NAMES)
        initial = require_floats("initial_state", self.initial_state, layout.STATE_NAMES)
        dt = require_float("dt", self.dt, positive=True)
        duration = require_float("duration", self.duration, positive=True)
        if duration < dt:
            raise ValueError(f"duration must be at least dt ({dt}), got {self.duration!r}")
        step_time = require_float("step_time", self.step_time)
        if not 0.0 <= step_time <= duration:
            raise ValueError(f"step_time must lie in [0, duration={duration}], got {step_time!r}")
        if self.initial_quaternion is not None:
            quaternion = require_floats(
                "initial_quaternion", self.initial_quaternion, ("qw", "qx", "qy", "qz")
            )
            norm = math.sqrt(sum(v * v for v in quaternion))
            if norm == 0.0:
                raise ValueError("initial_quaternion must have a non-zero norm, got (0, 0, 0, 0)")
            if any(initial[layout.PHI : layout.PSI + 1]):
                raise ValueError(
                    "give the initial attitude either as Euler angles in initial_state "
                    "or as initial_quaternion, not both"
                )
            object.__setattr__(self, "initial_quaternion", tuple(v / norm for v in quaternion))
        object.__setattr__(self, "amplitudes", amplitudes)
        object.__setattr__(self, "initial_state", initial)
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "duration", duration)
        object.__setattr__(self, "step_time", step_time)

    @classmethod
    def seed(cls) -> StepScenario:
        """The seed's combined manoeuvre: all four setpoints step together."""
        return cls()

    @classmethod
    def single_channel(cls, channel: str, amplitude: float = 1.0, **kwargs) -> StepScenario:
        """The seed's manoeuvre with only ``channel`` stepped, the others held at 0.

        Parameters
        ----------
        channel : str
            One of :data:`CHANNELS`.
        amplitude : float
            Step size (m for altitude, rad otherwise).
        **kwargs
            Other :class:`StepScenario` fields (``step_time``, ``dt``, ...).
        """
        if channel not in CHANNELS:
            raise ValueError(f"channel must be one of {', '.join(CHANNELS)}; got {channel!r}")
        amplitudes = [0.0] * layout.N_SETPOINT
        amplitudes[CHANNELS.index(channel)] = amplitude
        return cls(amplitudes=tuple(amplitudes), **kwargs)

    @property
    def n_samples(self) -> int:
        """Number of samples, 0 to ``duration`` inclusive."""
        # The small tolerance keeps 10 / 0.001 from rounding down to 9999.
        return math.floor(self.duration / self.dt + 1e-9) + 1

    @property
    def step_index(self) -> int:
        """Index of the first sample that carries the stepped setpoints."""
        return math.ceil(self.step_time / self.dt - 1e-9)

    def times(self) -> np.ndarray:
        """Sample times k * dt (s)."""
        return np.arange(self.n_samples) * self.dt

    def setpoint_table(self) -> np.ndarray:
        """Setpoints at every sample, shape (n_samples, 4)."""
        table = np.zeros((self.n_samples, layout.N_SETPOINT))
        table[self.step_index :, :] = self.amplitudes
        return table
