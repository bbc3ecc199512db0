"""The one error the perception code raises for bad input."""

from __future__ import annotations

import numpy as np


class VisionError(ValueError):
    """Bad perception input (an image, a region, a reference, an item), named in one line.

    A ``ValueError``, so the command line reports it as a one-line error with exit status 2.
    """


def show(value: object, limit: int = 60) -> str:
    """A short one-line description of ``value`` for an error message."""
    shape = getattr(value, "shape", None)
    if shape is not None and getattr(value, "dtype", None) is not None and len(shape) > 0:
        return f"an array of shape {tuple(shape)} and dtype {value.dtype}"  # type: ignore[attr-defined]
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def real(value: object) -> float:
    """``float(value)`` for a real number; ``TypeError`` for complex, text-free conversion."""
    if isinstance(value, complex) or np.iscomplexobj(value) or isinstance(value, str | bytes):
        raise TypeError("not a real number")
    return float(value)  # type: ignore[arg-type]
