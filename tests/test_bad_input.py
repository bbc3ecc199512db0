"""Bad input becomes one clear line, bounded in time and memory (issue 13).

Each case is a file, a flag or an argument a new (or hostile) user gives; each must raise a
``ValueError`` (exit status 2 and one line on the command line) naming the problem, before
anything large is allocated or any work is done.
"""

from __future__ import annotations

import json
import os
import threading

import numpy as np
import pytest

from deeppack import benchmarks, cli
from deeppack.generators import make_generator, read_jsonl
from deeppack.limits import MAX_ITEMS, MAX_LINE_BYTES
from deeppack.policies import available


def _one_line_error(argv: list[str], capsys: pytest.CaptureFixture) -> str:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"deeppack {argv[0]}: error:") and "\n" not in err, err
    return err


# ---------------------------------------------------------------------- JSON Lines files
GOOD = '{"bin": [3, 3], "items": [[1, 1], [2, 2]]}\n'

FILE_CASES = {
    "empty-items": ('{"bin": [3, 3], "items": []}\n', "is empty"),
    "nested-100000-deep": ("[" * 100_000 + "]" * 100_000 + "\n", "nested too deep"),
    "giant-bin": ('{"bin": [100000, 100000], "items": [[1, 1]]}\n', "too large"),
    "bool-bin": ('{"bin": [true, 3], "items": [[1, 1]]}\n', "positive integers"),
    "unknown-key": ('{"bin": [3, 3], "items": [[1, 1]], "seed": 4}\n', "unknown keys"),
    "top-level-list": ("[[3, 3], [[1, 1]]]\n", "expected an object"),
    "item-too-big": ('{"bin": [3, 3], "items": [[4, 1]]}\n', "does not fit"),
    "float-item": ('{"bin": [3, 3], "items": [[1.5, 1]]}\n', "integer"),
    "items-not-list": ('{"bin": [3, 3], "items": "11"}\n', "list"),
    "bad-json": ('{"bin": [3, 3], "items": [[1, 1]\n', "malformed"),
}


@pytest.mark.parametrize("text,match", FILE_CASES.values(), ids=FILE_CASES.keys())
def test_read_jsonl__bad_line_is_one_clear_error_naming_file_and_line(tmp_path, text, match):
    path = tmp_path / "eps.jsonl"
    path.write_text(GOOD + text)
    with pytest.raises(ValueError, match=match) as exc:
        read_jsonl(path)
    assert str(path) in str(exc.value) and "line 2" in str(exc.value)


def test_read_jsonl__blank_file_has_no_episodes(tmp_path):
    path = tmp_path / "blank.jsonl"
    path.write_text("\n\n")
    with pytest.raises(ValueError, match="no episodes"):
        read_jsonl(path)


@pytest.mark.parametrize(
    "data",
    [GOOD.encode("utf-16"), GOOD.encode() + b'{"bin": [3, 3], "items": [[1, 1]]}\xff\n'],
    ids=["utf-16", "bad-utf-8"],
)
def test_read_jsonl__not_utf8_names_file_and_line(tmp_path, data):
    path = tmp_path / "eps.jsonl"
    path.write_bytes(data)
    with pytest.raises(ValueError, match=r"line \d+: not UTF-8") as exc:
        read_jsonl(path)
    assert str(path) in str(exc.value)


