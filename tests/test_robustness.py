"""Robustness: a bounded fuzz of every id, and every bad input a careless or hostile user may give, each rejected with
an error that names it."""

from __future__ import annotations

import numpy as np
import pytest

import nms_gym
from nms_gym._config import ConfigError
from nms_gym.body import Gait2de, simulate
from nms_gym.envs import HipSwingEnv, HipSwingVectorEnv
from nms_gym.neural import CPGParams, simulate_cpg

IDS = list(nms_gym.ENV_VARIANTS)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", IDS)
def test_fuzz_random_corner_and_out_of_box_actions(env_id):
    """64 envs x 600 steps per id through the native vector env: random, corner (+-1), out-of-box (+-3, +-1e3) and
    switching actions, with autoresets (100-step episodes): observations and rewards stay finite, nothing fails
    numerically (a walker falls under such commands: its episodes end by the task's own terminations)."""
    import gymnasium as gym

    n = 64
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", max_episode_steps=100)
    obs, _ = venv.reset(seed=11)
    rng = np.random.default_rng(5)
    d = venv.single_action_space.shape[0]  # 4 for the hip swings, 2 for DBS
    for k in range(600):
        kind = k % 5
        if kind == 0:
            a = rng.uniform(-1, 1, (n, d))
        elif kind == 1:
            a = rng.choice([-1.0, 1.0], size=(n, d))
        elif kind == 2:
            a = rng.choice([-3.0, 3.0, -1e3, 1e3], size=(n, d))
        elif kind == 3:
            a = np.where(rng.uniform(size=(n, 1)) < 0.5, 1.0, -1.0) * np.ones((n, d))
        else:
            a = rng.normal(0, 2, (n, d))
        obs, rew, term, _, info = venv.step(a.astype(np.float32))
        if term.any():
            own = venv.unwrapped.engine.task.terminations
            assert own and set(info["termination"][term]) <= set(own), info.get("failure")
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
        assert np.all(obs >= venv.single_observation_space.low) and np.all(obs <= venv.single_observation_space.high)


# ---- bad inputs, each named in the error -------------------------------------------------------------------------
ENV_ARGS = [
    ({"control_dt": 1e6}, "control_dt"),
    ({"control_dt": 0.0125}, "control_dt"),
    ({"substep": 1e-12}, "substep"),
    ({"control_dt": 1.0, "substep": 1e-5}, "control_dt"),  # 100 000 substeps per step
    ({"initial_noise": 100.0}, "initial_noise"),
    ({"initial_noise": -0.1}, "initial_noise"),
    ({"impairments": [{"name": "sensor_delay", "params": {"extra_fraction": 1e12}}]}, "sensor_delay"),
    ({"impairments": [{"name": "weakness", "params": {"fmax_factor": 1e12}}]}, "weakness.fmax_factor"),
    ({"impairments": [{"name": "rigidity", "params": {"passive_factor": 1e12}}]}, "rigidity.passive_factor"),
    ({"impairments": [{"name": "tremor", "params": {"amplitude": 1e9}}]}, "tremor.amplitude"),
    ({"impairments": [{"name": "variability", "params": {"sigma_s_sd": 10.0}}]}, "variability.sigma_s_sd"),
    ({"impairments": [{"name": "freezing", "params": {"hazard_per_s": 50.0}}]}, "freezing.hazard_per_s"),
    ({"impairments": [{"name": "hypokinesia", "params": {"alpha_factor": 3.0}}]}, "hypokinesia.alpha_factor"),
    ({"impairments": "parkinsons-ish"}, "profile"),
    ({"task": {"w_effrt": 1.0}}, "w_effrt"),
]


@pytest.mark.parametrize(("kwargs", "named"), ENV_ARGS, ids=[n for _, n in ENV_ARGS])
def test_bad_env_arguments_fail_at_construction(kwargs, named):
    with pytest.raises((ValueError, ConfigError), match=named.replace(".", r"\.").replace("*", r"\*")):
        HipSwingEnv(**kwargs)


BAD_ACTIONS = [
    ("a string", "0.1, 0.2, 0.3, 0.4"),
    ("complex", np.array([0.1j, 0, 0, 0])),
    ("a dict", {"i_inj": 0.0}),
    ("ragged", [[0.1, 0.2], [0.3]]),
    ("booleans", np.array([True, False, True, False])),
    ("objects", np.array([None, 0, 0, 0], dtype=object)),
    ("wrong shape", np.zeros(3)),
    ("non-finite", np.array([0.0, np.nan, 0.0, 0.0])),
]


@pytest.mark.parametrize(("what", "action"), BAD_ACTIONS, ids=[w for w, _ in BAD_ACTIONS])
def test_bad_actions_are_rejected_naming_action(what, action):
    env = HipSwingEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)
    venv = HipSwingVectorEnv(num_envs=2)
    venv.reset(seed=0)
    batched = np.stack([action, action]) if isinstance(action, np.ndarray) and action.dtype != object else action
    with pytest.raises(ValueError, match="action"):
        venv.step(batched)


def test_integer_actions_are_real_numbers():
    env = HipSwingEnv()
    env.reset(seed=0)
    env.step(np.array([0, 0, 1, 0]))  # integers are accepted (and clipped like any action)


BODY = Gait2de()
X0 = BODY.initial_state()


def _with(entries: dict) -> np.ndarray:
    x = X0.copy()
    for i, v in entries.items():
        x[i] = v
    return x


@pytest.mark.parametrize(("x", "u", "named"), [
    (X0, np.full(16, -0.1), r"u: excitations must lie in \[0, 2\]"),
    (X0, np.full(16, 2.5), r"u: excitations must lie in \[0, 2\]"),
    (_with({18: -0.5}), np.zeros(16), r"x: CE lengths .* must be positive"),
    (_with({18: 0.0}), np.zeros(16), r"x: CE lengths .* must be positive"),
    (_with({12: 1e200}), np.zeros(16), r"x: the model's outputs are not finite"),
    (_with({3: np.inf}), np.zeros(16), "x: non-finite"),
])  # fmt: skip
def test_body_api_rejects_inputs_outside_its_domain(x, u, named):
    with pytest.raises(ValueError, match=named):
        BODY.dynamics(x, u)
    with pytest.raises(ValueError, match=named):
        BODY.dynamics(np.stack([X0, x]), np.stack([np.zeros(16), u]))  # the batched path, naming the row
    assert BODY.dynamics(X0, np.full(16, 2.0)).xdot.shape == (50,)  # the domain's edge is inside


def test_simulate_and_simulate_cpg_reject_bad_spans():
    with pytest.raises(ValueError, match="t_end"):
        simulate(BODY, X0, lambda t: np.zeros(16), t_end=1e-12)
    with pytest.raises(ValueError, match=r"excitation: values must lie in \[0, 2\]"):
        simulate(BODY, X0, lambda t: np.full(16, 3.0), t_end=0.01)
    with pytest.raises(ValueError, match="x0: CE lengths"):
        simulate(BODY, _with({20: -1.0}), lambda t: np.zeros(16), t_end=0.01)
    t, _ = simulate(BODY, X0, lambda t: np.zeros(16), t_end=0.02)
    assert t[0] == 0.0 and t[-1] == 0.02
    with pytest.raises(ValueError, match="dt"):
        simulate_cpg(CPGParams(), t_end=0.001, dt=0.01)
    with pytest.raises(ValueError, match="y0"):
        simulate_cpg(CPGParams(), t_end=0.1, y0=np.zeros((2, 2)))
