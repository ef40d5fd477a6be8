# SAC hyperparameters of the sweep's lab families (rl-zoo layout, loaded by agents.training.config):
# the same training envs, time limit, normalisation and shaping as ppo-lab.yml, so SAC and PPO
# differ only in the learner.  Residual: presaturated, full authority (scale_fraction 1 of the cap).
# Four envs, one gradient step per vector step (a quarter of an update per env step): the update,
# not the env, is what a step of SAC costs on one core.

UnderactuatedUSV-ResidualMBC-v0:
  n_timesteps: 300000
  policy: MlpPolicy
  n_envs: 4
  checkpoint_freq: 100000
  env_kwargs:
    scenario: cybership-lab
    mix: lab
    max_episode_steps: 2500
    terminate_on_violation: false
    presaturate: true
    scale_fraction: 1.0
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
  shaping: {margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.05}
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: relu
    log_std_init: -3.0
  learning_rate: 3.0e-4
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto_0.01

UnderactuatedUSV-v0:
  n_timesteps: 300000
  policy: MlpPolicy
  n_envs: 4
  checkpoint_freq: 100000
  env_kwargs:
    scenario: cybership-lab
    mix: lab
    max_episode_steps: 2500
    terminate_on_violation: false
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, clip_reward: 10.0}
  shaping: {margin_threshold: 0.2, margin_weight: 0.5, action_weight: 0.0}
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: relu
    log_std_init: -1.0
  learning_rate: 3.0e-4
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
