"""gymnasium's own env checker on every task, the declared spaces, and the ids."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gym_haptic_twin  # noqa: F401  (registers the ids)


@pytest.mark.parametrize("task", ["Jar-v0", "Waffles-v0", "Egg-v0"])
def test_check_env_passes(task):
    env = gym.make(f"gym_haptic_twin/{task}")
    check_env(env.unwrapped, skip_render_check=False)
    u = env.unwrapped
    assert u.metadata["render_fps"] == 30 and u.render_mode == "rgb_array"
    assert isinstance(u.task, str) and u.task == u.task_description and len(u.task) > 10
    assert env.get_wrapper_attr("_max_episode_steps") == u.max_steps
    # the action space is the servo ranges in LeRobot units; grippers 0..100
    a = u.action_space
    assert a.shape == (12,) and a.dtype == np.float32
    assert a.low[5] == 0.0 and a.high[5] == 100.0 and a.low[11] == 0.0 and a.high[11] == 100.0
    assert u.observation_space["agent_pos"].shape == (12,)
    assert u.observation_space["environment_state"].shape == (15,)
    assert u.observation_space["tactile"].shape == (2, 10, 10)
    env.close()


def test_pixels_and_scenario_files():
    env = gym.make("gym_haptic_twin/Jar-v0", obs_type="pixels_agent_pos", image_size=(64, 48),
                   cameras=["top", "wrist_right"], reward="sparse")
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=0)
    assert set(obs["pixels"]) == {"top", "wrist_right"}
    for img in obs["pixels"].values():
        assert img.shape == (48, 64, 3) and img.dtype == np.uint8 and img.std() > 1.0
    assert env.observation_space.contains(obs)
    frame = env.render()
    assert frame.shape == (48, 64, 3)
    # any scenario file, its own time limit in the TimeLimit
    egg = gym.make("gym_haptic_twin/Scenario-v0", scenario="egg", reward="sparse")
    assert egg.unwrapped.scenario == "egg"
    assert egg.get_wrapper_attr("_max_episode_steps") == egg.unwrapped.max_steps
    with pytest.raises(ValueError, match="unknown scenario|not found|No such file"):
        gym.make("gym_haptic_twin/Scenario-v0", scenario="no_such_task")
    with pytest.raises(ValueError, match="unknown camera"):
        gym.make("gym_haptic_twin/Jar-v0", obs_type="all", cameras=["side"])


def test_lerobot_finds_the_task_description():
    # LeRobot builds its vector env from gym.make(id, disable_env_checker=True) and
    # asks `hasattr(env.envs[0], "task_description")` before `env.call(...)`
    venv = gym.vector.SyncVectorEnv(
        [lambda: gym.make("gym_haptic_twin/Egg-v0", disable_env_checker=True)] * 2)
    first = venv.envs[0]
    assert hasattr(first, "task_description") and first.task == first.unwrapped.task
    assert venv.call("task_description") == (first.unwrapped.task_description,) * 2
    assert "egg" in first.task_description.lower()
    # no gymnasium OrderEnforcing: the core refuses a step before reset itself
    env = gym.make("gym_haptic_twin/Jar-v0", disable_env_checker=True)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step"):
        env.step(env.action_space.sample())
    venv.close()
