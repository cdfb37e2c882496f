"""A 3-D animation of a finished run, drawn headless: ``quadsim animate``.

:func:`load_run` reads a run folder (``trajectory.csv`` and, when there,
``run.json``); :func:`render` draws it with matplotlib off screen and encodes
it with ffmpeg (``.mp4``; the binary the ``imageio-ffmpeg`` package ships, the
``view`` extra) or Pillow (``.gif``, which comes with matplotlib). Each frame
shows the vehicle's arms and rotors at its attitude, its body axes, the trail
flown so far, a ground grid, a tracking run's reference path and waypoints,
and the time.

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
(:mod:`quadsim.physics.dynamics`); the rotors sit where the mixer puts them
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

import json
import math
import os
import signal
import subprocess
import threading
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter
from matplotlib.artist import Artist
from matplotlib.backend_bases import FigureCanvasBase
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from quadsim._util.files import atomic_path
from quadsim._util.status_line import StatusLine
from quadsim.physics.dynamics import quaternion_to_rotation, rotation_earth_to_body
from quadsim.physics.mixer import FRAMES, YAW_SIGNS, rotor_positions
from quadsim.physics.params import PARAM_RANGES, PRESET_NAMES, out_of_range, preset
from quadsim.sim.memory import MEMORY_BUDGET_VARIABLE, format_size, memory_budget

#: The files a run folder holds that the animation reads.
TRAJECTORY_FILE = "trajectory.csv"
RUN_FILE = "run.json"
#: ``--out`` when none is given, inside the run folder.
DEFAULT_FILE = "animation.mp4"
#: Video formats by file extension, and the writer that encodes each.
FORMATS = {".mp4": "ffmpeg", ".gif": "pillow"}
DEFAULT_FPS = 30
#: Simulated seconds per second of video.
DEFAULT_SPEED = 1.0
#: Largest frame rate accepted. GIF stores delays in hundredths of a second and
#: browsers slow down delays under 2/100 s, so a GIF is limited to 50 frames/s.
MAX_FPS = 120
MAX_GIF_FPS = 50
#: Written into every video (a GIF's comment, an MP4's metadata): ``--out`` replaces such a
#: file, and no other (:func:`is_animation_file`).
GENERATOR = "written by quadsim animate"
#: Bytes of a GIF searched for :data:`GENERATOR` (its comment precedes the first frame).
_GIF_HEAD_BYTES = 65536
#: Largest MP4 ``moov`` box searched for :data:`GENERATOR` (faststart puts it first).
_MP4_MOOV_BYTES = 64 * 2**20
#: More frames than this are refused (a long run at speed 1): a higher speed gives fewer.
MAX_FRAMES = 100_000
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

    @property
    def duration(self) -> float:
        """Simulated time from the first sample to the last (s)."""
        return float(self.t[-1] - self.t[0])


def _read_columns(path: Path, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The columns ``names`` of a trajectory CSV that has them (others skipped)."""
    try:
        with open(path, encoding="utf-8") as handle:
            header = handle.readline().strip().split(",")
    except UnicodeDecodeError as error:
        raise ValueError(f"{path}: not UTF-8 text ({error.reason} at byte {error.start})") from None
    except OSError as error:
        raise ValueError(f"{path}: cannot read: {error.strerror or error}") from None
    if header == [""]:
        raise ValueError(f"{path}: empty file, no header")
    wanted = [name for name in names if name in header]
    for required in ("t", "x", "y", "z"):
        if required not in wanted:
            raise ValueError(f"{path}: no column {required!r}; is it a quadsim trajectory?")
    try:
        with warnings.catch_warnings():
            # An empty table (a flight that stopped at once) is refused below, not warned of.
            warnings.simplefilter("ignore", UserWarning)
            table = np.loadtxt(
                path,
                delimiter=",",
                skiprows=1,
                usecols=[header.index(name) for name in wanted],
                ndmin=2,
            )
    except ValueError as error:
        first = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ValueError(f"{path}: not a table of numbers ({first})") from None
    if table.shape[0] == 0:
        raise ValueError(f"{path}: no samples to animate")
    if not np.all(np.isfinite(table)):
        raise ValueError(f"{path}: holds values that are not finite")
    return {name: table[:, i] for i, name in enumerate(wanted)}


