"""Learned agents: config and presets, Q-networks, replay, the Double-DQN update, checkpoint I/O
and loading trained models as policies. Needs the ``[train]`` extra (torch, safetensors)."""
