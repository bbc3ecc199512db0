"""The strong (afterstate) agent: a learned afterstate value with one-step lookahead over every
placement.

For the current item the agent enumerates every feasible placement (and skip), builds the bin
each would leave (the *afterstate*), and picks

    argmax_a  placed_area(a) / (W*H)  +  V(afterstate(a))

where ``V`` is a small MLP that predicts the area, as a share of the bin, that the rest of the
episode will still place. ``V`` is trained by fitted value iteration with Watkins-style
lambda-returns on episodes simulated from the training generator (see
:mod:`deeppack.training.afterstate`), warm-started from max-contact rollouts.

Modules, one concern each:

- :mod:`.config`: :class:`StrongNetConfig`, the shape of ``V``;
- :mod:`.net`: the numpy :class:`ValueNet` (prefix-sum fast path) and :class:`Ensemble`;
- :mod:`.scoring`: :func:`score_placements`, :func:`score_symmetric` (averaged over the bin's
  symmetries), :func:`afterstate_features`, :func:`free_perimeter`;
- :mod:`.policy`: :class:`StrongPolicy`;
- :mod:`.io`: model files (:func:`save_model`, :func:`load_model`, :func:`combine_models`) and
  the shipped models (:func:`shipped`);
- :mod:`.torch_net`: the torch twin of ``V`` for training (torch imported lazily);
- :mod:`.replay`: the trainer's :class:`SampleReplay`.

Nothing here imports torch at module level: a strong model loads and acts with numpy alone.
"""

from .config import StrongNetConfig
from .io import (
    FORMAT,
    MODELS_DIR,
    combine_models,
    is_strong_checkpoint,
    load_model,
    save_model,
    shipped,
)
from .net import Ensemble, ValueNet, check_members
from .policy import StrongPolicy
from .replay import SampleReplay
from .scoring import (
    SYMMETRIES,
    Decision,
    afterstate_features,
    free_perimeter,
    score_placements,
    score_symmetric,
)
from .torch_net import export_net, import_net, torch_mlp

__all__ = [
    "FORMAT",
    "MODELS_DIR",
    "Decision",
    "Ensemble",
    "SampleReplay",
    "StrongNetConfig",
    "StrongPolicy",
    "ValueNet",
    "afterstate_features",
    "check_members",
    "combine_models",
    "export_net",
    "free_perimeter",
    "import_net",
    "is_strong_checkpoint",
    "load_model",
    "save_model",
    "score_placements",
    "score_symmetric",
    "SYMMETRIES",
    "shipped",
    "torch_mlp",
]