def _read_run_json(path: Path) -> dict:
    if not path.exists():
        return {}
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: not valid JSON ({error})") from None
    except OSError as error:
        raise ValueError(f"{path}: cannot read: {error.strerror or error}") from None
    if not isinstance(document, dict):
        raise ValueError(f"{path}: not a JSON object")
    return document


def _vehicle(document: dict, path: Path) -> tuple[str, float, tuple[str, ...]]:
    """Frame and arm length from run.json; the seed's for a folder that does not record them."""
    notes = []
    frame = document.get("frame")
    if frame is None:
        frame = "+"
        notes.append("frame")
    elif frame not in FRAMES:
        raise ValueError(f"{path}: frame must be one of {', '.join(FRAMES)}; got {frame!r}")
    arm = document.get("arm_length")
    if arm is None:
        # Older folders (and quadsim reproduce's) fly a preset: the seed's vehicle.
        name = document.get("preset")
        arm = preset(name if name in PRESET_NAMES else "script").vehicle.arm_length
        notes.append("arm_length")
    elif isinstance(arm, bool) or not isinstance(arm, int | float) or not (0 < arm < math.inf):
        raise ValueError(f"{path}: arm_length must be a positive number of m; got {arm!r}")
    elif (reason := out_of_range("arm_length", arm)) is not None:
        # A hand-edited folder: the scene is sized from the arm, which must be a vehicle's
        # (the range of the scenario key vehicle.arm_length), or the drawing overflows.
        low, high = PARAM_RANGES["arm_length"]
        raise ValueError(f"{path}: arm_length {reason} (a vehicle's arm: {low:g} to {high:g} m)")
    told = ()
    if notes:
        told = (
            f"run.json does not record the vehicle's {' and '.join(notes)}: "
            f"drawn as a '{frame}' frame with {float(arm):g} m arms (the seed's)",
        )
    return frame, float(arm), told


def _waypoints(document: dict, path: Path) -> np.ndarray | None:
    waypoints = document.get("waypoints")
    if waypoints is None:
        return None
    try:
        points = np.array(waypoints["points"], dtype=float)
    except (TypeError, KeyError, ValueError):
        raise ValueError(f"{path}: waypoints must be {{'points': [[x, y, z], ...]}}") from None
    if points.ndim != 2 or points.shape[1] != 3 or not np.all(np.isfinite(points)):
        raise ValueError(f"{path}: waypoints.points must be finite [x, y, z] triples")
    return points


def load_run(run_dir: str | os.PathLike) -> RunData:
    """Read what the animation draws from a run folder.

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
        In one line, naming the file: no such folder, no ``trajectory.csv``,
        a CSV without t, x, y, z and an attitude (quaternion or Euler angles),
        without samples, or not numbers; a ``run.json`` that is not valid.
    """
    folder = Path(run_dir)
    if not folder.is_dir():
        raise ValueError(f"RUN_DIR {str(folder)!r} is not a folder")
    csv = folder / TRAJECTORY_FILE
    if not csv.is_file():
        raise ValueError(
            f"{str(folder)!r} holds no {TRAJECTORY_FILE}; give a folder that quadsim run wrote"
        )
    quaternion_names = ("qw", "qx", "qy", "qz")
    angle_names = ("phi", "theta", "psi")
    reference_names = ("x_ref", "y_ref", "z_ref")
    columns = _read_columns(
        csv, ("t", "x", "y", "z", *quaternion_names, *angle_names, *reference_names)
    )
    quaternion = angles = None
    if all(name in columns for name in quaternion_names):
        quaternion = np.column_stack([columns[name] for name in quaternion_names])
        if np.any(np.linalg.norm(quaternion, axis=1) < 0.5):
            raise ValueError(f"{csv}: qw, qx, qy, qz are not unit quaternions")
    elif all(name in columns for name in angle_names):
        angles = np.column_stack([columns[name] for name in angle_names])
    else:
        raise ValueError(f"{csv}: no attitude: neither qw, qx, qy, qz nor phi, theta, psi")
    t = columns["t"]
    if t.size > 1 and not np.all(np.diff(t) > 0.0):
        raise ValueError(f"{csv}: the times t do not increase")
    reference = None
    if all(name in columns for name in reference_names):
        reference = np.column_stack([columns[name] for name in reference_names])
    run_json = folder / RUN_FILE
    document = _read_run_json(run_json)
    frame, arm_length, notes = _vehicle(document, run_json)
    name = document.get("name")
    return RunData(
        name=name if isinstance(name, str) and name else folder.resolve().name,
        t=t,
        position=np.column_stack([columns["x"], columns["y"], columns["z"]]),
        quaternion=quaternion,
        angles=angles,
        reference=reference,
        waypoints=_waypoints(document, run_json),
        frame=frame,
        arm_length=arm_length,
        notes=notes,
    )


