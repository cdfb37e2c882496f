"""The batched loops against single flights: same numbers, whatever the batching."""

import math

import numpy as np
import pytest

import scenario_helpers as helpers
from quadsim.analysis.metrics import step_metrics
from quadsim.sim.batch import METRIC_COLUMNS, fly_batch
from quadsim.sim.scenario import CHANNEL_STATE_INDEX, CHANNELS
from scenario_helpers import run_of as variant


def scenario_data(name: str, duration: float = 3.0) -> dict:
    """An example scenario, 3 s long unless ``duration`` says otherwise."""
    return helpers.scenario_data(name, duration)


def seed_variants(count: int, body: str = "euler", integrator: str = "euler") -> list:
    """Seed-model flights with their own mass, inertia, gains, start and step."""
    base = scenario_data("seed")
    base["simulation"].update(attitude=body, integrator=integrator)
    rng = np.random.default_rng(7)
    runs = []
    for _ in range(count):
        runs.append(
            variant(
                base,
                **{
                    "vehicle.preset": "script",
                    "vehicle.mass": float(rng.uniform(0.5, 0.8)),
                    "vehicle.Ix": float(rng.uniform(6e-3, 9e-3)),
                    "controller.gains.kp_z": float(rng.uniform(1.0, 2.5)),
                    "setpoints.z": float(rng.uniform(0.5, 2.0)),
                    "setpoints.phi": float(rng.uniform(-1.0, 1.0)),
                    "setpoints.step_time": float(rng.uniform(0.2, 1.5)),
                    "initial.position": [0.0, 0.0, float(rng.uniform(0.0, 0.5))],
                },
            )
        )
    return runs


def expected_metrics(run) -> dict:
    """The batch's metrics computed independently from a single flight's log."""
    result = run.simulate()
    scenario = run.scenario
    k0 = scenario.step_index
    t = result.t
    out = {"t_end": t[-1]}
    for channel, index, amplitude in zip(
        CHANNELS, CHANNEL_STATE_INDEX, scenario.amplitudes, strict=True
    ):
        y = result.states[:, index]
        out[f"{channel}_final_error"] = y[-1] - amplitude
        names = ("t98", "overshoot", "settling_time", "rise_time")
        if y.size < k0 + 2 or y[k0] == amplitude:
            out.update({f"{channel}_{name}": math.nan for name in names})
            continue
        m = step_metrics(t, y, step_time=t[k0], initial=y[k0], final=amplitude)
        D = amplitude - y[k0]
        reached = np.flatnonzero(np.sign(D) * (y[k0:] - y[k0] - 0.98 * D) >= 0)
        out[f"{channel}_t98"] = t[k0 + reached[0]] - t[k0] if reached.size else math.nan
        out[f"{channel}_overshoot"] = m.overshoot
        out[f"{channel}_settling_time"] = m.settling_time
        out[f"{channel}_rise_time"] = m.rise_time
    return result, out


def assert_metrics_match(batch, i, expected: dict):
    """Flight i's batch metrics equal ``expected`` to 1e-12 (NaN where it is NaN)."""
    for name, value in expected.items():
        got = batch.metrics[name][i]
        if math.isnan(value):
            assert math.isnan(got), name
        else:
            assert got == pytest.approx(value, rel=1e-12, abs=1e-12), name


def assert_tables_equal(a, b):
    np.testing.assert_array_equal(a.status, b.status)
    for name in METRIC_COLUMNS:
        np.testing.assert_array_equal(a.metrics[name], b.metrics[name], err_msg=name)


@pytest.mark.parametrize(
    ("body", "integrator"), [("euler", "euler"), ("quaternion", "rk4")], ids=["seed", "rk4-q"]
)
def test_vectorised_batch_equals_single_flights(body, integrator):
    runs = seed_variants(5, body, integrator)
    batch = fly_batch(runs, record_every=1)
    assert list(batch.status) == ["success"] * len(runs)
    for i, run in enumerate(runs):
        result, expected = expected_metrics(run)
        # The same functions in the same order: the same bits, vectorised or not.
        np.testing.assert_array_equal(batch.trajectories[i], result.states)
        assert_metrics_match(batch, i, expected)


def test_general_batch_equals_single_flights():
    """PID in Dryden turbulence, each flight with its own seed and mass: the general loop."""
    base = scenario_data("turbulence")
    base["controller"] = {"type": "pid", "assumed_mass": 0.65}
    runs = [
        variant(base, **{"wind.turbulence.seed": seed, "vehicle.mass": mass})
        for seed, mass in ((1, 0.6), (2, 0.7), (3, 0.65))
    ]
    batch = fly_batch(runs, record_every=10)
    for i, run in enumerate(runs):
        result, expected = expected_metrics(run)
        np.testing.assert_array_equal(batch.trajectories[i], result.states[::10])
        for name, value in expected.items():
            np.testing.assert_allclose(batch.metrics[name][i], value, rtol=1e-12, atol=1e-12)
    # The seeds matter: the three flights differ.
    assert len(set(batch.metrics["altitude_final_error"])) == 3


def test_tracking_batch_measures_position_error():
    runs = [variant(scenario_data("cascade_circle", 4.0))]
    batch = fly_batch(runs)
    result = runs[0].simulate()
    reference = runs[0].options.trajectory.reference_table(result.t)
    error = np.linalg.norm(result.states[:, :3] - reference[:, :3], axis=1)
    assert batch.metrics["position_error_rms"][0] == pytest.approx(np.sqrt(np.mean(error**2)))
    assert batch.metrics["position_error_max"][0] == pytest.approx(error.max())


