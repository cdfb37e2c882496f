"""The scene of ``quadsim animate``: what a run folder gives to draw, the frames' samples,
the vehicle's shape and the figure each frame updates (:class:`Scene`).

Frames. With the run's samples from t0 to t_end (duration D = t_end - t0 s),
``fps`` frames per second of video and ``speed`` simulated seconds per second
of video, frame k shows the logged sample nearest in time to
t0 + k speed / fps (the earlier one on a tie; attitudes are never
interpolated), for k = 0, 1, ..., floor(D fps / speed): that is
floor(D fps / speed) + 1 frames (:func:`frame_count`), the first at t0 and the
last at most one frame period before t_end. A 20 s run at 30 fps and speed 1
is 601 frames, 20.03 s of video.

Attitude. From the quaternion columns (qw, qx, qy, qz) when the file has them
(every ``quadsim run`` writes them, for either body); otherwise (the seed
reproduction's 25 columns) from phi, theta, psi by the seed's R_e^b of
eq. (13). Both matrices are the ones the flight's equations use
(:func:`quadsim.io.run_folder.body_to_earth`, the rotations of
:mod:`quadsim.physics.dynamics`); the rotors sit where the mixer puts them
(:func:`quadsim.physics.mixer.rotor_positions`).

Scale. A quadcopter's arm (0.23 m for the seed's) is small beside a path of
metres, so the vehicle is drawn enlarged: its arm is drawn
max(arm_length, :data:`VEHICLE_FRACTION` x scene size) long, the scene size
being the largest extent of the path, the reference and the waypoints (at
least :data:`MIN_SCENE_ARMS` arms). The factor is in the figure's title.

Drawing. The figure is built once; what never moves (panes, ticks, labels,
ground grid, reference, waypoints, legend, title) is drawn once and its pixels
copied into each frame, which then draws only the vehicle, its trail and the
clock, updated in place (:class:`Scene`): about 20 ms a frame instead of 160.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
from matplotlib.artist import Artist
from matplotlib.backend_bases import FigureCanvasBase
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from quadsim.io.run_folder import (
    ANGLE_NAMES,
    REFERENCE_NAMES,
    REQUIRED_COLUMNS,
    TRAJECTORY_FILE,
    body_to_earth,
    read_run_folder,
)
from quadsim.physics.mixer import YAW_SIGNS, rotor_positions
from quadsim.sim.result import QUATERNION_NAMES

#: The vehicle's arm is drawn at least this share of the scene's size.
VEHICLE_FRACTION = 0.05
#: The scene is at least this many arm lengths wide (a vehicle hovering in place).
MIN_SCENE_ARMS = 10.0
#: Frame size: 7.2 x 5.4 in at 100 dpi, 720 x 540 pixels (even, as H.264 needs).
FIGURE_SIZE_IN = (7.2, 5.4)
FIGURE_DPI = 100
#: Trails and reference paths are drawn from at most about this many points.
MAX_PATH_POINTS = 3000
#: Relative tolerance of the frame count's floor: D fps / speed computed as 599.9999999
#: for a whole number of frames still counts that frame.
_FLOOR_TOLERANCE = 1e-9

#: Colours: the trail and reference in the seed figures' blue and orange, the body
#: axes x, y, z in red, green, blue; rotors by their spin (mixer.YAW_SIGNS).
TRAIL_COLOUR = "#0072BD"
REFERENCE_COLOUR = "#D95319"
WAYPOINT_COLOUR = "#7E2F8E"
AXIS_COLOURS = ("#d62728", "#2ca02c", "#1f4fd6")
ARM_COLOUR = "0.15"
#: Rotors whose reaction torque is negative (YAW_SIGNS -1) spin counter-clockwise seen from above.
ROTOR_COLOURS = {-1.0: "#EDB120", 1.0: "#4DBEEE"}
GRID_COLOUR = "0.8"


@dataclass(frozen=True, eq=False)
class RunData:
    """What a run folder records that the animation draws.

    Attributes
    ----------
    name : str
        The run's name (run.json), else the folder's.
    t : numpy.ndarray
        Sample times (s), shape (n,), increasing.
    position : numpy.ndarray
        Earth-frame position (m), z up, shape (n, 3).
    quaternion : numpy.ndarray or None
        (qw, qx, qy, qz) body to Earth, shape (n, 4); None when the file has
        no quaternion columns.
    angles : numpy.ndarray or None
        (phi, theta, psi) (rad), shape (n, 3), when there is no quaternion.
    reference : numpy.ndarray or None
        A tracking run's position reference (m), shape (n, 3): the columns
        x_ref, y_ref, z_ref.
    waypoints : numpy.ndarray or None
        The trajectory's waypoints (m), shape (k, 3), from run.json.
    frame : str
        "+" or "x".
    arm_length : float
        Centre of gravity to rotor axis (m).
    notes : tuple of str
        What had to be assumed (a folder whose run.json does not record the vehicle).
    """

    name: str
    t: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray | None
    angles: np.ndarray | None
    reference: np.ndarray | None
    waypoints: np.ndarray | None
    frame: str
    arm_length: float
    notes: tuple[str, ...] = ()

    def rotations(self, indices: np.ndarray) -> np.ndarray:
        """Rotation matrices body to Earth at the samples ``indices``, shape (k, 3, 3)
        (:func:`quadsim.io.run_folder.body_to_earth`): the quaternion's when the file
        has one, else the transpose of the seed's R_e^b (eq. (13)) of phi, theta, psi."""
        return body_to_earth(
            quaternion=None if self.quaternion is None else self.quaternion[indices],
            angles=None if self.angles is None else self.angles[indices],
        )

    @property
    def duration(self) -> float:
        """Simulated time from the first sample to the last (s)."""
        return float(self.t[-1] - self.t[0])


