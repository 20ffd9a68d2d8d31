"""`HapticTwinVectorEnv`: N episodes of one scenario in one process, their ticks run
in parallel on the CPU's cores by the Rust core (`_internal.step_many`, the GIL
released), without the pipes and pickling of `AsyncVectorEnv`'s worker processes.

    envs = gym.make_vec("gym_haptic_twin/Jar-v0", num_envs=2)   # this class
    envs = gym.make_vec("gym_haptic_twin/Jar-v0", num_envs=2, vectorization_mode="async")

The registered ids name it as their `vector_entry_point`, so `gym.make_vec` gives it
unless another `vectorization_mode` is asked for. It follows `gymnasium.vector.VectorEnv`:
batched spaces, `autoreset_mode` NEXT_STEP (default) or SAME_STEP (with
`final_obs` / `final_info`), infos merged with `_key` masks. Each sub-env is a
`HapticTwinEnv` with its scenario's time limit, and steps exactly as alone: the same
seed and actions give the same episode whatever `num_envs`. Touches the twin only
through the core.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space, iterate

from . import _internal
from .env import HapticTwinEnv


class HapticTwinVectorEnv(gym.vector.VectorEnv):
    """`num_envs` episodes of one scenario stepped together (see the module).

    Args:
      num_envs: episodes run side by side.
      autoreset_mode: `AutoresetMode.NEXT_STEP` (gymnasium's default) or
        `SAME_STEP` (or their names as strings).
      max_episode_steps: ticks until truncation (default the scenario's time limit).
      **kwargs: `HapticTwinEnv`'s arguments (`scenario`, `obs_type`, `reward`, ...).
    """

    def __init__(self, num_envs: int = 2, autoreset_mode=AutoresetMode.NEXT_STEP,
                 max_episode_steps: int | None = None, **kwargs):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs = {num_envs}: must be at least 1")
        mode = AutoresetMode(autoreset_mode) if isinstance(autoreset_mode, str) else autoreset_mode
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode = {autoreset_mode!r}: NEXT_STEP or SAME_STEP")
        self.envs = [HapticTwinEnv(**kwargs) for _ in range(int(num_envs))]
        first = self.envs[0]
        self.num_envs = len(self.envs)
        self.max_steps = int(max_episode_steps or first.max_steps)
        self.metadata = {**first.metadata, "autoreset_mode": mode}
        self.render_mode = first.render_mode
        self.task = first.task
        self.task_description = first.task_description
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Resets every sub-env: `seed` an int (env i gets seed + i), a list of one
        per env, or None. `options` are ignored (as the single env ignores them)."""
        if seed is None or isinstance(seed, (int, np.integer)):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds for {self.num_envs} envs")
        super().reset(seed=seeds[0])
        observations, infos = [], {}
        for i, (env, s) in enumerate(zip(self.envs, seeds)):
            obs, info = env.reset(seed=s)
            observations.append(obs)
            infos = self._add_info(infos, info, i)
        self._autoreset[:] = False
        return _stack(observations), infos

    def step(self, actions):
        """One tick of every sub-env (NEXT_STEP: the envs that ended at the last step
        are reset instead, with reward 0)."""
        actions = list(iterate(self.action_space, actions))
        if len(actions) != self.num_envs:
            raise ValueError(f"{len(actions)} actions for {self.num_envs} envs")
        mode = self.metadata["autoreset_mode"]
        if not self._autoreset.any():
            # every env steps: one call, the results stacked and merged in Rust
            checked = [env._check(a) for env, a in zip(self.envs, actions)]
            obs, rewards, terms, truncs, infos = _internal.step_many(
                [env._core for env in self.envs], checked, stacked=True)
            # info["steps"]: the ticks each core has run since its env's reset
            truncs |= (infos["steps"] >= self.max_steps) & ~terms
            if not (terms | truncs).any():
                if self.envs[0]._wants_pixels:
                    obs.update(_stack([env._observe({}) for env in self.envs]))
                return obs, rewards, terms, truncs, infos
            # an episode ended: each env's own observation and info, as below
            out = [(env._observe(env._core.observe()), float(rewards[i]), bool(terms[i]),
                    bool(truncs[i]), env._core.info()) for i, env in enumerate(self.envs)]
        else:
            out = self._step_resetting(actions, mode)
        observations, infos = [], []
        rewards = np.array([o[1] for o in out], dtype=np.float64)
        terms = np.array([o[2] for o in out], dtype=np.bool_)
        truncs = np.array([o[3] for o in out], dtype=np.bool_)
        for i, (obs, _, term, trunc, info) in enumerate(out):
            if mode == AutoresetMode.SAME_STEP and (term or trunc):
                final_obs, final_info = obs, info
                obs, info = self.envs[i].reset()
                info = {**info, "final_obs": final_obs, "final_info": final_info}
            observations.append(obs)
            infos.append(info)
        self._autoreset = terms | truncs
        # fresh arrays every step (what SyncVectorEnv's copy gives), stacked directly
        return _stack(observations), rewards, terms, truncs, self._merge(infos)

    def _step_resetting(self, actions, mode) -> list[tuple]:
        """A step in which the envs that ended at the last step (NEXT_STEP) are reset
        instead, with reward 0, and the others step: each env's own result."""
        out = [None] * self.num_envs
        stepping = []
        for i, env in enumerate(self.envs):
            if mode == AutoresetMode.NEXT_STEP and self._autoreset[i]:
                obs, info = env.reset()
                out[i] = (obs, 0.0, False, False, info)
            else:
                stepping.append(i)
        checked = [self.envs[i]._check(actions[i]) for i in stepping]
        results = _internal.step_many([self.envs[i]._core for i in stepping], checked)
        for i, (obs, reward, term, trunc, info) in zip(stepping, results):
            trunc = bool(trunc) or (info["steps"] >= self.max_steps and not term)
            out[i] = (self.envs[i]._observe(obs), float(reward), bool(term), trunc, info)
        return out

    def _merge(self, infos: list[dict]) -> dict:
        """`infos` as gymnasium's `_add_info` merges them (an array per key, with its
        `_key` mask). The common step, where every env has the same plain keys, takes
        a quicker path to the same arrays: the infos' merging was a fifth of a step."""
        keys = infos[0].keys()
        if any(i.keys() != keys for i in infos) or any(
                isinstance(v, dict) or k == "final_obs" for i in infos for k, v in i.items()):
            merged = {}
            for n, info in enumerate(infos):
                merged = self._add_info(merged, info, n)
            return merged
        merged = {}
        ones = np.ones(self.num_envs, dtype=np.bool_)
        for k in keys:
            values = [i[k] for i in infos]
            v = values[0]
            if type(v) in (int, float, bool) or isinstance(v, np.number):
                a = np.array(values, dtype=type(v))
            elif isinstance(v, np.ndarray):
                a = np.stack(values)
            else:
                a = np.empty(self.num_envs, dtype=object)
                for n, x in enumerate(values):
                    a[n] = x
            merged[k], merged[f"_{k}"] = a, ones.copy()
        return merged

    def render(self):
        """The `top` camera of every sub-env, a tuple of (H, W, 3) uint8 frames."""
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs):
        for env in getattr(self, "envs", []):  # (none when the constructor refused)
            env.close()


def _stack(observations: list[dict]) -> dict:
    """The envs' observation dicts as one dict of batched arrays (nested for pixels)."""
    first = observations[0]
    return {k: _stack([o[k] for o in observations]) if isinstance(first[k], dict)
            else np.stack([o[k] for o in observations]) for k in first}


def make_vector_env(num_envs: int = 2, scenario: str = "jar", **kwargs) -> HapticTwinVectorEnv:
    """The registered ids' `vector_entry_point` (`gym.make_vec`)."""
    return HapticTwinVectorEnv(num_envs=num_envs, scenario=scenario, **kwargs)
