"""nms_gym: a CPG-driven gait2de neuro-musculoskeletal simulator as Gymnasium environments.

Importing the package registers the environments::

    import gymnasium as gym
    import nms_gym  # noqa: F401
    env = gym.make("nms_gym/HipSwing-v0")
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

EPISODE_STEPS = 1000  # 20 s at the default 20 ms control period

#: registered ids -> extra kwargs. Variants are registrations with different kwargs, never new classes.
ENV_VARIANTS: dict[str, dict] = {
    "nms_gym/HipSwing-v0": {},
    "nms_gym/HipSwing-PD-mild-v0": {"impairments": "mild"},
    "nms_gym/HipSwing-PD-moderate-v0": {"impairments": "moderate"},
    "nms_gym/HipSwing-PD-severe-v0": {"impairments": "severe"},
    "nms_gym/HipSwing-PD-tremor-v0": {"impairments": "tremor"},
    "nms_gym/HipSwing-PD-freezing-v0": {"impairments": "freezing"},
}

for _id, _kwargs in ENV_VARIANTS.items():
    if _id not in registry:
        register(
            id=_id,
            entry_point="nms_gym.envs.hip_swing:HipSwingEnv",
            vector_entry_point="nms_gym.envs.hip_swing:HipSwingVectorEnv",
            max_episode_steps=EPISODE_STEPS,
            kwargs={**_kwargs, "episode_steps": EPISODE_STEPS},
        )

__all__ = ["ENV_VARIANTS", "EPISODE_STEPS", "__version__"]
