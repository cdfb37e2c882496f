"""The figure of a flight's onboard sensors: each reading beside the truth it measures.

``quadsim run`` writes it as ``sensors.png`` when the scenario fits sensors. Built on
:class:`matplotlib.figure.Figure` directly, like :mod:`quadsim.report.figures`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from quadsim._jit import layout
from quadsim.sim.result import SimulationResult

#: Each panel: its title, unit, the readings' columns and the truth's state columns beside them.
PANELS = (
    ("gyroscope", "rad/s", ("gyro_x", "gyro_y", "gyro_z"), (layout.P, layout.Q, layout.R)),
    ("accelerometer", "m/s²", ("accel_x", "accel_y", "accel_z"), ()),
    ("barometer", "m", ("baro_z",), (layout.Z,)),
    ("magnetometer", "µT", ("mag_x", "mag_y", "mag_z"), ()),
    ("GPS position", "m", ("gps_x", "gps_y", "gps_z"), (layout.X, layout.Y, layout.Z)),
    ("motion capture", "m", ("mocap_x", "mocap_y", "mocap_z"), (layout.X, layout.Y, layout.Z)),
    ("rangefinder", "m", ("range",), (layout.Z,)),
)
AXIS_COLOURS = ("#0072BD", "#D95319", "#EDB120")


def sensor_figure(result: SimulationResult, title: str = "") -> Figure:
    """One panel per fitted sensor: its readings (dots) and, where the sensor reads a state
    directly, that state (thin black lines; the rangefinder's is the altitude).

    Raises
    ------
    ValueError
        If the flight has no sensor readings.
    """
    if result.sensors is None:
        raise ValueError("the flight fits no sensors: nothing to draw")
    readings = result.sensors
    panels = [panel for panel in PANELS if panel[2][0] in readings]
    figure = Figure(figsize=(8.0, 2.2 * len(panels)), dpi=100, layout="constrained")
    axes = figure.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, (name, unit, columns, truth) in zip(axes, panels, strict=True):
        t = readings["t"]
        for i, column in enumerate(columns):
            values = readings[column]
            shown = np.isfinite(values)
            ax.plot(t[shown], values[shown], ".", markersize=1.5, color=AXIS_COLOURS[i],
                    label=column)  # fmt: skip
        for index in truth:
            ax.plot(result.t, result.states[:, index], color="black", linewidth=0.7)
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right", markerscale=5)
    axes[-1].set_xlabel("time (s)")
    if title:
        figure.suptitle(title)
    return figure
