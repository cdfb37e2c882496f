"""The environments' float32 path (issue 29, item 1): the plant steps in float32, their
machine code without float64 arithmetic, the float32 sine and cosine, and float32 episodes
against float64 episodes of the same seeds."""

from __future__ import annotations

import re

import numpy as np
import pytest
from numba import njit, types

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
#: accumulate such roundings (measured: at most 4.5e-5 m over the episodes below).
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


def _plant_steps_ir(dtype) -> str:
    """The LLVM IR of the environments' plant steps for a table of ``dtype``, compiled
    afresh from its source (cached code cannot be inspected), the quaternion body with
    every option's loads, RK4 and the ground."""
    fresh = njit(error_model="numpy")(env_kernel._plant_steps.py_func)
    width = len(env_kernel.ENV_BLOCK)
    table = np.zeros((env_kernel._T_X + layout.N_QUATERNION_PLANT) * width, dtype)
    fresh(table, (0.0,) * layout.N_QUATERNION_PLANT, switch_tag(layout.INTEGRATOR_RK4),
          (0,) * layout.N_OPTION, True, 0.001, 1, env_kernel.ENV_BLOCK)  # fmt: skip
    (signature,) = fresh.signatures
    ir = fresh.inspect_llvm(signature)
    # The function itself, not the wrappers that unbox its Python arguments.
    (body,) = [f for f in ir.split("\ndefine ") if re.search(r"@[\w.]+", f).group().startswith(
        "@_ZN7quadsim6engine10env_kernel12_plant_steps")]  # fmt: skip
    return body


def test_the_float32_plant_steps_hold_no_float64_arithmetic():
    body = _plant_steps_ir(np.float32)
    # The instructions: the lines after the signature (which declares h a double).
    doubles = [line.strip() for line in body.splitlines()[1:] if "double" in line]
    # The one float64 number is the step h, a float64 argument, rounded once on entry.
    assert len(doubles) == 1 and re.fullmatch(r"%\S+ = fptrunc double %arg\.h to float",
                                              doubles[0]), doubles[:5]  # fmt: skip
    fused = set(re.findall(r"@llvm\.fma\.\w+", body))  # the fused multiply-adds of RK4, trig
    assert fused and all(name.endswith("f32") for name in fused), fused
    # The float64 variant computes in float64 (the test would pass on code of no floats).
    assert "fmul double" in _plant_steps_ir(np.float64).replace("<4 x double>", "double")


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


@pytest.mark.parametrize("spread", [0.0, 1.0])
def test_float32_episodes_follow_the_float64_ones_of_the_same_seeds(spread):
    # 5 s of the hover action (the vehicles drift from their random starts), or of
    # uniform random actions over the whole action space.
    steps, n = 500, 8
    hover = QuadsimVectorEnv("Hover", 1).hover_action
    actions = hover + np.random.default_rng(1).uniform(-spread, spread, (steps, n, 4))
    actions = np.clip(actions, -1.0, 1.0)
    wide, wide_end = _episode("float64", actions)
    narrow, narrow_end = _episode("float32", actions)
    np.testing.assert_array_equal(narrow_end, wide_end)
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
