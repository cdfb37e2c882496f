"""Sweeps validate once, then vary: a chunk's per-flight arrays written straight from its values.

:func:`quadsim.sweep.spec.load_sweep` checks a spec once, with the scenario
loader, on its first flight and at every parameter's extremes. A chunk then
needs no loader: :func:`chunk_inputs` builds the first flight's arrays once
(:func:`quadsim.sweep.spec.checked_flight`), repeats them once per flight of the
chunk, as :class:`quadsim.sim.batch.BatchInputs` stacks them, and writes each
swept parameter's column into its entries, with numpy, together with the entries
derived from it (1/m, 1/I, the controller's mass and the PID's initial integral,
the mixer and its inverse). Every value is computed by the same floating-point
operations as :func:`quadsim.sim.flight_arrays.flight_arrays` uses, so the
arrays, and so the table, are those of the per-flight path bit for bit
(``tests/test_sweep_vary.py``).

This holds for the parameters of :func:`varied_entry` whose validity the load's
checks settle: each is checked alone (a positive mass, a non-negative gain or
drag, a finite setpoint, a seed in range), so a value between two accepted
extremes is accepted too, whatever the others are. The checks that couple
parameters are made here for every flight: the mixer's condition number when
the arm length, thrust factor or torque factor are swept, the triangle
inequality of the moments of inertia when one is swept, and wind with some
drag to act through when drag is swept; a flight that fails one is invalid, as
the loader would have it. A chunk whose values switch drag or sensor noise on
or off against the first flight (another compiled model) is built through the
loader. A sweep of any other parameter (the step size, the duration or the step
time, which change the flight's length; wind events and turbulence intensities,
whose tables the flights of a batch share; actuator limits, trajectory keys,
PID output limits, string and boolean keys), of ``initial.euler`` on the
quaternion body, or of the mass, ``g`` or the thrust factor of a vehicle with
rotor actuators (whose hover speed is checked against the motor limit), goes
through the scenario loader flight by flight (:func:`fallback_reason` says why).
"""

from __future__ import annotations

import re

import numpy as np

from quadsim._jit import layout
from quadsim.control import config
from quadsim.io.schema import PID_CHANNELS, SETPOINT_CHANNELS
from quadsim.physics.mixer import YAW_SIGNS, rotor_positions
from quadsim.physics.params import inertia_triangle_holds
from quadsim.sim.batch import BatchInputs, require_batchable
from quadsim.sweep.spec import SweepSpec, checked_flight, flight_overrides, flight_values

#: PID keys written straight into the controller array (each checked alone: >= 0 or > 0);
#: where they sit comes from the PID's declaration (quadsim.control.config).
PID_VARIED_KEYS = ("kp", "ki", "kd", "derivative_filter", "tracking_time")
#: Where the PID's initial altitude integral (m g) sits in the controller array.
_ALTITUDE_INTEGRAL0 = layout.CTRL_BLOCK + config.PID["altitude"] + config.PID_CHANNEL["integral0"]
#: Vehicle fields whose inverse the parameter array also holds.
_INVERSES = {
    layout.PAR_MASS: layout.PAR_INV_MASS,
    layout.PAR_IX: layout.PAR_INV_IX,
    layout.PAR_IY: layout.PAR_INV_IY,
    layout.PAR_IZ: layout.PAR_INV_IZ,
}
#: The principal moments of inertia, whose triangle inequality couples them.
_INERTIA_FIELDS = (layout.PAR_IX, layout.PAR_IY, layout.PAR_IZ)
#: Vehicle fields the mixer is built from.
_MIXER_FIELDS = (layout.PAR_ARM, layout.PAR_B, layout.PAR_D)
#: Vehicle fields a rotor actuator's hover-speed check reads (mixer row 0 is b only).
_HOVER_FIELDS = (layout.PAR_MASS, layout.PAR_G, layout.PAR_B)
#: Initial-state vectors and the state index of their first entry.
_INITIAL = {"position": layout.X, "velocity": layout.VX, "euler": layout.PHI,
            "body_rates": layout.P}  # fmt: skip
