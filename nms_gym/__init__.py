"""nms_gym: a CPG-driven gait2de neuro-musculoskeletal simulator as Gymnasium environments.

Importing the package registers the environments::

    import gymnasium as gym
    import nms_gym  # noqa: F401
    env = gym.make("nms_gym/HipSwing-v0")
"""

from ._compile import configure_cache

configure_cache()  # (before any kernel module is imported: numba's cache keyed on the sources)

from .envs.registration import ENV_VARIANTS, EPISODE_STEPS, register_envs  # noqa: E402

__version__ = "0.5.0"

register_envs()

__all__ = ["ENV_VARIANTS", "EPISODE_STEPS", "__version__"]