# --- Frames -----------------------------------------------------------------------------


def check_settings(fps: int, speed: float, suffix: str | None = None) -> None:
    """Refuse a frame rate, speed or file extension the animation cannot use.

    Raises
    ------
    ValueError
        ``fps`` not a whole number from 1 to :data:`MAX_FPS` (:data:`MAX_GIF_FPS`
        for a GIF), ``speed`` not a positive finite number, ``suffix`` (with
        its dot, any case) not one of :data:`FORMATS`.
    """
    if suffix is not None and suffix.lower() not in FORMATS:
        raise ValueError(
            f"unknown video format {suffix or '(no extension)'!r}: the file name must end "
            f"in {' or '.join(FORMATS)}"
        )
    gif = suffix is not None and suffix.lower() == ".gif"
    most = MAX_GIF_FPS if gif else MAX_FPS
    if isinstance(fps, bool) or not isinstance(fps, int | np.integer) or not 1 <= fps <= most:
        why = " (a GIF's frame delays are hundredths of a second)" if gif else ""
        raise ValueError(f"fps must be a whole number from 1 to {most}{why}, got {fps!r}")
    if isinstance(speed, bool) or not isinstance(speed, int | float) or not 0 < speed < math.inf:
        raise ValueError(f"speed must be a positive number (simulated s per s), got {speed!r}")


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


def body_to_earth(run: RunData, indices: np.ndarray) -> np.ndarray:
    """Rotation matrices body to Earth at the samples ``indices``, shape (k, 3, 3).

    The quaternion's matrix (normalised first: a file's quaternion may have been
    rounded), else the transpose of the seed's R_e^b (eq. (13)) of phi, theta, psi.
    """
    out = np.empty((len(indices), 3, 3))
    for j, i in enumerate(indices):
        if run.quaternion is not None:
            qw, qx, qy, qz = run.quaternion[i] / np.linalg.norm(run.quaternion[i])
            out[j] = quaternion_to_rotation(qw, qx, qy, qz)
        else:
            phi, theta, psi = run.angles[i]
            out[j] = np.array(rotation_earth_to_body(phi, theta, psi)).T
    return out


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
        self.rotations = body_to_earth(run, indices)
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


# --- Encoding ----------------------------------------------------------------------------


class _CompactPillowWriter(PillowWriter):
    """matplotlib's Pillow writer, keeping each frame in GIF's 256-colour palette form,
    with frame delays that add up to the video's length.

    PillowWriter holds every frame in memory until the end, as RGB (1.2 MB a
    frame here); the GIF encoder converts each to an adaptive palette anyway,
    so converting at once is the same file in a third of the memory.
    """

    def grab_frame(self, **savefig_kwargs):
        super().grab_frame(**savefig_kwargs)
        if self._frames[-1].mode == "RGB":
            from PIL import Image

            self._frames[-1] = self._frames[-1].convert("P", palette=Image.Palette.ADAPTIVE)

    def finish(self):
        # GIF delays are whole hundredths of a second: frame k lasts from round(100 k / fps)
        # to round(100 (k + 1) / fps) hundredths, so the file plays frames / fps seconds
        # whatever fps is (PillowWriter's int(1000 / fps) ms would play 8 frames/s as 8.3).
        ends = np.round(np.arange(len(self._frames) + 1) * 100.0 / self.fps).astype(int)
        self._frames[0].save(
            self.outfile,
            save_all=True,
            append_images=self._frames[1:],
            duration=(10 * np.diff(ends)).tolist(),
            loop=0,
            comment=GENERATOR.encode(),
        )