def load_run(run_dir: str | os.PathLike) -> RunData:
    """Read what the animation draws from a run folder
    (:func:`quadsim.io.run_folder.read_run_folder`).

    Parameters
    ----------
    run_dir : path-like
        A folder ``quadsim run`` (or ``quadsim reproduce``, one per preset)
        wrote: ``trajectory.csv`` is needed, ``run.json`` is read if there.

    Returns
    -------
    RunData

    Raises
    ------
    ValueError
        In one line, naming the file: what the reader refuses, and a CSV
        without an attitude (quaternion or Euler angles), with values drawn that
        are not finite, quaternions that are not unit ones, or times that do not
        increase; a ``run.json`` whose vehicle or waypoints are not valid.
    """
    folder = read_run_folder(run_dir)
    trajectory = folder.trajectory
    csv = folder.path / TRAJECTORY_FILE
    drawn = (*REQUIRED_COLUMNS, *QUATERNION_NAMES, *ANGLE_NAMES, *REFERENCE_NAMES)
    # Only the columns drawn must be finite: a diverged wind column, say, is not drawn.
    if not all(np.all(np.isfinite(trajectory[name])) for name in drawn if name in trajectory):
        raise ValueError(f"{csv}: holds values that are not finite")
    quaternion, angles = trajectory.attitude()
    if quaternion is not None and np.any(np.linalg.norm(quaternion, axis=1) < 0.5):
        raise ValueError(f"{csv}: qw, qx, qy, qz are not unit quaternions")
    if quaternion is None and angles is None:
        raise ValueError(f"{csv}: no attitude: neither qw, qx, qy, qz nor phi, theta, psi")
    t = trajectory["t"]
    if t.size > 1 and not np.all(np.diff(t) > 0.0):
        raise ValueError(f"{csv}: the times t do not increase")
    vehicle = folder.vehicle()
    return RunData(
        name=folder.name,
        t=t,
        position=trajectory.stacked(("x", "y", "z")),
        quaternion=quaternion,
        angles=angles,
        reference=trajectory.stacked(REFERENCE_NAMES),
        waypoints=folder.waypoints(),
        frame=vehicle.frame,
        arm_length=vehicle.arm_length,
        notes=vehicle.notes,
    )


# --- Frames -----------------------------------------------------------------------------
def frame_count(duration: float, fps: int, speed: float) -> int:
    """Number of frames of a run of ``duration`` s: floor(duration fps / speed) + 1.

    Frame 0 shows the first sample, frame k the one nearest k speed / fps s
    later; the floor keeps every frame within the run (a relative tolerance of
    1e-9 absorbs the rounding of the product).
    """
    periods = duration * fps / speed
    return math.floor(periods + _FLOOR_TOLERANCE * max(1.0, periods)) + 1


def frame_samples(t: np.ndarray, fps: int, speed: float) -> np.ndarray:
    """Index of the sample nearest each frame's time (the earlier on a tie), shape (frames,)."""
    n_frames = frame_count(float(t[-1] - t[0]), fps, speed)
    times = t[0] + np.arange(n_frames) * (speed / fps)
    if t.size == 1:
        return np.zeros(n_frames, dtype=np.int64)
    after = np.clip(np.searchsorted(t, times), 1, t.size - 1)
    before = after - 1
    nearer_after = (t[after] - times) < (times - t[before])
    return np.where(nearer_after, after, before)


