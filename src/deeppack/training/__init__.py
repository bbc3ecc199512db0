"""The trainers, one readable loop each, sharing the dull parts from :mod:`.common`.

- :mod:`.dqn`: the paper's Double DQN (``deeppack train --preset paper``);
- :mod:`.afterstate`: the strong agent's afterstate value by fitted value iteration
  (``--preset strong``, ``--preset afterstate``);
- :mod:`.expected`: the strong agent on independent items by staged fitted DP, or regression on
  the exact online optimum (``--preset expected``, and ``--preset strong`` on independent items).

Importing this package imports no trainer (each needs torch); import the module you need.
"""
