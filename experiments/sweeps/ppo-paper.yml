# PPO hyperparameters of the sweep's paper-scale families (rl-zoo layout, loaded by agents.training.config).
# Residual: presaturated composition (the base force saturated first) with a fixed authority of
# 150 N / 100 N·m (a full-cap residual of 2000 N would be mostly exploration noise here).

UnderactuatedUSV-ResidualMBC-v0:
  n_timesteps: 600000
  policy: MlpPolicy
  n_envs: 4
  checkpoint_freq: 100000
  env_kwargs:
    scenario: paper
    mix: paper-wide
    max_episode_steps: 2500
    terminate_on_violation: false
    presaturate: true
    scale: [150.0, 100.0]
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
  shaping: {margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.05}
  policy_kwargs:
    net_arch: {pi: [64, 64], vf: [64, 64]}
    activation_fn: tanh
    log_std_init: -2.0
    ortho_init: true
  learning_rate: 3.0e-4
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5

UnderactuatedUSV-v0:
  n_timesteps: 600000
  policy: MlpPolicy
  n_envs: 4
  checkpoint_freq: 100000
  env_kwargs:
    scenario: paper
    mix: paper-wide
    max_episode_steps: 2500
    terminate_on_violation: false
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
  shaping: {margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.0}
  policy_kwargs:
    net_arch: {pi: [64, 64], vf: [64, 64]}
    activation_fn: tanh
    log_std_init: -1.0
    ortho_init: true
  learning_rate: 3.0e-4
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
