"""The environments' float32 path (issue 29, item 1): the plant steps in float32, their
machine code without float64 arithmetic, the float32 sine and cosine, and float32 episodes
against float64 episodes of the same seeds."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from numba import njit, types

import scenario_helpers as helpers
from quadsim._jit import layout
from quadsim._jit.precision import float_kind, real
from quadsim._jit.trig import sin_cos
from quadsim.engine import env_kernel
from quadsim.engine.kernels import switch_tag

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from quadsim.envs.environments import QuadsimEnv, QuadsimVectorEnv  # noqa: E402
from quadsim.sim.fleet import ACTION_MODES  # noqa: E402

#: Positions of float32 and float64 episodes of the same seeds may differ by this much (m):
#: float32 rounds a state entry of about 1 m to 6e-8 m, and an episode's 5000 plant steps
#: accumulate such roundings (measured: 2.0e-5, 3.6e-5 and 1.9e-5 m over the three kinds of
#: episode below).
POSITION_TOLERANCE = 1e-4


def test_the_precision_rule_of_the_compiled_helpers():
    assert float_kind(types.float32, types.int64, types.UniTuple(types.float32, 3)) == types.float32
    assert float_kind(types.float32, types.float64) == types.float64
    assert float_kind(types.int64) == types.float64  # no float given: float64

    @njit
    def constants(x):
        return real(0.1, x), real(3, x)

    single = constants(np.float32(1.0))
    assert [type(v) for v in single] == [float, float]  # numba boxes both as Python floats
    assert single[0] == float(np.float32(0.1)) != 0.1  # rounded to float32
    assert constants(1.0) == (0.1, 3.0)  # float64 data: the constants themselves


def test_the_float32_sine_and_cosine_are_within_float32_rounding():
    @njit
    def both(x):
        out = np.empty((2, x.size), x.dtype)
        for i in range(x.size):
            out[0, i], out[1, i] = sin_cos(x[i])
        return out

    rng = np.random.default_rng(0)
    for bound, ulps in ((np.pi / 4, 1.0), (4.0, 2.0), (100.0, 2.0)):
        x = rng.uniform(-bound, bound, 200_000).astype(np.float32)
        got = both(x)
        assert got.dtype == np.float32
        for values, exact in ((got[0], np.sin(x.astype(np.float64))),
                              (got[1], np.cos(x.astype(np.float64)))):  # fmt: skip
            error = np.abs(values - exact)
            # Within `ulps` units of the float32 spacing at 1 (absolute: the reduction by
            # multiples of pi/2 leaves an absolute error, relative near the zeros).
            assert error.max() <= ulps * np.spacing(np.float32(1.0)), (bound, error.max())
    # The float64 sine is the float64 one, unchanged by the float32 twin.
    assert both(np.array([0.5]))[0, 0] == sin_cos(0.5)[0]


def test_the_float32_arc_tangent_and_arc_sine_are_within_float32_rounding():
    from quadsim._jit.trig import asin, atan2

    @njit
    def both(y, x, s):
        out = np.empty((2, x.size), x.dtype)
        for i in range(x.size):
            out[0, i], out[1, i] = atan2(y[i], x[i]), asin(s[i])
        return out

    rng = np.random.default_rng(1)
    y, x = (rng.normal(size=200_000).astype(np.float32) for _ in range(2))
    s = rng.uniform(-1.0, 1.0, 200_000).astype(np.float32)
    got = both(y, x, s)
    assert got.dtype == np.float32
    unit = np.spacing(np.float32(1.0))
    angle = np.arctan2(y.astype(np.float64), x.astype(np.float64))
    assert np.abs(got[0] - angle).max() <= 3 * unit  # near +-pi float32's own spacing is 2 units
    assert np.abs(got[1] - np.arcsin(s.astype(np.float64))).max() <= 2 * unit
    edges = both(np.array([0.0, 0.0, -0.0, 1.0, np.nan], np.float32),
                 np.array([0.0, -1.0, -1.0, 0.0, 1.0], np.float32),
                 np.ones(5, np.float32))  # fmt: skip
    np.testing.assert_array_equal(edges[0], np.float32([0.0, np.pi, -np.pi, np.pi / 2, np.nan]))
    assert edges[1, 0] == np.float32(np.pi / 2)


#: A float64 arithmetic instruction of LLVM IR, scalar or vector (conversions excepted).
FLOAT64_ARITHMETIC = re.compile(
    r"= (?:fadd|fsub|fmul|fdiv|frem|fneg|fcmp \w+|select i1|select <\d+ x i1>)[^=]*?"
    r"(?:<\d+ x double>|double) |@llvm\.\w+\.(?:v\d+)?f64\b"
)


def _own_ir(function, *arguments) -> str:
    """The LLVM IR of the body of the compiled ``function`` (a numba dispatcher) for
    ``arguments``: the function itself, not the wrappers that unbox its Python arguments.

    numba keeps the IR of what it compiled in this process, not of what it loaded from the
    cache: a cold run reads the variant the suite compiles anyway (20-30 s saved), a warm
    one compiles it afresh from its source.
    """
    function(*arguments)
    signature = tuple(function.typeof_pyval(argument) for argument in arguments)
    if function.stats.cache_misses[signature] == 0:  # loaded: compile afresh
        function = njit(error_model="numpy")(function.py_func)
        function(*arguments)
        (signature,) = function.signatures
    ir = function.inspect_llvm(signature)
    mangled = f"{function.py_func.__module__}.{function.__name__}".split(".")
    prefix = "@_ZN" + "".join(f"{len(part)}{part}" for part in mangled)
    (body,) = [f for f in ir.split("\ndefine ")
               if re.search(r"@[\w.]+", f).group().startswith(prefix)]  # fmt: skip
    return body


def _plant_steps_ir(dtype) -> str:
    """The IR of the environments' plant steps for a table of ``dtype``: the quaternion
    body with every option's loads, RK4 and the ground."""
    width = len(env_kernel.ENV_BLOCK)
    table = np.zeros((env_kernel._T_X + layout.N_QUATERNION_PLANT) * width, dtype)
    constants = np.zeros(env_kernel.N_CONSTANT_ROWS * width, dtype)
    return _own_ir(env_kernel._plant_steps, table, constants, (0.0,) * layout.N_QUATERNION_PLANT,
                   switch_tag(layout.INTEGRATOR_RK4), (0,) * layout.N_OPTION, True, 0.001, 1,
                   env_kernel.ENV_BLOCK)  # fmt: skip


