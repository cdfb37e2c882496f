"""Draw docs/figures/sensors/allan.png and print the table docs/sensors.md quotes.

quadsim's own gyroscope model (:func:`quadsim.stationary_imu`, the models and noise streams a
flight samples) held still for eight hours at 100 Hz, with a white-noise density N, a bias
random walk K and a bias instability B (a Gauss-Markov bias of correlation time T_GM). Its
Allan deviation is fitted by :func:`quadsim.fit_noise` and compared with the values it was
given; the exact Allan deviation of the modelled process (the three terms' closed forms
added) is drawn beside it::

    python docs/sensors_figure.py
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

import quadsim
from quadsim.analysis.allan import BIAS_FLOOR, NOISE_DENSITY_TAU, RANDOM_WALK_TAU
from quadsim.physics.sensors import GM_PEAK
from quadsim.report.allan_figure import allan_figure, write_allan_figure

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "figures" / "sensors" / "allan.png"
RATE = 100.0  # Hz
DURATION = 8 * 3600.0  # s
N = 2.4e-4  # rad/s/sqrt(Hz): 0.014 deg/s/sqrt(Hz), the BMI088 gyroscope's datasheet density
K = 1.0e-5  # rad/s*sqrt(Hz), bias random walk
B = 8.0e-5  # rad/s, bias instability: the Allan floor 0.664 B
T_GM = 40.0  # s, the correlation time of the Gauss-Markov bias that makes it
SEED = 20261224


def true_adev(tau: np.ndarray) -> np.ndarray:
    """The exact Allan deviation of the modelled process (rad/s): the variances add.

    White noise N^2 / tau and random walk K^2 tau / 3 (IEEE 952, Table C.2); a first-order
    Gauss-Markov process of variance s^2 and time T (El-Sheimy et al. 2008, eq. 14):
    (s^2 T^2 / tau^2) (2 tau / T - 3 + 4 exp(-tau / T) - exp(-2 tau / T)), with
    s = 0.664 B / 0.617 (the model's definition, docs/sensors.md).
    """
    sigma = BIAS_FLOOR * B / GM_PEAK
    x = tau / T_GM
    markov = sigma**2 / x**2 * (2.0 * x - 3.0 + 4.0 * np.exp(-x) - np.exp(-2.0 * x))
    return np.sqrt(N**2 / tau + K**2 * tau / 3.0 + markov)


def record() -> np.ndarray:
    """The gyroscope's x axis at rest (rad/s), shape (RATE * DURATION,)."""
    gyroscope = quadsim.Gyroscope(noise_density=N, random_walk=K, bias_instability=B,
                                  bias_time=T_GM)  # fmt: skip
    imu = quadsim.Imu(rate=RATE, gyroscope=gyroscope)
    return quadsim.stationary_imu(imu, DURATION, seed=SEED)[:, 3]


def main() -> None:
    samples = record()
    result = quadsim.allan_deviation(samples, RATE)
    fit = quadsim.fit_noise(result)
    fine = np.logspace(math.log10(result.tau[0]), math.log10(result.tau[-1]), 2000)
    # B alone sets the Gauss-Markov term's peak at 0.664 B; the sum's floor lies above it
    # where white noise and random walk still add, and that floor is what a fit reads.
    floor = float(true_adev(fine).min() / BIAS_FLOOR)
    truth = {"noise_density": N, "bias_instability": floor, "random_walk": K}
    print(f"bias instability given B = {B:g} rad/s; the exact sum's floor / 0.664 = {floor:.3g}")
    figure = allan_figure(
        result, fit, unit="rad/s",
        title=f"quadsim's gyroscope model at rest: {DURATION / 3600:g} h at {RATE:g} Hz",
    )  # fmt: skip
    figure.axes[0].plot(result.tau, true_adev(result.tau), color="grey", linewidth=0.8,
                        label="exact deviation of the modelled process")  # fmt: skip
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