class _FFMpegWriter(FFMpegWriter):
    """matplotlib's ffmpeg writer, running ffmpeg in its own process group.

    Ctrl-C at a terminal signals the whole foreground group: ffmpeg would exit at
    once and the Python side see a broken pipe instead of the interrupt. Out of the
    group, only quadsim is interrupted; the writer's finish() then closes ffmpeg's
    input and ffmpeg ends normally, and the temporary file is removed.
    """

    def _run(self):
        self._proc = subprocess.Popen(
            self._args(),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            process_group=0,
        )


def _mp4_moov(handle) -> bytes:
    """The content of an MP4's top-level ``moov`` box (its metadata); b"" if none is found."""
    while True:
        header = handle.read(8)
        if len(header) < 8:
            return b""
        size, kind = int.from_bytes(header[:4], "big"), header[4:]
        start = 8
        if size == 1:  # a 64-bit size follows
            size, start = int.from_bytes(handle.read(8), "big"), 16
        if kind == b"moov":
            length = (size - start) if size >= start else _MP4_MOOV_BYTES
            return handle.read(min(length, _MP4_MOOV_BYTES))
        if size < start:  # size 0: the box runs to the end of the file
            return b""
        handle.seek(size - start, os.SEEK_CUR)


def is_animation_file(path: str | os.PathLike) -> bool:
    """True if ``path`` is a regular file holding :data:`GENERATOR`: a video this command wrote."""
    path = Path(path)
    marker = GENERATOR.encode()
    if path.is_symlink() or not path.is_file():
        return False
    try:
        with open(path, "rb") as handle:
            if path.suffix.lower() == ".mp4":
                return marker in _mp4_moov(handle)
            return marker in handle.read(_GIF_HEAD_BYTES)
    except OSError:
        return False


def ffmpeg_executable() -> str:
    """The ffmpeg binary that the ``imageio-ffmpeg`` package ships.

    Raises
    ------
    ValueError
        In one line saying what to install, when imageio-ffmpeg is missing.
    """
    try:
        import imageio_ffmpeg
    except ImportError:
        raise ValueError(
            "writing .mp4 needs imageio-ffmpeg: pip install 'quadsim[view]' "
            "(or write a .gif, which needs nothing more)"
        ) from None
    return imageio_ffmpeg.get_ffmpeg_exe()


def _writer(suffix: str, fps: int, name: str):
    """The writer of a format and the rcParams it needs (ffmpeg's path)."""
    if FORMATS[suffix.lower()] == "ffmpeg":
        executable = ffmpeg_executable()
        # H.264 in yuv420p (matplotlib adds -pix_fmt for h264): what every player plays.
        # The pad filter rounds a frame's size up to even numbers, which yuv420p needs.
        writer = _FFMpegWriter(
            fps=fps,
            codec="h264",
            metadata={"title": name, "comment": GENERATOR},
            # faststart: the metadata (moov) at the start, where is_animation_file reads it.
            extra_args=["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-movflags", "+faststart"],
        )
        return writer, {"animation.ffmpeg_path": executable}
    return _CompactPillowWriter(fps=fps), {}


#: Seconds between rewrites of the progress line on a terminal, and between lines elsewhere.
TTY_INTERVAL = 0.1
LOG_INTERVAL = 10.0


