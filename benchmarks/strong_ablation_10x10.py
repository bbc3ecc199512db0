"""What the shipped 10x10 model's parts contribute, on the same strip-cut sequences.

Run: ``.venv/bin/python benchmarks/strong_ablation_10x10.py``. Compares the shipped model (an
ensemble: the mean ``V`` of its members), each member alone, the bare prior (the model with the
MLP's output zeroed: max contact over the top 3 placements, ties to the leftmost column) and the
prior without the column tie-break (which is max contact).
"""

from __future__ import annotations

import numpy as np

from deeppack import benchmarks as B
from deeppack.agents.afterstate import StrongPolicy, ValueNet, load_model, shipped
from deeppack.evaluate import evaluate, summarize


def main() -> None:
    learned = load_model(shipped("10x10"))
    w = [(a.copy(), b.copy()) for a, b in learned.net.weights]
    w[-1] = (np.zeros_like(w[-1][0]), np.zeros_like(w[-1][1]))
    prior = StrongPolicy(ValueNet(learned.config, w), name="prior")
    plain = StrongPolicy(
        ValueNet(learned.config, w).reconfigured(column_bias=0.0), name="prior without column ties"
    )
    print("| benchmark | variant | mean PE | paired vs shipped (pp) |")
    print("| --- | --- | ---: | ---: |")
    for name in ("strip-10x10", "file:/work/shared/benchmarks/pat/strip-10x10.jsonl"):
        try:
            b = B.get(name)
        except (FileNotFoundError, ValueError):
            continue
        seqs = b.sequences()
        ref = evaluate(learned, 10, 10, seqs)
        members = [
            (f"member {j} alone", StrongPolicy(m, name=f"member{j}"))
            for j, m in enumerate(learned.nets)
        ] if len(learned.nets) > 1 else []  # fmt: skip
        for label, pol in (
            (f"shipped ({len(learned.nets)} members: prior + mean learned correction)", None),
            *members,
            ("bare prior: top-3 max contact, leftmost-column ties", prior),
            ("prior without column ties (= max contact)", plain),
        ):
            recs = ref if pol is None else evaluate(pol, 10, 10, seqs)
            s = summarize(recs)
            d = np.array([r.pe - x.pe for r, x in zip(recs, ref, strict=True)])
            ci = 1.96 * d.std(ddof=1) / np.sqrt(len(d))
            paired = "" if pol is None else f"{100 * d.mean():+.2f} ± {100 * ci:.2f}"
            print(f"| {name} | {label} | {100 * s.mean_pe:.2f} ± {100 * s.ci95:.2f} % | {paired} |")


if __name__ == "__main__":
    main()
