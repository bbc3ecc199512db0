"""ONNX export (``deeppack export MODEL --onnx``) and the ``onnx:PATH`` policy: the same decisions
and values as the native agents on states from real episodes, one-line errors for tampered or
foreign files, no silent overwrite."""

from __future__ import annotations

import json
import sys

import numpy as np
import onnx
import pytest

from deeppack import benchmarks as B
from deeppack import load, policies
from deeppack.agents.afterstate.scoring import candidate_features, select_candidates
from deeppack.agents.onnx_export import export_onnx
from deeppack.agents.onnx_policy import PREFIX, OnnxDQNPolicy, OnnxStrongPolicy, load_onnx
from deeppack.cli import main
from deeppack.env import DeepPackEnv
from deeppack.evaluate import evaluate
from deeppack.policies.base import PolicyProtocol

N_STATES = 1000


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """``{key: path}`` of the exports the tests share (each written once)."""
    root = tmp_path_factory.mktemp("onnx")
    out = {}
    for key, model, symmetry in (
        ("10x10", "10x10", None),  # a 5-member ensemble, top-3, perimeter prior, column bias
        ("5x5", "5x5", None),  # one net, every placement scored
        ("10x10-flips", "10x10", "flips"),
    ):
        out[key] = export_onnx(model, root / f"{key}.onnx", symmetry=symmetry)
    return out


@pytest.fixture(scope="module")
def exported_dqn(tmp_path_factory):
    pytest.importorskip("torch", reason="exporting a Double-DQN model needs torch")
    return export_onnx("paper-5x5", tmp_path_factory.mktemp("onnx-dqn") / "paper-5x5.onnx")


def _play(benchmark: str, native, other, on_state, n: int = N_STATES) -> list[tuple[int, int]]:
    """Play ``benchmark``'s episodes with ``native`` for ``n`` decisions; at each state call
    ``on_state(observation, mask)``, then let both policies act. Returns ``[(native, other)]``
    actions."""
    b = B.get(benchmark)
    env = DeepPackEnv(b.width, b.height, rotation=b.rotation)
    actions: list[tuple[int, int]] = []
    for i, items in enumerate(b.sequences()):
        obs, info = env.reset(seed=i, options={"items": items})
        native.reset(seed=i)
        other.reset(seed=i)
        done = False
        while not done:
            mask = info["action_mask"]
            on_state(obs, mask)
            actions.append((native.act(obs, mask), other.act(obs, mask)))
            if len(actions) == n:
                return actions
            obs, _, term, trunc, info = env.step(actions[-1][0])
            done = term or trunc
    raise AssertionError(f"{benchmark} has fewer than {n} states")


def _turns(policy, obs, mask):
    """The ``[(w, h, feasible)]`` the acting rule scores for this state."""
    free, w, h = policy.decode(obs)
    codec = policy.codec(free, mask)
    out = []
    for o in range(codec.orientations if w != h else 1):
        feasible = codec.feasible(mask, o)
        if feasible.any():
            out.append(((h, w) if o else (w, h)) + (feasible,))
    return free, out


