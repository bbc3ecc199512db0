"""Learned agents, and :func:`load` to get a trained one as a policy.

- :mod:`.afterstate`: the strong agent (afterstate value + one-step lookahead); numpy only.
- :mod:`.dqn`: the paper's Double-DQN agent; needs torch (the ``[train]`` extra).

:func:`load` reads a shipped model by name (``"5x5"``, ``"paper-5x5"``; they live in
``deeppack/models/``) or a model by path. A strong model loads with numpy alone; only a DQN model
imports torch.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .afterstate.io import MODELS_DIR, is_strong_checkpoint, load_model, read_model_json

__all__ = ["check_dqn_files", "default_host", "has_default", "load", "shipped_models"]


def shipped_models() -> list[str]:
    """Names of the models shipped in ``deeppack/models/``, sorted."""
    if not MODELS_DIR.is_dir():
        return []
    return sorted(p.name[: -len(".json")] for p in MODELS_DIR.iterdir() if p.name.endswith(".json"))


def _resolve(name_or_path: str | Path) -> tuple[Path, str]:
    """``(model path, policy name)`` for a path or a shipped model's name.

    A path (tried first) names its policy ``agent:PATH`` as given, so a user's model never takes
    a shipped model's name; a shipped model is ``agent:NAME``.
    """
    path = Path(name_or_path)
    if path.exists() or path.with_suffix(".json").exists():
        return path, f"agent:{name_or_path}"
    if isinstance(name_or_path, str) and "/" not in name_or_path:
        candidate = MODELS_DIR / f"{name_or_path}.json"
        if candidate.is_file():
            return candidate, f"agent:{name_or_path}"
        known = ", ".join(shipped_models()) or "none"
        raise ValueError(
            f"no model named {name_or_path!r} and no such path; shipped models: {known}"
        )
    raise FileNotFoundError(f"no model or checkpoint at {name_or_path}")


def default_host(width: int, height: int) -> tuple[str, bool] | None:
    """The shipped default model that plays a ``width x height`` bin, ``(name, turned)``: the
    bin's own ``"WxH"`` model when one ships, else the smallest whose bin holds it (see
    :func:`deeppack.agents.afterstate.embed.host_for`); ``None`` when none does."""
    from .afterstate.embed import host_for

    names = shipped_models()
    if f"{width}x{height}" in names:
        return f"{width}x{height}", False
    return host_for(width, height, names)


GENERALIST = "generalist"
"""The shipped size-generic model's name (``models/generalist.json``), when one ships."""

DEFAULT_MAX_SIDE = 40
"""``load("WxH")`` plays the generalist on bins with sides up to this (README, "Bins with no
model of their own"): it was trained on sides 3..40, and on larger bins it skips items an empty
bin holds (a 1 x 1 item on an empty 64 x 64, 100 x 100 or 100 x 3 bin). ``agent:generalist``
still plays any bin when asked by name."""


def _generalist_default(width: int, height: int) -> bool:
    """Whether ``load("WxH")`` may play the shipped generalist on this bin."""
    return max(width, height) <= DEFAULT_MAX_SIDE and (MODELS_DIR / f"{GENERALIST}.json").is_file()


