"""``nms_gym/DBS-v1``: closed-loop deep-brain stimulation of the basal ganglia that drive the hip swing.

The classes name their task and carry its Gymnasium-style documentation; everything else is the generic adapters
of :mod:`nms_gym.envs.adapters` over the engine and the task :mod:`nms_gym.tasks.dbs`.
"""

from __future__ import annotations

from ..tasks import markdown_info_table, markdown_observation_table
from ..tasks.dbs import INFOS, OBSERVATIONS
from .adapters import NmsEnv, NmsVectorEnv
from .hip_swing import indented

__all__ = ["DBSEnv", "DBSVectorEnv"]


class DBSEnv(NmsEnv):
    r"""Closed-loop deep-brain stimulation (DBS) of a Parkinsonian basal ganglia that drive the seed paper's hip swing.

    ## Description
    Level 1 of the seed paper's model: a firing-rate basal-ganglia circuit (striatal D1/D2, GPe, STN, GPi/SNr,
    thalamus; Nevado-Holgado, Terry & Bogacz 2010, Gurney, Prescott & Redgrave 2001; ``nms_gym.bg``) runs at a
    depleted dopamine level (0.1 by default, ``dopamine=``), just past its beta threshold, where the STN–GPe loop's
    13–30 Hz rhythm comes in bursts (envelope CV ~0.45, bursts ~0.3 s) at ~90× the healthy power. The locomotor
    channel's GPi output — its mean and the amplitude of its beta pattern — sets the descending command of the
    right-hip CPG of ``nms_gym/HipSwing-v1`` (trunk held, no ground) through the GPi → MLR map, so the depletion
    alone makes the swing smaller (0.74 rad peak-to-peak vs 1.02 healthy) and more variable. The agent is the
    stimulator of the STN: each control step (20 ms) it sets the amplitude (activated fraction) and the pulse
    frequency, and must suppress beta while keeping the movement, at low stimulation energy — the closed-loop DBS
    setting of Krylov et al. 2020 and Lu et al. 2020. Stimulation works through its pulses: each pulse's charge
    builds a block that locks the activated cells to the pulses only at high rates (half block at 100 Hz), so
    ≤ 50 Hz does not suppress beta (0–5 %), 130–185 Hz does (≥ 90 % from amplitude 0.25), and an amplitude
    without pulses does nothing.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``, mapped affinely (and clipped) to the stimulator's setting, held for the control
    step (physical values in ``info["command"]``; ranges from ``nms_gym/upper/bg.toml``):

    | index | action | unit | value at -1 | value at +1 |
    |---|---|---|---|---|
    | 0 | stimulation amplitude: activated fraction of the STN | 1 | 0 | 1 |
    | 1 | pulse frequency | Hz | 0 | 200 |

    Pulses are 60 µs wide; each comes ``1 / frequency`` after the last (a changed frequency takes effect from the
    last pulse, as on a stimulator; amplitude 0 delivers none). No stimulation is action ``[-1, *]``; continuous 130 Hz at amplitude 0.5 is ``[0, 0.3]``
    (``nms_gym.evaluation.dbs_action(amplitude, frequency_hz)`` converts).

    ## Observation Space
    ``Box(low, high, (32,), float32)`` with finite bounds; each entry a physical quantity divided by a fixed scale and
    clipped. What an implanted sensing stimulator and the limb give — an electrode, not the population rates:

<<OBS_TABLE>>

    The electrode signal is the channel-mean STN somatic rate, held for 2 ms from each pulse (artefact blanking,
    sample and hold) and band-passed 13–30 Hz; the window (260 ms) ends one control period (the sensing latency)
    before the observation (``nms_gym/upper/bg.toml``). The table is generated from
    ``nms_gym.tasks.dbs.OBSERVATIONS``. ``info`` (physical units) holds, besides ``time``, ``command``,
    ``effective_command``, the reward terms and the circuit's outputs (``nms_gym.upper``):

<<INFO_TABLE>>

    ## Rewards
    The sum, in this order, of (weights from ``nms_gym/tasks/dbs.toml`` or ``task=``; each term is in ``info``):
    ``reward_beta = -w_beta·min(beta_rms/beta_ref_rms, 2)`` (beta_rms: the electrode's online beta RMS now, 0.25 s
    average; beta_ref_rms = 5.6 spikes/s, the unstimulated level), ``reward_energy = -w_energy·amplitude²·frequency/
    130 Hz`` (proportional to the energy delivered per second), ``reward_movement = -w_movement·min(|A_est −
    A_ref|/A_ref, 1)`` (A_ref = 1.02 rad, the healthy swing). Weights 1, 0.5, 0.5. The reward lies in
    [-(2 w_beta + 200/130 w_energy + w_movement), 0]. Constant stimulation at ≤ 2 Hz scores as no stimulation
    (a test evaluates a grid of constants against no DBS and against the published agent).

    ## Starting State
    The circuit at its equilibrium for the tonic cortex (each env its own noise stream, seeded from
    ``reset(seed=...)``), no stimulation, an empty electrode window; the legs hanging (hip 0, knee −0.1 rad, ankle 0)
    plus uniform noise of ±``initial_noise`` rad (0.05) on the driven hip and knee; the CPG at rest with its ±1 start
    pulse.

    ## Episode End
    ``truncated`` by the registration's ``max_episode_steps`` (1000 steps = 20 s). ``terminated`` only on numerical
    failure (``info["termination"] = "numerical_failure"``). The last info holds the episode's metrics after a 2 s
    warm-up as ``clinical_<name>``: ``beta_rms``, ``stimulation_energy``, ``dbs_amplitude``, ``dbs_frequency_hz``
    (amplitude-weighted; NaN where nothing was delivered) and the hip's clinical metrics (``hip_rom_rad`` …).

    ## Arguments
    | argument | default | meaning |
    |---|---|---|
    | ``dopamine`` | None | the circuit's dopamine level in [0, 1]; None = the task file's 0.1 |
    | ``task`` | None | overrides of the task parameters, e.g. ``{"w_energy": 0.0}`` |
    | ``impairments`` | None | PD profile or list, applied on top (as in ``HipSwing-v1``) |
    | ``control_dt`` | 0.02 | control period (s); a multiple of the integrator substep and of the circuit's 1 ms step |
    | ``substep`` | None | integrator substep (s); None = the network file's 1 ms |
    | ``initial_noise`` | None | rad, half-width of the initial hip/knee perturbation; None = the task file's 0.05 |
    | ``episode_steps`` | 1000 | the episode length the env assumes for the episode metrics (see ``HipSwing-v1``) |
    | ``render_mode`` | None | ``"rgb_array"`` or ``"human"`` (the stick figure) |

    ## Version History
    * v1: stimulation works through its pulses (a charge-driven block: no effect without high-frequency pulses);
      basal-ganglia physiology after the sources (GPe falls, STN and GPi rise with dopamine loss; selection weakens,
      does not invert; a movement input lowers beta; a pattern-sensitive GPi → MLR readout); bursty beta at the
      operating point; the observation is an electrode window with latency and artefact blanking, not population
      rates (32 entries, was 8).
    * v0: initial version (nms_gym 0.2); removed in 0.4 — its DBS model rewarded amplitude without pulses (amplitude 1
      at 0 Hz beat its published agent). Its results are in git history (docs/results, commit 852d72c).
    """

    task_name = "dbs"


DBSEnv.__doc__ = DBSEnv.__doc__.replace("<<OBS_TABLE>>", indented(markdown_observation_table(OBSERVATIONS))).replace(
    "<<INFO_TABLE>>", indented(markdown_info_table(OBSERVATIONS, INFOS)))  # fmt: skip


class DBSVectorEnv(NmsVectorEnv):
    """``num_envs`` ``nms_gym/DBS-v1`` environments stepped in one call of the shared engine and one batched
    basal-ganglia circuit (:class:`DBSEnv`'s documentation applies to each; the vector conventions are
    :class:`~nms_gym.envs.adapters.NmsVectorEnv`'s; each env's circuit has its own noise stream, so the batch equals
    its envs run one by one)."""

    task_name = "dbs"