@pytest.mark.parametrize(
    ("key", "benchmark"),
    [("10x10", "strip-10x10"), ("10x10", "rot:strip-10x10"), ("5x5", "paper-5x5")],
    ids=["ensemble-10x10-strip", "ensemble-10x10-rotation", "single-5x5-paper"],
)
def test_onnx_strong__decisions_and_values_equal_native_on_1000_states(exported, key, benchmark):
    native = load(key, gate=False, strips=False, squares=False, endgame=0)  # its own V: no gate
    onnx_policy = policies.get(f"onnx:{exported[key]}")
    assert isinstance(onnx_policy, OnnxStrongPolicy)
    cfg = native.config
    worst = {"score": 0.0, "value": 0.0}

    def check_values(obs, mask):
        free, turns = _turns(native, obs, mask)
        if not turns:
            return
        if free.sum() == free.size:  # an empty bin: act resets the counters before scoring
            native.reset()
            onnx_policy.reset()
        for a, b in zip(native.score(free, turns), onnx_policy.score(free, turns), strict=True):
            assert np.array_equal(a.rows, b.rows) and np.array_equal(a.cols, b.cols)
            worst["score"] = max(worst["score"], float(np.abs(a.scores - b.scores).max()))
        w, h, feasible = turns[0]
        rows, cols, contact = select_candidates(free, w, h, feasible, cfg.top_k, True)
        x = candidate_features(
            free, w, h, rows, cols, contact, native._t, native._discarded,
            cfg.history, cfg.perimeter,
        )  # fmt: skip
        want = np.mean([m.values(x) for m in native.nets], axis=0)
        worst["value"] = max(worst["value"], float(np.abs(onnx_policy.values(x) - want).max()))

    actions = _play(benchmark, native, onnx_policy, check_values)
    differ = sum(a != b for a, b in actions)
    assert differ == 0, f"{differ} of {len(actions)} decisions differ"
    assert worst["score"] <= 1e-5 and worst["value"] <= 1e-5, worst


def test_onnx_strong__symmetry_frames_differ_only_between_tied_placements(exported):
    # Averaging over frames makes mirrored placements score the same up to rounding, and which
    # of two exact ties wins is then rounding noise: a decision may differ only there.
    native = load("10x10", symmetry="flips", gate=False, strips=False, squares=False)
    onnx_policy = load_onnx(exported["10x10-flips"])
    assert onnx_policy.symmetry == "flips"
    worst, ties = 0.0, []

    def check(obs, mask):
        nonlocal worst
        free, turns = _turns(native, obs, mask)
        ties.append(None)  # no tie is known here
        if not turns:
            return
        if free.sum() == free.size:  # an empty bin: act resets the counters before scoring
            native.reset()
        onnx_policy._t, onnx_policy._discarded = native._t, native._discarded
        decs = native.score(free, turns)
        for a, b in zip(decs, onnx_policy.score(free, turns), strict=True):
            worst = max(worst, float(np.abs(a.scores - b.scores).max()))
        # the acting rule: the best placement, unless skip beats it by the skip margin
        place = max(float(d.scores[:-1].max()) for d in decs)
        if float(decs[0].scores[-1]) - native.skip_margin > place:
            ties[-1] = [float(decs[0].scores[-1])]
        else:
            ties[-1] = [float(v) for d in decs for v in d.scores[:-1] if place - v <= 1e-5]

    actions = _play("strip-10x10", native, onnx_policy, check, n=300)
    assert worst <= 1e-5
    for (a, b), tied in zip(actions, ties, strict=True):
        assert a == b or (tied is not None and len(tied) > 1), "a decision differs, no tie"


def test_onnx_dqn__decisions_and_q_values_equal_native_on_1000_states(exported_dqn):
    native = load("paper-5x5")
    onnx_policy = policies.get(f"onnx:{exported_dqn}")
    assert isinstance(onnx_policy, OnnxDQNPolicy)
    assert (onnx_policy.masked, onnx_policy.skip_only_when_stuck) == (True, True)
    observations = []
    actions = _play("paper-5x5", native, onnx_policy, lambda obs, mask: observations.append(obs))
    differ = sum(a != b for a, b in actions)
    assert differ == 0, f"{differ} of {len(actions)} decisions differ"
    batch = np.stack(observations)
    assert np.abs(onnx_policy.q_values(batch) - native.q_values(batch)).max() <= 1e-5


