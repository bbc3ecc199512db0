"""``agent:NAME#KEY=VALUE``: load options in a policy's name, as the command line passes them."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest

import deeppack
from deeppack import policies
from deeppack.policies import option_value


def test_option_value__reads_booleans_numbers_and_text():
    assert option_value("true") is True and option_value("false") is False
    assert option_value("5") == 5 and isinstance(option_value("5"), int)
    assert option_value("0.01") == 0.01
    assert option_value("d4") == "d4"


def test_agent_options__load_the_model_with_them_and_name_it_by_the_spec():
    p = policies.get("agent:rot-10x10#symmetry=transpose")
    assert p.symmetry == "transpose" and p.name == "agent:rot-10x10#symmetry=transpose"
    p = policies.get("agent:10x10#skip_margin=0#orient=none")
    assert p.skip_margin == 0.0 and p.orient == "none"
    assert deeppack.load("10x10").skip_margin > 0  # the model's own default, for comparison
    assert policies.get("agent:generalist#orient=stream").orient == "stream"
    assert policies.get("buffer-agent:10x10#dead=false").dead is False


@pytest.mark.parametrize(
    "spec, match",
    [
        ("agent:10x10#symmetry", "a load option is #KEY=VALUE"),
        ("agent:10x10#=3", "a load option is #KEY=VALUE"),
        ("agent:10x10#orient=none#orient=stream", "given twice"),
        ("agent:10x10#colour=red", "cannot override 'colour'"),
        ("agent:10x10#symmetry=sideways", "unknown symmetry 'sideways'"),
    ],
)
def test_agent_options__bad_ones_are_one_line_errors(spec, match):
    with pytest.raises(ValueError, match=match):
        policies.get(spec)


def test_agent_options__a_model_path_with_a_hash_is_read_as_a_path(tmp_path):
    from deeppack.agents import MODELS_DIR

    for suffix in (".json", ".safetensors"):
        shutil.copy(MODELS_DIR / f"5x5{suffix}", tmp_path / f"my#model{suffix}")
    p = policies.get(f"agent:{tmp_path / 'my#model.json'}")
    assert p.config.width == 5


def test_cli__evaluate_takes_an_agent_with_options():
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "deeppack",
            "evaluate",
            "--policy",
            "agent:5x5#symmetry=d4",
            "--benchmark",
            "paper-5x5",
            "--episodes",
            "3",
            "--no-optimum",
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert "agent:5x5#symmetry=d4" in out.stdout


@pytest.mark.parametrize(
    "option, match",
    [
        ("device=cuda:7", "CUDA device"),
        ("device=banana", "is not a torch device"),
        ("device=meta", "only 'cpu' and 'cuda"),
        ("threads=0", "threads must be a whole number"),
        ("compiled=maybe", "compiled must be True or False"),
        ("masked=2", "masked must be True, False or None"),
    ],
)
def test_dqn_options__bad_ones_are_one_line_errors_before_loading(option, match):
    """The Double-DQN's load options (they were a traceback from inside torch)."""
    pytest.importorskip("torch")
    with pytest.raises(ValueError, match=match):
        policies.get(f"agent:paper-5x5#{option}")


def test_dqn_options__good_ones_load():
    pytest.importorskip("torch")
    p = policies.get("agent:paper-5x5#threads=1#masked=true")
    assert p.name == "agent:paper-5x5#threads=1#masked=true"
