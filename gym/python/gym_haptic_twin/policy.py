"""Trained checkpoints of `haptic-twin train` (or `reproduce`) driven from Python.

    from gym_haptic_twin import FlowPolicy, ChunkedPolicy
    policy = ChunkedPolicy(FlowPolicy("models/teacher.safetensors", noise_scale=0.0), "jar")
    obs, info = env.reset(seed=s)
    policy.reset()
    while True:
        obs, reward, terminated, truncated, info = env.step(policy.select_action(obs))
        if terminated or truncated:
            break

`FlowPolicy` (Rust, `gym_haptic_twin._internal`) loads the checkpoint and answers an
observation of the env with a `(K, 12)` chunk; `ChunkedPolicy` executes each chunk
whole and asks again when it is used up, LeRobot's `select_action` over a queue.
That is `haptic-twin eval --mode sync --latency-ms 0` (the default `--action-steps`,
no ensembling): with `noise_scale=0.0` and `--noise-scale 0` the two run the same
trials bit for bit. Touches no twin.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ._internal import FlowPolicy

__all__ = ["FlowPolicy", "ChunkedPolicy"]


class ChunkedPolicy:
    """A `FlowPolicy` for one task, one action per call (`select_action`).

    Args:
      policy: the loaded checkpoint.
      task: the task the episodes run (`jar`, `waffles`, `egg`: one of
        `policy.tasks`).
      action_steps: steps of each chunk executed before the next is asked for
        (default the whole chunk, as eval's default).
    """

    def __init__(self, policy: FlowPolicy, task: str, action_steps: int | None = None):
        if task not in policy.tasks:
            raise ValueError(f"the policy does not know task `{task}` (it knows {', '.join(policy.tasks)})")
        if action_steps is not None and action_steps < 1:
            raise ValueError(f"action_steps must be at least 1, not {action_steps}")
        self.policy = policy
        self.task = task
        self.action_steps = action_steps
        self.queue: deque[np.ndarray] = deque()
        self.chunks = 0

    def reset(self) -> None:
        """Forgets the episode: call it after every `env.reset`."""
        self.policy.reset()
        self.queue.clear()
        self.chunks = 0

    def select_action(self, obs: dict) -> np.ndarray:
        """The next action (12,) float32 for the env's observation `obs`."""
        if not self.queue:
            chunk = self.policy.act(obs, self.task)
            n = len(chunk) if self.action_steps is None else min(self.action_steps, len(chunk))
            self.queue.extend(chunk[:n])
            self.chunks += 1
        return self.queue.popleft()