def test_onnx_policy__follows_the_protocol_and_evaluates_as_native(exported):
    policy = policies.get(f"onnx:{exported['5x5']}")
    assert isinstance(policy, PolicyProtocol)
    assert policy.name == f"onnx:{exported['5x5']}"
    policy.reset()
    policy.reset(seed=3)
    seqs = B.get("paper-5x5").sequences(30)
    got = evaluate(f"onnx:{exported['5x5']}", 5, 5, seqs)
    # the graph is the model's V: the Python gates and endgame are not exported
    want = evaluate("agent:5x5#endgame=0", 5, 5, seqs)
    assert [r.pe for r in got] == [r.pe for r in want]


def _tampered(path, tmp_path, **changes):
    model = onnx.load(str(path))
    props = {p.key: p.value for p in model.metadata_props}
    for key, value in changes.items():
        if value is None:
            props.pop(PREFIX + key)
        else:  # bytes: written as they are (not JSON)
            props[PREFIX + key] = value.decode() if isinstance(value, bytes) else json.dumps(value)
    del model.metadata_props[:]
    onnx.helper.set_model_props(model, props)
    out = tmp_path / "tampered.onnx"
    out.write_bytes(model.SerializeToString())
    return out


def _net(**changes):
    d = {
        "width": 5, "height": 5, "hidden": [256, 64], "history": True, "top_k": 0,
        "perimeter": False, "prior": 0.0, "residual_scale": 1.0, "column_bias": 0.0,
    }  # fmt: skip
    return {**d, **changes}


TAMPERED = [
    ({"format": "other-v9"}, "not a deeppack ONNX export"),
    ({"kind": "ppo"}, "kind must be one of"),
    ({"width": None}, "metadata lacks deeppack.width"),
    ({"extra": 1}, "unknown metadata deeppack.extra"),
    ({"width": b"{not json"}, "deeppack.width is not JSON"),
    ({"width": 6}, "net is for a 5 x 5 bin"),
    ({"width": 10**9, "height": 10**9}, "too large"),
    ({"width": True}, "width must be a positive integer"),
    ({"symmetry": "spin"}, "symmetry must be one of"),
    ({"members": 0}, "members must be in 1"),
    ({"rotation": "yes"}, "rotation must be bool"),
    ({"net": _net(hidden=[10**9])}, "hidden widths must be integers"),
    ({"net": _net(history=False)}, "features"),
    ({"net": _net(top_k=-1)}, "top_k must be an integer"),
    ({"net": _net(prior=float("nan"))}, "prior must be a finite number"),
    ({"net": _net(column_bias="x")}, "column_bias must be a number"),
    ({"features": ["cells"]}, "is not the layout"),
    ({"input": "x"}, "the graph's input is 'afterstates'"),
    ({"name": "n" * 5000}, "longer than 4096"),
]


@pytest.mark.parametrize(("changes", "message"), TAMPERED, ids=[m for _, m in TAMPERED])
def test_onnx_policy__tampered_metadata_is_a_one_line_error(exported, tmp_path, changes, message):
    bad = _tampered(exported["5x5"], tmp_path, **changes)
    with pytest.raises(ValueError, match=message) as err:
        load_onnx(bad)
    assert "\n" not in str(err.value) and str(bad) in str(err.value)


def test_onnx_policy__tampered_dqn_metadata_is_a_one_line_error(exported_dqn, tmp_path):
    for changes, message in (
        ({"actions": 51}, "actions is 51, a 5 x 5 bin without rotation has 26"),
        ({"masked": False}, "skip_only_when_stuck needs masked"),
        ({"observation": "(B, H, W)"}, "observation is not"),
        ({"output": "values"}, "the graph's output is 'q'"),
    ):
        bad = _tampered(exported_dqn, tmp_path, **changes)
        with pytest.raises(ValueError, match=message) as err:
            load_onnx(bad)
        assert "\n" not in str(err.value)


