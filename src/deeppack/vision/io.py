"""Reading and writing depth frames: 16-bit PNG (millimetres, 0 = missing) and ``.npy``.

Depth is handled in **millimetres**, ``float32``, with ``NaN`` where the sensor gave no reading.
On disk a 16-bit PNG holds whole millimetres with 0 for a missing pixel (the convention of most
depth cameras' SDKs); a ``.npy`` file may hold millimetres or metres (see :func:`read_depth`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .errors import VisionError

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def read_depth(path: str | Path, units: str = "auto") -> np.ndarray:
    """Read a depth frame as ``(rows, cols)`` float32 millimetres, ``NaN`` = missing.

    Args:
        path: a 16-bit single-channel PNG in millimetres, or a 2-D ``.npy`` array; at most
            :data:`deeppack.limits.MAX_IMAGE_PIXELS` pixels, checked from the file's header
            before the pixels are read.
        units: ``"mm"``, ``"m"``, or ``"auto"``: PNG is millimetres; a float ``.npy`` whose
            largest finite value is below 20 is read as metres, anything else as millimetres.
            An 8-bit PNG (at most 255 mm: most likely a picture scaled for viewing, not depth)
            is refused unless ``units`` is given explicitly.

    Raises:
        FileNotFoundError: no such file.
        VisionError: unreadable, too large, not 2-D, not numeric, negative depth, or an 8-bit
            PNG without explicit ``units``.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"depth file not found: {p}")
    if p.is_dir():
        raise VisionError(f"{p} is a directory, not a depth image")
    _check_units(units)
    with open(p, "rb") as fh:
        head = fh.read(8)
    return _decode(p, str(p), head, units, png=p.suffix.lower() == ".png")


def read_depth_bytes(data: bytes, name: str = "upload", units: str = "auto") -> np.ndarray:
    """:func:`read_depth` for a frame held in memory (an upload): the same formats, limits and
    errors, which name it ``name``; nothing is written to disk."""
    import io

    _check_units(units)
    return _decode(io.BytesIO(data), name, bytes(data[:8]), units, png=False)


def _check_units(units: str) -> None:
    if units not in ("auto", "mm", "m"):
        raise VisionError(f"units must be 'auto', 'mm' or 'm', got {units!r}")


def _decode(src: Any, name: str, head: bytes, units: str, png: bool) -> np.ndarray:
    """The depth frame in ``src`` (a path or a binary file object), named ``name`` in errors;
    ``head`` is its first 8 bytes; ``png``: a PNG by its file name."""
    from .depth import as_depth_mm

    if head == _PNG_SIGNATURE or png:
        arr = _read_png(src, name)
        if arr.dtype == np.uint8 and units == "auto":
            raise VisionError(
                f"{name} is an 8-bit PNG (0-255): a depth image is a 16-bit PNG in millimetres; "
                "if it really holds millimetres, give units='mm' (--units mm)"
            )
        return as_depth_mm(arr, units="mm" if units == "auto" else units, name=name)
    if head[:6] != b"\x93NUMPY":
        raise VisionError(f"cannot read {name}: neither a PNG nor a .npy depth image")
    _check_npy_size(src, "depth image", name)
    try:
        arr = np.load(src, allow_pickle=False)
    except Exception as exc:  # numpy raises many kinds for a corrupt file
        msg = " ".join(str(exc).split())[:80]
        raise VisionError(f"cannot read {name} as a .npy depth image ({msg})") from None
    if not isinstance(arr, np.ndarray):
        raise VisionError(f"{name} holds several arrays (.npz); give one 2-D depth array")
    if units == "auto":
        units = "mm"
        if np.issubdtype(arr.dtype, np.floating) and arr.ndim == 2 and arr.size:
            finite = arr[np.isfinite(arr)]
            if finite.size and float(finite.max()) < 20.0:
                units = "m"
    return as_depth_mm(arr, units=units, name=name)


