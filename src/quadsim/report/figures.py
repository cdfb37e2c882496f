"""Figures of a flight, styled like the seed report's MATLAB figures.

Figures are built on :class:`matplotlib.figure.Figure` directly, never through
``pyplot``, so no global figure state is touched and no display is needed.
Plotting only reads a :class:`~quadsim.sim.result.SimulationResult`.
"""

from __future__ import annotations

from dataclasses import dataclass

from matplotlib.figure import Figure

from quadsim.sim.result import SimulationResult

#: MATLAB's default line colours, used by the seed's figures.
RESPONSE_COLOUR = "#0072BD"
DESIRED_COLOUR = "#D95319"
#: MATLAB's default figure size, 560 x 420 pixels at 100 dpi.
FIGURE_SIZE_IN = (5.6, 4.2)
FIGURE_DPI = 100


@dataclass(frozen=True)
class ChannelStyle:
    """How one channel's step response is drawn (see ``shared/seed/figures/``)."""

    channel: str
    response: str
    desired: str
    title: str
    ylabel: str
    legend: tuple[str, str]
    ylim: tuple[float, float]


#: The seed's four figures: titles, labels and axis ranges of the author's script.
CHANNEL_STYLES = (
    ChannelStyle(
        "altitude", "z", "z_des", "Altitude vs. Time", "Altitude (m)", ("Z", "Z Desired"), (-2, 1.5)
    ),
    ChannelStyle(
        "roll", "phi", "phi_des", "Roll Angle vs. Time", "Angle (rad)", ("Phi", "Phi Desired"),
        (-0.2, 1.2),
    ),
    ChannelStyle(
        "pitch", "theta", "theta_des", "Pitch Angle vs. Time", "Angle (rad)",
        ("Theta", "Theta Desired"), (-0.2, 1.2),
    ),
    ChannelStyle(
        "yaw", "psi", "psi_des", "Yaw Angle vs. Time", "Angle (rad)", ("Psi", "Psi Desired"),
        (-0.2, 1.2),
    ),
)  # fmt: skip


def channel_style(channel: str) -> ChannelStyle:
    """Return the style of ``channel`` (altitude, roll, pitch or yaw)."""
    for style in CHANNEL_STYLES:
        if style.channel == channel:
            return style
    names = ", ".join(s.channel for s in CHANNEL_STYLES)
    raise ValueError(f"channel must be one of {names}; got {channel!r}")


def draw_channel(ax, result: SimulationResult, style: ChannelStyle) -> None:
    """Draw one channel's response and desired value on ``ax``, seed style."""
    ax.plot(result.t, result[style.response], color=RESPONSE_COLOUR, linewidth=0.8)
    ax.plot(result.t, result[style.desired], color=DESIRED_COLOUR, linewidth=0.8)
    ax.set_xlim(0.0, max(10.0, float(result.t[-1])) if result.t.size else 10.0)
    ax.set_ylim(*style.ylim)
    ax.set_title(style.title, fontweight="bold")
    ax.set_xlabel("Time (sec)")
    ax.set_ylabel(style.ylabel)
    ax.grid(True, color="0.85", linewidth=0.6)
    ax.legend(style.legend, loc="lower right", frameon=True, fancybox=False, edgecolor="0.2")


def channel_figure(result: SimulationResult, channel: str) -> Figure:
    """One channel's step response as its own figure, like the seed's Figures 2, 4, 6, 8."""
    figure = Figure(figsize=FIGURE_SIZE_IN, dpi=FIGURE_DPI)
    # Fixed margins rather than tight_layout: the same look, at a fraction of the cost.
    figure.subplots_adjust(left=0.13, right=0.95, bottom=0.12, top=0.92)
    draw_channel(figure.add_subplot(), result, channel_style(channel))
    return figure


def overview_figure(result: SimulationResult) -> Figure:
    """All four channels on a 2 x 2 grid."""
    figure = Figure(figsize=(2 * FIGURE_SIZE_IN[0], 2 * FIGURE_SIZE_IN[1]), dpi=FIGURE_DPI)
    axes = figure.subplots(2, 2)
    for ax, style in zip(axes.flat, CHANNEL_STYLES, strict=True):
        draw_channel(ax, result, style)
    figure.suptitle(f"quadsim: seed manoeuvre, preset '{result.preset}'")
    figure.subplots_adjust(left=0.07, right=0.97, bottom=0.07, top=0.91, wspace=0.22, hspace=0.32)
    return figure


#: MATLAB's default colour order, for panels with several lines.
LINE_COLOURS = ("#0072BD", "#D95319", "#EDB120", "#7E2F8E")


@dataclass(frozen=True)
class StatePanel:
    """One panel of :func:`flight_figure`: several channels on one axis."""

    title: str
    ylabel: str
    channels: tuple[str, ...]


#: Panels of :func:`flight_figure`, for flights without setpoints (open loop).
FLIGHT_PANELS = (
    StatePanel("Position vs. Time", "Position (m)", ("x", "y", "z")),
    StatePanel("Attitude vs. Time", "Angle (rad)", ("phi", "theta", "psi")),
    StatePanel("Body Rates vs. Time", "Rate (rad/s)", ("p", "q", "r")),
    StatePanel("Rotor Speeds vs. Time", "Speed (rad/s)", ("w1", "w2", "w3", "w4")),
)


def flight_figure(result: SimulationResult, title: str) -> Figure:
    """Position, Euler angles, body rates and rotor speeds of a flight on a 2 x 2 grid.

    For the quaternion body the angles are those derived from the quaternion
    (:attr:`SimulationResult.states`).
    """
    figure = Figure(figsize=(2 * FIGURE_SIZE_IN[0], 2 * FIGURE_SIZE_IN[1]), dpi=FIGURE_DPI)
    axes = figure.subplots(2, 2)
    for ax, panel in zip(axes.flat, FLIGHT_PANELS, strict=True):
        for channel, colour in zip(panel.channels, LINE_COLOURS, strict=False):
            ax.plot(result.t, result[channel], color=colour, linewidth=0.8, label=channel)
        if result.t.size:
            ax.set_xlim(0.0, float(result.t[-1]) if result.t[-1] > 0.0 else 1.0)
        ax.set_title(panel.title, fontweight="bold")
        ax.set_xlabel("Time (sec)")
        ax.set_ylabel(panel.ylabel)
        ax.grid(True, color="0.85", linewidth=0.6)
        ax.legend(loc="upper right", frameon=True, fancybox=False, edgecolor="0.2")
    figure.suptitle(title)
    figure.subplots_adjust(left=0.07, right=0.97, bottom=0.07, top=0.91, wspace=0.22, hspace=0.32)
    return figure
