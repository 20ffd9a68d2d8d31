"""gym_haptic_twin: the haptic twin's tasks as gymnasium environments.

    import gymnasium as gym
    import gym_haptic_twin  # registers the ids below
    env = gym.make("gym_haptic_twin/Jar-v0")

Ids: `gym_haptic_twin/Jar-v0`, `Waffles-v0`, `Egg-v0` (the shipped scenarios) and
`Scenario-v0` (any scenario file: `gym.make(..., scenario="my/task.toml")`). Each
is wrapped in a `TimeLimit` at its scenario's time limit; `gym.make_vec(id,
num_envs=N)` gives `HapticTwinVectorEnv` (the envs ticked in parallel in Rust).
This module only
registers; the environment is `gym_haptic_twin.env.HapticTwinEnv`, trained
checkpoints `gym_haptic_twin.policy` (`FlowPolicy`, `ChunkedPolicy`), the LeRobot
plugin `gym_haptic_twin.lerobot_plugin` (imported only when LeRobot is there).
"""

import os
from pathlib import Path

import gymnasium as gym

# a wheel carries the twin's assets and shipped scenarios (scripts/build-wheel); the
# Rust core reads these variables (unless the user set them), a checkout's editable
# install has no data/ and finds the checkout's folders
_DATA = Path(__file__).parent / "data"
for _var, _dir in (("HAPTIC_TWIN_ASSETS", "assets"), ("HAPTIC_TWIN_SCENARIOS", "scenarios")):
    if (_DATA / _dir).is_dir():
        os.environ.setdefault(_var, str(_DATA / _dir))

from .env import HapticTwinEnv, make_env
from .policy import ChunkedPolicy, FlowPolicy
from .vector import HapticTwinVectorEnv

__all__ = ["HapticTwinEnv", "HapticTwinVectorEnv", "make_env", "FlowPolicy", "ChunkedPolicy", "TASKS", "register"]

#: task id -> the shipped scenario it runs
TASKS = {"Jar-v0": "jar", "Waffles-v0": "waffles", "Egg-v0": "egg", "Scenario-v0": "jar"}


def register() -> None:
    """Registers the ids (again harmlessly: an id already there is kept)."""
    for task, scenario in TASKS.items():
        env_id = f"gym_haptic_twin/{task}"
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="gym_haptic_twin.env:make_env",
            vector_entry_point="gym_haptic_twin.vector:make_vector_env",
            kwargs={"scenario": scenario},
            disable_env_checker=False,
            # the core refuses a step before reset() itself; without the wrapper
            # LeRobot's `hasattr(env, "task_description")` reaches TaskTimeLimit
            order_enforce=False,
        )


register()
