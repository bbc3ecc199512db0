"""Perception end to end on the synthetic camera: random scenes, cell accuracy, and whole
episodes where the policy sees only depth frames (``deeppack demo``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..generators import GuillotineCut, make_generator
from ..types import ActionCodec
from .camera import Box, DepthCamera, Scene
from .depth import Calibration, GridReading, observation, parse_grid
from .errors import VisionError
from .item import item_from_depth

HEIGHTS_MM = (60.0, 150.0)
"""Box heights are drawn uniformly from this range."""


def random_scene(
    rng: np.random.Generator,
    grid: object = (6, 6),
    bin_mm: tuple[float, float] = (600.0, 600.0),
    keep: float = 0.5,
    offset_mm: float = 0.0,
    yaw_deg: float = 0.0,
    heights_mm: tuple[float, float] = HEIGHTS_MM,
) -> Scene:
    """Boxes on a random guillotine cut of the grid, each piece kept with probability ``keep``;
    ``offset_mm`` / ``yaw_deg`` move and turn each box by up to that much (misalignment)."""
    W, H = parse_grid(grid)
    seq = GuillotineCut()(rng, W, H)
    assert seq.solution is not None
    placements = [
        (r, c, w, h)
        for (w, h), (r, c) in zip(seq.items, seq.solution, strict=True)
        if rng.random() < keep
    ]
    return Scene.from_placements(
        placements, (W, H), bin_mm, heights_mm, rng, offset_mm=offset_mm, yaw_deg=yaw_deg
    )


@dataclass
class Accuracy:
    """Cell-level agreement between the perceived and the true grid over many scenes."""

    cells: int = 0
    """Cells compared."""
    correct: int = 0
    """Cells read right."""
    false_free: int = 0
    """Occupied cells read as free (a placement there would collide)."""
    false_free_deep: int = 0
    """Of those, cells a box reaches into by more than ``deep_mm``."""
    false_occupied: int = 0
    """Free cells read as occupied or unknown (space wasted)."""
    exact: int = 0
    """Scenes whose whole grid was read right."""
    scenes: int = 0
    """Scenes compared."""

    @property
    def cell_accuracy(self) -> float:
        """Fraction of cells read right."""
        return self.correct / max(self.cells, 1)

    def add(self, seen: np.ndarray, truth: np.ndarray, deep: np.ndarray | None = None) -> None:
        """Count one scene; ``deep`` is the true grid counting only deeper intrusions."""
        self.cells += truth.size
        if deep is not None:
            self.false_free_deep += int(((seen == 1) & (deep == 0)).sum())
        self.correct += int((seen == truth).sum())
        self.false_free += int(((seen == 1) & (truth == 0)).sum())
        self.false_occupied += int(((seen == 0) & (truth == 1)).sum())
        self.exact += int((seen == truth).all())
        self.scenes += 1


def measure(
    camera: DepthCamera,
    n_scenes: int = 20,
    grid: object = (6, 6),
    bin_mm: tuple[float, float] = (600.0, 600.0),
    offset_mm: float = 0.0,
    yaw_deg: float = 0.0,
    seed: int = 0,
    detect: bool = True,
    reference_frames: int = 5,
    deep_mm: float = 3.0,
    focal_px: float | None = None,
    **read_kwargs: Any,
) -> Accuracy:
    """Cell accuracy of :meth:`Calibration.read` on ``n_scenes`` random scenes.

    The calibration uses the median of ``reference_frames`` empty-bin frames from the same
    camera; ``detect=False`` gives it the exact floor corners instead of detecting them.
    ``false_free_deep`` counts the missed cells that a box reaches into by more than
    ``deep_mm`` (shallower ones are below the default ``edge_px`` resolution).
    """
    rng = np.random.default_rng(seed)
    empty = Scene(bin_mm, [])
    region = None if detect else camera.floor_corners(empty)
    refs = np.stack([camera.render(empty, rng) for _ in range(reference_frames)])
    cal = Calibration(refs, grid, region=region, bin_mm=bin_mm, focal_px=focal_px)
    acc = Accuracy()
    for _ in range(n_scenes):
        scene = random_scene(rng, grid, bin_mm, offset_mm=offset_mm, yaw_deg=yaw_deg)
        reading = cal.read(camera.render(scene, rng), **read_kwargs)
        acc.add(reading.free, scene.true_grid(grid), scene.true_grid(grid, margin_mm=deep_mm))
    return acc


@dataclass
class Step:
    """One item of a camera episode."""

    item: tuple[int, int]
    """The true item, in cells."""
    item_seen: tuple[int, int] | None
    """What the camera measured (``None``: not measurable, the policy skipped)."""
    free_true: np.ndarray
    """``(H, W)`` uint8, the bin before this step as it really was."""
    reading: GridReading
    """The bin before this step as the camera saw it."""
    action: int
    """The policy's action, on the perceived observation."""
    placement: dict[str, int] | None
    """What the env placed (``None``: skip or invalid)."""
    invalid: bool
    """The action was infeasible in the real bin (a perception error)."""
    bin_depth: np.ndarray = field(repr=False)
    """The bin's depth frame the policy's grid came from."""
    item_depth: np.ndarray = field(repr=False)
    """The item's depth frame."""