def _embedded(name_or_path: str | Path, kwargs: dict, gate: bool = True) -> Any:
    """``load("WxH")`` for a bin with no model of its own (and no such path); ``None`` when the
    name is to be resolved as usual.

    In order: a default model whose bin is this one turned (an exact fit, played turned); the
    shipped generalist (sides up to :data:`DEFAULT_MAX_SIDE`). ``embed=True`` asks for the
    smallest default model whose bin holds it, padded with occupied cells
    (:class:`~.afterstate.embed.EmbeddedPolicy`): measured no better than max contact, so never
    the default.
    """
    from .afterstate.embed import DEFAULT_NAME, EmbeddedPolicy

    if (
        not isinstance(name_or_path, str)
        or len(name_or_path) > 16
        or not DEFAULT_NAME.match(name_or_path)
    ):
        return None
    if (MODELS_DIR / f"{name_or_path}.json").is_file() or Path(name_or_path).exists():
        return None
    from ..limits import check_bin

    W, H = check_bin(*(int(v) for v in name_or_path.split("x")), what=f"model {name_or_path!r}")
    host = default_host(W, H)
    generalist = (MODELS_DIR / f"{GENERALIST}.json").is_file()
    if host is None and not generalist:
        return None  # nothing holds the bin: _resolve says which models ship
    embed = kwargs.pop("embed", False)
    if not isinstance(embed, bool):
        raise ValueError(f"embed must be True or False, got {embed!r:.30}")
    symmetry = kwargs.pop("symmetry", None)
    exact = host is not None and host[1] and host[0] == f"{H}x{W}"
    if not exact and not embed and generalist and max(W, H) > DEFAULT_MAX_SIDE:
        raise ValueError(
            f"no model named {name_or_path!r}: no shipped model is for a {W} x {H} bin, and the "
            f"generalist plays load('WxH') for sides up to {DEFAULT_MAX_SIDE} only (it was "
            "trained on those; agent:generalist plays any bin when asked by name)"
        )
    if not exact and not embed and generalist:
        orient = kwargs.pop("orient", None)
        if kwargs:
            raise ValueError(
                f"agent:{name_or_path} is the generalist, which takes only symmetry and orient "
                f"(got {sorted(kwargs)})"
            )
        path = MODELS_DIR / f"{GENERALIST}.json"
        policy = _generalist(path, f"agent:{name_or_path}", symmetry, orient)
        policy.bin_size = (W, H)  # named for this bin: another one is refused, as a model's
        return _gated(policy, path) if gate else policy
    if embed and host is None:
        raise ValueError(
            f"agent:{name_or_path} with embed=True: no shipped default model's bin holds "
            f"{W} x {H}, as it stands or turned"
        )
    if host is None or not (exact or embed):
        return None  # padding is measured no better than max contact: only when asked
    if symmetry not in (None, "none"):
        raise ValueError(
            f"agent:{name_or_path} plays the {host[0]} model inside its bin: symmetry "
            f"{symmetry!r} is not offered there (only 'none')"
        )
    path = MODELS_DIR / f"{host[0]}.json"
    inner = load_model(path, name=f"agent:{host[0]}", **kwargs)
    policy = EmbeddedPolicy(inner, W, H, turned=host[1], name=f"agent:{name_or_path}")
    # an exact fit (the model's bin turned) plays with the model's gates; a padded one without
    return _gated(policy, path) if gate and exact else policy


def _gated(policy: Any, path: Path) -> Any:
    """The model with the stream gates its JSON names; unchanged when it names none. The
    fallback is never a path: a model file cannot make deeppack load another file.

    - ``meta["oversubscribed"]``: ``{"fallback": a heuristic or "agent:NAME" of another shipped
      model}``, the :attr:`~.afterstate.policy.AfterstatePolicy.fallback` once the items seen
      outweigh the bin (:attr:`~.afterstate.policy.AfterstatePolicy.oversubscribed`);
    - ``meta["oversized"]``: ``{"fallback": ..., "largest_item": [w, h]}``, the
      :attr:`~.afterstate.policy.AfterstatePolicy.oversized_fallback` once an item is wider
      than ``w`` or taller than ``h`` (:attr:`~.afterstate.policy.AfterstatePolicy.oversized`;
      a model played turned, as ``agent:5x8`` plays the 8x5 model, turns it too);
    - ``meta["tiling"]``: ``{"fallback": ..., "share": s}``, the
      :attr:`~.afterstate.policy.AfterstatePolicy.tiling_fallback` while the exact endgame's
      posterior puts more than ``s`` on a square tiling or the unit items
      (:attr:`~.afterstate.policy.AfterstatePolicy.looks_tiled`);
    - ``meta["cut_like"]``: ``{"fallback": ..., "largest_item": [w, h], "after": k}``, the
      :attr:`~.afterstate.policy.AfterstatePolicy.cut_fallback` from the ``k+1``-th item while
      none was larger (:attr:`~.afterstate.policy.AfterstatePolicy.looks_cut`).

    Raises:
        ValueError: a malformed entry, naming the file and the field.
    """
    spec = policy.meta.get("oversubscribed")
    if spec is not None:
        policy.fallback = _gate_fallback(policy, path, "oversubscribed", spec, ())
    spec = policy.meta.get("tiling")
    if spec is not None:
        policy.tiling_fallback = _gate_fallback(policy, path, "tiling", spec, ("share",))
        share = spec["share"]
        if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0 < share < 1:
            raise ValueError(f"{path}: meta.tiling.share must be a number between 0 and 1")
        policy.tiling_share = float(share)
    for key, fields in (("oversized", ("largest_item",)), ("cut_like", ("largest_item", "after"))):
        spec = policy.meta.get(key)
        if spec is None:
            continue
        fallback = _gate_fallback(policy, path, key, spec, fields)
        largest = _largest_item(spec.get("largest_item"), f"{path}: meta.{key}.largest_item")
        if getattr(policy, "turned", False):  # the model's frame is this bin turned
            largest = largest[::-1]
        if policy.largest_item not in (None, largest):
            raise ValueError(f"{path}: meta.oversized and meta.cut_like name different items")
        policy.largest_item = largest
        if key == "oversized":
            policy.oversized_fallback = fallback
            continue
        after = spec.get("after")
        if not (isinstance(after, int) and not isinstance(after, bool) and 0 <= after <= 10_000):
            raise ValueError(f"{path}: meta.cut_like.after must be an integer 0..10000")
        policy.cut_fallback, policy.cut_after = fallback, after
        if hasattr(fallback, "play_bin"):  # the generalist counts this bin's items from the start
            fallback.play_bin(*_bin_of(policy))
    return policy


