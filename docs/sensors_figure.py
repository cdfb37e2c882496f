"""Draw docs/figures/sensors/allan.png and print the table docs/sensors.md quotes.

A gyroscope axis at rest for eight hours at 100 Hz, simulated with numpy from parameters
of a MEMS gyroscope: white noise of density N, a bias random walk K and a first-order
Gauss-Markov bias (standard deviation SIGMA_GM, correlation time T_GM). Its Allan
deviation is fitted by :func:`quadsim.fit_noise` and compared with the true values; the
true bias instability is the floor of the exact Allan deviation of the simulated process
(the sum of the three terms' closed forms) over 0.664::

    python docs/sensors_figure.py
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.signal import lfilter

import quadsim
from quadsim.analysis.allan import BIAS_FLOOR, NOISE_DENSITY_TAU, RANDOM_WALK_TAU
from quadsim.report.allan_figure import allan_figure, write_allan_figure

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "figures" / "sensors" / "allan.png"
RATE = 100.0  # Hz
DURATION = 8 * 3600.0  # s
N = 2.4e-4  # rad/s/sqrt(Hz): 0.014 deg/s/sqrt(Hz), the BMI088 gyroscope's datasheet density
K = 1.0e-5  # rad/s*sqrt(Hz), bias random walk
SIGMA_GM = 2.5e-5  # rad/s, Gauss-Markov bias standard deviation
T_GM = 40.0  # s, its correlation time
SEED = 20261224


def true_adev(tau: np.ndarray) -> np.ndarray:
    """The exact Allan deviation of the simulated process (rad/s): the variances add.

    White noise N^2 / tau and random walk K^2 tau / 3 (IEEE 952, Table C.2); a first-order
    Gauss-Markov process of variance s^2 and time T (El-Sheimy et al. 2008, eq. 14):
    (s^2 T^2 / tau^2) (2 tau / T - 3 + 4 exp(-tau / T) - exp(-2 tau / T)).
    """
    x = tau / T_GM
    markov = SIGMA_GM**2 / x**2 * (2.0 * x - 3.0 + 4.0 * np.exp(-x) - np.exp(-2.0 * x))
    return np.sqrt(N**2 / tau + K**2 * tau / 3.0 + markov)


def record(rng: np.random.Generator) -> np.ndarray:
    """The gyroscope axis at rest (rad/s), shape (RATE * DURATION,)."""
    n = int(RATE * DURATION)
    white = rng.standard_normal(n) * quadsim.white_noise_std(N, RATE)
    walk = np.cumsum(rng.standard_normal(n)) * quadsim.random_walk_step_std(K, RATE)
    # b_(k+1) = a b_k + sqrt(1 - a^2) s w_k, started from its stationary distribution, so
    # its standard deviation is s throughout (a first-order filter of white noise).
    a = math.exp(-1.0 / (RATE * T_GM))
    drive = rng.standard_normal(n) * SIGMA_GM * math.sqrt(1.0 - a * a)
    start = rng.standard_normal() * SIGMA_GM
    markov = lfilter([1.0], [1.0, -a], drive, zi=[a * start])[0]
    return white + walk + markov


def main() -> None:
    rng = np.random.default_rng(SEED)
    samples = record(rng)
    result = quadsim.allan_deviation(samples, RATE)
    fit = quadsim.fit_noise(result)
    fine = np.logspace(math.log10(result.tau[0]), math.log10(result.tau[-1]), 2000)
    truth = {
        "noise_density": N,
        "bias_instability": float(true_adev(fine).min() / BIAS_FLOOR),
        "random_walk": K,
    }
    figure = allan_figure(
        result, fit, unit="rad/s",
        title=f"simulated gyroscope at rest: {DURATION / 3600:g} h at {RATE:g} Hz",
    )  # fmt: skip
    figure.axes[0].plot(result.tau, true_adev(result.tau), color="grey", linewidth=0.8,
                        label="exact deviation of the simulated process")  # fmt: skip
    figure.axes[0].legend(fontsize=8, loc="upper right")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    write_allan_figure(figure, OUT)
    print(f"wrote {OUT.relative_to(ROOT)} ({OUT.stat().st_size / 1024:.0f} kB)")
    print("| term | true | fitted | error | fitted over tau (s) |")
    print("|---|---|---|---|---|")
    for key, value in truth.items():
        term = getattr(fit, key)
        where = f"{term.taus[0]:.3g}-{term.taus[1]:.3g}" if term.value is not None else "-"
        shown = f"{term.value:.3g}" if term.value is not None else "not determined"
        error = f"{100 * (term.value / value - 1):+.1f} %" if term.value is not None else "-"
        print(f"| `{key}` | {value:.3g} | {shown} | {error} | {where} |")
    print(f"(N read at tau = {NOISE_DENSITY_TAU:g} s, K at tau = {RANDOM_WALK_TAU:g} s)")
    print(quadsim.noise_toml(fit, unit="rad/s"), end="")


if __name__ == "__main__":
    main()
