"""Draw docs/figures/animation.png (one frame) and docs/figures/animation.gif (README).

Run after the flight::

    quadsim run scenarios/minimum_snap.toml
    python docs/animation_figure.py [out/minimum_snap]

The PNG is the frame ``quadsim animate`` draws at t = 3 s (30 frames/s, speed 1); the
GIF is the whole run at speed 2, 10 frames/s and 3/4 of the resolution (under 1 MB).
"""

from __future__ import annotations

import sys
from pathlib import Path

from quadsim.report import animation
from quadsim.report import scene as scenes

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
STILL_TIME = 3.0  # s


def main() -> None:
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "out" / "minimum_snap"
    run = scenes.load_run(folder)
    fps, speed = animation.DEFAULT_FPS, animation.DEFAULT_SPEED
    indices = scenes.frame_samples(run.t, fps, speed)
    scene = scenes.Scene(run, indices, fps, speed)
    scene.draw(round(STILL_TIME * fps / speed))
    scene.figure.savefig(FIGURES / "animation.png", dpi=scenes.FIGURE_DPI)
    rendered = animation.render(run, FIGURES / "animation.gif", fps=10, speed=2.0, dpi=75)
    size = (FIGURES / "animation.gif").stat().st_size
    print(f"wrote animation.png and animation.gif ({rendered.frames} frames, {size} bytes)")


if __name__ == "__main__":
    main()
