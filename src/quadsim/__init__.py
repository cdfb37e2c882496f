"""quadsim: modelling and simulation of quadcopters.

The seed report's nonlinear "+" quadcopter with Euler angles and PD control,
reproduced exactly, with compiled time loops, and the model, controllers,
vehicles, analysis, batches and sweeps grown from it.

Everything a user needs is a name of this module (``quadsim.__all__``), for example:

    import quadsim

    result = quadsim.simulate("script")               # the seed's flight
    spec = quadsim.load_scenario("scenarios/cascade_step.toml")
    options = quadsim.ModelOptions(attitude="quaternion", integrator="rk4")

They are listed below in this order: one flight, scenario files, the vehicle and
its presets, the vehicle library, the model beyond the seed (`ModelOptions` and its
records), controllers and trajectories, many flights (`fly_batch`, `Stepper`),
metrics, analysis (`linearize`, `tune`, `allan_deviation`) and sweeps (running one needs the
``sweep`` extra); docs/api.md has them as a table.

The Gymnasium environments are the entry point `quadsim.envs` (it needs the ``rl``
extra, so ``import quadsim`` does not import it): ``import quadsim.envs`` registers
``quadsim/Hover-v0``, ``quadsim/Waypoints-v1`` and ``quadsim/Track-v0``.

These names, and those of `quadsim.envs`, are the stable surface (docs/api.md):
they keep their meaning within a minor version. Every other module is
reachable but internal, and may move.
"""

# First: it chooses where compiled code is cached, which numba fixes for each function
# when the function is compiled with cache=True, that is when its module is imported.
from quadsim._jit import cache, notice  # noqa: F401  (isort: first)

# isort: split
import importlib

#: Every public name and the module that defines it, in the reference's order. A name
#: is imported on first use (``__getattr__`` below), so ``import quadsim`` does not
#: import the compiled loops, scipy or an extra until a name that needs them is used.
#: A moved module is one line here (tests/test_docs.py checks each module defines its names).
_PUBLIC = {
    # One flight
    "simulate": "quadsim.sim.simulation",
    "StepScenario": "quadsim.sim.scenario",
    "SimulationResult": "quadsim.sim.result",
    "CHANNELS": "quadsim._jit.layout",
    # Scenario files
    "load_scenario": "quadsim.io.scenario_file",
    "ScenarioFileError": "quadsim.io.table_reader",
    "RunSpec": "quadsim.sim.run_spec",
    # The vehicle, the gains and the seed's presets
    "preset": "quadsim.physics.params",
    "PRESET_NAMES": "quadsim.physics.params",
    "Preset": "quadsim.physics.params",
    "VehicleParams": "quadsim.physics.params",
    "PDGains": "quadsim.physics.params",
    "ThrustLaw": "quadsim.physics.params",
    # The vehicle library
    "library": "quadsim.physics.vehicles",
    "vehicle": "quadsim.physics.vehicles",
    "Vehicle": "quadsim.physics.vehicles",
    # The model beyond the seed
    "ModelOptions": "quadsim.sim.options",
    "Actuator": "quadsim.sim.options",
    "Aerodynamics": "quadsim.sim.options",
    "Ground": "quadsim.sim.options",
    "Sensors": "quadsim.sim.options",
    "Imu": "quadsim.physics.sensor_config",
    "Accelerometer": "quadsim.physics.sensor_config",
    "Gyroscope": "quadsim.physics.sensor_config",
    "Barometer": "quadsim.physics.sensor_config",
    "Magnetometer": "quadsim.physics.sensor_config",
    "Gps": "quadsim.physics.sensor_config",
    "MotionCapture": "quadsim.physics.sensor_config",
    "Rangefinder": "quadsim.physics.sensor_config",
    "stationary_imu": "quadsim.engine.sensing",
    "Estimator": "quadsim.control.estimation.config",
    "OpenLoop": "quadsim.sim.options",
    "Wind": "quadsim.physics.wind",
    "WindStep": "quadsim.physics.wind",
    "WindGust": "quadsim.physics.wind",
    "DrydenTurbulence": "quadsim.physics.wind",
    # Controllers and trajectories
    "PIDController": "quadsim.control.config",
    "PIDChannel": "quadsim.control.config",
    "CascadeController": "quadsim.control.config",
    "GeometricController": "quadsim.control.config",
    "LQRController": "quadsim.control.lqr",
    "Hover": "quadsim.control.trajectories.hover",
    "Waypoints": "quadsim.control.trajectories.waypoints",
    "MinimumSnap": "quadsim.control.trajectories.minimum_snap",
    "Circle": "quadsim.control.trajectories.periodic",
    "FigureEight": "quadsim.control.trajectories.periodic",
    "Lissajous": "quadsim.control.trajectories.lissajous",
    "tracking_errors": "quadsim.analysis.tracking",
    # Many flights
    "fly_batch": "quadsim.sim.batch",
    "BatchResult": "quadsim.sim.batch",
    "Stepper": "quadsim.sim.stepper",
    # Metrics
    "step_metrics": "quadsim.analysis.metrics",
    "StepMetrics": "quadsim.analysis.metrics",
    "seed_metrics": "quadsim.analysis.metrics",
    "SeedMetrics": "quadsim.analysis.metrics",
    # Analysis
    "linearize": "quadsim.analysis.linearisation",
    "Linearization": "quadsim.analysis.linearisation",
    "channel_loops": "quadsim.analysis.linearisation",
    "ChannelLoop": "quadsim.analysis.linearisation",
    "tune": "quadsim.analysis.tuning",
    "TuneResult": "quadsim.analysis.tuning",
    "allan_deviation": "quadsim.analysis.allan",
    "AllanDeviation": "quadsim.analysis.allan",
    "fit_noise": "quadsim.analysis.allan",
    "NoiseFit": "quadsim.analysis.allan",
    "NoiseTerm": "quadsim.analysis.allan",
    "noise_toml": "quadsim.analysis.allan",
    "white_noise_std": "quadsim.analysis.allan",
    "random_walk_step_std": "quadsim.analysis.allan",
    # Sweeps
    "load_sweep": "quadsim.sweep.reader",
    "SweepSpec": "quadsim.sweep.data",
    "SweepSpecError": "quadsim.sweep.data",
    "flight_values": "quadsim.sweep.draws",
    "run_sweep": "quadsim.sweep.runner",
    "SweepResult": "quadsim.sweep.runner",
    "Progress": "quadsim.sweep.runner",
    "run_chunk": "quadsim.sweep.runner",
    "plan_work": "quadsim.sweep.plan",
    "read_table": "quadsim.sweep.store",
    "column_kinds": "quadsim.sweep.store",
}

__all__ = list(_PUBLIC)
__version__ = "0.1.0"


def __getattr__(name: str):
    """Import a public name from its module on first use, then keep it here (PEP 562)."""
    try:
        module = _PUBLIC[name]
    except KeyError:
        raise AttributeError(f"module 'quadsim' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
