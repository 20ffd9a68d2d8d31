"""LeRobot env plugin: `--env.type=haptic_twin` for `lerobot-eval` and `lerobot-train`.

    lerobot-eval --env.discover_packages_path=gym_haptic_twin --env.type=haptic_twin \\
        --env.task=Jar-v0 --policy.path=outputs/train/act/checkpoints/last/pretrained_model

LeRobot imports this module (every submodule of the package given to
`--env.discover_packages_path`); it registers `HapticTwinEnvConfig` under the name
`haptic_twin`, whose `package_name` is `gym_haptic_twin` and `gym_id`
`gym_haptic_twin/<task>`. The env's keys map to LeRobot's features:

  agent_pos          -> observation.state               (STATE, 12)
  environment_state  -> observation.environment_state   (ENV, 15)
  pixels/<camera>    -> observation.images.<camera>     (VISUAL, H x W x 3), with
                        obs_type="pixels_agent_pos"
  tactile            -> observation.tactile             (STATE, 2 x 10 x 10)
  tactile_load       -> observation.tactile_load        (STATE, 2 x 10 x 10)
  tactile_force      -> observation.tactile_force       (STATE, 2)
  tactile_120hz      -> observation.tactile_120hz       (STATE, 4 x 2 x 10 x 10)

The tactile keys are the dataset's features: LeRobot <= 0.5 drops observation keys it
does not know; from 0.6 it passes them on, and 0.7's lerobot-eval refuses a checkpoint
that takes a feature the env does not offer (an ACT trained on our dataset takes every
STATE feature, the four tactile ones included).

LeRobot 0.7's `lerobot-eval` records its videos from an RGB observation, so with
`obs_type="agent_pos"` the plugin adds the `top` camera there (`video_camera`); 0.4
records `env.render()` and gets the state alone.

Only this module imports LeRobot; the rest of the package works without it.
"""

import importlib.util
from dataclasses import dataclass, field

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig

import gym_haptic_twin  # noqa: F401  (registers the gymnasium ids)
from gym_haptic_twin import _internal

CAMERAS = ("top", "wrist_left", "wrist_right")
TACTILE = {
    "tactile": (2, 10, 10),
    "tactile_load": (2, 10, 10),
    "tactile_force": (2,),
    "tactile_120hz": (4, 2, 10, 10),
}


def _videos_from_observations() -> bool:
    """Whether this LeRobot's `lerobot-eval` records its videos from an RGB observation
    (0.7's `lerobot.sim` layer: `StepResult.frames`) rather than from `env.render()`
    (0.4): with a state-only observation it then stops at the first frame."""
    return importlib.util.find_spec("lerobot.sim") is not None


def _features_map() -> dict[str, str]:
    m = {
        "action": "action",
        "agent_pos": "observation.state",
        "environment_state": "observation.environment_state",
    }
    m.update({k: f"observation.{k}" for k in TACTILE})
    m.update({f"pixels/{c}": f"observation.images.{c}" for c in CAMERAS})
    return m


@EnvConfig.register_subclass("haptic_twin")
@dataclass
class HapticTwinEnvConfig(EnvConfig):
    """The twin's tasks: `Jar-v0`, `Waffles-v0`, `Egg-v0` (or `Scenario-v0` with
    `scenario=PATH`). `obs_type`: "agent_pos" (state, environment state, tactile) or
    "pixels_agent_pos" (and the cameras, `observation_width` x `observation_height`).
    `video_camera`: with "agent_pos", the one camera added to the observation as
    `pixels` for a LeRobot whose `lerobot-eval` records its videos from observations
    (0.7; "auto": `top` there, none for 0.4, which records `env.render()`; "none": never)."""

    task: str | None = "Jar-v0"
    fps: int = 30
    obs_type: str = "agent_pos"
    observation_width: int = 128
    observation_height: int = 96
    render_mode: str = "rgb_array"
    reward: str = "tactile"
    scenario: str | None = None
    video_camera: str = "auto"
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            "action": PolicyFeature(type=FeatureType.ACTION, shape=(12,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(12,)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(15,)),
            **{k: PolicyFeature(type=FeatureType.STATE, shape=s) for k, s in TACTILE.items()},
        }
    )
    features_map: dict[str, str] = field(default_factory=_features_map)

    def __post_init__(self):
        if self.video_camera not in ("auto", "none", *CAMERAS):
            raise ValueError(
                f"video_camera = {self.video_camera!r}: allowed are auto, none, {', '.join(CAMERAS)}"
            )
        for c in self._cameras() or ():
            self.features[f"pixels/{c}"] = PolicyFeature(
                type=FeatureType.VISUAL,
                shape=(self.observation_height, self.observation_width, 3),
            )

    def _cameras(self) -> tuple[str, ...] | None:
        """The cameras the observation holds (None: no pixels)."""
        if self.obs_type in ("pixels_agent_pos", "all"):
            return CAMERAS
        camera = self.video_camera
        if camera == "auto":
            camera = "top" if _videos_from_observations() else "none"
        return None if camera == "none" else (camera,)

    def sim_settings(self) -> dict:
        """LeRobot 0.7's description of the simulator (0.4 never asks): actions are
        absolute joint targets ("position", not the base class's "delta"), named as
        the dataset names `observation.state` and `action`."""
        settings = super().sim_settings()
        names = tuple(f"{j}.pos" for j in _internal.JOINT_NAMES)
        settings.update(control_mode="position", semantics=f"{self.type}-position-v1",
                        state_names=names, action_names=names)
        return settings

    @property
    def gym_kwargs(self) -> dict:
        cameras = self._cameras()
        kw = {
            "obs_type": "pixels_agent_pos" if cameras else self.obs_type,
            "image_size": (self.observation_width, self.observation_height),
            "render_mode": self.render_mode,
            "reward": self.reward,
        }
        if cameras:
            kw["cameras"] = cameras
        if self.scenario is not None:
            kw["scenario"] = self.scenario
        return kw
