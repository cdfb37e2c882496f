"""The flights of a sweep: each one's parameter values, drawn or on the grid, and its scenario.

Flight ``i`` belongs to grid point ``i // samples`` (grid points in row-major
order, the first grid key slowest) and is random sample ``i % samples`` there.
Its random draws are a pure function of ``(seed, i, parameter path)``: numpy's
counter-based Philox generator keyed by the seed and a hash of the path, at
counter ``i``. So a chunk of flights draws the same numbers whatever the chunk
size, the chunk order or the machine that flies it, and adding a parameter does
not change the draws of the others.
"""

from __future__ import annotations

import copy

import numpy as np

from quadsim._jit import layout
from quadsim.io import scenario_file as sf
from quadsim.io import schema
from quadsim.io.scenario_file import RunSpec, run_spec_from_dict
from quadsim.sweep.data import NORMAL_SPAN, RandomParameter, SweepSpec, path_tokens

#: Raw 64-bit words of Philox per flight and parameter (one counter block).
_WORDS_PER_FLIGHT = 4
_DTYPES = {"float": np.float64, "int": np.int64, "bool": np.bool_, "str": np.str_}


def draw(parameter: RandomParameter, seed: int, start: int, stop: int) -> np.ndarray:
    """The values of ``parameter`` for flights ``start`` to ``stop - 1``.

    Flight ``i`` reads the four 64-bit words of Philox counter block ``i``
    under the key ``(seed, parameter.key)``; only numpy's raw bit stream is
    used (stable across numpy versions), turned into numbers here:
    53-bit uniforms, Box-Muller normals and scaled integers.

    Returns
    -------
    numpy.ndarray
        float64 values (int64 for ``integers``), ``base * (1 + draw)`` if relative.
    """
    n = stop - start
    generator = np.random.Philox(key=np.array([seed, parameter.key], dtype=np.uint64))
    generator.advance(start)
    words = generator.random_raw(n * _WORDS_PER_FLIGHT).reshape(n, _WORDS_PER_FLIGHT)
    # 53-bit uniforms in [0, 1).
    unit, angle = ((words[:, i] >> np.uint64(11)).astype(np.float64) * 2.0**-53 for i in (0, 1))
    return parameter_values(parameter, unit, angle)


def parameter_values(parameter: RandomParameter, unit: np.ndarray, angle: np.ndarray):
    """The values of ``parameter`` made from two arrays of uniforms in [0, 1).

    ``unit`` alone gives a uniform or integer draw; a normal draw is Box-Muller
    of both. Sweeps take the uniforms from Philox (:func:`draw`), the
    environments from each vehicle's generator (:mod:`quadsim.envs`).

    Returns
    -------
    numpy.ndarray
        float64 values (int64 for ``integers``), ``base * (1 + draw)`` if relative.
    """
    low, high = parameter.bounds
    if parameter.distribution == "integers":
        return low + np.floor(unit * (high - low + 1)).astype(np.int64)
    if parameter.distribution == "uniform":
        values = low + (high - low) * unit
    else:
        # Box-Muller; 1 - unit lies in (0, 1], so the logarithm is finite.
        values = low + high * np.sqrt(-2.0 * np.log1p(-unit)) * np.cos(2.0 * np.pi * angle)
    if parameter.relative:
        values = parameter.base * (1.0 + values)
    return values


def flight_values(spec: SweepSpec, start: int, stop: int) -> dict[str, np.ndarray]:
    """Every swept parameter's value for flights ``start`` to ``stop - 1``, by path.

    A pure function of the spec and the flight numbers: any split into chunks
    gives the same values.
    """
    flights = np.arange(start, stop, dtype=np.int64)
    columns = {}
    if spec.grid:
        indices = np.unravel_index(flights // spec.samples, spec.grid_shape)
        for axis, index in zip(spec.grid, indices, strict=True):
            columns[axis.path] = np.asarray(axis.values, dtype=_DTYPES[axis.kind])[index]
    for parameter in spec.random:
        columns[parameter.path] = draw(parameter, spec.seed, start, stop)
    return columns


def _assign(data: dict, tokens: tuple, value) -> None:
    """Set ``data`` at ``tokens``, creating the tables on the way that are not there.

    Each table and list on the way is replaced by a shallow copy first, so that
    whatever ``data`` shares with another scenario is left as it was.
    """
    node = data
    for token in tokens[:-1]:
        if isinstance(token, str) and token not in node:
            node[token] = {}
        node[token] = copy.copy(node[token])
        node = node[token]
    node[tokens[-1]] = value


def flight_scenario(spec: SweepSpec, overrides: dict) -> dict:
    """The scenario of one flight: the base with ``overrides`` set.

    Only the tables and lists on the overrides' paths are copied: the scenario
    loader does not modify what it reads, so the rest is shared with the base,
    which is left unchanged.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    overrides : dict of str to object
        Parameter path to a Python value (numpy scalars are converted).
    """
    data = dict(spec.base)
    for path, value in overrides.items():
        _assign(data, path_tokens(path), value.item() if isinstance(value, np.generic) else value)
    return data


def flight_run_spec(spec: SweepSpec, overrides: dict, flight: int) -> RunSpec:
    """The :class:`RunSpec` of flight number ``flight`` with its parameter values.

    Raises
    ------
    ScenarioFileError
        If the scenario loader refuses the values (e.g. a drawn negative mass).
    """
    return checked_flight(spec, overrides, flight)[0]


def checked_flight(spec: SweepSpec, overrides: dict, flight: int) -> tuple:
    """:func:`flight_run_spec`, and the flight's arrays that the loader's check built
    (:func:`quadsim.io.scenario_file.checked_flight_from_dict`)."""
    data = flight_scenario(spec, overrides)
    # Checked as a batched flight: the batch keeps no log, so only its tables count.
    return sf.checked_flight_from_dict(
        data, source=spec.scenario_source, name=f"{spec.name}-{flight}", batch=True
    )


def flight_overrides(spec: SweepSpec, columns: dict, row: int) -> dict:
    """Row ``row`` of :func:`flight_values`' columns as Python values by path."""
    return {path: columns[path][row].item() for path in spec.parameters}


def value_range(parameter: RandomParameter, span: float | None = NORMAL_SPAN) -> tuple:
    """The lowest and highest value ``parameter`` takes: its bounds, or mean -+ ``span`` std
    for a normal draw; relative draws scaled by their base."""
    low, high = parameter.bounds
    if parameter.distribution == "normal":
        low, high = low - span * high, low + span * high
    if parameter.relative:
        low, high = sorted(parameter.base * (1.0 + v) for v in (low, high))
    return low, high


def stepped_channels(spec: SweepSpec, table: dict) -> dict[str, np.ndarray]:
    """For each channel the base scenario (or a swept setpoint) steps: which flights step it.

    A channel is stepped in a flight when its setpoint amplitude is not 0; the
    amplitudes are the base scenario's unless ``setpoints.<channel>`` is swept.
    Open-loop and tracking flights step none.
    """
    base = run_spec_from_dict(spec.base, source=spec.scenario_source)
    n = len(table["flight"])
    if not base.closed_loop:
        return {}
    stepped = {}
    for channel, key, amplitude in zip(
        layout.CHANNELS, schema.SETPOINT_CHANNELS, base.scenario.amplitudes, strict=True
    ):
        column = table.get(f"setpoints.{key}")
        mask = np.full(n, amplitude != 0.0) if column is None else np.asarray(column) != 0.0
        if mask.any():
            stepped[channel] = mask
    return stepped