def _largest_item(value: object, where: str) -> tuple[int, int]:
    """A gate's ``largest_item`` ``[width, height]`` as a pair, or a one-line error."""
    if not (
        isinstance(value, list)
        and len(value) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in value)
    ):
        raise ValueError(f"{where} must be [width, height], two positive integers")
    return (value[0], value[1])


def _gate_fallback(policy: Any, path: Path, key: str, spec: object, fields: tuple) -> Any:
    """The fallback policy a gate entry ``meta[key]`` names (see :func:`_gated`)."""
    from ..policies import available
    from ..policies import get as get_policy

    where = f"{path}: meta.{key}"
    known = {"fallback", "note", *fields}
    if not isinstance(spec, dict) or set(spec) - known or not set(fields) <= set(spec):
        more = "".join(f", '{f}'" for f in fields)
        raise ValueError(f"{where} must be an object with 'fallback'{more} (and a 'note')")
    fallback = spec.get("fallback")
    model = fallback[len("agent:") :] if isinstance(fallback, str) else None
    if not (
        isinstance(fallback, str)
        and (
            fallback in available()
            or (fallback.startswith("agent:") and model in shipped_models() and model != path.stem)
        )
    ):
        raise ValueError(
            f"{where}.fallback must be a heuristic or agent:NAME of another shipped model, "
            f"got {fallback!r:.60}"
        )
    if fallback.startswith("agent:"):  # a gate's model plays without gates of its own
        other = load(model, gate=False, strips=False, squares=False, endgame=0)
    else:
        other = get_policy(fallback)
    if _bin_of(other) not in (None, _bin_of(policy)):
        mine = _bin_of(policy)
        raise ValueError(
            f"{where}.fallback {fallback} plays a {' x '.join(map(str, _bin_of(other)))} bin, "
            f"the model {'any bin' if mine is None else ' x '.join(map(str, mine))}"
        )
    return other


def _bin_of(policy: Any) -> tuple[int, int] | None:
    """The one ``(width, height)`` a policy plays, ``None`` for any bin (a heuristic, the
    generalist)."""
    from .generalist import GeneralistPolicy

    if isinstance(policy, GeneralistPolicy):
        return policy.bin_size
    cfg = getattr(policy, "config", None)
    if cfg is not None and hasattr(cfg, "width"):
        return (cfg.width, cfg.height)
    if hasattr(policy, "width") and hasattr(policy, "height"):
        return (policy.width, policy.height)
    return None


def has_default(width: int, height: int) -> bool:
    """Whether ``load("WxH")`` gives an agent for this bin: its own model, a default model of
    the bin turned, or the generalist."""
    host = default_host(width, height)
    exact = host is not None and (host[0] == f"{width}x{height}" or host[0] == f"{height}x{width}")
    return exact or _generalist_default(width, height)


