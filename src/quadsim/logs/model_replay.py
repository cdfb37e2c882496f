"""The vehicle model against a real flight: short windows flown on the logged motor commands.

:func:`replay_model` starts the model at the logged state (position, velocity, attitude, body
rates) at the start of each window, along the airborne part of the flight, and flies it open
loop on the loads that the logged motor commands ask for
(:class:`~quadsim.logs.actuation.Actuation`, held over each tick of the log's clock), all
windows at once in a :class:`~quadsim.sim.stepper.Stepper`: the engine that flies every
other flight, with the vehicle's rotors (limits and lag), drag and gyroscopic torque. At
each horizon it compares the prediction with the log:

- attitude: the angle of the rotation between the predicted and the logged attitude (deg);
- body rates: |ω_model − ω_log| (rad/s);
- velocity: |v_model − v_log| (m/s);
- acceleration: |a_model − a_log| (m/s²), the model's the change of its velocity over the
  last tick, the log's R f + g from the accelerometer's specific force f.

The errors grow with the horizon from zero at the start; how fast is the honest measure of
how close the model is to that aircraft. What the windows share: the rotors start each window
at the model's hover speed (not at the speeds of the logged commands, which a log does not
give), a transient of the motors' time constant; the log's state is the autopilot's estimate.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadsim._jit import layout
from quadsim.io.run_folder import body_to_earth
from quadsim.io.scenario_file import run_spec_from_dict
from quadsim.logs import frames
from quadsim.logs.actuation import Actuation
from quadsim.logs.logged_flight import LoggedFlight

#: The horizons a replay reports by default (s).
HORIZONS = (0.05, 0.1, 0.2, 0.5, 1.0)
#: The default time between windows' starts (s).
STRIDE = 0.25
#: Plant steps per tick of the log's clock (the log's 4 ms at 250 Hz: a 1 ms step).
SUBSTEPS = 4
#: The error names of :class:`ReplayErrors`, with their units.
ERRORS = {"attitude": "deg", "rates": "rad/s", "velocity": "m/s", "acceleration": "m/s²"}


@dataclass(frozen=True)
class ReplayErrors:
    """The prediction errors of :func:`replay_model`.

    Attributes
    ----------
    horizons : numpy.ndarray
        (h,) the horizons (s), each a whole number of ticks.
    starts : numpy.ndarray
        (w,) each window's start (s on the log's clock).
    errors : dict of str to numpy.ndarray
        For each of :data:`ERRORS`, (w, h) the error of each window at each horizon.
    """

    horizons: np.ndarray
    starts: np.ndarray
    errors: dict

    def rms(self) -> dict:
        """For each error, (h,) its root mean square over the windows at each horizon."""
        return {name: np.sqrt(np.mean(e**2, axis=0)) for name, e in self.errors.items()}

    def table(self) -> str:
        """The RMS errors by horizon as a Markdown table."""
        rms = self.rms()
        head = "| horizon (s) | " + " | ".join(f"{n} ({u})" for n, u in ERRORS.items()) + " |"
        lines = [head, "|" + "---|" * (len(ERRORS) + 1)]
        for i, h in enumerate(self.horizons):
            lines.append(f"| {h:g} | " + " | ".join(f"{rms[n][i]:.3g}" for n in ERRORS) + " |")
        return "\n".join(lines)


def vehicle_run(vehicle: str | Path, dt: float, duration: float):
    """A RunSpec of the vehicle ``vehicle`` (a library name or a vehicle file), open loop,
    without the ground, of plant step ``dt`` (s) and ``duration`` (s)."""
    table = {"file": str(Path(vehicle).resolve())} if _is_file(vehicle) else {"preset": vehicle}
    data = {
        "vehicle": table,
        "simulation": {"dt": dt, "duration": duration},
        "ground": {"enabled": False},
    }
    return run_spec_from_dict(data, source="<model replay>", name="replay")


def _is_file(vehicle: str | Path) -> bool:
    return isinstance(vehicle, Path) or str(vehicle).endswith(".toml")


def window_starts(flight: LoggedFlight, span: int, stride: int, within=None) -> np.ndarray:
    """The ticks at which a window of ``span`` ticks can start every ``stride`` ticks: airborne
    throughout, the state and the four motors finite throughout (and within the mask
    ``within``, default every tick)."""
    usable = flight.airborne & np.all(np.isfinite(flight.motors[:, :4]), axis=1)
    for values in (flight.position, flight.velocity, flight.euler, flight.rates):
        usable &= np.all(np.isfinite(values), axis=1)
    if within is not None:
        usable &= within
    # A window [k, k + span] is usable when every tick in it is: a run of span + 1 trues.
    run = np.convolve(usable.astype(int), np.ones(span + 1, dtype=int), mode="valid")
    candidates = np.flatnonzero(run == span + 1)
    starts, last = [], -stride
    for k in candidates:
        if k - last >= stride:
            starts.append(k)
            last = k
    return np.array(starts, dtype=np.int64)


def replay_model(
    flight: LoggedFlight,
    vehicle: str | Path,
    actuation: Actuation,
    *,
    horizons=HORIZONS,
    stride: float = STRIDE,
    within: np.ndarray | None = None,
) -> ReplayErrors:
    """Fly the model from the logged state on the logged motor commands, window by window.

    Parameters
    ----------
    flight : LoggedFlight
        The log (:func:`quadsim.logs.logged_flight.read_logged_flight`).
    vehicle : str or Path
        The model: a library vehicle's name or a vehicle file.
    actuation : Actuation
        How the log's commands load that vehicle.
    horizons : sequence of float
        The horizons to report (s); each is rounded to a whole number of ticks, at least one.
    stride : float
        Time between windows' starts (s).
    within : numpy.ndarray, optional
        (n,) bool: the ticks a window may cover (a held-out part of the flight); default all.

    Raises
    ------
    ValueError
        For no horizon or stride that is positive, or no window the log allows.
    """
    tick = flight.dt
    ticks = np.array(sorted({max(1, round(h / tick)) for h in horizons if h > 0}), dtype=np.int64)
    if ticks.size == 0 or not (math.isfinite(stride) and stride > 0):
        raise ValueError("replay: the horizons and the stride must be positive")
    span = int(ticks[-1])
    starts = window_starts(flight, span, max(1, round(stride / tick)), within)
    if starts.size == 0:
        raise ValueError(
            f"replay: no airborne stretch of {span * tick:g} s with the state and the motors "
            "logged throughout"
        )
    from quadsim.sim.stepper import Stepper  # the engine: compiled on first use

    spec = vehicle_run(vehicle, tick / SUBSTEPS, span * tick)
    runs = []
    for k in starts:
        state = (*flight.position[k], *flight.velocity[k], *flight.euler[k], *flight.rates[k])
        scenario = dataclasses.replace(spec.scenario, initial_state=tuple(map(float, state)))
        runs.append(dataclasses.replace(spec, scenario=scenario))
    stepper = Stepper(runs, commands="inputs", period=tick)
    loads = actuation.loads(actuation.fractions(flight.motors))
    wanted = {int(j): i for i, j in enumerate(ticks)}
    predicted = np.zeros((ticks.size, starts.size, layout.N_STATE))
    before = stepper.state
    acceleration = np.zeros((ticks.size, starts.size, 3))
    for j in range(1, span + 1):
        state = stepper.step(loads[starts + j - 1])
        if j in wanted:
            predicted[wanted[j]] = state
            acceleration[wanted[j]] = (state[:, 3:6] - before[:, 3:6]) / tick
        before = state
    g = spec.preset.vehicle.g
    errors = {name: np.zeros((starts.size, ticks.size)) for name in ERRORS}
    for i, j in enumerate(ticks):
        logged = starts + j
        model = predicted[i]
        errors["attitude"][:, i] = frames.rotation_angle(
            frames.quaternions(model[:, 6:9]), frames.quaternions(flight.euler[logged])
        )
        errors["rates"][:, i] = np.linalg.norm(model[:, 9:12] - flight.rates[logged], axis=1)
        errors["velocity"][:, i] = np.linalg.norm(model[:, 3:6] - flight.velocity[logged], axis=1)
        measured = np.einsum("nij,nj->ni", body_to_earth(angles=flight.euler[logged]),
                             flight.specific_force[logged]) - np.array([0.0, 0.0, g])  # fmt: skip
        errors["acceleration"][:, i] = np.linalg.norm(acceleration[i] - measured, axis=1)
    return ReplayErrors(horizons=ticks * tick, starts=flight.t[starts], errors=errors)
