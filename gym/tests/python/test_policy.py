"""A checkpoint of `haptic-twin train` driven from Python scores the same trials as
`haptic-twin eval --noise-scale 0` (sync, no latency, whole chunks): per trial the
same outcome, steps, chunks and final qpos digest, bit for bit. The model is a
baseline trained for a few steps on two expert episodes: enough that its chunks
depend on the observation, so the observations Python hands it must be eval's."""

import csv
import os
import subprocess
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import gym_haptic_twin  # noqa: F401  (registers the ids)
from gym_haptic_twin import ChunkedPolicy, FlowPolicy

EXE = os.environ.get("HAPTIC_TWIN_BIN")
TRIALS, SEED = 3, 40
ROOT = Path(__file__).resolve().parents[3]


def cli(*args):
    r = subprocess.run([EXE, *map(str, args)], capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, f"haptic-twin {' '.join(map(str, args))}:\n{r.stderr}"
    return r


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    assert EXE, "HAPTIC_TWIN_BIN: gym/tests/gym.rs sets it to the built binary"
    d = tmp_path_factory.mktemp("policy")
    # the jar task, cut to 4 s so that untrained-looking grips end by the limit
    text = (ROOT / "scenarios" / "jar.toml").read_text()
    line = next(l for l in text.splitlines() if l.startswith("time_limit_s"))
    scenario = d / "jar.toml"
    scenario.write_text(text.replace(line, "time_limit_s = 4.0"))
    cli("generate", "--scenario", "jar", "--success", 2, "--out", d / "dataset", "--jobs", 1)
    ckpt = d / "baseline.safetensors"
    cli("train", "--kind", "baseline", "--steps", 40, "--batch", 8, "--dataset", d / "dataset",
        "--out", ckpt)
    cli("eval", "--policy", f"b={ckpt}", "--scenario", scenario, "--trials", TRIALS, "--seed", SEED,
        "--noise-scale", 0, "--jobs", 1, "--out", d / "eval")
    with open(d / "eval" / "trials.csv") as f:
        rows = list(csv.DictReader(f))
    return ckpt, scenario, rows


def test_python_runs_evals_trials(trained):
    ckpt, scenario, rows = trained
    assert len(rows) == TRIALS
    policy = ChunkedPolicy(FlowPolicy(str(ckpt), noise_scale=0.0), "jar")
    assert policy.policy.chunk_len >= 1 and policy.policy.tasks
    env = gym.make("gym_haptic_twin/Scenario-v0", scenario=str(scenario))
    for row in rows:
        seed = int(row["seed"])
        obs, info = env.reset(seed=seed)
        policy.reset()
        while True:
            obs, _, term, trunc, info = env.step(policy.select_action(obs))
            if term or trunc:
                break
        assert info["qpos_digest"] == row["qpos_hash"], f"seed {seed}: {info} vs {row}"
        assert info["steps"] == int(row["steps"]), (info, row)
        assert info["is_success"] == (row["success"] == "true"), (info, row)
        assert policy.chunks == int(row["chunks"]), (policy.chunks, row)
    # the chunks depend on what the policy sees: another state, another chunk
    p = FlowPolicy(str(ckpt), noise_scale=0.0)
    obs, _ = env.reset(seed=SEED)
    a = p.act(obs, "jar")
    moved = dict(obs, agent_pos=obs["agent_pos"] + np.float32(5.0))
    p.reset()
    b = p.act(moved, "jar")
    assert a.shape == (p.chunk_len, 12) and a.dtype == np.float32
    assert not np.array_equal(a, b), "the trained model's chunk ignores the joint state"


def test_bad_observations_and_tasks_are_refused_by_name(trained):
    ckpt, scenario, _ = trained
    p = FlowPolicy(str(ckpt))
    env = gym.make("gym_haptic_twin/Jar-v0")
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="does not know task `pour`"):
        p.act(obs, "pour")
    with pytest.raises(ValueError, match="agent_pos"):
        p.act({k: v for k, v in obs.items() if k != "agent_pos"}, "jar")
    bad = dict(obs, agent_pos=np.full(12, np.nan, dtype=np.float32))
    with pytest.raises(ValueError, match="agent_pos` value 0 is NaN"):
        p.act(bad, "jar")
    with pytest.raises(ValueError, match="has 3 values, expected 12"):
        p.act(dict(obs, agent_pos=np.zeros(3, dtype=np.float32)), "jar")
    with pytest.raises(ValueError, match="policy checkpoint"):
        FlowPolicy(str(scenario))
    with pytest.raises(ValueError, match="does not know task"):
        ChunkedPolicy(p, "pour")
