"""The shipped example frames (``deeppack/data/``), made by the synthetic camera.

The paper's real setup: a 600 x 600 mm bin on a 6 x 6 grid (100 mm cells), 200 x 200 mm items
(2 x 2 cells). ``empty.png`` is the empty bin, ``bin.png`` the bin with three items in it (one
turned a little and 10 mm off the grid, so it reaches into the next column: the "any part"
rule marks those cells), ``item.png`` the next item alone in the bin.
``python -m deeppack.vision.examples DIR`` writes them again, identically.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .camera import Box, DepthCamera, Scene

GRID = (6, 6)
BIN_MM = (600.0, 600.0)
CAMERA = DepthCamera(resolution=(320, 240), fov_deg=45.0, height_mm=1500.0, noise_mm=1.0)
FILES = {"reference": "empty.png", "depth": "bin.png", "item": "item.png"}


def scenes() -> dict[str, Scene]:
    """The three scenes, keyed like :data:`FILES`."""
    boxes = [
        Box(100, 100, 200, 200, 120),
        Box(300, 100, 200, 200, 90),
        Box(110, 297, 196, 196, 140, yaw_deg=2.0),
    ]
    return {
        "reference": Scene(BIN_MM, []),
        "depth": Scene(BIN_MM, boxes),
        "item": Scene(BIN_MM, [Box(300, 300, 200, 200, 110)]),
    }


def data_dir() -> Path:
    """Where the shipped frames live."""
    return Path(__file__).resolve().parent.parent / "data"


def frames() -> dict[str, np.ndarray]:
    """The example frames as float32 mm (``NaN`` = missing), rendered with fixed seeds."""
    return {k: CAMERA.render(s, rng=i) for i, (k, s) in enumerate(scenes().items())}


def write(out_dir: str | Path | None = None) -> dict[str, Path]:
    """Write the frames as 16-bit PNGs; returns ``{kind: path}``."""
    from .io import write_depth_png

    d = Path(out_dir) if out_dir is not None else data_dir()
    d.mkdir(parents=True, exist_ok=True)
    return {k: write_depth_png(d / FILES[k], f) for k, f in frames().items()}


if __name__ == "__main__":
    for kind, path in write(sys.argv[1] if len(sys.argv) > 1 else None).items():
        print(f"{kind}: {path}")