def check_dqn_files(path: str | Path) -> None:
    """Check a Double-DQN model or run directory's JSON before torch builds anything: a bounded
    JSON object, a ``bin`` and ``config.env`` within :func:`deeppack.limits.check_bin` and equal,
    network sizes within :mod:`deeppack.limits`, and a ``weights`` file name that stays inside
    the model's folder (no ``..``, no absolute path).

    Raises:
        ValueError: naming the file and the field.
    """
    from ..limits import MAX_HIDDEN, MAX_IMAGE_PIXELS, check_bin

    path = Path(path)
    if path.is_dir():
        js = path / "checkpoint.json"
    else:
        stem = path.with_suffix("") if path.suffix in (".json", ".safetensors") else path
        js = stem.with_suffix(".json")
    if not js.is_file():
        return  # the loader says what is missing
    doc = read_model_json(js)
    weights = doc.get("weights", js.with_suffix(".safetensors").name)
    if not isinstance(weights, str) or not weights:
        raise ValueError(f"{js}: 'weights' must be a file name, got {weights!r}")
    folder = js.parent.resolve()
    target = (js.parent / weights).resolve()
    if Path(weights).is_absolute() or target.parent != folder:
        raise ValueError(
            f"{js}: 'weights' {weights!r} is not a file in the model's folder {folder}"
        )
    b = doc.get("bin")
    if not isinstance(b, list) or len(b) != 2:
        raise ValueError(f"{js}: 'bin' must be [W, H], got {b!r:.60}")
    W, H = check_bin(*b, what=f"{js}: bin")
    cfg = doc.get("config")
    if not isinstance(cfg, dict):
        raise ValueError(f"{js}: no 'config' object (the training config) in the model file")
    env, net = cfg.get("env"), cfg.get("network")
    if not isinstance(env, dict) or not isinstance(net, dict):
        raise ValueError(f"{js}: 'config' needs 'env' and 'network' objects")
    if (env.get("width"), env.get("height")) != (W, H):
        raise ValueError(
            f"{js}: config.env is {env.get('width')!r} x {env.get('height')!r}, the bin {W} x {H}"
        )
    up, hidden = net.get("upscale", 1), net.get("hidden", 64)
    for name, v, hi in (("upscale", up, 64), ("hidden", hidden, MAX_HIDDEN)):
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= hi:
            raise ValueError(f"{js}: config.network.{name} must be an integer in 1 .. {hi}")
    if 2 * W * H * up * up > MAX_IMAGE_PIXELS:
        raise ValueError(
            f"{js}: the network's input ({W * up} x {H * up} per channel) is too large "
            f"(at most {MAX_IMAGE_PIXELS} pixels)"
        )


def _set_orient(policy: Any, path: Path, orient: str | None) -> None:
    """Set ``policy.orient`` to the caller's ``orient``, or (``None``) to the model's
    ``meta["orient"]`` when its symmetry is ``"none"`` (a caller's other symmetry drops the
    model's orient: the two do not combine); a bad value in the file names the file."""
    from_meta = orient is None
    if from_meta:
        orient = policy.meta.get("orient", "none") if policy.symmetry == "none" else "none"
    try:
        policy.orient = orient
    except ValueError as exc:
        raise ValueError(f"{path}: meta.{exc}" if from_meta else str(exc)) from None


def _generalist(path: Path, name: str | None, symmetry: str | None, orient: str | None) -> Any:
    """The generalist at ``path`` with ``symmetry`` and ``orient`` (``None``: the model's
    ``meta``, :func:`_set_orient`)."""
    from .generalist import load_generalist

    policy = load_generalist(path, name=name, symmetry=symmetry)
    _set_orient(policy, path, orient)
    return policy


