"""Exported agents run with onnxruntime: ``policies.get("onnx:PATH")`` (:func:`load_onnx`).

An ONNX file written by ``deeppack export MODEL --onnx OUT.onnx``
(:mod:`deeppack.agents.onnx_export`) holds one graph and, in its ``metadata_props``, everything
needed to rebuild the policy around it (the keys of :data:`FIELDS`, each value JSON):

- a strong model (``kind = "strong"``): the graph is the value ``V`` over a batch of candidate
  afterstates, ``afterstates (K, F) float32 -> value (K,) float32``, the members' mean with the
  residual scale and the perimeter prior inside. :class:`OnnxStrongPolicy` enumerates the
  candidates in numpy exactly as :class:`~deeppack.agents.afterstate.policy.StrongPolicy` does
  (the same functions of :mod:`~deeppack.agents.afterstate.scoring`, the same acting rule of
  :class:`~deeppack.agents.afterstate.policy.AfterstatePolicy`) and scores every orientation and
  every symmetry frame of one decision in one onnxruntime call.
- a Double-DQN model (``kind = "dqn"``): the Q-network, ``observation (B, 2, H, W) uint8 -> q
  (B, A) float32``; :class:`OnnxDQNPolicy` takes the greedy action as
  :class:`~deeppack.agents.dqn.policy.AgentPolicy` does (the same action masks,
  :func:`~deeppack.agents.dqn.masks.allowed_actions`).

Loading never unpickles: the file's size is checked against
:data:`~deeppack.limits.MAX_ONNX_BYTES`, it is read whole and parsed by onnxruntime from memory
(so no external-data file is ever opened), and every metadata field and the graph's inputs and
outputs are checked before anything sized by them is built. Each problem is a one-line
``ValueError``. onnxruntime is imported only here, on first use.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..policies.base import Policy
from .afterstate.config import StrongNetConfig
from .afterstate.policy import AfterstatePolicy, check_orient
from .afterstate.scoring import (
    SYMMETRIES,
    Decision,
    candidate_features,
    finish_scores,
    frame_views,
    select_candidates,
)
from .dqn.masks import allowed_actions

FORMAT = "deeppack-onnx-v1"
"""The ``deeppack.format`` metadata value of an exported model."""

PREFIX = "deeppack."
"""Prefix of deeppack's keys in the ONNX ``metadata_props`` (other keys are left alone)."""

OBSERVATION = "(B, 2, H, W) uint8: channel 0 the bin (1 = free), 1 the item (0 on its cells)"
"""The ``deeppack.observation`` layout of a DQN graph's input."""

FIELDS: dict[str, tuple[str, ...]] = {
    "strong": (
        "format",
        "kind",
        "name",
        "width",
        "height",
        "rotation",
        "symmetry",
        "members",
        "net",
        "features",
        "input",
        "output",
    ),
    "dqn": (
        "format",
        "kind",
        "name",
        "width",
        "height",
        "rotation",
        "actions",
        "masked",
        "skip_only_when_stuck",
        "observation",
        "input",
        "output",
    ),
}
"""The metadata keys (after :data:`PREFIX`) of each kind, all required (and :data:`OPTIONAL`'s):

- ``format``: :data:`FORMAT`; ``kind``: ``"strong"`` or ``"dqn"``; ``name``: the source model;
- ``width``, ``height``: the bin in cells;
- ``rotation``: a DQN's action space has the rotation layout (``2*W*H + 1`` actions); a strong
  model is always ``true``: it turns items whenever the env's mask has that layout;
- strong: ``symmetry`` (a key of :data:`~deeppack.agents.afterstate.scoring.SYMMETRIES`),
  ``members`` (ensemble size), ``net`` (the model file's ``net`` object:
  :class:`~deeppack.agents.afterstate.config.StrongNetConfig`), ``features`` (the input's
  columns, :func:`feature_layout`), ``input`` / ``output`` (tensor names);
- dqn: ``actions`` (``A``), ``masked`` and ``skip_only_when_stuck`` (the acting rule of
  :class:`~deeppack.agents.dqn.policy.AgentPolicy`), ``observation`` (:data:`OBSERVATION`),
  ``input`` / ``output``.
"""

