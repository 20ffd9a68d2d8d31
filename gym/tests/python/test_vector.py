"""Vector envs as LeRobot makes them (`autoreset_mode=SAME_STEP`): a jar episode per
env run to its end, the finished env reset in the same step, the final info kept; in
gymnasium's SyncVectorEnv and in our own HapticTwinVectorEnv (`gym.make_vec`, the
ticks run in parallel in Rust), each the very episodes a single env runs."""

import gymnasium as gym
import numpy as np
import pytest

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


def _sync():
    return gym.vector.SyncVectorEnv(
        [lambda: gym.make("gym_haptic_twin/Jar-v0", action_units="servo", reward="sparse")] * 2,
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )


def _ours():
    venv = gym.make_vec("gym_haptic_twin/Jar-v0", num_envs=2, action_units="servo",
                        reward="sparse", autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    assert isinstance(venv, gym_haptic_twin.HapticTwinVectorEnv)
    return venv


@pytest.mark.parametrize("make", [_sync, _ours], ids=["SyncVectorEnv", "HapticTwinVectorEnv"])
def test_vector_env_same_step_autoreset_runs_jar_episodes_to_their_end(make):
    actions = _expert_actions()
    single = _single_run_lengths(actions)
    venv = make()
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


def test_our_vector_env_next_step_autoreset_and_tactile_rewards():
    # the same episodes as single envs, with the tactile reward, step by step
    venv = gym.make_vec("gym_haptic_twin/Jar-v0", num_envs=2, action_units="servo")
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert venv.observation_space["tactile"].shape == (2, 2, 10, 10)
    assert venv.task_description == venv.envs[0].task_description
    singles = [gym.make("gym_haptic_twin/Jar-v0", action_units="servo") for _ in SEEDS]
    for env, s in zip(singles, SEEDS):
        env.reset(seed=s)
    obs, _ = venv.reset(seed=SEEDS)
    actions = _expert_actions()
    done = np.zeros(2, dtype=bool)
    for t, a in enumerate(actions):
        obs, reward, term, trunc, info = venv.step(a)
        for i, env in enumerate(singles):
            if done[i]:
                # NEXT_STEP: the step after the end resets that env, reward 0
                assert reward[i] == 0.0 and not term[i] and info["steps"][i] == 0
                continue
            o, r, te, tr, inf = env.step(a[i])
            assert r == reward[i] and te == term[i] and tr == trunc[i], (t, i)
            assert np.array_equal(o["tactile"], obs["tactile"][i])
            assert inf["qpos_digest"] == info["qpos_digest"][i]
        if done.any():
            break
        done = term | trunc
    assert done.any() and t < len(actions) - 1
    with pytest.raises(ValueError, match="must be finite"):
        venv.step(np.full((2, 12), np.nan))
    with pytest.raises(ValueError, match="num_envs = 0"):
        gym.make_vec("gym_haptic_twin/Jar-v0", num_envs=0)
    venv.close()


def test_step_many_refuses_the_same_env_twice():
    env = gym.make("gym_haptic_twin/Jar-v0")
    obs, _ = env.reset(seed=0)
    core = env.unwrapped._core
    with pytest.raises(ValueError, match="the same env twice"):
        _internal.step_many([core, core], [obs["agent_pos"], obs["agent_pos"]])
    with pytest.raises(ValueError, match="2 envs but 1 actions"):
        _internal.step_many([core, core], [obs["agent_pos"]])


def _same(a, b, where):
    """`a` and `b` equal as gymnasium's vector envs return them: dicts key by key,
    arrays in shape, dtype and values (object arrays element by element)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), (where, sorted(a), sorted(b))
        for k in a:
            _same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (tuple, list)):
        assert type(a) is type(b) and len(a) == len(b), (where, a, b)
        for n, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{where}[{n}]")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), (where, type(b))
        assert a.shape == b.shape and a.dtype == b.dtype, (where, a.shape, b.shape, a.dtype, b.dtype)
        if a.dtype == object:
            for x, y in zip(a, b):
                _same(x, y, f"{where}[.]")
        else:
            assert np.array_equal(a, b), where
    else:
        assert type(a) is type(b) and a == b, (where, a, b)


@pytest.mark.parametrize("mode", [gym.vector.AutoresetMode.NEXT_STEP,
                                  gym.vector.AutoresetMode.SAME_STEP], ids=["next", "same"])
def test_our_vector_env_returns_what_sync_vector_env_returns(mode):
    """Step for step through two expert jar episodes and past their ends, our vector env
    (stacked and merged in Rust while every env steps) returns SyncVectorEnv's
    observations, rewards, endings and infos: keys, dtypes and values."""
    ours = gym.make_vec("gym_haptic_twin/Jar-v0", num_envs=2, action_units="servo",
                        autoreset_mode=mode)
    sync = gym.make_vec("gym_haptic_twin/Jar-v0", num_envs=2, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": mode}, action_units="servo")
    assert isinstance(sync, gym.vector.SyncVectorEnv)
    _same(ours.reset(seed=SEEDS), sync.reset(seed=SEEDS), "reset")
    ends = 0
    for t, a in enumerate(_expert_actions()):
        got, want = ours.step(a), sync.step(a)
        _same(got, want, f"step {t}")
        ends += int((want[2] | want[3]).sum())
    assert ends >= 2, "both episodes ended (and the envs were reset) within the run"