def test_the_float32_plant_steps_hold_no_float64_arithmetic():
    body = _plant_steps_ir(np.float32)
    # The instructions: the lines after the signature (which declares h a double).
    doubles = [line.strip() for line in body.splitlines()[1:] if "double" in line]
    # The one float64 number is the step h, a float64 argument, rounded once on entry.
    assert len(doubles) == 1 and re.fullmatch(r"%\S+ = fptrunc double %arg\.h to float",
                                              doubles[0]), doubles[:5]  # fmt: skip
    fused = set(re.findall(r"@llvm\.fma\.\w+", body))  # the fused multiply-adds of RK4, trig
    assert fused and all(name.endswith("f32") for name in fused), fused
    # The float64 variant computes in float64 (the check finds what it looks for).
    assert FLOAT64_ARITHMETIC.search(_plant_steps_ir(np.float64))


# --- Batched flights ------------------------------------------------------------------


def _seed_batch(count: int, body: str):
    """Seed-model flights of their own mass, inertia, gains, start and step (test_batch's),
    3 s each."""
    from test_batch import seed_variants

    return seed_variants(count, body)


def test_the_float32_batch_loop_holds_no_float64_arithmetic():
    from quadsim.engine import batch_kernel
    from quadsim.engine.accumulators import MEASURE_STEP, THRESHOLDS
    from quadsim.engine.inputs import BatchOutputs, RunSettings, inputs_of
    from quadsim.sim.batch import BatchInputs
    from quadsim.sim.flight_arrays import flight_arrays

    runs = _seed_batch(4, "euler")  # the Euler-angle body, explicit Euler: the seed's
    batch = BatchInputs.from_flights([(flight_arrays(r.preset, r.scenario, r.options), r.scenario)
                                      for r in runs])  # fmt: skip
    settings = RunSettings(h=batch.first.h, n=batch.n, k0=batch.k0, record_every=0,
                           measure=MEASURE_STEP, thresholds=THRESHOLDS)  # fmt: skip
    n = batch.size
    out = BatchOutputs(
        acc=np.empty((layout.N_ACCUMULATOR, n)), status=np.empty(n, np.int64),
        n_valid=np.empty(n, np.int64), touchdown=np.empty((2, n)), record=np.empty((1, 12, 1)),
        estimation=np.empty((6, n)),
    )  # fmt: skip
    options = tuple(int(v) for v in batch.first.options[: layout.N_OPTION])
    integrator = switch_tag(batch.first.options[layout.OPT_INTEGRATOR])
    body = _own_ir(batch_kernel._fly_vectorised_block, batch_kernel._EULER_BODY,
                   batch_kernel.BLOCK, integrator, options, 0, n, inputs_of(batch, batch.steps),
                   settings, out, np.float32)  # fmt: skip
    assert not FLOAT64_ARITHMETIC.search(body), FLOAT64_ARITHMETIC.search(body)
    # The block's samples do compute in float32: the inputs are rounded to it once.
    assert "fmul <8 x float>" in body or "fmul <4 x float>" in body
    assert "fptrunc double" in body


