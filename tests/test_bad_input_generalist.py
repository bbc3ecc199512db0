"""Bad input to the surfaces added since issue 13's hardening (the generalist, ``load("WxH")``
for any bin, the stream gate, the generalist trainer and its table): each is one clear error
naming the problem, bounded in time and memory, or a documented safe behaviour; never a
traceback from deep in numpy, a silent wrong result or a replaced file."""

from __future__ import annotations

import importlib.util
import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest

from deeppack import cli
from deeppack.agents import MODELS_DIR, has_default, load
from deeppack.agents.generalist import GeneralistPolicy, load_generalist

ROOT = Path(__file__).resolve().parent.parent


def _model(tmp_path: Path, change=None, tensors=None, raw: bytes | None = None) -> Path:
    """A copy of the shipped generalist, its JSON changed by ``change(doc)`` (or replaced by
    ``raw``), its tensors by ``tensors(dict)``."""
    from safetensors.numpy import load_file, save_file

    js = tmp_path / "g.json"
    if raw is not None:
        js.write_bytes(raw)
    else:
        doc = json.loads((MODELS_DIR / "generalist.json").read_text())
        if change is not None:
            doc = change(doc) or doc
        js.write_text(json.dumps(doc))
    st = tmp_path / "g.safetensors"
    if tensors is None:
        shutil.copy(MODELS_DIR / "generalist.safetensors", st)
    else:
        t = load_file(str(MODELS_DIR / "generalist.safetensors"))
        out = tensors(t)
        if isinstance(out, bytes):
            st.write_bytes(out)
        else:
            save_file(out or t, str(st))
    return js


def _net(**fields):
    return lambda d: d["net"].update(fields)


def _obs(W: int, H: int, item: tuple[int, int] = (2, 2)) -> np.ndarray:
    o = np.ones((2, H, W), np.uint8)
    o[1, : item[1], : item[0]] = 0
    return o


# ------------------------------------------------------------- model files: found and fixed
def test_model_file__skip_margin_is_read_not_dropped(tmp_path):
    assert load_generalist(_model(tmp_path, _net(skip_margin=0.05))).net.config.skip_margin == 0.05


@pytest.mark.parametrize(
    "field, value",
    [
        ("skip_margin", float("nan")),
        ("skip_margin", -1),
        ("skip_margin", "x"),
        ("skip_margin", None),
        ("skip_margin", 1e9),
        ("prior", 1e308),
        ("residual_scale", 1e308),
        ("column_bias", 1e308),
        ("column_bias", -1e308),
    ],
)
def test_model_file__scales_not_finite_in_float32_are_one_line_errors(tmp_path, field, value):
    with pytest.raises(ValueError, match=f"net {field} must be a"):
        load_generalist(_model(tmp_path, _net(**{field: value})))


@pytest.mark.parametrize(
    "extra", [{"weights": "../../../etc/passwd"}, {"members": 10**9}, {"bin": [5, 5]}]
)
def test_model_file__unknown_top_level_fields_are_refused_not_ignored(tmp_path, extra):
    with pytest.raises(ValueError, match="unknown fields"):
        load_generalist(_model(tmp_path, lambda d: d.update(extra)))


def test_gate__a_fallback_of_one_bin_for_the_any_bin_generalist_is_refused_at_load(tmp_path):
    js = _model(tmp_path, lambda d: d["meta"].update(oversubscribed={"fallback": "agent:5x5"}))
    with pytest.raises(ValueError, match="agent:5x5 plays a 5 x 5 bin, the model any bin"):
        load(str(js))


def test_gate__a_fallback_for_any_bin_still_loads(tmp_path):
    js = _model(tmp_path, lambda d: d["meta"].update(oversubscribed={"fallback": "random"}))
    assert load(str(js)).fallback.name == "random"


# ------------------------------------------------------------------ act(): found and fixed
@pytest.mark.parametrize("top_k", [0, 4096])
def test_act__a_decision_too_large_for_memory_is_one_line_error_before_allocating(tmp_path, top_k):
    policy = load_generalist(_model(tmp_path, _net(top_k=top_k)))
    with pytest.raises(ValueError, match="MAX_DECISION_BYTES"):
        policy.act(_obs(100, 100, (50, 50)))


