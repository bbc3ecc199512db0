"""Perception: an overhead depth frame and the incoming item as the env's observation.

The pipeline, in the paper's section IV ("Experimentation in Real Environment"):

>>> from deeppack.vision import Calibration, item_from_depth, observation
>>> cal = Calibration(empty_frame, grid="6x6", bin_mm=(600, 600))  # doctest: +SKIP
>>> reading = cal.read(bin_frame)                                  # doctest: +SKIP
>>> item = item_from_depth(item_frame, cal)                        # doctest: +SKIP
>>> obs, mask = observation(reading.free, item)                    # doctest: +SKIP
>>> action = policy.act(obs, mask)                                 # doctest: +SKIP

``obs`` is exactly what :class:`~deeppack.env.DeepPackEnv` gives a policy. The rules (occupied
pixels, parallax correction, the cell rule, missing depth) are in :mod:`deeppack.vision.depth`;
item rounding in :mod:`deeppack.vision.item`; a synthetic sensor in
:mod:`deeppack.vision.camera`, and :class:`CameraObservation` wraps the env so a policy trains
or is evaluated on what that sensor sees. Only :mod:`~deeppack.vision.io` and
:mod:`~deeppack.vision.annotate` need Pillow (the ``[vision]`` extra), imported when used.
Every bad input raises :class:`VisionError`, a ``ValueError`` with a one-line message.
"""

from __future__ import annotations

from .camera import Box, DepthCamera, Scene
from .depth import (
    Calibration,
    GridReading,
    as_depth_mm,
    bin_grid,
    detect_region,
    observation,
    parse_grid,
    parse_region,
)
from .errors import VisionError
from .item import cells_for, item_from_depth, item_from_mask, item_from_mm, item_shape_from_depth
from .wrappers import CameraObservation

__all__ = [
    "Box",
    "Calibration",
    "CameraObservation",
    "DepthCamera",
    "GridReading",
    "Scene",
    "VisionError",
    "as_depth_mm",
    "bin_grid",
    "cells_for",
    "detect_region",
    "item_from_depth",
    "item_shape_from_depth",
    "item_from_mask",
    "item_from_mm",
    "observation",
    "parse_grid",
    "parse_region",
]
