"""Packaging promises: the core imports without the optional extras; CI runs the README's test."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_package__core_import_loads_no_optional_extras():
    code = (
        "import sys, gymnasium as gym, deeppack, deeppack.policies, deeppack.evaluate;"
        "env = gym.make('deeppack/DeepPack-v0', width=3, height=3); env.reset(seed=0);"
        "heavy = [m for m in ('torch', 'PIL', 'matplotlib', 'ortools') if m in sys.modules];"
        "print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_readme__quick_start_has_two_commands_and_ci_runs_the_test_one():
    text = (ROOT / "README.md").read_text()
    section = re.search(r"^## Quick start\n(.*?)(?=^## )", text, re.S | re.M).group(1)
    block = re.search(r"```[a-z]*\n(.*?)```", section, re.S).group(1)
    commands = [ln.strip() for ln in block.splitlines() if ln.strip()]
    assert len(commands) == 2
    assert commands[1] in (ROOT / ".ci" / "run").read_text()


def test_cli__top_level_help_lists_every_verb(capsys):
    import pytest

    from deeppack.cli import COMMANDS, main

    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert all(verb in out for verb in COMMANDS)
