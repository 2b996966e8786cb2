# rl_zoo3 hyperparameters: PPO on the nms_gym ids (the settings of configs/agents/ppo_hip_swing.toml, the SB3 run).
#   python -m rl_zoo3.train --algo ppo --env nms_gym/HipSwing-v1 --gym-packages nms_gym -conf configs/rl_zoo3/ppo.yml
# --gym-packages nms_gym imports nms_gym (which registers the ids) in rl_zoo3's process; with --vec-env subproc the
# sub-processes find the ids too (rl_zoo3 pickles the env constructor; see docs/ecosystem.md).
nms_gym/HipSwing-v1: &hip_swing
  n_envs: 8
  n_timesteps: !!float 4e5        # 400 episodes of 20 s (1000 steps of 20 ms)
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  n_steps: 512                    # per env: 4096 steps per update
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.98                     # ~1 s horizon at 50 Hz: about one swing cycle
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"

nms_gym/HipSwing-PD-mild-v1: *hip_swing
nms_gym/HipSwing-PD-moderate-v1: *hip_swing
nms_gym/HipSwing-PD-severe-v1: *hip_swing
nms_gym/HipSwing-PD-tremor-v1: *hip_swing
nms_gym/HipSwing-PD-freezing-v1: *hip_swing
nms_gym/HipSwing-PD-mild-v2: *hip_swing
nms_gym/HipSwing-PD-moderate-v2: *hip_swing
nms_gym/HipSwing-PD-severe-v2: *hip_swing
nms_gym/HipSwing-v0: *hip_swing
nms_gym/HipSwing-PD-mild-v0: *hip_swing
nms_gym/HipSwing-PD-moderate-v0: *hip_swing
nms_gym/HipSwing-PD-severe-v0: *hip_swing
nms_gym/HipSwing-PD-tremor-v0: *hip_swing
nms_gym/HipSwing-PD-freezing-v0: *hip_swing
nms_gym/DBS-v1:                   # the settings of configs/agents/ppo_dbs.toml (gSDE: smooth exploration)
  <<: *hip_swing
  n_timesteps: !!float 2e6
  use_sde: true
  sde_sample_freq: 50
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"
nms_gym/Walk-v0:                  # the settings of configs/agents/ppo_walk.toml (without its aid curriculum)
  <<: *hip_swing
  n_timesteps: !!float 4e5
  policy_kwargs: "dict(log_std_init=-1.5, net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"