def test_onnx_policy__a_file_that_is_not_an_export_is_a_one_line_error(exported, tmp_path):
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"\x08\x07garbage" * 100)
    foreign = tmp_path / "foreign.onnx"
    x = onnx.helper.make_tensor_value_info("x", onnx.TensorProto.FLOAT, ["b", 3])
    graph = onnx.helper.make_graph([onnx.helper.make_node("Relu", ["x"], ["y"])], "g", [x], [])
    graph.output.append(onnx.helper.make_tensor_value_info("y", onnx.TensorProto.FLOAT, ["b", 3]))
    model = onnx.helper.make_model(graph, opset_imports=[onnx.helper.make_opsetid("", 17)])
    model.ir_version = 8
    foreign.write_bytes(model.SerializeToString())
    for path, message in (
        (junk, "not a readable ONNX model"),
        (foreign, "not a deeppack ONNX export"),
        (exported["5x5"].with_suffix(".json"), "no ONNX model at"),
    ):
        with pytest.raises((ValueError, FileNotFoundError), match=message) as err:
            policies.get(f"onnx:{path}")
        assert "\n" not in str(err.value)


def test_onnx_policy__larger_than_the_limit_is_refused_before_parsing(exported, monkeypatch):
    import deeppack.limits

    monkeypatch.setattr(deeppack.limits, "MAX_ONNX_BYTES", 1000)
    with pytest.raises(ValueError, match="more than an ONNX model's 1000"):
        load_onnx(exported["5x5"])


def test_onnx_policy__missing_onnxruntime_names_the_extra(exported, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # import onnxruntime fails
    with pytest.raises(ModuleNotFoundError, match=r"pip install 'deeppack\[onnx\]'"):
        policies.get(f"onnx:{exported['5x5']}")
    rc = main(["evaluate", "--policy", f"onnx:{exported['5x5']}", "--episodes", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "deeppack[onnx]" in err and "\n" not in err


def test_export__refuses_to_overwrite_without_force(tmp_path, capsys):
    out = tmp_path / "m.onnx"
    out.write_bytes(b"the user's file")
    assert main(["export", "5x5", "--onnx", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "already exists; pass --force" in err and "\n" not in err
    assert out.read_bytes() == b"the user's file"
    assert main(["export", "5x5", "--onnx", str(out), "--force"]) == 0
    assert isinstance(load_onnx(out), OnnxStrongPolicy)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["no-such-model"], "no model named 'no-such-model'"),
        (["missing/dir/model.json"], "no model or checkpoint at"),
        (["8x5", "--symmetry", "d4"], "8x5 is not square"),
        (["generalist"], "generalist is played by the size-generic generalist"),
        (["7x7"], "7x7 is played by the size-generic generalist"),
        (["5x8"], "5x8 is the 8x5 model played on the turned bin"),
    ],
    ids=[
        "unknown-name",
        "missing-path",
        "symmetry-not-square",
        "generalist",
        "generalist-bin",
        "turned-model",
    ],
)
def test_export__bad_model_is_a_one_line_error_exit_2(tmp_path, capsys, argv, message):
    out = tmp_path / "m.onnx"
    assert main(["export", *argv, "--onnx", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not out.exists()


def test_onnx_strong__the_model_files_skip_margin_and_orient_travel_in_the_metadata(
    exported, tmp_path
):
    import onnx

    assert load("10x10").skip_margin == 0.01 and load_onnx(exported["10x10"]).skip_margin == 0.01
    assert load_onnx(exported["10x10"]).orient == "stream"
    assert load_onnx(exported["10x10-flips"]).orient == "none"  # frames given: no orient
    assert load_onnx(exported["5x5"]).skip_margin == 0.0
    # an export written before the fields existed has neither: it plays with no margin, no turn
    model = onnx.load(exported["10x10"])
    kept = [p for p in model.metadata_props if not p.key.endswith(("skip_margin", "orient"))]
    del model.metadata_props[:]
    model.metadata_props.extend(kept)
    onnx.save(model, tmp_path / "old.onnx")
    old = load_onnx(tmp_path / "old.onnx")
    assert old.skip_margin == 0.0 and old.orient == "none"
