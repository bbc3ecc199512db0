"""The env works unchanged with Stable-Baselines3 / sb3-contrib: check_env, a short MaskablePPO
run (MLP and CNN), and the trained model judged by deeppack's evaluator."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from deeppack.benchmarks import BENCHMARKS
from deeppack.env import DeepPackEnv, ImageObservation
from deeppack.evaluate import evaluate

pytest.importorskip("sb3_contrib")

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "sb3_maskable_ppo.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("sb3_maskable_ppo", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules["sb3_maskable_ppo"] = module
    spec.loader.exec_module(module)
    return module


def test_sb3_check_env__passes_on_the_env_and_the_image_wrapper():
    from stable_baselines3.common.env_checker import check_env

    check_env(DeepPackEnv(3, 3, generator="cut"), warn=False)
    check_env(ImageObservation(DeepPackEnv(3, 3, generator="cut")), warn=False)


def test_image_observation__is_0_255_and_large_enough_for_nature_cnn():
    env = ImageObservation(DeepPackEnv(5, 4, generator="cut"))
    obs, info = env.reset(seed=0)
    assert obs.shape == (2, 36, 45) and obs.dtype == np.uint8 and set(np.unique(obs)) <= {0, 255}
    assert (env.action_masks() == info["action_mask"].astype(bool)).all()
    with pytest.raises(ValueError, match="cell_px"):
        ImageObservation(DeepPackEnv(3, 3), cell_px=0)


@pytest.mark.parametrize("cnn", [False, True], ids=["mlp", "cnn"])
def test_maskable_ppo__trains_and_plays_through_the_evaluator(example, cnn):
    model, image = example.train(3, 3, steps=256 if cnn else 512, cnn=cnn)
    b = BENCHMARKS["paper-3x3"]
    records = evaluate(example.SB3Policy(model, image=image), 3, 3, b.sequences(20))
    assert len(records) == 20 and all(r.invalid == 0 for r in records)  # masked: never invalid
    assert all(0 < r.pe <= 1 for r in records)