_INDEXED = re.compile(r"initial\.(\w+)\[(\d)\]")
#: Aerodynamic vectors and the physics-array index of their first entry.
_DRAG = {"linear_drag": layout.PHYS_DRAG_LIN, "quadratic_drag": layout.PHYS_DRAG_QUAD,
         "rotational_damping": layout.PHYS_ROT_DAMP}  # fmt: skip
_AERODYNAMICS = re.compile(r"aerodynamics\.(\w+)\[(\d)\]")


def varied_entry(path: str) -> tuple[str, int] | None:
    """The array and index a parameter path writes, or None if it is not written directly.

    Returns
    -------
    tuple of (str, int) or None
        ``("par", i)``, ``("gains", i)``, ``("ctrl", i)``, ``("phys", i)``,
        ``("steps", i)``, ``("options", i)``, ``("sensors", i)`` (flat index of
        the (noise, bias) table), ``("state", i)`` (an index of the 12-entry
        Euler-angle state, written into ``initial_euler`` and ``x0``), or
        ``("assumed_mass", 0)`` (the controller's mass, whose initial integral
        follows).
    """
    parts = path.split(".")
    if parts[0] == "vehicle" and len(parts) == 2 and parts[1] in layout.PARAM_FIELDS:
        return "par", layout.PARAM_FIELDS.index(parts[1])
    if parts[:2] == ["controller", "gains"] and len(parts) == 3 and parts[2] in layout.GAIN_FIELDS:
        return "gains", layout.GAIN_FIELDS.index(parts[2])
    if path == "controller.assumed_mass":
        return "assumed_mass", 0
    pid = parts[:2] == ["controller", "pid"] and len(parts) == 4
    if pid and parts[2] in PID_CHANNELS and parts[3] in PID_VARIED_KEYS:
        return "ctrl", layout.CTRL_BLOCK + config.PID[parts[2]] + config.PID_CHANNEL[parts[3]]
    if parts[0] == "setpoints" and len(parts) == 2 and parts[1] in SETPOINT_CHANNELS:
        return "steps", SETPOINT_CHANNELS.index(parts[1])
    if path == "wind.turbulence.seed":
        return "options", layout.OPT_TURBULENCE_SEED
    if path == "sensors.seed":
        return "options", layout.OPT_SENSOR_SEED
    match = _INDEXED.fullmatch(path)
    if match and match[1] in _INITIAL and int(match[2]) < 3:
        return "state", _INITIAL[match[1]] + int(match[2])
    match = _AERODYNAMICS.fullmatch(path)
    if match and match[1] in _DRAG and int(match[2]) < 3:
        return "phys", _DRAG[match[1]] + int(match[2])
    sensors = parts[0] == "sensors" and len(parts) == 3 and parts[1] in ("noise", "bias")
    if sensors and parts[2] in layout.STATE_NAMES:
        # The sensors array is (noise, bias), one entry per state.
        row = ("noise", "bias").index(parts[1])
        return "sensors", row * layout.N_STATE + layout.STATE_NAMES.index(parts[2])
    return None


def first_flight(spec: SweepSpec) -> tuple:
    """(RunSpec, FlightArrays) of flight 0, from the scenario loader (checked at load)."""
    return checked_flight(spec, flight_overrides(spec, flight_values(spec, 0, 1), 0), 0)


def fallback_reason(spec: SweepSpec, run=None) -> str | None:
    """Why the flights of ``spec`` are built through the scenario loader one by one, or None.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    run : RunSpec, optional
        Its first flight (built when not given).
    """
    if run is None:
        run = first_flight(spec)[0]
    kinds = spec.parameter_kinds()
    for path in spec.parameters:
        entry = varied_entry(path)
        if entry is None or kinds[path] not in ("float", "int"):
            return f"{path} is not written straight into the arrays"
        what, index = entry
        if what == "par" and index in _HOVER_FIELDS and run.options.actuator.model == "rotors":
            return f"{path}: the rotor actuator's hover speed is checked flight by flight"
        euler = what == "state" and layout.PHI <= index <= layout.PSI
        if euler and run.options.attitude == "quaternion":
            return f"{path}: the quaternion body's initial attitude is converted per flight"
    return None


