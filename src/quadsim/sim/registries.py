"""The integrators, actuator models and disturbance (wind) models, one record each.

The controllers' records, which carry more (configuration, compiled constants),
are in :mod:`quadsim.control.registry`. These records name each option and say
what it is; the option tuples of :mod:`quadsim.sim.options`, the codes the
compiled loop receives, the scenario file's choices and ``quadsim run --help``
read them, and ``tests/test_registry.py`` checks each against the schema and
``docs/scenarios.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

from quadsim._jit import layout


@dataclass(frozen=True)
class IntegratorRecord:
    """A time-stepping rule (``simulation.integrator``, ``ModelOptions.integrator``).

    Attributes
    ----------
    name : str
        Its name in files and options.
    code : int
        ``layout.INTEGRATOR_*`` code the compiled loop specialises on; the reference,
        which flies outside the compiled loop, carries explicit Euler's in the arrays
        it shares with it.
    order : int
        Global order of accuracy.
    compiled : bool
        It runs in the compiled loop (:mod:`quadsim.engine.integrators`); False: in
        :mod:`quadsim.sim.reference` (scipy), for validation.
    deterministic_only : bool
        It refuses turbulence and sensor noise.
    summary : str
        One line for the CLI's help.
    """

    name: str
    code: int
    order: int
    compiled: bool
    deterministic_only: bool
    summary: str


@dataclass(frozen=True)
class ActuatorRecord:
    """How U1..U4 reach the body (``actuator.model``, :class:`~quadsim.sim.options.Actuator`).

    Attributes
    ----------
    name : str
        Its name in files and options.
    code : int
        ``layout.ACTUATOR_*`` code (``layout.OPT_ACTUATOR``).
    rotor_speeds : bool
        It models rotor speeds (limits, lag), which needs the loop beyond the seed's model.
    summary : str
        One line for the CLI's help.
    """

    name: str
    code: int
    rotor_speeds: bool
    summary: str


@dataclass(frozen=True)
class DisturbanceRecord:
    """A wind model, a key of ``[wind]`` (:class:`quadsim.physics.wind.Wind`).

    Attributes
    ----------
    name : str
        Its key in ``[wind]``.
    field : str
        The :class:`~quadsim.physics.wind.Wind` field holding it.
    repeated : bool
        Any number of them (an array of tables, ``[[wind.<name>]]``).
    stateful : bool
        It has a state the loop advances each step (a shaping filter), not a table of time.
    seeded : bool
        It draws random numbers from a seed (a counter-based stream: reproducible).
    summary : str
        One line for the CLI's help.
    """

    name: str
    field: str
    repeated: bool
    stateful: bool
    seeded: bool
    summary: str


#: Every integrator, in the order of the docs.
INTEGRATORS = (
    IntegratorRecord(
        name="euler", code=layout.INTEGRATOR_EULER, order=1, compiled=True,
        deterministic_only=False, summary="explicit Euler, eq. (30), the seed's",
    ),
    IntegratorRecord(
        name="semi-implicit", code=layout.INTEGRATOR_SEMI_IMPLICIT, order=1, compiled=True,
        deterministic_only=False,
        summary="semi-implicit (symplectic) Euler: velocities first, then positions and angles",
    ),
    IntegratorRecord(
        name="rk4", code=layout.INTEGRATOR_RK4, order=4, compiled=True,
        deterministic_only=False, summary="classic Runge-Kutta",
    ),
    IntegratorRecord(
        name="reference", code=layout.INTEGRATOR_EULER, order=8, compiled=False,
        deterministic_only=True,
        summary="scipy's adaptive DOP853 at rtol 1e-10, for validation (slow)",
    ),
)  # fmt: skip
#: Every actuator model.
ACTUATORS = (
    ActuatorRecord(
        name="ideal", code=layout.ACTUATOR_IDEAL, rotor_speeds=False,
        summary="U1..U4 act as commanded (the seed's)",
    ),
    ActuatorRecord(
        name="rotors", code=layout.ACTUATOR_ROTORS, rotor_speeds=True,
        summary="allocated to speed-limited rotors, optionally through a first-order lag",
    ),
)  # fmt: skip
#: Every wind model; they add up.
DISTURBANCES = (
    DisturbanceRecord(
        name="constant", field="constant", repeated=False, stateful=False, seeded=False,
        summary="steady wind",
    ),
    DisturbanceRecord(
        name="step", field="steps", repeated=True, stateful=False, seeded=False,
        summary="a wind velocity added from a time on",
    ),
    DisturbanceRecord(
        name="gust", field="gusts", repeated=True, stateful=False, seeded=False,
        summary="a 1 - cos gust over an interval",
    ),
    DisturbanceRecord(
        name="turbulence", field="turbulence", repeated=False, stateful=True, seeded=True,
        summary="Dryden turbulence, a seeded shaping filter",
    ),
)  # fmt: skip

_INTEGRATORS = {record.name: record for record in INTEGRATORS}
_ACTUATORS = {record.name: record for record in ACTUATORS}


def integrator(name: str) -> IntegratorRecord:
    """The record of integrator ``name`` (a ``ValueError`` listing them if none)."""
    if name not in _INTEGRATORS:
        choices = ", ".join(map(repr, _INTEGRATORS))
        raise ValueError(f"integrator must be one of {choices}; got {name!r}")
    return _INTEGRATORS[name]


def actuator(name: str) -> ActuatorRecord:
    """The record of actuator model ``name`` (a ``ValueError`` listing them if none)."""
    if name not in _ACTUATORS:
        choices = ", ".join(map(repr, _ACTUATORS))
        raise ValueError(f"actuator.model must be one of {choices}; got {name!r}")
    return _ACTUATORS[name]
