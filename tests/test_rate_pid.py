"""The rate-PID attitude controller (quadsim.control.rate_pid): one sample against the
module docstring's equations worked by hand, and flights that settle, batch = single."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadsim._jit import layout
from quadsim._util import declare
from quadsim.control.custom import ControlInput
from quadsim.control.rate_pid import RatePIDController, rate_pid_law
from quadsim.io.scenario_file import ScenarioFileError, run_spec_from_dict
from quadsim.sim.batch import fly_batch
from quadsim.sim.options import ModelOptions
from quadsim.sim.simulation import simulate


def _sample(config: RatePIDController, *, first: bool, previous=None, memory=None):
    state = [0.0] * 12
    state[layout.Z], state[layout.VZ] = 0.5, -0.2
    state[layout.PHI], state[layout.THETA], state[layout.PSI] = 0.1, -0.05, 0.2
    state[layout.P], state[layout.Q], state[layout.R] = 0.3, -0.1, 0.05
    params = [0.0] * layout.N_CTRL
    params[layout.CTRL_MASS] = 0.65
    block = declare.pack(config)
    params[layout.CTRL_BLOCK : layout.CTRL_BLOCK + len(block)] = block
    vehicle = (0.65, 0.23, 3.13e-5, 7.5e-7, 7.5e-3, 8.0e-3, 1.3e-2, 9.81)
    c = ControlInput(
        t=0.0, h=0.01, first=first, state=tuple(state),
        previous=tuple(state if previous is None else previous),
        setpoint=(1.0, 0.2, 0.1, 0.0), reference=(0.0,) * layout.N_REFERENCE,
        memory=memory or (0.01, -0.02, 0.03, 0.0, 0.0, 0.0, 0.0, 0.0),
        params=tuple(params), vehicle=vehicle,
    )  # fmt: skip
    return c, rate_pid_law(c)


def test_one_sample_equals_the_equations_by_hand():
    config = RatePIDController(rate_kd=(0.1, 0.2, 0.3))
    c, ((U1, U2, U3, U4), memory) = _sample(config, first=True)
    # First sample: the derivatives are 0. Thrust: m (g + Kp_z e_z) / (cos phi cos theta).
    assert pytest.approx(0.65 * (9.81 + 4.0 * 0.5) / (math.cos(0.1) * math.cos(-0.05)),
                               rel=1e-14) == U1  # fmt: skip
    inertia, angles, rates = (7.5e-3, 8.0e-3, 1.3e-2), (0.1, -0.05, 0.2), (0.3, -0.1, 0.05)
    desired, integral = (0.2, 0.1, 0.0), (0.01, -0.02, 0.03)
    for i, U in enumerate((U2, U3, U4)):
        error = config.angle_gain[i] * (desired[i] - angles[i]) - rates[i]
        assert pytest.approx(inertia[i] * (config.rate_kp[i] * error + integral[i]),
                                  rel=1e-13) == U  # fmt: skip
        assert memory[i] == pytest.approx(integral[i] + config.rate_ki[i] * error * 0.01,
                                          rel=1e-13)  # fmt: skip
    # With a previous sample: -Kd times the rate's backward difference, and -Kd_z z'.
    previous = list(c.state)
    previous[layout.Z], previous[layout.Q] = 0.49, -0.12
    _, ((U1b, _, U3b, _), _) = _sample(config, first=False, previous=previous)
    assert U1b - U1 == pytest.approx(
        -0.65 * 3.0 * (0.01 / 0.01) / (math.cos(0.1) * math.cos(-0.05)), rel=1e-12
    )
    assert U3b - U3 == pytest.approx(-8.0e-3 * 0.2 * (0.02 / 0.01), rel=1e-10)


def test_the_rate_integrals_are_bounded():
    config = RatePIDController(integral_limit=0.5, rate_ki=(100.0, 100.0, 100.0))
    # Roll's rate error is +0.3 rad/s, yaw's -0.65 rad/s (_sample's state and setpoints).
    _, (_, memory) = _sample(config, first=True, memory=(0.45, 0.0, -0.45) + (0.0,) * 5)
    assert memory[0] == 0.5 and memory[2] == -0.5


def test_it_settles_a_step_on_any_vehicle_with_the_same_gains():
    flights = []
    for vehicle in ("report", "crazyflie2", "x500"):
        data = {
            "vehicle": {"preset": vehicle},
            "controller": {"type": "rate-pid"},
            "setpoints": {"step_time": 0.5, "z": 1.0, "phi": 0.2, "theta": -0.1, "psi": 0.3},
            "simulation": {"duration": 6.0},
            "actuator": {"model": "ideal"},
            "aerodynamics": {"linear_drag": [0.0, 0.0, 0.0]},
        }
        spec = run_spec_from_dict(data, source="t.toml")
        result = simulate(spec.preset, spec.scenario, spec.options)
        assert result.success, vehicle
        final = result.states[-1]
        for index, target in ((layout.Z, 1.0), (layout.PHI, 0.2), (layout.THETA, -0.1),
                              (layout.PSI, 0.3)):  # fmt: skip
            assert final[index] == pytest.approx(target, abs=0.01), (vehicle, index)
        flights.append(spec)
    # Batched: the same flights, to the bit.
    batch = fly_batch(flights[:1] * 3)
    single = fly_batch(flights[:1])
    assert np.array_equal(
        batch.metrics["altitude_rise_time"], np.repeat(single.metrics["altitude_rise_time"], 3)
    )


def test_its_table_is_read_and_checked():
    data = {"controller": {"type": "rate-pid", "rate-pid": {"rate_kp": [10.0, 12.0, 5.0]}},
            "setpoints": {"step_time": 0.0}, "simulation": {"duration": 0.1}}  # fmt: skip
    spec = run_spec_from_dict(data, source="t.toml")
    assert spec.options.custom == RatePIDController(rate_kp=(10.0, 12.0, 5.0))
    assert ModelOptions(controller="rate-pid").configuration() == RatePIDController()
    data["controller"]["rate-pid"]["rate_kp"] = [10.0, -1.0, 5.0]
    with pytest.raises(ScenarioFileError, match=r"controller\.rate-pid\.rate_kp\[1\]: must be"):
        run_spec_from_dict(data, source="t.toml")
