"""A user's own policy class, by ``module:Class`` or ``file.py:Class``, in the evaluator and CLI."""

import textwrap

import pytest

from deeppack import policies
from deeppack.benchmarks import BENCHMARKS
from deeppack.cli import main
from deeppack.evaluate import evaluate

POLICY = textwrap.dedent(
    '''
    import numpy as np


    class LastFit:
        """The last feasible placement in action order; skips only when nothing fits."""

        def __init__(self, offset=0):
            self.offset = offset

        def reset(self, seed=None):
            pass

        def act(self, observation, action_mask):
            feasible = np.flatnonzero(action_mask[:-1])
            return int(feasible[-1 - self.offset]) if feasible.size else action_mask.size - 1
    '''
)


@pytest.fixture
def policy_file(tmp_path):
    path = tmp_path / "my_policies.py"
    path.write_text(POLICY)
    return path


def test_get__file_colon_class_builds_the_users_policy(policy_file):
    p = policies.get(f"{policy_file}:LastFit", offset=0)
    assert type(p).__name__ == "LastFit" and p.name == f"{policy_file}:LastFit"


def test_get__module_colon_class_imports_from_the_path(policy_file, monkeypatch):
    monkeypatch.syspath_prepend(str(policy_file.parent))
    p = policies.get("my_policies:LastFit")
    assert type(p).__name__ == "LastFit"


def test_evaluate__outside_policy_with_two_workers_equals_one(policy_file):
    b = BENCHMARKS["paper-3x3"]
    seqs = b.sequences(40)
    spec = f"{policy_file}:LastFit"
    one = evaluate(spec, b.width, b.height, seqs, workers=1)
    two = evaluate(spec, b.width, b.height, seqs, workers=2)
    assert [r.pe for r in one] == [r.pe for r in two]
    assert all(r.invalid == 0 for r in one) and sum(r.placed for r in one) > 0


def test_cli__evaluate_takes_an_outside_policy(policy_file, capsys):
    rc = main(
        ["evaluate", "--policy", f"{policy_file}:LastFit", "--benchmark", "paper-3x3",
         "--episodes", "10", "--no-optimum", "--no-progress"]
    )  # fmt: skip
    assert rc == 0 and "LastFit" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("{dir}/nope.py:LastFit", "no file"),
        ("{file}:Missing", "has no Missing"),
        ("no_such_module_xyz:Cls", "cannot import no_such_module_xyz"),
        ("{file}:np", r"np\(\) failed|has no act"),
        ("{file}:", "expected module:Class"),
    ],
    ids=["missing-file", "missing-class", "missing-module", "not-a-policy", "no-class"],
)
def test_get__bad_outside_policy_is_a_one_line_error(policy_file, spec, match):
    spec = spec.format(dir=policy_file.parent, file=policy_file)
    with pytest.raises(ValueError, match=match) as info:
        policies.get(spec)
    assert "\n" not in str(info.value)
