"""The registered ids: each a registration of an adapter class with keyword arguments, never a new class.

``register_envs()`` runs on ``import nms_gym``. Every id gets ``max_episode_steps`` (Gymnasium's ``TimeLimit``), the
same ``episode_steps`` in its kwargs (when the env puts the episode metrics in the last info), and a
``vector_entry_point`` (the native batched env, ``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")``).
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

__all__ = ["ENTRY_POINTS", "ENV_VARIANTS", "EPISODE_STEPS", "register_envs"]

EPISODE_STEPS = 1000  # 20 s at the default 20 ms control period

#: registered ids -> extra kwargs. Variants are registrations with different kwargs, never new classes.
ENV_VARIANTS: dict[str, dict] = {
    "nms_gym/HipSwing-v1": {},
    "nms_gym/HipSwing-PD-mild-v1": {"impairments": "mild"},
    "nms_gym/HipSwing-PD-moderate-v1": {"impairments": "moderate"},
    "nms_gym/HipSwing-PD-severe-v1": {"impairments": "severe"},
    "nms_gym/HipSwing-PD-tremor-v1": {"impairments": "tremor"},
    "nms_gym/HipSwing-PD-freezing-v1": {"impairments": "freezing"},
    # v2 PD: the same profiles with magnitudes whose direction holds over the commands (calibrations/hip_swing_v1_grid)
    "nms_gym/HipSwing-PD-mild-v2": {"impairments": "mild", "pd_calibration": "hip_swing_v1_grid"},
    "nms_gym/HipSwing-PD-moderate-v2": {"impairments": "moderate", "pd_calibration": "hip_swing_v1_grid"},
    "nms_gym/HipSwing-PD-severe-v2": {"impairments": "severe", "pd_calibration": "hip_swing_v1_grid"},
    # v0: the first version (the toe strikes the ground), registered unchanged for the results published with it
    "nms_gym/HipSwing-v0": {},
    "nms_gym/HipSwing-PD-mild-v0": {"impairments": "mild"},
    "nms_gym/HipSwing-PD-moderate-v0": {"impairments": "moderate"},
    "nms_gym/HipSwing-PD-severe-v0": {"impairments": "severe"},
    "nms_gym/HipSwing-PD-tremor-v0": {"impairments": "tremor"},
    "nms_gym/HipSwing-PD-freezing-v0": {"impairments": "freezing"},
    "nms_gym/DBS-v1": {},
    "nms_gym/Walk-v0": {},
}
#: registered ids -> the classes of ``nms_gym.envs`` they make: ``<name>Env`` and ``<name>VectorEnv``.
ENTRY_POINTS: dict[str, str] = {
    i: "DBS" if i.startswith("nms_gym/DBS") else "Walk" if i.startswith("nms_gym/Walk") else
    "HipSwingV1" if i.endswith(("-v1", "-v2")) else "HipSwing" for i in ENV_VARIANTS
}


def register_envs() -> None:
    """Register every id of :data:`ENV_VARIANTS` (ids already registered are left as they are)."""
    for env_id, kwargs in ENV_VARIANTS.items():
        cls = ENTRY_POINTS[env_id]
        if env_id not in registry:
            register(
                id=env_id,
                entry_point=f"nms_gym.envs:{cls}Env",
                vector_entry_point=f"nms_gym.envs:{cls}VectorEnv",
                max_episode_steps=EPISODE_STEPS,
                kwargs={**kwargs, "episode_steps": EPISODE_STEPS},
            )
