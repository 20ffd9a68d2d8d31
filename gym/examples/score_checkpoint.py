#!/usr/bin/env python3
"""Scores a `haptic-twin train` checkpoint from Python's own loop, the way `eval` does
in sync mode without latency, and compares the trials with an eval run's.

    .venv/bin/python gym/examples/score_checkpoint.py MODEL.safetensors \
        --task jar --trials 20 --seed 1000000 [--eval-trials DIR/trials.csv]

Prints one line per trial (seed, success, failure, steps, qpos digest) and the
success count; with `--eval-trials` (the `trials.csv` of `haptic-twin eval --policy
NAME=MODEL --noise-scale 0 --seed S --trials N`), whether every trial of the model
matches eval's bit for bit (the same final qpos digest, steps and outcome). Needs
the package in the Python (scripts/setup-gym).
"""

import argparse
import csv
import sys
import time

import gymnasium as gym

import gym_haptic_twin  # noqa: F401  (registers the ids)
from gym_haptic_twin import ChunkedPolicy, FlowPolicy


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", help="a checkpoint: NAME.safetensors or a folder")
    ap.add_argument("--task", default="jar", help="scenario name or file (default jar)")
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1_000_000, help="seed of trial 0")
    ap.add_argument("--noise-scale", type=float, default=0.0,
                    help="the sampler's starting noise (0: deterministic, eval's --noise-scale 0)")
    ap.add_argument("--eval-trials", help="an eval run's trials.csv to compare with")
    args = ap.parse_args()

    env = gym.make("gym_haptic_twin/Scenario-v0", scenario=args.task, reward="sparse")
    name = env.unwrapped.scenario
    policy = None
    rows = []
    t0 = time.perf_counter()
    for i in range(args.trials):
        seed = args.seed + i
        # eval gives trial i's policy the trial's seed (its sampler's noise)
        flow = FlowPolicy(args.model, seed=seed, noise_scale=args.noise_scale)
        policy = ChunkedPolicy(flow, name)
        obs, info = env.reset(seed=seed)
        policy.reset()
        while True:
            obs, _, term, trunc, info = env.step(policy.select_action(obs))
            if term or trunc:
                break
        row = dict(seed=seed, success=info["is_success"], failure=info["failure"] or "",
                   steps=info["steps"], chunks=policy.chunks, qpos=info["qpos_digest"])
        rows.append(row)
        print(f"{name} seed {seed}: {'success' if row['success'] else row['failure']:<14} "
              f"{row['steps']:4d} steps {row['chunks']:3d} chunks qpos {row['qpos']}", flush=True)
    wins = sum(r["success"] for r in rows)
    print(f"{name}: {wins}/{len(rows)} successes from Python ({time.perf_counter() - t0:.0f} s)")
    if not args.eval_trials:
        return 0
    with open(args.eval_trials) as f:
        theirs = {int(r["seed"]): r for r in csv.DictReader(f) if r["task"] == name}
    same = 0
    for r in rows:
        e = theirs.get(r["seed"])
        if e is None:
            print(f"seed {r['seed']}: not in {args.eval_trials}")
            continue
        ok = (e["qpos_hash"] == r["qpos"] and int(e["steps"]) == r["steps"]
              and (e["success"] == "true") == r["success"] and int(e["chunks"]) == r["chunks"])
        same += ok
        if not ok:
            print(f"seed {r['seed']}: differs: eval {e['success']} {e['failure']} "
                  f"{e['steps']} steps qpos {e['qpos_hash']}")
    print(f"{name}: {same}/{len(rows)} trials identical to eval's")
    return 0 if same == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