OPTIONAL: dict[str, tuple[str, ...]] = {"strong": ("skip_margin", "orient"), "dqn": ()}
"""Metadata keys a model may carry and older exports lack, parts of a strong model's acting rule:
``skip_margin`` (skip must beat the best placement by this share of the bin; 0 when absent) and
``orient`` (:attr:`~deeppack.agents.afterstate.policy.AfterstatePolicy.orient`; ``"none"`` when
absent)."""

MAX_PROPS = 64
"""Most ``metadata_props`` entries a model may carry."""
MAX_VALUE_CHARS = 4096
"""Longest metadata value, in characters."""


def feature_layout(cfg: StrongNetConfig) -> list[str]:
    """The columns of a strong graph's input for ``cfg``: the afterstate's cells, then the extras
    (:func:`~deeppack.agents.afterstate.scoring.candidate_features`)."""
    out = [f"cells {cfg.height}x{cfg.width} row-major, 1 = free"]
    if cfg.history:
        out += ["items seen / (W*H)", "area discarded / (W*H)"]
    if cfg.perimeter:
        out.append("free perimeter / (W*H)")
    return out


@dataclass(frozen=True)
class OnnxSpec:
    """An exported model's metadata, checked (see :data:`FIELDS`)."""

    kind: str
    name: str
    width: int
    height: int
    rotation: bool
    input: str
    output: str
    net: StrongNetConfig | None = None
    """The strong model's net config (``None`` for a DQN)."""
    symmetry: str = "none"
    members: int = 1
    actions: int = 0
    """A DQN's action count ``A`` (0 for a strong model)."""
    masked: bool = False
    skip_only_when_stuck: bool = False
    skip_margin: float = 0.0
    """A strong model's skip margin (``AfterstatePolicy.skip_margin``; 0 when absent)."""
    orient: str = "none"
    """A strong model's frame rule (``AfterstatePolicy.orient``; ``"none"`` when absent)."""

    def to_props(self) -> dict[str, str]:
        """The ``metadata_props`` that :func:`check_metadata` reads back as this spec."""
        vals: dict[str, Any] = {
            "format": FORMAT,
            "kind": self.kind,
            "name": self.name,
            "width": self.width,
            "height": self.height,
            "rotation": self.rotation,
            "input": self.input,
            "output": self.output,
        }
        if self.kind == "strong":
            assert self.net is not None
            net = {k: getattr(self.net, k) for k in StrongNetConfig.__dataclass_fields__}
            net["hidden"] = list(net["hidden"])
            vals.update(
                symmetry=self.symmetry,
                members=self.members,
                net=net,
                features=feature_layout(self.net),
                skip_margin=self.skip_margin,
                orient=self.orient,
            )
        else:
            vals.update(
                actions=self.actions,
                masked=self.masked,
                skip_only_when_stuck=self.skip_only_when_stuck,
                observation=OBSERVATION,
            )
        keys = FIELDS[self.kind] + OPTIONAL[self.kind]
        return {PREFIX + k: json.dumps(vals[k]) for k in keys if k in vals}


def _typed(where: str, key: str, value: Any, kind: type) -> Any:
    ok = isinstance(value, kind) and not (kind is int and isinstance(value, bool))
    if not ok:
        raise ValueError(f"{where}: metadata {key} must be {kind.__name__}, got {value!r:.60}")
    return value


