"""Many vehicles advanced one control period at a time from Python: :class:`Stepper`.

A :class:`Stepper` holds N flights (the same model, each vehicle with its own
parameters and initial state) and advances all of them by one period per
:meth:`Stepper.step`, in one call of the compiled core
(:mod:`quadsim.engine.stepping`). Between calls the whole state of each flight
(plant, controller memory, turbulence filter) is in arrays the stepper holds,
so an environment, an external controller or a software-in-the-loop link can
read the vehicles and decide the next commands in Python. The inputs come from
the flights' own controller (``commands="controller"``) or from Python each
period, as U1..U4 (``"inputs"``), rotor speeds (``"rotor_speeds"``), thrust and
body rates (``"thrust_rates"``) or thrust and attitude (``"attitude_thrust"``).

The core is the whole-flight loop itself, entered and left at period
boundaries: stepping a flight period by period gives :func:`quadsim.simulate`'s
numbers bit for bit (``tests/test_stepping.py``).

Example::

    from quadsim.io.scenario_file import load_scenario
    from quadsim.sim.stepper import Stepper

    spec = load_scenario("scenarios/seed.toml")
    stepper = Stepper([spec] * 64)
    while stepper.running.any():
        state = stepper.step()        # (64, 12) Euler-angle states, one period later
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from quadsim._jit import layout
from quadsim._jit.status import Status
from quadsim.engine.accumulators import MEASURE_NONE, THRESHOLDS
from quadsim.engine.inputs import RunSettings, inputs_of
from quadsim.engine.kernels import fly_euler
from quadsim.engine.stepping import N_CARRY, Carried, start_each, step_each
from quadsim.sim.batch import (
    BatchInputs,
    check_settings,
    flight_triple,
    numba_threads,
    run_arrays,
)
from quadsim.sim.flight_arrays import flight_arrays
from quadsim.sim.options import OPEN_LOOP_KINDS, OpenLoop

#: Where a stepper's inputs come from: the flights' controller, or one of the open-loop kinds.
COMMAND_MODES = ("controller", *OPEN_LOOP_KINDS)
_PLANTS = {True: (0.0,) * layout.N_EULER_PLANT, False: (0.0,) * layout.N_QUATERNION_PLANT}


class Stepper:
    """N flights of one model, advanced one period per :meth:`step`.

    Parameters
    ----------
    runs : sequence
        :class:`~quadsim.io.scenario_file.RunSpec` objects or
        ``(Preset, StepScenario, ModelOptions)`` triples, at least one. They must share
        everything but the per-vehicle values (parameters, gains, initial state,
        setpoints, seeds): body, options, step size, length and tables. A flight
        stops after its last sample (its scenario's duration).
    commands : str
        ``"controller"`` (default): each flight's own controller. Otherwise the
        inputs :meth:`step` takes each period, one of the open-loop kinds:
        ``"inputs"`` (U1 in N, U2..U4 in N m), ``"rotor_speeds"`` (rad/s),
        ``"thrust_rates"`` (U1 in N, p, q, r in rad/s) or ``"attitude_thrust"``
        (U1 in N, phi, theta, psi in rad); the flights' controller is then
        replaced by these.
    period : float, optional
        Seconds per :meth:`step`: a whole number of the flights' control
        intervals. Default: one control interval.
    threads : int, optional
        Cores to use (numba threads); default all numba has.

    Raises
    ------
    ValueError
        For an empty ``runs``, flights that do not share their model, an unknown
        ``commands``, a bad ``period`` or ``threads``, the reference integrator,
        or a flight the single path refuses (same messages).
    """

    def __init__(
        self,
        runs: Sequence,
        *,
        commands: str = "controller",
        period: float | None = None,
        threads: int | None = None,
    ) -> None:
        if len(runs) == 0:
            raise ValueError("runs: give at least one flight")
        if commands not in COMMAND_MODES:
            raise ValueError(f"commands must be one of {COMMAND_MODES}, got {commands!r}")
        flights = []
        for run in runs:
            chosen, scenario, options = flight_triple(run)
            if options.integrator == "reference":
                raise ValueError("integrator 'reference' (DOP853) cannot be stepped")
            options.require_truth("stepped flights")
            if commands == "controller":
                flights.append(run_arrays(run))  # a loaded run's arrays as the loader built them
                continue
            options = dataclasses.replace(
                options, controller="none", open_loop=OpenLoop(kind=commands), trajectory=None
            )
            flights.append((flight_arrays(chosen, scenario, options), scenario))
        if len({arrays.group for arrays, _ in flights}) > 1:
            raise ValueError(
                "runs: stepped flights must share their model (body, options, step size, "
                "length and tables); only per-vehicle values may differ"
            )
        self._batch = BatchInputs.from_flights(flights)
        first = self._batch.first
        self.dt = first.h  #: the plant step (s)
        decimation = int(first.options[layout.OPT_CONTROL_DECIMATION])
        control_interval = decimation * self.dt
        self.samples = decimation  #: plant samples per :meth:`step`
        if period is not None:
            periods = period / control_interval if period > 0 else 0.0
            if not math.isfinite(periods) or periods < 0.5 or abs(periods - round(periods)) > 1e-9:
                raise ValueError(
                    f"period must be a positive multiple of the control interval "
                    f"{control_interval:g} s, got {period!r}"
                )
            self.samples = round(periods) * decimation
        check_settings(threads, 0)
        self._threads = threads
        self.commands = commands  #: where the inputs come from (see the class docstring)
        size = self._batch.size
        self._plant = _PLANTS[first.kernel is fly_euler]
        self._inputs = inputs_of(self._batch, self._batch.steps)
        self._settings = RunSettings(
            h=self.dt, n=self._batch.n, k0=self._batch.k0, record_every=0, measure=MEASURE_NONE,
            thresholds=THRESHOLDS,
        )  # fmt: skip
        # An open-loop table of one row per vehicle, rewritten by each step (t = 0 held).
        shape = (size if commands != "controller" else 0, 1, 5)
        self._commands = np.zeros(shape)
        self._vehicles = Carried(
            carry=np.zeros((size, N_CARRY)),
            sample=np.zeros(size, dtype=np.int64),
            status=np.zeros(size, dtype=np.int64),
            bad=np.full(size, -1, dtype=np.int64),
            observation=np.zeros((size, layout.N_STATE)),
        )
        self.reset()

    @property
    def size(self) -> int:
        """Number of vehicles."""
        return self._batch.size

    def reset(self, vehicles=None) -> np.ndarray:
        """Put vehicles (default all; indices or a boolean mask) back at t = 0.

        Returns
        -------
        numpy.ndarray
            (N, 12) the Euler-angle states (layout.STATE_NAMES) of all vehicles.
        """
        rows = np.arange(self.size) if vehicles is None else np.arange(self.size)[vehicles]
        rows = np.ascontiguousarray(np.atleast_1d(rows), dtype=np.int64)
        with numba_threads(self._threads):
            start_each(
                self._plant, self._batch.first.variant, self._inputs, self._batch.first.tables,
                self.dt, rows, self._vehicles,
            )  # fmt: skip
        return self.state

    def step(self, commands=None) -> np.ndarray:
        """Advance every running vehicle by one period.

        Parameters
        ----------
        commands : array_like, optional
            (N, 4) the inputs held over the period, in the units of
            ``self.commands``; required unless the flights' controller flies.

        Returns
        -------
        numpy.ndarray
            (N, 12) the Euler-angle states at the new sample (a vehicle that
            stopped keeps the state it stopped in).
        """
        if self.commands == "controller":
            if commands is not None:
                raise ValueError("commands: these flights fly their own controller")
        else:
            values = np.asarray(commands, dtype=float) if commands is not None else None
            if values is None or values.shape != (self.size, 4):
                got = "none" if values is None else f"shape {values.shape}"
                raise ValueError(f"commands: expected shape ({self.size}, 4), got {got}")
            self._commands[:, 0, 1:] = values
        with numba_threads(self._threads):
            step_each(
                self._plant, self._batch.first.variant, self._inputs, self._batch.first.tables,
                self._batch.first.law.address, self._commands, self._settings, self.samples,
                self._vehicles,
            )  # fmt: skip
        return self.state

    @property
    def state(self) -> np.ndarray:
        """(N, 12) the Euler-angle state of each vehicle now (a copy)."""
        return self._vehicles.observation.copy()

    @property
    def t(self) -> np.ndarray:
        """(N,) each vehicle's time (s)."""
        return self._vehicles.sample * self.dt

    @property
    def status(self) -> np.ndarray:
        """(N,) str: each vehicle's :attr:`~quadsim._jit.status.Status.label`: "success"
        while flying or done, else how it stopped ("nonfinite", "gimbal_lock", ...)."""
        return np.array([Status.label_of(code) for code in self._vehicles.status])

    @property
    def running(self) -> np.ndarray:
        """(N,) bool: the vehicles that the next :meth:`step` advances."""
        vehicles = self._vehicles
        return (vehicles.status == layout.STATUS_OK) & (vehicles.sample < self._batch.n - 1)

    @property
    def rotor_speeds(self) -> np.ndarray:
        """(N, 4) each vehicle's rotor speeds now (rad/s; 0 for the seed's ideal actuator)."""
        start = len(self._plant) - layout.N_ROTOR  # the rotors end the plant state
        return self._vehicles.carry[:, start : start + layout.N_ROTOR].copy()
