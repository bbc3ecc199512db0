"""What the benchmark scripts share for their ``NAME#KEY=VALUE`` policy specs (not a benchmark)."""

from __future__ import annotations

from deeppack.policies import option_value

__all__ = ["option_value"]
