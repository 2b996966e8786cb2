"""``nms_gym/HipSwing-v1``, ``nms_gym/HipSwing-v0`` and their variants: the seed paper's closed loop as a Gymnasium
environment.

The classes only name their task and carry its Gymnasium-style documentation (v1 and v0 share every section but the
description and the version history); everything else is the generic adapters of :mod:`nms_gym.envs.adapters` over
the engine and the task :mod:`nms_gym.tasks.hip_swing`.
"""

from __future__ import annotations

from ..tasks import markdown_info_table, markdown_observation_table
from ..tasks.hip_swing import INFOS, OBSERVATIONS
from .adapters import NmsEnv, NmsVectorEnv

__all__ = ["HipSwingEnv", "HipSwingV1Env", "HipSwingV1VectorEnv", "HipSwingVectorEnv"]

_TEMPLATE = r"""<<TITLE>>

    ## Description
<<DESCRIPTION>>
    ## Action Space
    ``Box(-1, 1, (4,), float32)``, mapped affinely (and clipped) to physical commands held for the control step;
    the physical values are in ``info["command"]`` (after impairments: ``info["effective_command"]``):

    | index | action | unit | value at -1 | value at +1 |
    |---|---|---|---|---|
    | 0 | i_inj (+ to the flexor, − to the extensor half-centre) | 1 (current units) | -4 | 4 |
    | 1 | σs | 1 | 6 | 25 |
    | 2 | α_MLR | 1 | 0 | 2 |
    | 3 | θ_MLR | 1 (V units) | -4 | 4 |

    The paper's constant command (i_inj 0, σs 10, α_MLR 1, θ_MLR 0) is action ``[0, -0.5789, 0, 0]``. The agent
    sets i_inj directly each step, so it may produce the paper's sinusoidal i_inj itself.

    ## Observation Space
    ``Box(low, high, (28,), float32)`` with finite bounds; each entry is a physical quantity divided by a fixed
    scale and clipped. Signs: hip + = flexion, knee + = hyperextension (flexion negative), ankle + = dorsiflexion.

<<OBS_TABLE>>

    ``info`` (physical units) holds, besides ``time``, ``command``, ``effective_command`` and the reward terms:

<<INFO_TABLE>>

    ## Rewards
    The sum, in this order, of (weights from ``nms_gym/tasks/<<TASK_FILE>>.toml`` or ``task=``; each term is in
    ``info``): ``reward_period = -w_period·min(|P_est − P*|/P*, 1)`` (1 until a period has been measured),
    ``reward_amplitude = -w_amplitude·min(|A_est − A*|/A*, 1)``, ``reward_effort = -w_effort·mean(u²)`` over the
    two driven muscles, ``reward_smooth = -w_smooth·mean((a_t − a_{t−1})²)/4``. P_est is the time between the last
    two upward crossings of the hip angle through its running mean, A_est the peak-to-peak hip angle over the last
    measured period (the target period until one is measured). The reward lies in [-(w_period + w_amplitude + w_effort + w_smooth), 0].

    ## Starting State
    Legs hanging (hip 0, knee −0.1 rad, ankle 0) plus uniform noise of ±``initial_noise`` rad on the driven hip and
    knee, muscles in isometric equilibrium at zero activation, CPG at rest; a ±1 start pulse (80 ms) desynchronises
    the flexor and extensor half-centres. Targets P* ∈ [0.9, 1.6] s and A* ∈ [0.6, 1.0] rad are drawn; with
    probability 0.5 they are redrawn once at a time in [8, 12] s. All randomness comes from ``reset(seed=...)``.

    ## Episode End
    ``truncated`` by the registration's ``max_episode_steps`` (1000 steps = 20 s at the default control period).
    ``terminated`` only on numerical failure, with ``info["termination"] = "numerical_failure"`` and
    ``info["failure"]`` describing it. At the last step (and on failure)
    ``info`` also holds the clinical metrics of the episode as ``clinical_<name>`` (see ``nms_gym.metrics``).

    ## Arguments
    | argument | default | meaning |
    |---|---|---|
    | ``control_dt`` | 0.02 | control period (s); a multiple of the substep |
    | ``substep`` | None | integrator substep (s); None = the loop file's 1 ms (2 ms is ~2x faster, 0.02 rad less accurate) |
    | ``impairments`` | None | PD profile name (``"mild"``, ``"moderate"``, ``"severe"``, ``"tremor"`` …), a path, or a list |
    | ``pd_calibration`` | None | the impairments' magnitude calibration (``nms_gym/impairments/calibrations``; None = the network's, ``""`` = ``magnitudes.toml``); the ``-PD-…-v2`` ids pass ``"hip_swing_v1_grid"`` |
    | ``task`` | None | overrides of the task parameters, e.g. ``{"w_effort": 0.0, "period_range": [1.0, 1.2]}`` |
    | ``initial_noise`` | None | rad, half-width of the initial hip/knee perturbation; None = the task file's 0.05 |
    | ``episode_steps`` | 1000 | the episode length the env assumes when it puts the clinical metrics in the last step's ``info`` (registered equal to ``max_episode_steps``; truncation itself is Gymnasium's ``TimeLimit``'s, which the env cannot see: under another limit wrap it, ``nms_gym.envs.EpisodeMetrics(gym.make(id, max_episode_steps=N))``, or pass both, ``gym.make(id, max_episode_steps=N, episode_steps=N)``); ``env.unwrapped.engine.end_info(0)`` gives them at any time |
    | ``render_mode`` | None | ``"rgb_array"`` (480×480 uint8 stick figure) or ``"human"`` (a matplotlib window where a display exists; headless, the frames are kept in ``env.unwrapped.last_frame``) |
    | ``upper_controller`` | None | ``"agent"`` (default: the action is the command above) or ``"bg"``: the basal-ganglia circuit of ``nms_gym.bg`` stands between the agent and the CPG (``nms_gym.upper``). The action is then ``Box(-1, 1, (2,))``, the cortical drive of the two BG channels (locomotion, a competing action) over [0, 40] spikes/s (action 0 = the tonic 20), the locomotor channel's GPi rate sets the command through the GPi → MLR map, and the observation gains 5 entries (GPi of both channels and STN rate / 100 spikes/s, the STN's 13–30 Hz RMS / 10 spikes/s, the dopamine level): ``Box((33,))``; observation entries 24–27 are then the previous normalised *command* |
    | ``dopamine`` | None | with ``upper_controller="bg"``: the circuit's dopamine level in [0, 1] (None = 1, healthy); lowering it alone makes the swing smaller and more variable (v1: 1.02 → 0.74 rad hip ROM at 0.1) |

    ## Version History
<<VERSION_HISTORY>>
    """