def check_metadata(props: dict[str, str], where: str) -> OnnxSpec:
    """The :class:`OnnxSpec` in a model's ``metadata_props``, every field checked.

    Args:
        props: ``{key: value}`` strings as onnxruntime reports them.
        where: the file, for the messages.

    Raises:
        ValueError: one line naming ``where`` and the field.
    """
    from ..limits import MAX_MEMBERS, check_bin, check_finite
    from .afterstate.io import check_net_config

    if len(props) > MAX_PROPS:
        raise ValueError(f"{where}: {len(props)} metadata entries, at most {MAX_PROPS}")
    vals: dict[str, Any] = {}
    for key, text in props.items():
        if not key.startswith(PREFIX):
            continue
        if not isinstance(text, str) or len(text) > MAX_VALUE_CHARS:
            raise ValueError(f"{where}: metadata {key} is longer than {MAX_VALUE_CHARS} characters")
        try:
            vals[key[len(PREFIX) :]] = json.loads(text)
        except (json.JSONDecodeError, RecursionError):
            raise ValueError(f"{where}: metadata {key} is not JSON: {text!r:.60}") from None
    if vals.get("format") != FORMAT:
        raise ValueError(
            f"{where}: not a deeppack ONNX export (metadata {PREFIX}format is "
            f"{vals.get('format')!r:.40}, expected {FORMAT!r}); write one with deeppack export"
        )
    kind = vals.get("kind")
    if kind not in FIELDS:
        raise ValueError(f"{where}: metadata {PREFIX}kind must be one of {sorted(FIELDS)}")
    missing = [k for k in FIELDS[kind] if k not in vals]
    if missing:
        raise ValueError(f"{where}: metadata lacks {', '.join(PREFIX + k for k in missing)}")
    unknown = sorted(set(vals) - set(FIELDS[kind]) - set(OPTIONAL[kind]))
    if unknown:
        raise ValueError(f"{where}: unknown metadata {', '.join(PREFIX + k for k in unknown)}")
    name = _typed(where, "name", vals["name"], str)
    if len(name) > 1000:
        raise ValueError(f"{where}: metadata {PREFIX}name is longer than 1000 characters")
    try:
        W, H = check_bin(vals["width"], vals["height"], "metadata bin")
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    rotation = _typed(where, "rotation", vals["rotation"], bool)
    names = {}
    for key in ("input", "output"):
        v = _typed(where, key, vals[key], str)
        if not v or len(v) > 200:
            raise ValueError(f"{where}: metadata {PREFIX}{key} must be a tensor name")
        names[key] = v
    if kind == "strong":
        net = check_net_config(vals["net"], f"{where}: metadata {PREFIX}net")
        if (net.width, net.height) != (W, H):
            raise ValueError(
                f"{where}: metadata {PREFIX}net is for a {net.width} x {net.height} bin, "
                f"{PREFIX}width / height say {W} x {H}"
            )
        if not rotation:
            raise ValueError(f"{where}: metadata {PREFIX}rotation of a strong model must be true")
        symmetry = vals["symmetry"]
        if symmetry not in SYMMETRIES:
            raise ValueError(
                f"{where}: metadata {PREFIX}symmetry must be one of {', '.join(SYMMETRIES)}, "
                f"got {symmetry!r:.40}"
            )
        if W != H and any(f[0] for f in SYMMETRIES[symmetry]):
            raise ValueError(f"{where}: symmetry {symmetry!r} needs a square bin, not {W}x{H}")
        members = _typed(where, "members", vals["members"], int)
        if not 1 <= members <= MAX_MEMBERS:
            raise ValueError(f"{where}: metadata {PREFIX}members must be in 1 .. {MAX_MEMBERS}")
        if vals["features"] != feature_layout(net):
            raise ValueError(
                f"{where}: metadata {PREFIX}features {vals['features']!r:.80} is not the layout "
                f"of its net ({feature_layout(net)})"
            )
        try:  # the optional fields, each error naming its field
            margin = check_finite("skip_margin", vals.get("skip_margin", 0.0), 0.0, 1.0)
            orient = check_orient(vals.get("orient", "none"), W, H, symmetry)
        except ValueError as exc:
            raise ValueError(f"{where}: metadata {PREFIX}{exc}") from None
        return OnnxSpec(
            kind, name, W, H, rotation, names["input"], names["output"], net=net,
            symmetry=symmetry, members=members, skip_margin=margin, orient=orient,
        )  # fmt: skip
    actions = _typed(where, "actions", vals["actions"], int)
    want = (2 if rotation else 1) * W * H + 1
    if actions != want:
        raise ValueError(
            f"{where}: metadata {PREFIX}actions is {actions}, a {W} x {H} bin "
            f"{'with' if rotation else 'without'} rotation has {want}"
        )
    masked = _typed(where, "masked", vals["masked"], bool)
    stuck = _typed(where, "skip_only_when_stuck", vals["skip_only_when_stuck"], bool)
    if stuck and not masked:
        raise ValueError(f"{where}: metadata skip_only_when_stuck needs masked")
    if vals["observation"] != OBSERVATION:
        raise ValueError(f"{where}: metadata {PREFIX}observation is not {OBSERVATION!r}")
    return OnnxSpec(
        kind, name, W, H, rotation, names["input"], names["output"], actions=actions,
        masked=masked, skip_only_when_stuck=stuck,
    )  # fmt: skip