def test_act__the_feature_cache_stays_within_the_decision_budget(tmp_path, monkeypatch):
    """With ``top_k`` 0 the cache held one feature map per placement: 6.9 GB on 100 x 100 for a
    unit item. Beyond the budget it keeps fewer, and decides the same."""
    js = _model(tmp_path, _net(top_k=0))
    want = load_generalist(js).act(_obs(40, 40, (1, 1)))
    budget = 20 * 2**20
    monkeypatch.setattr("deeppack.limits.MAX_DECISION_BYTES", budget)
    policy = load_generalist(js)
    assert policy.act(_obs(40, 40, (1, 1))) == want < 1600
    sizes = [v.nbytes for v in policy._cache.values()]
    assert 1 <= len(sizes) < 1600 and sum(sizes) <= budget


@pytest.mark.filterwarnings("ignore:overflow encountered", "ignore:invalid value encountered")
def test_act__scores_overflowing_float32_are_one_line_error(tmp_path):
    def big(t):
        t["mlp.0.weight"] = np.full_like(t["mlp.0.weight"], 3e38)

    policy = load_generalist(_model(tmp_path, tensors=big))
    with pytest.raises(ValueError, match="not finite"):
        policy.act(_obs(7, 7))


@pytest.mark.parametrize("name, side", [("7x7", 7), ("20x20", 20), ("generalist", 20)])
def test_act__an_item_that_fills_the_bin_is_placed_not_skipped(name, side):
    """It was skipped on 7x7 and 20x20: PE 0 where placing it gives 1."""
    assert load(name).act(_obs(side, side, (side, side))) == 0


@pytest.mark.parametrize("obs", [np.ones(7), np.float32(1)], ids=["1-D", "scalar"])
def test_act__an_observation_not_3d_names_the_shape(obs):
    with pytest.raises(ValueError, match=r"must be the env's \(2, H, W\) array"):
        load("generalist").act(obs)


def test_act__agent_wxh_refuses_another_bin_as_a_model_does():
    with pytest.raises(ValueError, match="agent:9x9 is for a 9 x 9 bin, the observation is 7 x 7"):
        load("9x9").act(_obs(7, 7))
    assert load("generalist").act(_obs(7, 7)) < 49  # agent:generalist plays any bin


# --------------------------------------------------------------- load("WxH"): found and fixed
@pytest.mark.parametrize("name", ["", ".", 5, None, b"5x5"])
def test_load__a_name_that_is_not_a_string_is_one_line_error(name):
    with pytest.raises(ValueError, match="non-empty string"):
        load(name)


@pytest.mark.parametrize("kw", [{"gate": "no"}, {"gate": 0}, {"embed": "no"}])
def test_load__gate_and_embed_must_be_booleans(kw):
    with pytest.raises(ValueError, match="must be True or False"):
        load("7x7", **kw)


def test_load__embed_with_no_model_holding_the_bin_says_so():
    with pytest.raises(ValueError, match="no shipped default model's bin holds 41 x 41"):
        load("41x41", embed=True)


@pytest.mark.parametrize("W, H", [(41, 41), (64, 64), (3, 100), (100, 3), (256, 256)])
def test_load__bins_beyond_the_generalists_training_are_not_a_silent_default(W, H):
    """The generalist skipped small items on empty 64x64, 100x100 and 100x3 bins (PE 0 where
    max contact packs all); README: load("WxH") serves sides up to 40."""
    with pytest.raises(ValueError, match="sides up to 40"):
        load(f"{W}x{H}")
    assert not has_default(W, H)
    from deeppack.commands.evaluate import default_policies

    assert default_policies(W, H) == ["max-contact"]


