"""Time of writing and importing a 10-minute PX4 ULog, against pyulog's own parse of it.

A synthetic flight (smooth sines, a slow yaw) is written by :mod:`quadsim.logs.ulog_write` with
the topics and rates :func:`~quadsim.logs.ulog_write.flight_log` writes (PX4's logger's: the
IMU at 200 Hz, the attitude and the rates at 50 Hz, the motors and the position at 10 Hz, each
on its own clock); the write is timed. Then ``quadsim log``'s import of it
(:func:`quadsim.logs.importing.import_log`: pyulog's parse, the integrity walk, the
conversions, the resampling to the IMU's 200 Hz clock, the CSV files) and pyulog's parse alone
(``pyulog.ULog``), each the median of R runs, in the same run; their ratio is what quadsim adds.

Usage::

    python benchmarks/bench_logs.py [--minutes M] [--repeats R]

Prints wall-clock seconds (``time.perf_counter``) and CPU seconds (``time.process_time``,
which other processes on a busy machine disturb less); asserts nothing.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import pyulog

from quadsim.logs.importing import import_log
from quadsim.logs.ulog_write import BOOT, FORMATS, PHASES, RATES, Topic, ULogContent, write_ulog


def synthetic(minutes: float) -> ULogContent:
    """A flight of ``minutes`` at PX4's logging rates: each field a sine of its own."""
    topics = []
    for name, rate in RATES.items():
        t = (np.arange(int(minutes * 60.0 * rate)) + PHASES[name]) / rate
        values = {}
        for k, (_, field, length) in enumerate(FORMATS[name]):
            shape = (t.size, length) if length else (t.size,)
            phase = np.arange(max(length, 1)) + k
            values[field] = np.sin(0.1 * t[:, None] + phase).reshape(shape)
        if name == "vehicle_attitude":
            half = 0.05 * t
            values["q"] = np.column_stack([np.cos(half), 0 * t, 0 * t, np.sin(half)])
        if name == "actuator_motors":
            values["control"] = 0.5 + 0.1 * values["control"]
        stamps = (BOOT + np.round(t * 1e6)).astype(np.uint64)
        topics.append(Topic(name, FORMATS[name], stamps, values))
    return ULogContent(topics, {"CA_AIRFRAME": 0, "MAV_TYPE": 2, "THR_MDL_FAC": 0.0},
                       {"sys_name": "quadsim"})  # fmt: skip


def _timed(call, repeats: int) -> tuple[float, float]:
    """The median wall-clock and CPU seconds of ``repeats`` calls."""
    wall, cpu = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        call()
        wall.append(time.perf_counter() - w)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        path = folder / "flight.ulg"
        content = synthetic(args.minutes)
        write = _timed(lambda: write_ulog(content, path), args.repeats)
        messages = sum(topic.timestamp.size for topic in content.topics)
        size = path.stat().st_size
        print(f"{args.minutes:g}-minute log: {messages} data messages, {size / 1e6:.1f} MB")
        print(f"write (ulog_write.write_ulog): {write[0]:.3f} s wall, {write[1]:.3f} s CPU")
        runs = iter(range(args.repeats))

        def imported():
            out = folder / f"run{next(runs)}"
            out.mkdir()
            import_log(path, out)

        parse = _timed(lambda: pyulog.ULog(str(path)), args.repeats)
        whole = _timed(imported, args.repeats)
        print(f"pyulog.ULog parse:            {parse[0]:.3f} s wall, {parse[1]:.3f} s CPU")
        print(f"quadsim log import:           {whole[0]:.3f} s wall, {whole[1]:.3f} s CPU")
        print(f"import / parse: {whole[0] / parse[0]:.2f} (wall), {whole[1] / parse[1]:.2f} (CPU)")


if __name__ == "__main__":
    main()
