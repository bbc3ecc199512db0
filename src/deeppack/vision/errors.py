"""The one error the perception code raises for bad input."""

from __future__ import annotations


class VisionError(ValueError):
    """Bad perception input (an image, a region, a reference, an item), named in one line.

    A ``ValueError``, so the command line reports it as a one-line error with exit status 2.
    """
