"""quadsim: modelling and simulation of quadcopters.

The seed report's nonlinear "+" quadcopter with Euler angles and PD control,
reproduced exactly, with compiled time loops.
"""

# First: it chooses where compiled code is cached, which numba fixes for each function
# when the function is compiled with cache=True, that is when its module is imported.
from quadsim._jit import cache, notice  # noqa: F401  (isort: first)
from quadsim.analysis.metrics import SeedMetrics, StepMetrics, seed_metrics, step_metrics
from quadsim.physics.params import PRESET_NAMES, PDGains, Preset, ThrustLaw, VehicleParams, preset
from quadsim.sim.result import SimulationResult
from quadsim.sim.scenario import CHANNELS, StepScenario
from quadsim.sim.simulation import simulate

__all__ = [
    "CHANNELS",
    "PRESET_NAMES",
    "PDGains",
    "Preset",
    "SeedMetrics",
    "SimulationResult",
    "StepMetrics",
    "StepScenario",
    "ThrustLaw",
    "VehicleParams",
    "preset",
    "seed_metrics",
    "simulate",
    "step_metrics",
]
__version__ = "0.1.0"