@dataclass(frozen=True)
class VehicleShape:
    """The vehicle's drawing in the body frame (m), enlarged by ``scale``.

    Attributes
    ----------
    arms : numpy.ndarray
        Centre to each rotor, shape (4, 2, 3).
    rotors : numpy.ndarray
        Each rotor's disc outline, shape (4, m, 3), radius 0.45 arm (the
        discs of neighbouring rotors do not touch).
    axes : numpy.ndarray
        Body x, y, z from the centre, 1.6 arms long, shape (3, 2, 3).
    scale : float
        Drawn size over true size, >= 1.
    drawn_arm : float
        The arm's drawn length (m).
    """

    arms: np.ndarray
    rotors: np.ndarray
    axes: np.ndarray
    scale: float
    drawn_arm: float


def vehicle_shape(frame: str, arm_length: float, scene_size: float) -> VehicleShape:
    """The vehicle in the body frame, its arm drawn max(arm_length, 5 % of ``scene_size``)."""
    drawn = max(arm_length, VEHICLE_FRACTION * scene_size)
    hubs = np.zeros((4, 3))
    hubs[:, :2] = rotor_positions(frame, drawn)
    arms = np.stack([np.zeros((4, 3)), hubs], axis=1)
    angle = np.linspace(0.0, 2.0 * math.pi, 25)
    disc = 0.45 * drawn * np.column_stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)])
    rotors = hubs[:, None, :] + disc[None, :, :]
    axes = np.zeros((3, 2, 3))
    axes[:, 1, :] = 1.6 * drawn * np.eye(3)
    return VehicleShape(arms, rotors, axes, drawn / arm_length, drawn)


def _nice_step(span: float) -> float:
    """A 1, 2 or 5 times a power of ten near span / 8: the ground grid's spacing (m)."""
    raw = max(span, 1e-9) / 8.0
    power = 10.0 ** math.floor(math.log10(raw))
    return next(m * power for m in (1.0, 2.0, 5.0, 10.0) if m * power >= raw)


