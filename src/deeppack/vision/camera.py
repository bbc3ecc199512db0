"""A synthetic overhead depth camera: boxes in a bin rendered to a depth frame.

World coordinates, in millimetres: the bin's floor is ``X in [0, W]``, ``Y in [0, H]`` at
``Z = 0``, ``X`` along the grid's columns, ``Y`` along its rows (row 0 at ``Y = 0``), ``Z`` up.
Around the floor the bin's walls and rim stand ``wall_mm`` high (the region detector looks for
them). The camera is a pinhole above the bin looking down; a frame holds each pixel's depth along
the optical axis in mm (``NaN`` = dropout), whole millimetres by default, as a 16-bit sensor gives.

Used by the tests (perception end to end), ``deeppack demo`` and the noise table.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .depth import parse_grid
from .errors import VisionError, show


@dataclass(frozen=True)
class Box:
    """A box standing on the bin's floor."""

    x_mm: float
    """Centre of its footprint along the bin's width (columns)."""
    y_mm: float
    """Centre of its footprint along the bin's height (rows)."""
    width_mm: float
    """Extent along ``X`` before ``yaw_deg``."""
    length_mm: float
    """Extent along ``Y`` before ``yaw_deg``."""
    height_mm: float
    """How far its top stands above the floor."""
    yaw_deg: float = 0.0
    """Rotation about the vertical axis (0 = sides along the grid)."""


@dataclass
class Scene:
    """A bin and the boxes in it."""

    bin_mm: tuple[float, float] = (600.0, 600.0)
    """The floor's ``(width, height)`` in mm."""
    boxes: list[Box] = field(default_factory=list)
    """The boxes standing on the floor."""
    wall_mm: float = 80.0
    """Height of the bin's walls and surroundings above its floor."""

    @classmethod
    def from_placements(
        cls,
        placements: Sequence[tuple[int, int, int, int]],
        grid: object = (6, 6),
        bin_mm: tuple[float, float] = (600.0, 600.0),
        heights_mm: float | Sequence[float] | tuple[float, float] = (60.0, 150.0),
        rng: np.random.Generator | int | None = None,
        offset_mm: float = 0.0,
        yaw_deg: float = 0.0,
        gap_mm: float = 0.0,
    ) -> Scene:
        """Boxes filling grid placements ``(row, col, width, height)`` (cells).

        Args:
            heights_mm: one height, a ``(low, high)`` range drawn uniformly, or one per box.
            offset_mm: each box's centre moves by up to this much along ``X`` and ``Y``.
            yaw_deg: each box turns by up to this much.
            gap_mm: each box is this much smaller than its cells along each side.
        """
        rng = np.random.default_rng(rng)
        gw, gh = parse_grid(grid)
        cw, ch = bin_mm[0] / gw, bin_mm[1] / gh
        n = len(placements)
        hs = np.atleast_1d(np.asarray(heights_mm, dtype=float))
        if hs.size == 1:
            hs = np.full(n, hs[0])
        elif hs.size == 2 and n != 2:
            hs = rng.uniform(hs[0], hs[1], n)
        elif hs.size != n:
            raise VisionError(f"heights_mm: {hs.size} heights for {n} boxes")
        boxes = []
        for k, (r, c, w, h) in enumerate(placements):
            dx, dy = rng.uniform(-offset_mm, offset_mm, 2) if offset_mm else (0.0, 0.0)
            yaw = float(rng.uniform(-yaw_deg, yaw_deg)) if yaw_deg else 0.0
            boxes.append(
                Box(
                    (c + w / 2) * cw + dx,
                    (r + h / 2) * ch + dy,
                    w * cw - 2 * gap_mm,
                    h * ch - 2 * gap_mm,
                    float(hs[k]),
                    yaw,
                )
            )
        return cls(bin_mm=(float(bin_mm[0]), float(bin_mm[1])), boxes=boxes)

    def true_grid(self, grid: object = (6, 6), margin_mm: float = 0.0) -> np.ndarray:
        """The grid a perfect sensor would give: ``(H, W)`` uint8, 1 = free.

        A cell is occupied when a box footprint overlaps it with positive area (exactly, by
        separating axes), so aligned boxes mark exactly their cells and any intrusion counts;
        with ``margin_mm``, only footprints reaching more than that into the cell count.
        """
        gw, gh = parse_grid(grid)
        cw, ch = self.bin_mm[0] / gw, self.bin_mm[1] / gh
        free = np.ones((gh, gw), dtype=np.uint8)
        eps = 1e-9
        for b in self.boxes:
            poly = _footprint(b)  # (4, 2)
            axes = [np.array([1.0, 0.0]), np.array([0.0, 1.0])]
            a = math.radians(b.yaw_deg)
            axes += [np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])]
            for r in range(gh):
                for c in range(gw):
                    x0, y0 = c * cw + margin_mm, r * ch + margin_mm
                    x1, y1 = (c + 1) * cw - margin_mm, (r + 1) * ch - margin_mm
                    cell = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
                    if all(
                        min((poly @ ax).max(), (cell @ ax).max())
                        - max((poly @ ax).min(), (cell @ ax).min())
                        > eps
                        for ax in axes
                    ):
                        free[r, c] = 0
        return free


