"""Vector envs as LeRobot makes them (`autoreset_mode=SAME_STEP`): a jar episode per
env run to its end, the finished env reset in the same step, the final info kept."""

import gymnasium as gym
import numpy as np

import gym_haptic_twin  # noqa: F401  (registers the ids)
from gym_haptic_twin import _internal

SEEDS = [3, 4]


def _expert_actions():
    """Each seed's expert targets, held at the last row once they run out."""
    plans = [_internal.expert_targets("jar", s)[0] for s in SEEDS]
    n = max(len(p) for p in plans) + 40
    return np.stack([np.concatenate([p, np.repeat(p[-1:], n - len(p), 0)]) for p in plans], 1)


def _single_run_lengths(actions):
    out = []
    for i, s in enumerate(SEEDS):
        env = gym.make("gym_haptic_twin/Jar-v0", action_units="servo", reward="sparse")
        env.reset(seed=s)
        for t, a in enumerate(actions[:, i]):
            _, _, term, trunc, info = env.step(a)
            if term or trunc:
                out.append((t + 1, info["is_success"], info["qpos_digest"]))
                break
    return out


def test_sync_vector_env_same_step_autoreset_runs_jar_episodes_to_their_end():
    actions = _expert_actions()
    single = _single_run_lengths(actions)
    venv = gym.vector.SyncVectorEnv(
        [lambda: gym.make("gym_haptic_twin/Jar-v0", action_units="servo", reward="sparse")] * 2,
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )
    obs, info = venv.reset(seed=SEEDS)
    assert obs["agent_pos"].shape == (2, 12) and obs["tactile"].shape == (2, 2, 10, 10)
    ended = {}
    for t, a in enumerate(actions):
        obs, reward, term, trunc, info = venv.step(a)
        for i in np.flatnonzero(term | trunc):
            if i in ended:
                continue
            assert "final_info" in info and info["final_info"]["_is_success"][i]
            ended[int(i)] = (t + 1, bool(info["final_info"]["is_success"][i]),
                             info["final_info"]["qpos_digest"][i])
            # SAME_STEP: the returned observation is the next episode's first one
            assert info["final_obs"] is not None
            assert obs["agent_pos"][i].tolist() != info["final_obs"][i]["agent_pos"].tolist()
            assert info["steps"][i] == 0, "the env was reset in the same step"
        if len(ended) == 2:
            break
    assert len(ended) == 2, f"only {sorted(ended)} ended within {len(actions)} steps"
    # each env's episode is the one a single env runs: same length, outcome, digest
    assert [ended[0], ended[1]] == single, (ended, single)
    assert all(s for _, s, _ in single), "the expert's jar episodes succeed"
    venv.close()


def test_async_vector_env_steps_in_subprocesses():
    venv = gym.vector.AsyncVectorEnv(
        [lambda: gym.make("gym_haptic_twin/Jar-v0", reward="sparse")] * 2,
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )
    obs, _ = venv.reset(seed=[0, 0])
    hold = obs["agent_pos"]
    for _ in range(20):
        obs, _, term, trunc, info = venv.step(hold)
    assert not (term | trunc).any()
    # the same seed and actions in two processes: the same world, bit for bit
    assert info["qpos_digest"][0] == info["qpos_digest"][1]
    assert np.array_equal(obs["environment_state"][0], obs["environment_state"][1])
    venv.close()
