# TQC hyperparameters of the sweep's paper-scale residual family (rl-zoo layout, loaded by
# agents.training.config): SAC's of sac-paper.yml (the same training envs, time limit,
# normalisation, shaping, network and update schedule) with TQC's distributional critics
# (sb3-contrib's defaults: 2 critics of 25 quantiles, the top 2 of each dropped), so TQC and SAC
# differ only in the critic.  Residual: presaturated, a fixed authority of 150 N / 100 N·m.

UnderactuatedUSV-ResidualMBC-v0:
  n_timesteps: 300000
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
    net_arch: [64, 64]
    activation_fn: relu
    log_std_init: -3.0
    n_critics: 2
    n_quantiles: 25
  learning_rate: 3.0e-4
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.01
  top_quantiles_to_drop_per_net: 2