def test_pack__a_grid_beyond_40_falls_back_to_max_contact_saying_why(capsys):
    assert cli.main(["pack", "--example", "--no-image", "--json", "--grid", "41x41"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["policy"] == "max-contact" and "41 x 41" in out["policy_note"]


# ------------------------------------------------------------------------ already handled
@pytest.mark.parametrize(
    "name, match",
    [
        ("0x5", "no model named '0x5'"),
        ("5x", "no model named '5x'"),
        ("-3x4", "no model named '-3x4'"),
        ("5X5", "no model named '5X5'"),
        (" 5x5", "no model named ' 5x5'"),
        ("05x5", "no model named '05x5'"),
        ("1025x1", "too large"),
        ("99999999999999x1", "too large"),
    ],
)
def test_load__bad_wxh_strings_are_one_line_errors(name, match):
    with pytest.raises(ValueError, match=match):
        load(name)


@pytest.mark.parametrize("name, kind", [("33x2", GeneralistPolicy), ("40x39", GeneralistPolicy)])
def test_load__bins_up_to_40_get_the_generalist(name, kind):
    assert isinstance(load(name), kind) and load(name).bin_size == tuple(
        int(v) for v in name.split("x")
    )


def test_load__a_turned_default_model_is_played_turned_and_rejects_options():
    assert load("5x8").turned
    with pytest.raises(ValueError, match="is the generalist, which takes"):
        load("7x7", top_k=3)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"raw": b"[1, 2]"}, "a model file is a JSON object, got a list"),
        ({"raw": b""}, "not a valid deeppack JSON file"),
        ({"raw": b'{"format": "deeppack-generalist-v1", "net": ' + b"[" * 100_000}, "too deep"),
        ({"change": lambda d: {k: v for k, v in d.items() if k != "net"}}, "'net' must be"),
        ({"change": lambda d: d.update(net=[1])}, "'net' must be an object"),
        ({"change": lambda d: d.update(meta=[])}, "'meta' must be an object"),
        ({"change": _net(channels="8,16")}, "net channels must be a list"),
        ({"change": _net(channels=[1024] * 64)}, "parameters, over"),
        ({"change": _net(hidden=[-5])}, "net hidden must be a list"),
        ({"change": _net(coords="yes")}, "net coords must be true or false"),
        ({"change": _net(top_k=-3)}, "net top_k must be an integer"),
        ({"change": _net(top_k=True)}, "net top_k must be an integer"),
        ({"change": _net(prior=float("nan"))}, "net prior must be a finite number"),
        ({"change": _net(residual_scale="1")}, "net residual_scale must be a number"),
        ({"change": _net(width=5)}, "unknown net fields"),
        (
            {"tensors": lambda t: {k: v for k, v in t.items() if k != "conv.0.bias"}},
            "missing tensors",
        ),
        ({"tensors": lambda t: t.update(x=np.zeros(3, np.float32))}, "not in the config"),
        ({"tensors": lambda t: t.update({"conv.0.bias": np.zeros(9, np.float32)})}, "has shape"),
        (
            {"tensors": lambda t: t.update({"conv.0.bias": np.zeros(8, np.int32)})},
            "not a float tensor",
        ),
        (
            {"tensors": lambda t: t.update({"conv.0.bias": np.full(8, np.nan, np.float32)})},
            "NaN or infinite",
        ),
        ({"tensors": lambda t: b"\xff" * 100}, "not a readable safetensors file"),
    ],
)
def test_model_file__bad_content_is_one_line_error(tmp_path, kwargs, match):
    with pytest.raises(ValueError, match=match):
        load_generalist(_model(tmp_path, **kwargs))


def test_model_file__a_header_claiming_a_40_gb_tensor_is_refused_without_reading_it(tmp_path):
    hdr = json.dumps(
        {"conv.0.weight": {"dtype": "F32", "shape": [100000, 100000], "data_offsets": [0, 4e10]}}
    ).encode()
    data = struct.pack("<Q", len(hdr)) + hdr + b"\0" * 64
    with pytest.raises(ValueError, match="not a readable safetensors file"):
        load_generalist(_model(tmp_path, tensors=lambda t: data))