@pytest.mark.parametrize("body", ["euler", "quaternion"])
def test_float32_batches_measure_what_float64_batches_do(body):
    from quadsim.sim.batch import fly_batch

    runs = _seed_batch(64, body)
    wide = fly_batch(runs, record_every=100)
    narrow = fly_batch(runs, record_every=100, precision="float32")
    np.testing.assert_array_equal(narrow.status, wide.status)
    for name, values in wide.metrics.items():
        other = narrow.metrics[name]
        np.testing.assert_array_equal(np.isnan(other), np.isnan(values), err_msg=name)
        if name.endswith(("t98", "settling_time", "rise_time", "t_end")):
            # Sample times: a float32 rounding may move a threshold crossing by one sample
            # at most (none did in 1000 flights measured).
            assert np.nanmax(np.abs(other - values)) <= runs[0].scenario.dt * 1.001, name
        elif name.endswith("overshoot"):
            assert np.nanmax(np.abs(other - values), initial=0.0) < 1e-3, name  # % points
        elif name.endswith("final_error"):
            assert np.nanmax(np.abs(other - values)) < 1e-4, name  # m or rad
    # The recorded states: float32 rounding of numbers up to about 10 (m, m/s, rad).
    error = np.abs(narrow.trajectories - wide.trajectories)
    assert 0.0 < np.nanmax(error) < 1e-4 * max(1.0, np.nanmax(np.abs(wide.trajectories)))


def test_float32_batches_are_refused_beyond_the_seed_model_and_a_bad_precision_by_name():
    from quadsim.sim.batch import fly_batch

    cascade = helpers.run_of(helpers.scenario_data("cascade_step", 0.5))
    with pytest.raises(ValueError, match=r"^precision 'float32' flies the seed's model only"):
        fly_batch([cascade], precision="float32")
    with pytest.raises(ValueError, match=r"^precision must be one of \['float32', 'float64'\]"):
        fly_batch(_seed_batch(1, "euler"), precision="half")


# --- Sweeps ---------------------------------------------------------------------------

_GRID = """
[grid]
"controller.gains.kp_z" = [1.5, 2.5]
"vehicle.mass" = { start = 0.5, stop = 0.8, num = 4 }
"""


def test_a_float32_sweep_measures_what_the_float64_sweep_does(tmp_path):
    from quadsim.sweep.runner import run_sweep
    from quadsim.sweep.spec import load_sweep
    from sweep_helpers import final_table, write_spec

    tables = {}
    for precision in ("float64", "float32"):
        spec = load_sweep(write_spec(tmp_path / precision, f'precision = "{precision}"\n{_GRID}'))
        assert spec.precision == precision
        result = run_sweep(spec, tmp_path / precision / "out")
        assert json.loads((result.out / "manifest.json").read_text())["precision"] == precision
        tables[precision] = final_table(result)
    wide, narrow = tables["float64"], tables["float32"]
    assert list(narrow["status"]) == list(wide["status"]) == ["success"] * 8
    for name in ("altitude_t98", "altitude_settling_time", "roll_rise_time"):
        np.testing.assert_array_equal(narrow[name], wide[name])
    difference = np.abs(narrow["altitude_final_error"] - wide["altitude_final_error"])
    assert 0.0 < difference.max() < 1e-4  # float32 did fly, and close to float64


def test_a_float32_sweep_beyond_the_seed_model_is_refused_at_load_naming_the_key(tmp_path):
    from quadsim.sweep.data import SweepSpecError
    from quadsim.sweep.spec import load_sweep
    from sweep_helpers import write_spec

    beyond = "[aerodynamics]\nlinear_drag = [0.1, 0.1, 0.1]\n[simulation]\nduration = 1.0\n"
    path = write_spec(tmp_path, f'precision = "float32"\n{_GRID}', base=beyond)
    with pytest.raises(SweepSpecError, match=r"precision: 'float32' flies the seed's model only"):
        load_sweep(path)