def _columns(values: np.ndarray, dtype) -> np.ndarray:
    """A swept column as the loader reads its values: float() of each, or int."""
    return np.asarray(values).astype(dtype)


def chunk_inputs(
    spec: SweepSpec, start: int, stop: int, columns: dict | None = None, first=None
) -> tuple[BatchInputs, np.ndarray] | None:
    """The per-flight arrays of flights ``start`` to ``stop - 1``, with no loader pass per flight.

    Parameters
    ----------
    spec : SweepSpec
        A sweep for which :func:`fallback_reason` is None.
    start, stop : int
        First flight and one past the last.
    columns : dict, optional
        :func:`quadsim.sweep.spec.flight_values` of those flights (computed when not given).
    first : tuple, optional
        :func:`first_flight` of ``spec`` (built when not given).

    Returns
    -------
    tuple of (BatchInputs, numpy.ndarray) or None
        The flights' :class:`~quadsim.sim.batch.BatchInputs`, one row per
        flight, equal to ``BatchInputs.from_flights`` of the flights the
        scenario loader builds (:func:`quadsim.sweep.spec.checked_flight`),
        and a (stop - start,) bool array, False for a flight the loader would
        refuse (a singular mixer; wind with no drag left to act through),
        whose row is not a flight to fly. None when the values switch drag or
        sensor noise on or off against the first flight, which makes flights
        of another compiled model: build that chunk through the loader.

    Raises
    ------
    ValueError
        If a parameter of ``spec`` is not varied here (:func:`fallback_reason`).
    """
    if columns is None:
        columns = flight_values(spec, start, stop)
    run, arrays = first_flight(spec) if first is None else first
    reason = fallback_reason(spec, run)
    if reason is not None:
        raise ValueError(f"{spec.source}: {reason}")
    require_batchable(run.options)
    inputs = BatchInputs.repeated(arrays, run.scenario, stop - start)
    valid = write_values(inputs, run.options, {path: columns[path] for path in spec.parameters})
    return None if valid is None else (inputs, valid)


