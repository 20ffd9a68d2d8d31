"""The scripted expert's episode stepped through the Python env reproduces the Rust
loop: its servo targets give `haptic-twin rollout --expert`'s outcome and final qpos
digest bit for bit; in LeRobot units (float32) the same outcome."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import rollout, to_dataset_units

import gym_haptic_twin  # noqa: F401  (registers the ids)
from gym_haptic_twin import _internal


@pytest.mark.parametrize("task,scenario,seed", [("Jar-v0", "jar", 3), ("Egg-v0", "egg", 1)])
def test_expert_replay_is_the_rust_rollout(task, scenario, seed):
    targets, outcome = _internal.expert_targets(scenario, seed)
    cli = rollout(scenario, seed)
    if cli is not None:
        # the logging variant runs the very episode the command line runs
        assert cli["qpos_hash"] == outcome["qpos_digest"] and cli["steps"] == len(targets)
        assert (cli["success"], cli["reason"]) == (outcome["success"], outcome["reason"])
    assert outcome["success"], outcome
    env = gym.make(f"gym_haptic_twin/{task}", action_units="servo", terminate_on_success=False,
                   reward="sparse")
    _, info = env.reset(seed=seed)
    for t, a in enumerate(targets):
        _, _, term, trunc, info = env.step(a)
        assert not (term or trunc), f"ended at tick {t + 1}: {info['reason']}"
    assert info["qpos_digest"] == outcome["qpos_digest"], "bit for bit, the same episode"
    assert info["steps"] == outcome["steps"]
    assert info["reason"] == outcome["reason"] and info["is_success"]
    assert info["peak_force_n"] == outcome["peak_force_n"]
    assert info["clamped"] == 0

    # with eval's ending rule the episode stops once the task has settled, a success
    env = gym.make(f"gym_haptic_twin/{task}", action_units="servo", reward="sparse")
    env.reset(seed=seed)
    total = 0.0
    for t, a in enumerate(targets):
        _, r, term, trunc, info = env.step(a)
        total += r
        if term or trunc:
            break
    assert term and info["is_success"] and info["failure"] is None and total == 1.0
    assert t + 1 < len(targets)

    # the same actions as a LeRobot policy sends them (float32 degrees, 0..100)
    low, high = env.unwrapped.action_space.low, env.unwrapped.action_space.high
    actions = to_dataset_units(targets, low, high)
    env = gym.make(f"gym_haptic_twin/{task}", reward="sparse")
    env.reset(seed=seed)
    for a in actions:
        _, _, term, trunc, info = env.step(a)
        if term or trunc:
            break
    assert term and info["is_success"], info["reason"]


def test_observations_are_the_dataset_frames():
    """Along the expert's episode, every observation is the frame `haptic-twin generate`
    records at that tick, key by key and bit for bit (the dataset's features less
    `observation.`): what a LeRobot policy trained on the dataset saw."""
    targets, outcome = _internal.expert_targets("jar", 3, frames=True)
    frames = outcome["frames"]
    assert len(frames["tactile_120hz"]) == len(targets)
    names = {"agent_pos": "state", "environment_state": "environment_state",
             "tactile": "tactile", "tactile_load": "tactile_load",
             "tactile_force": "tactile_force", "tactile_120hz": "tactile_120hz"}
    env = gym.make("gym_haptic_twin/Jar-v0", action_units="servo", terminate_on_success=False)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert not obs["tactile_120hz"].any(), "no reading before the first tick"
    touched = 0
    for t, a in enumerate(targets):
        for key, feature in names.items():
            want = frames[feature][t]
            assert obs[key].shape == want.shape and obs[key].dtype == np.float32, key
            assert np.array_equal(obs[key], want), f"{key} differs from the dataset at frame {t}"
        # the stream's newest reading is the frame's map
        assert np.array_equal(obs["tactile_120hz"][-1], obs["tactile"]) or t == 0
        touched += bool(obs["tactile_force"].max() > 1.0)
        obs, _, term, trunc, _ = env.step(a)
        assert not (term or trunc)
    assert touched > 30, "the grasp pressed the pads for at least a second"
