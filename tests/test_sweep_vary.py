"""Sweeps validate once, then vary (quadsim.sweep.vary): the arrays written straight from a
chunk's values equal those the scenario loader builds flight by flight, bit for bit, and
their derived entries equal hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

import quadsim.sweep.runner
from quadsim._jit import layout
from quadsim.control import config
from quadsim.sim.batch import BatchInputs
from quadsim.sweep.runner import run_chunk
from quadsim.sweep.spec import (
    checked_flight,
    flight_overrides,
    flight_values,
    load_sweep,
    schema_paths,
)
from quadsim.sweep.vary import PID_VARIED_KEYS, chunk_inputs, fallback_reason, varied_entry
from sweep_helpers import BASE, assert_tables_equal, write_spec

#: The per-flight arrays a batch stacks, and the setpoint steps.
FIELDS = (
    "x0", "initial_euler", "options", "par", "gains", "phys", "mixer", "mixer_inv", "ctrl",
    "sensors", "steps",
)  # fmt: skip

#: Base scenarios covering both frames, both bodies, both thrust laws, seed PD and PID,
#: turbulence, sensors and an assumed mass, each with the parameters it can sweep.
SEED_PD_TURBULENCE = """
[vehicle]
frame = "+"
[setpoints]
step_time = 0.05
z = 1.0
phi = 0.2
[simulation]
duration = 0.1
[aerodynamics]
linear_drag = [0.25, 0.25, 0.25]
[wind.turbulence]
sigma = [0.1, 0.1, 0.05]
length_scale = [200.0, 200.0, 50.0]
airspeed = 10.0
seed = 1
[[wind.gust]]
start = 0.02
duration = 0.05
amplitude = [0.0, 0.0, 1.0]
[sensors]
seed = 3
noise = { z = 0.01 }
"""
PID_QUATERNION_X = """
[vehicle]
frame = "x"
[controller]
type = "pid"
assumed_mass = 0.65
[setpoints]
step_time = 0.05
z = 1.0
psi = 0.3
[simulation]
duration = 0.1
attitude = "quaternion"
"""
FORCE_LAW_X_RK4 = """
[vehicle]
preset = "report"
frame = "x"
[controller]
type = "seed-pd"
assumed_mass = 0.7
[setpoints]
step_time = 0.05
theta = 0.4
[simulation]
duration = 0.1
integrator = "rk4"
"""
VEHICLE = [f"vehicle.{name}" for name in layout.PARAM_FIELDS]
COMMON = [
    *VEHICLE,
    *(f"setpoints.{c}" for c in ("z", "phi", "theta", "psi")),
    *(f"initial.{v}[{i}]" for v in ("position", "velocity", "body_rates") for i in range(3)),
    "sensors.seed",
    "controller.assumed_mass",
]
GAINS = [f"controller.gains.{name}" for name in layout.GAIN_FIELDS]
PID = [
    f"controller.pid.{channel}.{key}"
    for channel in ("altitude", "roll", "pitch", "yaw")
    for key in PID_VARIED_KEYS
]
EULER = [f"initial.euler[{i}]" for i in range(3)]
DRAG = [
    f"aerodynamics.{name}[{i}]"
    for name in ("linear_drag", "quadratic_drag", "rotational_damping")
    for i in range(3)
]
SENSORS = [f"sensors.{kind}.{state}" for kind in ("noise", "bias") for state in layout.STATE_NAMES]
BASES = {
    "seed-pd-turbulence": (
        SEED_PD_TURBULENCE,
        [*COMMON, *GAINS, *EULER, *SENSORS, "wind.turbulence.seed"],
    ),
    "pid-quaternion-x": (PID_QUATERNION_X, [*COMMON, *PID, *DRAG]),
    "force-law-x-rk4": (FORCE_LAW_X_RK4, [*COMMON, *GAINS, *EULER]),
}


def _quoted(path: str) -> str:
    return f'"{path}"'


def _ranges(path: str) -> tuple[str, float, float, bool]:
    """A valid (distribution, low, high, relative) for ``path``."""
    if path.endswith("seed"):
        return "integers", 0, 10**9, False
    if path.startswith("vehicle.I"):
        # Within +-7 % of the bases' inertias, independently drawn moments keep the triangle
        # inequality (the script's Iz is 0.87 (Ix + Iy)), which the loader checks.
        return "uniform", -0.07, 0.07, True
    if path.startswith(("vehicle.", "controller.gains.")):
        return "uniform", -0.3, 0.3, True
    if path == "controller.assumed_mass":
        return "uniform", 0.5, 0.9, False
    if path.endswith("tracking_time"):
        return "uniform", 0.1, 2.0, False
    if path.endswith("derivative_filter"):
        return "uniform", 0.0, 0.05, False
    if path.startswith("controller.pid."):
        return "uniform", 0.0, 3.0, False
    if path.startswith(("aerodynamics.", "sensors.noise")):
        # Positive: drag and noise stay on in every flight, as in the first.
        return "uniform", 0.001, 0.5, False
    return "uniform", -0.5, 0.5, False


def random_spec(rng: np.random.Generator, paths: list[str]) -> str:
    """A spec sweeping 2 to 6 of ``paths``: some on a grid (floats, integers), some drawn."""
    chosen = rng.choice(paths, size=int(rng.integers(2, 7)), replace=False)
    grid, random = [], []
    for path in chosen:
        distribution, low, high, relative = _ranges(str(path))
        if len(grid) < 2 and rng.random() < 0.4:
            if distribution == "integers":
                values = sorted({int(v) for v in rng.integers(low, high, 3)})
            elif relative:
                # A grid of a vehicle value or a gain: a range of positive values.
                lowest = {"vehicle.g": 9.0}.get(path, 0.0)
                start, span = (0.007, 0.007) if path.startswith("vehicle.I") else (lowest + 0.05, 1)
                grid.append(f"{_quoted(path)} = {{ start = {start}, stop = "
                            f"{start + span * rng.random()}, num = 3 }}")  # fmt: skip
                continue
            elif rng.random() < 0.3 and low <= 0 and high >= 1:
                values = [0, 1]  # integers on a float key: the loader reads them as floats
            else:
                values = [float(v) for v in rng.uniform(low, high, 2)]
            grid.append(f"{_quoted(path)} = {values}")
        elif distribution == "integers":
            random.append(f"{_quoted(path)} = {{ integers = [{low}, {high}] }}")
        elif relative and rng.random() < 0.3 and not path.startswith("vehicle.I"):
            random.append(f"{_quoted(path)} = {{ normal = [0.0, 0.05], relative = true }}")
        else:
            flag = ", relative = true" if relative else ""
            random.append(f"{_quoted(path)} = {{ uniform = [{low}, {high}]{flag} }}")
    samples = int(rng.integers(3, 9))
    lines = [f"chunk_size = {int(rng.integers(4, 20))}"]
    if grid:
        lines += ["[grid]", *grid]
    if random or not grid:
        lines += ["[random]", f"samples = {samples}", f"seed = {int(rng.integers(0, 1000))}"]
        lines += random or ['"sensors.seed" = { integers = [0, 100] }']
    return "\n".join(lines) + "\n"


def loader_inputs(spec, start: int, stop: int) -> tuple[BatchInputs, np.ndarray]:
    """The per-flight path: each flight through the scenario loader, then stacked."""
    values = flight_values(spec, start, stop)
    flights = [
        checked_flight(spec, flight_overrides(spec, values, row), start + row)
        for row in range(stop - start)
    ]
    return BatchInputs.from_flights([(arrays, run.scenario) for run, arrays in flights]), values


def assert_same_bits(varied: BatchInputs, built: BatchInputs) -> None:
    assert (varied.n, varied.k0) == (built.n, built.k0)
    for name in FIELDS:
        a, b = getattr(varied, name), getattr(built, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        assert a.flags.c_contiguous, name
        # Bits, not values: -0.0 and 0.0, or two NaN, must not pass for each other.
        assert np.array_equal(a.view(np.int64), b.view(np.int64)), name


@pytest.mark.parametrize("trial", range(18))
def test_written_arrays_equal_the_loaders_bit_for_bit_for_random_specs(trial, tmp_path):
    rng = np.random.default_rng(1000 + trial)
    base_name = list(BASES)[trial % len(BASES)]
    base, paths = BASES[base_name]
    body = random_spec(rng, paths)
    spec = load_sweep(write_spec(tmp_path, body, base=base))
    assert fallback_reason(spec) is None, body
    for chunk in sorted({0, spec.n_chunks - 1}):
        start, stop = spec.chunk_bounds(chunk)
        varied, valid = chunk_inputs(spec, start, stop)
        built, _ = loader_inputs(spec, start, stop)
        assert valid.all()
        assert_same_bits(varied, built)


def test_every_directly_written_path_is_covered_by_the_random_specs():
    """Every scenario path (and vector element) written straight is one the random specs draw."""
    drawn = {path for _, paths in BASES.values() for path in paths}
    candidates = [
        element
        for path in schema_paths()
        for element in (path, *(f"{path}[{i}]" for i in range(4)))
    ]
    written = {path for path in candidates if varied_entry(path) is not None}
    assert written == drawn
    assert len(written) == 8 + 8 + 1 + 4 * len(PID_VARIED_KEYS) + 4 + 12 + 2 + 9 + 24


# --- Derived entries against values computed by hand -----------------------------------
def test_inverse_mass_and_inertia_and_the_pid_integral_equal_hand_values(tmp_path):
    spec = load_sweep(
        write_spec(
            tmp_path,
            """[grid]