# --- Environments -------------------------------------------------------------------
# Last in the file: the float32 environment's kernel is test_envs' too, and by now the other
# test process has usually compiled it (the two processes compiling it at once took 20 s
# of CPU each).


def _episode(precision, actions, task="Hover", **keywords):
    """Positions (steps, N, 3) and each vehicle's first terminated step (-1: none)."""
    envs = QuadsimVectorEnv(task, actions.shape[1], precision=precision, **keywords)
    envs.reset(seed=7)
    positions, ended = [], np.full(actions.shape[1], -1)
    for k, action in enumerate(actions):
        terminated = envs.step(action)[2]
        positions.append(envs.fleet.x[:, :3].astype(np.float64))
        ended[terminated & (ended < 0)] = k
    assert envs.fleet.x.dtype == np.dtype(precision)
    return np.array(positions), ended


@pytest.mark.parametrize(
    ("action_mode", "spread"), [("setpoints", 0.0), ("thrust_rates", 0.0), ("thrust_rates", 1.0)]
)
def test_float32_episodes_follow_the_float64_ones_of_the_same_seeds(action_mode, spread):
    # 5 s of hover: the scenario's controller holding the hover setpoint (no vehicle ends
    # its episode), or the hover action of the thrust and rates (the vehicles drift from
    # their random starts); or uniform random actions over the whole action space.
    steps, n = 500, 8
    hover = QuadsimVectorEnv("Hover", 1, action_mode=action_mode).hover_action
    actions = hover + np.random.default_rng(1).uniform(-spread, spread, (steps, n, 4))
    actions = np.clip(actions, -1.0, 1.0)
    wide, wide_end = _episode("float64", actions, action_mode=action_mode)
    narrow, narrow_end = _episode("float32", actions, action_mode=action_mode)
    np.testing.assert_array_equal(narrow_end, wide_end)
    if action_mode == "setpoints":
        assert (wide_end < 0).all()  # the whole 5 s flown by every vehicle
    flying = np.arange(steps)[:, None] < np.where(wide_end < 0, steps, wide_end)[None, :]
    error = np.abs(narrow - wide).max(axis=2)[flying]
    assert 0.0 < error.max() < POSITION_TOLERANCE  # > 0: float32 did run


def test_a_thousand_float32_episodes_end_where_the_float64_ones_do():
    actions = np.random.default_rng(2).uniform(-0.5, 0.5, (500, 1000, 4))
    _, wide_end = _episode("float64", actions)
    _, narrow_end = _episode("float32", actions)
    assert (wide_end >= 0).sum() > 900  # most end: the test compares real terminations
    np.testing.assert_array_equal(narrow_end, wide_end)


@pytest.mark.parametrize("action_mode", sorted(ACTION_MODES))
def test_check_env_passes_in_float32(action_mode):
    check_env(QuadsimEnv("Hover", action_mode=action_mode, precision="float32"),
              skip_render_check=True)  # fmt: skip


@pytest.mark.parametrize("task", ["Waypoints", "Track"])
def test_check_env_passes_in_float32_for_the_other_tasks(task):
    check_env(QuadsimEnv(task, precision="float32"), skip_render_check=True)


def test_a_bad_precision_is_refused_by_name():
    with pytest.raises(ValueError, match=r"^precision must be one of \['float32', 'float64'\], "
                                         r"got 'float16'$"):  # fmt: skip
        QuadsimEnv("Hover", precision="float16")
    with pytest.raises(ValueError, match=r"^precision must be"):
        gymnasium.make_vec("quadsim/Hover-v0", num_envs=2, vectorization_mode="vector_entry_point",
                           precision=32)  # fmt: skip


def test_float32_takes_float64_actions_and_refuses_nan_ones():
    envs = QuadsimVectorEnv("Hover", 2, precision="float32")
    envs.reset(seed=0)
    twin = QuadsimVectorEnv("Hover", 2, precision="float32")
    twin.reset(seed=0)
    action = np.full((2, 4), 0.125)  # the same number in float32 and float64
    # A float64 action is taken as it is (the action map computes in float64 either way).
    np.testing.assert_array_equal(envs.step(action)[0], twin.step(action.astype(np.float32))[0])
    action[1, 0] = np.nan
    with pytest.raises(ValueError, match="finite and within"):
        envs.step(action)
