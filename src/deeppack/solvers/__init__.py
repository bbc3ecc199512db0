"""Exact references, not policies: the offline optimum (:mod:`.offline`, OR-Tools CP-SAT over a
whole known sequence) and the exact online optimum for independent items (:mod:`.online`,
backward induction over every bin). Nothing here imports a policy or an agent."""
