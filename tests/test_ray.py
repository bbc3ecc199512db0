"""``--backend ray``: the evaluator's chunks as Ray tasks on a local Ray (2 CPUs) started by the
test give the very records of the local process pool."""

import pytest

from deeppack.benchmarks import BENCHMARKS
from deeppack.cli import main
from deeppack.evaluate import Job, evaluate_many

pytest.importorskip("ray")


def test_evaluate_many__ray_backend_equals_the_local_pool():
    b = BENCHMARKS["paper-4x4"]
    seqs = b.sequences(60)
    jobs = [Job(p, p, b.width, b.height, seqs) for p in ("max-contact", "agent:4x4", "random")]
    local = evaluate_many(jobs, workers=2)
    ray = evaluate_many(jobs, workers=2, backend="ray")
    for job in jobs:
        strip = [{**r.as_dict(), "seconds": 0} for r in local[job.key]]
        assert strip == [{**r.as_dict(), "seconds": 0} for r in ray[job.key]]


def test_evaluate_many__bad_backend_or_address_is_an_error():
    b = BENCHMARKS["paper-3x3"]
    jobs = [Job("j", "max-contact", 3, 3, b.sequences(2))]
    with pytest.raises(ValueError, match="unknown backend"):
        evaluate_many(jobs, backend="dask")
    with pytest.raises(ValueError, match="backend='ray'"):
        evaluate_many(jobs, address="auto")


def test_cli__address_without_ray_backend_is_refused(capsys):
    rc = main(["evaluate", "--policy", "max-contact", "--benchmark", "paper-3x3", "--address", "x"])
    assert rc == 2 and "--backend ray" in capsys.readouterr().err