def test_read_jsonl__line_too_long_is_refused_without_reading_it_whole(tmp_path):
    path = tmp_path / "long.jsonl"
    path.write_text(
        '{"bin": [3, 3], "items": [' + "[1, 1], " * (MAX_LINE_BYTES // 8) + "[1, 1]]}\n"
    )
    with pytest.raises(ValueError, match="longer than"):
        read_jsonl(path)


def test_read_jsonl__too_many_items_per_episode(tmp_path):
    path = tmp_path / "many.jsonl"
    path.write_text(json.dumps({"bin": [3, 3], "items": [[1, 1]] * (MAX_ITEMS + 1)}) + "\n")
    with pytest.raises(ValueError, match=f"at most {MAX_ITEMS}"):
        read_jsonl(path)


@pytest.mark.parametrize("kind", ["fifo", "folder"])
def test_read_jsonl__not_a_regular_file_is_never_opened(tmp_path, kind):
    path = tmp_path / "eps.jsonl"
    if kind == "fifo":
        os.mkfifo(path)
    else:
        path.mkdir()
    result: list = []
    t = threading.Thread(target=lambda: result.append(_raises(read_jsonl, path)), daemon=True)
    t.start()
    t.join(5)
    assert not t.is_alive(), "read_jsonl hung on a FIFO"
    assert "not a regular file" in result[0]


def _raises(fn, *args) -> str:
    try:
        fn(*args)
    except ValueError as exc:
        return str(exc)
    return "no error"


def test_read_jsonl__limit_reads_only_the_lines_needed(tmp_path):
    path = tmp_path / "big.jsonl"
    path.write_text(GOOD * 10 + "this line is never read\n")
    assert len(read_jsonl(path, limit=10)) == 10
    bench = benchmarks.get(f"file:{path}", limit=10)
    assert bench.episodes == 10 and len(bench.sequences()) == 10


def test_cli_evaluate__bad_file_is_one_line(tmp_path, capsys):
    path = tmp_path / "eps.jsonl"
    path.write_text('{"bin": [3, 3], "items": []}\n')
    err = _one_line_error(["evaluate", "--benchmark", f"file:{path}", "--no-optimum"], capsys)
    assert "line 1" in err and "is empty" in err


def test_cli_evaluate__more_episodes_than_the_benchmark_says_so(capsys):
    argv = ["evaluate", "--benchmark", "paper-unit-3x3", "--episodes", "100000"]
    assert cli.main(argv + ["--policy", "first-fit", "--no-optimum", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "paper-unit-3x3 has 100 episodes; running all 100, not 100000" in err


# ---------------------------------------------------------------------- generators, flags
@pytest.mark.parametrize(
    "spec",
    ["mix:cut=nan", "mix:cut=inf", "mix:cut=-1", "mix:cut=0", "mix:cut=x"],
    ids=["nan", "inf", "negative", "zero", "text"],
)
def test_make_generator__bad_mixture_weight_fails_at_make(spec):
    with pytest.raises(ValueError, match="weight"):
        make_generator(spec)


@pytest.mark.parametrize(
    "argv,match",
    [
        (["train", "--bin", "5000x5000"], "too large"),
        (["train", "--bin", "100x100"], "too large to train"),
        (["train", "--set", 'dqn.batch_size="abc"', "--preset", "paper"], "int"),
        (["train", "--set", "dqn.gamma=NaN", "--preset", "paper"], "finite"),
        (["evaluate", "--workers", "100000"], "cores"),
        (["evaluate", "--workers", "0"], "positive"),
        (["reproduce", "--workers", "100000"], "cores"),
        (["evaluate", "--episodes", "0"], "at least 1"),
    ],
    ids=[
        "train-bin-5000",
        "train-bin-100",
        "set-batch-abc",
        "set-gamma-nan",
        "evaluate-workers-huge",
        "evaluate-workers-0",
        "reproduce-workers-huge",
        "episodes-0",
    ],
)
def test_cli__bad_flags_are_one_line_before_any_work(argv, match, capsys):
    pytest.importorskip("torch") if argv[0] == "train" else None
    assert match in _one_line_error(argv, capsys)


def test_new_run_dir__generator_string_never_leaves_runs():
    from pathlib import Path

    from deeppack.training.common import new_run_dir

    for gen in ("file:../../../../g.jsonl", "../..", "/etc/passwd", "mix:cut=1,file:/x/../y"):
        path = new_run_dir(None, f"{gen}-5x5", "paper", 0, ())
        assert path.parent == Path("runs") and ".." not in path.parts, path
        assert path.resolve().parent == Path("runs").resolve()


# ---------------------------------------------------------------------- model files
def _strong_copy(tmp_path, edit=None, doc_text=None, name="m"):
    """A copy of the shipped 3x3 strong model under ``tmp_path``, its JSON edited."""
    import shutil

    from deeppack.agents.afterstate import MODELS_DIR

    shutil.copy(MODELS_DIR / "3x3.safetensors", tmp_path / f"{name}.safetensors")
    doc = json.loads((MODELS_DIR / "3x3.json").read_text())
    if edit is not None:
        edit(doc)
    js = tmp_path / f"{name}.json"
    js.write_text(doc_text if doc_text is not None else json.dumps(doc))
    return js


def _set(path: str, value):
    def edit(doc):
        *head, last = path.split(".")
        d = doc
        for k in head:
            d = d[k]
        d[last] = value

    return edit


def _drop(key: str):
    return lambda doc: doc.pop(key)


STRONG_CASES = {
    "string-width": (_set("net.width", "3"), "positive integer"),
    "giant-bin": (_set("net.width", 20000), "too large"),
    "hidden-negative": (_set("net.hidden", [-5]), "hidden"),
    "hidden-not-list": (_set("net.hidden", 64), "hidden"),
    "hidden-huge": (_set("net.hidden", [10**9, 64]), "hidden"),
    "residual-nan": (_set("net.residual_scale", float("nan")), "residual_scale"),
    "prior-overflows-float32": (_set("net.prior", 1e308), "prior"),
    "column-bias-overflows-float32": (_set("net.column_bias", -1e308), "column_bias"),
    "residual-string": (_set("net.residual_scale", "1"), "residual_scale"),
    "top-k-negative": (_set("net.top_k", -3), "top_k"),
    "top-k-float": (_set("net.top_k", 2.5), "top_k"),
    "prior-inf": (_set("net.prior", float("inf")), "prior"),
    "history-string": (_set("net.history", "yes"), "history"),
    "unknown-field": (_set("net.depth", 3), "unknown net fields"),
    "members-1e9": (_set("members", 1_000_000_000), "members"),
    "members-2-for-one": (_set("members", 2), "missing tensors"),
    "members-string": (_set("members", "2"), "members"),
    "no-net": (_drop("net"), "no 'net'"),
    "net-not-object": (_set("net", [3, 3]), "'net' must be an object"),
    "meta-not-object": (_set("meta", 5), "'meta'"),
    "skip-margin-string": (_set("meta.skip_margin", "0.01"), "meta.skip_margin must be a number"),
    "skip-margin-negative": (_set("meta.skip_margin", -0.5), "meta.skip_margin must be"),
    "skip-margin-nan": (_set("meta.skip_margin", float("nan")), "meta.skip_margin must be"),
    "wrong-bin-for-weights": (_set("net.width", 4), "shape"),
}


@pytest.mark.parametrize("edit,match", STRONG_CASES.values(), ids=STRONG_CASES.keys())
def test_load__bad_strong_model_field_is_one_clear_error(tmp_path, edit, match):
    import deeppack

    js = _strong_copy(tmp_path, edit)
    with pytest.raises(ValueError, match=match):
        deeppack.load(str(js))


@pytest.mark.parametrize(
    "text",
    ["[1, 2, 3]", "[" * 100_000 + "]" * 100_000, "\xff\xfe{", '"a string"'],
    ids=["top-level-list", "nested-100000", "not-utf8", "top-level-string"],
)
def test_load__model_json_not_an_object_is_one_clear_error(tmp_path, text):
    import deeppack

    js = _strong_copy(tmp_path)
    js.write_bytes(text.encode("latin-1"))
    with pytest.raises(ValueError, match="model file|not a"):
        deeppack.load(str(js))


def test_load__non_finite_weights_refused(tmp_path):
    from safetensors.numpy import load_file, save_file

    import deeppack

    js = _strong_copy(tmp_path)
    st = js.with_suffix(".safetensors")
    tensors = load_file(str(st))
    tensors["layers.0.bias"][0] = np.nan
    save_file(tensors, str(st))
    with pytest.raises(ValueError, match="NaN or infinite"):
        deeppack.load(str(js))


def test_load__user_model_is_named_by_its_path_not_the_shipped_name(tmp_path):
    import deeppack

    js = _strong_copy(tmp_path, name="paper-5x5")
    assert deeppack.load(str(js)).name == f"agent:{js}"


def _dqn_copy(tmp_path, edit=None):
    import shutil

    from deeppack.agents.afterstate import MODELS_DIR

    shutil.copy(MODELS_DIR / "paper-3x3.safetensors", tmp_path / "d.safetensors")
    doc = json.loads((MODELS_DIR / "paper-3x3.json").read_text())
    doc["weights"] = "d.safetensors"
    if edit is not None:
        edit(doc)
    js = tmp_path / "d.json"
    js.write_text(json.dumps(doc))
    return js


DQN_CASES = {
    "giant-bin": (lambda d: d.update(bin=[20000, 20000]), "too large"),
    "bin-vs-config": (lambda d: d.update(bin=[4, 4]), "config.env"),
    "weights-parent": (lambda d: d.update(weights="../../etc/x.safetensors"), "model's folder"),
    "weights-absolute": (lambda d: d.update(weights="/etc/passwd"), "model's folder"),
    "weights-not-str": (lambda d: d.update(weights=5), "file name"),
    "no-config": (lambda d: d.pop("config"), "'config'"),
    "upscale-huge": (_set("config.network.upscale", 10**6), "upscale"),
    "hidden-negative": (_set("config.network.hidden", -5), "hidden"),
}


@pytest.mark.parametrize("edit,match", DQN_CASES.values(), ids=DQN_CASES.keys())
def test_load__bad_dqn_model_checked_before_torch_builds_anything(tmp_path, edit, match):
    from deeppack.agents import check_dqn_files

    js = _dqn_copy(tmp_path, edit)
    with pytest.raises(ValueError, match=match):
        check_dqn_files(js)


def test_load__good_dqn_copy_passes_the_check(tmp_path):
    from deeppack.agents import check_dqn_files

    check_dqn_files(_dqn_copy(tmp_path))


def test_load__dqn_json_claiming_a_giant_bin_fails_before_any_allocation(tmp_path):
    pytest.importorskip("torch")
    import deeppack

    def giant(d):
        d["bin"] = [20000, 20000]
        d["config"]["env"].update(width=20000, height=20000)

    with pytest.raises(ValueError, match="too large"):
        deeppack.load(str(_dqn_copy(tmp_path, giant)))


# ---------------------------------------------------------------------- vision inputs
def _png_header_only(path, width: int, height: int, bit_depth: int = 16) -> None:
    """A PNG whose IHDR claims ``width x height`` (greyscale) and holds no pixel data."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IEND", b""))


def _npy_header_only(path, shape) -> None:
    with open(path, "wb") as fh:
        np.lib.format.write_array_header_1_0(
            fh, {"descr": "<f4", "fortran_order": False, "shape": shape}
        )


@pytest.mark.parametrize(
    "make,reader",
    [
        (lambda p: _png_header_only(p.with_suffix(".png"), 20000, 20000), "depth"),
        (lambda p: _png_header_only(p.with_suffix(".png"), 100_000, 100_000), "depth"),
        (lambda p: _npy_header_only(p.with_suffix(".npy"), (20000, 20000)), "depth"),
        (lambda p: _png_header_only(p.with_suffix(".png"), 20000, 20000), "mask"),
        (lambda p: _npy_header_only(p.with_suffix(".npy"), (20000, 20000)), "mask"),
    ],
    ids=["png-20000", "png-bomb-100000", "npy-20000", "mask-png-20000", "mask-npy-20000"],
)
def test_vision__huge_image_refused_from_its_header(tmp_path, make, reader):
    pytest.importorskip("PIL")
    from deeppack.vision import VisionError
    from deeppack.vision.io import read_depth, read_mask

    base = tmp_path / "frame"
    make(base)
    (path,) = list(tmp_path.iterdir())
    with pytest.raises(VisionError, match="too large"):
        (read_depth if reader == "depth" else read_mask)(path)


def test_vision__8_bit_png_depth_refused_unless_units_given(tmp_path):
    pytest.importorskip("PIL")
    from PIL import Image

    from deeppack.vision import VisionError
    from deeppack.vision.io import read_depth

    path = tmp_path / "depth8.png"
    Image.fromarray(np.full((40, 50), 150, np.uint8)).save(path)
    with pytest.raises(VisionError, match="8-bit PNG"):
        read_depth(path)
    assert read_depth(path, units="mm").max() == 150.0


def test_cli_pack__huge_png_is_one_line(tmp_path, capsys):
    pytest.importorskip("PIL")
    path = tmp_path / "big.png"
    _png_header_only(path, 20000, 20000)
    argv = ["pack", "--depth", str(path), "--reference", str(path), "--item-cells", "2x2"]
    err = _one_line_error([*argv, "--no-image"], capsys)
    assert "too large" in err


# ---------------------------------------------------------------------- policies
def _obs(W=5, H=5, item=(2, 1)):
    from deeppack.vision import observation

    return observation(np.ones((H, W), np.uint8), item)


def _bad_obs(kind):
    obs, mask = _obs()
    obs = obs.astype(float)
    if kind == "nan":
        obs[0, 2, 2] = np.nan
    elif kind == "two":
        obs[0, 0, 0] = 2
    elif kind == "negative":
        obs[0, 1, 1] = -1
    elif kind == "2d":
        return obs[0], mask
    elif kind == "text":
        return np.full((2, 5, 5), "1"), mask
    elif kind == "item-not-rectangle":
        obs[1, 2, 2] = 0
    elif kind == "mask-wrong-size":
        return obs, np.ones(17, np.int8)
    elif kind == "mask-values":
        mask = mask.astype(int) * 3
    elif kind == "wrong-bin-for-mask":
        small, _ = _obs(4, 4)
        return small, mask
    return obs, mask


BAD_OBS = [
    "nan",
    "two",
    "negative",
    "2d",
    "text",
    "item-not-rectangle",
    "mask-wrong-size",
    "mask-values",
    "wrong-bin-for-mask",
]


@pytest.mark.parametrize("name", sorted(available()))
@pytest.mark.parametrize("kind", BAD_OBS)
def test_heuristics__bad_observation_or_mask_is_a_clear_value_error(name, kind):
    from deeppack import policies

    obs, mask = _bad_obs(kind)
    policy = policies.get(name)
    policy.reset(0)
    with pytest.raises(ValueError, match="observation|mask"):
        policy.act(obs, mask)


def test_strong_agent__observation_of_another_bin_is_refused():
    import deeppack

    obs, mask = _obs(4, 4)
    with pytest.raises(ValueError, match="5 x 5"):
        deeppack.load("5x5").act(obs, mask)


def test_load__user_dqn_model_is_named_by_its_path(tmp_path):
    pytest.importorskip("torch")
    import deeppack

    js = _dqn_copy(tmp_path)
    assert deeppack.load(str(js)).name == f"agent:{js}"


@pytest.mark.parametrize(
    "pair",
    ["dqn.batch_size=-3", "dqn.gamma=2", "optim.lr=0", "replay.capacity=0", "env.num_envs=0",
     "exploration.eps_start=1.5", "schedule.total_steps=0", "network.upscale=0"],
)  # fmt: skip
def test_set__dqn_values_out_of_range_are_one_line_errors(pair):
    from deeppack.agents.dqn.config import make_config
    from deeppack.training.common import apply_overrides

    with pytest.raises(ValueError, match=r"must be in \[") as info:
        apply_overrides(make_config("paper", 5, 5), [pair])
    assert "\n" not in str(info.value)