def test_results_do_not_depend_on_batch_size_or_threads():
    runs = seed_variants(37)  # two whole blocks of 16 and one of 5
    reference = fly_batch(runs, threads=2)
    assert_tables_equal(fly_batch(runs, threads=1), reference)
    alone = fly_batch(runs[5:6])
    for name in METRIC_COLUMNS:
        np.testing.assert_array_equal(alone.metrics[name], reference.metrics[name][5:6])


def test_a_failing_vehicle_stops_alone_and_says_when():
    base = scenario_data("seed")
    runs = [
        variant(base),
        variant(base, **{"setpoints.theta": 1.6, "controller.gains.kp_theta": 20.0}),
    ]
    single = runs[1].simulate()
    assert single.status == "gimbal_lock"
    batch = fly_batch(runs)
    assert list(batch.status) == ["success", "gimbal_lock"]
    assert batch.metrics["t_end"][1] == single.t[-1]
    assert batch.metrics["t_end"][0] == 3.0


@pytest.mark.parametrize("duration", [3.0, 3.001, 3.002, 3.003])
def test_metrics_of_every_length_and_step_sample_equal_single_flights(duration):
    """The vectorised loop measures 4 samples at a time, aligned on the step sample:
    flights of every length mod 4, steps at any sample, and a flight that stops."""
    base = scenario_data("seed", duration)
    steps = [variant(base, **{"setpoints.step_time": t}) for t in (0.0, 0.5, 0.999, 1.002)]
    failing = variant(base, **{"setpoints.theta": 1.6, "controller.gains.kp_theta": 20.0})
    runs = [*steps, failing]
    batch = fly_batch(runs)
    assert list(batch.status) == ["success"] * len(steps) + ["gimbal_lock"]
    for i, run in enumerate(runs):
        assert_metrics_match(batch, i, expected_metrics(run)[1])


@pytest.mark.parametrize(
    ("keyword", "value", "message"),
    [("threads", 0, "threads must be"),
     ("record_every", -1, "record_every must be")],
)  # fmt: skip
def test_bad_arguments_are_refused(keyword, value, message):
    with pytest.raises(ValueError, match=message):
        fly_batch(seed_variants(1), **{keyword: value})


def test_no_runs_is_refused():
    with pytest.raises(ValueError, match="at least one flight"):
        fly_batch([])


@pytest.mark.parametrize("size", [1, 7, 8, 1000, 1877])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_scratch_tables_start_on_a_cache_line(size, dtype):
    from quadsim.engine.vector_width import ALIGNMENT, aligned_empty

    table = aligned_empty(size, dtype)
    assert table.shape == (size,) and table.dtype == dtype
    assert table.ctypes.data % ALIGNMENT == 0


def open_loop_rotor_flights() -> list:
    """Open loop on rotor speeds through the rotor actuator (lag, limits), semi-implicit Euler."""
    base = scenario_data("open_loop_rotor_speeds", 1.5)
    base["simulation"]["integrator"] = "semi-implicit"
    base["actuator"] = {"model": "rotors", "time_constant": 0.02, "min_speed": 50.0,
                        "max_speed": 240.0}  # fmt: skip
    base["open_loop"]["values"] = [250.0, 200.0, 250.0, 200.0]  # 250 is cut to 240
    return [variant(base, **{"vehicle.mass": mass}) for mass in (0.6, 0.7)]


def geometric_flights() -> list:
    """The SE(3) controller on the quaternion body with RK4, from two starts."""
    base = scenario_data("geometric_flip_recovery", 1.5)
    return [
        variant(base, **{"vehicle.mass": 0.62, "initial.position": [0.2, 0.0, 0.8]}),
        variant(base, **{"vehicle.mass": 0.7, "initial.quaternion": [1.0, 0.0, 0.0, 0.0]}),
    ]


def test_batch_equals_single_flights_for_the_other_options():
    """With the seed and PID cases above, every option of each axis flies in a batch at least
    once: integrators euler, rk4 (above), semi-implicit (here); bodies euler, quaternion;
    actuators ideal, rotors (here); controllers seed-pd, pid, cascade (above), geometric and
    open loop (here). Two new batched variants and one single-flight variant (open loop,
    semi-implicit, rotors) cover the new values, not their product."""
    runs = open_loop_rotor_flights() + geometric_flights()
    batch = fly_batch(runs, record_every=1)
    assert list(batch.status) == ["success"] * len(runs)
    for i, run in enumerate(runs):
        result = run.simulate()
        np.testing.assert_array_equal(batch.trajectories[i], result.states, err_msg=str(i))
        assert batch.metrics["t_end"][i] == result.t[-1] == 1.5
        for channel, index in zip(CHANNELS, CHANNEL_STATE_INDEX, strict=True):
            # No setpoint step (amplitude 0): the final error is the final value.
            assert batch.metrics[f"{channel}_final_error"][i] == result.states[-1, index]
    # The rotor limits acted in the open-loop flights: the request of 250 rad/s is cut to 240.
    for run in runs[:2]:
        result = run.simulate()
        assert result.motor_speeds.max() == pytest.approx(240.0, rel=1e-12)
        assert result.saturation.samples == result.t.size
    # The geometric flights track their hover point: position errors as in test_tracking_batch.
    for i, run in enumerate(runs[2:], start=2):
        result = run.simulate()
        error = np.linalg.norm(result.states[:, :3] - np.array([0.0, 0.0, 1.0]), axis=1)
        assert batch.metrics["position_error_rms"][i] == pytest.approx(np.sqrt(np.mean(error**2)))
        assert batch.metrics["position_error_max"][i] == pytest.approx(error.max())
