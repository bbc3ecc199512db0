"""Export a trained agent to ONNX (``deeppack export MODEL --onnx OUT.onnx``).

- A strong model becomes the graph of its value ``V`` over a batch of candidate afterstates,
  built node by node with ``onnx.helper`` from the numpy weights (no torch):
  ``afterstates (K, F) float32 -> value (K,) float32`` with a free ``K``. The members' first
  layers are one matrix product, the later layers one batched product per layer (as
  :class:`~deeppack.agents.afterstate.net.Ensemble`), then the mean over members, the residual
  scale and the perimeter prior: ``V = residual_scale * mean_m MLP_m(x) - prior * x[:, -1]``.
- A Double-DQN model's Q-network goes through torch's TorchScript-based exporter
  (``dynamo=False``: it needs no ``onnxscript``), ``observation (B, 2, H, W) uint8 -> q (B, A)``.

Either way the metadata of :mod:`deeppack.agents.onnx_policy` is written into the model's
``metadata_props``, and the bytes are loaded back with onnxruntime and checked before the file
is written. onnx, onnxruntime (and torch for a DQN) are imported inside the functions.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from .onnx_policy import OnnxSpec, policy_from_bytes

OPSET = 17
"""The ONNX operator set the graphs use."""
IR_VERSION = 8
"""The ONNX IR version written (the one that goes with opset 17)."""


def _onnx() -> Any:
    try:
        import onnx
    except ImportError:
        raise ModuleNotFoundError(
            "deeppack export --onnx needs onnx: pip install 'deeppack[onnx]'", name="onnx"
        ) from None
    return onnx


def strong_graph(policy: Any) -> bytes:
    """The serialized ONNX model of a strong policy's value ``V`` (its members' mean), with its
    metadata (the policy's symmetry, skip margin and orient included)."""
    onnx = _onnx()
    from onnx import TensorProto, helper, numpy_helper

    cfg = policy.config
    nets = policy.nets
    M, F = len(nets), cfg.n_features
    n_layers = len(nets[0].weights)
    h1 = nets[0].weights[0][0].shape[1]
    inits = [
        numpy_helper.from_array(np.concatenate([m.weights[0][0] for m in nets], axis=1), "w0"),
        numpy_helper.from_array(np.concatenate([m.weights[0][1] for m in nets]), "b0"),
        numpy_helper.from_array(np.array([0, M, h1], np.int64), "members_shape"),
        numpy_helper.from_array(np.array([-1], np.int64), "flat"),
    ]
    nodes = [
        helper.make_node("MatMul", ["afterstates", "w0"], ["z0"]),  # (K, M*h1)
        helper.make_node("Add", ["z0", "b0"], ["a0_pre"]),
        helper.make_node("Relu", ["a0_pre"], ["a0"]),
        helper.make_node("Reshape", ["a0", "members_shape"], ["a0_m"]),  # (K, M, h1)
        helper.make_node("Transpose", ["a0_m"], ["x0"], perm=[1, 0, 2]),  # (M, K, h1)
    ]
    x = "x0"
    for i in range(1, n_layers):
        w = np.stack([m.weights[i][0] for m in nets])  # (M, in, out)
        b = np.stack([m.weights[i][1] for m in nets])[:, None, :]  # (M, 1, out)
        inits += [numpy_helper.from_array(w, f"w{i}"), numpy_helper.from_array(b, f"b{i}")]
        nodes += [
            helper.make_node("MatMul", [x, f"w{i}"], [f"z{i}"]),
            helper.make_node("Add", [f"z{i}", f"b{i}"], [f"y{i}"]),
        ]
        x = f"y{i}"
        if i < n_layers - 1:
            nodes.append(helper.make_node("Relu", [x], [f"x{i}"]))
            x = f"x{i}"
    nodes += [
        helper.make_node("ReduceMean", [x], ["mean"], axes=[0], keepdims=0),  # (K, 1)
        helper.make_node("Reshape", ["mean", "flat"], ["mlp"]),  # (K,)
    ]
    v = "mlp"
    if cfg.residual_scale != 1.0:
        inits.append(numpy_helper.from_array(np.float32(cfg.residual_scale), "kappa"))
        nodes.append(helper.make_node("Mul", [v, "kappa"], ["scaled"]))
        v = "scaled"
    if cfg.prior:
        inits += [
            numpy_helper.from_array(np.array(F - 1, np.int64), "last"),
            numpy_helper.from_array(np.float32(cfg.prior), "prior"),
        ]
        nodes += [
            helper.make_node("Gather", ["afterstates", "last"], ["perimeter"], axis=1),  # (K,)
            helper.make_node("Mul", ["perimeter", "prior"], ["penalty"]),
            helper.make_node("Sub", [v, "penalty"], ["with_prior"]),
        ]
        v = "with_prior"
    nodes.append(helper.make_node("Identity", [v], ["value"]))
    graph = helper.make_graph(
        nodes,
        "deeppack_strong_value",
        [helper.make_tensor_value_info("afterstates", TensorProto.FLOAT, ["candidates", F])],
        [helper.make_tensor_value_info("value", TensorProto.FLOAT, ["candidates"])],
        inits,
    )
    model = helper.make_model(
        graph,
        opset_imports=[helper.make_opsetid("", OPSET)],
        producer_name="deeppack",
        ir_version=IR_VERSION,
        doc_string="afterstate value V over a batch of candidate afterstates",
    )
    spec = OnnxSpec(
        "strong",
        policy.name,
        cfg.width,
        cfg.height,
        rotation=True,
        input="afterstates",
        output="value",
        net=cfg,
        symmetry=policy.symmetry,
        members=M,
        skip_margin=policy.skip_margin,
        orient=policy.orient,
    )
    helper.set_model_props(model, spec.to_props())
    onnx.checker.check_model(model)
    return model.SerializeToString()


def dqn_graph(policy: Any) -> bytes:
    """The serialized ONNX model of a Double-DQN policy's Q-network, with its metadata."""
    onnx = _onnx()
    import torch
    from onnx import helper

    W, H = policy.width, policy.height
    buf = io.BytesIO()
    example = torch.zeros(1, 2, H, W, dtype=torch.uint8)
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter is deprecated, not gone
        torch.onnx.export(
            policy.net.cpu().eval(),
            (example,),
            buf,
            dynamo=False,
            input_names=["observation"],
            output_names=["q"],
            dynamic_axes={"observation": {0: "batch"}, "q": {0: "batch"}},
            opset_version=OPSET,
        )
    model = onnx.load_model_from_string(buf.getvalue())
    spec = OnnxSpec(
        "dqn",
        policy.name,
        W,
        H,
        rotation=policy.n_actions == 2 * W * H + 1,
        input="observation",
        output="q",
        actions=policy.n_actions,
        masked=policy.masked,
        skip_only_when_stuck=policy.skip_only_when_stuck,
    )
    helper.set_model_props(model, spec.to_props())
    onnx.checker.check_model(model)
    return model.SerializeToString()


def export_onnx(
    model: str | Path, out: str | Path, force: bool = False, symmetry: str | None = None
) -> Path:
    """Export a shipped model or a model path (as :func:`deeppack.load` takes) to ``out``.

    Args:
        model: a shipped model's name or a model path.
        out: the ``.onnx`` file to write (atomically).
        force: replace ``out`` if it exists.
        symmetry: a strong model's frames (default: the model's own); refused for a DQN.

    Returns:
        ``out``.

    Raises:
        ValueError: ``out`` exists without ``force`` or is a folder (checked first), an unknown
            model, a symmetry for a DQN, or an export that does not load back.
        ModuleNotFoundError: onnx / onnxruntime (or torch for a DQN) missing.
    """
    from ..fileio import atomic_write_bytes, check_out_file
    from . import load
    from .afterstate.policy import StrongPolicy

    out = check_out_file(out, force=force, flag="--onnx")
    _onnx()
    try:
        import onnxruntime  # noqa: F401 (checked now: the export is verified by loading it)
    except ImportError:
        raise ModuleNotFoundError(
            "deeppack export --onnx needs onnxruntime: pip install 'deeppack[onnx]'",
            name="onnxruntime",
        ) from None
    policy = load(model, gate=False, endgame=0)  # the model's own V (a Python gate is not exported)
    from .generalist import GeneralistPolicy

    if isinstance(policy, GeneralistPolicy):
        raise ValueError(
            f"{model} is played by the size-generic generalist (a convolutional value), which "
            "has no ONNX export: export a per-size strong model (the agent:NAME ones "
            "deeppack policies lists) or a Double-DQN model"
        )
    from .afterstate.embed import EmbeddedPolicy

    if isinstance(policy, EmbeddedPolicy):
        inner = policy.inner.name.removeprefix("agent:")
        how = "on the turned bin" if policy.turned else "padded into its own bin"
        raise ValueError(
            f"{model} is the {inner} model played {how}, which has no ONNX export: export "
            f"{inner} itself"
        )
    if isinstance(policy, StrongPolicy):
        if symmetry is not None:  # frames given: the model's orient rule does not combine
            policy.orient = "none"
            policy.symmetry = symmetry
        data = strong_graph(policy)
    else:
        if symmetry is not None:
            raise ValueError(f"{model} is a Double-DQN model: --symmetry is for strong models")
        data = dqn_graph(policy)
    policy_from_bytes(data, f"the export of {model}")  # loads back as onnx:PATH will
    atomic_write_bytes(out, data)
    return out
