"""The env seen through the synthetic depth camera, for training and evaluating with sensor noise.

:class:`CameraObservation` wraps a :class:`~deeppack.env.DeepPackEnv`: after every reset and
step it renders the true bin (a box of random height on every placed item) and the incoming
item, perceives both with :class:`~deeppack.vision.depth.Calibration`, and hands the policy the
perceived observation and action mask instead of the true ones. The env still holds the true
bin: an action that the camera thought feasible but is not follows the env's invalid-action
rule. ``info`` keeps the truth under ``true_observation`` and ``true_action_mask``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .. import grid as G
from .camera import Box, DepthCamera, Scene
from .depth import Calibration, observation
from .errors import VisionError
from .item import item_from_depth


class CameraObservation(gym.Wrapper):
    """Observations and masks from depth frames of the env's bin.

    Args:
        env: a ``DeepPackEnv`` (stacked layout), or a wrapper of one.
        camera: the sensor; default 2.5 bin widths above the floor, 1 mm noise, 1 % dropouts,
            160 x 120 pixels up to 6 cells a side, 320 x 240 up to 12, else 640 x 480.
        cell_mm: a cell's side in mm (default 100).
        heights_mm: box heights are drawn uniformly from this range.
        offset_mm, yaw_deg: each box lands moved / turned by up to this much.
        read_kwargs: passed to :meth:`Calibration.read` (``threshold_mm``, ``edge_px``, ...).
    """

    def __init__(
        self,
        env: gym.Env,
        camera: DepthCamera | None = None,
        cell_mm: float = 100.0,
        heights_mm: tuple[float, float] = (60.0, 150.0),
        offset_mm: float = 0.0,
        yaw_deg: float = 0.0,
        read_kwargs: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(env)
        base = env.unwrapped
        if getattr(base, "layout", "stacked") != "stacked":
            raise VisionError("CameraObservation needs the env's stacked (2, H, W) layout")
        self.W, self.H = int(base.width), int(base.height)
        self.bin_mm = (cell_mm * self.W, cell_mm * self.H)
        side = max(self.W, self.H)
        res = (160, 120) if side <= 6 else (320, 240) if side <= 12 else (640, 480)
        self.camera = camera or DepthCamera(resolution=res, height_mm=2.5 * max(self.bin_mm))
        self.heights_mm = heights_mm
        self.offset_mm, self.yaw_deg = offset_mm, yaw_deg
        self.read_kwargs = dict(read_kwargs or {})
        empty = Scene(self.bin_mm, [])
        self.calibration = Calibration(
            self.camera.render(empty, rng=12345), (self.W, self.H), bin_mm=self.bin_mm
        )
        self.scene = empty
        self._rng = np.random.default_rng()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the env and the rendered scene; ``seed`` also seeds the camera's noise."""
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.scene = Scene(self.bin_mm, [])
        return self._perceive(obs, info)

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Step the true env, put the placed box in the scene, return what the camera sees."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        p = info["placement"]
        if p["placed"]:
            cw, ch = self.bin_mm[0] / self.W, self.bin_mm[1] / self.H
            dx, dy = self._rng.uniform(-self.offset_mm, self.offset_mm, 2)
            yaw = float(self._rng.uniform(-self.yaw_deg, self.yaw_deg))
            self.scene.boxes.append(
                Box(
                    (p["col"] + p["width"] / 2) * cw + dx,
                    (p["row"] + p["height"] / 2) * ch + dy,
                    p["width"] * cw,
                    p["height"] * ch,
                    float(self._rng.uniform(*self.heights_mm)),
                    yaw,
                )
            )
        obs, info = self._perceive(obs, info)
        return obs, reward, terminated, truncated, info

    def _perceive(
        self, true_obs: np.ndarray, info: dict[str, Any]
    ) -> tuple[np.ndarray, dict[str, Any]]:
        info = dict(info)
        info["true_observation"] = true_obs
        info["true_action_mask"] = info["action_mask"]
        reading = self.calibration.read(
            self.camera.render(self.scene, self._rng), **self.read_kwargs
        )
        item = self.env.unwrapped.current_item
        seen: tuple[int, int] | None = None
        if item is not None:
            cw, ch = self.bin_mm[0] / self.W, self.bin_mm[1] / self.H
            box = Box(
                self.bin_mm[0] / 2,
                self.bin_mm[1] / 2,
                item[0] * cw,
                item[1] * ch,
                float(self._rng.uniform(*self.heights_mm)),
            )
            frame = self.camera.render(Scene(self.bin_mm, [box]), self._rng)
            try:
                seen = item_from_depth(frame, self.calibration)
            except VisionError:
                seen = None
        if seen is None:  # no item, or none measurable: only skip
            obs = np.stack([reading.free, G.item_image(0, 0, self.W, self.H)])
            mask = np.zeros(self.W * self.H + 1, dtype=np.int8)
            mask[-1] = 1
        else:
            obs, mask = observation(reading.free, seen)
        info["action_mask"] = mask
        info["perception"] = {
            "item_seen": seen,
            "unknown_cells": int(reading.unknown.sum()),
            "cells_wrong": int((reading.free != true_obs[0]).sum()),
        }
        return obs, info
