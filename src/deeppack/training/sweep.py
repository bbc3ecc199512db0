"""A hyper-parameter sweep of the strong afterstate trainer on Ray Tune (``deeppack sweep``).

The grid is the product of ``--param KEY=[V1, V2, ...]`` lists, where ``KEY`` is any field of
:class:`~deeppack.training.afterstate.StrongTrainConfig` by its dotted path (what ``--set`` takes);
every trial trains :func:`deeppack.training.afterstate.train` on its overrides with the same
decision budget and seed, and is scored by its best validation PE, on the held-out validation
sequences (``val_seed``, disjoint from the training seeds and from every named benchmark). The
sweep writes ``trials.csv`` (one row per trial: its overrides and figures, best first),
``best/`` (the winning trial's model) and Ray's own records under ``tune/``.

Ray Tune runs the trials as Ray tasks: on a local Ray with ``workers`` CPUs, or on the cluster
at ``address``. A trial is the same run whichever worker plays it (it depends on its config
alone), so a trial's figures equal those of ``deeppack train`` with the same ``--set`` values.
"""

from __future__ import annotations

import csv
import itertools
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

from ..tasks import start_ray
from .afterstate import StrongTrainConfig, train
from .common import apply_overrides

TRIAL_FIELDS = ("trial", "overrides", "val_pe", "round", "steps", "episodes", "seconds")
"""The columns of ``trials.csv``."""


@dataclass(frozen=True)
class SweepResult:
    """What :func:`sweep` found: every trial's row (best first) and where the best model is."""

    rows: list[dict]
    best_model: Path


def grid(params: list[str]) -> list[list[str]]:
    """The ``--set`` pairs of every trial: the product of ``KEY=[V1, V2, ...]`` lists.

    Raises:
        ValueError: one line naming the ``--param`` that is not ``KEY=`` a non-empty JSON list.
    """
    axes: list[list[str]] = []
    for param in params:
        key, sep, text = param.partition("=")
        try:
            values = json.loads(text) if sep else None
        except json.JSONDecodeError:
            values = None
        if not key or not isinstance(values, list) or not values:
            raise ValueError(
                f"--param expects KEY=[V1, V2, ...] (a non-empty JSON list), got {param!r}"
            )
        axes.append([f"{key}={json.dumps(v)}" for v in values])
    return [list(combo) for combo in itertools.product(*axes)] if axes else [[]]


def _trial(config: dict) -> None:
    """One Ray Tune trial: train on the base config with this trial's overrides, report once."""
    import torch
    from ray import tune

    torch.set_num_threads(1)  # as deeppack train: one thread, the same numbers on any worker
    cfg = apply_overrides(config["base"], config["combos"][config["index"]])
    out = Path(config["out"]) / "trials" / f"trial-{config['index']}"
    res = train(cfg, out / "model", verbose=False)
    tune.report(
        {
            "val_pe": res["best"]["val_pe"],
            "round": res["best"]["iteration"],
            "steps": res["steps"],
            "episodes": res["episodes"],
            "seconds": res["seconds"],
            "index": config["index"],
        }
    )


def sweep(
    base: StrongTrainConfig,
    params: list[str],
    out: str | Path,
    workers: int = 1,
    address: str | None = None,
    progress: bool = False,
) -> SweepResult:
    """Run the grid of ``params`` over ``base`` on Ray Tune; write the results under ``out``.

    Every trial's overrides are applied to ``base`` here first, so a bad key or value is a
    one-line ``ValueError`` before Ray starts.
    """
    combos = grid(params)
    for combo in combos:
        apply_overrides(base, combo)
    try:
        import ray
        from ray import tune
    except ModuleNotFoundError as exc:
        raise ValueError(
            f"deeppack sweep needs Ray Tune ({exc.name} is missing): pip install 'deeppack[ray]'"
        ) from None

    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    started = start_ray(workers, address)
    try:
        space = {
            "base": base,
            "out": str(out),
            "combos": combos,
            "index": tune.grid_search(list(range(len(combos)))),
        }
        trainable = tune.with_resources(_trial, {"cpu": 1})
        tuner = tune.Tuner(
            trainable,
            param_space=space,
            tune_config=tune.TuneConfig(metric="val_pe", mode="max", max_concurrent_trials=workers),
            run_config=tune.RunConfig(
                name="tune", storage_path=str(out), verbose=1 if progress else 0
            ),
        )
        results = tuner.fit()
    finally:
        if started:
            ray.shutdown()
    rows = []
    for result in results:
        if result.error is not None:
            raise ValueError(f"a sweep trial failed: {str(result.error).splitlines()[0]}")
        m = result.metrics
        i = int(m["index"])
        rows.append(
            {
                "trial": i,
                "overrides": " ".join(combos[i]),
                "val_pe": round(float(m["val_pe"]), 5),
                "round": int(m["round"]),
                "steps": int(m["steps"]),
                "episodes": int(m["episodes"]),
                "seconds": round(float(m["seconds"]), 1),
            }
        )
    rows.sort(key=lambda r: (-r["val_pe"], r["trial"]))
    with open(out / "trials.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, TRIAL_FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    best_dir = out / "best"
    if best_dir.exists():
        shutil.rmtree(best_dir)
    shutil.copytree(out / "trials" / f"trial-{rows[0]['trial']}", best_dir)
    return SweepResult(rows, best_dir / "model.json")