@pytest.mark.parametrize(
    "obs, match",
    [
        (np.where(np.arange(98).reshape(2, 7, 7) == 3, np.nan, 1.0), "must be 0 or 1"),
        (_obs(7, 7) * 2, "must be 0 or 1"),
        (_obs(7, 7).astype(str), "numeric"),
        (np.ones((2, 0, 7)), "positive integer"),
        (_obs(300, 300), "too large"),
        (np.ones((3, 7, 7)), r"\(2, H, W\)"),
    ],
    ids=["nan", "two", "text", "empty", "too-big", "three-channels"],
)
def test_act__bad_observations_are_one_line_errors(obs, match):
    for name in ("generalist", "5x8"):
        with pytest.raises(ValueError, match=match):
            load(name).act(obs)


def test_act__a_mask_of_the_wrong_shape_or_an_irregular_item_is_one_line_error():
    policy = load("generalist")
    with pytest.raises(ValueError, match="action mask must have shape"):
        policy.act(_obs(7, 7), np.ones(10))
    irregular = _obs(7, 7)
    irregular[1, 0, 1] = 1  # an L of three cells
    with pytest.raises(ValueError, match="packs rectangles only"):
        policy.act(irregular)


def test_act__bool_observations_and_no_item_are_documented_safe():
    policy = load("generalist")
    assert policy.act(_obs(7, 7).astype(bool)) == policy.act(_obs(7, 7))
    assert policy.act(np.ones((2, 7, 7))) == 49  # no item: skip


