"""Measuring and designing: step metrics, flights measured per channel,
linearisation at hover, gain tuning, and the Allan deviation of a sensor's record with
its noise terms (:mod:`quadsim.analysis.allan`).
"""

from quadsim.analysis.allan import (
    AllanDeviation,
    NoiseFit,
    NoiseTerm,
    allan_deviation,
    fit_noise,
    noise_toml,
    random_walk_step_std,
    white_noise_std,
)

__all__ = [
    "AllanDeviation",
    "NoiseFit",
    "NoiseTerm",
    "allan_deviation",
    "fit_noise",
    "noise_toml",
    "random_walk_step_std",
    "white_noise_std",
]
