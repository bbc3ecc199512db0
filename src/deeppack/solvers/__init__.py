"""Exact references, not policies: the offline optimum (:mod:`.offline`, OR-Tools CP-SAT over a
whole known sequence) and the exact online optimum for independent items (:mod:`.online`,
backward induction over every bin), and the exact Bayes endgame of a small bin for streams
from known generators (:mod:`.endgame`). Nothing here imports a policy or an agent."""
