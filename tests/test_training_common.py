"""The trainers' shared parts: the one ``--set`` parser and the run names."""

from __future__ import annotations

import pytest

from deeppack.agents.afterstate import StrongNetConfig
from deeppack.agents.dqn.config import make_config
from deeppack.training.common import apply_overrides, override_keys, run_name


def test_apply_overrides__nested_fields_take_json_checked_against_the_fields_type() -> None:
    from deeppack.training.afterstate import preset

    cfg = preset(5, 5)
    new = apply_overrides(
        cfg, ["net.hidden=[32, 16]", "lr=1", "init=models/a.json", "net.history=false"]
    )
    assert new.net.hidden == (32, 16) and new.lr == 1.0 and isinstance(new.lr, float)
    assert new.init == "models/a.json" and new.net.history is False
    assert cfg.net.hidden == (256, 64) and cfg.lr == 1e-3  # the original is left alone
    dqn = apply_overrides(make_config("paper", 3, 3), ["dqn.n_step=3", "schedule.eval_benchmark="])
    assert dqn.dqn.n_step == 3 and dqn.schedule.eval_benchmark == ""


@pytest.mark.parametrize(
    ("pair", "says"),
    [
        ("warm_episodes=1.5", "warm_episodes takes int values"),
        ("warm_episodes=true", "warm_episodes takes int values"),
        ("net.history=1", "net.history takes bool values"),
        ("net.hidden=64", "net.hidden takes tuple values"),
        ("net.width.x=1", "unknown key 'net.width.x'"),
    ],
)
def test_apply_overrides__bad_values_are_one_line_errors_naming_the_key(pair, says) -> None:
    from deeppack.training.afterstate import preset

    with pytest.raises(ValueError, match=says.replace(".", r"\.")) as exc:
        apply_overrides(preset(5, 5), [pair])
    assert "\n" not in str(exc.value)


def test_override_keys__lists_nested_fields_dotted() -> None:
    keys = override_keys(StrongNetConfig())
    assert "hidden" in keys and "top_k" in keys
    assert "schedule.total_steps" in override_keys(make_config("paper", 3, 3))


def test_run_name__is_env_exp_seed_time_and_safe_for_a_file_name() -> None:
    assert run_name("cut-5x5", "strong", 7, "20250101-000000") == (
        "cut-5x5__strong__7__20250101-000000"
    )
    name = run_name("mix:cut=0.8,unit=0.2-4x4", "afterstate", 1, "t")
    assert "/" not in name and ":" not in name and name.endswith("__afterstate__1__t")


def test_progress_bar__unmeasured_values_show_as_a_dash():
    import io

    from deeppack.training.common import progress_bar

    bar = progress_bar(True, 10)
    bar.fp = io.StringIO()
    bar.set_postfix(loss=f"{float('nan'):.3f}", pe=float("nan"), eps="0.50")
    assert bar.postfix == "eps=0.50, loss=-, pe=-"
    bar.close()