def test_evaluate__a_bad_agent_name_is_one_line_exit_2(capsys):
    argv = ["evaluate", "--no-optimum", "--no-progress", "--policy", "agent:0x5"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("deeppack evaluate: error: no model named '0x5'") and "\n" not in err


# ------------------------------------------------------------------ the generalist trainer
def _train(argv: list[str], capsys) -> tuple[int, str]:
    pytest.importorskip("torch")
    from deeppack.training.generalist import main

    rc = main(argv)
    return rc, capsys.readouterr().err.strip()


@pytest.mark.parametrize(
    "flags, match",
    [
        (["--channels", "abc"], "--channels must be integers"),
        (["--channels", "0"], "net channels must be a list"),
        (["--channels", "100000"], "net channels must be a list"),
        (["--hidden", "8,,8"], "--hidden must be integers"),
        (["--families", "nosuch"], "unknown generator 'nosuch'"),
        (["--rounds", "-3"], "--rounds must be an integer"),
        (["--batch-size", "0"], "--batch-size must be an integer"),
        (["--replay-per-size", "1000000000000"], "--replay-per-size must be an integer"),
        (["--val-per-cell", "1000000000"], "--val-per-cell must be an integer"),
        (["--episodes-per-round", "1000000000"], "--episodes-per-round must be an integer"),
        (["--branch-points", "1000000000"], "--branch-points must be an integer"),
        (["--val-every", "0"], "--val-every must be an integer"),
        (["--seed", "-1"], "--seed must be an integer"),
        (["--lr", "nan"], "--lr must be a finite number"),
        (["--eps-start", "2"], "--eps-start must be a finite number"),
        (["--big-share", "nan"], "--big-share must be a finite number"),
        (["--abs-weight", "inf"], "--abs-weight must be a finite number"),
        (["--time-budget-s", "-1"], "--time-budget-s must be a finite number"),
        (["--skip-margin", "nan"], "skip_margin must be a finite number"),
        (["--init", "nosuch.json"], "not found"),
        (["--rollout-model", "nosuch.json"], "not found"),
    ],
)
def test_train_cli__bad_options_are_one_line_exit_2_before_any_work(tmp_path, capsys, flags, match):
    rc, err = _train(["--out", str(tmp_path / "m"), *flags], capsys)
    assert rc == 2 and match in err and "\n" not in err, err
    assert not any(tmp_path.iterdir())


def test_train_cli__two_rollout_policies_are_refused(tmp_path, capsys):
    js = _model(tmp_path)
    argv = ["--out", str(tmp_path / "m"), "--rollout-model", str(js), "--prior-rollouts"]
    rc, err = _train(argv, capsys)
    assert rc == 2 and "name two rollout policies" in err and "\n" not in err


def test_train_cli__init_of_another_shape_is_refused(tmp_path, capsys):
    js = _model(tmp_path)
    rc, err = _train(["--out", str(tmp_path / "m"), "--init", str(js), "--channels", "4"], capsys)
    assert rc == 2 and "this run asks for channels [4]" in err


@pytest.mark.parametrize("target", ["m.json", "m.safetensors", "run.log", "folder"])
def test_train_cli__never_replaces_a_file_without_force(tmp_path, capsys, target):
    path = tmp_path / target
    if target == "folder":
        path.mkdir()
        out = str(path)
    else:
        path.write_text("precious")
        out = str(tmp_path / "m")
    argv = ["--out", out, "--log", str(tmp_path / "run.log")]
    rc, err = _train(argv, capsys)
    assert rc == 2 and ("--force" in err or "is a folder" in err)
    assert target == "folder" or path.read_text() == "precious"


def test_train_cli__skip_margin_survives_the_model_file(tmp_path, capsys):
    argv = ["--out", str(tmp_path / "m"), "--rounds", "0", "--val-per-cell", "1"]
    argv += ["--channels", "4", "--hidden", "8", "--skip-margin", "0.05"]
    rc, _ = _train(argv, capsys)
    assert rc == 0
    assert load_generalist(tmp_path / "m.json").net.config.skip_margin == 0.05


def test_train_cli__out_and_log_in_missing_folders_are_made(tmp_path, capsys):
    """--out and --log in folders that do not exist yet: made, as the CLI's --out folders are
    (the log used to be a FileNotFoundError traceback after the run had started)."""
    out, log = tmp_path / "a" / "b" / "m.json", tmp_path / "c" / "log.csv"
    argv = ["--out", str(out), "--log", str(log), "--rounds", "0", "--val-per-cell", "1"]
    rc, _ = _train(argv + ["--channels", "4", "--hidden", "8"], capsys)
    assert rc == 0 and out.is_file() and log.is_file()


# --------------------------------------------------------------- benchmarks/generalist_table.py
def _table(argv: list[str], monkeypatch, capsys) -> str:
    spec = importlib.util.spec_from_file_location(
        "generalist_table", ROOT / "benchmarks" / "generalist_table.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    monkeypatch.setattr("sys.argv", ["generalist_table.py", *argv])
    with pytest.raises(SystemExit) as exc:
        mod.main()
    assert exc.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--benchmark", "nosuch"], "unknown benchmark 'nosuch'"),
        (["--benchmark", "file:x.jsonl"], "unknown benchmark"),
        (["--episodes", "0"], "--episodes must be at least 1"),
        (["--workers", "0"], "--workers must be a positive integer"),
        (["--workers", "4096"], "pass --force"),
        (["--json", "/no/such/folder/x.json"], "no such folder"),
    ],
)
def test_generalist_table__bad_options_are_refused_before_any_work(
    monkeypatch, capsys, argv, match
):
    assert match in _table(argv, monkeypatch, capsys)


def test_generalist_table__json_never_replaces_a_file_without_force(tmp_path, monkeypatch, capsys):
    out = tmp_path / "t.json"
    out.write_text("precious")
    err = _table(["--episodes", "1", "--json", str(out)], monkeypatch, capsys)
    assert "--force" in err and out.read_text() == "precious"


def test_generalist_table__an_agent_of_another_bin_is_a_row_saying_none(monkeypatch, capsys):
    spec = importlib.util.spec_from_file_location(
        "generalist_table", ROOT / "benchmarks" / "generalist_table.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    argv = ["--episodes", "1", "--benchmark", "paper-unit-3x3", "--agent", "agent:5x5"]
    monkeypatch.setattr("sys.argv", ["generalist_table.py", *argv])
    monkeypatch.setattr(mod.policies, "available", lambda: ["max-contact"])
    mod.main()
    assert "| paper-unit-3x3 | 3x3 | none (ValueError) |" in capsys.readouterr().out