def _check_npy_size(src: Any, what: str, name: str | None = None) -> None:
    """Refuse a ``.npy`` (a path or a binary file object, then rewound) whose header claims
    more than ``MAX_IMAGE_PIXELS`` (before reading)."""
    from ..limits import check_pixels

    name = str(src) if name is None else name
    try:
        if isinstance(src, (str, Path)):
            with open(src, "rb") as fh:
                shape = _npy_shape(fh)
        else:
            shape = _npy_shape(src)
            src.seek(0)
    except Exception as exc:  # a corrupt header: say so in one line
        msg = " ".join(str(exc).split())[:80]
        raise VisionError(f"cannot read {name} as a .npy {what} ({msg})") from None
    try:
        check_pixels(tuple(shape), f"{what} {name}")
    except ValueError as exc:
        raise VisionError(str(exc)) from None


def _npy_shape(fh: Any) -> tuple:
    version = np.lib.format.read_magic(fh)
    if version == (1, 0):
        shape, _, _ = np.lib.format.read_array_header_1_0(fh)
    else:
        shape, _, _ = np.lib.format.read_array_header_2_0(fh)
    return shape


def _open_image(p: Any, name: str | None = None) -> object:
    """``PIL.Image.open(p)`` (a path or a binary file object) with its size checked against
    ``MAX_IMAGE_PIXELS`` from the header, before any pixel is decoded (decompression bombs
    included)."""
    from PIL import Image

    from ..limits import check_pixels

    name = str(p) if name is None else name
    try:
        im = Image.open(p)
    except Image.DecompressionBombError:
        raise VisionError(f"image {name} is too large (a decompression bomb?)") from None
    try:
        check_pixels((im.size[1], im.size[0]), f"image {name}")
    except ValueError as exc:
        im.close()
        raise VisionError(str(exc)) from None
    return im


def _read_png(p: Any, name: str | None = None) -> np.ndarray:
    from PIL import UnidentifiedImageError

    name = str(p) if name is None else name
    try:
        with _open_image(p, name) as im:
            im.load()
            mode = im.mode
            if mode in ("I;16", "I;16B", "I;16L", "I", "L", "F"):
                arr = np.array(im)
            else:
                raise VisionError(
                    f"{name} is a {mode} image; a depth image has one channel "
                    "(16-bit greyscale PNG in millimetres)"
                )
    except VisionError:
        raise
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        msg = " ".join(str(exc).split())[:80]
        raise VisionError(f"cannot read {name} as an image ({msg})") from None
    return arr


def write_depth_png(path: str | Path, depth_mm: np.ndarray) -> Path:
    """Write ``depth_mm`` (float mm, ``NaN`` or 0 = missing) as a 16-bit PNG of whole mm."""
    from PIL import Image

    from .depth import as_depth_mm

    d = as_depth_mm(depth_mm)
    if np.nanmax(np.where(np.isfinite(d), d, 0.0)) > 65535:
        raise VisionError("depth above 65535 mm does not fit a 16-bit PNG")
    out = np.where(np.isfinite(d), np.rint(d), 0).astype(np.uint16)
    p = Path(path)
    Image.fromarray(out).save(p, optimize=True)
    return p


def read_mask(path: str | Path) -> np.ndarray:
    """Read a binary item mask: ``(rows, cols)`` bool, ``True`` on the item (non-zero pixels);
    at most :data:`deeppack.limits.MAX_IMAGE_PIXELS` pixels."""
    from PIL import UnidentifiedImageError

    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"mask file not found: {p}")
    if p.is_dir():
        raise VisionError(f"{p} is a directory, not a mask image")
    if p.suffix.lower() == ".npy":
        _check_npy_size(p, "mask")
        try:
            arr = np.load(p, allow_pickle=False)
        except Exception as exc:
            raise VisionError(f"cannot read {p} as a .npy mask ({exc})") from None
    else:
        try:
            with _open_image(p) as im:
                arr = np.array(im.convert("L"))
        except VisionError:
            raise
        except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
            raise VisionError(f"cannot read {p} as an image ({exc})") from None
    if not isinstance(arr, np.ndarray) or arr.ndim != 2:
        raise VisionError(f"mask {p} must be a 2-D image")
    if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise VisionError(f"mask {p} must be numeric, got dtype {arr.dtype}")
    return np.asarray(arr != 0)
