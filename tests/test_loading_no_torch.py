"""``deeppack.load`` without torch: strong models load and act, a DQN model says which extra.

Each test runs a fresh interpreter with ``sys.modules["torch"] = None`` (so ``import torch``
fails) before ``import deeppack``.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

SRC = str(Path(__file__).resolve().parent.parent / "src")


def _run_without_torch(code: str) -> subprocess.CompletedProcess:
    prelude = f"import sys\nsys.modules['torch'] = None\nsys.path.insert(0, {SRC!r})\n"
    return subprocess.run(
        [sys.executable, "-c", prelude + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_load__strong_model_loads_and_acts_without_torch() -> None:
    proc = _run_without_torch(
        """
        import deeppack
        from deeppack import policies
        from deeppack.env import DeepPackEnv

        env = DeepPackEnv(5, 5)
        obs, info = env.reset(seed=0)
        policy = deeppack.load("5x5")
        action = policy.act(obs, info["action_mask"])
        assert info["action_mask"][action] == 1, action
        again = policies.get("agent:5x5")
        assert again.name == "agent:5x5" and again.act(obs, info["action_mask"]) == action
        assert "torch" not in {m.split(".")[0] for m, v in sys.modules.items() if v is not None}
        print("ok", action)
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("ok")


def test_load__dqn_model_without_torch_is_one_line_naming_the_extra() -> None:
    proc = _run_without_torch(
        """
        import deeppack

        try:
            deeppack.load("paper-5x5")
        except ImportError as exc:
            print(exc)
        else:
            print("loaded")
        """
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1 and "pip install deeppack[train]" in lines[0], proc.stdout
    assert "paper-5x5" in lines[0] and "torch" in lines[0]


def test_cli__train_without_torch_is_one_line_naming_the_extra() -> None:
    proc = _run_without_torch(
        """
        from deeppack.cli import main

        sys.exit(main(["train", "--steps", "10"]))
        """
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "deeppack[train]" in lines[0], proc.stderr


def test_cli__evaluate_strong_agent_without_torch() -> None:
    proc = _run_without_torch(
        """
        from deeppack.cli import main

        sys.exit(main(["evaluate", "--policy", "agent:5x5", "--benchmark", "paper-5x5",
                       "--episodes", "5", "--no-optimum"]))
        """
    )
    assert proc.returncode == 0, proc.stderr
    assert "agent:5x5" in proc.stdout
