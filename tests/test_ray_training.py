"""The strong trainer's rollouts on a pool and the Ray Tune sweep: a seeded-rollout run is the
same on one process, a local pool and a local Ray (2 CPUs, started by the test), and a sweep
trial's figures are the ones a direct run gives."""

import csv
import json

import numpy as np
import pytest

from deeppack.agents.afterstate import StrongNetConfig, load_model
from deeppack.cli import main
from deeppack.training.afterstate import StrongTrainConfig, train
from deeppack.training.sweep import grid, sweep

ray = pytest.importorskip("ray")


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def tiny(**kw) -> StrongTrainConfig:
    return StrongTrainConfig(
        net=StrongNetConfig(width=4, height=4, hidden=(16,)),
        generator="cut",
        warm_episodes=24,
        warm_updates=10,
        iterations=2,
        episodes_per_iter=20,
        updates_per_iter=10,
        val_every=1,
        val_episodes=24,
        crn_pairs=3,
        **kw,
    )


def weights(path) -> list[np.ndarray]:
    return [a for layer in load_model(path).net.weights for a in layer]


def test_seeded_rollouts__same_run_on_one_process_a_local_pool_and_ray(tmp_path, local_ray):
    cfg = tiny(seeded_rollouts=True, max_steps=300)
    runs = {
        "one": train(cfg, tmp_path / "one", verbose=False),
        "pool": train(cfg, tmp_path / "pool", verbose=False, workers=2),
        "ray": train(cfg, tmp_path / "ray", verbose=False, workers=2, backend="ray"),
    }
    ref = runs["one"]
    assert ref["steps"] >= 300 and ref["best"]["val_pe"] > 0
    for name in ("pool", "ray"):
        assert runs[name]["curve"] == [
            {**row, "seconds": runs[name]["curve"][i]["seconds"]}
            for i, row in enumerate(ref["curve"])
        ], name
        assert runs[name]["steps"] == ref["steps"]
        for a, b in zip(
            weights(tmp_path / "one.json"), weights(tmp_path / f"{name}.json"), strict=True
        ):
            np.testing.assert_array_equal(a, b)


def test_train__several_workers_without_seeded_rollouts_is_refused(tmp_path):
    with pytest.raises(ValueError, match="seeded_rollouts"):
        train(tiny(), tmp_path / "m", verbose=False, workers=2)


def test_sweep__best_trial_is_the_best_row_and_equals_a_direct_run(tmp_path, local_ray):
    base = tiny(max_steps=200)
    res = sweep(base, ["lr=[0.001, 0.01]", "lam=[0.7]"], tmp_path / "sw", workers=2)
    rows = list(csv.DictReader((tmp_path / "sw" / "trials.csv").open()))
    assert [r["overrides"] for r in rows] == [r["overrides"] for r in res.rows]
    assert len(rows) == 2 and {r["overrides"] for r in rows} == {
        "lr=0.001 lam=0.7",
        "lr=0.01 lam=0.7",
    }
    assert float(rows[0]["val_pe"]) >= float(rows[1]["val_pe"])
    best_lr = json.loads(rows[0]["overrides"].split()[0].split("=")[1])
    import dataclasses

    import torch

    torch.set_num_threads(1)  # as the trial (and deeppack train)
    direct = train(dataclasses.replace(base, lr=best_lr), tmp_path / "direct", verbose=False)
    assert round(direct["best"]["val_pe"], 5) == float(rows[0]["val_pe"])
    for a, b in zip(weights(res.best_model), weights(tmp_path / "direct.json"), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "params, match",
    [(["lr=0.1"], "JSON list"), (["lr=[]"], "JSON list"), (["nope=[1]"], "nope")],
)
def test_sweep__bad_param_is_a_one_line_error_before_ray_starts(tmp_path, params, match):
    with pytest.raises(ValueError, match=match):
        sweep(tiny(), params, tmp_path / "sw")
    assert not (tmp_path / "sw").exists()


def test_grid__is_the_product_of_the_axes():
    assert grid(["a=[1,2]", 'b=["x"]']) == [["a=1", 'b="x"'], ["a=2", 'b="x"']]


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["train", "--preset", "paper", "--workers", "2"], "--workers does not apply"),
        (["train", "--address", "auto"], "--backend ray"),
        (["train", "--workers", "999"], "cores"),
        (["sweep", "--param", "lr=1"], "JSON list"),
        (["sweep"], "--param"),
    ],
)
def test_cli__rollout_and_sweep_flags_misused_are_one_line_errors(argv, needle, capsys, tmp_path):
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