def load(name_or_path: str | Path, **kwargs: Any) -> Any:
    """A trained agent as a policy, named ``agent:NAME`` (shipped) or ``agent:PATH``.

    Args:
        name_or_path: a shipped model's name (``"5x5"``, ``"paper-5x5"``; see
            :func:`shipped_models`), a model file (``.json``, ``.safetensors`` or their stem) or
            a Double-DQN training run directory.
        kwargs: ``gate=False``: a strong model without the stream gate its file names
            (:func:`_gated`); ``strips``: the strip gate (``columns`` decides while the episode
            could be a strip cut,
            :attr:`~deeppack.agents.afterstate.policy.AfterstatePolicy.looks_strip`) and
            ``squares``: the squares gate (``max-contact`` decides while every item has been a
            square, :attr:`~deeppack.agents.afterstate.policy.AfterstatePolicy.looks_square`),
            each ``True`` (on), ``False`` (off) or left out (on in bins whose sides are all at
            least :data:`~deeppack.agents.afterstate.policy.SHAPES_MIN_SIDE`); ``endgame``:
            the exact endgame (:mod:`deeppack.solvers.endgame`) decides once at most this many
            items can be left, in bins of at most 25 cells (default 4, ``0``: off; see
            :meth:`~deeppack.agents.afterstate.policy.AfterstatePolicy.set_endgame`); for a
            strong model, ``symmetry`` (the frames ``V`` is averaged
            over, see
            :data:`~deeppack.agents.afterstate.scoring.SYMMETRIES`; default: the model's
            ``meta["symmetry"]``, else ``"none"``), ``orient`` (``"none"`` or ``"stream"``, see
            :attr:`~deeppack.agents.afterstate.policy.AfterstatePolicy.orient`; default: the
            model's ``meta["orient"]`` when the symmetry is ``"none"``, else ``"none"``),
            ``skip_margin`` (a share of the bin by which
            skip must beat the best placement; default: the model's ``meta["skip_margin"]``,
            else 0) and
            :func:`~deeppack.agents.afterstate.io.load_model`'s overrides (``top_k``); for a
            Double-DQN model,
            :func:`~deeppack.agents.dqn.policy.load_dqn`'s options (``masked``, ``device``,
            ``compiled``, ``threads``).

    Returns:
        A :class:`~deeppack.agents.afterstate.policy.StrongPolicy` (numpy only, never imports
        torch) or a :class:`~deeppack.agents.dqn.policy.AgentPolicy` (needs torch).

    Raises:
        ValueError: unknown name, corrupt files, or weights that do not fit the saved config.
        ImportError: a Double-DQN model and no torch (``pip install deeppack[train]``).
    """
    if not isinstance(name_or_path, (str, Path)) or str(name_or_path) in ("", "."):
        raise ValueError(f"a model's name or path is a non-empty string, got {name_or_path!r:.60}")
    gate = kwargs.pop("gate", True)
    if not isinstance(gate, bool):
        raise ValueError(f"gate must be True or False, got {gate!r:.30}")
    from .afterstate.policy import AfterstatePolicy, pop_endgame_option, pop_shape_option

    strips, squares = pop_shape_option(kwargs, "strips"), pop_shape_option(kwargs, "squares")
    endgame = pop_endgame_option(kwargs)
    policy = _load(name_or_path, kwargs, gate)
    if isinstance(policy, AfterstatePolicy):
        policy.set_shape_gate("strip", "columns", strips)
        policy.set_shape_gate("square", "max-contact", squares)
        policy.set_endgame(endgame)
    elif True in (strips, squares) or endgame:
        raise ValueError(
            "strips, squares and endgame are a strong agent's options "
            "(a Double-DQN model has none of them)"
        )
    return policy


def _load(name_or_path: str | Path, kwargs: dict, gate: bool) -> Any:
    """:func:`load` without its ``strips`` and ``squares`` options."""
    embedded = _embedded(name_or_path, kwargs, gate)
    if embedded is not None:
        return embedded
    path, name = _resolve(name_or_path)
    from .generalist import is_generalist

    if is_generalist(path):
        symmetry = kwargs.pop("symmetry", None)
        orient = kwargs.pop("orient", None)
        if kwargs:
            raise ValueError(
                f"a generalist model takes only symmetry and orient, got {sorted(kwargs)}"
            )
        policy = _generalist(path, name, symmetry, orient)
        return _gated(policy, path) if gate else policy
    if is_strong_checkpoint(path):
        symmetry = kwargs.pop("symmetry", None)
        margin = kwargs.pop("skip_margin", None)
        orient = kwargs.pop("orient", None)
        policy = load_model(path, name=name, **kwargs)
        # the model's own defaults (its JSON's meta), unless the caller names them
        policy.symmetry = symmetry or policy.meta.get("symmetry", "none")
        _set_orient(policy, path, orient)
        from ..limits import check_finite

        if margin is not None:
            policy.skip_margin = check_finite("skip_margin", margin, 0.0, 1.0)
        elif "skip_margin" in policy.meta:  # the model's own default
            policy.skip_margin = check_finite(
                f"{path}: meta.skip_margin", policy.meta["skip_margin"], 0.0, 1.0
            )
        return _gated(policy, path) if gate else policy
    try:
        from .dqn.policy import load_dqn
    except ImportError as exc:
        if (exc.name or "").partition(".")[0] != "torch":
            raise
        raise ImportError(
            f"{name_or_path} is a Double-DQN model and needs torch: pip install deeppack[train]"
        ) from None
    check_dqn_files(path)
    return load_dqn(path, name=name, **kwargs)
