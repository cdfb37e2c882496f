"""The cost of one estimator call, from compiled code, as the flight loop will call them.

Each row is a compiled loop calling one function ``--calls`` times on the same caller-owned
arrays (no allocation, no Python in between), timed ``--repeats`` times; it prints the
median ns per call. The driver's own loop is included (a few ns). The ESKF's prediction is
the hot path (once per IMU sample, 500 Hz and more); its corrections run at the aiding
sensors' rates (10-100 Hz).

Usage::

    python benchmarks/bench_estimators.py [--calls N] [--repeats R]

Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from numba import njit

from quadsim.control.estimation import (
    EskfNoise,
    MahonyGains,
    MekfNoise,
    eskf_arrays,
    eskf_correct_altitude,
    eskf_correct_magnetometer,
    eskf_correct_position,
    eskf_predict,
    mahony_update,
    mekf_arrays,
    mekf_correct_gravity,
    mekf_predict,
)

ACCEL = np.array([0.1, -0.2, 9.8])
GYRO = np.array([0.05, -0.02, 0.1])
POSITION = np.array([0.001, -0.002, 0.0005])
FIELD = np.array([0.0, 20.0, -45.0])
ESKF_NOISE = EskfNoise(2e-3, 2e-4, 1e-3, 2e-5)


@njit
def eskf_predicts(nominal, P, work, calls, noise):
    for _ in range(calls):
        eskf_predict(nominal, P, work, ACCEL, GYRO, 0.002, noise, 9.81)


@njit
def eskf_positions(nominal, P, work, calls):
    for _ in range(calls):
        eskf_correct_position(nominal, P, work, POSITION, 1e-3)


@njit
def eskf_altitudes(nominal, P, work, calls):
    for _ in range(calls):
        eskf_correct_altitude(nominal, P, work, 0.0, 0.3)


@njit
def eskf_fields(nominal, P, work, calls):
    for _ in range(calls):
        eskf_correct_magnetometer(nominal, P, work, FIELD, FIELD, 0.5)


@njit
def mekf_predicts(state, P, work, calls, noise):
    for _ in range(calls):
        mekf_predict(state, P, work, GYRO, 0.002, noise)


@njit
def mekf_gravities(state, P, work, calls):
    for _ in range(calls):
        mekf_correct_gravity(state, P, work, ACCEL, 0.01)


@njit
def mahony_updates(q, bias, calls, gains):
    for _ in range(calls):
        mahony_update(q, bias, GYRO, ACCEL, 0.002, gains)


def fresh_eskf():
    nominal, P, work = eskf_arrays(P0=np.eye(15) * 1e-3)
    return nominal, P, work


def fresh_mekf():
    return mekf_arrays(P0=np.eye(6) * 1e-3)


def median_ns(run, calls: int, repeats: int) -> float:
    """Median over ``repeats`` of the time per call (ns) of ``run(calls)``, after a warm-up."""
    run(1)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run(calls)
        times.append((time.perf_counter() - start) / calls * 1e9)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    e = fresh_eskf()
    m = fresh_mekf()
    q, bias = np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3)
    rows = [
        ("eskf_predict (15 states)", lambda n: eskf_predicts(*e, n, ESKF_NOISE)),
        ("eskf_correct_position (3-D)", lambda n: eskf_positions(*e, n)),
        ("eskf_correct_altitude (scalar)", lambda n: eskf_altitudes(*e, n)),
        ("eskf_correct_magnetometer (3-D)", lambda n: eskf_fields(*e, n)),
        ("mekf_predict (6 states)", lambda n: mekf_predicts(*m, n, MekfNoise(2e-4, 2e-5))),
        ("mekf_correct_gravity (3-D)", lambda n: mekf_gravities(*m, n)),
        ("mahony_update", lambda n: mahony_updates(q, bias, n, MahonyGains(1.0, 0.3))),
    ]
    print(f"{'function':34s} {'ns per call':>12s}   (median of {args.repeats} x {args.calls})")
    for name, run in rows:
        print(f"{name:34s} {median_ns(run, args.calls, args.repeats):12.0f}")


if __name__ == "__main__":
    main()
