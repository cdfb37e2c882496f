"""A 3-D animation of a finished run, drawn headless: ``quadsim animate``.

:func:`~quadsim.report.scene.load_run` reads a run folder (``trajectory.csv``
and, when there, ``run.json``) and :class:`~quadsim.report.scene.Scene` draws
its frames (:mod:`quadsim.report.scene`); :func:`render` draws them with
matplotlib off screen and encodes them with ffmpeg (``.mp4``; the binary the
``imageio-ffmpeg`` package ships, the ``view`` extra) or Pillow (``.gif``,
which comes with matplotlib). Each frame shows the vehicle's arms and rotors at
its attitude, its body axes, the trail flown so far, a ground grid, a tracking
run's reference path and waypoints, and the time.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

from quadsim._util.files import atomic_path
from quadsim._util.status_line import StatusLine
from quadsim.io.run_folder import ANIMATION_FILE
from quadsim.report.scene import (
    FIGURE_DPI,
    FIGURE_SIZE_IN,
    RunData,
    Scene,
    frame_count,
    frame_samples,
)
from quadsim.sim.memory import MEMORY_BUDGET_VARIABLE, format_size, memory_budget

#: ``--out`` when none is given, inside the run folder.
DEFAULT_FILE = ANIMATION_FILE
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