_DESCRIPTION_HEAD = """    A right-hip central pattern generator (Rowat–Selverston rhythm generator → pattern formation → motoneurons,
    Nassour et al. 2014) excites R Iliopsoas (flexor motoneuron) and R Glutei (extensor motoneuron) of van den
    Bogert's gait2de model (9 DOF, 16 Hill-type muscles, 75 kg, 1.8 m) with the trunk held at (0, 1 m, 0 rad).
"""
_DESCRIPTION_TAIL = """    Neural and body states are integrated together by one fixed-step ROS2
    scheme (1 ms substeps by default). Each control step the agent chooses the descending command of the CPG —
    injected current i_inj, slow conductance σs (the frequency knob), PF gain α_MLR and PF threshold shift θ_MLR —
    and must make the hip swing with a target period and amplitude that are drawn per episode and may change once
    mid-episode. Parkinson's disease impairments (``impairments=``) perturb the command, the motoneuron → muscle
    path, the sensory path or the body (see ``nms_gym.impairments``).
"""


def indented(table: str) -> str:
    """A Markdown table indented as a docstring's section body."""
    return "\n".join("    " + line for line in table.splitlines())


def _doc(title: str, task_file: str, description: str, history: str) -> str:
    """One env's docstring: the shared sections with its own title, task file, description and version history, the
    observation and info tables generated from the task's (``nms_gym.tasks.hip_swing``)."""
    text = _TEMPLATE.replace("<<TITLE>>", title).replace("<<TASK_FILE>>", task_file)
    text = text.replace("<<OBS_TABLE>>", indented(markdown_observation_table(OBSERVATIONS)))
    text = text.replace("<<INFO_TABLE>>", indented(markdown_info_table(OBSERVATIONS, INFOS)))
    text = text.replace("<<DESCRIPTION>>", _DESCRIPTION_HEAD + description + _DESCRIPTION_TAIL)
    return text.replace("<<VERSION_HISTORY>>", history)


