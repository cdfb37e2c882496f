"""A run specification: one flight and what to write about it, as a scenario file gives it.

The scenario loader (:mod:`quadsim.io.scenario_file`) returns one; analysis
(:func:`quadsim.analysis.measure.fly`), tuning and sweeps take it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from quadsim.control import registry
from quadsim.physics.params import Preset
from quadsim.sim.options import ModelOptions
from quadsim.sim.result import SimulationResult
from quadsim.sim.scenario import StepScenario

if TYPE_CHECKING:  # the flight's arrays need numba, which reading a file alone does not
    from quadsim.sim.flight_arrays import FlightArrays

#: Whether figures are written unless ``output.figures`` says otherwise.
DEFAULT_FIGURES = True


@dataclass(frozen=True)
class RunSpec:
    """Everything one scenario file asks for: the flight and what to write.

    Attributes
    ----------
    name : str
        Name of the run (default the file's stem); ``quadsim run`` writes into
        ``out/<name>`` by default.
    description : str
        Free text from the file.
    preset : Preset
        Vehicle, gains and thrust law.
    scenario : StepScenario
        Setpoint steps (none in open loop), duration, step size, initial state.
    options : ModelOptions
        The model beyond the seed, the controller and the open-loop inputs.
    figures : bool
        Whether ``quadsim run`` writes figures.
    record_every : int
        The trajectory keeps every this many samples (``output.record_every``);
        the metrics are those of every sample.
    flight : FlightArrays or None
        The flight's arrays as the scenario loader built and checked them
        (:meth:`with_flight`), or None.
    """

    name: str
    description: str
    preset: Preset
    scenario: StepScenario
    options: ModelOptions
    figures: bool = DEFAULT_FIGURES
    record_every: int = 1
    # Not an argument: dataclasses.replace, which may change the flight, leaves it None.
    _flight: FlightArrays | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def flight(self) -> FlightArrays | None:
        """The flight's arrays (:func:`quadsim.sim.flight_arrays.flight_arrays`) as the
        scenario loader built and checked them, memory included: read-only, flown by
        :meth:`simulate`, :func:`quadsim.sim.batch.fly_batch` and the stepper without
        being built again. None for a run made otherwise, or changed since
        (``dataclasses.replace`` leaves it None)."""
        return self._flight

    def with_flight(self, arrays: FlightArrays) -> RunSpec:
        """This run keeping ``arrays``, its flight's arrays built and checked for its
        ``record_every`` (sealed: read-only from now on)."""
        kept = dataclasses.replace(self)
        object.__setattr__(kept, "_flight", arrays.sealed())
        return kept

    @property
    def closed_loop(self) -> bool:
        """True if its controller flies setpoint steps (the seed's PD, the PID, the LQR, a
        user's that does)."""
        return registry.controller(self.options.controller).setpoint_steps

    @property
    def tracking(self) -> bool:
        """True if a tracking controller follows a trajectory."""
        return registry.controller(self.options.controller).tracks_trajectory

    def simulate(self) -> SimulationResult:
        """Fly the run: :func:`quadsim.simulate` of its preset, scenario and options, on
        :attr:`flight` when the loader kept it (checked then: not built again)."""
        # Imported here: reading a scenario file does not need the compiled loops.
        from quadsim.sim.simulation import fly_checked, simulate

        if self._flight is None:
            return simulate(
                self.preset, self.scenario, self.options, record_every=self.record_every
            )
        return fly_checked(
            self.preset, self.scenario, self.options, self._flight, record_every=self.record_every
        )