"vehicle.mass" = [0.5, 0.65, 0.8]
"vehicle.Iz" = [0.01, 0.014]
"vehicle.g" = [9.81, 3.71]
""",
            # The PID flies: its block alone is packed (layout.CTRL_BLOCK).
            base=BASE + '[controller]\ntype = "pid"\n',
        )
    )
    start, stop = spec.chunk_bounds(0)
    inputs, valid = chunk_inputs(spec, start, stop)
    assert valid.all()
    rows = [(m, iz, g) for m in (0.5, 0.65, 0.8) for iz in (0.01, 0.014) for g in (9.81, 3.71)]
    for row, (mass, iz, g) in enumerate(rows):
        par, ctrl = inputs.par[row], inputs.ctrl[row]
        assert par[layout.PAR_MASS] == mass and par[layout.PAR_INV_MASS] == 1.0 / mass
        assert par[layout.PAR_IZ] == iz and par[layout.PAR_INV_IZ] == 1.0 / iz
        # Ix and Iy stay Table 1's 7.5e-3 kg m^2.
        assert par[layout.PAR_INV_IX] == 1.0 / 7.5e-3 == par[layout.PAR_INV_IY]
        # No assumed mass: the controllers assume the vehicle's; the PID starts at m g.
        assert ctrl[layout.CTRL_MASS] == mass
        integral0 = layout.CTRL_BLOCK + config.PID["altitude"] + config.PID_CHANNEL["integral0"]
        assert ctrl[integral0] == mass * g


def test_swept_arm_length_gives_the_hand_written_plus_mixer_and_its_inverse(tmp_path):
    spec = load_sweep(write_spec(tmp_path, '[grid]\n"vehicle.arm_length" = [0.1, 0.23, 0.5]\n'))
    inputs, valid = chunk_inputs(spec, *spec.chunk_bounds(0))
    assert valid.all()
    b, d = 3.13e-5, 7.5e-7  # Table 1
    for row, arm in enumerate((0.1, 0.23, 0.5)):
        lb = arm * b
        # Eq. (7): U1 = b sum w^2, U2 = l b (w4^2 - w2^2), U3 = l b (w1^2 - w3^2), U4 = d (...).
        expected = np.array(
            [[b, b, b, b], [0.0, -lb, 0.0, lb], [lb, 0.0, -lb, 0.0], [-d, d, -d, d]]
        )
        assert np.array_equal(inputs.mixer[row], expected)
        # The inverse by hand: w1^2 = U1/4b + U3/2lb - U4/4d, and so on.
        inverse = np.array(
            [
                [1 / (4 * b), 0.0, 1 / (2 * lb), -1 / (4 * d)],
                [1 / (4 * b), -1 / (2 * lb), 0.0, 1 / (4 * d)],
                [1 / (4 * b), 0.0, -1 / (2 * lb), -1 / (4 * d)],
                [1 / (4 * b), 1 / (2 * lb), 0.0, 1 / (4 * d)],
            ]
        )
        np.testing.assert_allclose(inputs.mixer_inv[row], inverse, rtol=1e-12, atol=0)


def test_an_x_frame_mixer_has_the_rotors_at_45_degrees(tmp_path):
    spec = load_sweep(
        write_spec(
            tmp_path,
            '[grid]\n"vehicle.arm_length" = [0.3]\n"vehicle.thrust_factor" = [2e-5, 4e-5]\n',
            base='[vehicle]\nframe = "x"\n',
        )
    )
    inputs, _ = chunk_inputs(spec, *spec.chunk_bounds(0))
    for row, b in enumerate((2e-5, 4e-5)):
        # M1 at (-l, -l)/sqrt(2), M2 at (l, -l)/sqrt(2), M3 = -M1, M4 = -M2.
        a = 0.3 * math.sqrt(0.5) * b
        expected = [[b] * 4, [-a, -a, a, a], [a, -a, -a, a], [-7.5e-7, 7.5e-7, -7.5e-7, 7.5e-7]]
        np.testing.assert_allclose(inputs.mixer[row], expected, rtol=1e-15, atol=0)


def test_quaternion_body_rates_land_after_the_four_quaternion_entries(tmp_path):
    spec = load_sweep(
        write_spec(
            tmp_path,
            '[grid]\n"initial.body_rates[1]" = [0.25, -0.5]\n"initial.position[2]" = [2.0]\n',
            base=PID_QUATERNION_X,
        )
    )
    inputs, _ = chunk_inputs(spec, *spec.chunk_bounds(0))
    # x0 = x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r, then four rotor speeds.
    assert inputs.x0.shape == (2, 17)
    assert list(inputs.x0[:, 11]) == [0.25, -0.5] and list(inputs.x0[:, 2]) == [2.0, 2.0]
    assert list(inputs.x0[:, 6]) == [1.0, 1.0]  # the identity quaternion, untouched
    assert list(inputs.initial_euler[:, layout.Q]) == [0.25, -0.5]


def test_a_singular_mixer_is_an_invalid_flight_as_the_loader_says(tmp_path):
    # Each value alone gives a mixer of condition below 1/eps; together (b large, d tiny)
    # it is above, and the loader refuses that flight.
    spec = load_sweep(
        write_spec(
            tmp_path,
            '[grid]\n"vehicle.thrust_factor" = [3.13e-5, 1e-2]\n'
            '"vehicle.torque_factor" = [7.5e-7, 1e-18]\n',
        )
    )
    inputs, valid = chunk_inputs(spec, *spec.chunk_bounds(0))
    refused = []
    values = flight_values(spec, 0, 4)
    for row in range(4):
        try:
            checked_flight(spec, flight_overrides(spec, values, row), row)
            refused.append(False)
        except ValueError:
            refused.append(True)
    assert refused == [False, False, False, True]
    assert list(valid) == [True, True, True, False]
    cond = np.linalg.cond(inputs.mixer[3])
    assert cond > 1 / np.finfo(float).eps > np.linalg.cond(inputs.mixer[2])


def test_wind_with_no_drag_left_is_an_invalid_flight_as_the_loader_says(tmp_path):
    base = SEED_PD_TURBULENCE.replace(
        "linear_drag = [0.25, 0.25, 0.25]",
        "linear_drag = [0.25, 0.25, 0.25]\nrotational_damping = [0.01, 0.01, 0.01]",
    )
    axes = "".join(f'"aerodynamics.linear_drag[{i}]" = [0.25, 0.0]\n' for i in range(3))
    spec = load_sweep(write_spec(tmp_path, f"[grid]\n{axes}", base=base))
    inputs, valid = chunk_inputs(spec, *spec.chunk_bounds(0))
    # Only the last flight has no linear (and no quadratic) drag for the gust to act through.
    assert list(valid) == [True] * 7 + [False]
    assert list(inputs.phys[7, layout.PHYS_DRAG_LIN : layout.PHYS_DRAG_LIN + 3]) == [0.0] * 3
    with pytest.raises(ValueError, match="wind: acts on the vehicle only through drag"):
        checked_flight(spec, flight_overrides(spec, flight_values(spec, 7, 8), 0), 7)


def test_values_that_switch_drag_off_build_that_chunk_through_the_loader(tmp_path):
    spec = load_sweep(
        write_spec(
            tmp_path,
            'chunk_size = 2\n[grid]\n"aerodynamics.linear_drag[0]" = [0.25, 0.5, 0.0]\n',
            base=BASE + "[aerodynamics]\nlinear_drag = [0.25, 0.0, 0.0]\n",
        )
    )
    assert fallback_reason(spec) is None
    assert chunk_inputs(spec, *spec.chunk_bounds(0)) is not None
    # Flight 2 flies without drag: the model of another compiled variant than flight 0's.
    assert chunk_inputs(spec, *spec.chunk_bounds(1)) is None


# --- What falls back to the loader -------------------------------------------------------
@pytest.mark.parametrize(
    ("base", "body", "why"),
    [
        (BASE, '[grid]\n"simulation.dt" = [1e-3, 2e-3]\n', "simulation.dt"),
        (BASE, '[grid]\n"setpoints.step_time" = [0.5, 1.0]\n', "setpoints.step_time"),
        (BASE, '[grid]\n"controller.type" = ["seed-pd", "pid"]\n', "controller.type"),
        (PID_QUATERNION_X, '[grid]\n"controller.pid.altitude.output_max" = [50.0, 90.0]\n',
         "output_max"),
        (BASE + '[actuator]\nmodel = "rotors"\nmax_speed = 1000.0\n',
         '[grid]\n"vehicle.mass" = [0.6, 0.7]\n', "hover speed"),
        (PID_QUATERNION_X, '[grid]\n"initial.euler[0]" = [0.1, 0.2]\n', "quaternion"),
    ],
)  # fmt: skip
def test_parameters_not_written_straight_fall_back_to_the_loader(base, body, why, tmp_path):
    try:
        spec = load_sweep(write_spec(tmp_path, body, base=base))
    except ValueError as error:  # a spec the load refuses is no case of this test
        pytest.fail(str(error))
    reason = fallback_reason(spec)
    assert reason is not None and why in reason
    with pytest.raises(ValueError, match=r"not written straight|hover|quaternion"):
        chunk_inputs(spec, *spec.chunk_bounds(0))


# --- The flown table ----------------------------------------------------------------------
def test_a_chunk_flown_from_written_arrays_equals_the_per_flight_chunk(tmp_path, monkeypatch):
    spec = load_sweep(
        write_spec(
            tmp_path,
            """chunk_size = 12
[grid]
"controller.gains.kp_z" = [1.5, 2.5]
[random]
samples = 6
seed = 4
"vehicle.mass" = { uniform = [-0.2, 0.2], relative = true }
"vehicle.Iy" = { normal = [0.0, 0.1], relative = true }
"setpoints.phi" = { uniform = [0.1, 0.6] }
"initial.velocity[2]" = { uniform = [-0.5, 0.5] }
""",
        )
    )
    varied = run_chunk(spec, 0)
    monkeypatch.setattr(quadsim.sweep.runner, "fallback_reason", lambda *_: "forced")
    per_flight = run_chunk(spec, 0)
    assert_tables_equal(varied, per_flight)
    assert set(varied["status"]) == {"success"}
