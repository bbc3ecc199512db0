"""The generalist: one size-generic afterstate value for every bin (issue 12).

- :mod:`.net`: :class:`GeneralistConfig`, the numpy :class:`ConvValueNet` (convolutions,
  mean-pooled, with stream features :class:`StreamStats`) and its torch twin;
- :mod:`.policy`: :func:`score_item` (the lookahead, shared with the trainer) and
  :class:`GeneralistPolicy`, which reads the bin from each observation;
- :mod:`.io`: model files (``deeppack-generalist-v1``), checked before anything is read.

Trained by :mod:`deeppack.training.generalist` on a mixture of bin sizes and stream families.
"""

from .io import FORMAT, is_generalist, load_generalist, save_generalist
from .net import GLOBALS, ConvValueNet, GeneralistConfig, StreamStats, torch_value
from .policy import GeneralistPolicy, score_item

__all__ = [
    "FORMAT",
    "GLOBALS",
    "ConvValueNet",
    "GeneralistConfig",
    "GeneralistPolicy",
    "StreamStats",
    "is_generalist",
    "load_generalist",
    "save_generalist",
    "score_item",
    "torch_value",
]
