"""Sweep specifications: many variants of one scenario file (``docs/sweeps.md``).

A sweep spec is a TOML file naming a base scenario file (``docs/scenarios.md``)
and the parameters to vary: a full-factorial ``[grid]`` and seeded ``[random]``
draws. :func:`load_sweep` checks all of it before anything runs, including the
scenario loader's own checks on the first flight and on the flights at every
parameter's extreme values, and returns a :class:`SweepSpec`: plain, picklable
data from which any flight can be rebuilt on any machine.

This module is where the CLI, the environments and users import a spec's names
from; each lives in the module of its concern:

* :mod:`quadsim.sweep.data`: the spec's declared keys (:data:`SWEEP_SPEC`), the checked
  spec (:class:`SweepSpec`, :class:`GridAxis`, :class:`RandomParameter`), its limits and
  the syntax of a parameter path;
* :mod:`quadsim.sweep.draws`: every flight's values (Philox draws keyed by the
  seed, the flight and the path; grid points in row-major order) and scenario;
* :mod:`quadsim.sweep.reader`: :func:`load_sweep` and an environment's
  :func:`randomisation`, with their checks.
"""

from quadsim.sweep.data import (
    DEFAULT_CHUNK_SIZE,
    DEFAULT_SEED,
    DISTRIBUTIONS,
    INTEGER_RANGE_LIMIT,
    LINSPACE_KEYS,
    MAX_CHUNK_SIZE,
    MAX_FLIGHTS,
    MAX_GRID_VALUES,
    NORMAL_SPAN,
    PATH,
    PLOT_KEYS,
    RANDOM_PARAMETER_KEYS,
    RANDOM_SETTINGS,
    SEED_LIMIT,
    SPEC_KEYS,
    SWEEP_OUTPUT_ROOT,
    SWEEP_SPEC,
    TABLE_LAYOUT_VERSION,
    GridAxis,
    RandomParameter,
    SweepSpec,
    SweepSpecError,
    path_tokens,
)
from quadsim.sweep.draws import (
    checked_flight,
    draw,
    flight_overrides,
    flight_run_spec,
    flight_scenario,
    flight_values,
    parameter_values,
    stepped_channels,
    value_range,
)
from quadsim.sweep.reader import load_sweep, randomisation, scenario_schema, schema_paths

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "DEFAULT_SEED",
    "DISTRIBUTIONS",
    "INTEGER_RANGE_LIMIT",
    "LINSPACE_KEYS",
    "MAX_CHUNK_SIZE",
    "MAX_FLIGHTS",
    "MAX_GRID_VALUES",
    "NORMAL_SPAN",
    "PATH",
    "PLOT_KEYS",
    "RANDOM_PARAMETER_KEYS",
    "RANDOM_SETTINGS",
    "SEED_LIMIT",
    "SPEC_KEYS",
    "SWEEP_OUTPUT_ROOT",
    "SWEEP_SPEC",
    "TABLE_LAYOUT_VERSION",
    "GridAxis",
    "RandomParameter",
    "SweepSpec",
    "SweepSpecError",
    "checked_flight",
    "draw",
    "flight_overrides",
    "flight_run_spec",
    "flight_scenario",
    "flight_values",
    "load_sweep",
    "parameter_values",
    "path_tokens",
    "randomisation",
    "scenario_schema",
    "schema_paths",
    "stepped_channels",
    "value_range",
]
