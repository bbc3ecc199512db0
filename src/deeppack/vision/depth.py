"""The bin's grid from an overhead depth frame.

Conventions (on top of :mod:`deeppack.grid`'s):

- A depth frame is ``(rows, cols)`` in **millimetres** along the camera's optical axis, float32,
  ``NaN`` where the sensor gave nothing (0, NaN and inf on input all mean *missing*).
- Image coordinates are continuous ``(x, y)``: pixel ``(row i, col j)`` covers
  ``[j, j+1) x [i, i+1)``, its centre is ``(j + 0.5, i + 0.5)``.
- The bin's **region** is its floor's four corners in the image, in the order top-left,
  top-right, bottom-right, bottom-left of the bin grid (grid row 0 is the top edge, column 0
  the left edge). A rectangle ``(x0, y0, x1, y1)`` is the axis-aligned special case.
- Bin coordinates ``(u, v)`` are in cells: ``u`` along columns ``0..W``, ``v`` along rows
  ``0..H``; the image maps to them by the homography the four corners define, which is exact
  for points on the floor under any pinhole camera pose.

The rule (:meth:`Calibration.read`):

1. A pixel is **occupied** when it stands more than ``threshold_mm`` above the floor, that is
   ``reference - depth > threshold_mm``, where ``reference`` is the empty bin's depth at that
   pixel: a plane fitted to the reference frame plus its residual smoothed over a few pixels,
   which also fills the reference's holes (several empty frames can be given; their per-pixel
   median is used).
2. An occupied pixel is moved to where it stands on the floor (parallax correction): a point at
   depth ``d`` on the ray that meets the floor at depth ``r`` lies the fraction ``t = d / r`` of
   the way from the camera, so its foot is ``nadir + t * (floor point - nadir)`` in bin
   coordinates, ``nadir`` being the floor point straight below the camera (by default the
   image centre's floor point, exact for a camera looking straight down; ``nadir_px`` gives
   it, ``focal_px`` finds it from the floor's tilt). Without this step a box's top and sides
   would spill into the cells around it. (Optionally, ``flying_mm`` first drops pixels that
   mix two surfaces at an edge.)
3. Occupied pixels whose foot lies within ``edge_px`` pixels (measured on the floor, default
   1.5) of a cell boundary are not counted (they are as likely to belong to the neighbour:
   the region's corners are known to about a pixel, and box walls and the bin's own walls
   stand right on boundaries). So "any part" means any part reaching more than about 1.5
   pixels into a cell (3 mm for a 600 mm bin seen 310 pixels wide). A cell is **occupied**
   when the occupied pixels counted for it exceed the fraction ``occupied_fraction`` of its
   pixels; the default 0 is the paper's "any part".
4. **Missing depth.** A cell whose valid pixels are fewer than ``min_valid`` of its pixels and
   which has no occupied reading is **unknown**: it is reported as occupied (never offered to
   the policy, for safety) and flagged in :attr:`GridReading.unknown`. A frame with no valid
   pixel in the region is an error.

Limits: a cell is read from what the camera sees of it; one hidden entirely behind a taller
neighbour (seen at a slant near the image border) would read free, though a box standing there
would show over the neighbour unless it is much lower. Region detection needs walls at least
``rim_mm`` high all round and the floor under the image centre; otherwise give the corners.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from .. import grid as G
from ..types import ActionCodec
from .errors import VisionError, real, show

DEFAULT_THRESHOLD_MM = 15.0
"""Height above the floor (mm) from which a pixel counts as occupied."""
DEFAULT_OCCUPIED_FRACTION = 0.0
"""A cell is occupied when more than this fraction of its pixels is (0 = any part)."""
DEFAULT_MIN_VALID = 0.5
"""A cell with fewer valid pixels than this fraction (and no occupied reading) is unknown."""
DEFAULT_EDGE_PX = 1.5
"""Occupied feet this close to a cell boundary (in pixels on the floor) are not counted."""
DEFAULT_RIM_MM = 30.0
"""Region detection: the bin's walls stand at least this much above its floor."""
MIN_PIXELS_PER_CELL = 4


class GridReading(NamedTuple):
    """What the camera says about the bin."""

    free: np.ndarray
    """``(H, W)`` uint8, 1 = free, 0 = occupied or unknown: the env's channel 0."""
    unknown: np.ndarray
    """``(H, W)`` bool, cells with too few valid pixels (reported as occupied in ``free``)."""
    occupied_fraction: np.ndarray
    """``(H, W)`` float32, occupied pixels counted for the cell over its pixels (clipped to 1)."""
    valid_fraction: np.ndarray
    """``(H, W)`` float32, fraction of the cell's pixels with a depth reading."""


