"""Draw docs/figures/sensors/vibration.png and print the numbers docs/sensors.md quotes.

The Crazyflie of ``scenarios/crazyflie2_eskf_mocap.toml`` hovering at 1 m for 10 s, flown on
the truth, with its preset IMU (the BMI088's noise densities, range and resolution) and a
vibration from the rotors of :data:`VIBRATION` (illustrative, not a measurement), sampled at the
firmware's 1000 Hz and at 500 Hz. The figure is the amplitude spectrum of the accelerometer's x
and z readings (numpy's FFT with a flat-top window, whose peaks read amplitudes): the rotors'
line at w_hover / 2π at 1000 Hz, and at its alias f_s - f at 500 Hz::

    python docs/vibration_figure.py
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from scipy.signal.windows import flattop

from quadsim import load_scenario
from quadsim.control.estimation.config import Estimator
from quadsim.sim.options import Sensors

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "figures" / "sensors" / "vibration.png"
VIBRATION = (0.5, 0.5, 1.5)  # m/s², the line's amplitude per axis in a hover
RATES = (1000.0, 500.0)  # Hz


def flight(rate: float):
    """The example's hover on the truth with the preset IMU at ``rate`` and the vibration."""
    spec = load_scenario(ROOT / "scenarios" / "crazyflie2_eskf_mocap.toml")
    imu = spec.options.sensors.imu
    accelerometer = dataclasses.replace(imu.accelerometer, vibration=VIBRATION, turn_on_bias=0.0)
    gyroscope = dataclasses.replace(imu.gyroscope, turn_on_bias=0.0)
    imu = dataclasses.replace(imu, rate=rate, accelerometer=accelerometer, gyroscope=gyroscope)
    options = dataclasses.replace(spec.options, sensors=Sensors(seed=1, imu=imu),
                                  estimator=Estimator())  # fmt: skip
    return spec, dataclasses.replace(spec, options=options).simulate()


def spectrum(record: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies (Hz) and amplitude spectrum of ``record`` (its mean removed)."""
    window = flattop(record.size, sym=False)
    amplitude = np.abs(np.fft.rfft((record - record.mean()) * window)) * 2.0 / window.sum()
    return np.fft.rfftfreq(record.size, 1.0 / rate), amplitude


def main() -> None:
    figure = Figure(figsize=(8.0, 5.5), layout="constrained")
    axes = figure.subplots(len(RATES), 1, sharey=True)
    for ax, rate in zip(axes, RATES, strict=True):
        spec, result = flight(rate)
        p = spec.preset.vehicle
        rotor = np.sqrt(p.mass * p.g / (4.0 * p.thrust_factor)) / (2.0 * np.pi)
        expected = abs(rotor - rate * round(rotor / rate))
        keep = np.isfinite(result.sensors["accel_x"])
        print(f"{rate:g} Hz: rotors at {rotor:.1f} Hz in the hover, the line expected at "
              f"{expected:.1f} Hz")  # fmt: skip
        for axis, color in (("x", "tab:blue"), ("z", "tab:red")):
            f, a = spectrum(result.sensors[f"accel_{axis}"][keep], rate)
            peak = int(np.argmax(a))
            given = VIBRATION["xyz".index(axis)]
            print(f"  accel_{axis}: peak {a[peak]:.4f} m/s² at {f[peak]:.1f} Hz "
                  f"(given {given:g} m/s², {100 * (a[peak] / given - 1):+.2f} %)")  # fmt: skip
            ax.semilogy(f, a, color=color, linewidth=0.7, label=f"accel_{axis}")
        ax.axvline(expected, color="grey", linestyle="--", linewidth=0.8,
                   label=f"rotors' line, {expected:.1f} Hz"
                   + ("" if expected == rotor else f" (alias of {rotor:.1f} Hz)"))  # fmt: skip
        ax.set_title(f"IMU at {rate:g} Hz", fontsize=10)
        ax.set_ylabel("amplitude (m/s²)")
        ax.set_xlim(0.0, rate / 2.0)
        ax.set_ylim(1e-5, 3.0)
        ax.legend(fontsize=8, loc="upper left")
    axes[-1].set_xlabel("frequency (Hz)")
    figure.suptitle(
        f"Crazyflie hovering, BMI088 noise, vibration {list(VIBRATION)} m/s²: accelerometer "
        "spectrum (flat-top window, 10 s)",
        fontsize=10,
    )
    OUT.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(OUT, dpi=110)
    print(f"wrote {OUT.relative_to(ROOT)} ({OUT.stat().st_size / 1024:.0f} kB)")


if __name__ == "__main__":
    main()