@dataclass
class CameraEpisode:
    """An episode packed from depth frames, with its calibration."""

    calibration: Calibration
    steps: list[Step]
    pe: float
    """Packing efficiency of the real bin at the end."""
    final_depth: np.ndarray = field(repr=False)
    """The bin's depth frame after the last step."""
    final_free: np.ndarray = field(repr=False)
    """The real bin after the last step."""


def run_episode(
    policy: Any,
    items: Sequence[tuple[int, int]] | None = None,
    camera: DepthCamera | None = None,
    grid: object = (6, 6),
    bin_mm: tuple[float, float] = (600.0, 600.0),
    generator: str = "cut",
    seed: int = 0,
    offset_mm: float = 0.0,
    yaw_deg: float = 0.0,
    max_steps: int | None = None,
    reference_frames: int = 5,
) -> CameraEpisode:
    """Pack one sequence where the policy sees only what the camera sees.

    Each step renders the bin and the item (alone, centred in an empty bin), perceives both,
    asks ``policy.act(obs, mask)`` and plays the action in a :class:`~deeppack.env.DeepPackEnv`
    holding the true bin; a placed item becomes a box of random height (moved and turned by up
    to ``offset_mm`` / ``yaw_deg``) in the rendered scene. The calibration uses the median of
    ``reference_frames`` frames of the empty bin.
    """
    from ..env import DeepPackEnv
    from ..evaluate import run_episode as run

    W, H = parse_grid(grid)
    camera = camera or DepthCamera()
    rng = np.random.default_rng(seed)
    if items is None:
        items = make_generator(generator)(rng, W, H).items
    env = DeepPackEnv(W, H, generator=generator)
    cw, ch = bin_mm[0] / W, bin_mm[1] / H
    scene = Scene(bin_mm, [])
    refs = np.stack([camera.render(scene, rng) for _ in range(reference_frames)])
    cal = Calibration(refs, (W, H), bin_mm=bin_mm)
    steps: list[Step] = []
    frame: dict[str, Any] = {}  # what observe() saw, for on_step()

    def observe(_obs: np.ndarray, info: dict) -> tuple[np.ndarray, np.ndarray] | None:
        item = info["item"]
        height = float(rng.uniform(*HEIGHTS_MM))
        item_scene = Scene(
            bin_mm, [Box(bin_mm[0] / 2, bin_mm[1] / 2, item[0] * cw, item[1] * ch, height)]
        )
        bin_depth = camera.render(scene, rng)
        item_depth = camera.render(item_scene, rng)
        reading = cal.read(bin_depth)
        frame.update(item=item, height=height, free=env.free, reading=reading, seen=None)
        frame.update(bin_depth=bin_depth, item_depth=item_depth)
        try:
            frame["seen"] = item_from_depth(item_depth, cal)
            return observation(reading.free, frame["seen"])
        except VisionError:
            return None

    def on_step(action: int, info: dict) -> None:
        p = info["placement"]  # fixed keys; Step keeps {row, col, width, height} or None
        placement = {k: p[k] for k in ("row", "col", "width", "height")} if p["placed"] else None
        if placement is not None:
            r, c, w, h = (placement[k] for k in ("row", "col", "width", "height"))
            dx, dy = rng.uniform(-offset_mm, offset_mm, 2) if offset_mm else (0.0, 0.0)
            yaw = float(rng.uniform(-yaw_deg, yaw_deg)) if yaw_deg else 0.0
            x, y = (c + w / 2) * cw + dx, (r + h / 2) * ch + dy
            scene.boxes.append(Box(x, y, w * cw, h * ch, frame["height"], yaw))
        invalid = placement is None and action != env.codec.skip
        f = frame
        seen_item = (f["item"], f["seen"], f["free"], f["reading"])
        steps.append(Step(*seen_item, action, placement, invalid, f["bin_depth"], f["item_depth"]))

    run(env, policy, items, seed, observe=observe, on_step=on_step, max_steps=max_steps)
    return CameraEpisode(cal, steps, env.pe, camera.render(scene, rng), env.free)


def decode(action: int, grid: tuple[int, int]) -> tuple[int, int] | None:
    """``(row, col)`` of an action, ``None`` for skip."""
    return ActionCodec(*grid).decode(action)
