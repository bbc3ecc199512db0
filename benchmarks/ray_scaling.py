"""Wall time of one evaluation on the local process pool and on a local Ray, same chunks.

Usage: python benchmarks/ray_scaling.py  (agent:20x20 and maxrects-cp on 1000 strip-20x20
sequences; 1 and 2 local workers, then Ray with 2 CPUs started here, start-up included)
"""

import os
import platform
import time

from deeppack.benchmarks import BENCHMARKS
from deeppack.evaluate import Job, evaluate_many

b = BENCHMARKS["strip-20x20"]
seqs = b.sequences(1000)
print(f"machine: {platform.machine()}, {os.cpu_count()} cores")
jobs = [Job("a", "agent:20x20", 20, 20, seqs), Job("m", "maxrects-cp", 20, 20, seqs)]
for backend, w in (("local", 1), ("local", 2), ("ray", 2)):
    t = time.perf_counter()
    evaluate_many(jobs, workers=w, backend=backend)
    print(backend, w, f"{time.perf_counter() - t:.1f} s", flush=True)
