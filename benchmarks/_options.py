"""What the benchmark scripts share for their ``NAME#KEY=VALUE`` policy specs (not a benchmark)."""

from __future__ import annotations


def option_value(text: str) -> int | float | str:
    """A load option's value from its text: an int (``top_k=5``), else a float
    (``skip_margin=0.01``), else the text itself (``orient=none``)."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text