def as_depth_mm(depth: object, units: str = "mm", name: str = "depth") -> np.ndarray:
    """Validate a depth frame: ``(rows, cols)`` float32 mm, ``NaN`` where missing.

    Args:
        depth: a 2-D array of integers or floats (0, NaN and inf mean missing).
        units: ``"mm"`` or ``"m"`` (multiplied by 1000).
        name: what to call it in error messages.

    Raises:
        VisionError: not 2-D, fewer than 2 x 2 pixels, not numeric, or negative depth.
    """
    if units not in ("mm", "m"):
        raise VisionError(f"units must be 'mm' or 'm', got {show(units)}")
    try:
        arr = np.asarray(depth)
    except (ValueError, TypeError) as exc:
        raise VisionError(f"{name} is not an array ({exc})") from None
    if arr.dtype == bool or not (
        np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)
    ):
        raise VisionError(f"{name} must hold integers or floats, got dtype {arr.dtype}")
    if arr.ndim != 2:
        hint = ""
        if arr.ndim == 3 and arr.shape[-1] in (3, 4):
            hint = " (this looks like a colour image; a depth image has one channel)"
        raise VisionError(f"{name} must be a 2-D (rows, cols) image, got shape {arr.shape}{hint}")
    if arr.shape[0] < 2 or arr.shape[1] < 2:
        raise VisionError(f"{name} must be at least 2 x 2 pixels, got shape {arr.shape}")
    if np.issubdtype(arr.dtype, np.unsignedinteger):  # a PNG's: never negative, always finite
        out = arr.astype(np.float32)
        if units == "m":
            out *= 1000.0
        out[arr == 0] = np.nan
        return out
    with np.errstate(invalid="ignore", over="ignore"):
        out = arr.astype(np.float32)
        if units == "m":
            out *= 1000.0
        bad = ~np.isfinite(out) | (out == 0)
        if (out[~bad] < 0).any():
            raise VisionError(f"{name} has negative depth values")
    out[bad] = np.nan
    return out


def _ndim(x: object) -> int:
    """``np.ndim`` that answers -1 for what numpy cannot make an array of (ragged lists)."""
    try:
        return int(np.ndim(x))
    except (TypeError, ValueError):
        return -1


def parse_grid(spec: object) -> tuple[int, int]:
    """A grid size ``"WxH"`` (or ``(W, H)``, or one int for a square) as ``(width, height)``."""

    def whole(v: object) -> int:
        if isinstance(v, bool | np.bool_):
            raise TypeError
        if isinstance(v, int | np.integer):
            return int(v)
        if isinstance(v, float | np.floating) and float(v).is_integer():
            return int(v)
        raise TypeError

    try:
        if isinstance(spec, str):
            parts = spec.lower().replace("×", "x").split("x")
            vals = [int(p) for p in parts]
            if len(vals) == 1:
                vals = vals * 2
        elif isinstance(spec, int | np.integer) and not isinstance(spec, bool | np.bool_):
            vals = [int(spec)] * 2
        elif isinstance(spec, list | tuple | np.ndarray) and np.ndim(spec) == 1:
            vals = [whole(v) for v in spec]
        else:
            raise TypeError
    except (TypeError, ValueError, OverflowError):
        raise VisionError(f"grid must be 'WxH' like '6x6', got {show(spec)}") from None
    if len(vals) != 2 or not all(1 <= v <= 256 for v in vals):
        raise VisionError(f"grid must be 'WxH' with sizes 1..256, got {show(spec)}")
    return vals[0], vals[1]


