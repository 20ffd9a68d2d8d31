"""The twin as a `gymnasium.Env`: `HapticTwinEnv`, a thin layer over the Rust core.

The core (`gym_haptic_twin._internal.Core`) owns one episode and steps it exactly as
`haptic-twin eval` does (same seed, same start, same clamping, same ending rules);
this module checks actions, declares the spaces, renders the cameras and follows
gymnasium's API. It touches the twin only through the core.

Observations (LeRobot's env conventions):
  agent_pos          (12,) float32   both arms' joints, degrees, grippers 0..100
  environment_state  (15,) float32   object pose, carton lid frame and angle
  tactile            (2, 10, 10) float32  the right gripper's pads, newtons per taxel
  tactile_load       (2, 10, 10) float32  the same taxels' raw loads (N)
  tactile_force      (2,) float32         normal force on each pad (N)
  tactile_120hz      (4, 2, 10, 10) float32  the pads' four 120 Hz readings of the
                     last control tick, oldest first (zeros at reset)
The tactile keys are the dataset's features less `observation.` (a LeRobot policy
trained on a `haptic-twin generate` dataset finds every input it was trained on).
  pixels             {"top", "wrist_left", "wrist_right"}: (H, W, 3) uint8
                     (only with obs_type="pixels_agent_pos" or "all")
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _internal

CAMERAS = tuple(_internal.CAMERAS)
OBS_TYPES = ("agent_pos", "state", "pixels_agent_pos", "all")


class HapticTwinEnv(gym.Env):
    """One scenario of the twin (`jar`, `waffles`, `egg` or a scenario file).

    Args:
      scenario: a shipped scenario's name or the path of a scenario TOML file.
      obs_type: "agent_pos" (joints, environment state, tactile) or "state" (the
        same), "pixels_agent_pos" (those and the camera images), "all" (the same).
      cameras: which cameras `pixels` holds (default all three).
      image_size: (width, height) of the camera images in px (default 128x96,
        what `eval` renders for image policies).
      action_units: "dataset" (float32, degrees and 0..100, as LeRobot datasets
        and policies) or "servo" (float64 servo radians, for exact replays).
      reward: "tactile" (the tactile safety reward r_t of the frame the step
        started from) or "sparse" (1.0 at success, else 0.0).
      reward_calibration: a `calibration.json` from `haptic-twin reward`; default
        the scripted expert's clean episodes of the scenario.
      terminate_on_success: end the episode at success (eval's rule); with False
        only a failure or the time limit ends it.
      render_mode: "rgb_array" (the `top` camera) or None.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        scenario: str = "jar",
        obs_type: str = "agent_pos",
        cameras: tuple[str, ...] | list[str] | None = None,
        image_size: tuple[int, int] = (128, 96),
        action_units: str = "dataset",
        reward: str = "tactile",
        reward_calibration: str | None = None,
        terminate_on_success: bool = True,
        render_mode: str | None = "rgb_array",
    ):
        if obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type = {obs_type!r}: allowed are {', '.join(OBS_TYPES)}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode = {render_mode!r}: allowed are 'rgb_array' and None")
        self.cameras = tuple(CAMERAS if cameras is None else cameras)
        for c in self.cameras:
            if c not in CAMERAS:
                raise ValueError(f"unknown camera {c!r} (allowed: {', '.join(CAMERAS)})")
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.obs_type = obs_type
        self.render_mode = render_mode
        self._core = _internal.Core(
            str(scenario), action_units, bool(terminate_on_success), reward,
            None if reward_calibration is None else str(reward_calibration),
        )
        self._renderer = None
        self._servo = action_units == "servo"
        self.task = self._core.instruction
        self.task_description = self._core.instruction
        self.scenario = self._core.name
        self.max_steps = self._core.max_steps
        self._max_episode_steps = self.max_steps
        self.metadata = {**self.metadata, "render_fps": round(self._core.control_hz)}
        low, high = self._core.action_bounds()
        dtype = np.float64 if self._servo else np.float32
        self.action_space = spaces.Box(low.astype(dtype), high.astype(dtype), dtype=dtype)
        inf = np.float32(np.inf)
        obs = {
            "agent_pos": spaces.Box(-inf, inf, (12,), np.float32),
            "environment_state": spaces.Box(-inf, inf, (15,), np.float32),
            "tactile": spaces.Box(0.0, inf, (2, 10, 10), np.float32),
            "tactile_load": spaces.Box(0.0, inf, (2, 10, 10), np.float32),
            "tactile_force": spaces.Box(0.0, inf, (2,), np.float32),
            "tactile_120hz": spaces.Box(0.0, inf, (4, 2, 10, 10), np.float32),
        }
        if self._wants_pixels:
            w, h = self.image_size
            obs["pixels"] = spaces.Dict(
                {c: spaces.Box(0, 255, (h, w, 3), np.uint8) for c in self.cameras}
            )
        self.observation_space = spaces.Dict(obs)

    @property
    def _wants_pixels(self) -> bool:
        return self.obs_type in ("pixels_agent_pos", "all")

    def _cams(self):
        if self._renderer is None:
            w, h = self.image_size
            self._renderer = _internal.Cameras(w, h)
        return self._renderer

    def _observe(self, obs: dict) -> dict:
        if self._wants_pixels:
            cams = self._cams()
            obs["pixels"] = {c: cams.render(self._core, c) for c in self.cameras}
        return obs

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Starts the episode of `seed` (where eval's trial with that seed starts);
        without a seed, one drawn from the env's generator. `options` are ignored."""
        super().reset(seed=seed)
        episode_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**63))
        if episode_seed < 0:
            raise ValueError(f"seed = {seed}: must be >= 0")
        obs, info = self._core.reset(episode_seed)
        return self._observe(obs), info

    def step(self, action):
        """One control tick (1/30 s): `(obs, reward, terminated, truncated, info)`."""
        obs, reward, terminated, truncated, info = self._core.step(self._check(action))
        return self._observe(obs), float(reward), bool(terminated), bool(truncated), info

    def _check(self, action) -> np.ndarray:
        want = np.float64 if self._servo else np.float32
        units = "servo radians" if self._servo else "degrees, grippers 0..100"
        a = np.asarray(action)
        if a.dtype == object or not np.issubdtype(a.dtype, np.floating):
            raise ValueError(
                f"action has dtype {a.dtype}; expected floating point ({np.dtype(want).name}, {units})"
            )
        if a.shape != (12,):
            raise ValueError(
                f"action has shape {a.shape}; expected (12,): left arm 6 joints, then right arm 6 ({units})"
            )
        a = np.ascontiguousarray(a, dtype=want)
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            k = int(bad[0])
            raise ValueError(f"action[{k}] ({_internal.JOINT_NAMES[k]}) is {a[k]}: actions must be finite")
        return a

    def render(self):
        """The `top` camera's view now, (H, W, 3) uint8 (None without render_mode)."""
        if self.render_mode is None:
            return None
        return self._cams().render(self._core, "top")

    def qpos_digest(self) -> str:
        """The episode's running qpos digest (eval's `qpos_hash`)."""
        return self._core.qpos_digest()

    def close(self):
        self._renderer = None
        super().close()


class TaskTimeLimit(gym.wrappers.TimeLimit):
    """`TimeLimit` that also shows the env's `task` and `task_description`.

    gymnasium's wrappers do not forward attributes, and LeRobot's eval loop asks
    `hasattr(env, "task_description")` of the env `gym.make` returned to pass the
    instruction to the policy: without this it warns and passes an empty string."""

    @property
    def task(self) -> str:
        return self.env.unwrapped.task

    @property
    def task_description(self) -> str:
        return self.env.unwrapped.task_description


def make_env(scenario: str = "jar", max_episode_steps: int | None = None, **kwargs) -> gym.Env:
    """The registered ids' entry point: the env wrapped in a `TimeLimit` at the
    scenario's own time limit (the tick at which the twin's clock reaches it), so that
    any scenario file gets its own limit. The ids are registered without gymnasium's
    `OrderEnforcing` (the core refuses a step before `reset` itself), so that with the
    env checker off (as LeRobot makes envs) `gym.make` returns this wrapper, whose
    `task_description` LeRobot finds."""
    env = HapticTwinEnv(scenario=scenario, **kwargs)
    return TaskTimeLimit(env, max_episode_steps or env.max_steps)