def write_values(inputs: BatchInputs, options, columns: dict) -> np.ndarray | None:
    """Write parameter values into a batch's rows, with the entries derived from them.

    Parameters
    ----------
    inputs : BatchInputs
        The rows, each a copy of one flight's arrays (changed in place).
    options : ModelOptions
        That flight's model options.
    columns : dict of str to numpy.ndarray
        Parameter path (:func:`varied_entry` is not None) to one value per row.

    Returns
    -------
    numpy.ndarray or None
        As :func:`chunk_inputs`: a bool per row, False for a row the loader
        would refuse; None when the values switch drag or sensor noise on or off.
    """
    n = inputs.size
    valid = np.ones(n, dtype=bool)
    quaternion = options.attitude == "quaternion"
    swept_par = set()
    swept_arrays = set()
    assumed = None
    for path, column in columns.items():
        what, index = varied_entry(path)
        if what == "par":
            inputs.par[:, index] = _columns(column, np.float64)
            swept_par.add(index)
        elif what == "assumed_mass":
            assumed = _columns(column, np.float64)
        elif what == "options":
            inputs.options[:, index] = _columns(column, np.int64)
        elif what == "state":
            column = _columns(column, np.float64)
            inputs.initial_euler[:, index] = column
            # The quaternion body's x0 holds four attitude entries where the Euler body has three.
            shifted = quaternion and index > layout.PSI
            inputs.x0[:, index + 1 if shifted else index] = column
        elif what == "sensors":
            inputs.sensors.reshape(n, -1)[:, index] = _columns(column, np.float64)
        else:  # gains, ctrl, phys, steps
            getattr(inputs, what)[:, index] = _columns(column, np.float64)
        swept_arrays.add(what)
    par = inputs.par
    for field in swept_par & _INVERSES.keys():
        # VehicleParams.to_array: 1.0 / value, correctly rounded as in Python.
        par[:, _INVERSES[field]] = 1.0 / par[:, field]
    if assumed is not None or swept_par & {layout.PAR_MASS, layout.PAR_G}:
        _controller_mass(inputs, options, assumed)
    if swept_par & set(_MIXER_FIELDS):
        valid &= _mixers(inputs, options.frame)
    if swept_par & set(_INERTIA_FIELDS):
        # Two moments swept together can break the triangle inequality between the extremes
        # the load checked one at a time (Ix high while Iz is low): the loader's check, per flight.
        valid &= inertia_triangle_holds(*(par[:, i] for i in _INERTIA_FIELDS))
    if "phys" in swept_arrays:
        coefficients = inputs.phys[:, layout.PHYS_DRAG_LIN : layout.PHYS_ROT_DAMP + 3]
        if not np.array_equal(coefficients.any(axis=1), np.full(n, options.aerodynamics.enabled)):
            return None  # drag switched on or off: another compiled model
        wind = options.wind
        if wind.event_table().shape[0] or wind.turbulence is not None:
            # flight_arrays' check: wind acts on the vehicle only through drag.
            valid &= coefficients[:, : layout.PHYS_ROT_DAMP - layout.PHYS_DRAG_LIN].any(axis=1)
    if "sensors" in swept_arrays and not np.array_equal(
        inputs.sensors.any(axis=(1, 2)), np.full(n, options.sensors.enabled)
    ):
        return None  # noise or bias switched on or off: another compiled model
    return valid


def _controller_mass(inputs: BatchInputs, options, assumed: np.ndarray | None) -> None:
    """ModelOptions.controller_array's mass-dependent entries: the mass the controller
    assumes (the vehicle's unless given) and the PID's initial altitude integral, m g."""
    if assumed is not None:
        mass = assumed
    elif options.controller_mass is None:
        mass = inputs.par[:, layout.PAR_MASS]
    else:
        mass = np.full(inputs.size, options.controller_mass)
    inputs.ctrl[:, layout.CTRL_MASS] = mass
    if options.controller == "pid":  # its block alone is packed
        inputs.ctrl[:, _ALTITUDE_INTEGRAL0] = mass * inputs.par[:, layout.PAR_G]


def _mixers(inputs: BatchInputs, frame: str) -> np.ndarray:
    """Write each flight's mixer and its inverse (physics.mixer); True where it is invertible.

    The rotor positions of arm length l are l times those of arm length 1: the
    frames' unit positions are 0, +-1 or +-sqrt(1/2) products with no rounding
    of their own, so the products equal frame_mixer's entries bit for bit.
    """
    par = inputs.par
    arm, b, d = (par[:, i][:, None] for i in _MIXER_FIELDS)
    positions = arm[:, :, None] * rotor_positions(frame, 1.0)[None]  # (n, rotors, 2)
    x, y = positions[:, :, 0], positions[:, :, 1]
    mixer = np.empty_like(inputs.mixer)
    mixer[:, 0, :] = b  # eq. (3)
    mixer[:, 1, :] = y * b  # eq. (4)
    mixer[:, 2, :] = -x * b  # eq. (5)
    mixer[:, 3, :] = np.asarray(YAW_SIGNS)[None, :] * d  # eq. (6)
    # mixer_inverse's check, for each flight: finite and well conditioned.
    valid = np.isfinite(mixer).all(axis=(1, 2))
    valid[valid] = np.linalg.cond(mixer[valid]) <= 1.0 / np.finfo(float).eps
    inputs.mixer[:] = mixer
    if valid.any():
        inputs.mixer_inv[valid] = np.linalg.inv(mixer[valid])
    return valid