def _footprint(b: Box) -> np.ndarray:
    """A box's footprint corners, ``(4, 2)`` mm."""
    a = math.radians(b.yaw_deg)
    ca, sa = math.cos(a), math.sin(a)
    hw, hl = b.width_mm / 2, b.length_mm / 2
    return np.array(
        [
            [b.x_mm + ca * px - sa * py, b.y_mm + sa * px + ca * py]
            for px, py in ((-hw, -hl), (hw, -hl), (hw, hl), (-hw, hl))
        ]
    )


@dataclass
class DepthCamera:
    """A pinhole depth camera above the bin's centre, looking down.

    The defaults are a clean, level sensor: the perception recovers aligned boxes exactly.
    """

    resolution: tuple[int, int] = (640, 480)
    """``(cols, rows)`` in pixels."""
    fov_deg: float = 45.0
    """Horizontal field of view."""
    height_mm: float = 1500.0
    """The camera centre's height above the bin's floor."""
    noise_mm: float = 1.0
    """Standard deviation of Gaussian depth noise."""
    dropout: float = 0.01
    """Fraction of pixels with no reading (``NaN``), uniformly at random."""
    tilt_deg: float = 0.0
    """Tilt of the optical axis away from vertical."""
    tilt_azimuth_deg: float = 30.0
    """Direction of the tilt, from the ``X`` axis towards ``Y``."""
    offset_mm: tuple[float, float] = (0.0, 0.0)
    """The camera centre's ``(X, Y)`` offset from above the bin's centre."""
    quantize_mm: float = 1.0
    """Depth resolution (0 = none)."""
    flying_pixels: float = 0.0
    """Fraction of pixels on a depth edge (a 4-neighbour over 20 mm away) that read a random
    mix of the two depths, as time-of-flight sensors do at object borders."""

    def _pose(self, scene: Scene) -> tuple[np.ndarray, np.ndarray, float]:
        cols, rows = self.resolution
        f = (cols / 2) / math.tan(math.radians(self.fov_deg) / 2)
        axis = np.array(
            [
                math.cos(math.radians(self.tilt_azimuth_deg)),
                math.sin(math.radians(self.tilt_azimuth_deg)),
                0.0,
            ]
        )
        th = math.radians(self.tilt_deg)
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        tilt = np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * (K @ K)
        R = tilt @ np.diag([1.0, 1.0, -1.0])  # columns: camera x, y, z axes in the world
        C0 = np.array(
            [
                scene.bin_mm[0] / 2 + self.offset_mm[0],
                scene.bin_mm[1] / 2 + self.offset_mm[1],
                self.height_mm,
            ]
        )
        return R, C0, f

    @property
    def focal_px(self) -> float:
        """Focal length in pixels (the principal point is the image centre)."""
        return (self.resolution[0] / 2) / math.tan(math.radians(self.fov_deg) / 2)

    def project(self, scene: Scene, points: np.ndarray) -> np.ndarray:
        """Image ``(x, y)`` of world points ``(N, 3)`` mm: ``(N, 2)`` float."""
        R, C0, f = self._pose(scene)
        cols, rows = self.resolution
        c = (np.asarray(points, dtype=float) - C0) @ R  # camera coordinates
        return np.stack([f * c[:, 0] / c[:, 2] + cols / 2, f * c[:, 1] / c[:, 2] + rows / 2], 1)

    def floor_corners(self, scene: Scene) -> np.ndarray:
        """The floor's corners in the image, ``(4, 2)`` (TL, TR, BR, BL): the exact region."""
        W, H = scene.bin_mm
        return self.project(scene, np.array([[0, 0, 0], [W, 0, 0], [W, H, 0], [0, H, 0]]))

    def nadir_pixel(self, scene: Scene) -> tuple[float, float]:
        """Image ``(x, y)`` of the floor point straight below the camera."""
        _R, C0, _f = self._pose(scene)
        x, y = self.project(scene, np.array([[C0[0], C0[1], 0.0]]))[0]
        return float(x), float(y)

    def render(
        self, scene: Scene, rng: np.random.Generator | int | None = None, clean: bool = False
    ) -> np.ndarray:
        """A depth frame: ``(rows, cols)`` float32 mm, ``NaN`` where a pixel dropped out.

        ``clean=True`` leaves out noise, dropouts and quantization (the exact geometry).
        """
        cols, rows = self.resolution
        if not (isinstance(cols, int) and isinstance(rows, int) and cols >= 2 and rows >= 2):
            raise VisionError(f"resolution must be two ints >= 2, got {show(self.resolution)}")
        R, C0, f = self._pose(scene)
        yy, xx = np.mgrid[0:rows, 0:cols]
        dc = np.stack(
            [(xx + 0.5 - cols / 2) / f, (yy + 0.5 - rows / 2) / f, np.ones((rows, cols))], -1
        )
        D = dc @ R.T  # (rows, cols, 3) world directions; camera z component 1 => s = depth
        W, H = scene.bin_mm
        with np.errstate(divide="ignore", invalid="ignore"):
            down = -D[..., 2]
            s_rim = (C0[2] - scene.wall_mm) / down
            qx, qy = C0[0] + s_rim * D[..., 0], C0[1] + s_rim * D[..., 1]
            opening = (qx >= 0) & (qx <= W) & (qy >= 0) & (qy <= H) & (down > 0)
            s_floor = C0[2] / down
            ex = np.maximum((0 - C0[0]) / D[..., 0], (W - C0[0]) / D[..., 0])
            ey = np.maximum((0 - C0[1]) / D[..., 1], (H - C0[1]) / D[..., 1])
            s_exit = np.minimum(ex, ey)
            depth = np.where(opening, np.minimum(s_floor, s_exit), s_rim)
            depth = np.where(down > 0, depth, np.inf)
            for b in scene.boxes:
                self._draw_box(b, scene, C0, D, depth)
        depth = depth.astype(np.float32)
        if clean:
            return depth
        gen = np.random.default_rng(rng)
        if self.flying_pixels > 0:
            depth = self._fly(depth, gen)
        if self.noise_mm > 0:
            depth += gen.normal(0.0, self.noise_mm, depth.shape).astype(np.float32)
        if self.quantize_mm > 0:
            depth = np.rint(depth / self.quantize_mm) * self.quantize_mm
        if self.dropout > 0:
            depth[gen.random(depth.shape) < self.dropout] = np.nan
        depth[~np.isfinite(depth) | (depth <= 0)] = np.nan
        return depth.astype(np.float32)

    def _fly(self, depth: np.ndarray, gen: np.random.Generator) -> np.ndarray:
        """Mix edge pixels with their farthest-differing 4-neighbour."""
        d = np.where(np.isfinite(depth), depth, 0.0)
        pad = np.pad(d, 1, mode="edge")
        neigh = np.stack([pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]])
        k = np.abs(neigh - d).argmax(axis=0)
        other = np.take_along_axis(neigh, k[None], 0)[0]
        edge = (np.abs(other - d) > 20.0) & (gen.random(d.shape) < self.flying_pixels)
        a = gen.random(d.shape)
        out = depth.copy()
        out[edge] = (a * d + (1 - a) * other)[edge]
        return out

    def _draw_box(
        self, b: Box, scene: Scene, C0: np.ndarray, D: np.ndarray, depth: np.ndarray
    ) -> None:
        a = math.radians(b.yaw_deg)
        ca, sa = math.cos(a), math.sin(a)
        hw, hl = b.width_mm / 2, b.length_mm / 2
        corners = np.array(
            [
                [b.x_mm + ca * px - sa * py, b.y_mm + sa * px + ca * py, z]
                for px in (-hw, hw)
                for py in (-hl, hl)
                for z in (0.0, b.height_mm)
            ]
        )
        rows, cols = depth.shape
        pix = self.project(scene, corners)
        x0, y0 = np.floor(pix.min(axis=0)).astype(int) - 1
        x1, y1 = np.ceil(pix.max(axis=0)).astype(int) + 2
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, cols), min(y1, rows)
        if x0 >= x1 or y0 >= y1:
            return
        d = D[y0:y1, x0:x1]
        # Ray in the box's frame: origin o, direction (dx, dy, dz).
        ox, oy = C0[0] - b.x_mm, C0[1] - b.y_mm
        lox, loy = ca * ox + sa * oy, -sa * ox + ca * oy
        ldx, ldy = ca * d[..., 0] + sa * d[..., 1], -sa * d[..., 0] + ca * d[..., 1]
        near = np.full(d.shape[:2], -np.inf)
        far = np.full(d.shape[:2], np.inf)
        for o, dd, lo, hi in (
            (lox, ldx, -hw, hw),
            (loy, ldy, -hl, hl),
            (C0[2], d[..., 2], 0.0, b.height_mm),
        ):
            t1, t2 = (lo - o) / dd, (hi - o) / dd
            near = np.maximum(near, np.minimum(t1, t2))
            far = np.minimum(far, np.maximum(t1, t2))
        hit = (near <= far) & (far > 0)
        block = depth[y0:y1, x0:x1]
        block[hit] = np.minimum(block[hit], near[hit])
