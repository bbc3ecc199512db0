"""Reading and writing depth frames: 16-bit PNG (millimetres, 0 = missing) and ``.npy``.

Depth is handled in **millimetres**, ``float32``, with ``NaN`` where the sensor gave no reading.
On disk a 16-bit PNG holds whole millimetres with 0 for a missing pixel (the convention of most
depth cameras' SDKs); a ``.npy`` file may hold millimetres or metres (see :func:`read_depth`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import VisionError

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def read_depth(path: str | Path, units: str = "auto") -> np.ndarray:
    """Read a depth frame as ``(rows, cols)`` float32 millimetres, ``NaN`` = missing.

    Args:
        path: a 16-bit (or 8-bit) single-channel PNG in millimetres, or a 2-D ``.npy`` array.
        units: ``"mm"``, ``"m"``, or ``"auto"``: PNG is millimetres; a float ``.npy`` whose
            largest finite value is below 20 is read as metres, anything else as millimetres.

    Raises:
        FileNotFoundError: no such file.
        VisionError: unreadable, not 2-D, not numeric, or negative depth.
    """
    from .depth import as_depth_mm

    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"depth file not found: {p}")
    if p.is_dir():
        raise VisionError(f"{p} is a directory, not a depth image")
    if units not in ("auto", "mm", "m"):
        raise VisionError(f"units must be 'auto', 'mm' or 'm', got {units!r}")
    with open(p, "rb") as fh:
        head = fh.read(8)
    if head == _PNG_SIGNATURE or p.suffix.lower() == ".png":
        arr = _read_png(p)
        return as_depth_mm(arr, units="mm" if units == "auto" else units, name=str(p))
    if head[:6] != b"\x93NUMPY":
        raise VisionError(f"cannot read {p}: neither a PNG nor a .npy depth image")
    try:
        arr = np.load(p, allow_pickle=False)
    except Exception as exc:  # numpy raises many kinds for a corrupt file
        msg = " ".join(str(exc).split())[:80]
        raise VisionError(f"cannot read {p} as a .npy depth image ({msg})") from None
    if not isinstance(arr, np.ndarray):
        raise VisionError(f"{p} holds several arrays (.npz); give one 2-D depth array")
    if units == "auto":
        units = "mm"
        if np.issubdtype(arr.dtype, np.floating) and arr.ndim == 2 and arr.size:
            finite = arr[np.isfinite(arr)]
            if finite.size and float(finite.max()) < 20.0:
                units = "m"
    return as_depth_mm(arr, units=units, name=str(p))


def _read_png(p: Path) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(p) as im:
            im.load()
            mode = im.mode
            if mode in ("I;16", "I;16B", "I;16L", "I", "L", "F"):
                arr = np.array(im)
            else:
                raise VisionError(
                    f"{p} is a {mode} image; a depth image has one channel "
                    "(16-bit greyscale PNG in millimetres)"
                )
    except VisionError:
        raise
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        msg = " ".join(str(exc).split())[:80]
        raise VisionError(f"cannot read {p} as an image ({msg})") from None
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
    """Read a binary item mask: ``(rows, cols)`` bool, ``True`` on the item (non-zero pixels)."""
    from PIL import Image, UnidentifiedImageError

    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"mask file not found: {p}")
    if p.suffix.lower() == ".npy":
        try:
            arr = np.load(p, allow_pickle=False)
        except Exception as exc:
            raise VisionError(f"cannot read {p} as a .npy mask ({exc})") from None
    else:
        try:
            with Image.open(p) as im:
                arr = np.array(im.convert("L"))
        except (UnidentifiedImageError, OSError, SyntaxError) as exc:
            raise VisionError(f"cannot read {p} as an image ({exc})") from None
    if not isinstance(arr, np.ndarray) or arr.ndim != 2:
        raise VisionError(f"mask {p} must be a 2-D image")
    if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise VisionError(f"mask {p} must be numeric, got dtype {arr.dtype}")
    return np.asarray(arr != 0)
