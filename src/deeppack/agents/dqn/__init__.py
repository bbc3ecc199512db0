"""The Double-DQN agent (the paper's learner), algorithm and policy apart:

- :mod:`.config`: :class:`~.config.TrainConfig` (one dataclass per concern) and the presets;
- :mod:`.network`: Q-networks and their input encoders;
- :mod:`.replay`: the replay buffer and the n-step accumulator;
- :mod:`.update`: the Double-DQN target, loss, target update, epsilon-greedy, schedules;
- :mod:`.checkpoint`: model and training-checkpoint files;
- :mod:`.policy`: :class:`~.policy.AgentPolicy` and :func:`~.policy.load_dqn`.

Every module but :mod:`.config` and :mod:`.replay` needs torch (the ``[train]`` extra); this
package's ``__init__`` imports none of them.
"""