def _subsample(points: np.ndarray) -> np.ndarray:
    stride = max(1, len(points) // MAX_PATH_POINTS)
    if stride == 1:
        return points
    return np.concatenate([points[::stride], points[-1:]])


@dataclass(frozen=True)
class SceneBox:
    """The axes' limits (m) and the ground grid: equal scale on x, y and z."""

    lower: np.ndarray
    upper: np.ndarray
    ground: float
    grid_step: float


def scene_box(run: RunData, drawn_arm: float) -> SceneBox:
    """Limits that hold the path, reference, waypoints and the enlarged vehicle.

    The ground grid lies at z = 0, or lower if the flight went lower (the model
    has no ground), and is the box's floor. No side is under 30 % of the
    longest, so a level path is not drawn as a sheet.
    """
    cloud = _scene_points(run)
    pad = 1.8 * drawn_arm  # the axes and rotors stick out about this far
    ground = min(0.0, float(cloud[:, 2].min()))
    lower = cloud.min(axis=0) - pad
    upper = cloud.max(axis=0) + pad
    lower[2] = ground
    longest = float((upper - lower).max())
    for axis in (0, 1):
        if upper[axis] - lower[axis] < 0.3 * longest:
            centre = 0.5 * (lower[axis] + upper[axis])
            lower[axis], upper[axis] = centre - 0.15 * longest, centre + 0.15 * longest
    # The floor stays the ground: a low box grows upwards only.
    upper[2] = max(upper[2], ground + 0.3 * longest)
    step = _nice_step(float(max(upper[0] - lower[0], upper[1] - lower[1])))
    return SceneBox(lower, upper, ground, step)


def _scene_points(run: RunData) -> np.ndarray:
    """The points the scene must hold (m): the path, and the reference and waypoints if any."""
    points = [run.position]
    if run.reference is not None:
        points.append(run.reference)
    if run.waypoints is not None:
        points.append(run.waypoints)
    return np.concatenate(points)


def scene_size(run: RunData) -> float:
    """Largest extent (m) of the path, reference and waypoints; at least MIN_SCENE_ARMS arms."""
    cloud = _scene_points(run)
    extent = float((cloud.max(axis=0) - cloud.min(axis=0)).max())
    return max(extent, MIN_SCENE_ARMS * run.arm_length)


# --- Drawing -----------------------------------------------------------------------------


class _Background(Artist):
    """The static part of a frame, drawn once: its pixels copied into each new frame.

    Copying (``restore_region``) rather than drawing an image: no resampling, no
    blending, a millisecond a frame.
    """

    def __init__(self, region, size: tuple[int, int]):
        super().__init__()
        self._region = region
        self._size = size
        self.set_zorder(-1)

    def draw(self, renderer) -> None:
        size = (int(renderer.width), int(renderer.height))
        if size != self._size:
            raise ValueError(
                f"a frame of {size[0]} x {size[1]} pixels, but the scene was drawn at "
                f"{self._size[0]} x {self._size[1]}: save it at the Scene's dpi"
            )
        renderer.restore_region(self._region)


class Scene:
    """The figure and the artists each frame moves; built once, updated in place.

    Parameters
    ----------
    run : RunData
        What is drawn.
    indices : numpy.ndarray
        The sample each frame shows (:func:`frame_samples`).
    fps : int
        Frames per second of video.
    speed : float
        Simulated seconds per second of video.
    dpi : float
        Dots per inch of the frames (the figure is :data:`FIGURE_SIZE_IN`).
    """

    def __init__(
        self, run: RunData, indices: np.ndarray, fps: int, speed: float, dpi: float = FIGURE_DPI
    ):
        # Registers the "3d" projection (mpl_toolkits ships with matplotlib).
        from mpl_toolkits.mplot3d import art3d  # noqa: F401

        self.run = run
        self.indices = indices
        self.shape = vehicle_shape(run.frame, run.arm_length, scene_size(run))
        self.rotations = run.rotations(indices)
        box = scene_box(run, self.shape.drawn_arm)
        self.box = box
        self.figure = Figure(figsize=FIGURE_SIZE_IN, dpi=dpi)
        # Fixed margins, not tight_layout: the frame's layout must not move between frames.
        self.figure.subplots_adjust(left=-0.05, right=0.91, bottom=0.07, top=0.97)
        ax = self.figure.add_subplot(projection="3d")
        self.ax = ax
        ax.set_xlim(box.lower[0], box.upper[0])
        ax.set_ylim(box.lower[1], box.upper[1])
        ax.set_zlim(box.lower[2], box.upper[2])
        # Equal scale on the three axes: the box's sides in proportion to their spans.
        ax.set_box_aspect(tuple(box.upper - box.lower), zoom=1.15)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.grid(False)  # the ground grid below replaces matplotlib's pane grids
        ax.view_init(elev=24.0, azim=-58.0)
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_pane_color((0.97, 0.97, 0.97, 1.0))
            axis.label.set_size(8)
        ax.tick_params(labelsize=7, pad=0)
        # What never moves: drawn once into the background (_freeze_background).
        self._static = [self._draw_ground(box), *self._draw_static(run)]
        # The moving artists, updated in place each frame (set_data_3d, set_text).
        line = ax.plot
        self.trail = line([], [], [], color=TRAIL_COLOUR, linewidth=1.2)[0]
        self.drop = line([], [], [], color="0.5", linewidth=0.7, linestyle=":")[0]
        self.arms = [line([], [], [], color=ARM_COLOUR, linewidth=2.2)[0] for _ in range(4)]
        self.rotors = [
            line([], [], [], color=ROTOR_COLOURS[sign], linewidth=1.6)[0] for sign in YAW_SIGNS
        ]
        self.axes = [line([], [], [], color=colour, linewidth=1.8)[0] for colour in AXIS_COLOURS]
        scale = self.shape.scale
        drawn = (
            "to scale"
            if scale < 1.0 + 1e-9
            else f"drawn {scale:.3g}x (arm {run.arm_length:g} m drawn {self.shape.drawn_arm:.3g} m)"
        )
        title = self.figure.suptitle(
            f"quadsim: {run.name}, '{run.frame}' frame, vehicle {drawn}", fontsize=10
        )
        self.clock = self.figure.text(0.02, 0.93, "", fontsize=10, family="monospace", va="top")
        # Enough decimals that consecutive frames' times differ (one frame: speed / fps s).
        digits = min(6, max(2, math.ceil(-math.log10(speed / fps))))
        self._time_format = f"t = {{:.{digits}f}} s" + (
            f"   speed {speed:g}x" if speed != 1.0 else ""
        )
        self._static += [title, self._legend(run)]
        self._trail_points = _subsample(np.arange(run.t.size))
        self._freeze_background()

    def _freeze_background(self) -> None:
        """Draw what never moves once, and show it as an image behind the moving artists.

        Redrawing the axes' panes, ticks and labels, the legend and the title is most of
        a frame's cost (150 of 160 ms a frame at 720 x 540 pixels); drawn once, a frame
        costs the image's copy and the moving lines. The moving artists are then always
        drawn over the static ones (the vehicle in front of the reference path).
        """
        moving = self.artists
        for artist in moving:
            artist.set_visible(False)
        canvas = FigureCanvasAgg(self.figure)
        canvas.draw()
        region = canvas.copy_from_bbox(self.figure.bbox)
        # Back to a canvas that draws nothing by itself: the writers' savefig draws each
        # frame once (on an Agg canvas, FuncAnimation's draw_idle would draw it again).
        FigureCanvasBase(self.figure)
        for artist in self._static:
            artist.set_visible(False)
        self.ax.set_axis_off()  # panes, axis lines, ticks and labels: in the image
        self.ax.patch.set_visible(False)
        # Under the axes (zorder 0), whose projection still places the moving lines.
        self.figure.add_artist(_Background(region, canvas.get_width_height()))
        for artist in moving:
            artist.set_visible(True)

    def _draw_ground(self, box: SceneBox):
        from mpl_toolkits.mplot3d.art3d import Line3DCollection

        step, z = box.grid_step, box.ground
        (x0, y0, _), (x1, y1, _) = box.lower, box.upper
        xs = np.arange(math.ceil(x0 / step), math.floor(x1 / step) + 1) * step
        ys = np.arange(math.ceil(y0 / step), math.floor(y1 / step) + 1) * step
        lines = [((x, y0, z), (x, y1, z)) for x in xs] + [((x0, y, z), (x1, y, z)) for y in ys]
        # One collection: one artist to project per frame, not one per line.
        return self.ax.add_collection3d(
            Line3DCollection(lines, colors=GRID_COLOUR, linewidths=0.6), autolim=False
        )

    def _draw_static(self, run: RunData) -> list:
        drawn = []
        if run.reference is not None:
            path = run.reference[_subsample(np.arange(len(run.reference)))]
            drawn += self.ax.plot(*path.T, color=REFERENCE_COLOUR, linewidth=1.0, linestyle="--")
        if run.waypoints is not None:
            drawn += self.ax.plot(*run.waypoints.T, color=WAYPOINT_COLOUR, linestyle="none",
                                  marker="o", markersize=5)  # fmt: skip
        return drawn

    def _legend(self, run: RunData):
        handles = [Line2D([], [], color=TRAIL_COLOUR, linewidth=1.2, label="path flown")]
        if run.reference is not None:
            handles.append(
                Line2D([], [], color=REFERENCE_COLOUR, linestyle="--", label="reference")
            )
        if run.waypoints is not None:
            handles.append(Line2D([], [], color=WAYPOINT_COLOUR, linestyle="none", marker="o",
                                  label="waypoints"))  # fmt: skip
        handles += [
            Line2D([], [], color=colour, linewidth=1.8, label=f"body {axis}")
            for axis, colour in zip("xyz", AXIS_COLOURS, strict=True)
        ]
        handles += [
            Line2D([], [], color=ROTOR_COLOURS[-1.0], label="rotors 1, 3 (ccw)"),
            Line2D([], [], color=ROTOR_COLOURS[1.0], label="rotors 2, 4 (cw)"),
            Line2D([], [], color=GRID_COLOUR, label=f"ground, {self.box.grid_step:g} m grid"),
        ]
        return self.figure.legend(
            handles=handles, loc="lower center", ncols=5, fontsize=7, frameon=False,
            columnspacing=1.2, handlelength=1.6,
        )  # fmt: skip

    @property
    def artists(self) -> list:
        """Every artist a frame changes."""
        return [self.trail, self.drop, *self.arms, *self.rotors, *self.axes, self.clock]

    def draw(self, k: int) -> list:
        """Move the artists to frame ``k``; return them (FuncAnimation's frame function)."""
        i = int(self.indices[k])
        centre = self.run.position[i]
        rotation = self.rotations[k]
        shape = self.shape

        def place(body: np.ndarray) -> np.ndarray:
            return centre + body @ rotation.T

        for artist, segment in zip(self.arms, place(shape.arms), strict=True):
            artist.set_data_3d(*segment.T)
        for artist, outline in zip(self.rotors, place(shape.rotors), strict=True):
            artist.set_data_3d(*outline.T)
        for artist, segment in zip(self.axes, place(shape.axes), strict=True):
            artist.set_data_3d(*segment.T)
        trail = self._trail_points[self._trail_points < i]
        path = self.run.position[np.append(trail, i)]
        self.trail.set_data_3d(*path.T)
        self.drop.set_data_3d([centre[0]] * 2, [centre[1]] * 2, [centre[2], self.box.ground])
        self.clock.set_text(self._time_format.format(self.run.t[i]))
        return self.artists