class ProgressBar(StatusLine):
    """Frames rendered, frames per second and time left, on ``stream``.

    On a terminal one line is rewritten in place, at most every
    :data:`TTY_INTERVAL` s; elsewhere (a log file) a line is written at most
    every :data:`LOG_INTERVAL` s. The last frame is always shown.

    Parameters
    ----------
    stream : file-like, optional
        Default ``sys.stderr``.
    tty : bool, optional
        Rewrite in place; default ``stream.isatty()``.
    width : int
        Characters of the bar.
    """

    def __init__(self, stream=None, tty: bool | None = None, width: int = 30):
        super().__init__(stream, tty)
        self.width = width
        self.started = time.perf_counter()
        # A log gets its first line after LOG_INTERVAL s (a short render: the last line only).
        self.last = -math.inf if self.tty else self.started

    def update(self, done: int, total: int) -> None:
        """Show ``done`` frames of ``total`` rendered."""
        now = time.perf_counter()
        if done == 0:  # the rate counts from the first frame, not from loading the run
            self.started = now
        if now - self.last < (TTY_INTERVAL if self.tty else LOG_INTERVAL) and done < total:
            return
        self.last = now
        elapsed = now - self.started
        rate = done / elapsed if elapsed > 0 else 0.0
        left = f"{(total - done) / rate:.0f} s left" if rate > 0 else "? s left"
        filled = self.width * done // max(total, 1)
        bar = "#" * filled + "." * (self.width - filled)
        line = f"rendering [{bar}] {done}/{total} frames, {rate:.1f} frames/s, {left}"
        self.show(line)


@dataclass(frozen=True)
class Rendered:
    """A written animation.

    Attributes
    ----------
    path : Path
        The file.
    frames : int
        Frames written.
    fps : int
        Frames per second of video.
    seconds : float
        Wall time the rendering took (s).
    scale : float
        The vehicle's drawn size over its true size.
    """

    path: Path
    frames: int
    fps: int
    seconds: float
    scale: float

    @property
    def frames_per_second(self) -> float:
        """Frames rendered and encoded per second of wall time."""
        return self.frames / self.seconds if self.seconds > 0 else math.inf


class _SigintSeen:
    """Notes a Ctrl-C and passes it on to the handler before: what the render then fails
    with (an encoder's broken pipe, a figure's clean-up cut short) was the interrupt."""

    def __init__(self) -> None:
        self.seen = False
        self._previous = None
        # Only the main thread can set a handler; an ignored SIGINT stays ignored.
        self._main = threading.current_thread() is threading.main_thread() and (
            signal.getsignal(signal.SIGINT) is not signal.SIG_IGN
        )
        if self._main:
            self._previous = signal.getsignal(signal.SIGINT)
            signal.signal(signal.SIGINT, self._handle)

    def _handle(self, signum, frame) -> None:
        self.seen = True
        if callable(self._previous):
            self._previous(signum, frame)
        else:
            raise KeyboardInterrupt

    def restore(self) -> None:
        if self._main:
            signal.signal(signal.SIGINT, self._previous)


def _interrupted(error: BaseException) -> bool:
    """True if a KeyboardInterrupt is among the exceptions ``error`` was raised while handling."""
    seen = error.__context__
    while seen is not None:
        if isinstance(seen, KeyboardInterrupt):
            return True
        seen = seen.__context__
    return False


def _why(error: Exception) -> str:
    """The encoder's failure in one line: its last message, else its exit status."""
    detail = (getattr(error, "stderr", None) or "").strip()
    if detail:
        return detail.splitlines()[-1]
    if isinstance(error, subprocess.CalledProcessError):
        return f"ffmpeg exited with status {error.returncode}"
    return str(error)


def frames_memory(frames: int, suffix: str, dpi: float = FIGURE_DPI) -> int:
    """Bytes :func:`render` holds for ``frames`` frames of the format ``suffix``.

    A GIF is encoded at the end, so every frame is held, at one byte a pixel in
    its palette form (:class:`_CompactPillowWriter`); an MP4 is streamed to
    ffmpeg, so only a few frames are held at any time (RGBA, four bytes a pixel).
    """
    width, height = (math.ceil(size * dpi) for size in FIGURE_SIZE_IN)
    if suffix.lower() == ".gif":
        return frames * width * height
    return 4 * 4 * width * height