def _session(data: bytes, where: str) -> Any:
    """An onnxruntime CPU session over the model bytes ``data`` (one thread: one decision of a
    small net is fastest so)."""
    try:
        import onnxruntime as ort
    except ImportError:
        raise ModuleNotFoundError(
            "the onnx: policy needs onnxruntime: pip install 'deeppack[onnx]'", name="onnxruntime"
        ) from None
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 4  # errors come back as one exception, not printed too
    try:
        return ort.InferenceSession(data, opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own types for a corrupt graph
        why = " ".join(str(exc).split())[:200]
        raise ValueError(f"{where}: not a readable ONNX model ({why})") from None


def _check_io(session: Any, spec: OnnxSpec, where: str) -> None:
    """The graph has one input and one output, named, typed and shaped as ``spec`` says, with a
    free batch axis."""
    ins, outs = session.get_inputs(), session.get_outputs()
    if len(ins) != 1 or len(outs) != 1:
        raise ValueError(f"{where}: the graph has {len(ins)} inputs and {len(outs)} outputs, not 1")
    if spec.kind == "strong":
        assert spec.net is not None
        want_in = ("tensor(float)", [spec.net.n_features])
        want_out = ("tensor(float)", [])
    else:
        want_in = ("tensor(uint8)", [2, spec.height, spec.width])
        want_out = ("tensor(float)", [spec.actions])
    for arg, name, (dtype, dims), what in (
        (ins[0], spec.input, want_in, "input"),
        (outs[0], spec.output, want_out, "output"),
    ):
        shape = list(arg.shape)
        batch_free = bool(shape) and not isinstance(shape[0], int)
        if arg.name != name or arg.type != dtype or not batch_free or shape[1:] != dims:
            raise ValueError(
                f"{where}: the graph's {what} is {arg.name!r} {arg.type} {shape}, the metadata "
                f"needs {name!r} {dtype} [batch, {', '.join(map(str, dims))}]"
            )


def load_onnx(path: str | Path, name: str | None = None) -> OnnxStrongPolicy | OnnxDQNPolicy:
    """An exported model as a policy (``onnx:PATH``).

    Args:
        path: the ``.onnx`` file written by ``deeppack export``.
        name: the policy's name in tables (default: ``onnx:PATH``).

    Raises:
        FileNotFoundError: no such file.
        ValueError: too large, not an ONNX model, not a deeppack export, or a metadata field
            or the graph's signature that does not check (one line each).
        ModuleNotFoundError: onnxruntime is not installed (``pip install 'deeppack[onnx]'``).
    """
    from ..limits import MAX_ONNX_BYTES

    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise FileNotFoundError(f"no ONNX model at {path}")
    size = path.stat().st_size
    if size > MAX_ONNX_BYTES:
        raise ValueError(f"{where}: {size} bytes, more than an ONNX model's {MAX_ONNX_BYTES}")
    with path.open("rb") as fh:
        data = fh.read(MAX_ONNX_BYTES + 1)
    if len(data) > MAX_ONNX_BYTES:
        raise ValueError(f"{where}: more than an ONNX model's {MAX_ONNX_BYTES} bytes")
    return policy_from_bytes(data, where, name or f"onnx:{path}")


def policy_from_bytes(
    data: bytes, where: str, name: str | None = None
) -> OnnxStrongPolicy | OnnxDQNPolicy:
    """The policy of an exported model's bytes (as :func:`load_onnx`, which reads the file).

    Args:
        data: the ONNX model, serialized.
        where: what to call it in messages (the file).
        name: the policy's name (default: ``onnx:`` and ``where``).
    """
    session = _session(data, where)
    spec = check_metadata(dict(session.get_modelmeta().custom_metadata_map), where)
    _check_io(session, spec, where)
    name = name or f"onnx:{where}"
    meta = {"source": where, "model": spec.name}
    if spec.kind == "strong":
        return OnnxStrongPolicy(session, spec, name=name, meta=meta)
    return OnnxDQNPolicy(session, spec, name=name, meta=meta)


class OnnxStrongPolicy(AfterstatePolicy):
    """The strong agent with ``V`` from an exported graph: the native candidates, frames and
    acting rule, one onnxruntime call per decision.

    Args:
        session: the onnxruntime session of the graph (``afterstates (K, F) -> value (K,)``).
        spec: the checked metadata (``kind == "strong"``).
        name, meta: as :class:`~deeppack.agents.afterstate.policy.AfterstatePolicy`.
    """

    description = "strong agent exported to ONNX, run with onnxruntime"

    def __init__(self, session: Any, spec: OnnxSpec, name: str, meta: dict | None = None):
        assert spec.net is not None
        super().__init__(spec.net, name=name, meta=meta, symmetry=spec.symmetry)
        self.spec = spec
        self.skip_margin = spec.skip_margin
        self.orient = spec.orient
        self._session = session
        self._input, self._output = spec.input, spec.output

    def values(self, features: np.ndarray) -> np.ndarray:
        """``V`` of a ``(K, F)`` float32 batch of afterstate features: ``(K,)`` float32."""
        x = np.ascontiguousarray(features, np.float32)
        return self._session.run([self._output], {self._input: x})[0]

    def score(self, free: np.ndarray, items: list[tuple[int, int, np.ndarray]]) -> list[Decision]:
        """The decisions of :func:`~deeppack.agents.afterstate.scoring.score_symmetric` for each
        orientation, every frame's candidates scored in one batch."""
        if not items:
            return []
        cfg = self.config
        t, d = self._t, self._discarded
        # per orientation: (rows, cols, area, views); a view is one frame's
        # (bin, w, h, rows, cols, contact, its candidates in the bin's frame or None for "none")
        plans = []
        blocks = []  # the frames' (K_f + 1, F) features, in order
        frames = self._frames()
        for w, h, feasible in items:
            if frames == "none":
                rows, cols, contact = select_candidates(
                    free, w, h, feasible, cfg.top_k, cfg.perimeter
                )
                views = [(free, w, h, rows, cols, contact, None)]
            else:
                rows, cols, _ = select_candidates(free, w, h, feasible, cfg.top_k, False)
                views = []
                for f, wf, hf, r, c in frame_views(free, w, h, rows, cols, frames):
                    only = np.zeros(f.shape, bool)
                    only[r, c] = True
                    rf, cf, contact = select_candidates(f, wf, hf, only, cfg.top_k, cfg.perimeter)
                    views.append((f, wf, hf, rf, cf, contact, (r, c)))
            for f, wf, hf, rf, cf, contact, _ in views:
                blocks.append(
                    candidate_features(f, wf, hf, rf, cf, contact, t, d, cfg.history, cfg.perimeter)
                )
            plans.append((rows, cols, w * h, views))
        v = self.values(np.concatenate(blocks, axis=0))  # (sum of K_f + 1,)
        out, at = [], 0
        for rows, cols, area, views in plans:
            total = np.zeros(rows.size + 1, np.float32)
            for f, _, _, rf, cf, _, back in views:
                s = finish_scores(cfg, v[at : at + rf.size + 1], rf, cf, area)
                at += rf.size + 1
                if back is None:  # the bin's own frame, no averaging
                    total = s
                    continue
                grid = np.zeros(f.shape, np.float32)
                grid[rf, cf] = s[:-1]
                total[:-1] += grid[back]
                total[-1] += s[-1]
            if views[0][-1] is not None:
                total = total / len(views)
            out.append(Decision(rows, cols, total))
        return out

    def __repr__(self) -> str:
        return f"<policy {self.name}: strong {self.config.width} x {self.config.height} (onnx)>"


class OnnxDQNPolicy(Policy):
    """A Q-network exported to ONNX, acting greedily as
    :class:`~deeppack.agents.dqn.policy.AgentPolicy` does (stateless, deterministic).

    Args:
        session: the onnxruntime session (``observation (B, 2, H, W) uint8 -> q (B, A)``).
        spec: the checked metadata (``kind == "dqn"``).
        name, meta: the policy's name in tables; metadata kept for inspection.
    """

    description = "Double-DQN agent exported to ONNX, run with onnxruntime"

    def __init__(self, session: Any, spec: OnnxSpec, name: str, meta: dict | None = None):
        self.spec = spec
        self.name = name
        self.meta = meta or {}
        self.width, self.height = spec.width, spec.height
        self.n_actions = spec.actions
        self.masked = spec.masked
        self.skip_only_when_stuck = spec.skip_only_when_stuck
        self._session = session
        self._input, self._output = spec.input, spec.output

    def q_values(self, observations: np.ndarray) -> np.ndarray:
        """Q-values ``(B, A)`` float32 for a ``(B, 2, H, W)`` batch."""
        obs = np.asarray(observations)
        if obs.ndim != 4 or obs.shape[1:] != (2, self.height, self.width):
            raise ValueError(
                f"{self.name} takes observations of shape (B, 2, {self.height}, {self.width}) "
                f"(a {self.width} x {self.height} bin), got {obs.shape}"
            )
        x = np.ascontiguousarray(obs, np.uint8)
        return self._session.run([self._output], {self._input: x})[0]

    def act(self, observation: np.ndarray, action_mask: np.ndarray | None = None) -> int:
        """The greedy action for one ``(2, H, W)`` observation (among the allowed actions when
        the model acts masked and a mask is given)."""
        obs = np.asarray(observation)
        if obs.shape != (2, self.height, self.width):
            raise ValueError(
                f"{self.name} takes observations of shape (2, {self.height}, {self.width}) "
                f"(a {self.width} x {self.height} bin), got {obs.shape}"
            )
        q = self.q_values(obs[None])[0]  # (A,)
        if self.masked and action_mask is not None:
            mask = np.asarray(action_mask)
            if mask.shape != (self.n_actions,):
                raise ValueError(
                    f"{self.name}: action mask must have shape ({self.n_actions},), "
                    f"got {mask.shape}"
                )
            allowed = allowed_actions(mask[None], self.skip_only_when_stuck)[0]
            q = np.where(allowed, q, -np.inf)
        return int(np.argmax(q))

    def __repr__(self) -> str:
        return f"<policy {self.name}: dqn {self.width} x {self.height} (onnx)>"
