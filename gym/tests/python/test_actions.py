"""What the env accepts and refuses, and that seeds set the world: bad actions raise
a ValueError naming the problem, far out-of-range ones end the episode as eval's
`invalid_action`, a seed's reset is the same world however often it is made."""

import gymnasium as gym
import numpy as np
import pytest

import gym_haptic_twin  # noqa: F401  (registers the ids)


@pytest.fixture(scope="module")
def env():
    e = gym.make("gym_haptic_twin/Jar-v0", reward="sparse")
    yield e
    e.close()


def test_bad_actions_raise_value_errors_naming_the_problem(env):
    obs, _ = env.reset(seed=0)
    hold = obs["agent_pos"]
    cases = [
        (np.zeros(11, np.float32), r"shape \(11,\)"),
        (np.zeros((12, 1), np.float32), r"shape \(12, 1\)"),
        (np.zeros(12, np.int64), "dtype int64"),
        (np.array(["a"] * 12), "dtype <U1"),
        (np.where(np.arange(12) == 7, np.nan, hold).astype(np.float32), r"action\[7\] \(right_shoulder_lift\) is nan"),
        (np.where(np.arange(12) == 0, np.inf, hold).astype(np.float32), r"action\[0\] \(left_shoulder_pan\) is inf"),
    ]
    for a, msg in cases:
        with pytest.raises(ValueError, match=msg):
            env.step(a)
    # nothing was stepped by the refused actions; a list of floats is fine
    _, _, term, trunc, info = env.step([float(v) for v in hold])
    assert info["steps"] == 1 and not (term or trunc)


def test_clamping_and_invalid_actions_follow_eval(env):
    obs, _ = env.reset(seed=0)
    a = obs["agent_pos"].copy()
    a[11] = 110.0  # 10 % past the open end: clamped, counted
    _, _, term, _, info = env.step(a)
    assert not term and info["clamped"] == 1
    a[11] = 130.0  # 30 % past: more than eval's 25 % tolerance
    _, _, term, trunc, info = env.step(a)
    assert term and not trunc and info["failure"] == "invalid_action" and not info["is_success"]
    assert "right_gripper = 130 is outside its range" in info["reason"], info["reason"]
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(obs["agent_pos"])


def test_reset_seed_is_the_same_world(env):
    _, a = env.reset(seed=5)
    _, b = env.reset(seed=6)
    assert a["start_qpos_digest"] != b["start_qpos_digest"], "seeds randomise the objects"
    # options LeRobot passes are ignored
    obs, c = env.reset(seed=5, options={"lerobot_new_rollout": True})
    assert c["start_qpos_digest"] == a["start_qpos_digest"]
    hold = obs["agent_pos"]
    for _ in range(30):
        env.step(hold)
    first = env.unwrapped.qpos_digest()
    fresh = gym.make("gym_haptic_twin/Jar-v0", reward="sparse")
    obs2, d = fresh.reset(seed=5)
    assert d["start_qpos_digest"] == a["start_qpos_digest"]
    assert np.array_equal(obs2["agent_pos"], hold)
    for _ in range(30):
        fresh.step(hold)
    assert fresh.unwrapped.qpos_digest() == first
    # a reset without a seed draws one from the env's generator, reproducibly
    env.reset(seed=11)
    _, e1 = env.reset()
    env.reset(seed=11)
    _, e2 = env.reset()
    assert e1["seed"] == e2["seed"] and e1["start_qpos_digest"] == e2["start_qpos_digest"]


def test_step_before_reset_and_bad_options():
    e = gym.make("gym_haptic_twin/Jar-v0", reward="sparse").unwrapped
    with pytest.raises(RuntimeError, match="reset"):
        e.step(np.zeros(12, np.float32))
    for kw, msg in [({"action_units": "deg"}, "action_units"), ({"reward": "dense"}, "reward"),
                    ({"obs_type": "rgb"}, "obs_type"), ({"image_size": (8, 8), "obs_type": "all"}, "width")]:
        with pytest.raises(ValueError, match=msg):
            ee = gym.make("gym_haptic_twin/Jar-v0", **kw)
            ee.reset(seed=0)