def planned_frames(run: RunData, fps: int, speed: float, suffix: str = ".mp4") -> int:
    """Frames :func:`render` would write.

    Raises
    ------
    ValueError
        Above :data:`MAX_FRAMES`, or when the frames a GIF holds
        (:func:`frames_memory`) exceed the memory budget
        (:func:`quadsim.sim.memory.memory_budget`).
    """
    frames = frame_count(run.duration, fps, speed)
    if frames > MAX_FRAMES:
        raise ValueError(
            f"{run.duration:g} s at {fps} frames/s and speed {speed:g} would be {frames} frames, "
            f"more than {MAX_FRAMES}: a higher speed gives fewer"
        )
    needed, budget = frames_memory(frames, suffix), memory_budget()
    if needed > budget:
        raise ValueError(
            f"{frames} frames of GIF would hold {format_size(needed)} in memory until the file "
            f"is written, more than the memory budget of {format_size(budget)} "
            f"(${MEMORY_BUDGET_VARIABLE}): write an .mp4 (streamed), or a higher --speed or "
            "lower --fps gives fewer frames"
        )
    return frames


def render(
    run: RunData,
    out: str | os.PathLike,
    fps: int = DEFAULT_FPS,
    speed: float = DEFAULT_SPEED,
    *,
    progress: ProgressBar | None = None,
    dpi: float = FIGURE_DPI,
) -> Rendered:
    """Draw ``run`` and write it to ``out`` (.mp4 or .gif), atomically.

    The file is written under a temporary name beside ``out`` and renamed when
    complete: an error or Ctrl-C leaves no partial file (and ``out`` as it was).

    Parameters
    ----------
    run : RunData
        From :func:`load_run`.
    out : path-like
        The video file; its folder must exist. The extension picks the format.
    fps : int
        Frames per second of video.
    speed : float
        Simulated seconds per second of video.
    progress : ProgressBar, optional
        Shown while rendering.
    dpi : float
        Frame resolution: the frame is 7.2 x 5.4 inches (720 x 540 pixels at 100).

    Returns
    -------
    Rendered

    Raises
    ------
    ValueError
        Bad settings (:func:`check_settings`, :func:`planned_frames`); .mp4
        without imageio-ffmpeg.
    OSError
        When the encoder fails (its last message in one line).
    """
    target = Path(out)
    check_settings(fps, speed, target.suffix)
    planned_frames(run, fps, speed, target.suffix)
    writer, settings = _writer(target.suffix, fps, run.name)
    started = time.perf_counter()
    indices = frame_samples(run.t, fps, speed)
    scene = Scene(run, indices, fps, speed, dpi=dpi)
    animation = FuncAnimation(
        scene.figure,
        scene.draw,
        frames=len(indices),
        init_func=lambda: scene.artists,
        blit=False,
        cache_frame_data=False,
        repeat=False,
    )
    callback = None if progress is None else progress.update
    sigint = _SigintSeen()
    try:
        with matplotlib.rc_context(settings), atomic_path(target) as temporary:
            try:
                animation.save(str(temporary), writer=writer, dpi=dpi, progress_callback=callback)
            except Exception as error:
                # Ctrl-C reaches ffmpeg too, which then fails the writer's finish(), and a
                # frame cut short can fail matplotlib's clean-up ("Invalid bounding box"):
                # the interrupt is what happened.
                if sigint.seen or _interrupted(error):
                    raise KeyboardInterrupt from None
                if isinstance(error, subprocess.CalledProcessError | BrokenPipeError):
                    raise OSError(f"the encoder could not write {target}: {_why(error)}") from None
                raise
        if progress is not None:
            progress.update(len(indices), len(indices))
    finally:
        sigint.restore()
        if progress is not None:
            progress.close()
    return Rendered(
        path=target,
        frames=len(indices),
        fps=fps,
        seconds=time.perf_counter() - started,
        scale=scene.shape.scale,
    )
