"""Shared helpers of the Python package's tests (run by gym/tests/gym.rs through
pytest): the expert's servo targets as LeRobot actions, and the rollout binary."""

import json
import os
import subprocess

import numpy as np


def to_dataset_units(targets: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Servo radians -> LeRobot units (degrees; grippers 0..100 of their range), as
    tasks/src/units.rs converts them, with the servo-mode env's bounds as ranges."""
    out = np.degrees(targets)
    for g in (5, 11):
        out[..., g] = 100.0 * (targets[..., g] - low[g]) / (high[g] - low[g])
    return out.astype(np.float32)


def rollout(scenario: str, seed: int) -> dict | None:
    """`haptic-twin rollout --expert --json` (None when HAPTIC_TWIN_BIN is not set)."""
    exe = os.environ.get("HAPTIC_TWIN_BIN")
    if not exe:
        return None
    r = subprocess.run(
        [exe, "rollout", "--scenario", scenario, "--expert", "--seed", str(seed), "--json"],
        capture_output=True, text=True, timeout=600,
    )
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)