def _homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The 3x3 projective map taking the four points ``src`` to ``dst`` (both ``(4, 2)``)."""
    A = np.zeros((8, 8))
    b = np.zeros(8)
    for k, ((x, y), (u, v)) in enumerate(zip(src, dst, strict=True)):
        A[2 * k] = [x, y, 1, 0, 0, 0, -u * x, -u * y]
        A[2 * k + 1] = [0, 0, 0, x, y, 1, -v * x, -v * y]
        b[2 * k], b[2 * k + 1] = u, v
    try:
        h = np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        raise VisionError("the region's corners are degenerate (three on a line?)") from None
    return np.append(h, 1.0).reshape(3, 3)


def _apply(Hm: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w = Hm[2, 0] * x + Hm[2, 1] * y + Hm[2, 2]
    return (
        (Hm[0, 0] * x + Hm[0, 1] * y + Hm[0, 2]) / w,
        (Hm[1, 0] * x + Hm[1, 1] * y + Hm[1, 2]) / w,
    )


def parse_region(region: object, image_shape: tuple[int, int]) -> np.ndarray:
    """Validate a region: ``(4, 2)`` float64 corners (TL, TR, BR, BL) as ``(x, y)`` pixels.

    Accepts four ``(x, y)`` corners or a rectangle ``(x0, y0, x1, y1)`` (pixel edges).

    Raises:
        VisionError: wrong shape, not finite, outside the image, or not a convex quadrilateral.
    """
    try:
        arr = np.asarray(region, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise VisionError(
            f"region must be 4 (x, y) corners or (x0, y0, x1, y1), got {show(region)}"
        ) from None
    if arr.shape == (4,):
        x0, y0, x1, y1 = arr
        arr = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    if arr.shape != (4, 2):
        raise VisionError(
            f"region must be 4 (x, y) corners or (x0, y0, x1, y1), got shape {arr.shape}"
        )
    if not np.isfinite(arr).all():
        raise VisionError("region corners must be finite numbers")
    rows, cols = image_shape
    eps = 1e-6
    outside = (arr[:, 0] < -eps) | (arr[:, 0] > cols + eps)
    outside |= (arr[:, 1] < -eps) | (arr[:, 1] > rows + eps)
    if outside.any():
        k = int(np.flatnonzero(outside)[0])
        raise VisionError(
            f"region corner ({arr[k, 0]:g}, {arr[k, 1]:g}) is outside the {cols} x {rows} image"
        )
    edges = np.roll(arr, -1, axis=0) - arr
    cross = (
        edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1]
        - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    )
    if not ((cross > eps).all() or (cross < -eps).all()):
        raise VisionError("region corners must form a convex quadrilateral (TL, TR, BR, BL)")
    return arr


def _plane_fit(
    x: np.ndarray, y: np.ndarray, z: np.ndarray
) -> tuple[float, float, float]:  # z ~ a x + b y + c
    A = np.stack([x, y, np.ones_like(x)], axis=1).astype(np.float64)
    coef, *_ = np.linalg.lstsq(A, z.astype(np.float64), rcond=None)
    return float(coef[0]), float(coef[1]), float(coef[2])


def detect_region(reference: object, rim_mm: float = DEFAULT_RIM_MM) -> np.ndarray:
    """Find the bin's floor in an empty-bin depth frame; its ``(4, 2)`` corners (TL, TR, BR, BL).

    The floor is the connected set of pixels around the image centre that lie near a plane
    fitted to them (grown from the centre's median depth within ``rim_mm / 2``, then kept
    within five robust noise widths, at least 2 mm); its corners are its extreme pixels along
    ``x + y`` and ``x - y``. Needs walls (or a rim) at
    least ``rim_mm`` above the floor all round, and the floor under the image centre.
    """
    from scipy import ndimage

    ref = as_depth_mm(reference, name="reference")
    rows, cols = ref.shape
    valid = np.isfinite(ref)
    if not valid.any():
        raise VisionError("reference frame is all missing (every pixel 0 or NaN)")
    cy, cx = rows // 2, cols // 2
    ry, rx = max(rows // 20, 1), max(cols // 20, 1)
    patch = ref[cy - ry : cy + ry + 1, cx - rx : cx + rx + 1]
    if not np.isfinite(patch).any():
        raise VisionError("cannot detect the bin: no depth at the image centre; give --region")
    yy, xx = np.mgrid[0:rows, 0:cols]
    plane = (0.0, 0.0, float(np.nanmedian(patch)))
    mask = np.zeros_like(valid)
    for _ in range(4):
        floor = plane[0] * xx + plane[1] * yy + plane[2]
        near = valid & (np.abs(ref - floor) < rim_mm / 2)
        labels, _n = ndimage.label(near)
        centre = labels[cy - ry : cy + ry + 1, cx - rx : cx + rx + 1]
        centre = centre[centre > 0]
        if centre.size == 0:
            raise VisionError("cannot detect the bin's floor around the image centre")
        mask = labels == np.bincount(centre).argmax()
        plane = _plane_fit(xx[mask], yy[mask], ref[mask])
    # Final floor: within a few noise widths of the plane, so the walls' feet stay out.
    floor = plane[0] * xx + plane[1] * yy + plane[2]
    resid = np.abs(ref[mask] - floor[mask])
    tol = float(np.clip(5 * 1.4826 * np.median(resid), 2.0, rim_mm / 2))
    labels, _n = ndimage.label(valid & (np.abs(ref - floor) < tol))
    centre = labels[cy - ry : cy + ry + 1, cx - rx : cx + rx + 1]
    centre = centre[centre > 0]
    if centre.size:
        mask = labels == np.bincount(centre).argmax()
    if mask[0, :].any() or mask[-1, :].any() or mask[:, 0].any() or mask[:, -1].any():
        raise VisionError(
            "cannot detect the bin: its floor reaches the image border (no rim seen); give --region"
        )
    ys, xs = np.nonzero(mask)
    s, d = xs + ys, xs - ys
    tl, br, tr, bl = s.argmin(), s.argmax(), d.argmax(), d.argmin()
    corners = np.array(
        [
            [xs[tl], ys[tl]],
            [xs[tr] + 1, ys[tr]],
            [xs[br] + 1, ys[br] + 1],
            [xs[bl], ys[bl] + 1],
        ],
        dtype=np.float64,
    )
    return parse_region(corners, (rows, cols))


class Calibration:
    """A fixed camera over a bin: region, empty-bin reference and grid, precomputed.

    Build it once (from the empty-bin frame) and call :meth:`read` on every frame.

    Args:
        reference: the empty bin's depth: a ``(rows, cols)`` frame (mm), several such frames
            ``(n, rows, cols)`` (their per-pixel median is used: less noise, fewer holes), or, with
            ``image_shape``, a flat floor depth in mm or a plane ``(a, b, c)``: depth
            ``a * x + b * y + c`` at pixel ``(x, y)``.
        grid: ``(width, height)`` in cells, or ``"WxH"``.
        region: the floor's corners (see :func:`parse_region`); ``None`` detects them from a
            reference frame (:func:`detect_region`).
        bin_mm: the floor's ``(width, height)`` in mm, when known: positions are then also
            reported in mm.
        nadir_px: ``(x, y)``, the pixel that sees the floor point straight below the camera;
            default the image centre, exact for a camera looking straight down (under a tilt
            the parallax correction is then off by about ``height * tan(tilt)``).
        image_shape: ``(rows, cols)``, needed when ``reference`` is not a frame.
        units: ``"mm"`` or ``"m"`` for the reference.
        rim_mm: for region detection, see :func:`detect_region`.
        smooth_px: the reference's noise is averaged over this many pixels square (1 = off).
        focal_px: the camera's focal length in pixels (principal point at the image centre):
            when given, and ``nadir_px`` is not, the nadir is found from the tilt of the floor
            in the reference, which makes the parallax correction exact under a tilt.
    """

    def __init__(
        self,
        reference: object,
        grid: object = (6, 6),
        region: object = None,
        bin_mm: Sequence[float] | None = None,
        nadir_px: Sequence[float] | None = None,
        image_shape: tuple[int, int] | None = None,
        units: str = "mm",
        rim_mm: float = DEFAULT_RIM_MM,
        smooth_px: int = 5,
        focal_px: float | None = None,
    ) -> None:
        self.width, self.height = parse_grid(grid)
        ref = self._reference(reference, image_shape, units)
        self.image_shape: tuple[int, int] = (int(ref.shape[0]), int(ref.shape[1]))
        if region is None:
            if image_shape is not None and _ndim(reference) != 2:
                raise VisionError("give the region's corners, or an empty-bin reference frame")
            self.corners = detect_region(ref, rim_mm=rim_mm)
        else:
            self.corners = parse_region(region, self.image_shape)
        if isinstance(smooth_px, bool) or not isinstance(smooth_px, int | np.integer):
            raise VisionError(f"smooth_px must be an int, got {show(smooth_px)}")
        self.bin_mm: tuple[float, float] | None = None
        if bin_mm is not None:
            try:
                bw, bh = (real(v) for v in bin_mm)
            except (TypeError, ValueError, OverflowError):
                raise VisionError(
                    f"bin_mm must be (width, height) in mm, got {show(bin_mm)}"
                ) from None
            if not (np.isfinite([bw, bh]).all() and bw > 0 and bh > 0):
                raise VisionError(f"bin_mm must be positive, got {show(bin_mm)}")
            self.bin_mm = (bw, bh)
        W, H = self.width, self.height
        cells = np.array([[0, 0], [W, 0], [W, H], [0, H]], dtype=np.float64)
        self._to_cells = _homography(self.corners, cells)  # image (x, y) -> bin (u, v)
        self._to_image = _homography(cells, self.corners)
        self._corners_px: list | None = None  # cell_corners(), once asked for
        rows, cols = self.image_shape
        x0, y0 = np.floor(self.corners.min(axis=0)).astype(int)
        x1, y1 = np.ceil(self.corners.max(axis=0)).astype(int)
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, cols), min(y1, rows)
        yy, xx = np.mgrid[y0:y1, x0:x1]
        u, v = _apply(self._to_cells, xx.ravel() + 0.5, yy.ravel() + 0.5)
        inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
        self._index = (yy.ravel() * cols + xx.ravel())[inside].astype(np.intp)
        self._u = u[inside].astype(np.float32)
        self._v = v[inside].astype(np.float32)
        self._cell = np.minimum(self._v.astype(np.int32), H - 1) * W + np.minimum(
            self._u.astype(np.int32), W - 1
        )
        self._area = np.bincount(self._cell, minlength=W * H)
        if self._area.min() < MIN_PIXELS_PER_CELL:
            k = int(self._area.argmin())
            raise VisionError(
                f"region too small for a {W}x{H} grid: cell (row {k // W}, col {k % W}) covers "
                f"{int(self._area[k])} pixels, need {MIN_PIXELS_PER_CELL} (coarser grid or "
                "larger region)"
            )
        self._ref = self._fill_reference(ref, int(smooth_px))
        if nadir_px is None and focal_px is not None:
            nadir_px = self._nadir_from_reference(focal_px)
        pp = (cols / 2.0, rows / 2.0) if nadir_px is None else nadir_px
        try:
            px, py = (real(p) for p in pp)
        except (TypeError, ValueError, OverflowError):
            raise VisionError(f"nadir_px must be (x, y), got {show(nadir_px)}") from None
        nu, nv = _apply(self._to_cells, np.array(px), np.array(py))
        self.nadir: tuple[float, float] = (float(nu), float(nv))

    # ------------------------------------------------------------------ setup helpers
    @staticmethod
    def _reference(
        reference: object, image_shape: tuple[int, int] | None, units: str
    ) -> np.ndarray:
        if _ndim(reference) == 2 and image_shape is None:
            return as_depth_mm(reference, units=units, name="reference")
        if _ndim(reference) == 3 and image_shape is None:
            frames = [as_depth_mm(f, units=units, name="reference frame") for f in reference]  # type: ignore[union-attr]
            if not frames:
                raise VisionError("reference stack holds no frame")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN pixels stay NaN
                return np.nanmedian(np.stack(frames), axis=0).astype(np.float32)
        if image_shape is None:
            raise VisionError(
                "reference must be a 2-D empty-bin frame (or a floor depth with image_shape)"
            )
        try:
            rows, cols = (int(s) for s in image_shape)
        except (TypeError, ValueError, OverflowError):
            raise VisionError(
                f"image_shape must be (rows, cols), got {show(image_shape)}"
            ) from None
        if rows < 2 or cols < 2:
            raise VisionError(f"image_shape must be at least 2 x 2, got {show(image_shape)}")
        scale = 1000.0 if units == "m" else 1.0
        try:
            coef = np.asarray(reference, dtype=np.float64).ravel() * scale
        except (TypeError, ValueError, OverflowError):
            raise VisionError("reference floor must be a depth or a plane (a, b, c)") from None
        if coef.size == 1:
            coef = np.array([0.0, 0.0, coef[0]])
        if coef.size != 3 or not np.isfinite(coef).all():
            raise VisionError("reference floor must be a depth or a plane (a, b, c)")
        yy, xx = np.mgrid[0:rows, 0:cols]
        plane = coef[0] * (xx + 0.5) + coef[1] * (yy + 0.5) + coef[2]
        return as_depth_mm(plane, name="reference floor")

    def _fill_reference(self, ref: np.ndarray, smooth_px: int) -> np.ndarray:
        """The floor's depth at the region's pixels: a plane fitted to the reference plus its
        residual averaged over ``smooth_px`` x ``smooth_px`` region pixels (noise down, the
        floor's real shape kept); holes get the plane plus the neighbours' residual."""
        from scipy import ndimage

        r = ref.ravel()[self._index]
        ok = np.isfinite(r)
        if ok.mean() < 0.5:
            raise VisionError(
                f"reference frame has depth on only {100 * ok.mean():.0f}% of the bin region "
                "(need 50%)"
            )
        rows, cols = self.image_shape
        y, x = np.divmod(self._index, cols)
        a, b, c = _plane_fit(x[ok] + 0.5, y[ok] + 0.5, r[ok])
        plane = a * (x + 0.5) + b * (y + 0.5) + c
        if smooth_px <= 1:
            return np.where(ok, r, plane).astype(np.float32)
        resid = np.zeros(rows * cols)
        weight = np.zeros(rows * cols)
        resid[self._index[ok]] = (r - plane)[ok]
        weight[self._index[ok]] = 1.0
        num = ndimage.uniform_filter(resid.reshape(rows, cols), smooth_px, mode="constant")
        den = ndimage.uniform_filter(weight.reshape(rows, cols), smooth_px, mode="constant")
        num, den = num.ravel()[self._index], den.ravel()[self._index]
        with np.errstate(invalid="ignore", divide="ignore"):
            smooth = np.where(den > 1e-9, num / den, 0.0)
        return (plane + smooth).astype(np.float32)

    def _nadir_from_reference(self, focal_px: object) -> tuple[float, float]:
        """The nadir pixel from the floor's tilt: for a pinhole camera ``1 / depth`` is linear in
        the pixel coordinates over a plane, and the fit's slope gives the plane's normal."""
        try:
            f = real(focal_px)
        except (TypeError, ValueError, OverflowError):
            raise VisionError(f"focal_px must be a number, got {show(focal_px)}") from None
        if not (np.isfinite(f) and f > 0):
            raise VisionError(f"focal_px must be positive, got {show(focal_px)}")
        rows, cols = self.image_shape
        y, x = np.divmod(self._index, cols)
        a, b, c = _plane_fit(x + 0.5, y + 0.5, 1.0 / self._ref.astype(np.float64))
        cx, cy = cols / 2.0, rows / 2.0
        nz = c + a * cx + b * cy  # n_z / d
        if not nz > 0:
            raise VisionError("cannot find the camera's nadir: the reference is not a floor")
        return cx + f * f * a / nz, cy + f * f * b / nz

    # ------------------------------------------------------------------ per frame
    def _frame(self, depth: object, units: str, name: str = "depth frame") -> np.ndarray:
        """The region's pixels of a frame: ``(N,)`` float32 mm, ``NaN`` = missing."""
        if units not in ("mm", "m"):
            raise VisionError(f"units must be 'mm' or 'm', got {show(units)}")
        arr = depth if isinstance(depth, np.ndarray) else None
        converted = False
        if arr is None or arr.ndim != 2 or arr.dtype.kind not in "iuf":
            arr = as_depth_mm(depth, units=units, name=name)  # raises the precise error
            converted = True
        if arr.shape != self.image_shape:
            raise VisionError(
                f"{name} is {arr.shape[1]} x {arr.shape[0]} pixels but the reference is "
                f"{self.image_shape[1]} x {self.image_shape[0]}"
            )
        z = arr.reshape(-1)[self._index].astype(np.float32)
        if units == "m" and not converted:
            z *= 1000.0
        with np.errstate(invalid="ignore"):
            if (z < 0).any():
                raise VisionError(f"{name} has negative depth values")
            z[(z == 0) | ~np.isfinite(z)] = np.nan
        if np.isnan(z).all():
            raise VisionError(f"{name} is all missing inside the bin region (no depth reading)")
        return z

    def feet(
        self,
        depth: object,
        threshold_mm: float = DEFAULT_THRESHOLD_MM,
        units: str = "mm",
        name: str = "depth frame",
        flying_mm: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Occupied pixels of a frame and where they stand on the floor.

        Returns ``(u, v, t, valid)``: ``u, v`` float32 bin coordinates (cells) of the occupied
        pixels' feet (parallax corrected), ``t`` their ``depth / floor depth`` and ``valid``
        the bool mask of region pixels with a reading. With ``flying_mm``, a pixel lying
        between its two neighbours (at distance 1 or 2) along a row or a column by more than
        that on both sides (a "flying pixel": a time-of-flight sensor's mix of two surfaces at
        an edge) counts as missing.
        """
        _occ, u, v, t, valid = self.feet_with_mask(depth, threshold_mm, units, name, flying_mm)
        return u, v, t, valid

    def feet_with_mask(
        self,
        depth: object,
        threshold_mm: float,
        units: str,
        name: str,
        flying_mm: float | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`feet`, with first the ``(N,)`` bool mask of occupied region pixels."""
        z = self._frame(depth, units, name)
        if flying_mm is not None:
            z = self._drop_flying(depth, z, float(flying_mm), 1000.0 if units == "m" else 1.0)
        valid = np.isfinite(z)
        with np.errstate(invalid="ignore"):
            occ = valid & (self._ref - z > float(threshold_mm))
        t = z[occ] / self._ref[occ]
        nu, nv = self.nadir
        u = nu + t * (self._u[occ] - nu)
        v = nv + t * (self._v[occ] - nv)
        return occ, u, v, t, valid

    def _drop_flying(self, depth: object, z: np.ndarray, jump: float, scale: float) -> np.ndarray:
        d = np.asarray(depth, dtype=np.float32).reshape(-1) * np.float32(scale)
        d[(d == 0) | ~np.isfinite(d)] = np.nan  # a missing neighbour is no evidence
        cols = self.image_shape[1]
        last = d.size - 1
        out = z.copy()
        with np.errstate(invalid="ignore"):
            for step in (1, 2, cols, 2 * cols):  # distance 2 too: edges fly on both sides
                lo = d[np.clip(self._index - step, 0, last)]
                hi = d[np.clip(self._index + step, 0, last)]
                up = (z - lo > jump) & (hi - z > jump)
                down = (lo - z > jump) & (z - hi > jump)
                out[up | down] = np.nan
        return out

    def read(
        self,
        depth: object,
        threshold_mm: float = DEFAULT_THRESHOLD_MM,
        occupied_fraction: float = DEFAULT_OCCUPIED_FRACTION,
        min_valid: float = DEFAULT_MIN_VALID,
        edge_px: float = DEFAULT_EDGE_PX,
        units: str = "mm",
        flying_mm: float | None = None,
    ) -> GridReading:
        """The bin's grid from one depth frame, by the rule in this module's docstring
        (``flying_mm``: drop flying pixels first, see :meth:`feet`; off by default)."""
        for name, val, lo, hi in (
            ("occupied_fraction", occupied_fraction, 0.0, 1.0),
            ("min_valid", min_valid, 0.0, 1.0),
            ("edge_px", edge_px, 0.0, 1e4),
            ("threshold_mm", threshold_mm, 0.0, 1e6),
        ):
            if not (isinstance(val, (int, float, np.number)) and lo <= float(val) <= hi):
                raise VisionError(f"{name} must be a number in [{lo:g}, {hi:g}], got {show(val)}")
        W, H = self.width, self.height
        if flying_mm is not None and not (
            isinstance(flying_mm, (int, float, np.number)) and float(flying_mm) > 0
        ):
            raise VisionError(f"flying_mm must be a positive number, got {show(flying_mm)}")
        u, v, _t, valid = self.feet(depth, threshold_mm, units, flying_mm=flying_mm)
        iu, iv = np.floor(u), np.floor(v)
        fu, fv = u - iu, v - iv
        tu = min(float(edge_px) / self.px_per_cell[0], 0.45)
        tv = min(float(edge_px) / self.px_per_cell[1], 0.45)
        keep = (iu >= 0) & (iu < W) & (iv >= 0) & (iv < H)
        keep &= (fu >= tu) & (fu <= 1 - tu) & (fv >= tv) & (fv <= 1 - tv)
        cell = iv[keep].astype(np.intp) * W + iu[keep].astype(np.intp)
        n_occ = np.bincount(cell, minlength=W * H)
        n_valid = self._area - np.bincount(self._cell[~valid], minlength=W * H)
        occ_frac = np.minimum(n_occ / self._area, 1.0).astype(np.float32)
        valid_frac = (n_valid / self._area).astype(np.float32)
        occupied = n_occ > occupied_fraction * self._area
        unknown = (valid_frac < min_valid) & ~occupied
        free = (~(occupied | unknown)).astype(np.uint8)
        return GridReading(
            free.reshape(H, W),
            unknown.reshape(H, W),
            occ_frac.reshape(H, W),
            valid_frac.reshape(H, W),
        )

    # ------------------------------------------------------------------ positions
    @property
    def reference(self) -> np.ndarray:
        """The empty bin's floor depth at each region pixel, ``(N,)``, in the order of
        :attr:`region_pixels` (a fitted plane plus its smoothed residual)."""
        return self._ref

    @property
    def region_pixels(self) -> np.ndarray:
        """``(N,)`` intp flat image indices (``y * cols + x``) of the pixels inside the region."""
        return self._index

    @property
    def px_per_cell(self) -> tuple[float, float]:
        """A cell's mean ``(width, height)`` in image pixels (from the region's edge lengths)."""
        c = self.corners
        px_w = (np.linalg.norm(c[1] - c[0]) + np.linalg.norm(c[2] - c[3])) / 2
        px_h = (np.linalg.norm(c[3] - c[0]) + np.linalg.norm(c[2] - c[1])) / 2
        return float(px_w) / self.width, float(px_h) / self.height

    def cell_corners(self) -> list[list[list[float]]]:
        """Image ``[x, y]`` of every cell corner, ``(H+1) x (W+1)``, rounded to 0.1 px (computed
        once per calibration)."""
        if self._corners_px is None:
            cols, rows = np.meshgrid(np.arange(self.width + 1.0), np.arange(self.height + 1.0))
            x, y = _apply(self._to_image, cols, rows)
            self._corners_px = [
                [[round(float(a), 1), round(float(b), 1)] for a, b in zip(xr, yr, strict=True)]
                for xr, yr in zip(x, y, strict=True)
            ]
        return self._corners_px

    def cell_to_pixel(self, row: float, col: float) -> tuple[float, float]:
        """Image ``(x, y)`` of the floor point at bin coordinates ``(u=col, v=row)``."""
        x, y = _apply(self._to_image, np.array(float(col)), np.array(float(row)))
        return float(x), float(y)

    def pixel_to_cell(self, x: float, y: float) -> tuple[float, float]:
        """Bin coordinates ``(row, col)`` (in cells, fractional) of floor pixel ``(x, y)``."""
        u, v = _apply(self._to_cells, np.array(float(x)), np.array(float(y)))
        return float(v), float(u)

    @property
    def cell_mm(self) -> tuple[float, float] | None:
        """A cell's ``(width, height)`` in mm, when ``bin_mm`` is known."""
        if self.bin_mm is None:
            return None
        return self.bin_mm[0] / self.width, self.bin_mm[1] / self.height

    def cell_to_mm(self, row: float, col: float) -> tuple[float, float] | None:
        """``(x, y)`` mm from the bin's top-left corner to cell corner ``(row, col)``, or None."""
        cm = self.cell_mm
        return None if cm is None else (col * cm[0], row * cm[1])

    def __repr__(self) -> str:
        rows, cols = self.image_shape
        return (
            f"Calibration(grid={self.width}x{self.height}, image={cols}x{rows}, "
            f"corners={self.corners.round(1).tolist()}, bin_mm={self.bin_mm})"
        )


def bin_grid(
    depth: object,
    reference: object,
    grid: object = (6, 6),
    region: object = None,
    **read_kwargs: float,
) -> GridReading:
    """One-shot :meth:`Calibration.read`: ``bin_grid(depth, reference_frame, "6x6")``."""
    return Calibration(reference, grid=grid, region=region).read(depth, **read_kwargs)


def observation(free: object, item: object) -> tuple[np.ndarray, np.ndarray]:
    """The env's observation and action mask for a perceived bin and item.

    Args:
        free: ``(H, W)`` uint8, 1 = free (e.g. :attr:`GridReading.free`).
        item: ``(width, height)`` in cells, or an irregular
            :class:`~deeppack.types.MaskItem` (its mask drawn in the item channel).

    Returns:
        ``(obs, mask)``: ``(2, H, W)`` uint8 exactly as :class:`~deeppack.env.DeepPackEnv` gives
        it, and the ``(W*H + 1,)`` int8 action mask (skip last).

    Raises:
        VisionError: the grid is not binary, or the item is not a pair of cell counts that fits.
    """
    try:
        arr = np.asarray(free)
        if arr.dtype.kind not in "biuf":
            raise ValueError(f"bin grid must be binary numbers, got dtype {arr.dtype}")
        f = G.validate_free(arr)
    except (ValueError, TypeError) as exc:
        raise VisionError(str(exc)) from None
    H, W = f.shape
    if not getattr(item, "rectangular", True):  # an irregular item (a MaskItem) as a mask
        m = item.mask  # type: ignore[attr-defined]
        if m.shape[0] > H or m.shape[1] > W:
            raise VisionError(f"item {item!r} does not fit the {W} x {H} bin")
        obs = np.stack([f, G.mask_image(m, W, H)])
        return obs, ActionCodec(W, H).mask(G.mask_feasible_map(f, m))
    try:
        w, h = G.validate_item(item, W, H)
    except ValueError:
        what = show(item)
        if isinstance(item, tuple | list) and len(item) == 2:
            what = f"{show(item[0])} x {show(item[1])} cells"
        raise VisionError(f"item {what} does not fit the {W} x {H} bin") from None
    obs = np.stack([f, G.item_image(w, h, W, H)])
    return obs, ActionCodec(f.shape[1], f.shape[0]).mask(G.feasible_map(f, w, h))