class HipSwingV1Env(NmsEnv):
    task_name = "hip_swing_v1"


HipSwingV1Env.__doc__ = _doc(
    "The seed paper's neuro-musculoskeletal hip swing, with the agent as the upper (basal-ganglia/MLR) controller.",
    "hip_swing_v1",
    """    As the paper states it, the held body does not "interact with ground": the ground is removed (no contact force
    acts; ``nms_gym/loop/hip_swing_v1.toml``). Sensory neurons read the hip angle and inhibit their motoneuron
    (articular reflex); they are what softly limits the swing: −0.52 … +0.50 rad at the paper's command (σs 10,
    α_MLR 1, θ_MLR 0), −0.62 … +0.63 rad with them off, ends moved ≤ 0.045 rad by a 20 % stronger drive; the
    extension end meets the −30° passive limit and the knee swings freely. θ_MLR is the flexion/extension balance:
    it lowers the flexor PF threshold and raises the extensor's by the same amount (θ_MLR = +2 holds the mean hip
    0.12 rad more flexed than θ_MLR = −2; the PF duty cycles go 0.35/0.65 → 0.64/0.36). """,
    """    * v1 (nms_gym 0.2): the paper's set-up without ground contact (v0's toe struck the ground); the MN/SN set retuned
      so that the sensory neurons limit the swing (``nms_gym/loop/hip_swing_v1.toml``, each value tagged with its
      reason); θ_MLR moves the two PF thresholds in opposite directions (the flexion/extension balance; in v0 it moved
      both together). Same spaces, reward, task parameters and episode length as v0. In nms_gym 0.4 the optional
      ``upper_controller="bg"`` follows the revised circuit of ``nms_gym/DBS-v1`` (rates after the sources, a
      pattern-sensitive GPi → MLR readout): the default env (``upper_controller="agent"``) is bit-identical.
      ``nms_gym/HipSwing-PD-{mild,moderate,severe}-v2`` (nms_gym 0.5): this env with the PD profiles calibrated so
      that they lower the hip's range of motion at every command of a 27-command grid (``-v1``'s raised it at
      σs 14–15; docs/environments.md); the ``-v1`` PD ids are unchanged.
    * v0 (nms_gym 0.1): initial version, registered unchanged (bit-identical trajectories) for the published results.""",
)


class HipSwingEnv(NmsEnv):
    task_name = "hip_swing"


HipSwingEnv.__doc__ = _doc(
    "The seed paper's hip swing, first version (the toe strikes the ground): kept for published results.",
    "hip_swing",
    """    The v0 network (``nms_gym/loop/hip_swing.toml``) keeps gait2de's ground: the right toe strikes it for about 12 %
    of each cycle (up to ~134 N), and that friction, more than the sensory neurons, holds the swing to about
    ±0.5 rad; θ_MLR shifts both PF thresholds together (a co-activation knob). ``nms_gym/HipSwing-v1`` is the set-up
    as the paper states it. """,
    """    * v0 (nms_gym 0.1): initial version. Kept registered unchanged (bit-identical trajectories) for the results
      published with it; new work should use ``nms_gym/HipSwing-v1`` (no ground contact, SN-limited swing, θ_MLR as
      the flexion/extension balance).""",
)


class HipSwingV1VectorEnv(NmsVectorEnv):
    """``num_envs`` ``nms_gym/HipSwing-v1`` environments stepped in one call of the shared compiled engine
    (:class:`HipSwingV1Env`'s documentation applies to each; the vector conventions are
    :class:`~nms_gym.envs.adapters.NmsVectorEnv`'s)."""

    task_name = "hip_swing_v1"


class HipSwingVectorEnv(NmsVectorEnv):
    """``num_envs`` ``nms_gym/HipSwing-v0`` environments stepped in one call of the shared compiled engine
    (:class:`HipSwingEnv`'s documentation applies to each; the vector conventions are
    :class:`~nms_gym.envs.adapters.NmsVectorEnv`'s)."""

    task_name = "hip_swing"
